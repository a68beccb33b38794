"""Contact detection of one wheel: the slice scan, the Newton refinement of its candidates and the
warm-started variant that reuses the last scan.

:func:`detect_contacts` in four steps:

1. :func:`facing_frame`: the direction from the wheel circle towards the roller axis (where a
   slice of the wheel faces the roller) and its theta derivative;
2. :func:`_scan_candidates`: the gap of every wheel slice that can lie over the roller profile
   (:func:`_slice_range`), at the facing point corrected to second order in theta
   (:func:`slice_gap`); its local minima below the margin are the candidates, ranked by a
   three-point parabola;
3. :func:`_refine_candidates`: Newton in (u, theta) from each candidate
   (:func:`.geometry.refine_minimum`), keeping the distinct minima below the margin, sorted;
4. :func:`_write_sorted`: the NCONT deepest become the contacts (:func:`.geometry.write_contact`).

:func:`contact_points_cached` skips steps 1-2 while the last scan's minima are still valid
(:func:`_refine_seeds`).

Candidate list
--------------
Between the steps the candidates and minima (gap, u, theta) are kept sorted by gap in the last
diagnostics block, ``out[CAND_BASE + L_SIZE * k + L_GAP / L_U / L_THETA]``, k < NCAND; that block
is written last (:func:`_write_sorted` reads an entry before its slot can be overwritten).

Cache of the warm start (float64[NCACHE] per wheel, zeros at the start)
-----------------------------------------------------------------------
``C_VALID`` 1 after the first scan; ``C_CALLS`` calls since the last scan; ``C_PY, C_PZ, C_R01,
C_R21`` the pose of the last scan (lateral and vertical position, R01 ~ -yaw, R21 ~ roll);
``C_NSEEDS`` number of seeds; from ``C_SEEDS`` the seeds (u, theta) as ``SEED_SIZE`` floats each
(``SEED_U``, ``SEED_THETA``), last refined at the previous call; from ``C_U_SCAN`` the seeds' u
at the scan; ``C_ZLO, C_ZHI`` the u-range of the flange zone (:mod:`.zone`) that the scan found
less than ``ZONE_ARM`` open, widened by one slice on each side (empty, C_ZLO > C_ZHI, if none):
there :mod:`.strips` evaluates its strips.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from .frames import rotation_matrix
from .geometry import gap_at, gap_slope_at, refine_minimum, slice_newton, write_contact
from .layout import (
    D_GAP,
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
    NCONT,
    ND,
)
from .zone import I_ZS0, ZONE_ARM, has_zone

#: Most local minima of the scanned gap refined per wheel (tread, flange root, flange, ...).
NCAND = 6

# -- candidate list, in the last diagnostics block ------------------------------------------------
CAND_BASE = (NCONT - 1) * ND
L_GAP, L_U, L_THETA = 0, 1, 2
L_SIZE = 3
assert NCAND * L_SIZE <= ND

# -- cache of the warm start ----------------------------------------------------------------------
C_VALID, C_CALLS, C_PY, C_PZ, C_R01, C_R21, C_NSEEDS = 0, 1, 2, 3, 4, 5, 6
SEED_U, SEED_THETA = 0, 1
SEED_SIZE = 2
C_SEEDS = 7
C_U_SCAN = C_SEEDS + SEED_SIZE * NCAND
#: the u-range of the flange zone's strips to evaluate (:mod:`.strips`; C_ZLO > C_ZHI: none), from
#: the last scan
C_ZLO = C_U_SCAN + NCAND
C_ZHI = C_ZLO + 1
#: Length of the warm start's cache of one wheel.
NCACHE = C_ZHI + 1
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

#: gap of a slice whose facing point lies off the roller table
_BIG = 1e30

#: njit options of the steps below (all but the entry points): ``_nrt=False``, the option numba
#: gives its own library helpers (numba/misc/mergesort.py), compiles a function without reference
#: counting. These steps only read and write the arrays they are given; with reference counting
#: every array argument is incref'd on entry and decref'd on exit (two atomic operations per array
#: and call), which made the detection split into steps 3 % slower than the single function it
#: replaced (bench/bench_contact.py). Without the option: the same numbers, 3 % slower.
#: (typed as Any: ``_nrt`` is not among the keywords of numba's njit stubs)
_STEP: dict[str, Any] = dict(cache=True, _nrt=False)


@njit(cache=True)
def contact_points(px, py, pz, rx, ry, rz, P, WT, RT, margin, out):
    """Detect up to NCONT contact points of one wheel for the pose (position px, py, pz in m;
    rotation vector rx, ry, rz in rad): see :func:`detect_contacts`."""
    return detect_contacts(px, py, pz, rx, ry, rz, P, WT, RT, margin, out, np.empty(0))


@njit(**_STEP)
def detect_contacts(px, py, pz, rx, ry, rz, P, WT, RT, margin, out, cache):
    """Detect up to NCONT contact points of one wheel for the pose (position px, py, pz in m;
    rotation vector rx, ry, rz in rad). Candidates are local minima of the radial gap over the
    wheel slices with a gap below ``margin`` (m); up to NCAND are refined, the NCONT deepest
    distinct minima are kept.

    Writes the geometric diagnostics (active, u, s_wheel, y_roller, x, y, z, nx, ny, nz,
    contact_angle, rolling_radius, gap, delta, theta, A, B, roller_radius and the principal
    curvatures kw_roll, kw_lat, kr_roll, kr_lat, convex positive, 1/m) of contact k into
    out[k*ND:(k+1)*ND] (sorted by gap, deepest first) and returns the number of contacts found
    (0 ... NCONT). If ``cache`` is not empty (NCACHE floats), every distinct refined minimum with
    a gap below margin is stored there as a seed of the warm start.
    """
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = rotation_matrix(rx, ry, rz)
    ncand, zlo, zhi = _scan_candidates(px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT,
                                       margin, out)
    if cache.shape[0] > 0:
        cache[C_ZLO] = zlo
        cache[C_ZHI] = zhi
    nref = _refine_candidates(ncand, margin, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22,
                              P, WT, RT, out, cache)
    return _write_sorted(nref, margin, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22,
                         P, WT, RT, out)


@njit(**_STEP)
def facing_frame(px, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P):
    """Facing direction from the wheel circle towards the roller axis (rail: straight down),
    taken at the middle slice: it changes with u only through roll and yaw (it only seeds the
    Newton refinement, which is exact). Returns its global components (ex, ey, ez), the global
    d(point)/d(theta) / r there (tx, ty, tz) and its wheel angle th0."""
    wy0 = P[I_WY0]
    wh = P[I_WH]
    wn = int(P[I_WN])
    um = wy0 + 0.5 * wn * wh
    if P[I_RC] == 0.0:
        wx, wz = 0.0, -1.0
    else:
        wx, wz = P[I_XC] - (px + R01 * um), P[I_ZC] - (pz + R21 * um)
    bx = R00 * wx + R20 * wz
    bz = R02 * wx + R22 * wz
    nb = math.sqrt(bx * bx + bz * bz)
    bx /= nb
    bz /= nb
    ex = R00 * bx + R02 * bz
    ey = R10 * bx + R12 * bz
    ez = R20 * bx + R22 * bz
    th0 = math.atan2(bx, -bz)
    tx = R00 * -bz + R02 * bx
    ty = R10 * -bz + R12 * bx
    tz = R20 * -bz + R22 * bx
    return ex, ey, ez, tx, ty, tz, th0


@njit(**_STEP)
def _slice_range(py, R11, ey, P, WT):
    """First and last slice index (k0, k1) whose facing point can lie over the roller profile."""
    yc = P[I_YC]
    wy0 = P[I_WY0]
    wh = P[I_WH]
    wn = int(P[I_WN])
    ry0 = P[I_RY0]
    ymax = ry0 + int(P[I_RN]) * P[I_RH]
    hs = P[I_SCAN]
    k0 = 0
    k1 = int((wn * wh) / hs)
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
    return k0, k1


@njit(cache=True, inline="always")
def slice_tables(P):
    """The geometry scalars of P that :func:`slice_gap` reads, unpacked once per scan: (rail, Rc,
    xc, yc, zc, wy0, wh, iwh, wn, ry0, rh, irh, rn, ymax), iwh and irh the reciprocal table steps,
    ymax the end of the roller's table."""
    wy0 = P[I_WY0]
    wh = P[I_WH]
    ry0 = P[I_RY0]
    rh = P[I_RH]
    rn = int(P[I_RN])
    return (P[I_RC] == 0.0, P[I_RC], P[I_XC], P[I_YC], P[I_ZC], wy0, wh, 1.0 / wh, int(P[I_WN]), ry0, rh, 1.0 / rh,
            rn, ry0 + rn * rh)


