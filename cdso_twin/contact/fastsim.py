"""FASTSIM: Kalker's simplified theory of rolling contact (Kalker 1982), with spin.

Notes
-----
The simplified theory replaces the elastic half-space by independent "bristles": the surface
displacement is proportional to the local traction, u = L p, with three flexibilities chosen so
that the theory has Kalker's linear creep coefficients (Kalker, *A fast algorithm for the
simplified theory of rolling contact*, Vehicle System Dynamics 11, 1982):

    L1 = 8 a / (3 G C11),   L2 = 8 a / (3 G C22),   L3 = pi a^2 / (4 G sqrt(a b) C23)

(a rolling, b lateral semi-axis, G shear modulus, C11, C22, C23 at a/b). Steady rolling in +x
(leading edge at x = +a(y)): in the adhesion area the traction grows from zero at the leading edge
with the rigid slip,

    dp_x/d(-x) = xi / L1 - phi y / L3,     dp_y/d(-x) = eta / L2 + phi x / L3,

bounded by the **parabolic** traction bound |p| <= mu p_N, p_N = (2 N / (pi a b)) (1 - x^2/a^2 - y^2/b^2)
(the simplified theory's own pressure, Kalker 1982): where the bound is reached the point slips and
the traction is the bound, in the direction of the accumulated traction. Forces are returned along
the creepages (Polach's convention, :func:`.polach.polach_forces`): Fx -> G a b C11 xi,
Fy -> G a b (C22 eta + sqrt(a b) C23 phi) at small creepage.

Discretisation (docs/tangential_laws.md):

- strips along the rolling direction ("the usual strip discretisation"), ``NY`` of them, their
  centres at Chebyshev (cosine) spacing y_i = -b cos(theta_i), theta_i = (i + 1/2) pi / NY, denser
  at the lateral edges where the strips shorten like sqrt(1 - y^2/b^2); each strip's weight is
  the exact integral of (1 - y^2/b^2) over it divided by its centre value, so the linear theory is
  reproduced to rounding, and the bound's level is scaled by the ratio of the exact to the
  discrete full-slip sum (int (1 - y^2/b^2)^1.5 dy; 1 + 1e-3 for NY = 20), so full slip is mu N;
- along a strip the part of the rigid slip that is constant on it (xi/L1 - phi y_i/L3, eta/L2) has
  the closed-form strip solution (a linear adhesion part from the leading edge, then the bound:
  adhesion ends at x_s = kappa - a_i, kappa = |c| a^2 / (mu p_N0)); the spin's part phi x / L3,
  which varies along the strip, is marched element by element from the leading edge (``NX``
  elements at cosine spacing, the midpoint rule for the rigid slip, which is exact for phi x), and
  only its deviation from the closed form is integrated (trapezoid rule in the cosine angle).
  Without spin a strip is therefore exact, and with spin the marching is exact in the adhesion area.

:func:`fastsim_longitudinal` is the same theory for pure longitudinal creepage integrated in closed
form over the whole ellipse (no discretisation): with k = 3 pi G a b C11 |xi| / (32 mu N),

    F / (mu N) = 1 - (8 / (3 pi)) int_{|eta| < sqrt(1-k^2)} (s(eta) - k)^3 d eta,  s = sqrt(1 - eta^2),

(F = mu N for k >= 1), which depends on a*b only, not on a/b (the scaling of the strips). It is
the law of the reduced rig and of the virtual track (longitudinal creepage only, with dF/dxi for
their Newton solvers).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: strips across the contact and elements along each strip of the 3D law (:func:`fastsim_forces`)
NY = 20
NX = 20


def strip_tables(ny: int, nx: int):
    """(eta_i, s_i, w_i, cos_j, sin_j, wx_j): strip centres eta_i = y_i/b (cosine spacing),
    s_i = sqrt(1 - eta_i^2), strip weights w_i (units of b) exact for int (1 - eta^2) d eta, and the
    nodes along a strip x_j / a_i = cos_j, sin_j = sqrt(1 - cos_j^2) (j = 0 leading edge ... nx
    trailing edge) with their trapezoid weights wx_j (units of a_i, uniform in the cosine angle)."""
    th = (np.arange(ny) + 0.5) * math.pi / ny
    lo = -np.cos(np.arange(ny) * math.pi / ny)
    hi = -np.cos((np.arange(ny) + 1.0) * math.pi / ny)
    eta = -np.cos(th)
    s = np.sin(th)
    w = ((hi - hi ** 3 / 3.0) - (lo - lo ** 3 / 3.0)) / (s * s)
    tj = np.arange(nx + 1) * math.pi / nx
    cj, sj = np.cos(tj), np.sin(tj)
    wx = sj * (math.pi / nx)
    return (np.ascontiguousarray(eta), np.ascontiguousarray(s), np.ascontiguousarray(w),
            np.ascontiguousarray(cj), np.ascontiguousarray(sj), np.ascontiguousarray(wx))


_ETA, _S, _W, _CJ, _SJ, _WX = strip_tables(NY, NX)


@njit(cache=True, inline="always")
def bounded(Fx: float, Fy: float, cap: float, rdir: float) -> tuple[float, float]:
    """The strip laws' resultant limited to ``cap`` (mu N), Fx turned to the rolling direction ``rdir``."""
    Ft = math.sqrt(Fx * Fx + Fy * Fy)
    if Ft > cap:
        Fx *= cap / Ft
        Fy *= cap / Ft
    if rdir < 0.0:
        Fx = -Fx
    return Fx, Fy


