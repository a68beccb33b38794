"""Offscreen pictures of the 3D rig with Exudyn's software raytracer (no display, no OpenGL).

``cdso-twin render SCENARIO [--time T] [--view iso|side|front|top] [--out FILE.png]`` builds the
3D plant of the scenario, optionally runs the HIL test up to T seconds, and writes a PNG of the
rig in that state: the 8 rollers (orange), the wheelsets (blue), the bogie frames and the
translucent carbody. (Displacements of a fraction of a millimetre are invisible at the scale of
a locomotive: the pictures check the model's layout; the run file has the numbers.)

The raytracer is Exudyn's own (``SC.renderer.RedrawAndGetImage(useRaytracer=True)``, 0.2–0.6 s a
frame at 960 x 540); the OpenGL renderer would need an X server (Xvfb).
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import numpy as np

#: camera views: model rotation (applied to the model, camera looking along -z of the screen)
VIEWS = ("iso", "side", "front", "top")


def _rotation(view: str) -> np.ndarray:
    from exudyn.rigidBodyUtilities import RotationMatrixX, RotationMatrixZ
    if view == "iso":
        return RotationMatrixZ(0.5) @ RotationMatrixX(np.pi / 2 - 0.3)
    if view == "side":
        return RotationMatrixX(np.pi / 2)
    if view == "front":
        return RotationMatrixZ(np.pi / 2) @ RotationMatrixX(np.pi / 2)
    if view == "top":
        return np.eye(3)
    raise ValueError(f"unknown view '{view}' (choose from {', '.join(VIEWS)})")


def render_plant(plant, path: str | Path, view: str = "iso", size=(960, 540), zoom: float | None = None,
                 title: str = "") -> Path:
    """Write a PNG of the 3D plant in its current state; returns the path."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend is left alone

    SC = plant.SC
    vs = SC.visualizationSettings
    vs.view0.window.renderWindowSize = list(size)
    vs.view0.scene.drawWorldBasis = False
    vs.view0.scene.drawCoordinateSystem = False
    vs.connectors.show = False
    vs.nodes.show = False
    vs.markers.show = False
    vs.loads.show = False
    vs.general.showSolverInformation = False
    vs.general.showComputationInfo = False
    vs.general.renderWindowString = "cdso_twin"
    SC.renderer.ResetState()
    centre = [0.0, 0.0, 0.9]
    SC.renderer.SetState({"centerPoint": centre, "rotationCenterPoint": centre, "maxSceneSize": 20.0,
                          "zoom": zoom if zoom is not None else (2.6 if view == "front" else 6.0),
                          "modelRotation": _rotation(view).tolist()})
    img = SC.renderer.RedrawAndGetImage(useRaytracer=True)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    fig = Figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(img)
    ax.axis("off")
    if title:
        ax.text(0.5, 0.97, title, transform=ax.transAxes, ha="center", va="top", fontsize=10)
    fig.savefig(tmp, dpi=100)
    os.replace(tmp, path)
    return path


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("render", help="offscreen picture (PNG) of the 3D rig, optionally during a test",
                          description="Offscreen picture (PNG) of the 3D rig of a scenario, settled or at a "
                                      "time of the test. Options and output path are checked before the "
                                      "model is built. Exit codes: 0 written, 2 user error (nothing "
                                      "written), 130 interrupted (nothing written).")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--time", type=float, default=0.0,
                   help="run the HIL test up to this time (s) first; 0: the settled rig before the test")
    p.add_argument("--view", default="iso", choices=VIEWS, help="camera view, default iso")
    p.add_argument("--size", default="960x540",
                   help="image size WIDTHxHEIGHT in pixels (16..4096 each), default 960x540")
    p.add_argument("--zoom", type=float, default=None,
                   help="half height of the view (m, > 0), default 6 (2.6 for --view front)")
    p.add_argument("--out", help="PNG file (default results/<scenario name>_rig_<view>.png)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario or parameter key, as for run")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from .hil import HILLoop
    from .params import ParameterError
    from .paths import check_output_file, default_output
    from .plant import PLANT_3D
    from .scenario import load_scenario

    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
        if not (16 <= w <= 4096 and 16 <= h <= 4096):
            raise ValueError
    except ValueError:
        raise ParameterError("--size", args.size, "expected WIDTHxHEIGHT, each 16..4096 pixels") from None
    if not math.isfinite(args.time) or args.time < 0:
        raise ParameterError("--time", f"{args.time:g}", "must be a finite time >= 0 s")
    if args.zoom is not None and not (math.isfinite(args.zoom) and args.zoom > 0):
        raise ParameterError("--zoom", f"{args.zoom:g}", "must be > 0 m (the half height of the view)")
    sets = list(args.set) + ([f"test.max_time_s={args.time}"] if args.time > 0 else [])
    sc = load_scenario(args.scenario, sets)
    out = Path(args.out) if args.out else default_output("results", f"{sc.name}_rig_{args.view}", ".png",
                                                         sc.path)
    check_output_file(out, (".png",))                # before the (possibly long) run
    loop = HILLoop(sc, plant=PLANT_3D)
    if args.time > 0:
        res = loop.run(progress=False)           # stops at --time (status "failed": not at standstill)
        if res.status == "interrupted":          # Ctrl-C: no picture
            raise KeyboardInterrupt
    else:
        loop.plant.settle(sc.spec.test.settle_s)
    title = f"{sc.name}, t = {args.time:g} s" if args.time > 0 else f"{sc.name}, settled before the test"
    check = getattr(args, "interrupt_check", None)
    if check is not None:
        check()                                  # a Ctrl-C during the settling: no picture
    if out.is_file():
        from .cli import notice
        notice(f"replacing {out}")
    render_plant(loop.plant, out, args.view, (w, h), args.zoom, title)
    print(f"wrote {out}")
    return 0