@njit(cache=True, inline="always")
def slice_gap(u, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, ex, ey, ez, tx, ty, tz, th0,
               P, WT, RT, tables):
    """Gap of the wheel slice u near its facing point, and the theta offset from th0 of its
    minimum: (g, dth), g = _BIG if the facing point lies off the roller table.

    The gap is evaluated at the point facing the roller axis (angle th0) and corrected to second
    order in theta: g(th) ~ g0 + g_t (th - th0) + g_tt (th - th0)^2 / 2, so that the lead or lag of
    the contact of a yawed wheel (about tan(gamma) * yaw) neither hides a flange contact nor spoils
    the Newton seed; beyond 0.03 rad of lead or lag (a yawed flange) a few Newton steps in theta
    on the slice (:func:`.geometry.slice_newton`). The tables are evaluated inline with the
    reciprocal steps iwh, irh (the hot loop of the detection). ``tables``: the geometry scalars
    of P unpacked once per scan, (rail, Rc, xc, yc, zc, wy0, wh, iwh, wn, ry0, rh, irh, rn, ymax).

    Inlined into the scan loop by numba (``inline="always"``; a plain call per slice costs 25 %
    of the detection; fewer than 30 arguments, or Python 3.11 passes them as ``*args``, which
    numba cannot inline)."""
    rail, Rc, xc, yc, zc, wy0, wh, iwh, wn, ry0, rh, irh, rn, ymax = tables
    i = int((u - wy0) * iwh)
    if i > wn - 1:
        i = wn - 1
    t = u - (wy0 + i * wh)
    r = WT[i, 0] + t * (WT[i, 1] + t * (WT[i, 2] + t * WT[i, 3]))
    Py = py + R11 * u + r * ey
    yp = Py - yc
    # 3 mm of extrapolation beyond the cut of the head: the facing point of a yawed flange can
    # lie off the table while the contact (found by the refinement) lies on it
    if not (yp >= ry0 - 3e-3 and yp <= ymax + 3e-3):
        return _BIG, 0.0        # (theta offset unused: no minimum is taken next to such a slice)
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
        g, dth = slice_newton(u, th0 + dth, r, px, py, pz, R00, R01, R02, R10, R11, R12,
                              R20, R21, R22, P, RT)
        dth -= th0
    return g, dth


