"""Degraded wheel–rail adhesion with energy-driven recovery (paper section 3.2, Eqs. 1–4).

Notes
-----
For each wheelset–rail pair (facts decision 2) with normal load N_cs and creepage
e = (v_ws - r_w * omega_ws) / v_ws (positive in braking), the adhesion coefficient is

    f = [1 - lambda(W_sp)] * f_d(e) + lambda(W_sp) * f_r(e)                     (Eq. 3)
    lambda(W_sp) = 1 - exp(-tau * W_sp)                                          (Eq. 4)
    W_sp = T_sim * e = f * N_cs * e      (J/m, instantaneous: facts decision 3)  (Eq. 1)

f_d and f_r are Polach's creep-force law at e and N_cs with friction mu_d = mu_c (degraded) and
mu_r = mu_rec (recovered) (facts decision 4). f appears on both sides; it is solved by a Newton
iteration safeguarded by bisection to |residual| < 1e-12. The residual
G(f) = f - f_d - lambda(f N e)(f_r - f_d) changes sign between f_d and f_r, and there
G'(f) = 1 - tau N e exp(-tau f N e)(f_r - f_d) >= 1 - (f_r - f_d)/(e_Euler * f_d) > 0 whenever
f_r < (1 + e_Euler) f_d, so the root is unique (checked when the parameters are loaded).
Because W_sp is instantaneous, f falls back towards f_d when the sliding drops (reverse process).

Each wheel of the wheelset carries Q = N_cs / 2. The contact patch follows Hertz scaling
a*b = (a*b)_ref * (Q / Q_ref)^(2/3) (the curvatures, hence a/b and Kalker's C11, do not change
with the load). tau = 0 holds lambda at 0 (constant adhesion f = f_d).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit

from .contact.polach import polach_longitudinal
from .params import ParameterError, Validated, param


@dataclass(frozen=True)
class AdhesionParams(Validated):
    """Virtual-track adhesion: levels, recovery constant and the Polach creep-curve shape."""

    mu_c: float = param(0.08, ge=0.0, le=1.0, doc="degraded (simulated) adhesion coefficient mu_d = mu_c")
    mu_rec: float = param(0.15, ge=0.0, le=1.0, doc="maximum adhesion after recovery mu_r = mu_rec")
    tau_m_per_J: float = param(1.9e-4, unit="m/J", ge=0.0, doc="recovery constant tau of Eq. 4 (0: no recovery)")
    k_A: float = param(0.30, gt=0.0, le=1.0, doc="Polach 2005 reduction factor in the area of adhesion")
    k_S: float = param(0.10, gt=0.0, le=1.0, doc="Polach 2005 reduction factor in the area of slip (k_S <= k_A)")
    G_Pa: float = param(82e9, unit="Pa", gt=0.0, doc="shear modulus of wheel and rail steel")
    ab_ref_m2: float = param(6.1235e-5, unit="m^2", gt=0.0,
                             doc="product of the Hertz semi-axes a*b at the reference wheel load")
    Q_ref_N: float = param(88290.0, unit="N", gt=0.0, doc="reference wheel load of ab_ref_m2")
    C11: float = param(3.530, gt=0.0, doc="Kalker's longitudinal coefficient at the patch's a/b")
    v_min_m_s: float = param(0.1, unit="m/s", gt=0.0,
                             doc="creepage regularisation: e = s / max(|v|, v_min) near standstill")

    def _check(self, source: str, prefix: str) -> None:
        key = f"{prefix}.k_S" if prefix else "k_S"
        if self.k_S > self.k_A:
            raise ParameterError(source, key, f"Polach requires k_S <= k_A, got k_S={self.k_S} > k_A={self.k_A}")
        key = f"{prefix}.mu_rec" if prefix else "mu_rec"
        if self.mu_rec < self.mu_c:
            raise ParameterError(source, key, f"must be >= mu_c ({self.mu_c}), got {self.mu_rec}")
        if self.mu_c > 0 and self.mu_rec >= (1.0 + math.e) * self.mu_c:
            raise ParameterError(source, key, f"must be < (1 + e) * mu_c = {(1 + math.e) * self.mu_c:.4g} "
                                 "so that Eq. 3 has a unique solution")


@njit(cache=True)
def creep_curve(e: float, N_cs: float, mu: float, G: float, ab_ref: float, Q_ref: float,
                C11: float, k_A: float, k_S: float) -> tuple[float, float]:
    """Polach adhesion coefficient f(e) = T / N_cs of one wheelset (two wheels) and df/de."""
    Q = 0.5 * N_cs
    if Q <= 0.0:
        return 0.0, 0.0
    ab = ab_ref * (Q / Q_ref) ** (2.0 / 3.0)
    F, dF = polach_longitudinal(e, Q, mu, G, ab, C11, k_A, k_S)
    return F / Q, dF / Q


@njit(cache=True)
def solve_adhesion(e: float, N_cs: float, mu_c: float, mu_rec: float, tau: float, G: float,
                   ab_ref: float, Q_ref: float, C11: float, k_A: float, k_S: float,
                   f_guess: float) -> tuple[float, float, float, float]:
    """Solve Eq. 3 for f at creepage e and load N_cs.

    Returns (f, lambda, W_sp, df/de); W_sp in J/m. Safeguarded Newton on G(f), |G| < 1e-12.
    """
    f_d, df_d = creep_curve(e, N_cs, mu_c, G, ab_ref, Q_ref, C11, k_A, k_S)
    f_r, df_r = creep_curve(e, N_cs, mu_rec, G, ab_ref, Q_ref, C11, k_A, k_S)
    if tau == 0.0 or N_cs <= 0.0:
        return f_d, 0.0, f_d * N_cs * e, df_d
    # the root lies between f_d and f_r, where G increases with f: safeguarded Newton in that bracket
    x = tau * N_cs * e
    dfr = f_r - f_d
    lo, hi = (f_d, f_r) if f_r >= f_d else (f_r, f_d)
    f = min(max(f_guess, lo), hi)
    for _ in range(100):
        ex = math.exp(-x * f)
        res = f - f_d - (1.0 - ex) * dfr
        if abs(res) < 1e-12:
            break
        if res > 0.0:                    # G increases with f
            hi = f
        else:
            lo = f
        d = 1.0 - x * ex * dfr
        f_new = f - res / d if d > 0.0 else 0.5 * (lo + hi)
        if not (lo <= f_new <= hi):
            f_new = 0.5 * (lo + hi)
        f = f_new
    ex = math.exp(-x * f)
    lam = 1.0 - ex
    # implicit derivative df/de of G(f, e) = 0
    Gf = 1.0 - x * ex * dfr
    Ge = -((1.0 - lam) * df_d + lam * df_r) - tau * N_cs * f * ex * dfr
    return f, lam, f * N_cs * e, -Ge / Gf
