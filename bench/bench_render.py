"""Benchmark: replaying a run file (issue 13) and what recording the states costs the 3D run.

Targets: at most 1 s a frame at 960 x 540 on one core, with the raytracer and with the OpenGL
renderer under Xvfb (--renderer opengl; the whole frame: the recorded state set and the contacts
re-evaluated, the scene posed, rendered, the overlay drawn; and, for a video, H.264-encoded); the
OpenGL frame the raytracer's: the overlap (IoU) of their non-background pixels at least 0.95 in
every view; recording the states at output.state_rate_hz = 50 Hz adds at most 2 % to the 3D run.
Under ``taskset -c 0`` the OpenGL child and its X server inherit the one core (Mesa's software
OpenGL draws on it too).

The overhead is measured two ways: (a) per tick, the recorder's cost (StateRecorder.sample, called
every tick, recording every 100th) against the 3D run's wall time per tick; (b) the same 3D run
(2 s simulated) with the states off and at 50 Hz, interleaved, the medians compared (the
difference is below the run-to-run noise of ~1 %, so (a) is the figure to quote).
Run: taskset -c 0 .venv/bin/python bench/bench_render.py [frames] [overhead]   (both: about 3 minutes)
"""

import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from cdso_twin import SCENARIOS_DIR  # noqa: E402
from cdso_twin.hil import HILLoop  # noqa: E402
from cdso_twin.scenario import load_scenario  # noqa: E402

FRAME_TARGET_S, OVERHEAD_TARGET, IOU_TARGET = 1.0, 0.02, 0.95
SIZE = (960, 540)
VIEWS = (("iso", -1), ("side", -1), ("front", -1), ("top", -1), ("wheel", 0))


def _run(overrides):
    sc = load_scenario(SCENARIOS_DIR / "nominal_braking.toml", overrides)
    loop = HILLoop(sc, plant="3d")
    return loop, loop.run(progress=False)


def _ok(value: float, target: float, below: bool = True) -> str:
    return "OK" if (value <= target if below else value >= target) else "MISSED"


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    """Overlap of the non-background (non-white) pixels of two pictures."""
    A, B = np.any(a != 255, axis=2), np.any(b != 255, axis=2)
    return float((A & B).sum() / max(1, (A | B).sum()))


