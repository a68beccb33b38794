"""Tangential contact of one contact point: the contact frame, the rolling speed, the creepages
and the tangential law's forces (Polach, FASTSIM or FaStrip) with Kalker's coefficients.

- Contact frame: n the roller surface normal (from roller into wheel, :mod:`.geometry`);
  t1 = e_y x n / |e_y x n| (rolling direction, +x at the top of the roller), t2 = n x t1.
- Creepages (positive in braking): xi = (v_w - v_r).t1 / V, eta = (v_w - v_r).t2 / V,
  phi = (omega_w - omega_r e_y).n / V with v_w, v_r the velocities of wheel and roller material at
  the contact point and V = max(|(v_centre - v_r).t1|, v_min) the rolling speed (roller: its
  surface speed relative to the wheelset centre; rail: the wheelset speed). The contact moves over
  the counter-body in the direction sign((v_centre - v_r).t1) of t1 (:func:`rolling_direction`):
  its leading edge, which FASTSIM and FaStrip need, is on that side.
- Forces on the wheel: (T_long, T_lat) = -(the law's forces along the creepages) along (t1, t2),
  friction falling with the slip speed |v_w - v_r| (:func:`.polach.falling_friction`), Kalker's
  coefficients at a/b.

The tangential law of a contact is ``P[I_TLAW]`` (:data:`TANGENTIAL_LAWS`): 0 Polach (the
default, the paper's), 1 FASTSIM (:mod:`.fastsim`), 2 FaStrip (:mod:`.fastrip`); ``P[I_TKF]`` is
the factor on Kalker's coefficients of FASTSIM and FaStrip (Polach has its k_A, k_S). The two
entries follow the parameter vector of :mod:`.layout` (``N_PARAMS``): a pair's ``params`` has
``N_PARAMS_TANGENTIAL`` entries (docs/tangential_laws.md).

:func:`longitudinal_creep_force` is the same choice for a pure longitudinal creepage (the reduced
rig's wheel-roller contacts, the virtual track's adhesion): Polach's
:func:`.polach.polach_longitudinal` or the closed forms :func:`.fastsim.fastsim_longitudinal`,
:func:`.fastrip.fastrip_longitudinal`, each returning (F, dF/ds).
"""

from __future__ import annotations

import math

from numba import njit

from .fastrip import fastrip_forces, fastrip_longitudinal
from .fastsim import fastsim_forces, fastsim_longitudinal
from .kalker import kalker_lookup
from .layout import I_FA, I_FB, I_G, I_KA, I_KS, I_MU0, I_VMIN, N_PARAMS
from .polach import falling_friction, polach_forces, polach_longitudinal

#: tangential law ids (compile-time constants of :func:`tangential_forces`)
TLAW_POLACH, TLAW_FASTSIM, TLAW_FASTRIP = 0, 1, 2
#: the tangential laws by name (the ``tangential_law`` of a patch): name -> id
TANGENTIAL_LAWS: dict[str, int] = {"polach": TLAW_POLACH, "fastsim": TLAW_FASTSIM, "fastrip": TLAW_FASTRIP}

#: parameter-vector entries of the tangential law, after the :mod:`.layout` vector: the law id and
#: the factor on Kalker's coefficients of FASTSIM and FaStrip
I_TLAW, I_TKF = N_PARAMS, N_PARAMS + 1
N_PARAMS_TANGENTIAL = N_PARAMS + 2


@njit(cache=True)
def contact_frame(nx, ny, nz):
    """Tangent directions (t1x, t1y, t1z, t2x, t2y, t2z) of the contact with normal n."""
    l1 = math.sqrt(nx * nx + nz * nz)
    t1x, t1y, t1z = nz / l1, 0.0, -nx / l1
    t2x = ny * t1z - nz * t1y
    t2y = nz * t1x - nx * t1z
    t2z = nx * t1y - ny * t1x
    return t1x, t1y, t1z, t2x, t2y, t2z


@njit(cache=True, inline="always")
def point_slip(cx, cy, cz, nx, ny, nz, px, py, pz, vx, vy, vz, wx, wy, wz, omega_r, rail, xc, zc):
    """The kinematics of the contact point (cx, cy, cz) with normal n on the wheelset at (px, py, pz)
    moving at (vx, vy, vz), turning at (wx, wy, wz) (global), on a roller (axis at xc, zc) turning
    at omega_r, or a rail: the contact frame (t1, t2), the lever arm from the wheelset centre
    (ax, ay, az), the roller material's velocity (vrx, vrz), its angular speed om, the slip velocity
    rel = v_w - v_r and the normal approach rate ddelta = -rel . n."""
    t1x, t1y, t1z, t2x, t2y, t2z = contact_frame(nx, ny, nz)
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
    return t1x, t1y, t1z, t2x, t2y, t2z, ax, ay, az, vrx, vrz, om, relx, rely, relz, ddelta