@njit(**_STEP)
def _scan_candidates(px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT, margin, out):
    """Scan the wheel slices (spacing P[I_SCAN]) and put up to NCAND local minima of the gap into
    the candidate list, sorted by their estimated gap; returns their number and the u-range
    (zlo, zhi) of the flange zone's slices less than ZONE_ARM open, widened by one slice (zlo > zhi:
    none, or no flange zone).

    Between two slices the minimum of a gap curved like the gauge corner (strongly asymmetric
    near the cut of the head) can hide by a few 0.1 mm: candidates are accepted within ``tol``
    above the margin and ranked by the minimum of the parabola through three slices."""
    ex, ey, ez, tx, ty, tz, th0 = facing_frame(px, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P)
    k0, k1 = _slice_range(py, R11, ey, P, WT)
    tables = slice_tables(P)
    wy0 = tables[5]
    hs = P[I_SCAN]
    tol = 3e-4 + 0.5 * R01 * R01
    zone = has_zone(P)
    zs0 = P[I_ZS0] if zone else 0.0
    sigma = P[I_SIGMA]
    ytape = P[I_YTAPE]
    zlo = 1e30
    zhi = -1e30
    ncand = 0
    gm2 = _BIG  # gap two slices back
    gm1 = _BIG  # gap one slice back
    um1 = 0.0
    dthm1 = 0.0
    for k in range(k0, k1 + 1):
        u = wy0 + k * hs
        g, dth = slice_gap(u, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22,
                            ex, ey, ez, tx, ty, tz, th0, P, WT, RT, tables)
        if zone and g < ZONE_ARM and sigma * u - ytape < zs0 + hs:
            if u - hs < zlo:
                zlo = u - hs
            if u + hs > zhi:
                zhi = u + hs
        if gm1 < gm2 and gm1 <= g:
            # minimum of the parabola through the three samples
            ge = gm1
            if g < _BIG and gm2 < _BIG:
                c2 = gm2 - 2.0 * gm1 + g
                if c2 > 0.0:
                    ge = gm1 - (g - gm2) * (g - gm2) / (8.0 * c2)
            if ge < margin + tol and (ncand < NCAND or ge < out[CAND_BASE + L_SIZE * (NCAND - 1) + L_GAP]):
                # a full list drops its last entry
                _insert_sorted(out, ncand if ncand < NCAND else NCAND - 1, ge, um1, th0 + dthm1)
                if ncand < NCAND:
                    ncand += 1
        dthm1 = dth
        gm2 = gm1
        gm1 = g
        um1 = u
    return ncand, zlo, zhi


