"""Benchmark: the nominal braking test on the reduced plant, wall time against simulated time, and
its split: the HIL hook (the tick the solver calls once per HIL period: plant sampling, the blocks,
actuation, recording, the supervisor) against the rest (the solve: Exudyn's, the plant's force user
function included, or with solver.integrator=numba the numba integrator's).

Targets: wall time <= 0.5 x simulated time on one core (issue 2); <= 0.15 x (issue 11).
Run: .venv/bin/python bench/bench_nominal.py [hil.tick=blocks] [solver.integrator=numba]
     (pinned to one core: taskset -c 0 ...)
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cdso_twin import SCENARIOS_DIR  # noqa: E402
from cdso_twin.hil import HILLoop  # noqa: E402
from cdso_twin.scenario import load_scenario  # noqa: E402


def main(overrides: list[str]) -> None:
    sc = load_scenario(SCENARIOS_DIR / "nominal_braking.toml", overrides)
    warm_up = load_scenario(SCENARIOS_DIR / "nominal_braking.toml", ["test.speed_kmh=5", *overrides])
    HILLoop(warm_up, plant="reduced").run(progress=False)  # JIT warm-up
    loop = HILLoop(sc, plant="reduced")
    plant_run, hook = loop.plant.run, [0.0, 0]

    def run(tick, t_end):                      # the plant's solve, with its HIL hook timed
        pc = time.perf_counter

        def timed(t):
            t0 = pc()
            go = tick(t)
            hook[0] += pc() - t0
            hook[1] += 1
            return go

        plant_run(timed, t_end)

    loop.plant.run = run                        # type: ignore[method-assign]
    t0 = time.perf_counter()
    res = loop.run(progress=False)
    wall = time.perf_counter() - t0
    sim = res.summary["stopping_time_s"]
    print(f"nominal braking, reduced plant (hil.tick = {sc.spec.hil.tick}, "
          f"{sc.solver.integrator_of('reduced')} integrator): simulated {sim:.2f} s, wall {wall:.2f} s, "
          f"ratio {wall / sim:.3f}  |  target <= 0.5 (issue 2): {'OK' if wall / sim <= 0.5 else 'MISSED'}, "
          f"<= 0.15 (issue 11): {'OK' if wall / sim <= 0.15 else 'MISSED'}")
    print(f"  split: HIL hook {hook[0]:.2f} s ({1e6 * hook[0] / max(hook[1], 1):.1f} us a tick, {hook[1]} ticks), "
          f"the solve and the rest {wall - hook[0]:.2f} s; "
          f"stopping distance {res.summary['stopping_distance_m']!r} m")


if __name__ == "__main__":
    main(sys.argv[1:])
