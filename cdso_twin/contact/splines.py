"""Uniform cubic-spline tables of the profiles (wheel radius r(u), roller profile f(y_p)).

Layout: a table is ``T`` float64[n, 4] with its knots x0 + i h (i = 0 ... n) kept apart (in the
parameter vector, :mod:`.layout` ``I_WY0, I_WH, I_WN`` and ``I_RY0, I_RH, I_RN``); row i holds the
coefficients by power of the piece on [x0 + i h, x0 + (i+1) h]:

    y = T[i, 0] + T[i, 1] t + T[i, 2] t^2 + T[i, 3] t^3,   t = x - x0 - i h.

Outside [x0, x0 + n h] the first and last pieces extrapolate.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .profiles import ProfileError


def spline_table(x: np.ndarray, y: np.ndarray, step: float, source: str = "") -> tuple[float, float, int, np.ndarray]:
    """Uniform cubic-spline table of y(x): (x0, h, n, coef[n, 4]) with
    y = c0 + c1 t + c2 t^2 + c3 t^3 on [x0 + i h, x0 + (i+1) h], t = x - x0 - i h."""
    from scipy.interpolate import CubicSpline

    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = int(math.floor((x[-1] - x[0]) / step + 1e-9))
    if n < 3:
        raise ProfileError(source, f"profile too short for a table of step {step * 1e3:.3f} mm")
    xg = x[0] + step * np.arange(n + 1)
    yg = np.interp(xg, x, y)
    cs = CubicSpline(xg, yg, bc_type="not-a-knot")
    coef = np.ascontiguousarray(cs.c[::-1].T)      # (n, 4): c0, c1, c2, c3
    return float(xg[0]), float(step), n, coef


@njit(cache=True, inline="always")
def spline_eval(T, y0, h, n, x):
    """(y, dy/dx, d2y/dx2) of the table T (first knot y0, step h, n pieces) at x."""
    i = int((x - y0) / h)
    if i < 0:
        i = 0
    elif i > n - 1:
        i = n - 1
    t = x - (y0 + i * h)
    c0 = T[i, 0]
    c1 = T[i, 1]
    c2 = T[i, 2]
    c3 = T[i, 3]
    return (c0 + t * (c1 + t * (c2 + t * c3)), c1 + t * (2.0 * c2 + 3.0 * c3 * t),
            2.0 * c2 + 6.0 * c3 * t)


@njit(cache=True, inline="always")
def spline_value(T, y0, h, n, x):
    """y of the table T (first knot y0, step h, n pieces) at x."""
    i = int((x - y0) / h)
    if i < 0:
        i = 0
    elif i > n - 1:
        i = n - 1
    t = x - (y0 + i * h)
    return T[i, 0] + t * (T[i, 1] + t * (T[i, 2] + t * T[i, 3]))
