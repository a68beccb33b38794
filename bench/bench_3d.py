"""Benchmark: the full nominal braking test (to standstill) on the 3D plant.

Targets: wall time at most 1.0 x simulated time on one core (issue 4); issue 11: at most 0.3 x
(must: 0.5 x), aim 0.2 x. Prints the split: the rig element's residuals (8 wheel-roller contacts,
supports, brakes, suspension, links, gravity), its Jacobians (numba, coloured differences), the
HIL hook (sensors, WSP, vehicle, estimator, controllers, recording, supervisor) and the rest
(under Exudyn's solver its core: bodies, Newton, linear solves; under the numba integrator its
Newton updates, inverses and products, rotations and the loop). The levers one by one:
bench/bench_3d_levers.py.
Run: taskset -c 0 .venv/bin/python bench/bench_3d.py [exudyn]     (about 1 minute; the argument:
Exudyn's solver instead of the default numba integrator)
"""

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from cdso_twin import SCENARIOS_DIR  # noqa: E402
from cdso_twin.hil import HILLoop  # noqa: E402
from cdso_twin.scenario import load_scenario  # noqa: E402

TARGET, MUST, AIM = 0.3, 0.5, 0.2


def main(repeat: int = 3, integrator: str = "numba") -> None:
    """``repeat`` runs; the one of median wall time is reported (issue 11: median of 3)."""
    runs = sorted((_once(integrator) for _ in range(repeat)), key=lambda r: r[0])
    print(f"(median of {repeat} runs; wall times {', '.join(f'{r[0]:.1f}' for r in runs)} s)")
    for line in runs[len(runs) // 2][1]:
        print(line)


def _once(integrator: str):
    sc = load_scenario(SCENARIOS_DIR / "nominal_braking.toml", [f"solver.integrator={integrator}"])
    loop = HILLoop(sc, plant="3d")
    pl = loop.plant
    hook = [0.0]
    run0 = pl.run

    def timed_run(tick, t_end, **kw):
        def timed_tick(t):
            t0 = time.perf_counter()
            go = tick(t)
            hook[0] += time.perf_counter() - t0
            return go
        return run0(timed_tick, t_end, **kw)

    pl.run = timed_run
    calls0 = pl._n_calls[0]
    res = loop.run(progress=False)
    calls = pl._n_calls[0] - calls0
    t_sim = float(res.signals["t"][-1])
    wall = res.wall_time_s
    if integrator == "numba":
        t_uf, per_uf, t_jac, calls, n_jac = _numba_split(pl, res)
    else:
        t_uf, per_uf, t_jac, n_jac = _exudyn_split(pl, calls)
    steps = t_sim / sc.dt * sc.solver.steps_per_tick
    ratio = wall / t_sim
    verdict = "OK" if ratio <= TARGET else ("MUST MET, TARGET MISSED" if ratio <= MUST else "MISSED")
    lines = [
        f"nominal test, 3D plant, {integrator} integrator: status {res.status}, {t_sim:.2f} s simulated, "
        f"stopping distance "
        f"{res.summary['stopping_distance_m']:.1f} m",
        f"wall {wall:.1f} s = {ratio:.2f} x simulated  |  target <= {TARGET} x (must {MUST} x), aim {AIM} x  |  "
        f"{verdict}",
        f"split: rig element residuals {t_uf:.1f} s ({calls / steps:.2f} per step, "
        f"{per_uf * 1e6:.1f} us each), Jacobians {t_jac:.1f} s ({n_jac}), HIL hook "
        f"{hook[0]:.1f} s ({hook[0] / (t_sim / sc.dt) * 1e6:.1f} us a tick), "
        f"{'Exudyn core' if integrator == 'exudyn' else 'Newton updates, solves, rotations, loop'} "
        f"{wall - t_uf - t_jac - hook[0]:.1f} s",
        f"(HIL hook includes the recorder at {sc.spec.output.signal_rate_hz:g} Hz; "
        f"{np.sum(res.signals['flange']) if 'flange' in res.signals else 0:.0f} flange-contact samples)"]
    return wall, lines


def _exudyn_split(pl, calls):
    """Residuals and Jacobians under Exudyn's solver: calls of the user functions as Exudyn makes
    them (Python lists in, a list out), timed at the run's last state."""
    q, qt = list(pl._q), list(pl._qt)
    per = []
    for _ in range(7):
        t0 = time.perf_counter()
        for _ in range(2000):
            pl._rig_uf(None, 0.0, 0, q, qt)
        per.append((time.perf_counter() - t0) / 2000)
    n_jac = pl._n_jac[0]
    t_jac = 0.0
    if n_jac:
        per_j = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(50):
                pl._rig_jac(None, 0.0, 0, q, qt, 1.0, 2000.0)
            per_j.append((time.perf_counter() - t0) / 50)
        t_jac = statistics.median(per_j) * n_jac
    return statistics.median(per) * calls, statistics.median(per), t_jac, n_jac


def _numba_split(pl, res):
    """Residuals and Jacobians under the numba integrator: its counts of the run (the settling
    excluded: its share of the steps), each timed in numba at the run's last state."""
    from numba import njit

    from cdso_twin.integrator import C_JACOBIANS, C_RESIDUALS, C_STEPS, iteration_matrix, residual

    @njit
    def residuals(st, n):
        for _ in range(n):
            residual(st)

    @njit
    def jacobians(st, n):
        for _ in range(n):
            iteration_matrix(st)

    st = pl._ga
    cnt = st.cnt.copy()
    share = 1.0 - res.scenario.spec.test.settle_s * pl.solver.steps_per_tick / pl.dt / cnt[C_STEPS]
    residuals(st, 1)
    jacobians(st, 1)
    per = []
    for _ in range(7):
        t0 = time.perf_counter()
        residuals(st, 2000)
        per.append((time.perf_counter() - t0) / 2000)
    per_j = []
    for _ in range(5):
        t0 = time.perf_counter()
        jacobians(st, 50)
        per_j.append((time.perf_counter() - t0) / 50)
    n_res, n_jac = cnt[C_RESIDUALS] * share, int(round(cnt[C_JACOBIANS] * share))
    return (statistics.median(per) * n_res, statistics.median(per), statistics.median(per_j) * n_jac,
            n_res, n_jac)


if __name__ == "__main__":
    main(integrator=sys.argv[1] if len(sys.argv) > 1 else "numba")
