"""Wheel–roller (and wheel–rail) contact: profile tables, contact detection and the hot path.

One :class:`WheelRollerPair` describes one wheel of a wheelset and its counter-body: a roller of
radius ``r_roller`` (m) turning about an axis parallel to the global y axis, or, with
``r_roller = inf``, a straight rail along x. Everything that depends only on the profiles is
precomputed into uniform cubic-spline tables over the lateral coordinate; the per-call work of
:func:`wheel_roller_kernel` is a scan of the wheel slices, a Newton refinement of at most two
contact points, Hertz, Kalker, Polach and the generalized forces.

Frames and conventions
----------------------
- Global frame: x along travel, y left, z up. The wheelset pose is its centre position p (m) and
  rotation vector (rad) of the rotation matrix R = exp(skew(rv)) (Exudyn's Lie-group
  ``RotationRotationVector`` node); its angular velocity is given in the **body frame**; the body
  y axis is the axle. Rolling forward is a positive rotation about +y.
- Wheel surface: body points (r(u) sin(theta), u, -r(u) cos(theta)); u is the body lateral
  coordinate (m), theta = 0 the lowest point. Left wheel: u = +(y_tape + s), right wheel:
  u = -(y_tape + s), s the wheel profile coordinate, r(u) = r0 + F(s).
- Roller: axis through (x_c, ., z_c) along +y, radius rho(y_p) = r_roller + f(y_p), y_p = y - y_c,
  f <= 0 the (canted) rail-head height; the roller angle is positive about +y, so a roller under a
  wheel rolling "forward" turns with negative speed. Rail: surface z = z_c + f(y - y_c).
- Contact point: the minimum over the wheel surface of the radial gap
  g = dist(P, roller axis) - rho(y_p) (rail: g = z_P - z_c - f), found per slice u, refined by
  Newton in (u, theta); normal approach delta = -g / sqrt(1 + f'^2) (exact for locally plane
  surfaces); normal n = roller surface normal (from roller into wheel); t1 = e_y x n / |e_y x n|
  (rolling direction, +x at the top of the roller), t2 = n x t1.
- Creepages (positive in braking): xi = (v_w - v_r).t1 / V, eta = (v_w - v_r).t2 / V,
  phi = (omega_w - omega_r e_y).n / V with v_w, v_r the velocities of wheel and roller material at
  the contact point and V = max(|(v_centre - v_r).t1|, v_min) the rolling speed (roller: its
  surface speed; rail: the wheelset speed).
- Generalized forces (what ``ObjectGenericODE2.forceUserFunction`` returns): force on the wheelset
  in the global frame (3), torque on the wheelset in its body frame (3), torque on the roller about
  +y (1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .hertz import effective_modulus, hertz_from_penetration
from .kalker import kalker_lookup, kalker_table
from .polach import POLACH_SETS, PolachSet, falling_friction, polach_forces
from .profiles import Profile, ProfileError, rail_60e1, wheel_s1002

#: Lateral position of the tape circle (s = 0) from the wheelset centre: back-to-back 1360 mm / 2
#: + 70 mm (S1002: tape circle 70 mm from the flange back).
Y_TAPE = 0.750
#: Half the track gauge, measured 14 mm below the top of the rail/roller profile.
HALF_GAUGE = 1.435 / 2.0

# indices of the parameter vector (see WheelRollerPair.params)
I_SIGMA, I_RC, I_XC, I_YC, I_ZC = 0, 1, 2, 3, 4
I_WY0, I_WH, I_WN, I_RY0, I_RH, I_RN = 5, 6, 7, 8, 9, 10
I_SCAN, I_G, I_ESTAR, I_DAMP = 11, 12, 13, 14
I_MU0, I_FA, I_FB, I_KA, I_KS, I_VMIN, I_MARGIN, I_YTAPE = 15, 16, 17, 18, 19, 20, 21, 22
N_PARAMS = 23

#: Most contact points of one wheel that carry a force. S1002 on the 60E1 1:20 roller touches at
#: three points at once between 6.06 and 6.37 mm lateral shift (tread, s = -16 mm and the flange
#: root at 24-33 deg): with only the two deepest kept, the third one's force (tens of kN) switched
#: on and off as the depths changed rank and the 3D solver diverged (docs/contact.md "Flange
#: contact"). Four leaves room for the flange itself.
NCONT = 4
#: Diagnostics written per contact (at most NCONT contacts per wheel) into the optional ``out`` buffer.
DIAG_NAMES = ("active", "u", "s_wheel", "y_roller", "x", "y", "z", "nx", "ny", "nz",
              "contact_angle", "rolling_radius", "gap", "delta", "N", "T_long", "T_lat",
              "xi", "eta", "phi", "a", "b", "p0", "mu", "theta", "A", "B",
              "roller_radius", "kw_roll", "kw_lat", "kr_roll", "kr_lat", "k_n")
ND = len(DIAG_NAMES)
D = {name: i for i, name in enumerate(DIAG_NAMES)}
#: Length of the diagnostics buffer for one wheel.
DIAG_SIZE = NCONT * ND
#: Most local minima of the scanned gap refined per wheel (tread, flange root, flange, ...).
NCAND = 6
#: Normal approach (m) over which the contact damping fades in from 0 (smoothstep): with the full
#: damping from the first touch, a point closing at v jumps from 0 to damping * v (2.3 kN for a
#: tread point closing at 12 mm/s) and the 3D solver's Newton fails. The static approach of a
#: rig wheel is 0.13 mm: running contacts are never inside the ramp.
DAMPING_RAMP = 1.0e-5


def spline_table(x: np.ndarray, y: np.ndarray, step: float, source: str = "") -> tuple[float, float, int, np.ndarray]:
    """Uniform cubic-spline table of y(x): (x0, h, n, coef[n, 4]) with
    y = c0 + c1 t + c2 t^2 + c3 t^3 on [x0 + i h, x0 + (i+1) h], t = x - x0 - i h."""
    from scipy.interpolate import CubicSpline

    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = int(math.floor((x[-1] - x[0]) / step + 1e-9))
    if n < 3:
        raise ProfileError(source, f"profile too short for a table of step {step * 1e3:.3f} mm")
    xg = x[0] + step * np.arange(n + 1)
    yg = np.interp(xg, x, y)
    cs = CubicSpline(xg, yg, bc_type="not-a-knot")
    coef = np.ascontiguousarray(cs.c[::-1].T)      # (n, 4): c0, c1, c2, c3
    return float(xg[0]), float(step), n, coef


@dataclass
class WheelRollerPair:
    """One wheel of a wheelset on its roller (or rail): geometry, materials, friction.

    Parameters
    ----------
    side : "left" (wheel at y > 0) or "right".
    r_wheel : nominal rolling radius at the tape circle (m), 0.445 (CDSO rig, paper Table 1) or 0.625.
    r_roller : roller radius at the top of its profile (m); ``math.inf`` for a straight rail.
    alpha : laying angle of the roller/rail profile as a slope (1/20, 1/40, 0).
    wheel_profile, roller_profile : :class:`Profile` (default S1002 and 60E1 canted by ``alpha``).
    origin : position (m) of the nominal wheelset centre in the global frame.
    G, nu : shear modulus (Pa) and Poisson's ratio of both bodies.
    damping : normal contact damping (N s/m), N = K delta^1.5 + damping * d(delta)/dt, N >= 0.
    friction : a :class:`PolachSet` or a name in POLACH_SETS ("dry", "wet").
    mu : if given, overrides the set's mu_0 and switches falling friction off (A = 1).
    v_min : floor of the rolling speed in the creepage denominators (m/s).
    scan_step : spacing of the wheel slices scanned for contact candidates (m).
    table_step : spacing of the profile spline tables (m).
    """

    side: str = "left"
    r_wheel: float = 0.445
    r_roller: float = 0.725
    alpha: float = 1.0 / 20.0
    wheel_profile: Profile | None = None
    roller_profile: Profile | None = None
    origin: tuple = (0.0, 0.0, 0.0)
    G: float = 82e9
    nu: float = 0.28
    damping: float = 0.0
    friction: object = "dry"
    mu: float | None = None
    v_min: float = 0.5
    scan_step: float = 1.0e-3
    table_step: float = 0.5e-3
    # filled by __post_init__
    params: np.ndarray = field(init=False, repr=False)
    wheel_table: np.ndarray = field(init=False, repr=False)
    roller_table: np.ndarray = field(init=False, repr=False)
    kalker: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        if self.side not in ("left", "right"):
            raise ValueError(f"side must be 'left' or 'right', got {self.side!r}")
        if not self.r_wheel > 0.0:
            raise ValueError(f"r_wheel must be positive, got {self.r_wheel}")
        if not self.r_roller > 0.0:
            raise ValueError(f"r_roller must be positive (inf for a rail), got {self.r_roller}")
        sigma = 1.0 if self.side == "left" else -1.0
        wp = self.wheel_profile if self.wheel_profile is not None else wheel_s1002()
        rp = self.roller_profile if self.roller_profile is not None else rail_60e1(self.alpha, self.side)
        if wp.kind != "wheel":
            raise ProfileError(wp.name, "the wheel profile must be of kind 'wheel'")
        self.wheel_profile, self.roller_profile = wp, rp
        # wheel radius over the body lateral coordinate u (increasing)
        u = sigma * (Y_TAPE + wp.y)
        r = self.r_wheel + wp.z
        if sigma < 0:
            u, r = u[::-1], r[::-1]
        wy0, wh, wn, wt = spline_table(u, r, self.table_step, wp.name)
        ry0, rh, rn, rt = spline_table(rp.y, rp.z, self.table_step, rp.name)
        self.wheel_table, self.roller_table = wt, rt
        self.kalker = np.ascontiguousarray(kalker_table(self.nu))
        fs = POLACH_SETS[self.friction] if isinstance(self.friction, str) else self.friction
        if not isinstance(fs, PolachSet):
            raise ValueError(f"friction must be a PolachSet or one of {list(POLACH_SETS)}")
        mu0, fA, fB = (fs.mu_0, fs.A, fs.B) if self.mu is None else (self.mu, 1.0, 0.0)
        gp = rp.meta.get("gauge_point_y")
        if gp is None:
            gp = 0.0            # measured profile without gauge point: its y = 0 goes on the gauge line
        y_c = sigma * HALF_GAUGE - gp
        rail = math.isinf(self.r_roller)
        P = np.zeros(N_PARAMS)
        P[[I_SIGMA, I_RC, I_XC, I_YC, I_ZC]] = sigma, (0.0 if rail else self.r_roller), 0.0, y_c, 0.0
        P[[I_WY0, I_WH, I_WN, I_RY0, I_RH, I_RN]] = wy0, wh, wn, ry0, rh, rn
        P[[I_SCAN, I_G, I_ESTAR, I_DAMP]] = self.scan_step, self.G, effective_modulus(self.G, self.nu), self.damping
        P[[I_MU0, I_FA, I_FB, I_KA, I_KS, I_VMIN, I_MARGIN, I_YTAPE]] = (
            mu0, fA, fB, fs.k_A, fs.k_S, self.v_min, 0.0, Y_TAPE)
        # roller axis (or rail top) height: the centred, level wheelset at z = 0 just touches
        P[I_ZC] = -(self.r_wheel + (0.0 if rail else self.r_roller))
        buf = np.zeros(DIAG_SIZE)
        for _ in range(4):
            n = contact_points(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, P, wt, rt, 1.0, buf)
            if n == 0:
                raise ProfileError(rp.name, "wheel and roller profiles do not overlap laterally")
            P[I_ZC] += buf[D["gap"]]
        P[I_XC] += self.origin[0]
        P[I_YC] += self.origin[1]
        P[I_ZC] += self.origin[2]
        self.params = P

    @property
    def is_rail(self) -> bool:
        return self.params[I_RC] == 0.0

    def evaluate(self, pos, rotvec, vel, omega_body, roller_omega=0.0, out=None):
        """Generalized forces (7,) for a pose/velocity given as sequences (convenience wrapper).

        pos (m), rotvec (rad), vel (m/s, global), omega_body (rad/s, body frame), roller_omega
        (rad/s about +y). ``out``: optional diagnostics buffer of length DIAG_SIZE."""
        buf = out if out is not None else _EMPTY
        return np.array(wheel_roller_kernel(pos[0], pos[1], pos[2], rotvec[0], rotvec[1], rotvec[2],
                                            vel[0], vel[1], vel[2],
                                            omega_body[0], omega_body[1], omega_body[2],
                                            0.0, roller_omega, self.params, self.wheel_table,
                                            self.roller_table, self.kalker, buf))

    def contacts(self, pos, rotvec, margin=0.0):
        """Geometry only: list of dicts (keys DIAG_NAMES, geometric entries filled) for the contact
        points whose radial gap is below ``margin`` (m)."""
        buf = np.zeros(DIAG_SIZE)
        n = contact_points(pos[0], pos[1], pos[2], rotvec[0], rotvec[1], rotvec[2], self.params,
                           self.wheel_table, self.roller_table, margin, buf)
        return [dict(zip(DIAG_NAMES, buf[k * ND:(k + 1) * ND])) for k in range(n)]


_EMPTY = np.zeros(0)


# --------------------------------------------------------------------------------------------
# numba kernels
# --------------------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def _spline(T, y0, h, n, x):
    i = int((x - y0) / h)
    if i < 0:
        i = 0
    elif i > n - 1:
        i = n - 1
    t = x - (y0 + i * h)
    c0 = T[i, 0]
    c1 = T[i, 1]
    c2 = T[i, 2]
    c3 = T[i, 3]
    return (c0 + t * (c1 + t * (c2 + t * c3)), c1 + t * (2.0 * c2 + 3.0 * c3 * t),
            2.0 * c2 + 6.0 * c3 * t)


@njit(cache=True, inline="always")
def _spline0(T, y0, h, n, x):
    i = int((x - y0) / h)
    if i < 0:
        i = 0
    elif i > n - 1:
        i = n - 1
    t = x - (y0 + i * h)
    return T[i, 0] + t * (T[i, 1] + t * (T[i, 2] + t * T[i, 3]))


@njit(cache=True, inline="always")
def _rotation(rx, ry, rz):
    th2 = rx * rx + ry * ry + rz * rz
    if th2 < 1e-12:
        sa = 1.0 - th2 / 6.0
        cb = 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        sa = math.sin(th) / th
        cb = (1.0 - math.cos(th)) / th2
    return (1.0 - cb * (ry * ry + rz * rz), -sa * rz + cb * rx * ry, sa * ry + cb * rx * rz,
            sa * rz + cb * rx * ry, 1.0 - cb * (rx * rx + rz * rz), -sa * rx + cb * ry * rz,
            -sa * ry + cb * rx * rz, sa * rx + cb * ry * rz, 1.0 - cb * (rx * rx + ry * ry))


@njit(cache=True)
def _refine(u, th, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT):
    """Newton on the radial gap over (u, theta). Returns (ok, u, theta)."""
    rail = P[I_RC] == 0.0
    xc = P[I_XC]
    yc = P[I_YC]
    zc = P[I_ZC]
    wy0 = P[I_WY0]
    wh = P[I_WH]
    wn = int(P[I_WN])
    ry0 = P[I_RY0]
    rh = P[I_RH]
    rn = int(P[I_RN])
    umax = wy0 + wn * wh
    ymax = ry0 + rn * rh
    hs = P[I_SCAN]
    nback = 0
    du = 0.0
    dt = 0.0
    for it in range(60):
        r, r1, r2 = _spline(WT, wy0, wh, wn, u)
        s = math.sin(th)
        c = math.cos(th)
        # body-frame point and derivatives
        bx = r * s
        bz = -r * c
        Px = px + R00 * bx + R01 * u + R02 * bz
        Py = py + R10 * bx + R11 * u + R12 * bz
        Pz = pz + R20 * bx + R21 * u + R22 * bz
        # d/du
        ux_, uz_ = r1 * s, -r1 * c
        Pux = R00 * ux_ + R01 + R02 * uz_
        Puy = R10 * ux_ + R11 + R12 * uz_
        Puz = R20 * ux_ + R21 + R22 * uz_
        # d/dtheta
        tx_, tz_ = r * c, r * s
        Ptx = R00 * tx_ + R02 * tz_
        Pty = R10 * tx_ + R12 * tz_
        Ptz = R20 * tx_ + R22 * tz_
        # second derivatives
        a_, b_ = r2 * s, -r2 * c
        Puux = R00 * a_ + R02 * b_
        Puuy = R10 * a_ + R12 * b_
        Puuz = R20 * a_ + R22 * b_
        a_, b_ = r1 * c, r1 * s
        Putx = R00 * a_ + R02 * b_
        Puty = R10 * a_ + R12 * b_
        Putz = R20 * a_ + R22 * b_
        a_, b_ = -r * s, r * c
        Pttx = R00 * a_ + R02 * b_
        Ptty = R10 * a_ + R12 * b_
        Pttz = R20 * a_ + R22 * b_
        yp = Py - yc
        if yp < ry0 or yp > ymax or u < wy0 or u > umax:
            # stepped off a table (contact near the cut of the head): back off half the step
            if it == 0 or nback > 30:
                return False, u, th
            nback += 1
            du *= 0.5
            dt *= 0.5
            u -= du
            th -= dt
            continue
        f, f1, f2 = _spline(RT, ry0, rh, rn, yp)
        gy = -f1
        Hyy = -f2
        if rail:
            gx = 0.0
            gz = 1.0
            Hxx = 0.0
            Hxz = 0.0
            Hzz = 0.0
        else:
            dx = Px - xc
            dz = Pz - zc
            Dd = math.sqrt(dx * dx + dz * dz)
            gx = dx / Dd
            gz = dz / Dd
            D3 = Dd * Dd * Dd
            Hxx = dz * dz / D3
            Hxz = -dx * dz / D3
            Hzz = dx * dx / D3
        gu = gx * Pux + gy * Puy + gz * Puz
        gt = gx * Ptx + gy * Pty + gz * Ptz
        guu = (Hxx * Pux * Pux + 2.0 * Hxz * Pux * Puz + Hzz * Puz * Puz + Hyy * Puy * Puy
               + gx * Puux + gy * Puuy + gz * Puuz)
        gut = (Hxx * Pux * Ptx + Hxz * (Pux * Ptz + Puz * Ptx) + Hzz * Puz * Ptz + Hyy * Puy * Pty
               + gx * Putx + gy * Puty + gz * Putz)
        gtt = (Hxx * Ptx * Ptx + 2.0 * Hxz * Ptx * Ptz + Hzz * Ptz * Ptz + Hyy * Pty * Pty
               + gx * Pttx + gy * Ptty + gz * Pttz)
        det = guu * gtt - gut * gut
        if guu > 0.0 and gtt > 0.0 and det > 1e-30 * (guu * gtt):
            du = -(gtt * gu - gut * gt) / det
            dt = -(guu * gt - gut * gu) / det
        else:   # not convex here: gradient step scaled by the diagonal
            du = -gu / (abs(guu) + 1e-3)
            dt = -gt / (abs(gtt) + 1e-3)
        if du > hs:
            du = hs
        elif du < -hs:
            du = -hs
        if dt > 0.2:
            dt = 0.2
        elif dt < -0.2:
            dt = -0.2
        if abs(du) < 1e-14 and abs(dt) < 1e-14:
            return True, u + du, th + dt
        u += du
        th += dt
    return abs(du) < 1e-10, u, th


@njit(cache=True)
def _slice_newton(u, th, r, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, RT):
    """A few Newton steps in theta for the minimum gap on the wheel circle at u (radius r).
    Returns (gap, theta); the gap is +1e30 if the point leaves the roller table."""
    rail = P[I_RC] == 0.0
    ry0 = P[I_RY0]
    rh = P[I_RH]
    rn = int(P[I_RN])
    g = 1e30
    for it in range(4):
        s = math.sin(th)
        c = math.cos(th)
        dx_b, dz_b = s, -c            # body direction of the point
        tx_b, tz_b = c, s             # d/d theta
        Px = px + R01 * u + r * (R00 * dx_b + R02 * dz_b)
        Py = py + R11 * u + r * (R10 * dx_b + R12 * dz_b)
        Pz = pz + R21 * u + r * (R20 * dx_b + R22 * dz_b)
        ex = R00 * dx_b + R02 * dz_b
        ey = R10 * dx_b + R12 * dz_b
        ez = R20 * dx_b + R22 * dz_b
        tx = R00 * tx_b + R02 * tz_b
        ty = R10 * tx_b + R12 * tz_b
        tz = R20 * tx_b + R22 * tz_b
        yp = Py - P[I_YC]
        if yp < ry0 - 3e-3 or yp > ry0 + rn * rh + 3e-3:
            return 1e30, th
        f, f1, f2 = _spline(RT, ry0, rh, rn, yp)
        if rail:
            g = Pz - P[I_ZC] - f
            gt = r * (-f1 * ty + tz)
            gtt = r * (f1 * ey - ez) - r * r * f2 * ty * ty
        else:
            dx = Px - P[I_XC]
            dz = Pz - P[I_ZC]
            Dd = math.sqrt(dx * dx + dz * dz)
            g = Dd - (P[I_RC] + f)
            gx = dx / Dd
            gz = dz / Dd
            gt = r * (gx * tx - f1 * ty + gz * tz)
            cc = gz * tx - gx * tz
            gtt = -r * (gx * ex - f1 * ey + gz * ez) + r * r * (cc * cc / Dd - f2 * ty * ty)
        if gtt <= 0.0:
            return g, th
        d = -gt / gtt
        if d > 0.2:
            d = 0.2
        elif d < -0.2:
            d = -0.2
        th += d
        if abs(d) < 1e-4:
            return g + 0.5 * gt * d, th
    return g, th


@njit(cache=True)
def _gap_at(u, th, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT):
    """Radial gap (m) at the wheel surface point (u, theta)."""
    r = _spline0(WT, P[I_WY0], P[I_WH], int(P[I_WN]), u)
    bx = r * math.sin(th)
    bz = -r * math.cos(th)
    Px = px + R00 * bx + R01 * u + R02 * bz
    Py = py + R10 * bx + R11 * u + R12 * bz
    Pz = pz + R20 * bx + R21 * u + R22 * bz
    f = _spline0(RT, P[I_RY0], P[I_RH], int(P[I_RN]), Py - P[I_YC])
    if P[I_RC] == 0.0:
        return Pz - P[I_ZC] - f
    dx = Px - P[I_XC]
    dz = Pz - P[I_ZC]
    return math.sqrt(dx * dx + dz * dz) - (P[I_RC] + f)


@njit(cache=True)
def _write_contact(u, th, slot, margin, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT,
                   out):
    """Write the geometric diagnostics of the wheel point (u, theta) into contact slot ``slot`` of
    out if its gap is below margin; returns whether it was written."""
    rail = P[I_RC] == 0.0
    Rc = P[I_RC]
    xc = P[I_XC]
    yc = P[I_YC]
    zc = P[I_ZC]
    wy0 = P[I_WY0]
    wh = P[I_WH]
    wn = int(P[I_WN])
    ry0 = P[I_RY0]
    rh = P[I_RH]
    rn = int(P[I_RN])
    r, r1, r2 = _spline(WT, wy0, wh, wn, u)
    s = math.sin(th)
    cth = math.cos(th)
    bx = r * s
    bz = -r * cth
    Px = px + R00 * bx + R01 * u + R02 * bz
    Py = py + R10 * bx + R11 * u + R12 * bz
    Pz = pz + R20 * bx + R21 * u + R22 * bz
    yp = Py - yc
    f, f1, f2 = _spline(RT, ry0, rh, rn, yp)
    q = math.sqrt(1.0 + f1 * f1)
    if rail:
        g = Pz - zc - f
        nx, ny, nz = 0.0, -f1 / q, 1.0 / q
        Qx, Qz = Px, zc + f
        kr1 = 0.0
    else:
        dx = Px - xc
        dz = Pz - zc
        Dd = math.sqrt(dx * dx + dz * dz)
        rho = Rc + f
        g = Dd - rho
        nx, ny, nz = dx / (Dd * q), -f1 / q, dz / (Dd * q)
        Qx, Qz = xc + rho * dx / Dd, zc + rho * dz / Dd
        kr1 = 1.0 / (rho * q)
    if g >= margin:
        return False
    qw = math.sqrt(1.0 + r1 * r1)
    kw1 = 1.0 / (r * qw)
    kw2 = -r2 / (qw * qw * qw)
    kr2 = -f2 / (q * q * q)
    A = 0.5 * (kw1 + kr1)
    B = 0.5 * (kw2 + kr2)
    if B < 1e-3 * A:
        B = 1e-3 * A
    o = slot * ND
    out[o + 0] = 1.0
    out[o + 1] = u
    out[o + 2] = P[I_SIGMA] * u - P[I_YTAPE]
    out[o + 3] = yp
    out[o + 4] = 0.5 * (Px + Qx)
    out[o + 5] = Py
    out[o + 6] = 0.5 * (Pz + Qz)
    out[o + 7] = nx
    out[o + 8] = ny
    out[o + 9] = nz
    out[o + 10] = P[I_SIGMA] * math.atan(f1)
    out[o + 11] = r
    out[o + 12] = g
    out[o + 13] = -g / q
    for j in range(14, 24):
        out[o + j] = 0.0
    out[o + 24] = th
    out[o + 25] = A
    out[o + 26] = B
    out[o + 27] = math.inf if rail else Rc + f
    out[o + 28] = kw1
    out[o + 29] = kw2
    out[o + 30] = kr1
    out[o + 31] = kr2
    out[o + 32] = 0.0
    return True


@njit(cache=True)
def contact_points(px, py, pz, rx, ry, rz, P, WT, RT, margin, out):
    """Detect up to NCONT contact points of one wheel for the pose (position px, py, pz in m;
    rotation vector rx, ry, rz in rad): see :func:`_detect`."""
    return _detect(px, py, pz, rx, ry, rz, P, WT, RT, margin, out, np.empty(0))


@njit(cache=True)
def _detect(px, py, pz, rx, ry, rz, P, WT, RT, margin, out, seeds):
    """Detect up to NCONT contact points of one wheel for the pose (position px, py, pz in m;
    rotation vector rx, ry, rz in rad). Candidates are local minima of the radial gap over the
    wheel slices with a gap below ``margin`` (m); up to NCAND are refined, the NCONT deepest
    distinct minima are kept.

    Writes the geometric diagnostics (active, u, s_wheel, y_roller, x, y, z, nx, ny, nz,
    contact_angle, rolling_radius, gap, delta, theta, A, B, roller_radius and the principal
    curvatures kw_roll, kw_lat, kr_roll, kr_lat, convex positive, 1/m) of contact k into
    out[k*ND:(k+1)*ND]
    (sorted by gap, deepest first) and returns the number of contacts found (0 ... NCONT).
    If ``seeds`` has room (1 + 2 NCAND floats), every distinct refined minimum with a gap below
    margin is stored there too: seeds[0] = count, then (u, theta) pairs.
    """
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rotation(rx, ry, rz)
    rail = P[I_RC] == 0.0
    Rc = P[I_RC]
    xc = P[I_XC]
    yc = P[I_YC]
    zc = P[I_ZC]
    wy0 = P[I_WY0]
    wh = P[I_WH]
    wn = int(P[I_WN])
    ry0 = P[I_RY0]
    rh = P[I_RH]
    rn = int(P[I_RN])
    ymax = ry0 + rn * rh
    hs = P[I_SCAN]
    nscan = int((wn * wh) / hs)
    big = 1e30
    # up to NCAND scan candidates (estimated gap, u, theta), sorted, kept in the last diagnostics
    # slot, which is written only after all of them are refined
    cb = (NCONT - 1) * ND
    ncand = 0
    gm2 = big  # gap two slices back
    gm1 = big  # gap one slice back
    um1 = 0.0
    # facing direction (body x-z plane) from the wheel circle towards the roller axis, taken at
    # the middle slice: it changes with u only through roll and yaw (it only seeds the Newton
    # refinement, which is exact)
    um = wy0 + 0.5 * wn * wh
    if rail:
        wx, wz = 0.0, -1.0
    else:
        wx, wz = xc - (px + R01 * um), zc - (pz + R21 * um)
    bx = R00 * wx + R20 * wz
    bz = R02 * wx + R22 * wz
    nb = math.sqrt(bx * bx + bz * bz)
    bx /= nb
    bz /= nb
    ex = R00 * bx + R02 * bz
    ey = R10 * bx + R12 * bz
    ez = R20 * bx + R22 * bz
    # only the slices whose facing point can lie over the roller profile
    k0 = 0
    k1 = nscan
    if abs(R11) > 0.5:
        marg = 0.005 + abs(ey) * (WT[0, 0] if WT[0, 0] > WT[wn - 1, 0] else WT[wn - 1, 0]) * 1.2
        ua = (yc + ry0 - py) / R11
        ub = (yc + ymax - py) / R11
        if ua > ub:
            ua, ub = ub, ua
        ka = int((ua - marg - wy0) / hs)
        kb = int((ub + marg - wy0) / hs) + 1
        if ka > k0:
            k0 = ka
        if kb < k1:
            k1 = kb
    iwh = 1.0 / wh
    irh = 1.0 / rh
    # The scan evaluates the gap at the point facing the roller axis (angle th0) and corrects it to
    # second order in theta: g(th) ~ g0 + g_t (th - th0) + g_tt (th - th0)^2 / 2, so that the lead
    # or lag of the contact of a yawed wheel (about tan(gamma) * yaw) neither hides a flange
    # contact nor spoils the Newton seed. Between two slices the minimum of a gap curved like the
    # gauge corner (strongly asymmetric near the cut of the head) can hide by a few 0.1 mm:
    # candidates are accepted within ``tol`` and ranked by the three-point parabola estimate.
    th0 = math.atan2(bx, -bz)
    tx = R00 * -bz + R02 * bx           # d(point)/d(theta) / r, global
    ty = R10 * -bz + R12 * bx
    tz = R20 * -bz + R22 * bx
    tol = 3e-4 + 0.5 * R01 * R01
    dth = 0.0
    dthm1 = 0.0
    for k in range(k0, k1 + 1):
        u = wy0 + k * hs
        g = big
        i = int((u - wy0) * iwh)
        if i > wn - 1:
            i = wn - 1
        t = u - (wy0 + i * wh)
        r = WT[i, 0] + t * (WT[i, 1] + t * (WT[i, 2] + t * WT[i, 3]))
        Py = py + R11 * u + r * ey
        yp = Py - yc
        # 3 mm of extrapolation beyond the cut of the head: the facing point of a yawed flange can
        # lie off the table while the contact (found by the refinement) lies on it
        if yp >= ry0 - 3e-3 and yp <= ymax + 3e-3:
            Pz = pz + R21 * u + r * ez
            j = int((yp - ry0) * irh)
            if j < 0:
                j = 0
            elif j > rn - 1:
                j = rn - 1
            t = yp - (ry0 + j * rh)
            f = RT[j, 0] + t * (RT[j, 1] + t * (RT[j, 2] + t * RT[j, 3]))
            f1 = RT[j, 1] + t * (2.0 * RT[j, 2] + 3.0 * t * RT[j, 3])
            f2 = 2.0 * RT[j, 2] + 6.0 * t * RT[j, 3]
            if rail:
                g = Pz - zc - f
                gt = r * (-f1 * ty + tz)
                gtt = r * (f1 * ey - ez) - r * r * f2 * ty * ty
            else:
                dx = px + R01 * u + r * ex - xc
                dz = Pz - zc
                Dd = math.sqrt(dx * dx + dz * dz)
                g = Dd - (Rc + f)
                iD = 1.0 / Dd
                gx = dx * iD
                gz = dz * iD
                gt = r * (gx * tx - f1 * ty + gz * tz)
                c = gz * tx - gx * tz
                gtt = -r * (gx * ex - f1 * ey + gz * ez) + r * r * (c * c * iD - f2 * ty * ty)
            if gtt > 0.0:
                dth = -gt / gtt
                g += 0.5 * gt * dth
            else:
                dth = 0.0
            if abs(dth) > 0.03:
                # large lead/lag (yawed flange): Newton in theta on this slice
                g, dth = _slice_newton(u, th0 + dth, r, px, py, pz, R00, R01, R02, R10, R11, R12,
                                       R20, R21, R22, P, RT)
                dth -= th0
        if gm1 < gm2 and gm1 <= g:
            # minimum of the parabola through the three samples
            ge = gm1
            if g < big and gm2 < big:
                c2 = gm2 - 2.0 * gm1 + g
                if c2 > 0.0:
                    ge = gm1 - (g - gm2) * (g - gm2) / (8.0 * c2)
            if ge < margin + tol and (ncand < NCAND or ge < out[cb + 3 * (NCAND - 1)]):
                kk = ncand if ncand < NCAND else NCAND - 1
                while kk > 0 and out[cb + 3 * (kk - 1)] > ge:
                    out[cb + 3 * kk] = out[cb + 3 * (kk - 1)]
                    out[cb + 3 * kk + 1] = out[cb + 3 * (kk - 1) + 1]
                    out[cb + 3 * kk + 2] = out[cb + 3 * (kk - 1) + 2]
                    kk -= 1
                out[cb + 3 * kk] = ge
                out[cb + 3 * kk + 1] = um1
                out[cb + 3 * kk + 2] = th0 + dthm1
                if ncand < NCAND:
                    ncand += 1
        dthm1 = dth
        gm2 = gm1
        gm1 = g
        um1 = u
    # refine every candidate; the distinct refined minima (gap, u, theta) replace the estimates in
    # place, sorted by gap (entry nref <= c: only candidates already refined are overwritten)
    if seeds.shape[0] > 0:
        seeds[0] = 0.0
    nref = 0
    for c in range(ncand):
        us = out[cb + 3 * c + 1]
        ts = out[cb + 3 * c + 2]
        ok, u, th = _refine(us, ts, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT)
        if not ok:
            continue
        dup = False
        for j in range(nref):
            if abs(u - out[cb + 3 * j + 1]) < 1e-7:
                dup = True
        if dup:
            continue
        gr = _gap_at(u, th, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT)
        if gr >= margin:
            continue
        if seeds.shape[0] > 0:
            m = int(seeds[0])
            seeds[1 + 2 * m] = u
            seeds[2 + 2 * m] = th
            seeds[0] = m + 1
        kk = nref
        while kk > 0 and out[cb + 3 * (kk - 1)] > gr:
            out[cb + 3 * kk] = out[cb + 3 * (kk - 1)]
            out[cb + 3 * kk + 1] = out[cb + 3 * (kk - 1) + 1]
            out[cb + 3 * kk + 2] = out[cb + 3 * (kk - 1) + 2]
            kk -= 1
        out[cb + 3 * kk] = gr
        out[cb + 3 * kk + 1] = u
        out[cb + 3 * kk + 2] = th
        nref += 1
    return _write_sorted(nref, cb, margin, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22,
                         P, WT, RT, out)


@njit(cache=True)
def _write_sorted(nref, cb, margin, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT, out):
    """Write the contacts of the nref minima (gap, u, theta) sorted at out[cb:], deepest first,
    whose gap is below margin, into the slots 0 ... NCONT-1 (the list lies in the last slot: an
    entry is read before its slot is written); zero the unused slots. Returns their number."""
    nfound = 0
    for c in range(nref):
        if nfound >= NCONT or out[cb + 3 * c] >= margin:
            break
        u = out[cb + 3 * c + 1]
        th = out[cb + 3 * c + 2]
        if _write_contact(u, th, nfound, margin, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22,
                          P, WT, RT, out):
            nfound += 1
    for k in range(nfound, NCONT):
        for j in range(ND):
            out[k * ND + j] = 0.0
    return nfound


#: per-contact state of the warm-started detection: [0] valid, [1] calls since the last scan,
#: [2:6] pose of the last scan (py, pz, R01, R21), [6] number of seeds, [7:7+2 NCAND] seeds
#: (u, theta), [7+2 NCAND:] the seeds' u at the scan
NCACHE = 7 + 3 * NCAND
#: scan margin of the warm start (m): every local minimum of the gap below it is kept as a seed
CACHE_MARGIN = 1.0e-3
#: the last scan stays valid while the wheel moves less than this laterally and vertically (m) ...
CACHE_DPOS = 1.0e-4
#: ... its axle turns by less than this in yaw and roll (rad), and for at most this many calls
CACHE_DROT = 2.0e-4
CACHE_CALLS = 200
#: ... and while every seed lies on the tread (roller slope below tan 20 deg) and has moved less
#: than this on the wheel since the scan (m): on the flange root and flank, minima split and merge
CACHE_MAX_SLOPE = 0.364
CACHE_DU = 2.5e-4


@njit(cache=True)
def _gap_slope_at(u, th, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT):
    """Radial gap (m) and roller-profile slope (-) at the wheel surface point (u, theta)."""
    r = _spline0(WT, P[I_WY0], P[I_WH], int(P[I_WN]), u)
    bx = r * math.sin(th)
    bz = -r * math.cos(th)
    Px = px + R00 * bx + R01 * u + R02 * bz
    Py = py + R10 * bx + R11 * u + R12 * bz
    Pz = pz + R20 * bx + R21 * u + R22 * bz
    f, f1, f2 = _spline(RT, P[I_RY0], P[I_RH], int(P[I_RN]), Py - P[I_YC])
    if P[I_RC] == 0.0:
        return Pz - P[I_ZC] - f, f1
    dx = Px - P[I_XC]
    dz = Pz - P[I_ZC]
    return math.sqrt(dx * dx + dz * dz) - (P[I_RC] + f), f1


@njit(cache=True)
def contact_points_cached(px, py, pz, rx, ry, rz, P, WT, RT, out, cache):
    """:func:`contact_points` (margin 0) warm-started from the previous call.

    A full scan with margin CACHE_MARGIN keeps every local minimum of the gap below 1 mm (the
    contacts and the near contacts) as seeds. While the wheel stays within CACHE_DPOS /
    CACHE_DROT of the scanned pose, for at most CACHE_CALLS calls, and while every seed stays on
    the tread (roller slope below CACHE_MAX_SLOPE) within CACHE_DU of where the scan found it,
    the seeds are only refined by Newton at the new pose. No minimum that was more than 1 mm open
    at the scan can close within such a motion, and on the tread minima neither split nor merge,
    so the contacts found are those of a full scan, to the round-off of the refinement
    (tests/test_contact_geometry.py). Otherwise it scans again: near the flange every call scans.
    """
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rotation(rx, ry, rz)
    o_s = 7
    o_u0 = 7 + 2 * NCAND
    if (cache[0] > 0.0 and cache[1] < CACHE_CALLS and abs(py - cache[2]) < CACHE_DPOS
            and abs(pz - cache[3]) < CACHE_DPOS and abs(R01 - cache[4]) < CACHE_DROT
            and abs(R21 - cache[5]) < CACHE_DROT):
        ns = int(cache[6])
        cb = (NCONT - 1) * ND
        nref = 0
        good = True
        for k in range(ns):
            ok, u, th = _refine(cache[o_s + 2 * k], cache[o_s + 1 + 2 * k], px, py, pz, R00, R01, R02,
                                R10, R11, R12, R20, R21, R22, P, WT, RT)
            if not ok or abs(u - cache[o_u0 + k]) > CACHE_DU:
                good = False
                break
            for j in range(k):
                if abs(u - cache[o_s + 2 * j]) < 1e-7:
                    good = False             # two seeds fell into one minimum
            if not good:
                break
            g, f1 = _gap_slope_at(u, th, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT)
            if abs(f1) > CACHE_MAX_SLOPE:
                good = False
                break
            cache[o_s + 2 * k] = u
            cache[o_s + 1 + 2 * k] = th
            kk = nref
            while kk > 0 and out[cb + 3 * (kk - 1)] > g:
                out[cb + 3 * kk] = out[cb + 3 * (kk - 1)]
                out[cb + 3 * kk + 1] = out[cb + 3 * (kk - 1) + 1]
                out[cb + 3 * kk + 2] = out[cb + 3 * (kk - 1) + 2]
                kk -= 1
            out[cb + 3 * kk] = g
            out[cb + 3 * kk + 1] = u
            out[cb + 3 * kk + 2] = th
            nref += 1
        if good:
            cache[1] += 1.0
            return _write_sorted(nref, cb, 0.0, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22,
                                 P, WT, RT, out)
    # full scan with the wide margin: contacts and near contacts become the seeds
    ns = _detect(px, py, pz, rx, ry, rz, P, WT, RT, CACHE_MARGIN, out, cache[6:o_u0])
    cache[0] = 1.0
    cache[1] = 0.0
    cache[2] = py
    cache[3] = pz
    cache[4] = R01
    cache[5] = R21
    for k in range(int(cache[6])):
        cache[o_u0 + k] = cache[o_s + 2 * k]
    # keep only the touching points (gap < 0; _detect sorts them deepest first)
    nfound = 0
    for k in range(ns):
        if out[k * ND + 12] < 0.0:
            nfound += 1
    for k in range(nfound, NCONT):
        for j in range(ND):
            out[k * ND + j] = 0.0
    return nfound


@njit(cache=True)
def wheel_roller_kernel(px, py, pz, rx, ry, rz, vx, vy, vz, wbx, wby, wbz, theta_r, omega_r,
                        P, WT, RT, KT, out):
    """Hot path: generalized forces of one wheel–roller contact.

    Parameters
    ----------
    px, py, pz : wheelset centre position (m, global). rx, ry, rz : rotation vector (rad, total).
    vx, vy, vz : wheelset centre velocity (m/s, global). wbx, wby, wbz : angular velocity (rad/s,
    body frame). theta_r : roller angle (rad; unused, the roller is a body of revolution).
    omega_r : roller angular speed about +y (rad/s). P, WT, RT, KT : ``pair.params``,
    ``pair.wheel_table``, ``pair.roller_table``, ``pair.kalker``. out : diagnostics buffer of
    length DIAG_SIZE, or an empty array.

    Returns
    -------
    (Fx, Fy, Fz, Mx, My, Mz, T_roller): force on the wheelset (N, global), torque on the wheelset
    (N m, body frame), torque on the roller about +y (N m).
    """
    buf = out
    if out.shape[0] < DIAG_SIZE:
        buf = np.empty(DIAG_SIZE)
    n = contact_points(px, py, pz, rx, ry, rz, P, WT, RT, 0.0, buf)
    return _contact_forces(n, buf, px, py, pz, rx, ry, rz, vx, vy, vz, wbx, wby, wbz, omega_r, P, KT)


@njit(cache=True)
def wheel_roller_kernel_cached(px, py, pz, rx, ry, rz, vx, vy, vz, wbx, wby, wbz, theta_r, omega_r,
                               P, WT, RT, KT, out, cache):
    """:func:`wheel_roller_kernel` with a warm-started contact detection (:func:`contact_points_cached`):
    the same forces (to the Newton round-off of the refinement), about half the cost in steady
    running. ``out`` must hold DIAG_SIZE floats, ``cache`` NCACHE floats (zeros at the start)."""
    n = contact_points_cached(px, py, pz, rx, ry, rz, P, WT, RT, out, cache)
    return _contact_forces(n, out, px, py, pz, rx, ry, rz, vx, vy, vz, wbx, wby, wbz, omega_r, P, KT)


@njit(cache=True)
def _contact_forces(n, buf, px, py, pz, rx, ry, rz, vx, vy, vz, wbx, wby, wbz, omega_r, P, KT):
    """Hertz + Kalker + Polach and the generalized forces of the n contacts detected in buf."""
    if n == 0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rotation(rx, ry, rz)
    wx = R00 * wbx + R01 * wby + R02 * wbz
    wy = R10 * wbx + R11 * wby + R12 * wbz
    wz = R20 * wbx + R21 * wby + R22 * wbz
    rail = P[I_RC] == 0.0
    xc = P[I_XC]
    zc = P[I_ZC]
    G = P[I_G]
    Es = P[I_ESTAR]
    FX = 0.0
    FY = 0.0
    FZ = 0.0
    MX = 0.0
    MY = 0.0
    MZ = 0.0
    TR = 0.0
    for k in range(n):
        o = k * ND
        cx = buf[o + 4]
        cy = buf[o + 5]
        cz = buf[o + 6]
        nx = buf[o + 7]
        ny = buf[o + 8]
        nz = buf[o + 9]
        delta = buf[o + 13]
        A = buf[o + 25]
        B = buf[o + 26]
        Ne, a, b, p0 = hertz_from_penetration(delta, A, B, Es)
        # contact frame
        l1 = math.sqrt(nx * nx + nz * nz)
        t1x, t1y, t1z = nz / l1, 0.0, -nx / l1
        t2x = ny * t1z - nz * t1y
        t2y = nz * t1x - nx * t1z
        t2z = nx * t1y - ny * t1x
        # velocities of wheel and roller material at the contact point
        ax = cx - px
        ay = cy - py
        az = cz - pz
        vwx = vx + wy * az - wz * ay
        vwy = vy + wz * ax - wx * az
        vwz = vz + wx * ay - wy * ax
        if rail:
            vrx, vrz = 0.0, 0.0
            om = 0.0
        else:
            vrx = omega_r * (cz - zc)
            vrz = -omega_r * (cx - xc)
            om = omega_r
        relx = vwx - vrx
        rely = vwy
        relz = vwz - vrz
        ddelta = -(relx * nx + rely * ny + relz * nz)
        # the damping fades in over the first DAMPING_RAMP of approach (smoothstep): a contact
        # closing at speed starts from N = 0 (docs/contact.md "Flange contact")
        cd = P[I_DAMP]
        if delta < DAMPING_RAMP:
            x = delta / DAMPING_RAMP
            cd *= x * x * (3.0 - 2.0 * x) if x > 0.0 else 0.0
        N = Ne + cd * ddelta
        if N < 0.0:
            N = 0.0
        V = abs((vx - vrx) * t1x + (vz - vrz) * t1z)
        if V < P[I_VMIN]:
            V = P[I_VMIN]
        w1 = relx * t1x + rely * t1y + relz * t1z
        w2 = relx * t2x + rely * t2y + relz * t2z
        xi = w1 / V
        eta = w2 / V
        phi = (wx * nx + (wy - om) * ny + wz * nz) / V
        mu = falling_friction(P[I_MU0], P[I_FA], P[I_FB], math.sqrt(w1 * w1 + w2 * w2))
        C11, C22, C23, C33 = kalker_lookup(KT, a / b) if b > 0.0 else (0.0, 0.0, 0.0, 0.0)
        Fp1, Fp2 = polach_forces(xi, eta, phi, N, mu, G, a, b, C11, C22, C23, P[I_KA], P[I_KS])
        T1 = -Fp1
        T2 = -Fp2
        Fx = N * nx + T1 * t1x + T2 * t2x
        Fy = N * ny + T1 * t1y + T2 * t2y
        Fz = N * nz + T1 * t1z + T2 * t2z
        FX += Fx
        FY += Fy
        FZ += Fz
        MX += ay * Fz - az * Fy
        MY += az * Fx - ax * Fz
        MZ += ax * Fy - ay * Fx
        if not rail:
            TR -= (cz - zc) * Fx - (cx - xc) * Fz
        buf[o + 14] = N
        buf[o + 15] = T1
        buf[o + 16] = T2
        buf[o + 17] = xi
        buf[o + 18] = eta
        buf[o + 19] = phi
        buf[o + 20] = a
        buf[o + 21] = b
        buf[o + 22] = p0
        buf[o + 23] = mu
        buf[o + 32] = 1.5 * Ne / delta if delta > 0.0 else 0.0
    # body-frame torque: R^T M
    mbx = R00 * MX + R10 * MY + R20 * MZ
    mby = R01 * MX + R11 * MY + R21 * MZ
    mbz = R02 * MX + R12 * MY + R22 * MZ
    return FX, FY, FZ, mbx, mby, mbz, TR


@njit(cache=True)
def generalized_forces(q, q_t, ref, P, WT, RT, KT, out, gf):
    """Array form for an ObjectGenericODE2 with nodeNumbers = [wheelset (RotationRotationVector),
    roller (Node1D)]: q, q_t (7,) without reference, ref (7,) reference coordinates; writes the 7
    generalized forces into gf and returns it."""
    r = wheel_roller_kernel(q[0] + ref[0], q[1] + ref[1], q[2] + ref[2],
                            q[3] + ref[3], q[4] + ref[4], q[5] + ref[5],
                            q_t[0], q_t[1], q_t[2], q_t[3], q_t[4], q_t[5],
                            q[6] + ref[6], q_t[6], P, WT, RT, KT, out)
    for i in range(7):
        gf[i] = r[i]
    return gf


def make_force_user_function(pair: WheelRollerPair, reference=(0.0,) * 7, diagnostics=None):
    """A forceUserFunction(mbs, t, itemNumber, q, q_t) -> list of 7 floats for
    ``ObjectGenericODE2(nodeNumbers=[wheelsetNode, rollerNode], forceUserFunction=...)``.

    reference: the 7 reference coordinates of the two nodes (position, rotation vector, roller
    angle); diagnostics: optional float64 array of length DIAG_SIZE refreshed at every call.
    (A closure: for pickling, write the same three lines at module level.)
    """
    P, WT, RT, KT = pair.params, pair.wheel_table, pair.roller_table, pair.kalker
    r0, r1, r2, r3, r4, r5, r6 = (float(v) for v in reference)
    out = diagnostics if diagnostics is not None else np.zeros(DIAG_SIZE)
    kernel = wheel_roller_kernel

    def force_user_function(mbs, t, itemNumber, q, q_t):
        return list(kernel(q[0] + r0, q[1] + r1, q[2] + r2, q[3] + r3, q[4] + r4, q[5] + r5,
                           q_t[0], q_t[1], q_t[2], q_t[3], q_t[4], q_t[5], q[6] + r6, q_t[6],
                           P, WT, RT, KT, out))

    return force_user_function


def tread_free_play(left: WheelRollerPair, right: WheelRollerPair, angle_max: float = math.radians(15.0),
                    y_max: float = 0.02, step: float = 2.0e-5) -> tuple[float, float]:
    """Lateral free play of a level wheelset (m): the largest shifts to the left (+) and to the
    right (returned as a positive number) at which the touching points of both wheels still have
    contact angles below ``angle_max`` (15 deg: on the tread or the lowest flange root).

    The level wheelset is shifted in ``step`` from the centre until the contact angle of the
    touching point of either wheel exceeds ``angle_max`` (the flange root or the flange takes
    over). A wheelset placed beyond it starts with its flange inside the roller: S1002 on the
    60E1 1:20 roller has 6.08 mm (the contact jumps from 6.5 deg to 24 deg there and to 70 deg
    at 6.37 mm, docs/contact.md); pushing the wheelset further needs a lateral force of the
    order of the wheel load times tan(angle_max).
    """
    out = []
    for sign in (1.0, -1.0):
        y_ok = 0.0
        n = int(round(y_max / step))
        for k in range(n + 1):
            y = sign * k * step
            flange = False
            for pair in (left, right):
                c = pair.contacts([pair.origin[0], pair.origin[1] + y, pair.origin[2]], [0.0, 0.0, 0.0],
                                  margin=1.0)
                if not c or abs(c[0]["contact_angle"]) > angle_max:
                    flange = True
                    break
            if flange:
                break
            y_ok = k * step
        out.append(y_ok)
    return out[0], out[1]
