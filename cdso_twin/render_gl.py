"""Exudyn's OpenGL renderer as a frame source, headless: a child process under a virtual X server.

``cdso-twin render ... --renderer opengl`` (or ``auto``) draws the pictures of cdso_twin.scene3d
with Exudyn's OpenGL renderer instead of its raytracer: the same frames (the same camera, the same
visible geometry, the overlap of their non-background pixels 0.986-0.999 by view at 960 x 540; the
shading differs), a whole frame in 0.21-0.27 s on one core (0.09 s the close-up) against the
raytracer's 0.23-0.35 s (0.57 s) (docs/render.md, bench/bench_render.py).
:class:`OpenGLRenderer` starts an Xvfb of its own and a persistent child Python process drawing
in it; :meth:`OpenGLRenderer.image` sends it a posed scene and a camera (RigScene.posed,
RigScene.camera) and gets the picture back. Decisions and their reasons:

- **A child process.** ``SC.renderer.Start()`` without a display aborts the whole process (a C++
  ``terminate``), so the renderer runs in a process of its own, which can crash without taking
  the caller with it: a crashed (or hung) child is restarted once, with its X server, and the
  frame drawn again; a second failure is an error (:class:`OpenGLFailed`).
- **A mirror of the scene.** The child builds the same visual Exudyn system as RigScene (one
  builder, :func:`build_visual_system`, from the scene's graphics sent once); per frame it gets
  the coordinates of the visual bodies, the graphics drawn per frame (arrows, springs, load
  cells), the bodies shown and the renderState of the camera. The plant and its contacts stay in
  the caller: the child imports exudyn and numpy only.
- **Its own Xvfb** (``Xvfb -displayfd``: the server picks a free display number itself, no race
  with another one), ``-terminate``: the server ends when its last client has gone, so a child
  that dies, even killed, takes its server with it; the child holds a connection of its own to
  the display (libX11) so that the renderer can be stopped and started again in it (another frame
  size) without the server ending. The screen is at least the frame size (Exudyn limits its
  window to the screen; outside the screen an X window has no pixels); a larger frame restarts
  the server with a larger screen. Both processes run in a session of their own (a Ctrl-C in
  the terminal reaches the caller only, which stops them) and are stopped by :meth:`close`, by
  the garbage collector or at exit.
- **The camera as the raytracer's.** Exudyn 1.13.6's OpenGL renderer maps the renderState as its
  raytracer does: model rotation ``modelRotation``, translation ``centerPoint`` with its z set to
  0, orthographic, half height ``zoom``, half width ``zoom`` x width / height, depth range
  +-2 ``openGL.zMaxSceneFactor`` ``maxSceneSize`` (+-80 m here). Set per frame with ``SetState``
  it gives the raytracer's frame, whatever the frames before, with one setting more: the
  renderer clears its depth buffer only when its overlay pass (computation info, coordinate
  system) has re-enabled depth writes; without an overlay each frame is depth-tested against the
  depth of the frame before, and whatever lies behind an earlier frame's surfaces is lost (what
  looked like near/far planes and a camera depending on the earlier states). The child keeps the
  computation info on, drawn in a fully transparent text colour: nothing of it shows.
- **Drawn on request, in the child's main thread** (``useMultiThreadedRendering = False``): the
  renderer's own thread would redraw the scene all the time, half a core while idle, which on one
  core is taken from the caller (its raytracer twice as slow beside an idle OpenGL child).
- **Redrawn until settled**: a frame is redrawn until two consecutive images are equal; in
  practice the first two already are.
"""

from __future__ import annotations

import os
import pickle
import select
import shutil
import subprocess
import sys
import tempfile
import time
import weakref
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from .params import ParameterError

#: the renderers of ``cdso-twin render --renderer`` (auto: opengl where Xvfb and OpenGL work, else raytracer)
RENDERERS = ("raytracer", "opengl", "auto")
#: the virtual X server's executable (looked for on PATH)
XVFB = "Xvfb"
#: smallest screen of the X server (pixels), and the margin around the largest frame
SCREEN_MIN = (1920, 1080)
SCREEN_MARGIN = 64
#: seconds for the X server to take connections, for the child to start its renderer, for a frame
XVFB_TIMEOUT_S = 20.0
START_TIMEOUT_S = 90.0
FRAME_TIMEOUT_S = 120.0
#: redraws of a frame at most, until two consecutive images are equal
SETTLE_REDRAWS = 6

_PACKAGE_ROOT = str(Path(__file__).resolve().parent.parent)