@njit(cache=True, inline="always")
def point_load(N, T1, T2, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, ax, ay, az, cx, cz, rail, xc, zc):
    """The force (Fx, Fy, Fz) on the wheel of a contact point (normal force N along n, tangential
    T1, T2 along t1, t2), its moment about the wheelset centre (lever arm ax, ay, az) and the
    moment tr of the opposite force on the roller about +y, with the sign the kernels subtract
    (0 on a rail)."""
    Fx = N * nx + T1 * t1x + T2 * t2x
    Fy = N * ny + T1 * t1y + T2 * t2y
    Fz = N * nz + T1 * t1z + T2 * t2z
    tr = 0.0 if rail else (cz - zc) * Fx - (cx - xc) * Fz
    return Fx, Fy, Fz, ay * Fz - az * Fy, az * Fx - ax * Fz, ax * Fy - ay * Fx, tr


@njit(cache=True)
def rolling_speed(vx, vz, vrx, vrz, t1x, t1z, P):
    """Rolling speed V (m/s) of the creepage denominators: the wheelset centre's speed relative to
    the roller material at the contact along t1, floored at P[I_VMIN]."""
    V = abs((vx - vrx) * t1x + (vz - vrz) * t1z)
    if V < P[I_VMIN]:
        V = P[I_VMIN]
    return V


@njit(cache=True)
def rolling_direction(vx, vz, vrx, vrz, t1x, t1z):
    """+1.0 when the contact moves over the roller (rail) material along +t1 (its leading edge on
    the +t1 side), else -1.0."""
    return 1.0 if (vx - vrx) * t1x + (vz - vrz) * t1z >= 0.0 else -1.0


@njit(cache=True)
def creepages(relx, rely, relz, V, wx, wy, wz, om, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z):
    """Creepages (xi, eta, phi) and slip velocities (w1, w2) along t1, t2 (m/s) from the slip
    velocity rel = v_w - v_r (global), the rolling speed V, the wheel's angular velocity
    (wx, wy, wz) (global) and the roller's om about +y (rad/s)."""
    w1 = relx * t1x + rely * t1y + relz * t1z
    w2 = relx * t2x + rely * t2y + relz * t2z
    xi = w1 / V
    eta = w2 / V
    phi = (wx * nx + (wy - om) * ny + wz * nz) / V
    return xi, eta, phi, w1, w2


@njit(cache=True)
def tangential_forces(xi, eta, phi, w1, w2, N, a, b, P, KT, rdir=1.0):
    """Tangential forces on the wheel (T_long along t1, T_lat along t2, N) and the friction
    coefficient mu, for the normal force N and the Hertz semi-axes a, b; P the parameter vector
    (friction, G, k_A, k_S, the tangential law), KT the Kalker table (:func:`.kalker.kalker_table`),
    rdir the rolling direction (:func:`rolling_direction`; for Polach, the sign of its spin term)."""
    mu = falling_friction(P[I_MU0], P[I_FA], P[I_FB], math.sqrt(w1 * w1 + w2 * w2))
    C11, C22, C23, C33 = kalker_lookup(KT, a / b) if b > 0.0 else (0.0, 0.0, 0.0, 0.0)
    law = P[I_TLAW] if P.shape[0] > I_TLAW else 0.0
    if law == 1.0:
        Fp1, Fp2 = fastsim_forces(xi, eta, phi, N, mu, P[I_G], a, b, C11, C22, C23, P[I_TKF], rdir)
    elif law == 2.0:
        Fp1, Fp2 = fastrip_forces(xi, eta, phi, N, mu, P[I_G], a, b, C11, C22, C23, P[I_TKF], rdir)
    else:
        # Polach's spin term is written for rolling in +x: rolling in -x is its mirror image, in
        # which the spin changes sign (xi too, but Polach is odd in xi, and Fx turns back with it)
        Fp1, Fp2 = polach_forces(xi, eta, phi if rdir >= 0.0 else -phi, N, mu, P[I_G], a, b, C11, C22, C23,
                                 P[I_KA], P[I_KS])
    return -Fp1, -Fp2, mu


@njit(cache=True)
def longitudinal_creep_force(law, s, Q, mu, G, ab, C11, k_A, k_S, kf):
    """Longitudinal creep force F (N, sign of s) and dF/ds (N) of the tangential law ``law``
    (:data:`TANGENTIAL_LAWS`) at creepage s: Polach with k_A, k_S, or FASTSIM / FaStrip in closed
    form with the factor kf on C11. Q (N) load, mu friction, G (Pa), ab (m^2) product of the
    semi-axes, C11 Kalker's coefficient."""
    if law == TLAW_FASTSIM:
        return fastsim_longitudinal(s, Q, mu, G, ab, C11, kf)
    if law == TLAW_FASTRIP:
        return fastrip_longitudinal(s, Q, mu, G, ab, C11, kf)
    return polach_longitudinal(s, Q, mu, G, ab, C11, k_A, k_S)
