"""Offscreen pictures and videos of the 3D rig: Exudyn's raytracer, or its OpenGL renderer under Xvfb.

``cdso-twin render INPUT ...`` takes either

- a **scenario** (``.toml``): it builds the 3D plant, optionally runs the HIL test up to
  ``--time`` T, and writes a PNG of the rig in that state (the behaviour before run files could
  be replayed); or
- a **run file** (``.h5``) of the 3D plant with recorded states (``output.state_rate_hz`` > 0,
  cdso_twin.states): it rebuilds the model from the file's parameters and draws the recorded
  state nearest to ``--time`` (a PNG), or a video of the recorded states from ``--from`` T0 to
  ``--to`` T1 at ``--fps`` (``--video OUT.mp4`` or ``.gif``), without re-simulating
  (cdso_twin.replay).

Both draw the visual scene of cdso_twin.scene3d: revolved wheel and roller profiles, axles,
bogie frames, the translucent carbody, the springs, dampers and links, the load cells, the contact
forces as arrows; ``--magnify`` scales the displacements relative to the rig, ``--view wheel N``
is a close-up of wheel N (1..8, or 1L..4R) on its roller; an overlay gives the time, the speed and
mu_sim / mu_mis of each wheelset.

The raytracer is Exudyn's own (``SC.renderer.RedrawAndGetImage(useRaytracer=True)``,
``bench/bench_render.py``: target at most 1 s a frame at 960 x 540 on one core), the default.
``--renderer opengl`` draws the same frames with Exudyn's OpenGL renderer in a child process under
an Xvfb of its own (cdso_twin.render_gl), where Xvfb is installed (else a user error, exit code 2);
``--renderer auto`` uses it where it works and the raytracer otherwise (a notice says so). The
renderer is started after the options, the input and the output are checked and before the model
is built, and stopped when the command ends.
"""

from __future__ import annotations

import argparse
import math
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .render_gl import RENDERERS
from .scene3d import VIEWS, WHEEL_LABELS, RigScene, parse_view

__all__ = ["VIEWS", "render_plant", "add_parser", "run"]

#: largest --magnify
MAGNIFY_MAX = 1e5


def render_plant(plant, path: str | Path, view: str = "iso", size=(960, 540), zoom: float | None = None,
                 title: str = "", magnify: float = 1.0, wheel: int = -1, overlay=None, opengl=None) -> Path:
    """Write a PNG of the 3D plant in its current state (its own visual scene,
    cdso_twin.scene3d.RigScene); returns the path. ``overlay``: a cdso_twin.scene3d.Overlay, else
    the title alone; ``opengl``: an OpenGL frame source (cdso_twin.render_gl.OpenGLRenderer) to
    draw it, else the raytracer."""
    from .replay import write_png
    from .scene3d import Overlay

    if overlay is None and title:
        overlay = Overlay(math.nan, math.nan, np.zeros(0), np.zeros(0), title, magnify)    # the title alone
    img = RigScene(plant, opengl=opengl).render(view, wheel, size, zoom, magnify, overlay)
    return write_png(path, img)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "render", help="offscreen picture (PNG) of the 3D rig of a scenario, or pictures and videos of a run file",
        description="Offscreen picture (PNG) of the 3D rig: of a scenario, settled or at a time of the test "
                    "(re-simulated), or of a run file of the 3d plant (RUN.h5, its recorded states: no "
                    "re-simulation), also as a video (--video OUT.mp4 or OUT.gif). Options, input and output "
                    "path are checked before the model is built. Exit codes: 0 written, 1 the OpenGL renderer failed "
                    "twice (nothing written), 2 user error (nothing written), 130 interrupted (nothing written).")
    p.add_argument("scenario", metavar="INPUT",
                   help="scenario TOML file, or a run file (.h5) of the 3d plant recorded with "
                        "output.state_rate_hz > 0")
    p.add_argument("--time", type=float, default=None,
                   help="scenario: run the HIL test up to this time (s) first (default 0: the settled rig before "
                        "the test); run file: the time shown (the nearest recorded state; default its first)")
    p.add_argument("--view", nargs="+", default=["iso"], metavar="VIEW",
                   help=f"camera view: {', '.join(VIEWS)} (default iso), or 'wheel N': a close-up of wheel N "
                        f"(1..8 or {WHEEL_LABELS[0]}..{WHEEL_LABELS[-1]}) on its roller")
    p.add_argument("--size", default="960x540",
                   help="image size WIDTHxHEIGHT in pixels (16..4096 each; even for an MP4), default 960x540")
    p.add_argument("--zoom", type=float, default=None,
                   help="half height of the view (m, > 0), default 6 (2.6 for front, 0.16 for wheel N)")
    p.add_argument("--magnify", type=float, default=1.0,
                   help="factor on the displacements relative to the rig (> 0, default 1: true scale; e.g. 200 "
                        "makes the micrometre to millimetre offsets visible)")
    p.add_argument("--out", help="PNG file (default: scenario results/<name>_rig_<view>.png; run file "
                                 "<run>_<view>_t<T>.png beside it)")
    p.add_argument("--video", metavar="OUT", help="run file only: write a video OUT.mp4 (H.264, imageio-ffmpeg) "
                                                  "or OUT.gif of the recorded states from --from to --to")
    p.add_argument("--fps", type=float, default=25.0, help="video frames per second (0 < fps <= 240), default 25")
    p.add_argument("--from", dest="t_from", type=float, default=None,
                   help="video start T0 (s), default the first recorded state")
    p.add_argument("--to", dest="t_to", type=float, default=None,
                   help="video end T1 (s), default the last recorded state; round((T1 - T0) fps) frames")
    p.add_argument("--no-progress", action="store_true", help="no progress bar for a video")
    p.add_argument("--renderer", choices=RENDERERS, default="raytracer",
                   help="raytracer (default: Exudyn's software raytracer, headless); opengl: Exudyn's OpenGL "
                        "renderer under a virtual X server (needs Xvfb; the same frames, faster); auto: opengl "
                        "where Xvfb and OpenGL work, else the raytracer")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario only: override a scenario or parameter key, as for run")
    p.set_defaults(func=run)
    return p