class OpenGLUnavailable(ParameterError):
    """``--renderer opengl`` where no virtual X server or no OpenGL works (a user error: exit 2)."""

    def __init__(self, reason: str, hint: str = ""):
        #: why, without the advice
        self.why = reason
        super().__init__("--renderer", "opengl", f"{reason}{hint}; use --renderer raytracer (or auto)")


class OpenGLFailed(OSError):
    """The OpenGL child failed while drawing, also after one restart."""


# ------------------------------------------------------------------------------- shared by both renderers


def view_settings(vs, size) -> None:
    """The visualization settings of a picture of the rig, for both renderers: the window size,
    no overlay of Exudyn's (texts, coordinate systems, nodes, markers, loads, connectors), no zoom
    to the scene (the camera is set)."""
    vs.view0.window.renderWindowSize = [int(size[0]), int(size[1])]
    vs.view0.scene.drawWorldBasis = False
    vs.view0.scene.drawCoordinateSystem = False
    vs.view0.window.showComputationInfo = False
    vs.general.showSolverInformation = False
    vs.general.showSolutionInformation = False
    vs.general.showSolverTime = False
    vs.general.renderWindowString = ""
    vs.general.autoFitScene = False
    vs.connectors.show = False
    vs.nodes.show = False
    vs.markers.show = False
    vs.loads.show = False


def build_visual_system(exu, mbs, bodies: list, floor: list, dynamic) -> list[int]:
    """The visual system of the rig's picture in ``mbs``: one rigid body (node with 6
    coordinates) per graphics list of ``bodies``, the ground with ``floor`` and the graphics user
    function ``dynamic`` (mbs, item) -> graphics drawn per frame; assembled. Returns the bodies'
    object numbers. Used by cdso_twin.scene3d.RigScene and by the OpenGL child, so that both
    draw the same system."""
    from exudyn.utilities import (
        InertiaCuboid,
        NodeRigidBodyRotVecLG,
        ObjectGround,
        ObjectRigidBody,
        VObjectGround,
        VObjectRigidBody,
    )
    inertia = InertiaCuboid(1000.0, [1.0, 1.0, 1.0])
    objects = []
    for g in bodies:
        n = mbs.AddNode(NodeRigidBodyRotVecLG(referenceCoordinates=[0.0] * 6))
        objects.append(mbs.AddObject(ObjectRigidBody(
            nodeNumber=n, mass=inertia.mass, inertia=inertia.GetInertia6D(),
            visualization=VObjectRigidBody(graphicsData=g))))
    mbs.AddObject(ObjectGround(visualization=VObjectGround(graphicsData=floor, graphicsDataUserFunction=dynamic)))
    mbs.Assemble()
    return objects


# ------------------------------------------------------------------------------- the caller's side


def _screen_for(size) -> tuple[int, int]:
    return (max(SCREEN_MIN[0], int(size[0]) + SCREEN_MARGIN), max(SCREEN_MIN[1], int(size[1]) + SCREEN_MARGIN))


def _tail(log) -> str:
    """The last meaningful line of a child's log file (for an error message)."""
    if log is None:
        return ""
    try:
        log.flush()
        log.seek(0)
        lines = [ln.strip() for ln in log.read().decode("utf-8", "replace").splitlines() if ln.strip()]
    except (OSError, ValueError):
        return ""
    noise = ("_XSERVTrans", "The XKEYBOARD", "Errors from xkbcomp", "> ", "Warning:", "terminate called")
    lines = [ln for ln in lines if not ln.startswith(noise)] or lines
    errors = [ln for ln in lines if "error" in ln.lower() or "fail" in ln.lower()]
    return (errors or lines or [""])[-1][:200]


def _stop(procs: dict) -> None:
    """Stop the child, then its X server (the finalizer's work: no reference to the renderer)."""
    conn = procs.pop("conn", None)
    child = procs.pop("child", None)
    if conn is not None and child is not None and child.poll() is None:
        try:
            conn.send(("quit", None))
        except (OSError, ValueError):
            pass
    for c in (conn, procs.pop("recv", None)):
        if c is not None:
            try:
                c.close()
            except OSError:
                pass
    for key, grace in (("child", 5.0), ("xvfb", 3.0)):
        p = child if key == "child" else procs.pop("xvfb", None)
        if p is None:
            continue
        try:
            p.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            p.terminate()
            try:
                p.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    for key in ("child_log", "xvfb_log"):
        f = procs.pop(key, None)
        if f is not None:
            f.close()


