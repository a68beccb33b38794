"""Contact geometry at one wheel surface point: the radial gap, its Newton minimization and the
contact quantities written into the diagnostics.

Contact point: the minimum over the wheel surface of the radial gap g = dist(P, roller axis) -
rho(y_p) (rail: g = z_P - z_c - f), seeded by the slice scan of :mod:`.detection` and refined by
Newton in (u, theta) (:func:`refine_minimum`); normal approach delta = -g / sqrt(1 + f'^2) (exact
for locally plane surfaces); normal n = roller surface normal (from roller into wheel). Frames and
the wheel / roller parametrization: :mod:`.frames`.

Common arguments: the pose as the wheelset centre ``px, py, pz`` (m, global) and its rotation
matrix ``R00 ... R22`` (:func:`.frames.rotation_matrix`); ``P`` the parameter vector
(:mod:`.layout`), ``WT``, ``RT`` the wheel and roller spline tables (:mod:`.splines`).
"""

from __future__ import annotations

import math

from numba import njit

from .layout import (
    D_ACTIVE,
    D_CONTACT_ANGLE,
    D_CURV_A,
    D_CURV_B,
    D_DELTA,
    D_GAP,
    D_K_N,
    D_KR_LAT,
    D_KR_ROLL,
    D_KW_LAT,
    D_KW_ROLL,
    D_MU,
    D_N,
    D_NX,
    D_NY,
    D_NZ,
    D_ROLLER_RADIUS,
    D_ROLLING_RADIUS,
    D_S_WHEEL,
    D_THETA,
    D_U,
    D_X,
    D_Y,
    D_Y_ROLLER,
    D_Z,
    I_RC,
    I_RH,
    I_RN,
    I_RY0,
    I_SCAN,
    I_SIGMA,
    I_WH,
    I_WN,
    I_WY0,
    I_XC,
    I_YC,
    I_YTAPE,
    I_ZC,
    ND,
)
from .splines import spline_eval, spline_value


@njit(cache=True)
def gap_at(u, th, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT):
    """Radial gap (m) at the wheel surface point (u, theta)."""
    r = spline_value(WT, P[I_WY0], P[I_WH], int(P[I_WN]), u)
    bx = r * math.sin(th)
    bz = -r * math.cos(th)
    Px = px + R00 * bx + R01 * u + R02 * bz
    Py = py + R10 * bx + R11 * u + R12 * bz
    Pz = pz + R20 * bx + R21 * u + R22 * bz
    f = spline_value(RT, P[I_RY0], P[I_RH], int(P[I_RN]), Py - P[I_YC])
    if P[I_RC] == 0.0:
        return Pz - P[I_ZC] - f
    dx = Px - P[I_XC]
    dz = Pz - P[I_ZC]
    return math.sqrt(dx * dx + dz * dz) - (P[I_RC] + f)


@njit(cache=True)
def gap_slope_at(u, th, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT):
    """Radial gap (m) and roller-profile slope (-) at the wheel surface point (u, theta)."""
    r = spline_value(WT, P[I_WY0], P[I_WH], int(P[I_WN]), u)
    bx = r * math.sin(th)
    bz = -r * math.cos(th)
    Px = px + R00 * bx + R01 * u + R02 * bz
    Py = py + R10 * bx + R11 * u + R12 * bz
    Pz = pz + R20 * bx + R21 * u + R22 * bz
    f, f1, f2 = spline_eval(RT, P[I_RY0], P[I_RH], int(P[I_RN]), Py - P[I_YC])
    if P[I_RC] == 0.0:
        return Pz - P[I_ZC] - f, f1
    dx = Px - P[I_XC]
    dz = Pz - P[I_ZC]
    return math.sqrt(dx * dx + dz * dz) - (P[I_RC] + f), f1


@njit(cache=True)
def slice_newton(u, th, r, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, RT):
    """A few Newton steps in theta for the minimum gap on the wheel circle at u (radius r).
    Returns (gap, theta); the gap is +1e30 if the point leaves the roller table."""
    rail = P[I_RC] == 0.0
    ry0 = P[I_RY0]
    rh = P[I_RH]
    rn = int(P[I_RN])
    g = 1e30
    for _ in range(4):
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
        f, f1, f2 = spline_eval(RT, ry0, rh, rn, yp)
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
def refine_minimum(u, th, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT):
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
        r, r1, r2 = spline_eval(WT, wy0, wh, wn, u)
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
        f, f1, f2 = spline_eval(RT, ry0, rh, rn, yp)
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
def write_contact(u, th, slot, margin, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT,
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
    r, r1, r2 = spline_eval(WT, wy0, wh, wn, u)
    s = math.sin(th)
    cth = math.cos(th)
    bx = r * s
    bz = -r * cth
    Px = px + R00 * bx + R01 * u + R02 * bz
    Py = py + R10 * bx + R11 * u + R12 * bz
    Pz = pz + R20 * bx + R21 * u + R22 * bz
    yp = Py - yc
    f, f1, f2 = spline_eval(RT, ry0, rh, rn, yp)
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
    out[o + D_ACTIVE] = 1.0
    out[o + D_U] = u
    out[o + D_S_WHEEL] = P[I_SIGMA] * u - P[I_YTAPE]
    out[o + D_Y_ROLLER] = yp
    out[o + D_X] = 0.5 * (Px + Qx)
    out[o + D_Y] = Py
    out[o + D_Z] = 0.5 * (Pz + Qz)
    out[o + D_NX] = nx
    out[o + D_NY] = ny
    out[o + D_NZ] = nz
    out[o + D_CONTACT_ANGLE] = P[I_SIGMA] * math.atan(f1)
    out[o + D_ROLLING_RADIUS] = r
    out[o + D_GAP] = g
    out[o + D_DELTA] = -g / q
    for j in range(D_N, D_MU + 1):      # the force entries: filled by the force evaluation
        out[o + j] = 0.0
    out[o + D_THETA] = th
    out[o + D_CURV_A] = A
    out[o + D_CURV_B] = B
    out[o + D_ROLLER_RADIUS] = math.inf if rail else Rc + f
    out[o + D_KW_ROLL] = kw1
    out[o + D_KW_LAT] = kw2
    out[o + D_KR_ROLL] = kr1
    out[o + D_KR_LAT] = kr2
    out[o + D_K_N] = 0.0
    return True