@njit(**_STEP)
def _insert_sorted(out, n, g, u, th):
    """Insert the entry (g, u, th) into the candidate list sorted by gap whose first n entries are
    taken (entry n is overwritten)."""
    kk = n
    while kk > 0 and out[CAND_BASE + L_SIZE * (kk - 1) + L_GAP] > g:
        e = CAND_BASE + L_SIZE * kk
        out[e + L_GAP] = out[e - L_SIZE + L_GAP]
        out[e + L_U] = out[e - L_SIZE + L_U]
        out[e + L_THETA] = out[e - L_SIZE + L_THETA]
        kk -= 1
    e = CAND_BASE + L_SIZE * kk
    out[e + L_GAP] = g
    out[e + L_U] = u
    out[e + L_THETA] = th


@njit(**_STEP)
def _refine_candidates(ncand, margin, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT,
                       out, cache):
    """Refine every candidate by Newton; the distinct refined minima (gap, u, theta) with a gap
    below margin replace the estimates in place, sorted by gap (entry nref <= c: only candidates
    already refined are overwritten); returns their number. With a cache, they become its seeds."""
    seeds = cache.shape[0] > 0
    if seeds:
        cache[C_NSEEDS] = 0.0
    nref = 0
    for c in range(ncand):
        us = out[CAND_BASE + L_SIZE * c + L_U]
        ts = out[CAND_BASE + L_SIZE * c + L_THETA]
        ok, u, th = refine_minimum(us, ts, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22,
                                   P, WT, RT)
        if not ok:
            continue
        dup = False
        for j in range(nref):
            if abs(u - out[CAND_BASE + L_SIZE * j + L_U]) < 1e-7:
                dup = True
        if dup:
            continue
        gr = gap_at(u, th, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT)
        if gr >= margin:
            continue
        if seeds:
            m = int(cache[C_NSEEDS])
            cache[C_SEEDS + SEED_SIZE * m + SEED_U] = u
            cache[C_SEEDS + SEED_SIZE * m + SEED_THETA] = th
            cache[C_NSEEDS] = m + 1
        _insert_sorted(out, nref, gr, u, th)
        nref += 1
    return nref


