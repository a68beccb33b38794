"""Benchmark of the wheel–roller contact hot path (detection + Hertz + Polach + generalized forces).

Run:  .venv/bin/python bench/bench_contact.py
Prints the median time per evaluation (µs) beside the targets of issue 3 (<= 10 µs, aim 3 µs),
for the kernel called from Python with scalars (as in a forceUserFunction) and for the complete
forceUserFunction closure (lists in, list out).
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from cdso_twin.contact.wheel_roller import (
    DIAG_SIZE,
    NCACHE,
    WheelRollerPair,
    make_force_user_function,
    wheel_roller_kernel,
    wheel_roller_kernel_cached,
)

TARGET_US, AIM_US = 10.0, 3.0


def _poses(n, rng, shift=(-4e-3, 4e-3)):
    out = []
    for _ in range(n):
        q = [rng.uniform(-1e-3, 1e-3), rng.uniform(*shift), rng.uniform(-8e-5, -1e-5),
             rng.uniform(-2e-3, 2e-3), rng.uniform(-3.0, 3.0), rng.uniform(-2e-2, 2e-2), 0.0]
        qt = [0.0, 0.0, 0.0, 0.0, 22.2 / 0.445 * (1 + rng.uniform(-0.05, 0.05)), 0.0, -22.2 / 0.725]
        out.append((q, qt))
    return out


def bench(pair, n_poses=200, repeats=25, shift=(-4e-3, 4e-3)):
    rng = np.random.default_rng(0)
    poses = _poses(n_poses, rng, shift)
    P, WT, RT, KT = pair.params, pair.wheel_table, pair.roller_table, pair.kalker
    buf = np.zeros(DIAG_SIZE)
    k = wheel_roller_kernel
    fuf = make_force_user_function(pair, diagnostics=buf)
    k(*poses[0][0][:6], *poses[0][1][:6], 0.0, poses[0][1][6], P, WT, RT, KT, buf)  # compile/load
    fuf(None, 0.0, 0, *poses[0])
    med = {}
    for name in ("kernel", "forceUserFunction"):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            if name == "kernel":
                for q, qt in poses:
                    k(q[0], q[1], q[2], q[3], q[4], q[5], qt[0], qt[1], qt[2], qt[3], qt[4], qt[5],
                      q[6], qt[6], P, WT, RT, KT, buf)
            else:
                for q, qt in poses:
                    fuf(None, 0.0, 0, q, qt)
            times.append((time.perf_counter() - t0) / n_poses * 1e6)
        med[name] = statistics.median(times)
    return med


def bench_warm(pair, n_steps=1000, calls_per_step=4, repeats=15):
    """The warm-started kernel (the 3D rig's path) as the implicit solver calls it: per time step
    of a running wheel (0.2 ms: spin 0.01 rad, slow lateral and yaw motion) a few Newton calls at
    almost the same pose."""
    poses = []
    for i in range(n_steps):
        y = 1.5e-3 * math.sin(2e-3 * i)
        z = -1e-4 + 1e-5 * math.sin(0.05 * i)
        rz = 1e-3 * math.sin(2e-3 * i + 1)
        for j in range(calls_per_step):
            e = 1e-9 * j
            poses.append((0.0, y + e, z - e, 0.0, 0.01 * i, rz + e))
    P, WT, RT, KT = pair.params, pair.wheel_table, pair.roller_table, pair.kalker
    buf, cache = np.zeros(DIAG_SIZE), np.zeros(NCACHE)
    res = {}
    for name in ("kernel", "warm-started"):
        times = []
        for _ in range(repeats):
            cache[:] = 0.0
            t0 = time.perf_counter()
            if name == "kernel":
                for x, y, z, rx, ry, rz in poses:
                    wheel_roller_kernel(x, y, z, rx, ry, rz, 0.0, 0.0, 0.0, 0.0, 49.9, 0.0, 0.0, -30.6,
                                        P, WT, RT, KT, buf)
            else:
                for x, y, z, rx, ry, rz in poses:
                    wheel_roller_kernel_cached(x, y, z, rx, ry, rz, 0.0, 0.0, 0.0, 0.0, 49.9, 0.0, 0.0, -30.6,
                                               P, WT, RT, KT, buf, cache)
            times.append((time.perf_counter() - t0) / len(poses) * 1e6)
        res[name] = statistics.median(times)
    return res


def main():
    print("one wheel: detection + Hertz + Kalker + Polach + generalized forces, 200 random poses")
    print(f"{'case':<40}{'median us/eval':>16}{'target':>10}{'aim':>8}")
    for label, kw, shift in (("roller, tread", {}, (-4e-3, 4e-3)),
                             ("roller, tread+flange", {}, (6.3e-3, 7.5e-3)),
                             ("rail (r=inf), tread", {"r_roller": float("inf")}, (-4e-3, 4e-3))):
        med = bench(WheelRollerPair(**kw), shift=shift)
        for name, us in med.items():
            ok = "ok" if us <= TARGET_US else "SLOW"
            print(f"{label + ', ' + name:<40}{us:>16.2f}{TARGET_US:>10.1f}{AIM_US:>8.1f}  {ok}")
    print("as the 3D rig's implicit solver calls it (4 Newton calls per 0.2 ms step of a running wheel):")
    for name, us in bench_warm(WheelRollerPair()).items():
        print(f"{'roller, tread, ' + name:<40}{us:>16.2f}{TARGET_US:>10.1f}{AIM_US:>8.1f}  "
              f"{'ok' if us <= TARGET_US else 'SLOW'}")


if __name__ == "__main__":
    main()
