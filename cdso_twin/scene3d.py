"""The picture of the 3D rig: a visual scene of its own, posed from the 3D plant's state.

:class:`RigScene` builds an Exudyn ``SystemContainer`` of visual-only bodies (nothing is ever
solved in it) and poses them from a :class:`cdso_twin.rig3d.Rig3DPlant` in its current state;
:meth:`RigScene.image` renders it offscreen, with Exudyn's raytracer or, given an OpenGL frame
source (cdso_twin.render_gl), with its OpenGL renderer in a child process: the same camera
(:meth:`RigScene.camera`) for both. Decisions and their reasons:

- **A scene apart from the simulation model.** The plant's own Exudyn system keeps its plain
  graphics and its cost; the pictures can show what the solver never needs (revolved profiles,
  springs, load cells, force arrows) without a triangle more in the model that runs the test.
- **Posed from the plant's nodes** (``mbs.GetNodeOutput``: position and rotation matrix of each
  body node, the three coordinates of each roller) and from its re-evaluated contacts
  (``plant.diag``, ``plant.res``): the same scene is posed from a live plant during a run and
  from a plant put into a recorded state (:func:`cdso_twin.states.set_state`), so both give the
  same picture.
- **Meshes on bodies, the rest drawn per frame.** Wheelsets, bogie frames, carbody and rollers
  are rigid bodies whose graphics are converted once; each frame only sets their coordinates
  (configuration Visualization). The springs, load cells and force arrows change shape every
  frame: a ground object's graphics user function returns them (a few hundred triangles).
- **Profiles revolved.** Each wheel is its pair's wheel profile (S1002 by default) revolved
  about the axle at the pair's rolling radius, each roller its pair's roller profile (the rail
  head canted by the laying angle) revolved about the roller axis: the close-up view
  (``wheel N``) shows the contact geometry the contact kernel sees.
- **Magnified displacements** (``magnify``): every body is drawn at nominal + magnify x
  (pose - nominal); the nominal pose is the body's reference pose with the vehicle centred on
  the roller crowns (the scenario's x_disp, y_disp undone), so an offset from the rig's centre
  line is magnified too. Rotations are magnified as rotation vectors, without the wheelsets'
  and rollers' spin; the rollers' supports are magnified in x and z. Anything attached to a body
  (contact points, spring ends) moves with the body as drawn.
- **Contact forces as arrows on the wheel.** Per contact point (``DIAG_NAMES``): the tangential
  (creep) force on the wheel, T_long t1 + T_lat t2, from the contact point, coloured by the
  adhesion use |T| / (mu N) (green 0, yellow 0.5, red 1) and ARROW_TANGENTIAL_M long per unit of
  |T| / W (W the static wheel load); the normal force N n as an arrow ARROW_NORMAL_M long at
  N = W, beside the wheel's field-side face at the contact's height (at the contact itself it
  would be hidden inside the wheel). :attr:`RigScene.arrows` holds their geometry.
- **Springs from the plant's ``spring_lines``** (kind, body a, point on a, body b, point on b;
  bodies 0-3 wheelsets, 4-5 bogies, 6 carbody, -1 the ground, whose points are global): coil
  springs (primary, flexicoil) as helices, rods, dampers and links as thin cylinders. A plant
  without the attribute is drawn without springs.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .constants import N_ROLLERS, N_WHEELSETS
from .contact.layout import (
    D_ACTIVE,
    D_MU,
    D_N,
    D_NX,
    D_NY,
    D_NZ,
    D_T_LAT,
    D_T_LONG,
    D_U,
    D_X,
    D_Y,
    D_Z,
    I_RC,
    I_SIGMA,
    I_XC,
    I_YC,
    I_YTAPE,
    I_ZC,
    NCONT,
    ND,
)
from .contact.tangential import contact_frame
from .states import nearest_row

#: camera views (``wheel N``: a close-up of wheel N on its roller, seen from the front)
VIEWS = ("iso", "side", "front", "top")
#: half height of the view (m) by view, and for the wheel close-up
ZOOM = {"iso": 6.0, "side": 6.0, "front": 2.6, "top": 6.0}
ZOOM_WHEEL = 0.16
#: the close-up draws the springs with an end within this distance along x of its wheelset (m)
FOCUS_HALF_LENGTH_M = 1.5
#: the close-up's turn towards the wheel's field side and its pitch from above (rad)
WHEEL_YAW, WHEEL_PITCH = 0.3, 0.08
#: the wheels as the roller labels name them: wheel n (1..8) is roller n - 1, '1L' ... '4R'
WHEEL_LABELS = tuple(f"{w}{s}" for w in range(1, N_WHEELSETS + 1) for s in "LR")

#: arrow lengths (m): normal force at the static wheel load; tangential force per unit of |T| / W
ARROW_NORMAL_M = 0.4
ARROW_TANGENTIAL_M = 2.5
#: arrows in the wheel close-up are this much shorter (the view is ~27 x smaller)
ARROW_SCALE_WHEEL = 0.12
#: coil springs drawn as helices: (coil radius m, turns)
COILS = {"primary": (0.09, 5), "flexicoil": (0.16, 6)}
#: colours (RGBA)
COLORS = {
    "wheel": (0.27, 0.51, 0.71, 1.0), "axle": (0.5, 0.5, 0.5, 1.0), "axlebox": (0.25, 0.25, 0.3, 1.0),
    "roller": (1.0, 0.5, 0.0, 1.0), "shaft": (0.45, 0.45, 0.45, 1.0), "marker": (0.85, 0.1, 0.1, 1.0),
    "bogie": (0.3, 0.3, 0.33, 1.0), "carbody": (0.75, 0.1, 0.1, 0.35), "floor": (0.82, 0.82, 0.8, 1.0),
    "bearing": (0.2, 0.2, 0.25, 1.0), "load_cell": (0.1, 0.65, 0.2, 1.0), "normal": (0.15, 0.15, 0.6, 1.0),
    "primary": (0.9, 0.75, 0.0, 1.0), "flexicoil": (0.35, 0.8, 0.2, 1.0), "traction_rod": (0.05, 0.05, 0.05, 1.0),
    "traction_rod_lateral": (0.3, 0.3, 0.3, 1.0), "antiyaw": (0.55, 0.2, 0.7, 1.0), "link": (0.1, 0.3, 0.9, 1.0),
    "link_lateral": (0.1, 0.7, 0.85, 1.0), "spring": (0.5, 0.5, 0.5, 1.0),
}
#: sizes of the drawn parts (m) that are no parameters of the model
RIM_DEPTH_M = 0.07                # wheel rim below the profile
ROLLER_RIM_DEPTH_M = 0.06         # roller rim below the rail-head profile
ROLLER_SHAFT_M = 0.55             # shaft from the roller to its bearing block (outboard)
AXLEBOX_SIZE_M = (0.32, 0.22, 0.26)
BOGIE_BEAM_M = (0.2, 0.35)        # side beam width, height
FLOOR_BELOW_AXIS_M = 0.95
#: facets around a revolved wheel or roller; about 45 points of its profile (fine enough for the
#: close-up; the raytracer's time grows with the triangles where a view is full of them)
REVOLVE_TILES = 56
#: raytracer search-tree factor by view kind: the close-up is full of the wheel's and roller's
#: triangles, a finer tree is faster there and slower in the others. Measured at 960 x 540 on one
#: thread (the same pixels with every factor): 0.96 s a frame with 2, 0.76 s with 3, 0.69 s with 6,
#: 0.58 s with 8, 0.61 s with 12
SEARCH_TREE = {"wheel": 8}


@dataclass
class Arrow:
    """A force arrow of the scene: on the wheel of ``roller`` (0..7), contact ``contact``;
    ``kind`` 'tangential' or 'normal'; ``base`` and ``vector`` (m, global, as drawn);
    ``force`` the force on the wheel (N, global, 3); ``use`` the adhesion use |T| / (mu N)."""

    kind: str
    roller: int
    contact: int
    base: np.ndarray
    vector: np.ndarray
    force: np.ndarray
    use: float


def parse_view(tokens) -> tuple[str, int]:
    """(view, wheel index 0..7 or -1) from ``--view`` tokens: one of VIEWS, or 'wheel N' with N
    1..8 or a label 1L..4R. ValueError with the reason otherwise."""
    toks = [str(t) for t in (tokens if isinstance(tokens, (list, tuple)) else [tokens])]
    if len(toks) == 1 and toks[0] in VIEWS:
        return toks[0], -1
    if toks and toks[0] == "wheel":
        if len(toks) != 2:
            raise ValueError("'wheel' needs the wheel: 'wheel N' with N 1..8 or 1L..4R")
        n = toks[1].upper()
        if n in WHEEL_LABELS:
            return "wheel", WHEEL_LABELS.index(n)
        if n.isdigit() and 1 <= int(n) <= N_ROLLERS:
            return "wheel", int(n) - 1
        raise ValueError(f"no wheel {toks[1]!r}: N is 1..8 (1L, 1R, ..., 4R) or a label 1L..4R")
    raise ValueError(f"unknown view {' '.join(toks)!r} (choose from {', '.join(VIEWS)}, wheel N)")


def view_rotation(view: str, side: float = 1.0) -> np.ndarray:
    """Model rotation of a view (applied to the model, the camera looking along -z of the screen).
    ``wheel``: the front view turned by WHEEL_YAW towards the field side of the wheel (``side``
    +1 left, -1 right) and WHEEL_PITCH from above, so that the contact and the normal-force arrow
    beside the wheel's face are in sight."""
    from exudyn.rigidBodyUtilities import RotationMatrixX, RotationMatrixZ
    if view == "iso":
        return RotationMatrixZ(0.5) @ RotationMatrixX(np.pi / 2 - 0.3)
    if view == "side":
        return RotationMatrixX(np.pi / 2)
    if view == "front":
        return RotationMatrixZ(np.pi / 2) @ RotationMatrixX(np.pi / 2)
    if view == "wheel":
        return RotationMatrixZ(np.pi / 2 + side * WHEEL_YAW) @ RotationMatrixX(np.pi / 2 - WHEEL_PITCH)
    if view == "top":
        return np.eye(3)
    raise ValueError(f"unknown view '{view}' (choose from {', '.join(VIEWS)})")


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rotvec_matrix(v: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector v (Rodrigues)."""
    th = float(np.linalg.norm(v))
    if th < 1e-15:
        return np.eye(3)
    k = v / th
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(th) * K + (1.0 - math.cos(th)) * (K @ K)


def _matrix_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector of the rotation matrix R."""
    from scipy.spatial.transform import Rotation
    return np.asarray(Rotation.from_matrix(R).as_rotvec())


def _use_color(u: float) -> tuple[float, float, float, float]:
    """Adhesion use 0 green -> 0.5 yellow -> 1 red."""
    u = min(max(u, 0.0), 1.0)
    return (min(1.0, 2.0 * u), min(1.0, 2.0 * (1.0 - u)) * 0.8 + 0.1, 0.1, 1.0)


def _revolved_contour(axial: np.ndarray, radius: np.ndarray, depth: float, n: int = 45) -> list[list[float]]:
    """A closed contour (axial, radius) for SolidOfRevolution: the profile (subsampled to about n
    points, ascending along the axis) over a rim ``depth`` below its lowest point."""
    order = np.argsort(axial)
    a, r = axial[order], radius[order]
    step = max(1, len(a) // n)
    idx = np.unique(np.r_[np.arange(0, len(a), step), len(a) - 1])
    a, r = a[idx], r[idx]
    r_in = float(r.min()) - depth
    pts = [[float(a[0]), r_in]] + [[float(x), float(y)] for x, y in zip(a, r)] + [[float(a[-1]), r_in]]
    return pts + [pts[0]]


def _revolve(gr, contour: list[list[float]], color, n_tiles: int = 48) -> dict:
    """Graphics data of the closed contour (axial, radius) revolved about the local y axis: one
    strip of n_tiles quads per contour segment, its normal flat along the segment and smooth
    around the axis (numpy; exudyn's SolidOfRevolution builds curved 6-node triangles in Python,
    0.3 s a wheel)."""
    c = np.asarray(contour, dtype=float)
    a0, r0, a1, r1 = c[:-1, 0], c[:-1, 1], c[1:, 0], c[1:, 1]
    keep = np.hypot(a1 - a0, r1 - r0) > 1e-12
    a0, r0, a1, r1 = a0[keep], r0[keep], a1[keep], r1[keep]
    ns = len(a0)
    L = np.hypot(a1 - a0, r1 - r0)
    na, nr = -(r1 - r0) / L, (a1 - a0) / L            # outward normal of a clockwise contour
    th = np.linspace(0.0, 2.0 * np.pi, n_tiles + 1)[:-1]
    ct, st = np.cos(th), np.sin(th)
    # points: segment s, end e (0, 1), angle k -> index (2 s + e) n_tiles + k
    A = np.stack([a0, a1], axis=1)[:, :, None] * np.ones(n_tiles)
    R = np.stack([r0, r1], axis=1)[:, :, None]
    pts = np.stack([R * ct, A, R * st], axis=-1).reshape(-1, 3)
    nrm = np.stack([nr[:, None, None] * ct * np.ones((1, 2, 1)), na[:, None, None] * np.ones((1, 2, n_tiles)),
                    nr[:, None, None] * st * np.ones((1, 2, 1))], axis=-1).reshape(-1, 3)
    k = np.arange(n_tiles)
    k1 = (k + 1) % n_tiles
    base = (2 * np.arange(ns) * n_tiles)[:, None]
    p00, p01 = base + k, base + k1                      # start ring
    p10, p11 = base + n_tiles + k, base + n_tiles + k1  # end ring
    tri = np.concatenate([np.stack([p00, p10, p11], -1), np.stack([p00, p11, p01], -1)], axis=1).reshape(-1, 3)
    # orient the triangles so that their winding agrees with the normals (counter-clockwise seen from outside)
    e1 = pts[tri[:, 1]] - pts[tri[:, 0]]
    e2 = pts[tri[:, 2]] - pts[tri[:, 0]]
    flip = np.einsum("ij,ij->i", np.cross(e1, e2), nrm[tri[:, 0]]) < 0.0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return gr.FromPointsAndTrigs(pts, tri, list(color), normals=nrm)


class RigScene:
    """The visual scene of a 3D plant (see the module docstring); :meth:`pose` it from the plant,
    then :meth:`image` renders it. ``threads``: raytracer threads (default: the CPUs this process
    may run on, at most 8); ``opengl``: an OpenGL frame source (cdso_twin.render_gl.OpenGLRenderer)
    that draws the images instead of the raytracer."""

    def __init__(self, plant, threads: int | None = None, opengl=None):
        import exudyn as exu

        self._exu = exu
        self.plant = plant
        #: the OpenGL frame source (cdso_twin.render_gl.OpenGLRenderer) that draws :meth:`image`;
        #: None: Exudyn's raytracer, in this process
        self.opengl = opengl
        self.SC = exu.SystemContainer()
        self.mbs = self.SC.AddSystem()
        self.threads = threads or max(1, min(8, len(os.sched_getaffinity(0))))
        self.W = float(plant.static_wheel_load)
        self.pairs = list(plant.pairs)
        #: node numbers of the plant's bodies in the spring_lines order: wheelsets, bogies, carbody
        self.body_nodes = list(plant.n_ws) + list(plant.n_bg) + [plant.n_cb]
        self._nominal_offset = np.array([float(getattr(plant, "x_disp0", 0.0)),
                                         float(getattr(plant, "y_disp0", 0.0)), 0.0])
        self.arrows: list[Arrow] = []
        self.springs: list[tuple[str, np.ndarray, np.ndarray]] = []
        self.magnify = 1.0
        self.arrow_scale = 1.0
        self.focus = -1
        self._dynamic: list = []
        self._build()

    # ---- building -------------------------------------------------------------------------------
    def _build(self) -> None:
        from .render_gl import build_visual_system
        exu, mbs, pl = self._exu, self.mbs, self.plant
        gr = exu.graphics
        nodes_out = exu.OutputVariableType
        ref = exu.ConfigurationType.Reference
        self._ref_pos = [np.asarray(pl.mbs.GetNodeOutput(n, nodes_out.Position, configuration=ref))
                         for n in self.body_nodes]
        gfx = [self._wheelset_graphics(w) for w in range(N_WHEELSETS)]
        gfx += [self._bogie_graphics() for _ in pl.n_bg]
        gfx += [self._carbody_graphics()]
        gfx += [self._roller_graphics(i) for i in range(N_ROLLERS)]
        zc = min(float(p.params[I_ZC]) for p in self.pairs)
        x = [float(p.params[I_XC]) for p in self.pairs]
        length = max(x) - min(x) + 6.0
        floor = [gr.Brick([0.5 * (max(x) + min(x)), 0.0, zc - FLOOR_BELOW_AXIS_M - 0.03], [length, 5.0, 0.06],
                          list(COLORS["floor"]))]
        self._floor_z = zc - FLOOR_BELOW_AXIS_M
        scene = self

        def dynamic_graphics(mbs_, item):
            return scene._dynamic

        # the system the OpenGL child mirrors from graphics(): one builder for both
        self._body_graphics, self._floor_graphics = gfx, floor
        self._vis_objects = build_visual_system(exu, mbs, gfx, floor, dynamic_graphics)
        self._vis_nodes = [int(mbs.GetObject(o)["nodeNumber"]) for o in self._vis_objects]
        self._q_vis = np.zeros(6 * len(self._vis_nodes))
        self._q_full = np.zeros(mbs.systemData.ODE2Size())
        self._vis_index = [mbs.GetNodeODE2Index(n) for n in self._vis_nodes]

    def _wheelset_graphics(self, w: int) -> list:
        gr = self._exu.graphics
        pl = self.plant
        out = []
        ax = 0.0
        for side in range(2):
            pair = self.pairs[2 * w + side]
            P = pair.params
            sigma = float(P[I_SIGMA])
            wp = pair.wheel_profile
            u = sigma * (float(P[I_YTAPE]) + wp.y)
            r = pair.r_wheel + wp.z
            out.append(_revolve(gr, _revolved_contour(u, r, RIM_DEPTH_M), COLORS["wheel"], REVOLVE_TILES))
            r_in = float(r.min()) - RIM_DEPTH_M
            u_mid = float(sigma * float(P[I_YTAPE]))
            out.append(gr.Cylinder([0, u_mid - 0.02, 0], [0, 0.04, 0], r_in + 0.005, list(COLORS["wheel"]), nTiles=32))
            u_field = float(u.max() if sigma > 0 else u.min())
            out.append(gr.Brick([0.0, u_field + sigma * 0.004, 0.72 * r_in], [0.07, 0.008, 0.2 * r_in],
                                list(COLORS["marker"])))                       # shows the wheel's spin
            ax = max(ax, abs(u_mid) - 0.02)
        out.append(gr.Cylinder([0, -ax - 0.05, 0], [0, 2 * ax + 0.1, 0], 0.08, list(COLORS["axle"]), nTiles=16))
        yb = float(getattr(pl.v3, "half_axlebox_spacing_m", 1.0))
        for s in (1.0, -1.0):
            out.append(gr.Brick([0.0, s * yb, 0.0], list(AXLEBOX_SIZE_M), list(COLORS["axlebox"])))
            out.append(gr.Cylinder([0, s * (ax + 0.05), 0], [0, s * (yb - ax - 0.05), 0], 0.07,
                                   list(COLORS["axle"]), nTiles=12))
        return out

    def _bogie_graphics(self) -> list:
        from .rig3d import GFX_BOGIE_OVERHANG_M
        gr = self._exu.graphics
        pl = self.plant
        b = float(pl.vehicle.half_wheelbase_m)
        yb = float(getattr(pl.v3, "half_axlebox_spacing_m", 1.0))
        L = 2 * b + GFX_BOGIE_OVERHANG_M
        wb, hb = BOGIE_BEAM_M
        c = list(COLORS["bogie"])
        out = [gr.Brick([0.0, s * yb, 0.0], [L, wb, hb], c) for s in (1.0, -1.0)]
        out += [gr.Brick([sx * 0.45 * b, 0.0, 0.0], [0.3, 2 * yb - wb, 0.8 * hb], c) for sx in (1.0, -1.0)]
        out += [gr.Brick([sx * 0.5 * L, 0.0, 0.0], [0.12, 2 * yb + wb, 0.6 * hb], c) for sx in (1.0, -1.0)]
        return out

    def _carbody_graphics(self) -> list:
        from .rig3d import GFX_CARBODY_HEIGHT_M, GFX_CARBODY_WIDTH_M, GFX_CARBODY_Z_M
        gr = self._exu.graphics
        L = float(self.plant.v3.carbody_length_m)
        return [gr.Brick([0, 0, GFX_CARBODY_Z_M], [L, GFX_CARBODY_WIDTH_M, GFX_CARBODY_HEIGHT_M],
                         list(COLORS["carbody"]))]

    def _roller_graphics(self, i: int) -> list:
        """Roller i in its frame: origin on the roller axis at (x_c, 0, z_c), y global."""
        gr = self._exu.graphics
        pair = self.pairs[i]
        P = pair.params
        rp = pair.roller_profile
        y = float(P[I_YC]) + rp.y
        r = float(P[I_RC]) + rp.z
        sigma = float(P[I_SIGMA])
        out = [_revolve(gr, _revolved_contour(y, r, ROLLER_RIM_DEPTH_M), COLORS["roller"], REVOLVE_TILES)]
        r_in = float(r.min()) - ROLLER_RIM_DEPTH_M
        y_mid = float(P[I_YC])
        out.append(gr.Cylinder([0, y_mid - 0.03, 0], [0, 0.06, 0], r_in + 0.005, list(COLORS["roller"]), nTiles=32))
        y_out = float(y.max() if sigma > 0 else y.min())
        out.append(gr.Cylinder([0, y_mid, 0], [0, sigma * (abs(y_out - y_mid) + ROLLER_SHAFT_M), 0], 0.12,
                               list(COLORS["shaft"]), nTiles=16))
        out.append(gr.Brick([0.0, y_out + sigma * 0.004, 0.7 * r_in], [0.08, 0.008, 0.2 * r_in],
                            list(COLORS["marker"])))                           # shows the roller's spin
        return out

    # ---- posing ---------------------------------------------------------------------------------
    def _nominal(self, k: int) -> np.ndarray:
        return self._ref_pos[k] - self._nominal_offset

    def pose(self, magnify: float = 1.0, arrow_scale: float = 1.0, focus: int = -1) -> None:
        """Pose the scene from the plant's current state (its nodes, ``diag`` and ``res`` as its
        last ``measure`` left them); ``magnify`` the displacements (module docstring); ``focus``
        a wheelset (0..3) for a close-up: only its arrows, load cells and the springs near it are
        drawn (-1: all)."""
        self.focus = int(focus)
        exu, pl = self._exu, self.plant
        ov = exu.OutputVariableType
        cur = exu.ConfigurationType.Current
        m = float(magnify)
        self.magnify, self.arrow_scale = m, float(arrow_scale)
        true_pose, shown = [], []
        q = self._q_vis
        nb = len(self.body_nodes)
        for k, n in enumerate(self.body_nodes):
            p = np.asarray(pl.mbs.GetNodeOutput(n, ov.Position, configuration=cur), dtype=float)
            R = np.asarray(pl.mbs.GetNodeOutput(n, ov.RotationMatrix, configuration=cur), dtype=float).reshape(3, 3)
            nom = self._nominal(k)
            p_s = nom + m * (p - nom)
            if k < N_WHEELSETS:                  # keep the spin, magnify the tilt of the axle
                a = R[:, 1]
                axis = np.cross([0.0, 1.0, 0.0], a)
                s = float(np.linalg.norm(axis))
                ang = math.atan2(s, float(a[1]))
                Rt = _rotvec_matrix(axis / s * ang) if s > 1e-15 else np.eye(3)
                R_s = _rotvec_matrix(axis / s * ang * m) @ (Rt.T @ R) if s > 1e-15 else R
            else:
                R_s = _rotvec_matrix(m * _matrix_rotvec(R))
            true_pose.append((p, R))
            shown.append((p_s, R_s))
            q[6 * k:6 * k + 3] = p_s
            q[6 * k + 3:6 * k + 6] = _matrix_rotvec(R_s)
        self._true, self._shown = true_pose, shown
        coord = lambda n: float(np.ravel(pl.mbs.GetNodeOutput(n, ov.Coordinates, configuration=cur))[0])
        self.roller_shown = []
        for i in range(N_ROLLERS):
            P = self.pairs[i].params
            xr, zr, th = coord(pl.n_x[i]), coord(pl.n_z[i]), coord(pl.n_th[i])
            o = np.array([float(P[I_XC]) + m * xr, 0.0, float(P[I_ZC]) + m * zr])
            R = _rot_y(th)
            self.roller_shown.append((o, R, xr, zr))
            j = nb + i
            q[6 * j:6 * j + 3] = o
            q[6 * j + 3:6 * j + 6] = _matrix_rotvec(R)
        full = np.zeros(self.mbs.systemData.ODE2Size())
        for j, i0 in enumerate(self._vis_index):
            full[i0:i0 + 6] = q[6 * j:6 * j + 6]
        # Current and Visualization: a redraw outside a solve shows the Current configuration
        self._q_full = full
        for cfg in (exu.ConfigurationType.Current, exu.ConfigurationType.Visualization):
            self.mbs.systemData.SetODE2Coordinates(full.tolist(), cfg)
        self._make_arrows()
        self._make_springs()
        self._dynamic = self._dynamic_graphics()
        self.mbs.SendRedrawSignal()

    def shown_point(self, k: int, p_global: np.ndarray) -> np.ndarray:
        """Where the point p (global, at the plant's pose) of body k (-1 ground) is drawn."""
        if k < 0:
            return np.asarray(p_global, dtype=float)
        p, R = self._true[k]
        p_s, R_s = self._shown[k]
        return p_s + R_s @ (R.T @ (np.asarray(p_global, dtype=float) - p))

    def shown_local(self, k: int, local) -> np.ndarray:
        """Where the point ``local`` of body k's frame (global for the ground, k = -1) is drawn."""
        if k < 0:
            return np.asarray(local, dtype=float)
        p_s, R_s = self._shown[k]
        return p_s + R_s @ np.asarray(local, dtype=float)

    def _make_arrows(self) -> None:
        pl = self.plant
        diag = np.asarray(pl.diag)
        self.arrows = []
        s = self.arrow_scale
        for i in range(N_ROLLERS):
            w = i // 2
            _, _, xr, zr = self.roller_shown[i]
            sigma = float(self.pairs[i].params[I_SIGMA])
            for c in range(NCONT):
                d = diag[i, c * ND:(c + 1) * ND]
                if d[D_ACTIVE] <= 0.0:
                    continue
                n = np.array([d[D_NX], d[D_NY], d[D_NZ]])
                t1x, t1y, t1z, t2x, t2y, t2z = contact_frame(float(n[0]), float(n[1]), float(n[2]))
                T = d[D_T_LONG] * np.array([t1x, t1y, t1z]) + d[D_T_LAT] * np.array([t2x, t2y, t2z])
                N = float(d[D_N])
                # the contact point is in the roller support's frame (the kernel sees the wheelset
                # relative to the support): back to global, then where the wheel is drawn
                cp = np.array([d[D_X] + xr, d[D_Y], d[D_Z] + zr])
                base = self.shown_point(w, cp)
                mu = float(d[D_MU])
                use = float(np.linalg.norm(T)) / (mu * N) if mu * N > 0.0 else 0.0
                self.arrows.append(Arrow("tangential", i, c, base, T / self.W * ARROW_TANGENTIAL_M * s,
                                         T.copy(), use))
                # the normal force beside the wheel's field-side face, at the contact's height: moved
                # along the axle (as drawn) from the contact's u to the face, and 3 cm beyond
                P = self.pairs[i].params
                u_face = sigma * float(P[I_YTAPE] + self.pairs[i].wheel_profile.y.max())
                axle = self._shown[w][1][:, 1]
                side = base + axle * (u_face - float(d[D_U]) + sigma * 0.03)
                self.arrows.append(Arrow("normal", i, c, side, N * n / self.W * ARROW_NORMAL_M * s, N * n, use))

    def _make_springs(self) -> None:
        self.springs = []
        for line in getattr(self.plant, "spring_lines", None) or []:
            kind, a, pa, b, pb = line[:5]
            self.springs.append((str(kind), self.shown_local(int(a), pa), self.shown_local(int(b), pb)))

    def _dynamic_graphics(self) -> list:
        gr = self._exu.graphics
        out = []
        s = self.arrow_scale
        focus = self.focus
        x_focus = float(self._shown[focus][0][0]) if focus >= 0 else 0.0
        near = lambda p: focus < 0 or abs(float(p[0]) - x_focus) < FOCUS_HALF_LENGTH_M
        for ar in self.arrows:
            if focus >= 0 and ar.roller // 2 != focus:
                continue
            L = float(np.linalg.norm(ar.vector))
            if L < 1e-4:
                continue
            color = _use_color(ar.use) if ar.kind == "tangential" else COLORS["normal"]
            out.append(gr.Arrow(ar.base.tolist(), ar.vector.tolist(), 0.012 * s + 0.002, list(color), nTiles=10))
        for kind, pa, pb in self.springs:
            if not (near(pa) or near(pb)):
                continue
            spring_color = list(COLORS.get(kind, COLORS["spring"]))
            if kind in COILS:
                out.append(gr.Lines(_helix(pa, pb, *COILS[kind]), spring_color))
            else:
                v = pb - pa
                if float(np.linalg.norm(v)) > 1e-6:
                    out.append(gr.Cylinder(pa.tolist(), v.tolist(), 0.03 if kind.startswith("link") else 0.025,
                                           spring_color, nTiles=8))
        # the roller supports: bearing block at the shaft end, on its vertical and longitudinal load cells
        for i in range(N_ROLLERS):
            if focus >= 0 and i // 2 != focus:
                continue
            o, _, _, _ = self.roller_shown[i]
            pair = self.pairs[i]
            sigma = float(pair.params[I_SIGMA])
            yp = pair.roller_profile.y
            y_out = float(pair.params[I_YC] + (yp.max() if sigma > 0 else yp.min()))
            yb = y_out + sigma * (ROLLER_SHAFT_M - 0.1)
            c = np.array([o[0], yb, o[2]])
            out.append(gr.Brick(c.tolist(), [0.34, 0.22, 0.34], list(COLORS["bearing"])))
            bottom = c[2] - 0.17
            out.append(gr.Cylinder([c[0], yb, self._floor_z], [0.0, 0.0, bottom - self._floor_z], 0.07,
                                   list(COLORS["load_cell"]), nTiles=12))
            out.append(gr.Cylinder([c[0] - 0.17, yb, c[2]], [-0.35, 0.0, 0.0], 0.05,
                                   list(COLORS["load_cell"]), nTiles=12))
        return out

    # ---- camera and image -----------------------------------------------------------------------
    def view_centre(self, view: str, wheel: int = -1) -> list[float]:
        """The point the camera looks at: the rig's centre, or the contact of wheel ``wheel``."""
        if view != "wheel":
            return [0.0, 0.0, 0.9]
        for ar in self.arrows:
            if ar.roller == wheel and ar.kind == "tangential":
                return [float(ar.base[0]), float(ar.base[1]), float(ar.base[2]) + 0.02]
        P = self.pairs[wheel].params
        w = wheel // 2
        p_s, _ = self._shown[w]
        return [float(p_s[0]), float(p_s[1] + P[I_SIGMA] * P[I_YTAPE]), 0.02]

    def camera(self, view: str = "iso", size=(960, 540), zoom: float | None = None, wheel: int = -1) -> dict:
        """The camera of a view, for both renderers: ``state`` (the renderState for
        ``SC.renderer.SetState``), ``shows`` (per visual body: drawn), ``size`` (w, h) and
        ``search_tree`` (the raytracer's search-tree factor)."""
        # the close-up shows the wheelset and its two rollers only: the other wheelsets
        # and rollers stand in line along the view (the one in front would hide it) and cost every
        # ray; the bogie frame and the carbody are above the view (and cost every ray too)
        w = wheel // 2 if view == "wheel" else -1
        nb = len(self.body_nodes)
        shows = []
        for j in range(len(self._vis_objects)):
            if j < N_WHEELSETS:
                shows.append(w < 0 or j == w)
            elif j < nb:                             # bogies and carbody: above the close-up's view
                shows.append(w < 0)
            else:
                shows.append(w < 0 or (j - nb) // 2 == w)
        R = view_rotation(view, float(self.pairs[wheel].params[I_SIGMA]) if wheel >= 0 else 1.0)
        # the renderer takes the centre in the rotated frame of the view
        centre = (R.T @ np.asarray(self.view_centre(view, wheel))).tolist()
        z = zoom if zoom is not None else (ZOOM_WHEEL if view == "wheel" else ZOOM[view])
        state = {"centerPoint": centre, "rotationCenterPoint": centre, "maxSceneSize": 20.0,
                 "zoom": float(z), "modelRotation": R.tolist()}
        return {"state": state, "shows": shows, "size": (int(size[0]), int(size[1])),
                "search_tree": SEARCH_TREE.get(view, 1)}

    def graphics(self) -> dict:
        """What the visual system is built from (cdso_twin.render_gl.build_visual_system):
        ``bodies`` (a graphics list per visual body), ``floor`` (the ground's graphics)."""
        return {"bodies": self._body_graphics, "floor": self._floor_graphics}

    def posed(self) -> dict:
        """The scene as :meth:`pose` left it: ``q`` (the visual system's ODE2 coordinates) and
        ``dynamic`` (the graphics drawn per frame: arrows, springs, load cells)."""
        return {"q": self._q_full.copy(), "dynamic": list(self._dynamic)}

    def image(self, view: str = "iso", size=(960, 540), zoom: float | None = None, wheel: int = -1) -> np.ndarray:
        """The scene as posed, rendered offscreen: an (h, w, 3) uint8 array; by Exudyn's raytracer,
        or by the OpenGL frame source ``opengl`` if the scene has one (the same camera)."""
        from .render_gl import view_settings
        cam = self.camera(view, size, zoom, wheel)
        if self.opengl is not None:
            return self.opengl.image(self, cam)
        SC = self.SC
        vs = SC.visualizationSettings
        view_settings(vs, cam["size"])
        vs.raytracer.numberOfThreads = self.threads
        vs.raytracer.advanced.searchTreeFactor = cam["search_tree"]
        for obj, show in zip(self._vis_objects, cam["shows"]):
            self.mbs.SetObjectParameter(obj, "Vshow", show)
        SC.renderer.ResetState()
        SC.renderer.SetState(cam["state"])
        img = SC.renderer.RedrawAndGetImage(useRaytracer=True)
        return np.ascontiguousarray(np.asarray(img, dtype=np.uint8)[..., :3])

    def render(self, view: str = "iso", wheel: int = -1, size=(960, 540), zoom: float | None = None,
               magnify: float = 1.0, overlay: Overlay | None = None) -> np.ndarray:
        """Pose the scene from the plant's current state and render it, with the overlay: the
        picture of the plant as it is now ((h, w, 3) uint8), for a live plant or a replayed one."""
        self.pose(magnify, ARROW_SCALE_WHEEL if view == "wheel" else 1.0, wheel // 2 if view == "wheel" else -1)
        img = self.image(view, size, zoom, wheel)
        return draw_overlay(img, overlay)


def _helix(pa: np.ndarray, pb: np.ndarray, radius: float, turns: int, per_turn: int = 16) -> list[list[float]]:
    """A helix of ``turns`` turns and ``radius`` from pa to pb (a coil spring), as a polyline."""
    v = pb - pa
    L = float(np.linalg.norm(v))
    if L < 1e-9:
        return [pa.tolist(), pb.tolist()]
    e = v / L
    ref = np.array([1.0, 0.0, 0.0]) if abs(e[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(e, ref)
    u /= np.linalg.norm(u)
    w = np.cross(e, u)
    n = turns * per_turn
    s = np.linspace(0.0, 1.0, n + 1)
    ang = 2.0 * np.pi * turns * s
    pts = pa + np.outer(s * L, e) + radius * (np.outer(np.cos(ang), u) + np.outer(np.sin(ang), w))
    return [pa.tolist()] + pts.tolist() + [pb.tolist()]


# ------------------------------------------------------------------------------- overlay


@dataclass
class Overlay:
    """What the picture's overlay says: the time (s), the vehicle speed (m/s), mu_sim and mu_mis
    of each wheelset, a title and the magnification."""

    t: float
    v: float
    mu_sim: np.ndarray
    mu_mis: np.ndarray
    title: str = ""
    magnify: float = 1.0

    def lines(self) -> list[str]:
        """The header lines (title, time and speed, magnification; the title alone without a time)."""
        if not math.isfinite(self.t):
            return [self.title] if self.title else []
        head = f"t = {self.t:.3f} s   v = {self.v * 3.6:.2f} km/h"
        if self.magnify != 1.0:
            head += f"   displacements x {self.magnify:g}"
        return ([self.title] if self.title else []) + [head]

    def table(self) -> list[tuple[str, str, str]]:
        """The table rows: wheelset, mu_sim, mu_mis (none without values)."""
        if len(self.mu_sim) == 0:
            return []
        return [("wheelset", "mu_sim", "mu_mis")] + [
            (str(w + 1), f"{float(self.mu_sim[w]):.4f}", f"{float(self.mu_mis[w]):.4f}")
            for w in range(len(self.mu_sim))]


def overlay_from_signals(signals: dict, t: float, title: str = "", magnify: float = 1.0) -> Overlay:
    """The overlay at time t (shown) from a run's signals: the sample nearest to t."""
    r = nearest_row(np.asarray(signals["t"]), t)
    return Overlay(float(t), float(signals["v_vehicle"][r]), np.asarray(signals["mu_sim"][r]),
                   np.asarray(signals["mu_mis"][r]), title, magnify)


def draw_overlay(img: np.ndarray, overlay: Overlay | None, legend: bool = True) -> np.ndarray:
    """The image with the overlay's lines in its top-left corner (and the arrow legend at the
    bottom), drawn with Pillow; returns a new (h, w, 3) uint8 array."""
    if overlay is None and not legend:
        return img
    from PIL import Image, ImageDraw, ImageFont

    im = Image.fromarray(np.ascontiguousarray(img[..., :3]))
    draw = ImageDraw.Draw(im)
    h = im.size[1]
    size = max(9, int(round(h / 34)))
    try:
        font: ImageFont.ImageFont | ImageFont.FreeTypeFont = ImageFont.load_default(size=size)
    except (TypeError, OSError):                       # Pillow without FreeType: the bitmap font
        font = ImageFont.load_default()
    y = 4
    if overlay is not None:
        step = int(size * 1.25)
        for ln in overlay.lines():
            draw.text((6, y), ln, fill=(0, 0, 0), font=font)
            y += step
        for row in overlay.table():                    # columns at fixed places (a proportional font)
            for x, cell in zip((6, 6 + 6 * size, 6 + 11 * size), row):
                draw.text((x, y), cell, fill=(0, 0, 0), font=font)
            y += step
    if legend:
        draw.text((6, h - int(size * 1.4)), "creep force on the wheel: adhesion use 0 green, 0.5 yellow, 1 red; "
                  "normal force blue", fill=(40, 40, 40), font=font)
    return np.asarray(im)