def _size(text: str) -> tuple[int, int]:
    from .params import ParameterError
    try:
        w, h = (int(v) for v in text.lower().split("x"))
        if not (16 <= w <= 4096 and 16 <= h <= 4096):
            raise ValueError
    except ValueError:
        raise ParameterError("--size", text, "expected WIDTHxHEIGHT, each 16..4096 pixels") from None
    return w, h


def run(args) -> int:
    from .params import ParameterError
    from .replay import is_run_file

    size = _size(args.size)
    try:
        view, wheel = parse_view(args.view)
    except ValueError as exc:
        raise ParameterError("--view", " ".join(args.view), str(exc)) from None
    if args.time is not None and not math.isfinite(args.time):
        raise ParameterError("--time", f"{args.time:g}", "must be a finite time >= 0 s")
    if args.zoom is not None and not (math.isfinite(args.zoom) and args.zoom > 0):
        raise ParameterError("--zoom", f"{args.zoom:g}", "must be > 0 m (the half height of the view)")
    if not (math.isfinite(args.magnify) and 0.0 < args.magnify <= MAGNIFY_MAX):
        raise ParameterError("--magnify", f"{args.magnify:g}", f"must be > 0 and at most {MAGNIFY_MAX:g} "
                                                               "(1: true scale)")
    if is_run_file(args.scenario):
        return _run_file(args, view, wheel, size)
    for opt, given in (("--video", args.video is not None), ("--from", args.t_from is not None),
                       ("--to", args.t_to is not None)):
        if given:
            raise ParameterError(opt, "", "replays a run file: run the scenario first (cdso-twin run), then "
                                          "render its run file RUN.h5")
    return _scenario(args, view, wheel, size)


def _scenario(args, view: str, wheel: int, size: tuple[int, int]) -> int:
    """``render SCENARIO``: build the 3D plant, run the test up to --time, write the picture."""
    from .params import ParameterError
    from .paths import check_output_file, default_output
    from .scenario import load_scenario

    t_run = 0.0 if args.time is None else float(args.time)
    if t_run < 0:
        raise ParameterError("--time", f"{t_run:g}", "must be a finite time >= 0 s")
    sets = list(args.set) + ([f"test.max_time_s={t_run}"] if t_run > 0 else [])
    sc = load_scenario(args.scenario, sets)
    vname = view if wheel < 0 else f"wheel{WHEEL_LABELS[wheel]}"
    out = Path(args.out) if args.out else default_output("results", f"{sc.name}_rig_{vname}", ".png", sc.path)
    check_output_file(out, (".png",))                # before the (possibly long) run
    with _renderer(args, size) as opengl:
        return _scenario_picture(args, sc, t_run, out, view, wheel, size, opengl)


def _scenario_picture(args, sc, t_run: float, out: Path, view: str, wheel: int, size: tuple[int, int],
                      opengl) -> int:
    from .hil import HILLoop
    from .plant import PLANT_3D
    from .scene3d import Overlay

    loop = HILLoop(sc, plant=PLANT_3D)
    if t_run > 0:
        res = loop.run(progress=False)           # stops at --time (status "failed": not at standstill)
        if res.status == "interrupted":          # Ctrl-C: no picture
            raise KeyboardInterrupt
        s = res.signals
        overlay = Overlay(float(s["t"][-1]), float(s["v_vehicle"][-1]), s["mu_sim"][-1], s["mu_mis"][-1],
                          f"{sc.name}, t = {t_run:g} s", args.magnify) if len(s["t"]) else None
    else:
        loop.plant.settle(sc.spec.test.settle_s)
        overlay = None
    check = getattr(args, "interrupt_check", None)
    if check is not None:
        check()                                  # a Ctrl-C during the settling: no picture
    if out.is_file():
        from .cli import notice
        notice(f"replacing {out}")
    title = "" if overlay is not None else f"{sc.name}, settled before the test"
    render_plant(loop.plant, out, view, size, args.zoom, title, args.magnify, wheel, overlay, opengl)
    print(f"wrote {out}{_with(opengl)}")
    return 0


