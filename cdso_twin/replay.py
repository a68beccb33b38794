"""Replaying a run file offscreen: pictures and videos of its recorded states.

``cdso-twin render RUN.h5`` (cdso_twin.render) uses :class:`Replay`: the 3D plant is rebuilt
from the scenario and parameters embedded in the run file (``cdso_twin.api.open_run``), put into
the recorded state nearest to each requested time (:func:`cdso_twin.states.set_state`, which
re-evaluates the contacts there) and drawn by the visual scene of cdso_twin.scene3d with the
run's signals in the overlay, by Exudyn's raytracer or, with ``renderer="opengl"``, by its
OpenGL renderer under a virtual X server (cdso_twin.render_gl: the same frames). Decisions and
their reasons:

- **The nearest recorded state, no interpolation** (:meth:`cdso_twin.states.RunStates.nearest`):
  the wheelsets' rotation vectors turn by about a radian between two rows at 50 Hz, and the
  contact forces of an interpolated state would be those of a state the solver never reached.
  A picture says the time of the state it shows; a video at a frame rate above the state rate
  repeats states (a notice says so).
- **Frames at T0 + k / fps, k = 0 .. round((T1 - T0) fps) - 1**: a video from T0 to T1 has
  round((T1 - T0) fps) frames, each lasting 1 / fps.
- **The run file is checked before anything is built**: an HDF5 run file of a multibody plant,
  with ``/states``, the times within them; then the output path (cdso_twin.paths). Each is a
  one-line user error (cdso_twin.params.ParameterError, exit code 2) and nothing is written.
- **Written atomically**: a picture or a video goes to ``<name>.tmp.<suffix>`` and is renamed when
  complete; a Ctrl-C or an error leaves no file.
- **MP4 through imageio-ffmpeg** (it ships its own ffmpeg binary: nothing to install besides the
  wheel; an optional dependency, extra ``video``), H.264 in yuv420p, which needs an even width
  and height, x264 preset ``veryfast`` (0.03 s a 960 x 540 frame on one core, against 0.13 s for
  the default ``medium``: the raytracer, not the encoder, should set the pace); **GIF through
  Pillow** (matplotlib's dependency: always there) when the output ends in ``.gif``.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .params import ParameterError

#: suffixes of a run file given to ``render`` (anything else is a scenario)
RUN_SUFFIXES = (".h5", ".hdf5", ".nc")
#: suffixes of a video
VIDEO_SUFFIXES = (".mp4", ".gif")
#: largest frame rate accepted (frames per second)
FPS_MAX = 240.0


def is_run_file(path: str | Path) -> bool:
    """A run file rather than a scenario: by its suffix, or an existing file that is HDF5."""
    p = Path(path)
    if p.suffix.lower() in RUN_SUFFIXES:
        return True
    if p.suffix.lower() == ".toml" or not p.is_file():
        return False
    try:
        with open(p, "rb") as f:
            return f.read(8) == b"\x89HDF\r\n\x1a\n"
    except OSError:
        return False


@dataclass(frozen=True)
class RunFileInfo:
    """What :func:`check_run_file` found: the plant, the recorded states' times and rate."""

    path: Path
    plant: str
    t_first: float
    t_last: float
    rate_hz: float
    n_states: int