class OpenGLRenderer:
    """Exudyn's OpenGL renderer in a child process under an Xvfb of its own (module docstring).
    Started at construction (:class:`OpenGLUnavailable` if Xvfb or OpenGL does not work), with a
    screen for frames up to ``size``; :meth:`image` draws a posed cdso_twin.scene3d.RigScene;
    :meth:`close` (or the end of a ``with`` block, the garbage collector, the exit) stops the
    child and its X server."""

    def __init__(self, size=(960, 540)) -> None:
        self.screen = _screen_for(size)
        self._procs: dict[str, Any] = {}
        self._finalizer = weakref.finalize(self, _stop, self._procs)
        self._scene: weakref.ref | None = None
        #: frames drawn, restarts of the child after a failure, the redraws of the last frame
        self.frames = 0
        self.restarts = 0
        self.redraws = 0
        self.start()

    # ---- processes ----------------------------------------------------------------------------
    @property
    def pids(self) -> tuple[int, int]:
        """(child, X server) process ids (0: not running)."""
        c, x = self._procs.get("child"), self._procs.get("xvfb")
        return (c.pid if c is not None else 0, x.pid if x is not None else 0)

    def start(self) -> None:
        """Start the X server and the child (after stopping any); OpenGLUnavailable if it fails."""
        _stop(self._procs)
        self._scene = None
        try:
            display = self._start_xvfb()
            self._start_child(display)
        except BaseException:
            _stop(self._procs)
            raise

    def _start_xvfb(self) -> int:
        exe = shutil.which(XVFB)
        if exe is None:
            raise OpenGLUnavailable("no virtual X server: Xvfb is not on PATH",
                                    " (Debian, Ubuntu: apt-get install xvfb)")
        log = self._procs["xvfb_log"] = tempfile.TemporaryFile(prefix="cdso_twin_xvfb_")
        r, w = os.pipe()
        try:
            self._procs["xvfb"] = subprocess.Popen(
                [exe, "-displayfd", str(w), "-screen", "0", f"{self.screen[0]}x{self.screen[1]}x24",
                 "-nolisten", "tcp", "-dpi", "96", "-terminate"],
                pass_fds=(w,), stdin=subprocess.DEVNULL, stdout=log, stderr=log, start_new_session=True)
        except OSError as exc:
            os.close(r)
            raise OpenGLUnavailable(f"Xvfb did not start ({exc.strerror or exc})") from None
        finally:
            os.close(w)
        text = b""
        deadline = time.monotonic() + XVFB_TIMEOUT_S
        try:
            while not text.endswith(b"\n"):
                left = deadline - time.monotonic()
                if left <= 0 or not select.select([r], [], [], left)[0]:
                    raise OpenGLUnavailable(f"Xvfb did not take connections within {XVFB_TIMEOUT_S:g} s")
                chunk = os.read(r, 64)
                if not chunk:                                  # Xvfb ended
                    why = _tail(log) or f"exit code {self._procs['xvfb'].wait()}"
                    raise OpenGLUnavailable(f"Xvfb did not start ({why})")
                text += chunk
        finally:
            os.close(r)
        return int(text)

    def _start_child(self, display: int) -> None:
        log = self._procs["child_log"] = tempfile.TemporaryFile(prefix="cdso_twin_gl_")
        r1, w1 = os.pipe()            # caller -> child
        r2, w2 = os.pipe()            # child -> caller
        env = dict(os.environ, DISPLAY=f":{display}")
        env["PYTHONPATH"] = os.pathsep.join(p for p in (_PACKAGE_ROOT, env.get("PYTHONPATH", "")) if p)
        try:
            self._procs["child"] = subprocess.Popen(
                [sys.executable, "-P", "-c", "import sys; from cdso_twin.render_gl import child_main; "
                                       "child_main(sys.argv[1:])", str(r1), str(w2)],
                pass_fds=(r1, w2), env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                start_new_session=True)
        except OSError as exc:
            for fd in (r1, w1, r2, w2):
                os.close(fd)
            raise OpenGLUnavailable(f"the OpenGL process did not start ({exc.strerror or exc})") from None
        os.close(r1)
        os.close(w2)
        self._procs["conn"] = Connection(w1, readable=False)
        self._procs["recv"] = Connection(r2, writable=False)
        try:
            kind, info = self._reply(START_TIMEOUT_S)
        except OpenGLFailed as exc:
            raise OpenGLUnavailable(f"OpenGL did not start under Xvfb ({exc})") from None
        if kind != "ready":
            raise OpenGLUnavailable(f"OpenGL did not start under Xvfb ({info})")

    def _reply(self, timeout: float):
        """The child's next message; OpenGLFailed if it ended, failed or took longer than timeout."""
        recv, child = self._procs.get("recv"), self._procs.get("child")
        if recv is None or child is None:
            raise OpenGLFailed("the OpenGL process is not running")
        try:
            if not recv.poll(timeout):
                child.kill()
                raise OpenGLFailed(f"the OpenGL process gave no answer within {timeout:g} s")
            msg = recv.recv()
        except (EOFError, OSError, pickle.UnpicklingError):
            code = child.wait()
            raise OpenGLFailed(_tail(self._procs.get("child_log")) or f"the OpenGL process ended "
                                                                      f"(exit code {code})") from None
        if msg[0] == "error":
            raise OpenGLFailed(str(msg[1]))
        return msg

    def _send(self, msg) -> None:
        conn = self._procs.get("conn")
        if conn is None:
            raise OpenGLFailed("the OpenGL process is not running")
        try:
            conn.send(msg)
        except (OSError, ValueError):
            raise OpenGLFailed(_tail(self._procs.get("child_log")) or "the OpenGL process ended") from None

    def close(self) -> None:
        """Stop the child and its X server (again: nothing)."""
        _stop(self._procs)
        self._scene = None

    def __enter__(self) -> OpenGLRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- frames -------------------------------------------------------------------------------
    def image(self, scene, camera: dict) -> np.ndarray:
        """The picture of ``scene`` (a posed cdso_twin.scene3d.RigScene) with ``camera``
        (RigScene.camera): an (h, w, 3) uint8 array. A failed child is restarted once."""
        size = tuple(int(v) for v in camera["size"])
        if size[0] + SCREEN_MARGIN > self.screen[0] or size[1] + SCREEN_MARGIN > self.screen[1]:
            self.screen = _screen_for((max(size[0], self.screen[0]), max(size[1], self.screen[1])))
            self.start()
        posed = scene.posed()
        frame = {"q": np.asarray(posed["q"], dtype=float), "dynamic": posed["dynamic"],
                 "shows": list(camera["shows"]), "state": camera["state"], "size": size}
        for attempt in (0, 1):
            try:
                if self._procs.get("child") is None:
                    self.start()
                if self._scene is None or self._scene() is not scene:
                    self._send(("scene", scene.graphics()))
                    self._reply(START_TIMEOUT_S)
                    self._scene = weakref.ref(scene)
                self._send(("frame", frame))
                _, (img, self.redraws) = self._reply(FRAME_TIMEOUT_S)
                self.frames += 1
                return img
            except (OpenGLFailed, OpenGLUnavailable) as exc:
                _stop(self._procs)
                self._scene = None
                if attempt == 1:
                    raise OpenGLFailed(f"the OpenGL renderer failed twice: {' '.join(str(exc).split())}") from None
                self.restarts += 1
            except BaseException:               # a Ctrl-C within a message: the pipe is out of step
                _stop(self._procs)
                self._scene = None
                raise
        raise AssertionError("unreachable")