@njit(cache=True)
def flexibilities(a: float, b: float, G: float, C11: float, C22: float, C23: float) -> tuple[float, float, float]:
    """Kalker's (1982) flexibilities L1, L2, L3 (m^3/N) of the simplified theory for the semi-axes
    a (rolling), b (lateral) in m, shear modulus G (Pa) and the creep coefficients C11, C22, C23."""
    return (8.0 * a / (3.0 * G * C11), 8.0 * a / (3.0 * G * C22),
            math.pi * a * a / (4.0 * G * math.sqrt(a * b) * C23))


@njit(cache=True, inline="always")
def strip_closed_form(cx: float, cy: float, alpha: float, g0: float, a2: float) -> tuple[float, float, float]:
    """Strip of half-length alpha with the constant traction rate (cx, cy) (N/m^3) and the parabolic
    bound g(x) = g0 (alpha^2 - x^2) / a2: returns (force per unit width along (cx, cy) (N/m),
    kappa (m), |c|). Adhesion from the leading edge to x_s = kappa - alpha, slip behind it (all
    slip for kappa >= 2 alpha)."""
    c = math.sqrt(cx * cx + cy * cy)
    if c == 0.0:
        return 0.0, 0.0, 0.0
    kappa = c * a2 / g0
    if kappa >= 2.0 * alpha:                      # slip over the whole strip
        return g0 * 4.0 * alpha * alpha * alpha / (3.0 * a2), kappa, c
    xs = kappa - alpha
    d = 2.0 * alpha - kappa
    f = 0.5 * c * d * d + (g0 / a2) * (alpha * alpha * kappa - (xs * xs * xs + alpha * alpha * alpha) / 3.0)
    return f, kappa, c


@njit(cache=True, inline="always")
def spin_march(cx: float, cy: float, c: float, phi: float, L3: float, alpha: float, gs: float,
               CJ: np.ndarray, SJ: np.ndarray, WX: np.ndarray) -> tuple[float, float]:
    """The spin's correction (force per unit width, N/m, along x and y) to the closed-form strip of
    half length alpha (:func:`strip_closed_form`) with the constant traction rates (cx, cy) (|c|):
    the lateral rate grows by phi x / L3 along the strip, marched element by element from the
    leading edge at the nodes x_j = alpha CJ[j] (:func:`strip_tables`), under the bound
    gs SJ[j]^2, and only the deviation from the closed form integrated (weights WX)."""
    ux = 0.0
    uy = 0.0
    if c > 0.0:
        ux = cx / c
        uy = cy / c
    px = 0.0
    py = 0.0
    dvx = 0.0
    dvy = 0.0
    xp = alpha
    for j in range(1, CJ.shape[0]):
        x = alpha * CJ[j]
        dx = xp - x
        xm = 0.5 * (xp + x)
        px += cx * dx
        py += (cy + phi * xm / L3) * dx
        gb = gs * SJ[j] * SJ[j]
        q2 = px * px + py * py
        if q2 > gb * gb:
            r = gb / math.sqrt(q2)
            px *= r
            py *= r
        pc = c * (alpha - x)
        if pc > gb:
            pc = gb
        dvx += WX[j] * (px - pc * ux)
        dvy += WX[j] * (py - pc * uy)
        xp = x
    return alpha * dvx, alpha * dvy


