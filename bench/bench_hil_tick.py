"""Benchmark: one HIL tick of the blocks (sensors, WSP, virtual vehicle with adhesion, estimator,
8 controllers, latching) — everything in the tick but the plant's own integration — and what the
rig safety supervisor adds to it (issue 8: at most 2 us; the HIL validity verdict is evaluated
after the run and costs nothing per tick).

Targets: blocks median <= 100 us (issue 2; aim 20 us); supervisor <= 2 us per tick (issue 8).
Run: .venv/bin/python bench/bench_hil_tick.py
"""

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cdso_twin import SCENARIOS_DIR  # noqa: E402
from cdso_twin.hil import HILLoop  # noqa: E402
from cdso_twin.scenario import load_scenario  # noqa: E402


def _median_us(fn, n: int) -> tuple[float, float]:
    times = []
    pc = time.perf_counter_ns
    for _ in range(n):
        t0 = pc()
        fn()
        times.append(pc() - t0)
    return statistics.median(times) / 1e3, sorted(times)[int(0.99 * n)] / 1e3


def main(n: int = 20000) -> None:
    sc = load_scenario(SCENARIOS_DIR / "nominal_braking.toml")
    loop = HILLoop(sc, plant="reduced")
    C_brake = -1e3 * sc.spec.test.brake_torque_kNm
    loop._initialise(C_brake)
    loop.plant.measure()
    dt = sc.dt
    k = [0]

    def blocks():
        loop.advance_blocks(k[0] * dt, C_brake)
        k[0] += 1

    sup, pl = loop.supervisor, loop.plant

    def blocks_and_supervisor():
        loop.advance_blocks(k[0] * dt, C_brake)
        if pl.supervise(sup.work, sup.lim, sup.consts, dt):
            sup.log(k[0] * dt)
        k[0] += 1

    for _ in range(2000):                           # warm-up (JIT caches, branch history)
        blocks_and_supervisor()
    # interleave the two measurements so that drifts of the machine hit both alike
    a, b = [], []
    for _ in range(5):
        a.append(_median_us(blocks, n // 5))
        b.append(_median_us(blocks_and_supervisor, n // 5))
    med = statistics.median(x[0] for x in a)
    p99 = statistics.median(x[1] for x in a)
    med_s = statistics.median(x[0] for x in b)
    print(f"HIL tick (blocks, no plant): median {med:.1f} us, p99 {p99:.1f} us  |  target <= 100 us, aim 20 us"
          f"  |  {'OK' if med <= 100 else 'MISSED'}")
    print(f"  + rig safety supervisor (reduced plant): median {med_s:.1f} us, adds {med_s - med:.2f} us"
          f"  |  target <= 2 us  |  {'OK' if med_s - med <= 2.0 else 'MISSED'}")
    sc3 = load_scenario(SCENARIOS_DIR / "nominal_braking.toml")
    loop3 = HILLoop(sc3, plant="3d")
    s3, p3 = loop3.supervisor, loop3.plant
    for _ in range(2000):
        p3.supervise(s3.work, s3.lim, s3.consts, dt)
    m3 = _median_us(lambda: p3.supervise(s3.work, s3.lim, s3.consts, dt), n)[0]
    print(f"  rig safety supervisor alone on the 3D plant: median {m3:.2f} us per tick "
          f"(a 3D tick costs ~180 us: bench/bench_3d.py)")


if __name__ == "__main__":
    main()