def open_renderer(choice: str, size=(960, 540)) -> tuple[OpenGLRenderer | None, str]:
    """The frame source of ``--renderer choice``: (OpenGLRenderer or None for the raytracer, a
    notice: why ``auto`` fell back to the raytracer, else ''). OpenGLUnavailable for ``opengl``
    where it does not work; ValueError for an unknown choice."""
    if choice not in RENDERERS:
        raise ValueError(f"unknown renderer {choice!r} (choose from {', '.join(RENDERERS)})")
    if choice == "raytracer":
        return None, ""
    try:
        return OpenGLRenderer(size), ""
    except OpenGLUnavailable as exc:
        if choice == "opengl":
            raise
        return None, f"--renderer auto: OpenGL is not available ({exc.why}): drawing with the raytracer"


# ------------------------------------------------------------------------------- the child's side


def _x_keeper():
    """A connection of the child's own to the X display: with -terminate the server ends when its
    last client goes, and the renderer's Stop (before a Start at another size) would be that."""
    import ctypes
    import ctypes.util
    try:
        lib = ctypes.CDLL(ctypes.util.find_library("X11") or "libX11.so.6")
        lib.XOpenDisplay.restype = ctypes.c_void_p
        lib.XOpenDisplay.argtypes = [ctypes.c_char_p]
        return lib.XOpenDisplay(None)
    except OSError:
        return None


