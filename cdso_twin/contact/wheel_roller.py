"""Wheel–roller (and wheel–rail) contact: the pair of profiles, materials and friction, and the
entry points of the hot path.

One :class:`WheelRollerPair` describes one wheel of a wheelset and its counter-body: a roller of
radius ``r_roller`` (m) turning about an axis parallel to the global y axis, or, with
``r_roller = inf``, a straight rail along x. Everything that depends only on the profiles is
precomputed into uniform cubic-spline tables over the lateral coordinate and a parameter vector;
the per-call work of :func:`wheel_roller_kernel` is a scan of the wheel slices, a Newton
refinement of a few contact points, Hertz, Kalker, the tangential law (Polach by default,
FASTSIM or FaStrip: ``tangential_law``) and the generalized forces.

The hot path lives in one module per concept (the module table of docs/contact.md); this module
re-exports its public names, so that ``from cdso_twin.contact.wheel_roller import ...`` keeps
working:

- :mod:`.frames`: frames and conventions, :func:`rotation_matrix`;
- :mod:`.layout`: the parameter vector (``I_*``) and the diagnostics (``DIAG_NAMES``, ``D``,
  ``D_*``, ``ND``, ``NCONT``, ``DIAG_SIZE``);
- :mod:`.splines`: the profile tables;
- :mod:`.geometry`: gap, Newton refinement and contact quantities at one wheel point;
- :mod:`.detection`: :func:`contact_points`, :func:`contact_points_cached` (``NCACHE``);
- :mod:`.normal`, :mod:`.tangential`: the forces of one contact point;
- :mod:`.kernel`: :func:`wheel_roller_kernel`, :func:`wheel_roller_kernel_cached`,
  :func:`generalized_forces`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .detection import (
    CACHE_CALLS,
    CACHE_DPOS,
    CACHE_DROT,
    CACHE_DU,
    CACHE_MARGIN,
    CACHE_MAX_SLOPE,
    NCACHE,
    NCAND,
    contact_points,
    contact_points_cached,
    detect_contacts,
)
from .frames import rotation_matrix
from .hertz import effective_modulus
from .kalker import kalker_table
from .kernel import NQ, generalized_forces, wheel_roller_kernel, wheel_roller_kernel_cached
from .layout import (
    D,
    D_GAP,
    DIAG_NAMES,
    DIAG_SIZE,
    I_DAMP,
    I_ESTAR,
    I_FA,
    I_FB,
    I_G,
    I_KA,
    I_KS,
    I_MARGIN,
    I_MU0,
    I_RC,
    I_RH,
    I_RN,
    I_RY0,
    I_SCAN,
    I_SIGMA,
    I_VMIN,
    I_WH,
    I_WN,
    I_WY0,
    I_XC,
    I_YC,
    I_YTAPE,
    I_ZC,
    N_PARAMS,
    NCONT,
    ND,
)
from .normal import DAMPING_RAMP
from .polach import POLACH_SETS, PolachSet
from .profiles import Profile, ProfileError, rail_60e1, wheel_s1002
from .splines import spline_table
from .tangential import I_TKF, I_TLAW, N_PARAMS_TANGENTIAL, TANGENTIAL_LAWS
from .zone import I_ZH, I_ZS0, I_ZS1, N_PARAMS_ZONE

__all__ = [
    "Y_TAPE", "HALF_GAUGE", "WheelRollerPair", "make_force_user_function", "tread_free_play",
    "wheel_roller_kernel", "wheel_roller_kernel_cached", "generalized_forces", "contact_points",
    "contact_points_cached", "detect_contacts", "rotation_matrix", "spline_table",
    "NCONT", "DIAG_NAMES", "ND", "D", "DIAG_SIZE", "NCAND", "NCACHE", "NQ", "DAMPING_RAMP",
    "CACHE_MARGIN", "CACHE_DPOS", "CACHE_DROT", "CACHE_CALLS", "CACHE_MAX_SLOPE", "CACHE_DU",
    "I_SIGMA", "I_RC", "I_XC", "I_YC", "I_ZC", "I_WY0", "I_WH", "I_WN", "I_RY0", "I_RH", "I_RN",
    "I_SCAN", "I_G", "I_ESTAR", "I_DAMP", "I_MU0", "I_FA", "I_FB", "I_KA", "I_KS", "I_VMIN",
    "I_MARGIN", "I_YTAPE", "N_PARAMS", "I_TLAW", "I_TKF", "N_PARAMS_TANGENTIAL", "TANGENTIAL_LAWS",
]

#: Lateral position of the tape circle (s = 0) from the wheelset centre: back-to-back 1360 mm / 2
#: + 70 mm (S1002: tape circle 70 mm from the flange back).
Y_TAPE = 0.750
#: Half the track gauge, measured 14 mm below the top of the rail/roller profile.
HALF_GAUGE = 1.435 / 2.0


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
    tangential_law : "polach" (default: the set's k_A, k_S), "fastsim" or "fastrip"
        (:data:`.tangential.TANGENTIAL_LAWS`, docs/tangential_laws.md).
    kalker_factor : factor on Kalker's coefficients of FASTSIM and FaStrip (1: Kalker's).
    v_min : floor of the rolling speed in the creepage denominators (m/s).
    flange_zone_deg : the wheel profile slopes (deg) between which the contact passes from Hertz
        points to the flange zone's strips (:mod:`.strips`, docs/contact.md "Flange contact"),
        (14, 18) by default; None: Hertz points everywhere (the model before issue 8).
    strip_step : spacing of the flange zone's strips in the wheel's lateral coordinate (m).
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
    tangential_law: str = "polach"
    kalker_factor: float = 1.0
    v_min: float = 0.5
    flange_zone_deg: tuple[float, float] | None = (14.0, 18.0)
    strip_step: float = 1.0e-4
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
        if self.tangential_law not in TANGENTIAL_LAWS:
            raise ValueError(f"tangential_law must be one of {list(TANGENTIAL_LAWS)}, got {self.tangential_law!r}")
        if not self.kalker_factor > 0.0:
            raise ValueError(f"kalker_factor must be positive, got {self.kalker_factor}")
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
        P = np.zeros(N_PARAMS_ZONE)     # the layout vector (N_PARAMS) + the tangential law's + the zone's
        P[[I_SIGMA, I_RC, I_XC, I_YC, I_ZC]] = sigma, (0.0 if rail else self.r_roller), 0.0, y_c, 0.0
        P[[I_WY0, I_WH, I_WN, I_RY0, I_RH, I_RN]] = wy0, wh, wn, ry0, rh, rn
        P[[I_SCAN, I_G, I_ESTAR, I_DAMP]] = self.scan_step, self.G, effective_modulus(self.G, self.nu), self.damping
        P[[I_MU0, I_FA, I_FB, I_KA, I_KS, I_VMIN, I_MARGIN, I_YTAPE]] = (
            mu0, fA, fB, fs.k_A, fs.k_S, self.v_min, 0.0, Y_TAPE)
        P[[I_TLAW, I_TKF]] = float(TANGENTIAL_LAWS[self.tangential_law]), self.kalker_factor
        if self.flange_zone_deg is not None:
            P[[I_ZS0, I_ZS1, I_ZH]] = (*flange_zone_bounds(wp, *self.flange_zone_deg), self.strip_step)
        # roller axis (or rail top) height: the centred, level wheelset at z = 0 just touches
        P[I_ZC] = -(self.r_wheel + (0.0 if rail else self.r_roller))
        buf = np.zeros(DIAG_SIZE)
        for _ in range(4):
            n = contact_points(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, P, wt, rt, 1.0, buf)
            if n == 0:
                raise ProfileError(rp.name, "wheel and roller profiles do not overlap laterally")
            P[I_ZC] += buf[D_GAP]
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


def flange_zone_bounds(profile: Profile, angle0_deg: float, angle1_deg: float) -> tuple[float, float]:
    """The wheel profile coordinates (s0, s1) in m (flange side negative) where the slope of the
    wheel profile, followed from the tape circle towards the flange, first reaches angle0_deg and
    angle1_deg: the flange zone's lambda rises from 0 at s0 to 1 at s1 (:mod:`.zone`). S1002 with
    (14, 18) deg: s0 = -26.4 mm, s1 = -29.0 mm."""
    if not 0.0 < angle0_deg < angle1_deg < 90.0:
        raise ValueError(f"flange_zone_deg must be two angles 0 < a0 < a1 < 90 deg, got ({angle0_deg}, {angle1_deg})")
    y, z = np.asarray(profile.y, float), np.asarray(profile.z, float)
    flank = y <= 0.0
    ys, zs = y[flank][::-1], z[flank][::-1]          # from the tape circle towards the flange
    if ys.size < 3:
        raise ProfileError(profile.name, "the wheel profile has no flange side (s < 0)")
    ang = np.degrees(np.arctan(-np.gradient(zs, ys)))
    out = []
    for a in (angle0_deg, angle1_deg):
        idx = np.nonzero(ang >= a)[0]
        if idx.size == 0:
            raise ProfileError(profile.name, f"the wheel profile's slope never reaches {a} deg on the flange side")
        i = int(idx[0])
        if i == 0:
            out.append(float(ys[0]))
        else:
            w = (a - ang[i - 1]) / (ang[i] - ang[i - 1])
            out.append(float(ys[i - 1] + w * (ys[i] - ys[i - 1])))
    return out[0], out[1]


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

    # q, q_t: the coordinates Q_X ... Q_ROLLER of kernel.py, as literals (a global or closure
    # lookup per index would cost in this Python-level call)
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
