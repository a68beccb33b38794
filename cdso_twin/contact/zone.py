"""The flange zone of a wheel: where its contact is the strips of :mod:`.strips` instead of Hertz
points, as a share lambda(s) of the wheel profile coordinate s.

lambda = 0 for s >= ``P[I_ZS0]`` (the tread: Hertz points only), 1 for s <= ``P[I_ZS1]`` (the flange
root and flange: strips only), a smoothstep in between; ``P[I_ZH]`` is the strips' spacing in the
wheel's lateral coordinate u (m), 0 for no flange zone (Hertz points everywhere). The three
entries follow the tangential law's (:data:`.tangential.N_PARAMS_TANGENTIAL`); a shorter parameter
vector has no flange zone.
"""

from __future__ import annotations

from numba import njit

from .tangential import N_PARAMS_TANGENTIAL

I_ZS0, I_ZS1, I_ZH = N_PARAMS_TANGENTIAL, N_PARAMS_TANGENTIAL + 1, N_PARAMS_TANGENTIAL + 2
#: length of a parameter vector with a flange zone
N_PARAMS_ZONE = N_PARAMS_TANGENTIAL + 3
#: a scanned slice of the flange zone less open than this arms the strips (m): while the warm
#: start reuses a scan (the wheel within 0.1 mm and 0.2 mrad of it, :mod:`.detection`) a strip
#: closes by at most ~0.9 mm (at 70 deg with every limit reached at once), and a minimum hides
#: between two 1 mm slices by at most ~0.35 mm
ZONE_ARM = 1.5e-3


@njit(cache=True, inline="always")
def has_zone(P):
    """Whether the pair's parameter vector P defines a flange zone."""
    return P.shape[0] >= N_PARAMS_ZONE and P[I_ZH] > 0.0


@njit(cache=True, inline="always")
def zone_weight(s, P):
    """The flange zone's share lambda (0 ... 1) at the wheel profile coordinate s (m)."""
    if not has_zone(P) or s >= P[I_ZS0]:
        return 0.0
    if s <= P[I_ZS1]:
        return 1.0
    x = (P[I_ZS0] - s) / (P[I_ZS0] - P[I_ZS1])
    return x * x * (3.0 - 2.0 * x)
