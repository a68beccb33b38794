"""The OpenGL renderer under a virtual X server (issue 13, item 2; cdso_twin.render_gl): at the same
recorded state and view it gives the raytracer's frame (the overlap of their non-background
pixels at least 0.95 in every view at 960 x 540; the shading may differ), whatever it drew before;
a crashed child is restarted; ``--renderer opengl`` without Xvfb is a one-line user error; a video
through it has its frames.

The tests that draw with OpenGL are skipped where Xvfb is not installed; the error path is tested
everywhere (PATH without Xvfb)."""

from __future__ import annotations

import os
import shutil
import signal
import time

import numpy as np
import pytest
from conftest import assert_user_error, tree_snapshot

import cdso_twin
from cdso_twin import SCENARIOS_DIR
from cdso_twin.cli import main

NOMINAL = str(SCENARIOS_DIR / "nominal_braking.toml")
T = 0.1                                        # a recorded state (50 Hz) of the short run
SIZE = (960, 540)
IOU_MIN = 0.95
VIEWS = (("iso", -1), ("side", -1), ("front", -1), ("top", -1), ("wheel", 0), ("wheel", 7))

needs_xvfb = pytest.mark.skipif(shutil.which("Xvfb") is None,
                                reason="Xvfb is not installed (Debian, Ubuntu: apt-get install xvfb): the OpenGL "
                                       "renderer cannot run here")

NO_XVFB = ("error: --renderer: 'opengl': no virtual X server: Xvfb is not on PATH (Debian, Ubuntu: apt-get install "
           "xvfb); use --renderer raytracer (or auto)")


def _mask(img: np.ndarray) -> np.ndarray:
    return np.any(img != 255, axis=2)            # the background is white


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    A, B = _mask(a), _mask(b)
    return float((A & B).sum() / (A | B).sum())


