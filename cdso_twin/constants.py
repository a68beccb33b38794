"""Physical constants and the rig's layout: the numbers every room shares, in one place.

Module-level ints are compile-time constants inside numba kernels, so the kernels may use
:data:`N_WHEELSETS` and :data:`N_ROLLERS` at no cost where the count names the rig's layout.
"""

from __future__ import annotations

#: standard gravity (m/s^2)
G_ACC = 9.81

#: wheelsets of the locomotive on the rig (a Bo'Bo': cdso_twin.vehicle3d.N_BOGIES x N_WHEELSETS_PER_BOGIE)
N_WHEELSETS = 4
#: rollers of the rig: one under each wheel, roller i under wheel i % 2 (0 left) of wheelset i // 2
N_ROLLERS = 2 * N_WHEELSETS

__all__ = ["G_ACC", "N_WHEELSETS", "N_ROLLERS"]