def check_run_file(path: str | Path) -> RunFileInfo:
    """Check that ``path`` is a run file that can be replayed (a multibody plant's, with states);
    ParameterError naming the file otherwise. Reads only attributes and the states' times."""
    import h5py

    from .plant import REGISTRY

    p = Path(path)
    src = str(p)
    if not p.exists():
        raise ParameterError(src, "", "no such file")
    if not p.is_file():
        raise ParameterError(src, "", "is not a file (render takes a scenario .toml or a run file .h5)")
    try:
        ok = h5py.is_hdf5(p)
    except OSError as exc:
        raise ParameterError(src, "", f"cannot read file ({exc.strerror or exc})") from None
    if not ok:
        raise ParameterError(src, "", "not an HDF5 file (render takes a scenario .toml or a run file .h5)")
    try:
        with h5py.File(p, "r") as f:
            if not ("signals" in f and isinstance(f["signals"], h5py.Group) and "parameters" in f.attrs):
                raise ParameterError(src, "", "not a cdso_twin run file (no /signals or no parameters)")
            plant = f.attrs.get("plant", "")
            plant = plant.decode() if isinstance(plant, bytes) else str(plant)
            entry = REGISTRY.get(plant)
            if entry is None or not entry.multibody:
                raise ParameterError(src, "", f"a run of the {plant or 'unknown'} plant, which has no bodies on the "
                                              "rig to show: render replays runs of the 3d plant")
            from .states import STATES_GROUP
            g = f.get(STATES_GROUP)
            if g is None or "time" not in g or len(g["time"]) == 0:
                raise ParameterError(src, "", "no recorded states (/states): run it with output.state_rate_hz > 0 "
                                              "(the default, 50 Hz) to replay it")
            t = np.asarray(g["time"][()], dtype=float)
            rate = float(g.attrs.get("rate_hz", 0.0))
    except OSError as exc:
        raise ParameterError(src, "", f"cannot read the HDF5 file ({' '.join(str(exc).split())})") from None
    return RunFileInfo(p, plant, float(t[0]), float(t[-1]), rate, len(t))


def frame_times(t0: float, t1: float, fps: float) -> np.ndarray:
    """The times of a video's frames: T0 + k / fps for k = 0 .. round((T1 - T0) fps) - 1."""
    n = int(round((t1 - t0) * fps))
    return t0 + np.arange(n) / fps


def check_time(key: str, t: float, info: RunFileInfo) -> None:
    """A time within the recorded states (to a microsecond), else ParameterError naming ``key``."""
    if not math.isfinite(t):
        raise ParameterError(key, f"{t:g}", "must be a finite time (s)")
    if t < info.t_first - 1e-6 or t > info.t_last + 1e-6:
        raise ParameterError(key, f"{t:g}", f"outside the run's recorded states, t = {info.t_first:g} .. "
                                            f"{info.t_last:g} s")


class Replay:
    """A run file ready to be drawn: its RunResult (``res``), the 3D plant rebuilt from its
    parameters (``plant``) and the visual scene (``scene``). ``threads``: raytracer threads.
    ``renderer``: 'raytracer' (default), 'opengl' (Exudyn's OpenGL renderer under a virtual X
    server, cdso_twin.render_gl: OpenGLUnavailable where it does not work), 'auto' (opengl where
    it works, else the raytracer, with a notice in ``notices``), or an OpenGLRenderer of the
    caller's (which the caller closes). :meth:`close` (or the end of a ``with`` block) stops an
    OpenGL renderer the Replay started."""

    def __init__(self, path: str | Path, threads: int | None = None, renderer="raytracer"):
        from .api import open_run
        from .plant import make_plant
        from .render_gl import OpenGLRenderer, open_renderer
        from .scene3d import RigScene
        from .states import model_coordinates

        self.path = Path(path)
        self.opengl: OpenGLRenderer | None
        self.opengl, why = open_renderer(renderer) if isinstance(renderer, str) else (renderer, "")
        self._owns_renderer = isinstance(renderer, str)
        try:
            with warnings.catch_warnings(record=True) as caught:   # a run file of an earlier version:
                warnings.simplefilter("always")                    # its notices, said by the caller
                self.res = open_run(self.path)
            self.notices = [str(w.message) for w in caught] + ([why] if why else [])
            if self.res.states is None or len(self.res.states) == 0:
                raise ParameterError(str(self.path), "", "no recorded states (/states): run it with "
                                                         "output.state_rate_hz > 0 to replay it")
            self.states = self.res.states
            self.plant = make_plant(self.res.scenario, self.res.plant)
            n = model_coordinates(self.plant)
            if n != self.states.n_coordinates:
                raise ParameterError(str(self.path), "", f"its states have {self.states.n_coordinates} coordinates, "
                                                         f"the model rebuilt from its parameters {n}: recorded by "
                                                         "another version of cdso_twin's 3D plant, it cannot be "
                                                         "replayed by this one")
            self.scene = RigScene(self.plant, threads, self.opengl)
        except BaseException:
            self.close()
            raise
        self.title = f"{self.res.scenario.name} ({self.path.name})"

    @property
    def renderer(self) -> str:
        """The renderer that draws the frames: 'opengl' or 'raytracer'."""
        return "raytracer" if self.opengl is None else "opengl"

    def close(self) -> None:
        """Stop the OpenGL renderer this Replay started (none: nothing)."""
        if self.opengl is not None and self._owns_renderer:
            self.opengl.close()

    def __enter__(self) -> Replay:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def set_time(self, t: float) -> float:
        """Put the plant into the recorded state nearest to t; returns that state's time."""
        from .states import set_state
        return set_state(self.plant, self.states, self.states.nearest(t))

    def frame(self, t: float, view: str = "iso", wheel: int = -1, size=(960, 540), zoom: float | None = None,
              magnify: float = 1.0, overlay: bool = True) -> tuple[np.ndarray, float]:
        """The picture at the recorded state nearest to t: ((h, w, 3) uint8, the state's time)."""
        from .scene3d import overlay_from_signals
        ts = self.set_time(t)
        ov = overlay_from_signals(self.res.signals, ts, self.title, magnify) if overlay else None
        return self.scene.render(view, wheel, size, zoom, magnify, ov), ts

    def frames(self, times: Iterable[float], **kw) -> Iterator[np.ndarray]:
        """The pictures at each of ``times`` (keywords as :meth:`frame`)."""
        for t in times:
            yield self.frame(float(t), **kw)[0]


