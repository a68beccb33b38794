"""Tangential contact of one contact point: the contact frame, the rolling speed, the creepages
and Polach's forces with Kalker's coefficients.

- Contact frame: n the roller surface normal (from roller into wheel, :mod:`.geometry`);
  t1 = e_y x n / |e_y x n| (rolling direction, +x at the top of the roller), t2 = n x t1.
- Creepages (positive in braking): xi = (v_w - v_r).t1 / V, eta = (v_w - v_r).t2 / V,
  phi = (omega_w - omega_r e_y).n / V with v_w, v_r the velocities of wheel and roller material at
  the contact point and V = max(|(v_centre - v_r).t1|, v_min) the rolling speed (roller: its
  surface speed relative to the wheelset centre; rail: the wheelset speed).
- Forces on the wheel: (T_long, T_lat) = -(Polach's forces) along (t1, t2), friction falling with
  the slip speed |v_w - v_r| (:func:`.polach.falling_friction`), Kalker's coefficients at a/b.
"""

from __future__ import annotations

import math

from numba import njit

from .kalker import kalker_lookup
from .layout import I_FA, I_FB, I_G, I_KA, I_KS, I_MU0, I_VMIN
from .polach import falling_friction, polach_forces


@njit(cache=True)
def contact_frame(nx, ny, nz):
    """Tangent directions (t1x, t1y, t1z, t2x, t2y, t2z) of the contact with normal n."""
    l1 = math.sqrt(nx * nx + nz * nz)
    t1x, t1y, t1z = nz / l1, 0.0, -nx / l1
    t2x = ny * t1z - nz * t1y
    t2y = nz * t1x - nx * t1z
    t2z = nx * t1y - ny * t1x
    return t1x, t1y, t1z, t2x, t2y, t2z


@njit(cache=True)
def rolling_speed(vx, vz, vrx, vrz, t1x, t1z, P):
    """Rolling speed V (m/s) of the creepage denominators: the wheelset centre's speed relative to
    the roller material at the contact along t1, floored at P[I_VMIN]."""
    V = abs((vx - vrx) * t1x + (vz - vrz) * t1z)
    if V < P[I_VMIN]:
        V = P[I_VMIN]
    return V


@njit(cache=True)
def creepages(relx, rely, relz, V, wx, wy, wz, om, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z):
    """Creepages (xi, eta, phi) and slip velocities (w1, w2) along t1, t2 (m/s) from the slip
    velocity rel = v_w - v_r (global), the rolling speed V, the wheel's angular velocity
    (wx, wy, wz) (global) and the roller's om about +y (rad/s)."""
    w1 = relx * t1x + rely * t1y + relz * t1z
    w2 = relx * t2x + rely * t2y + relz * t2z
    xi = w1 / V
    eta = w2 / V
    phi = (wx * nx + (wy - om) * ny + wz * nz) / V
    return xi, eta, phi, w1, w2


@njit(cache=True)
def tangential_forces(xi, eta, phi, w1, w2, N, a, b, P, KT):
    """Tangential forces on the wheel (T_long along t1, T_lat along t2, N) and the friction
    coefficient mu, for the normal force N and the Hertz semi-axes a, b; P the parameter vector
    (friction, G, k_A, k_S), KT the Kalker table (:func:`.kalker.kalker_table`)."""
    mu = falling_friction(P[I_MU0], P[I_FA], P[I_FB], math.sqrt(w1 * w1 + w2 * w2))
    C11, C22, C23, C33 = kalker_lookup(KT, a / b) if b > 0.0 else (0.0, 0.0, 0.0, 0.0)
    Fp1, Fp2 = polach_forces(xi, eta, phi, N, mu, P[I_G], a, b, C11, C22, C23, P[I_KA], P[I_KS])
    return -Fp1, -Fp2, mu