@njit(cache=True)
def fastsim_forces_grid(xi: float, eta: float, phi: float, N: float, mu: float, G: float, a: float, b: float,
                        C11: float, C22: float, C23: float, kf: float, rdir: float,
                        ETA: np.ndarray, S: np.ndarray, W: np.ndarray, CJ: np.ndarray, SJ: np.ndarray,
                        WX: np.ndarray) -> tuple[float, float]:
    """:func:`fastsim_forces` on the strip tables of :func:`strip_tables` (any NY, NX)."""
    if N <= 0.0 or mu <= 0.0 or a <= 0.0 or b <= 0.0:
        return 0.0, 0.0
    if rdir < 0.0:                      # rolling in -x: the mirror image x -> -x of rolling in +x
        xi = -xi
        phi = -phi
    L1, L2, L3 = flexibilities(a, b, G, kf * C11, kf * C22, kf * C23)
    ny = ETA.shape[0]
    full = 0.0                                     # the strips' full-slip sum: exactly mu N after this
    for i in range(ny):
        full += W[i] * S[i] * S[i] * S[i]
    g0 = mu * 2.0 * N / (math.pi * a * b) * (0.375 * math.pi / full)   # mu times the parabolic peak
    a2 = a * a
    Fx = 0.0
    Fy = 0.0
    for i in range(ny):
        y = b * ETA[i]
        alpha = a * S[i]
        cx = xi / L1 - phi * y / L3
        cy = eta / L2
        f, kappa, c = strip_closed_form(cx, cy, alpha, g0, a2)
        fx = 0.0
        fy = 0.0
        if c > 0.0:
            fx = f * cx / c
            fy = f * cy / c
        if phi != 0.0:
            # march the spin's rate phi x / L3 and integrate the deviation from the closed form
            dfx, dfy = spin_march(cx, cy, c, phi, L3, alpha, g0 * (S[i] * S[i]), CJ, SJ, WX)
            fx += dfx
            fy += dfy
        wi = W[i] * b
        Fx += wi * fx
        Fy += wi * fy
    return bounded(Fx, Fy, mu * N, rdir)


@njit(cache=True)
def fastsim_forces(xi: float, eta: float, phi: float, N: float, mu: float, G: float, a: float, b: float,
                   C11: float, C22: float, C23: float, kf: float, rdir: float) -> tuple[float, float]:
    """FASTSIM tangential forces (N) along the creepages, with spin.

    xi, eta (-), phi (1/m): creepages; N (N): normal load; mu (-): friction; G (Pa); a, b (m):
    semi-axes (a rolling); C11, C22, C23 (-): Kalker's coefficients at a/b; kf (-): factor on them
    (1: Kalker's); rdir: +1 rolling in +x (leading edge at +a), -1 in -x. Strip discretisation NY x NX
    (module docstring); the resultant is limited to mu N.
    """
    return fastsim_forces_grid(xi, eta, phi, N, mu, G, a, b, C11, C22, C23, kf, rdir, _ETA, _S, _W, _CJ, _SJ, _WX)


@njit(cache=True)
def fastsim_longitudinal(s: float, Q: float, mu: float, G: float, ab: float, C11: float,
                         kf: float) -> tuple[float, float]:
    """FASTSIM for pure longitudinal creepage, in closed form over the ellipse: force F (N, sign of
    s) and dF/ds (N) at creepage s (-), load Q (N), friction mu, shear modulus G (Pa), product of the
    semi-axes ab (m^2), Kalker's C11 and its factor kf (module docstring; depends on ab only)."""
    if Q <= 0.0 or mu <= 0.0:
        return 0.0, 0.0
    Qmu = Q * mu
    dk = 3.0 * math.pi * kf * C11 * G * ab / (32.0 * Qmu)       # dk/ds
    k = dk * abs(s)
    if k >= 1.0:
        F, dF = Qmu, 0.0
    else:
        h = math.sqrt((1.0 - k) * (1.0 + k))
        ash = math.asin(h)
        S1 = h * k + ash                                          # int s d eta over |eta| < h
        S2 = 2.0 * h - 2.0 * h * h * h / 3.0                      # int s^2
        S3 = 0.25 * h * (5.0 - 2.0 * h * h) * k + 0.75 * ash       # int s^3
        T3 = 0.375 * math.pi - S3                                 # int s^3 over |eta| > h
        J = 3.0 * k * S2 - 3.0 * k * k * S1 + 2.0 * h * k * k * k + T3
        c = 8.0 / (3.0 * math.pi)
        F = Qmu * c * J
        dF = Qmu * c * 3.0 * (S2 - 2.0 * k * S1 + 2.0 * h * k * k) * dk
    if F > Qmu:                          # rounding near full slip
        F = Qmu
    elif F < 0.0:                        # rounding at s = 0
        F = 0.0
    if s < 0.0:
        F = -F
    return F, dF


__all__ = ["NX", "NY", "strip_tables", "flexibilities", "fastsim_forces", "fastsim_forces_grid",
           "fastsim_longitudinal"]