def _picture(rp, view: str, wheel: int, size=SIZE, t: float = T, magnify: float = 1.0) -> np.ndarray:
    """The renderer's picture alone (no overlay, no legend) of a Replay at the state nearest to t."""
    from cdso_twin.scene3d import ARROW_SCALE_WHEEL
    rp.set_time(t)
    rp.scene.pose(magnify, ARROW_SCALE_WHEEL if view == "wheel" else 1.0, wheel // 2 if view == "wheel" else -1)
    return rp.scene.image(view, size, None, wheel)


def _gone(pid: int) -> bool:
    return not os.path.exists(f"/proc/{pid}")


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    """A short 3D run file (0.15 s simulated after 0.05 s of settling, states at 50 Hz)."""
    with pytest.warns(cdso_twin.Notice):
        res = cdso_twin.run(NOMINAL, plant="3d", overrides={"test.max_time_s": 0.15, "test.settle_s": 0.05})
    return res.save(tmp_path_factory.mktemp("render_gl") / "run.h5")


@pytest.fixture(scope="module")
def replays(run_file):
    """(raytracer Replay, OpenGL Replay) of the run file."""
    from cdso_twin.replay import Replay
    rt = Replay(run_file)
    with Replay(run_file, renderer="opengl") as gl:
        yield rt, gl


# ------------------------------------------------------------------------------- the same frames

@needs_xvfb
@pytest.mark.parametrize("view, wheel", VIEWS)
def test_the_opengl_frame_is_the_raytracers(replays, view, wheel):
    rt, gl = replays
    assert gl.renderer == "opengl" and rt.renderer == "raytracer"
    a, b = _picture(rt, view, wheel), _picture(gl, view, wheel)
    assert a.shape == b.shape == (SIZE[1], SIZE[0], 3) and b.dtype == np.uint8
    iou = _iou(a, b)
    assert iou >= IOU_MIN, (view, wheel, iou)
    assert 0.1 < _mask(b).mean() < 0.9                      # neither blank nor filled
    assert gl.opengl.redraws <= 3                           # settled at once (two equal redraws)


@needs_xvfb
def test_a_frame_does_not_depend_on_the_frames_drawn_before(replays):
    """The failure of the first attempt (issue 13): the depth buffer of one frame hid parts of
    the next. The same view at the same state gives the same pixels after any other views."""
    _, gl = replays
    first = _picture(gl, "top", -1, (480, 270))
    for view, wheel in (("wheel", 3), ("side", -1), ("iso", -1)):
        _picture(gl, view, wheel, (480, 270), t=0.0, magnify=200.0)
    again = _picture(gl, "top", -1, (480, 270))
    assert np.array_equal(first, again)


@needs_xvfb
def test_a_crashed_child_is_restarted_once_and_gives_the_same_frame(replays):
    _, gl = replays
    r = gl.opengl
    before, _ = gl.frame(T, "side", -1, (320, 180))
    child, xvfb = r.pids
    restarts = r.restarts
    os.kill(child, signal.SIGKILL)
    after, _ = gl.frame(T, "side", -1, (320, 180))
    assert r.restarts == restarts + 1 and np.array_equal(before, after)
    assert r.pids[0] not in (0, child)
    deadline = time.monotonic() + 10.0                      # the old server ended with its child
    while not (_gone(child) and _gone(xvfb)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _gone(child) and _gone(xvfb)


@needs_xvfb
def test_a_child_failing_again_after_its_restart_is_an_error(run_file, monkeypatch):
    from cdso_twin.render_gl import OpenGLFailed
    from cdso_twin.replay import Replay
    with Replay(run_file, renderer="opengl") as gl:
        r = gl.opengl
        send = r._send

        def crash_then_send(msg):                           # every frame: its child dies first
            if msg[0] == "frame":
                os.kill(r.pids[0], signal.SIGKILL)
                time.sleep(0.2)
            send(msg)

        monkeypatch.setattr(r, "_send", crash_then_send)
        with pytest.raises(OpenGLFailed, match="^the OpenGL renderer failed twice: "):
            gl.frame(T, "side", -1, (160, 90))
        assert r.restarts == 1 and r.pids == (0, 0)


@needs_xvfb
def test_close_stops_the_child_and_its_x_server():
    from cdso_twin.render_gl import OpenGLRenderer
    with OpenGLRenderer((320, 180)) as r:
        pids = r.pids
        assert all(p > 0 and not _gone(p) for p in pids)
    assert r.pids == (0, 0) and all(_gone(p) for p in pids)


# ------------------------------------------------------------------------------- the command

def test_opengl_without_xvfb_is_a_user_error(run_file, tmp_path, monkeypatch, capfd):
    empty = tmp_path / "bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))                 # no Xvfb, no xvfb-run
    out = tmp_path / "work"
    out.mkdir()
    before = tree_snapshot(out)
    rc = main(["render", str(run_file), "--time", str(T), "--renderer", "opengl", "--out", str(out / "p.png")])
    assert_user_error(rc, capfd, [], out, before)
    rc = main(["render", str(run_file), "--video", str(out / "v.mp4"), "--renderer", "opengl", "--no-progress"])
    err = capfd.readouterr().err
    assert rc == 2 and err == NO_XVFB + "\n" and tree_snapshot(out) == before


def test_opengl_without_xvfb_prints_exactly_this_line(run_file, tmp_path, monkeypatch, capfd):
    monkeypatch.setenv("PATH", str(tmp_path))
    rc = main(["render", str(run_file), "--renderer", "opengl", "--out", str(tmp_path / "p.png")])
    out, err = capfd.readouterr()
    assert (rc, out, err) == (2, "", NO_XVFB + "\n")


def test_auto_without_xvfb_draws_with_the_raytracer(run_file, tmp_path, monkeypatch, capfd):
    monkeypatch.setenv("PATH", str(tmp_path))
    png = tmp_path / "p.png"
    assert main(["render", str(run_file), "--renderer", "auto", "--size", "160x90", "--out", str(png)]) == 0
    out, err = capfd.readouterr()
    assert err == ("notice: --renderer auto: OpenGL is not available (no virtual X server: Xvfb is not on PATH): "
                   "drawing with the raytracer\n")
    assert png.is_file() and "with OpenGL" not in out


@needs_xvfb
def test_a_video_through_opengl_has_round_T_fps_frames_of_the_size(run_file, tmp_path, capfd):
    import imageio_ffmpeg
    video = tmp_path / "v.mp4"
    w, h, t0, t1, fps = 320, 180, 0.02, 0.14, 25.0
    assert main(["render", str(run_file), "--video", str(video), "--fps", f"{fps:g}", "--from", f"{t0:g}",
                 "--to", f"{t1:g}", "--size", f"{w}x{h}", "--view", "wheel", "2R", "--renderer", "opengl",
                 "--no-progress"]) == 0
    assert "with OpenGL" in capfd.readouterr().out
    gen = imageio_ffmpeg.read_frames(str(video))
    meta = next(gen)
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]
    assert tuple(meta["size"]) == (w, h) and len(frames) == round((t1 - t0) * fps) == 3
    assert all(f.std() > 20 for f in frames) and not list(tmp_path.glob("*.tmp*"))


@needs_xvfb
def test_a_scenario_picture_through_opengl(tmp_path, capfd):
    png = tmp_path / "s.png"
    assert main(["render", NOMINAL, "--renderer", "auto", "--view", "front", "--size", "160x90",
                 "--set", "test.settle_s=0.01", "--out", str(png)]) == 0
    out, err = capfd.readouterr()
    assert out.strip() == f"wrote {png} with OpenGL" and "notice" not in err
    from matplotlib.image import imread
    assert imread(png).shape[:2] == (90, 160)
