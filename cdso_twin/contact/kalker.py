"""Kalker's creepage coefficients C11, C22, C23, C33 (linear theory) and their interpolation.

Notes
-----
Kalker's linear law for the tangential forces on the wheel, with shear modulus G (Pa), contact
semi-axes a (rolling direction) and b (lateral) in m, longitudinal, lateral and spin creepages
xi, eta (-) and phi (1/m):

    Fx = -G a b C11 xi,    Fy = -G a b (C22 eta + sqrt(a b) C23 phi),    Mz = G (a b)^1.5 (C23 eta - sqrt(a b) C33 phi)

The coefficients depend on g = a/b and Poisson's ratio nu. The table is tabulated on the
uniform abscissa t = a/b (a <= b) and t = 2 - b/a (a > b), t = 0.1 ... 1.9 in steps of 0.1, so
the hot path looks it up in O(1); it interpolates linearly in t (and in nu), which keeps the
interpolant monotone wherever the table is.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Abscissa of the table: t = a/b for a/b <= 1, t = 2 - b/a beyond (a/b = 0.1 ... 1, b/a = 0.9 ... 0.1).
KALKER_T = np.round(np.arange(1, 20) * 0.1, 10)
#: The corresponding a/b.
KALKER_G = np.where(KALKER_T <= 1.0, KALKER_T, 1.0 / (2.0 - KALKER_T))

#: Kalker (1967/1990) table for nu = 0.25 (docs/decisions.md#kalker), order of KALKER_T.
KALKER_NU025 = {
    "C11": (3.31, 3.37, 3.44, 3.53, 3.62, 3.72, 3.81, 3.91, 4.01, 4.12,
            4.22, 4.36, 4.54, 4.78, 5.10, 5.57, 6.34, 7.78, 11.7),
    "C22": (2.52, 2.63, 2.75, 2.88, 3.01, 3.14, 3.28, 3.41, 3.54, 3.67,
            3.81, 3.99, 4.21, 4.50, 4.90, 5.48, 6.40, 8.14, 12.8),
    "C23": (0.473, 0.603, 0.715, 0.823, 0.929, 1.03, 1.14, 1.25, 1.36, 1.47,
            1.59, 1.75, 1.95, 2.23, 2.62, 3.24, 4.32, 6.63, 14.6),
    "C33": (8.28, 4.27, 2.96, 2.32, 1.93, 1.68, 1.50, 1.37, 1.27, 1.19,
            1.11, 1.04, 0.965, 0.892, 0.819, 0.747, 0.674, 0.601, 0.526),
}
#: The nu = 0 and nu = 0.5 columns of the same table (Kalker 1990, as reproduced e.g. in
#: Iwnicki, Handbook of Railway Vehicle Dynamics, 2006). Not in the table of docs/decisions.md#kalker:
#: used only to interpolate in Poisson's ratio (steel: nu = 0.28 lies between 0.25 and 0.5). At nu = 0, C11 = C22.
KALKER_NU000 = {
    "C11": (2.51, 2.59, 2.68, 2.78, 2.88, 2.98, 3.09, 3.19, 3.29, 3.40,
            3.51, 3.65, 3.82, 4.06, 4.37, 4.84, 5.57, 6.96, 10.7),
    "C22": (2.51, 2.59, 2.68, 2.78, 2.88, 2.98, 3.09, 3.19, 3.29, 3.40,
            3.51, 3.65, 3.82, 4.06, 4.37, 4.84, 5.57, 6.96, 10.7),
    "C23": (0.334, 0.483, 0.607, 0.720, 0.827, 0.930, 1.03, 1.13, 1.23, 1.33,
            1.44, 1.58, 1.76, 2.01, 2.35, 2.88, 3.79, 5.72, 12.2),
    "C33": (6.42, 3.46, 2.49, 2.02, 1.74, 1.56, 1.43, 1.34, 1.27, 1.21,
            1.16, 1.10, 1.05, 1.01, 0.958, 0.912, 0.868, 0.828, 0.795),
}
KALKER_NU050 = {
    "C11": (4.85, 4.81, 4.80, 4.82, 4.83, 4.91, 4.97, 5.05, 5.12, 5.20,
            5.30, 5.42, 5.58, 5.80, 6.11, 6.57, 7.34, 8.82, 12.9),
    "C22": (2.53, 2.66, 2.81, 2.98, 3.14, 3.31, 3.48, 3.65, 3.82, 3.98,
            4.16, 4.39, 4.67, 5.04, 5.56, 6.31, 7.51, 9.79, 16.0),
    "C23": (0.731, 0.809, 0.889, 0.977, 1.07, 1.18, 1.29, 1.40, 1.51, 1.63,
            1.77, 1.94, 2.18, 2.50, 2.96, 3.70, 5.01, 7.89, 18.0),
    "C33": (11.7, 5.66, 3.72, 2.77, 2.22, 1.86, 1.60, 1.42, 1.27, 1.16,
            1.06, 0.954, 0.852, 0.751, 0.650, 0.549, 0.446, 0.341, 0.228),
}
KALKER_NU = (0.0, 0.25, 0.5)
_NAMES = ("C11", "C22", "C23", "C33")


def kalker_table(nu: float = 0.25) -> np.ndarray:
    """The 4 x 19 table (rows C11, C22, C23, C33 over KALKER_T) at Poisson's ratio nu (0 ... 0.5),
    linear in nu between the published columns nu = 0, 0.25, 0.5."""
    if not 0.0 <= nu <= 0.5:
        raise ValueError(f"Poisson's ratio must be in [0, 0.5], got {nu}")
    cols = [np.array([t[n] for n in _NAMES]) for t in (KALKER_NU000, KALKER_NU025, KALKER_NU050)]
    if nu <= 0.25:
        w = nu / 0.25
        return (1.0 - w) * cols[0] + w * cols[1]
    w = (nu - 0.25) / 0.25
    return (1.0 - w) * cols[1] + w * cols[2]


@njit(cache=True)
def kalker_lookup(table: np.ndarray, g: float) -> tuple[float, float, float, float]:
    """C11, C22, C23, C33 (-) at a/b = g from a :func:`kalker_table`; clamped to 0.1 <= a/b <= 10."""
    t = g if g <= 1.0 else 2.0 - 1.0 / g
    x = (t - 0.1) / 0.1
    if x < 0.0:
        x = 0.0
    if x > 18.0:
        x = 18.0
    i = int(math.floor(x))
    if i > 17:
        i = 17
    w = x - i
    return ((1.0 - w) * table[0, i] + w * table[0, i + 1],
            (1.0 - w) * table[1, i] + w * table[1, i + 1],
            (1.0 - w) * table[2, i] + w * table[2, i + 1],
            (1.0 - w) * table[3, i] + w * table[3, i + 1])


def kalker_coefficients(a_over_b, nu: float = 0.25):
    """Kalker's coefficients (C11, C22, C23, C33), each (-), at semi-axis ratio a/b (a in the rolling
    direction) and Poisson's ratio nu. Scalars or arrays for a_over_b."""
    table = kalker_table(nu)
    g = np.asarray(a_over_b, dtype=float)
    t = np.where(g <= 1.0, g, 2.0 - 1.0 / np.maximum(g, 1e-300))
    out = tuple(np.interp(t, KALKER_T, table[k]) for k in range(4))
    if g.ndim == 0:
        return tuple(float(c) for c in out)
    return out
