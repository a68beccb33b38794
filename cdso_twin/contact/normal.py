"""Normal contact of one contact point: Hertz from the normal approach plus a damping that fades
in over the first DAMPING_RAMP of approach.

N = K(A, B, E*) delta^1.5 + damping s(delta / DAMPING_RAMP) d(delta)/dt, N >= 0, with K exact
through the elliptic integrals (:func:`.hertz.hertz_from_penetration`) and the smoothstep
s(x) = x^2 (3 - 2x) on [0, 1] (1 beyond, 0 below).
"""

from __future__ import annotations

from numba import njit

from .hertz import hertz_from_penetration

#: Normal approach (m) over which the contact damping fades in from 0 (smoothstep): with the full
#: damping from the first touch, a point closing at v jumps from 0 to damping * v (2.3 kN for a
#: tread point closing at 12 mm/s) and the 3D solver's Newton fails. The static approach of a
#: rig wheel is 0.13 mm: running contacts are never inside the ramp.
DAMPING_RAMP = 1.0e-5


@njit(cache=True)
def normal_force(delta, ddelta, A, B, E_star, damping):
    """Normal force of a contact point with normal approach delta (m) closing at ddelta (m/s),
    half curvature sums A, B (1/m), modulus E_star (Pa) and damping (N s/m).

    Returns (N, k_n, a, b, p0): the normal force (N, >= 0), the elastic normal stiffness
    dN/d(delta) = 1.5 N_elastic / delta (N/m), the Hertz semi-axes a (rolling), b (lateral) (m)
    and the peak pressure p0 (Pa) of the elastic part."""
    Ne, a, b, p0 = hertz_from_penetration(delta, A, B, E_star)
    # the damping fades in over the first DAMPING_RAMP of approach (smoothstep): a contact
    # closing at speed starts from N = 0 (docs/contact.md "Flange contact")
    cd = damping
    if delta < DAMPING_RAMP:
        x = delta / DAMPING_RAMP
        cd *= x * x * (3.0 - 2.0 * x) if x > 0.0 else 0.0
    N = Ne + cd * ddelta
    if N < 0.0:
        N = 0.0
    kn = 1.5 * Ne / delta if delta > 0.0 else 0.0
    return N, kn, a, b, p0