@njit(**_STEP)
def _write_sorted(nref, margin, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT, out):
    """Write the contacts of the nref minima of the candidate list (sorted, deepest first) whose
    gap is below margin into the blocks 0 ... NCONT-1; zero the unused blocks. Returns their number."""
    nfound = 0
    for c in range(nref):
        if nfound >= NCONT or out[CAND_BASE + L_SIZE * c + L_GAP] >= margin:
            break
        u = out[CAND_BASE + L_SIZE * c + L_U]
        th = out[CAND_BASE + L_SIZE * c + L_THETA]
        if write_contact(u, th, nfound, margin, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22,
                         P, WT, RT, out):
            nfound += 1
    for k in range(nfound, NCONT):
        for j in range(ND):
            out[k * ND + j] = 0.0
    return nfound


# -- warm start -----------------------------------------------------------------------------------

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
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = rotation_matrix(rx, ry, rz)
    if _scan_still_valid(py, pz, R01, R21, cache):
        good, nref = _refine_seeds(px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT,
                                   out, cache)
        if good:
            cache[C_CALLS] += 1.0
            return _write_sorted(nref, 0.0, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22,
                                 P, WT, RT, out)
    # full scan with the wide margin: contacts and near contacts become the seeds
    ns = detect_contacts(px, py, pz, rx, ry, rz, P, WT, RT, CACHE_MARGIN, out, cache)
    _store_scan(py, pz, R01, R21, cache)
    return _keep_touching(ns, out)


@njit(**_STEP)
def _scan_still_valid(py, pz, R01, R21, cache):
    """Whether the wheel is still near the pose of the last scan (and it is not too old)."""
    return (cache[C_VALID] > 0.0 and cache[C_CALLS] < CACHE_CALLS and abs(py - cache[C_PY]) < CACHE_DPOS
            and abs(pz - cache[C_PZ]) < CACHE_DPOS and abs(R01 - cache[C_R01]) < CACHE_DROT
            and abs(R21 - cache[C_R21]) < CACHE_DROT)


@njit(**_STEP)
def _refine_seeds(px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT, out, cache):
    """Refine every seed at the new pose into the candidate list (sorted by gap). Returns (good,
    nref): good is False, and a scan is needed, if a seed fails to converge, has moved more than
    CACHE_DU since the scan, has fallen into another seed's minimum or lies off the tread."""
    ns = int(cache[C_NSEEDS])
    nref = 0
    for k in range(ns):
        s = C_SEEDS + SEED_SIZE * k
        ok, u, th = refine_minimum(cache[s + SEED_U], cache[s + SEED_THETA], px, py, pz, R00, R01, R02,
                                   R10, R11, R12, R20, R21, R22, P, WT, RT)
        if not ok or abs(u - cache[C_U_SCAN + k]) > CACHE_DU:
            return False, nref
        for j in range(k):
            if abs(u - cache[C_SEEDS + SEED_SIZE * j + SEED_U]) < 1e-7:
                return False, nref            # two seeds fell into one minimum
        g, f1 = gap_slope_at(u, th, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P, WT, RT)
        if abs(f1) > CACHE_MAX_SLOPE:
            return False, nref
        cache[s + SEED_U] = u
        cache[s + SEED_THETA] = th
        _insert_sorted(out, nref, g, u, th)
        nref += 1
    return True, nref


@njit(**_STEP)
def _store_scan(py, pz, R01, R21, cache):
    """Record the pose of the scan just done, and the seeds' u at it."""
    cache[C_VALID] = 1.0
    cache[C_CALLS] = 0.0
    cache[C_PY] = py
    cache[C_PZ] = pz
    cache[C_R01] = R01
    cache[C_R21] = R21
    for k in range(int(cache[C_NSEEDS])):
        cache[C_U_SCAN + k] = cache[C_SEEDS + SEED_SIZE * k + SEED_U]


@njit(**_STEP)
def _keep_touching(ns, out):
    """Of the ns points of a scan with the wide margin (sorted deepest first) keep the touching
    ones (gap < 0), zero the other blocks; returns their number."""
    nfound = 0
    for k in range(ns):
        if out[k * ND + D_GAP] < 0.0:
            nfound += 1
    for k in range(nfound, NCONT):
        for j in range(ND):
            out[k * ND + j] = 0.0
    return nfound
