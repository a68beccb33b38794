"""The hot path: the generalized forces of one wheel on its roller (or rail).

Arguments of the kernels (all numba, scalars and float64 arrays only)
---------------------------------------------------------------------
``px, py, pz``     wheelset centre position (m, global)
``rx, ry, rz``     its rotation vector (rad, total: reference + displacement)
``vx, vy, vz``     its centre velocity (m/s, global)
``wbx, wby, wbz``  its angular velocity (rad/s, **body frame**)
``theta_r``        roller angle (rad; unused, the roller is a body of revolution)
``omega_r``        roller angular speed about +y (rad/s)
``P``              ``pair.params``, the parameter vector (:mod:`.layout`, then the tangential law's
                   entries of :mod:`.tangential`: ``I_TLAW``, ``I_TKF``)
``WT``, ``RT``     ``pair.wheel_table``, ``pair.roller_table``, spline tables (:mod:`.splines`)
``KT``             ``pair.kalker``, Kalker's table at the pair's Poisson's ratio (:mod:`.kalker`)
``out``            diagnostics buffer of DIAG_SIZE floats (:mod:`.layout`); the plain kernel also
                   takes an empty array (it then uses a scratch buffer)
``cache``          warm start only: NCACHE floats per wheel, zeros at the start (:mod:`.detection`)

Returned: the 7 generalized forces ``(Fx, Fy, Fz, Mx, My, Mz, T_roller)``, what
``ObjectGenericODE2.forceUserFunction`` returns: force on the wheelset (N, global), torque on the
wheelset (N m, body frame, as Lie-group rotation coordinates need), torque on the roller about +y
(N m).

The array form :func:`generalized_forces` takes the ObjectGenericODE2's coordinates
``q, q_t, ref`` (7,) of nodeNumbers = [wheelset (RotationRotationVector), roller (Node1D)],
laid out as ``Q_X, Q_Y, Q_Z`` (position), ``Q_RX, Q_RY, Q_RZ`` (rotation vector; in q_t the
body-frame angular velocity) and ``Q_ROLLER`` (roller angle), ``NQ`` = 7 in all.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .detection import NCACHE, contact_points, contact_points_cached, detect_contacts
from .frames import rotation_matrix
from .layout import (
    D_CURV_A,
    D_CURV_B,
    D_DELTA,
    D_ETA,
    D_K_N,
    D_MU,
    D_N,
    D_NX,
    D_NY,
    D_NZ,
    D_P0,
    D_PHI,
    D_S_WHEEL,
    D_SEMI_A,
    D_SEMI_B,
    D_T_LAT,
    D_T_LONG,
    D_X,
    D_XI,
    D_Y,
    D_Z,
    DIAG_SIZE,
    I_DAMP,
    I_ESTAR,
    I_RC,
    I_XC,
    I_ZC,
    ND,
)
from .normal import normal_force
from .strips import STRIP_SUMS, strip_forces, write_strip_blocks, zone_armed
from .tangential import creepages, point_load, point_slip, rolling_direction, rolling_speed, tangential_forces
from .zone import has_zone, zone_weight

# coordinates of the ObjectGenericODE2 (wheelset node, roller node)
Q_X, Q_Y, Q_Z, Q_RX, Q_RY, Q_RZ, Q_ROLLER = 0, 1, 2, 3, 4, 5, 6
NQ = 7


@njit(cache=True)
def wheel_roller_kernel(px, py, pz, rx, ry, rz, vx, vy, vz, wbx, wby, wbz, theta_r, omega_r,
                        P, WT, RT, KT, out):
    """Hot path: generalized forces of one wheel–roller contact (full detection,
    :func:`.detection.contact_points`). Arguments and result: see the module docstring.

    Returns
    -------
    (Fx, Fy, Fz, Mx, My, Mz, T_roller): force on the wheelset (N, global), torque on the wheelset
    (N m, body frame), torque on the roller about +y (N m).
    """
    buf = out
    if out.shape[0] < DIAG_SIZE:
        buf = np.empty(DIAG_SIZE)
    if has_zone(P):             # a fresh scan each call; the cache only carries its flange-zone range
        cache = np.zeros(NCACHE)
        n = detect_contacts(px, py, pz, rx, ry, rz, P, WT, RT, 0.0, buf, cache)
    else:
        cache = np.empty(0)
        n = contact_points(px, py, pz, rx, ry, rz, P, WT, RT, 0.0, buf)
    return _contact_forces(n, buf, px, py, pz, rx, ry, rz, vx, vy, vz, wbx, wby, wbz, omega_r, P, WT, RT, KT,
                           cache)


@njit(cache=True)
def wheel_roller_kernel_cached(px, py, pz, rx, ry, rz, vx, vy, vz, wbx, wby, wbz, theta_r, omega_r,
                               P, WT, RT, KT, out, cache):
    """:func:`wheel_roller_kernel` with a warm-started contact detection (:func:`contact_points_cached`):
    the same forces (to the Newton round-off of the refinement), about half the cost in steady
    running. ``out`` must hold DIAG_SIZE floats, ``cache`` NCACHE floats (zeros at the start)."""
    n = contact_points_cached(px, py, pz, rx, ry, rz, P, WT, RT, out, cache)
    return _contact_forces(n, out, px, py, pz, rx, ry, rz, vx, vy, vz, wbx, wby, wbz, omega_r, P, WT, RT, KT,
                           cache)


@njit(cache=True)
def _contact_forces(n, buf, px, py, pz, rx, ry, rz, vx, vy, vz, wbx, wby, wbz, omega_r, P, WT, RT, KT, cache):
    """Normal and tangential forces of the n contacts detected in buf (their force diagnostics
    are written there) and of the flange zone's strips (:mod:`.strips`, where the cache's last
    scan armed them), summed into the generalized forces. A point at the wheel profile coordinate
    s carries 1 - lambda(s) of its force (:func:`.zone.zone_weight`); a point in the zone
    (lambda = 1) is dropped from the diagnostics, whose blocks then hold the points and the
    strips' two groups."""
    strips = zone_armed(P, cache)
    if n == 0 and not strips:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = rotation_matrix(rx, ry, rz)
    # angular velocity of the wheelset, global
    wx = R00 * wbx + R01 * wby + R02 * wbz
    wy = R10 * wbx + R11 * wby + R12 * wbz
    wz = R20 * wbx + R21 * wby + R22 * wbz
    rail = P[I_RC] == 0.0
    xc = P[I_XC]
    zc = P[I_ZC]
    FX = 0.0
    FY = 0.0
    FZ = 0.0
    MX = 0.0
    MY = 0.0
    MZ = 0.0
    TR = 0.0
    kept = 0
    for k in range(n):
        o = k * ND
        lam = zone_weight(buf[o + D_S_WHEEL], P)
        if lam >= 1.0:
            continue
        cx = buf[o + D_X]
        cy = buf[o + D_Y]
        cz = buf[o + D_Z]
        nx = buf[o + D_NX]
        ny = buf[o + D_NY]
        nz = buf[o + D_NZ]
        delta = buf[o + D_DELTA]
        # the frame, and the velocities of wheel and roller material at the contact point
        (t1x, t1y, t1z, t2x, t2y, t2z, ax, ay, az, vrx, vrz, om, relx, rely, relz,
         ddelta) = point_slip(cx, cy, cz, nx, ny, nz, px, py, pz, vx, vy, vz, wx, wy, wz, omega_r, rail, xc, zc)
        N, kn, a, b, p0 = normal_force(delta, ddelta, buf[o + D_CURV_A], buf[o + D_CURV_B], P[I_ESTAR],
                                       P[I_DAMP])
        V = rolling_speed(vx, vz, vrx, vrz, t1x, t1z, P)
        xi, eta, phi, w1, w2 = creepages(relx, rely, relz, V, wx, wy, wz, om, nx, ny, nz,
                                         t1x, t1y, t1z, t2x, t2y, t2z)
        rdir = rolling_direction(vx, vz, vrx, vrz, t1x, t1z)
        T1, T2, mu = tangential_forces(xi, eta, phi, w1, w2, N, a, b, P, KT, rdir)
        if lam > 0.0:
            N *= 1.0 - lam
            T1 *= 1.0 - lam
            T2 *= 1.0 - lam
        Fx, Fy, Fz, mx, my, mz, tr = point_load(N, T1, T2, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, ax, ay, az,
                                                cx, cz, rail, xc, zc)
        FX += Fx
        FY += Fy
        FZ += Fz
        MX += mx
        MY += my
        MZ += mz
        TR -= tr
        buf[o + D_N] = N
        buf[o + D_T_LONG] = T1
        buf[o + D_T_LAT] = T2
        buf[o + D_XI] = xi
        buf[o + D_ETA] = eta
        buf[o + D_PHI] = phi
        buf[o + D_SEMI_A] = a
        buf[o + D_SEMI_B] = b
        buf[o + D_P0] = p0
        buf[o + D_MU] = mu
        buf[o + D_K_N] = kn
        if kept < k:                     # close the gap of a dropped point
            for j in range(ND):
                buf[kept * ND + j] = buf[o + j]
        kept += 1
    if strips:
        sums = np.empty((2, STRIP_SUMS))
        sFX, sFY, sFZ, sMX, sMY, sMZ, sTR = strip_forces(px, py, pz, rx, ry, rz, vx, vy, vz, wx, wy, wz, omega_r,
                                                         P, WT, RT, KT, cache, sums)
        FX += sFX
        FY += sFY
        FZ += sFZ
        MX += sMX
        MY += sMY
        MZ += sMZ
        TR += sTR
        kept = write_strip_blocks(sums, kept, buf)
    if kept != n:                        # the detection zeroed the blocks from n on
        for j in range(kept * ND, DIAG_SIZE):
            buf[j] = 0.0
    # body-frame torque: R^T M
    mbx = R00 * MX + R10 * MY + R20 * MZ
    mby = R01 * MX + R11 * MY + R21 * MZ
    mbz = R02 * MX + R12 * MY + R22 * MZ
    return FX, FY, FZ, mbx, mby, mbz, TR


@njit(cache=True)
def generalized_forces(q, q_t, ref, P, WT, RT, KT, out, gf):
    """Array form for an ObjectGenericODE2 with nodeNumbers = [wheelset (RotationRotationVector),
    roller (Node1D)]: q, q_t (NQ,) without reference, ref (NQ,) reference coordinates; writes the 7
    generalized forces into gf and returns it."""
    r = wheel_roller_kernel(q[Q_X] + ref[Q_X], q[Q_Y] + ref[Q_Y], q[Q_Z] + ref[Q_Z],
                            q[Q_RX] + ref[Q_RX], q[Q_RY] + ref[Q_RY], q[Q_RZ] + ref[Q_RZ],
                            q_t[Q_X], q_t[Q_Y], q_t[Q_Z], q_t[Q_RX], q_t[Q_RY], q_t[Q_RZ],
                            q[Q_ROLLER] + ref[Q_ROLLER], q_t[Q_ROLLER], P, WT, RT, KT, out)
    for i in range(NQ):
        gf[i] = r[i]
    return gf
