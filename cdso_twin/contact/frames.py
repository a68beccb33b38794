"""Frames and conventions of the wheel–roller contact, and the rotation of the wheelset.

- Global frame: x along travel, y left, z up. The wheelset pose is its centre position p (m) and
  rotation vector (rad) of the rotation matrix R = exp(skew(rv)) (Exudyn's Lie-group
  ``RotationRotationVector`` node); its angular velocity is given in the **body frame**; the body
  y axis is the axle. Rolling forward is a positive rotation about +y.
- Wheel surface: body points (r(u) sin(theta), u, -r(u) cos(theta)); u is the body lateral
  coordinate (m), theta = 0 the lowest point. Left wheel: u = +(y_tape + s), right wheel:
  u = -(y_tape + s), s the wheel profile coordinate, r(u) = r0 + F(s).
- Roller: axis through (x_c, ., z_c) along +y, radius rho(y_p) = r_roller + f(y_p), y_p = y - y_c,
  f <= 0 the (canted) rail-head height; the roller angle is positive about +y, so a roller under a
  wheel rolling "forward" turns with negative speed. Rail: surface z = z_c + f(y - y_c).

The contact point and its normal are defined in :mod:`.geometry`, the contact frame (t1, t2, n)
and the creepages in :mod:`.tangential`.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def rotation_matrix(rx, ry, rz):
    """Rotation matrix R = exp(skew(r)) of the rotation vector r = (rx, ry, rz) (rad), Rodrigues'
    formula (series below 1e-6 rad), as the 9-tuple (R00, R01, R02, R10, R11, R12, R20, R21, R22),
    row by row: scalars, no small numpy array in the hot path."""
    th2 = rx * rx + ry * ry + rz * rz
    if th2 < 1e-12:
        sa = 1.0 - th2 / 6.0
        cb = 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        sa = math.sin(th) / th
        cb = (1.0 - math.cos(th)) / th2
    return (1.0 - cb * (ry * ry + rz * rz), -sa * rz + cb * rx * ry, sa * ry + cb * rx * rz,
            sa * rz + cb * rx * ry, 1.0 - cb * (rx * rx + rz * rz), -sa * rx + cb * ry * rz,
            -sa * ry + cb * rx * rz, sa * rx + cb * ry * rz, 1.0 - cb * (rx * rx + ry * ry))
