"""Benchmark: the 3D plant's speed levers of issue 11, each as a before/after ratio.

Runs the nominal test on the 3D plant with the levers switched on one after the other (the
[solver] options of cdso_twin.solver.SolverSettings), interleaved and repeated, and prints the
median time of each against the baseline (all levers off), with the rig element's evaluations
per solver step and the Jacobians computed:

    baseline                  suspension = connectors, jacobian = exudyn, jacobian_refresh_steps = 0
    + suspension in element   suspension = element (the 26 connectors and 7 loads in numba)
    + element Jacobian        jacobian = element, jacobian_refresh_steps = 4 (Exudyn's solver's defaults)
    + numba integrator        integrator = numba, jacobian_refresh_steps = 8 (the defaults)

(the first three under Exudyn's solver, integrator = exudyn)
and the tabulated Hertz ellipse shape (not an option: the same numbers to 1e-12) as the time of one
evaluation of the shape, iterated against tabulated, times the contacts evaluated per residual.

Times are CPU times of this process (time.process_time: less sensitive to a busy machine than the
wall clock). Default: the first 5 s of the test (``--seconds S``); ``--full`` runs it to standstill.
Run: taskset -c 0 .venv/bin/python bench/bench_3d_levers.py [--seconds 5] [--repeat 3] [--full]
"""

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

from cdso_twin import SCENARIOS_DIR  # noqa: E402
from cdso_twin.contact.hertz import hertz_shape, hertz_shape_tab  # noqa: E402
from cdso_twin.hil import HILLoop  # noqa: E402
from cdso_twin.scenario import load_scenario  # noqa: E402

CONFIGS = (
    ("baseline (connectors, Exudyn Jacobian)",
     ["solver.suspension=connectors", "solver.jacobian=exudyn", "solver.jacobian_refresh_steps=0"]),
    ("+ suspension in the element", ["solver.suspension=element", "solver.jacobian=exudyn",
                                     "solver.jacobian_refresh_steps=0"]),
    ("+ element Jacobian, refreshed", ["solver.integrator=exudyn"]),
    ("+ numba integrator (defaults)", []),
)


def _run(sets: list[str], seconds: float | None) -> tuple[float, float, float, float, float]:
    over = list(sets) + ([f"test.max_time_s={seconds}"] if seconds else [])
    sc = load_scenario(SCENARIOS_DIR / "nominal_braking.toml", over)
    loop = HILLoop(sc, plant="3d")
    pl = loop.plant
    c0, t0 = time.process_time(), time.perf_counter()
    res = loop.run(progress=False)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    steps = (float(res.signals["t"][-1]) + sc.spec.test.settle_s) / sc.dt * sc.solver.steps_per_tick
    if pl._ga is not None:                   # the numba integrator's own counts
        from cdso_twin.integrator import C_JACOBIANS, C_RESIDUALS
        cnt = pl._ga.cnt
        return cpu, wall, float(res.signals["t"][-1]), cnt[C_RESIDUALS] / steps, float(cnt[C_JACOBIANS])
    return cpu, wall, float(res.signals["t"][-1]), pl._n_calls[0] / steps, float(pl._n_jac[0])


@njit(cache=True)
def _shape_loop(r, tab):
    s = 0.0
    for x in r:
        m, K, k = hertz_shape_tab(x) if tab else hertz_shape(x)
        s += m + K + k
    return s


def _hertz() -> tuple[float, float]:
    r = np.exp(np.random.default_rng(0).uniform(0.0, np.log(50.0), 200_000))   # wheel-roller ratios
    out = []
    for tab in (False, True):
        _shape_loop(r[:10], tab)
        best = min(_timed(lambda tab=tab: _shape_loop(r, tab)) for _ in range(5))
        out.append(best / len(r) * 1e9)
    return out[0], out[1]


def _timed(fn) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated time of each run (s)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--full", action="store_true", help="run the test to standstill")
    a = ap.parse_args()
    seconds = None if a.full else a.seconds
    _run(CONFIGS[-1][1], 0.05)                        # JIT caches warm
    times: dict[str, list[tuple]] = {name: [] for name, _ in CONFIGS}
    for _ in range(a.repeat):                         # interleaved: a drift of the machine hits all
        for name, sets in CONFIGS:
            times[name].append(_run(sets, seconds))
    base = statistics.median(t[0] for t in times[CONFIGS[0][0]])
    t_sim = times[CONFIGS[0][0]][0][2]
    print(f"3D nominal test, {t_sim:.2f} s simulated, median of {a.repeat} (CPU time)")
    prev = base
    for name, _ in CONFIGS:
        rows = times[name]
        cpu = statistics.median(r[0] for r in rows)
        wall = statistics.median(r[1] for r in rows)
        print(f"  {name:42s} {cpu:6.2f} s = {cpu / t_sim:.3f} x  (wall {wall / t_sim:.3f} x)  "
              f"{cpu / base:5.2f} of baseline, {cpu / prev - 1:+6.1%} on the line above  |  "
              f"{rows[0][3]:.2f} element evaluations a step, {rows[0][4]:.0f} Jacobians")
        prev = cpu
    it, tab = _hertz()
    print(f"  Hertz ellipse shape: iterated {it:.0f} ns, tabulated {tab:.0f} ns a contact "
          f"(8 contacts a residual: {8 * (it - tab) / 1e3:.1f} us saved per residual)")


if __name__ == "__main__":
    main()