def _picture(rp, t: float, view: str, wheel: int) -> np.ndarray:
    """The renderer's picture alone (without the overlay and the legend, the same text in both)."""
    from cdso_twin.scene3d import ARROW_SCALE_WHEEL
    rp.set_time(t)
    rp.scene.pose(100.0, ARROW_SCALE_WHEEL if view == "wheel" else 1.0, wheel // 2 if view == "wheel" else -1)
    return rp.scene.image(view, SIZE, None, wheel)


def _video_s(rp, write_video) -> float:
    with tempfile.TemporaryDirectory() as d:
        ts = np.arange(0.0, 1.0, 0.04)
        t0 = time.perf_counter()
        write_video(Path(d) / "v.mp4", rp.frames(ts, view="iso", size=SIZE), SIZE, 25.0, len(ts), progress=False)
        return (time.perf_counter() - t0) / len(ts)


def frames(path: Path) -> None:
    from cdso_twin.render_gl import OpenGLUnavailable
    from cdso_twin.replay import Replay, write_video

    rp = Replay(path, threads=1)                 # one raytracer thread: one core
    rp.frame(0.1)                                # warm up
    try:
        gl = Replay(path, renderer="opengl")
        gl.frame(0.1)                            # the child's renderer started, the scene sent
    except OpenGLUnavailable as exc:
        gl = None
        print(f"opengl: not measured, {exc}")
    print(f"frame {SIZE[0]}x{SIZE[1]} (set state + contacts, pose, render, overlay), median and max of 5 states; "
          f"raytracer 1 thread, OpenGL (Mesa under Xvfb); overlap (IoU) of the OpenGL frame with the raytracer's:")
    for view, wheel in VIEWS:
        per: dict[str, list[float]] = {"rt": [], "gl": []}
        ious = []
        for t in np.linspace(0.1, 0.9, 5):
            t0 = time.perf_counter()
            rp.frame(float(t), view, wheel, SIZE, magnify=100.0)
            per["rt"].append(time.perf_counter() - t0)
            if gl is not None:
                t0 = time.perf_counter()
                gl.frame(float(t), view, wheel, SIZE, magnify=100.0)
                per["gl"].append(time.perf_counter() - t0)
                ious.append(_iou(_picture(rp, float(t), view, wheel), _picture(gl, float(t), view, wheel)))
        label = view if wheel < 0 else "wheel 1L"
        rt_med, rt_max = statistics.median(per["rt"]), max(per["rt"])
        line = f"  {label:<9} raytracer {rt_med:.3f} s (max {rt_max:.3f}) {_ok(rt_max, FRAME_TARGET_S)}"
        if gl is not None:
            gl_med, gl_max = statistics.median(per["gl"]), max(per["gl"])
            line += (f"  |  opengl {gl_med:.3f} s (max {gl_max:.3f}) {_ok(gl_max, FRAME_TARGET_S)}  |  target <= "
                     f"{FRAME_TARGET_S} s  |  IoU min {min(ious):.3f} (target >= {IOU_TARGET}) "
                     f"{_ok(min(ious), IOU_TARGET, below=False)}")
        else:
            line += f"  |  target <= {FRAME_TARGET_S} s"
        print(line)
    v = _video_s(rp, write_video)
    line = f"  video (iso, MP4 H.264, 25 frames): raytracer {v:.3f} s a frame {_ok(v, FRAME_TARGET_S)}"
    if gl is not None:
        v = _video_s(gl, write_video)
        line += f"  |  opengl {v:.3f} s a frame {_ok(v, FRAME_TARGET_S)}"
        gl.close()
    print(line + f"  |  target <= {FRAME_TARGET_S} s")


def overhead() -> None:
    from cdso_twin.plant import plant_entry
    from cdso_twin.states import StateRecorder

    # (a) the recorder's cost per tick against the 3D run's cost per tick
    loop, res = _run(["test.max_time_s=2.0", "output.state_rate_hz=0"])
    ticks = float(res.signals["t"][-1]) / loop.sc.dt
    per_tick_run = res.wall_time_s / ticks
    rec = StateRecorder(loop.plant, plant_entry("3d").multibody, loop.sc.spec.hil.rate_hz, 50.0)
    n = 200_000
    sample = rec.sample
    t0 = time.perf_counter()
    for k in range(n):
        sample(k, 0.0)
    per_tick_rec = (time.perf_counter() - t0) / n
    frac = per_tick_rec / per_tick_run
    print(f"states at 50 Hz: recorder {per_tick_rec * 1e6:.2f} us a tick (a row every {rec.every} ticks) against "
          f"{per_tick_run * 1e6:.0f} us a tick of the 3D run: +{100 * frac:.2f} %  |  target <= "
          f"{100 * OVERHEAD_TARGET:.0f} %  |  {'OK' if frac <= OVERHEAD_TARGET else 'MISSED'}")
    # (b) the same run with and without the states, interleaved
    walls: dict[float, list[float]] = {0.0: [], 50.0: []}
    _run(["test.max_time_s=2.0"])                # warm-up (numba caches, files)
    for _ in range(3):
        for rate in (0.0, 50.0):
            walls[rate].append(_run(["test.max_time_s=2.0", f"output.state_rate_hz={rate}"])[1].wall_time_s)
    off, on = statistics.median(walls[0.0]), statistics.median(walls[50.0])
    print(f"3D run of 2 s simulated, median of 3: {off:.2f} s without states, {on:.2f} s with them at 50 Hz: "
          f"{100 * (on / off - 1):+.1f} % (run-to-run spread {100 * (max(walls[0.0]) / min(walls[0.0]) - 1):.1f} %)")


def main(parts: list[str]) -> None:
    if not parts or "frames" in parts:
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "run.h5"
            _, res = _run(["test.max_time_s=1.0"])
            res.save(path)
            frames(path)
    if not parts or "overhead" in parts:
        overhead()


if __name__ == "__main__":
    main(sys.argv[1:])