class _Mirror:
    """The child's copy of a RigScene's visual system and its running renderer."""

    def __init__(self, exu, graphics: dict) -> None:
        self.exu = exu
        self.SC = exu.SystemContainer()
        self.mbs = self.SC.AddSystem()
        self.dynamic: list = []
        self.objects = build_visual_system(exu, self.mbs, graphics["bodies"], graphics["floor"],
                                           lambda mbs, item: self.dynamic)
        self.shows = [True] * len(self.objects)
        self.size: tuple[int, int] | None = None

    def start(self, size: tuple[int, int]) -> None:
        self.stop()
        vs = self.SC.visualizationSettings
        view_settings(vs, size)
        vs.general.showHelpOnStartup = 0
        # drawn in this thread when asked: the renderer's own thread would redraw all the time
        # (half a core, idle), taking the time of the caller's process on one core
        vs.general.useMultiThreadedRendering = False
        # the overlay pass re-enables depth writes, so that the next frame's clear clears the depth
        # buffer (module docstring); its texts drawn fully transparent
        vs.view0.window.showComputationInfo = True
        vs.general.textColor = [1.0, 1.0, 1.0, 0.0]
        if not self.SC.renderer.Start():
            raise RuntimeError("SC.renderer.Start() failed")
        self.size = size

    def stop(self) -> None:
        if self.size is not None:
            self.SC.renderer.Stop()
            self.size = None

    def frame(self, q, dynamic, shows, state, size) -> tuple[np.ndarray, int]:
        exu, mbs = self.exu, self.mbs
        if tuple(size) != self.size:
            self.start(tuple(size))
        self.dynamic = list(dynamic)
        for obj, (old, new) in zip(self.objects, zip(self.shows, shows)):
            if old != new:
                mbs.SetObjectParameter(obj, "Vshow", bool(new))
        self.shows = list(shows)
        for cfg in (exu.ConfigurationType.Current, exu.ConfigurationType.Visualization):
            mbs.systemData.SetODE2Coordinates(np.asarray(q, dtype=float).tolist(), cfg)
        mbs.SendRedrawSignal()
        self.SC.renderer.SetState(state)
        img = np.asarray(self.SC.renderer.RedrawAndGetImage())[..., :3].copy()
        for n in range(2, SETTLE_REDRAWS + 1):
            again = np.asarray(self.SC.renderer.RedrawAndGetImage())[..., :3].copy()
            if np.array_equal(again, img):
                return img, n
            img = again
        return img, SETTLE_REDRAWS


def _probe(exu) -> None:
    """A tiny scene drawn once: the renderer starts and draws under this display."""
    from exudyn.utilities import ObjectGround, VObjectGround
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    mbs.AddObject(ObjectGround(visualization=VObjectGround(
        graphicsData=[exu.graphics.Brick([0, 0, 0], [1, 1, 1], [1, 0, 0, 1])])))
    mbs.Assemble()
    vs = SC.visualizationSettings
    view_settings(vs, (64, 48))
    vs.general.showHelpOnStartup = 0
    vs.general.useMultiThreadedRendering = False
    vs.view0.window.showComputationInfo = True
    vs.general.textColor = [1.0, 1.0, 1.0, 0.0]
    if not SC.renderer.Start():
        raise RuntimeError("SC.renderer.Start() failed")
    try:
        SC.renderer.SetState({"centerPoint": [0.0, 0.0, 0.0], "maxSceneSize": 2.0, "zoom": 1.0})
        img = np.asarray(SC.renderer.RedrawAndGetImage())
        if img.ndim != 3 or not np.any(img[..., :3] != 255):
            raise RuntimeError("the renderer drew nothing")
    finally:
        SC.renderer.Stop()


def child_main(argv: list[str]) -> None:
    """The OpenGL child: reads (kind, data) messages from fd argv[0], answers on fd argv[1]:
    a first ('ready', info) or ('error', reason); then per ('scene', RigScene.graphics()) an
    ('ok', None), per ('frame', {q, dynamic, shows, state, size}) an ('image', (array, redraws));
    ('quit', None) or the end of the pipe ends it."""
    recv = Connection(int(argv[0]), writable=False)
    send = Connection(int(argv[1]), readable=False)
    keeper = _x_keeper()
    mirror: _Mirror | None = None
    try:
        import exudyn as exu
        _probe(exu)
    except Exception as exc:                               # noqa: BLE001 (reported to the caller)
        send.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    send.send(("ready", {"exudyn": exu.__version__, "x_keeper": bool(keeper)}))
    try:
        while True:
            try:
                kind, data = recv.recv()
            except (EOFError, OSError):
                break
            if kind == "quit":
                break
            try:
                if kind == "scene":
                    if mirror is not None:
                        mirror.stop()
                    mirror = _Mirror(exu, data)
                    send.send(("ok", None))
                elif kind == "frame":
                    if mirror is None:
                        raise RuntimeError("a frame before its scene")
                    send.send(("image", mirror.frame(**data)))
                else:
                    raise RuntimeError(f"unknown message {kind!r}")
            except Exception as exc:                       # noqa: BLE001 (reported to the caller)
                send.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        if mirror is not None:
            mirror.stop()

