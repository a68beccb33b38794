"""Degraded wheel–rail adhesion with energy-driven recovery (paper section 3.2, Eqs. 1–4).

Notes
-----
For each wheelset–rail pair (docs/decisions.md, decision 2) with normal load N_cs and creepage
e = (v_ws - r_w * omega_ws) / v_ws (positive in braking), the adhesion coefficient is

    f = [1 - lambda(W_sp)] * f_d(e) + lambda(W_sp) * f_r(e)                     (Eq. 3)
    lambda(W_sp) = 1 - exp(-tau * W_sp)                                          (Eq. 4)
    W_sp = T_sim * e = f * N_cs * e      (J/m, instantaneous: docs/decisions.md, decision 3)  (Eq. 1)

f_d and f_r are Polach's creep-force law at e and N_cs with friction mu_d = mu_c (degraded) and
mu_r = mu_rec (recovered) (docs/decisions.md, decision 4). f appears on both sides; it is solved by a Newton
iteration safeguarded by bisection to |residual| < 1e-12. The residual
G(f) = f - f_d - lambda(f N e)(f_r - f_d) changes sign between f_d and f_r, and there
G'(f) = 1 - tau N e exp(-tau f N e)(f_r - f_d) >= 1 - (f_r - f_d)/(e_Euler * f_d) > 0 whenever
f_r < (1 + e_Euler) f_d, so the root is unique (checked when the parameters are loaded).
Because W_sp is instantaneous, f falls back towards f_d when the sliding drops (reverse process).

Each wheel of the wheelset carries Q = N_cs / 2. The contact patch follows Hertz scaling
a*b = (a*b)_ref * (Q / Q_ref)^(2/3) (the curvatures, hence a/b and Kalker's C11, do not change
with the load): the patch is the ``[patch]`` section (:class:`cdso_twin.patch.PolachPatch`, the same
shape as the rig's). tau = 0 holds lambda at 0 (constant adhesion f = f_d).

The seam: the law is chosen by the parameter set (``law``, a name of :data:`ADHESION_LAWS`)
------------------------------------------------------------------------------------------------
The virtual vehicle (:mod:`cdso_twin.vehicle`) never calls a law by name. When it is built it takes
``law_id(p)`` and ``law_vector(p)`` once; at every evaluation its numba kernel calls
:func:`adhesion_law` (law id, creepage, load, vector, guess) -> (f, lambda, W_sp, df/de), which
dispatches on the integer id (a branch: no cost measurable in ``bench/bench_hil_tick.py``). The
vector starts with what the vehicle itself needs of any law, ``A_VMIN`` (the creepage's speed
floor) and ``A_FMAX`` (the largest f the law can give: it brackets the tangential-force solve);
the rest is the law's own. Laws:

- ``energetic`` (default): the paper's Eqs. 1-4 above (:func:`solve_adhesion`);
- ``constant``: Polach at mu_c with no recovery, f = f_d(e) (:func:`creep_curve`; mu_rec and tau
  are not used): with a brake demand below mu_c the stopping distance is the closed form
  :func:`cdso_twin.vehicle.ideal_stopping_distance`.

Adding a law (docs/architecture.md, "How to add an adhesion law"): an id and an entry in
:data:`ADHESION_LAWS`, a branch in :func:`adhesion_law`, its parameters in the vector
(:func:`law_vector`, after the common head) and in :class:`AdhesionParams`; vehicle.py does not change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from .contact.polach import polach_longitudinal
from .params import ParameterError, Validated, param
from .patch import PolachPatch, hertz_ab


class AdhesionLaw(NamedTuple):
    """One adhesion law of the registry."""

    #: the integer :func:`adhesion_law` dispatches on
    id: int
    #: what it is, for the docs
    description: str
    #: it uses mu_rec and tau_m_per_J (their consistency with mu_c is checked only then)
    recovers: bool


#: law ids (compile-time constants of :func:`adhesion_law`)
LAW_ENERGETIC = 0
LAW_CONSTANT = 1

#: adhesion laws: the ``law`` of AdhesionParams -> its registry entry
ADHESION_LAWS: dict[str, AdhesionLaw] = {
    "energetic": AdhesionLaw(LAW_ENERGETIC, "degraded adhesion with energy-driven recovery (paper Eqs. 1-4)", True),
    "constant": AdhesionLaw(LAW_CONSTANT, "Polach at mu_c, no recovery", False),
}

#: layout of the law vector (:func:`law_vector`): the head every law fills (the creepage's speed floor,
#: the largest adhesion coefficient the law gives), then the levels, the recovery and the patch
A_VMIN, A_FMAX, A_MU_C, A_MU_REC, A_TAU, A_G, A_AB_REF, A_Q_REF, A_C11, A_K_A, A_K_S = range(11)
N_LAW_VECTOR = 11


@dataclass(frozen=True, kw_only=True)
class AdhesionParams(Validated):
    """Virtual-track adhesion: the law, its levels, the recovery constant and the Polach patch."""

    law: str = param("energetic", choices=tuple(ADHESION_LAWS),
                     doc="adhesion law: 'energetic' (paper Eqs. 1-4, recovery with the dissipated energy) or "
                         "'constant' (Polach at mu_c, no recovery)")
    mu_c: float = param(ge=0.0, le=1.0, doc="degraded (simulated) adhesion coefficient mu_d = mu_c")
    mu_rec: float = param(ge=0.0, le=1.0, doc="maximum adhesion after recovery mu_r = mu_rec")
    tau_m_per_J: float = param(unit="m/J", ge=0.0, doc="recovery constant tau of Eq. 4 (0: no recovery)")
    #: the wheel-rail Polach patch ([patch]: k_A, k_S, G_Pa, ab_ref_m2, Q_ref_N, C11)
    patch: PolachPatch
    v_min_m_s: float = param(unit="m/s", gt=0.0,
                             doc="creepage regularisation: e = s / max(|v|, v_min) near standstill")

    def _check(self, source: str, prefix: str) -> None:
        if not ADHESION_LAWS[self.law].recovers:
            return                                  # mu_rec and tau are not used by this law
        key = f"{prefix}.mu_rec" if prefix else "mu_rec"
        if self.mu_rec < self.mu_c:
            raise ParameterError(source, key, f"must be >= mu_c ({self.mu_c}), got {self.mu_rec}")
        if self.mu_c > 0 and self.mu_rec >= (1.0 + math.e) * self.mu_c:
            raise ParameterError(source, key, f"must be < (1 + e) * mu_c = {(1 + math.e) * self.mu_c:.4g} "
                                 "so that Eq. 3 has a unique solution")


def law_id(p: AdhesionParams) -> int:
    """The id :func:`adhesion_law` dispatches on for the law of ``p``."""
    return ADHESION_LAWS[p.law].id


def law_vector(p: AdhesionParams) -> np.ndarray:
    """The parameters of the law of ``p`` as the float vector :func:`adhesion_law` reads (layout
    ``A_*``): built once, when the vehicle is built."""
    a = np.zeros(N_LAW_VECTOR)
    pt = p.patch
    a[A_VMIN] = p.v_min_m_s
    a[A_FMAX] = max(p.mu_rec, p.mu_c) if ADHESION_LAWS[p.law].recovers else p.mu_c
    a[A_MU_C], a[A_MU_REC], a[A_TAU] = p.mu_c, p.mu_rec, p.tau_m_per_J
    a[A_G], a[A_AB_REF], a[A_Q_REF], a[A_C11], a[A_K_A], a[A_K_S] = (pt.G_Pa, pt.ab_ref_m2, pt.Q_ref_N, pt.C11,
                                                                     pt.k_A, pt.k_S)
    return a


@njit(cache=True)
def creep_curve(e: float, N_cs: float, mu: float, G: float, ab_ref: float, Q_ref: float,
                C11: float, k_A: float, k_S: float) -> tuple[float, float]:
    """Polach adhesion coefficient f(e) = T / N_cs of one wheelset (two wheels) and df/de."""
    Q = 0.5 * N_cs
    if Q <= 0.0:
        return 0.0, 0.0
    ab = hertz_ab(Q, ab_ref, Q_ref)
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


@njit(cache=True, inline="always")
def adhesion_law(law: int, e: float, N_cs: float, a: np.ndarray, f_guess: float) -> tuple[float, float, float, float]:
    """The adhesion law ``law`` (an id of :data:`ADHESION_LAWS`) at creepage e and wheelset load
    N_cs (N) with the law vector ``a`` (:func:`law_vector`); f_guess: a starting value (the last
    solution). Returns (f, lambda, W_sp (J/m), df/de)."""
    if law == LAW_CONSTANT:
        f, df = creep_curve(e, N_cs, a[A_MU_C], a[A_G], a[A_AB_REF], a[A_Q_REF], a[A_C11], a[A_K_A], a[A_K_S])
        return f, 0.0, f * N_cs * e, df
    return solve_adhesion(e, N_cs, a[A_MU_C], a[A_MU_REC], a[A_TAU], a[A_G], a[A_AB_REF], a[A_Q_REF], a[A_C11],
                          a[A_K_A], a[A_K_S], f_guess)


__all__ = ["AdhesionParams", "AdhesionLaw", "ADHESION_LAWS", "LAW_ENERGETIC", "LAW_CONSTANT", "law_id",
           "law_vector", "adhesion_law", "creep_curve", "solve_adhesion", "A_VMIN", "A_FMAX"]