@contextmanager
def _renderer(args, size: tuple[int, int]):
    """``with _renderer(args, size) as opengl``: the OpenGL frame source of ``--renderer`` (None:
    the raytracer; auto's fallback said in a notice), stopped at the end of the block."""
    from .render_gl import open_renderer
    opengl, why = open_renderer(getattr(args, "renderer", "raytracer"), size)
    if why:
        from .cli import notice
        notice(why)
    try:
        yield opengl
    finally:
        if opengl is not None:
            opengl.close()


def _with(opengl) -> str:
    return "" if opengl is None else " with OpenGL"


def _run_file(args, view: str, wheel: int, size: tuple[int, int]) -> int:
    """``render RUN.h5``: the recorded states, as a picture or a video."""
    from .cli import notice
    from .params import ParameterError
    from .paths import check_output_file
    from .replay import (
        FPS_MAX,
        Replay,
        check_run_file,
        check_time,
        check_video_output,
        frame_times,
        write_png,
        write_video,
    )

    if args.set:
        raise ParameterError("--set", " ".join(args.set), "applies to a scenario: a run file is replayed as it ran")
    info = check_run_file(args.scenario)
    vname = view if wheel < 0 else f"wheel{WHEEL_LABELS[wheel]}"
    check = getattr(args, "interrupt_check", None)
    if args.video is None:
        for opt, given in (("--from", args.t_from is not None), ("--to", args.t_to is not None)):
            if given:
                raise ParameterError(opt, "", "sets a video's range: give --video OUT.mp4 (or .gif)")
        t = info.t_first if args.time is None else float(args.time)
        check_time("--time", t, info)
        out = Path(args.out) if args.out else info.path.with_name(f"{info.path.stem}_{vname}_t{t:g}.png")
        check_output_file(out, (".png",))
        with _renderer(args, size) as opengl:
            rp = Replay(info.path, renderer=opengl)
            for n in rp.notices:
                notice(n)
            img, ts = rp.frame(t, view, wheel, size, args.zoom, args.magnify)
        if check is not None:
            check()
        if out.is_file():
            notice(f"replacing {out}")
        write_png(out, img)
        print(f"wrote {out} (t = {ts:g} s, the recorded state nearest to {t:g} s){_with(opengl)}")
        return 0
    if args.time is not None:
        raise ParameterError("--time", f"{args.time:g}", "is a picture's time: a video runs from --from to --to")
    if args.out is not None:
        raise ParameterError("--out", args.out, "is a picture's file: the video goes to --video")
    if not (math.isfinite(args.fps) and 0.0 < args.fps <= FPS_MAX):
        raise ParameterError("--fps", f"{args.fps:g}", f"must be > 0 and at most {FPS_MAX:g} frames per second")
    t0 = info.t_first if args.t_from is None else float(args.t_from)
    t1 = info.t_last if args.t_to is None else float(args.t_to)
    check_time("--from", t0, info)
    check_time("--to", t1, info)
    if not t1 > t0:
        raise ParameterError("--to", f"{t1:g}", f"must be after --from ({t0:g} s)")
    times = frame_times(t0, t1, args.fps)
    if len(times) == 0:
        raise ParameterError("--fps", f"{args.fps:g}", f"gives no frame from {t0:g} to {t1:g} s "
                                                       "(round((T1 - T0) fps) = 0)")
    video = Path(args.video)
    check_output_file(video, (".mp4", ".gif"), key="--video")
    check_video_output(video, size)
    with _renderer(args, size) as opengl:
        rp = Replay(info.path, renderer=opengl)
        for n in rp.notices:
            notice(n)
        if info.rate_hz and args.fps > info.rate_hz * (1 + 1e-9):
            notice(f"--fps {args.fps:g} is above the run's state rate {info.rate_hz:g} Hz: frames repeat states")
        if video.is_file():
            notice(f"replacing {video}")
        frames = rp.frames(times, view=view, wheel=wheel, size=size, zoom=args.zoom, magnify=args.magnify)
        write_video(video, frames, size, args.fps, len(times), progress=not args.no_progress, check=check)
    print(f"wrote {video} ({len(times)} frames, t = {t0:g} .. {times[-1]:g} s at {args.fps:g} fps){_with(opengl)}")
    return 0