# ------------------------------------------------------------------------------- writing


def write_png(path: str | Path, img: np.ndarray) -> Path:
    """Write an (h, w, 3) uint8 image as PNG, atomically."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    try:
        Image.fromarray(np.ascontiguousarray(img[..., :3])).save(tmp, format="PNG")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def check_video_output(path: Path, size: tuple[int, int]) -> None:
    """The video's format can be written: an MP4 needs imageio-ffmpeg and an even width and height."""
    if path.suffix.lower() != ".mp4":
        return
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        raise ParameterError("--video", str(path), "an MP4 needs imageio-ffmpeg (pip install 'cdso_twin[video]'); "
                                                   "or write a .gif") from None
    if size[0] % 2 or size[1] % 2:
        raise ParameterError("--size", f"{size[0]}x{size[1]}", "an MP4 (H.264, yuv420p) needs an even width and "
                                                               "height")


def write_video(path: str | Path, frames: Iterable[np.ndarray], size: tuple[int, int], fps: float, n: int,
                progress: bool = True, check=None) -> Path:
    """Write ``n`` frames ((h, w, 3) uint8, ``size`` = (w, h)) as an MP4 (imageio-ffmpeg) or a GIF
    (Pillow), by the suffix, atomically; a tqdm bar if ``progress``; ``check()`` is called before
    each frame (it may raise KeyboardInterrupt)."""
    from tqdm import tqdm

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    tmp = path.with_name(path.name + ".tmp" + suffix)
    bar = tqdm(total=n, desc=path.name, unit="frame", disable=not progress, mininterval=0.5)
    try:
        if suffix == ".mp4":
            import imageio_ffmpeg
            writer = imageio_ffmpeg.write_frames(str(tmp), tuple(size), fps=fps, codec="libx264", pix_fmt_in="rgb24",
                                                 pix_fmt_out="yuv420p", macro_block_size=1, quality=7,
                                                 ffmpeg_log_level="error", output_params=["-preset", "veryfast"])
            writer.send(None)
            try:
                for img in frames:
                    if check is not None:
                        check()
                    writer.send(np.ascontiguousarray(img[..., :3]))
                    bar.update(1)
            finally:
                writer.close()
        else:
            from PIL import Image
            images = []
            for img in frames:
                if check is not None:
                    check()
                images.append(Image.fromarray(np.ascontiguousarray(img[..., :3])))
                bar.update(1)
            if not images:
                raise ValueError("no frames")
            images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                           duration=max(10, int(round(1000.0 / fps))), loop=0)
        os.replace(tmp, path)
    finally:
        bar.close()
        if tmp.exists():
            tmp.unlink()
    return path
