"""Benchmark: the nominal braking test on the reduced plant, wall time against simulated time.

Target (issue 2): wall time <= 0.5 x simulated time on one core.
Run: .venv/bin/python bench/bench_nominal.py
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cdso_twin import SCENARIOS_DIR  # noqa: E402
from cdso_twin.hil import HILLoop  # noqa: E402
from cdso_twin.scenario import load_scenario  # noqa: E402


def main() -> None:
    sc = load_scenario(SCENARIOS_DIR / "nominal_braking.toml")
    warm_up = load_scenario(SCENARIOS_DIR / "nominal_braking.toml", ["test.speed_kmh=5"])
    HILLoop(warm_up, plant="reduced").run(progress=False)  # JIT warm-up
    t0 = time.perf_counter()
    res = HILLoop(sc, plant="reduced").run(progress=False)
    wall = time.perf_counter() - t0
    sim = res.summary["stopping_time_s"]
    print(f"nominal braking, reduced plant: simulated {sim:.2f} s, wall {wall:.2f} s, "
          f"ratio {wall / sim:.3f}  |  target <= 0.5  |  {'OK' if wall / sim <= 0.5 else 'MISSED'}")


if __name__ == "__main__":
    main()
