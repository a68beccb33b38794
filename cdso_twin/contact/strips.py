"""The flange zone's distributed contact: the wheel's flange root and flange as strips.

Why
---
Elsewhere on the wheel every local minimum of the gap is one Hertz contact (:mod:`.detection`,
:mod:`.normal`). On the flange root and flange that breaks down: between s = -31 and -38 mm the
S1002 flange root and the rail head's gauge corner are nearly conformal (the gap is flat within
+-10 um over 5 mm at 0.16 mm penetration), so the minima of the gap appear and vanish while the
surfaces overlap by their full depth, and each one that appears carries its full Hertz force at
once (a 60 deg point was born with 156 kN in one step): the forces jump and the 3D solver fails
(docs/contact.md, "Flange contact"). A contact model continuous in the pose is needed there.

The model
---------
The wheel is cut into strips across its profile, a fixed grid of spacing ``h`` in the wheel's
lateral coordinate u (``P[I_ZH]``, 0.1 mm), the same grid at every call. Each strip that
penetrates the roller is a narrow contact of its own, at the point of the strip that faces the
roller (the slice gap of :func:`.detection.slice_gap`, its geometry by
:func:`.geometry.write_contact`), with:

- **normal force** ``n = c delta ds``, delta the strip's normal approach, ds = h / cos(gamma) its
  width along the profile, and ``c = (3/4) K(A, B) sqrt(B)`` from the Hertz constant K(A, B) =
  N / delta^1.5 of the strip's own half curvature sums A (rolling), B (lateral). For an isolated
  non-conformal contact, whose approach falls off across the profile as delta0 - B sigma^2, the
  strips sum to int c (delta0 - B sigma^2) d sigma = K delta0^1.5: Hertz's force, as the point
  contact gives it (tests/test_strips.py). The normal damping of the pair is shared among the
  strips in the same way (a strip's share sqrt(B) ds / (pi sqrt(delta)) sums to 1 over an
  isolated contact) and fades in over :data:`.normal.DAMPING_RAMP` as for a point.
- **tangential force** by Kalker's simplified theory on the strip (FASTSIM's strip:
  :func:`.fastsim.strip_closed_form` for the part of the rigid slip constant along it, the spin's
  part phi x / L3 marched from the leading edge as in :func:`.fastsim.fastsim_forces_grid`): the
  strip's creepages at its own point (the spin's variation across the strips acts through their
  creepage differences), half length alpha = the Hertz semi-axis a at the strip's
  depth, a parabolic traction bound mu p with the strip's normal force, flexibilities
  L1 = kappa 8 a / (3 G C11 k), L2 = kappa 8 a / (3 G C22 k) at the strip's Hertz a, b (k: the
  law's factor on Kalker's coefficients, (k_A + k_S) / 2 for the Polach law, its slope at small
  creepage, so that the creep slope there is the tread law's). The strips of an isolated contact span the overlap,
  |sigma| < w = sqrt(delta0 / B), wider than Hertz's b, and their half lengths a sqrt(delta /
  delta0) sum to a (pi / 2) w: with kappa = (3 pi / 8) w / b, a property of the strip's own A, B,
  their linear creep force is Kalker's, G a b C11 xi (FASTSIM's without kappa would be 1.67 times
  it for a circular contact). The spin's flexibility is L3 = kappa3 pi a^2 / (4 G sqrt(a b) C23 k)
  with kappa3 = (32 / (9 pi)) w / b, for which the strips' linear lateral force from spin,
  (2/3) phi sum alpha^3 / L3, is Kalker's G (ab)^1.5 C23 phi. Full slip is mu N, strip by strip.

Every strip's force is a continuous function of the pose and velocities (the grid is fixed, the
approach of a strip goes through zero continuously), so the sum is too, whatever the topology of
the gap's minima.

Hertz points and strips share the wheel by a weight lambda(s) of the wheel profile coordinate s
(``zone_weight``): 0 on the tread, 1 on the flange root and flange, a smoothstep between
(``P[I_ZS0]``, ``P[I_ZS1]``: where the wheel profile's slope reaches 14 and 18 deg, on S1002
s = -26.4 and -29.0 mm, between the tread's 6.5 deg point at s = -16 mm and the flange root's at
-31 mm, where no minimum of the gap is born under load). A Hertz point at s carries (1 - lambda(s))
of its force, a strip lambda. On the tread the model is the point contact unchanged, bit for bit.

Cost: the strips are evaluated only where the last scan of the wheel (:mod:`.detection`) found
the flange zone less than :data:`ZONE_ARM` open (the u-range ``C_ZLO ... C_ZHI`` of the cache);
in running on the treads, nothing.

Diagnostics: the strips are reported as two contact blocks, the strips below and above 45 deg
(flange root, flange flank), each with the sums N, T_long, T_lat, the force-weighted means of the
position, normal, angle, creepages and friction, the deepest strip's approach, curvatures and
gap, the half width of the strips in contact as b, the longest strip's half length as a, and
``active`` = 2 (a distributed contact; a point is 1).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .detection import C_ZHI, C_ZLO, facing_frame, slice_gap, slice_tables
from .fastsim import NX, spin_march, strip_closed_form, strip_tables
from .frames import rotation_matrix
from .geometry import slice_newton, write_contact
from .hertz import hertz_from_penetration
from .kalker import kalker_lookup
from .layout import (
    D_ACTIVE,
    D_CONTACT_ANGLE,
    D_CURV_A,
    D_CURV_B,
    D_DELTA,
    D_ETA,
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
    D_P0,
    D_PHI,
    D_ROLLER_RADIUS,
    D_ROLLING_RADIUS,
    D_S_WHEEL,
    D_SEMI_A,
    D_SEMI_B,
    D_T_LAT,
    D_T_LONG,
    D_THETA,
    D_U,
    D_X,
    D_XI,
    D_Y,
    D_Y_ROLLER,
    D_Z,
    I_DAMP,
    I_ESTAR,
    I_FA,
    I_FB,
    I_G,
    I_KA,
    I_KS,
    I_MU0,
    I_RC,
    I_SIGMA,
    I_XC,
    I_YTAPE,
    I_ZC,
    NCONT,
    ND,
)
from .normal import DAMPING_RAMP
from .polach import falling_friction
from .splines import spline_value
from .tangential import I_TKF, I_TLAW, creepages, point_load, point_slip, rolling_direction, rolling_speed
from .zone import I_ZH, has_zone, zone_weight

#: the flange-flank block of the diagnostics takes the strips steeper than this (rad)
FLANK_ANGLE = math.pi / 4.0
#: a strip whose point lies within this of an end of the roller's profile table (the cut of the
#: head) carries a share of its force that fades to 0 at the end (smoothstep), m
EDGE = 1.0e-3
#: the value of ``D_ACTIVE`` of a block that sums strips
ACTIVE_STRIPS = 2.0

# diagnostics sums of one strip group (root, flank): the weighted sums are divided by N at the end
_G_N, _G_T1, _G_T2, _G_X, _G_Y, _G_Z, _G_NX, _G_NY, _G_NZ, _G_ANG, _G_XI, _G_ETA, _G_PHI = range(13)
_G_MU, _G_U, _G_S, _G_YR, _G_TH, _G_RR, _G_KN, _G_W, _G_A, _G_DMAX, _G_P0 = range(13, 24)
_G_IDEEP = 24          # the deepest strip's A, B, roller radius and 4 curvatures (7 entries)
_G_GAP_MIN = 31        # the deepest strip's gap
_G_SIZE = 33
#: the length of a row of the strips' diagnostics sums (:func:`strip_forces`)
STRIP_SUMS = _G_SIZE


#: a strip whose estimated gap (the slice's second-order estimate, then a few Newton steps in theta)
#: is above this is not in contact (m); below it, its exact approach at its point decides
PRE_GAP = 5.0e-5
#: the spin's flexibility factor of a strip (module docstring): L3 = KAPPA3 (w / b) L3_FASTSIM
KAPPA3 = 32.0 / (9.0 * math.pi)
#: elements along a strip for the spin's march (cosine spacing, as FASTSIM's NX)
NX_SPIN = NX
_CJ, _SJ, _WX = strip_tables(1, NX_SPIN)[3:]


@njit(cache=True)
def zone_armed(P, cache):
    """Whether the strips are to be evaluated: a flange zone exists and the last scan found it
    within ZONE_ARM."""
    return has_zone(P) and cache.shape[0] > C_ZHI and cache[C_ZLO] <= cache[C_ZHI]


@njit(cache=True)
def strip_forces(px, py, pz, rx, ry, rz, vx, vy, vz, wx, wy, wz, omega_r, P, WT, RT, KT, cache, sums):
    """The strips' generalized forces (FX, FY, FZ, MX, MY, MZ global about the wheelset centre,
    TR on the roller about +y) for the u-range of the cache; wx, wy, wz the wheelset's angular
    velocity (global). ``sums`` (2, _G_SIZE) receives the diagnostics sums of the two strip groups."""
    for g in range(2):
        for j in range(_G_SIZE):
            sums[g, j] = 0.0
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = rotation_matrix(rx, ry, rz)
    ex, ey, ez, tx, ty, tz, th0 = facing_frame(px, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22, P)
    tables = slice_tables(P)
    wy0, wh, wn, ry0, ymax = tables[5], tables[6], tables[8], tables[9], tables[13]
    rail = P[I_RC] == 0.0
    xc = P[I_XC]
    zc = P[I_ZC]
    sigma = P[I_SIGMA]
    ytape = P[I_YTAPE]
    h = P[I_ZH]
    Estar = P[I_ESTAR]
    G = P[I_G]
    damp = P[I_DAMP]
    kf = 0.5 * (P[I_KA] + P[I_KS]) if P[I_TLAW] == 0.0 else P[I_TKF]
    sb = np.empty(ND)
    FX = 0.0
    FY = 0.0
    FZ = 0.0
    MX = 0.0
    MY = 0.0
    MZ = 0.0
    TR = 0.0
    j0 = int(math.ceil((cache[C_ZLO] - wy0) / h))
    j1 = int(math.floor((cache[C_ZHI] - wy0) / h))
    if j0 < 0:
        j0 = 0
    umax = wy0 + wn * wh
    for j in range(j0, j1 + 1):
        u = wy0 + j * h
        if u > umax:
            break
        lam = zone_weight(sigma * u - ytape, P)
        if lam <= 0.0:
            continue
        gs, dth = slice_gap(u, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22,
                             ex, ey, ez, tx, ty, tz, th0, P, WT, RT, tables)
        if gs >= PRE_GAP:       # the estimates may lie a few um above the true minimum: a margin,
            continue            # so that a strip's approach (exact, below) decides its contact
        # the strip's point: Newton in theta from the slice's second-order estimate (exact where
        # the wheel is yawed, as the point contact's refinement is)
        gs, th = slice_newton(u, th0 + dth, spline_value(WT, wy0, wh, wn, u), px, py, pz,
                              R00, R01, R02, R10, R11, R12, R20, R21, R22, P, RT)
        if gs >= PRE_GAP:
            continue
        if not write_contact(u, th, 0, 0.0, px, py, pz, R00, R01, R02, R10, R11, R12, R20, R21, R22,
                             P, WT, RT, sb):
            continue
        delta = sb[D_DELTA]
        # a strip's point must lie on the roller's table: within EDGE of its ends (the cut of the
        # head) its force fades out, so that a strip penetrating there does not appear at once
        e = min(sb[D_Y_ROLLER] - ry0, ymax - sb[D_Y_ROLLER]) / EDGE
        if delta <= 0.0 or e <= 0.0:
            continue
        if e < 1.0:
            lam *= e * e * (3.0 - 2.0 * e)
        A = sb[D_CURV_A]
        B = sb[D_CURV_B]
        nx = sb[D_NX]
        ny = sb[D_NY]
        nz = sb[D_NZ]
        ds = h / math.sqrt(1.0 - ny * ny)                  # the strip's width along the profile
        Nh, a, b, p0 = hertz_from_penetration(delta, A, B, Estar)
        sqB = math.sqrt(B)
        cN = 0.75 * Nh / (delta * math.sqrt(delta)) * sqB  # (3/4) K sqrt(B), N/m^3
        cx = sb[D_X]
        cy = sb[D_Y]
        cz = sb[D_Z]
        (t1x, t1y, t1z, t2x, t2y, t2z, ax, ay, az, vrx, vrz, om, relx, rely, relz,
         ddelta) = point_slip(cx, cy, cz, nx, ny, nz, px, py, pz, vx, vy, vz, wx, wy, wz, omega_r, rail, xc, zc)
        cd = damp * sqB * ds / (math.pi * math.sqrt(delta))
        if delta < DAMPING_RAMP:
            xr = delta / DAMPING_RAMP
            cd *= xr * xr * (3.0 - 2.0 * xr)
        n = cN * delta * ds + cd * ddelta
        if n <= 0.0:
            continue
        # the strip's forces are computed whole, then carried by the share lam (the zone's and the
        # table end's): the creep stiffness of a strip does not depend on its normal force, so
        # scaling n alone would leave the tangential force whole
        V = rolling_speed(vx, vz, vrx, vrz, t1x, t1z, P)
        xi, eta, phi, w1, w2 = creepages(relx, rely, relz, V, wx, wy, wz, om, nx, ny, nz,
                                         t1x, t1y, t1z, t2x, t2y, t2z)
        mu = falling_friction(P[I_MU0], P[I_FA], P[I_FB], math.sqrt(w1 * w1 + w2 * w2))
        C11, C22, C23, C33 = kalker_lookup(KT, a / b)
        # the strip's flexibilities: FASTSIM's at the strip's Hertz a, times kappa = (3 pi / 8) w / b
        # (w = sqrt(delta / B) the half width of the overlap, b Hertz's): the strips of an isolated
        # contact then sum to Kalker's linear creep force G a b C11 xi (module docstring)
        kap = 0.375 * math.pi * math.sqrt(delta / B) / b
        L1 = kap * 8.0 * a / (3.0 * G * kf * C11)
        L2 = kap * 8.0 * a / (3.0 * G * kf * C22)
        # rolling in -x: the mirror image x -> -x of rolling in +x (as FASTSIM's)
        rdir = rolling_direction(vx, vz, vrx, vrz, t1x, t1z)
        xm_, phm = (xi, phi) if rdir >= 0.0 else (-xi, -phi)
        rx_ = xm_ / L1
        ry_ = eta / L2
        g0 = 0.75 * mu * n / (a * ds)                      # mu times the strip's parabolic peak
        f, kappa, c = strip_closed_form(rx_, ry_, a, g0, a * a)
        fx = 0.0
        fy = 0.0
        if c > 0.0:
            fx = f * rx_ / c
            fy = f * ry_ / c
        if phm != 0.0:
            # the spin's part of the rigid slip along the strip, phi x / L3: marched from the
            # leading edge and only its deviation from the closed form integrated (FASTSIM's
            # scheme, .fastsim.fastsim_forces_grid); L3 = kappa3 FASTSIM's, kappa3 = 32 w / (9 pi b):
            # the strips of an isolated contact then sum to Kalker's G (ab)^1.5 C23 phi
            L3 = KAPPA3 * math.sqrt(delta / B) / b * math.pi * a * a / (4.0 * G * kf * math.sqrt(a * b) * C23)
            dfx, dfy = spin_march(rx_, ry_, c, phm, L3, a, g0, _CJ, _SJ, _WX)
            fx += dfx
            fy += dfy
        if rdir < 0.0:
            fx = -fx
        n *= lam
        T1 = -fx * ds * lam
        T2 = -fy * ds * lam
        Fx, Fy, Fz, mx, my, mz, tr = point_load(n, T1, T2, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, ax, ay, az,
                                                cx, cz, rail, xc, zc)
        FX += Fx
        FY += Fy
        FZ += Fz
        MX += mx
        MY += my
        MZ += mz
        TR -= tr
        # diagnostics sums of the strip's group
        gi = 1 if abs(sb[D_CONTACT_ANGLE]) > FLANK_ANGLE else 0
        S = sums[gi]
        S[_G_N] += n
        S[_G_T1] += T1
        S[_G_T2] += T2
        S[_G_X] += n * cx
        S[_G_Y] += n * cy
        S[_G_Z] += n * cz
        S[_G_NX] += n * nx
        S[_G_NY] += n * ny
        S[_G_NZ] += n * nz
        S[_G_ANG] += n * sb[D_CONTACT_ANGLE]
        S[_G_XI] += n * xi
        S[_G_ETA] += n * eta
        S[_G_PHI] += n * phi
        S[_G_MU] += n * mu
        S[_G_U] += n * u
        S[_G_S] += n * sb[D_S_WHEEL]
        S[_G_YR] += n * sb[D_Y_ROLLER]
        S[_G_TH] += n * sb[D_THETA]
        S[_G_RR] += n * sb[D_ROLLING_RADIUS]
        S[_G_KN] += lam * cN * ds
        S[_G_W] += 0.5 * ds
        if a > S[_G_A]:
            S[_G_A] = a
        pk = 0.75 * n / (lam * a * ds)
        if pk > S[_G_P0]:
            S[_G_P0] = pk
        if delta > S[_G_DMAX]:
            S[_G_DMAX] = delta
            S[_G_GAP_MIN] = sb[D_GAP]
            S[_G_IDEEP] = A
            S[_G_IDEEP + 1] = B
            S[_G_IDEEP + 2] = sb[D_ROLLER_RADIUS]
            S[_G_IDEEP + 3] = sb[D_KW_ROLL]
            S[_G_IDEEP + 4] = sb[D_KW_LAT]
            S[_G_IDEEP + 5] = sb[D_KR_ROLL]
            S[_G_IDEEP + 6] = sb[D_KR_LAT]
    return FX, FY, FZ, MX, MY, MZ, TR


@njit(cache=True)
def write_strip_blocks(sums, nblocks, out):
    """Write the strip groups that carry force into the diagnostics after the nblocks point
    contacts (if all NCONT blocks would not hold them, they take the last ones, in order); returns
    the blocks in use."""
    ng = 0
    for g in range(2):
        if sums[g, _G_N] > 0.0:
            ng += 1
    k = nblocks if nblocks <= NCONT - ng else NCONT - ng
    for g in range(2):
        S = sums[g]
        N = S[_G_N]
        if N <= 0.0:
            continue
        o = k * ND
        iN = 1.0 / N
        nn = math.sqrt(S[_G_NX] ** 2 + S[_G_NY] ** 2 + S[_G_NZ] ** 2)
        out[o + D_ACTIVE] = ACTIVE_STRIPS
        out[o + D_U] = S[_G_U] * iN
        out[o + D_S_WHEEL] = S[_G_S] * iN
        out[o + D_Y_ROLLER] = S[_G_YR] * iN
        out[o + D_X] = S[_G_X] * iN
        out[o + D_Y] = S[_G_Y] * iN
        out[o + D_Z] = S[_G_Z] * iN
        out[o + D_NX] = S[_G_NX] / nn
        out[o + D_NY] = S[_G_NY] / nn
        out[o + D_NZ] = S[_G_NZ] / nn
        out[o + D_CONTACT_ANGLE] = S[_G_ANG] * iN
        out[o + D_ROLLING_RADIUS] = S[_G_RR] * iN
        out[o + D_GAP] = S[_G_GAP_MIN]
        out[o + D_DELTA] = S[_G_DMAX]
        out[o + D_N] = N
        out[o + D_T_LONG] = S[_G_T1]
        out[o + D_T_LAT] = S[_G_T2]
        out[o + D_XI] = S[_G_XI] * iN
        out[o + D_ETA] = S[_G_ETA] * iN
        out[o + D_PHI] = S[_G_PHI] * iN
        out[o + D_SEMI_A] = S[_G_A]
        out[o + D_SEMI_B] = S[_G_W]
        out[o + D_P0] = S[_G_P0]
        out[o + D_MU] = S[_G_MU] * iN
        out[o + D_THETA] = S[_G_TH] * iN
        out[o + D_CURV_A] = S[_G_IDEEP]
        out[o + D_CURV_B] = S[_G_IDEEP + 1]
        out[o + D_ROLLER_RADIUS] = S[_G_IDEEP + 2]
        out[o + D_KW_ROLL] = S[_G_IDEEP + 3]
        out[o + D_KW_LAT] = S[_G_IDEEP + 4]
        out[o + D_KR_ROLL] = S[_G_IDEEP + 5]
        out[o + D_KR_LAT] = S[_G_IDEEP + 6]
        out[o + D_K_N] = S[_G_KN]
        k += 1
    return k if k > nblocks else nblocks
