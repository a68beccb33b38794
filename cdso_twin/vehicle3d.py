"""Parameters of the 3D multibody model of the E464 on the rig (paper 3.1.1), used by the 3D plant.

The masses, wheelset data, heights and the longitudinal/vertical suspension values come from the
2D parameter set (:class:`cdso_twin.vehicle.VehicleParams`, ``models/e464.toml``) so that the
virtual vehicle and the vehicle on the rig are the same locomotive; this set adds what only a 3D
model needs: roll and yaw inertias, lateral suspension, anti-yaw dampers, lateral bump-stops,
anti-roll bars and the axlebox masses. The E464's suspension data are not public: every value
here is an estimate typical of a Bo'Bo' locomotive (``models/e464_3d.toml`` marks each one).

Lumping: the 8 axleboxes are not separate bodies. They sit below the primary suspension and move
with the wheelset (the axlebox bearing lets the axle spin, the bushings are two orders of
magnitude stiffer than the primary springs, so the axlebox modes lie above 100 Hz, beyond the
HIL bandwidth); their mass is added to the wheelset's translational mass and to its roll and yaw
inertias, not to its spin inertia J_w, and is taken off the bogie mass of the 2D set so that the
total mass is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

from .params import Validated, param

_3D = ("3d",)


@dataclass(frozen=True)
class Vehicle3DParams(Validated):
    """E464 3D model: the values the 2D model does not have (all estimates, see the module doc)."""

    name: str = param("E464 3D", doc="label")
    m_axlebox_kg: float = param(200.0, unit="kg", ge=0.0, plants=_3D,
                                doc="mass of one axlebox, lumped into its wheelset (taken off the bogie)")
    I_ws_xz_kgm2: float = param(720.0, unit="kg m^2", gt=0.0, plants=_3D,
                                doc="wheelset roll and yaw inertia (without axleboxes)")
    I_carbody_xx_kgm2: float = param(7.5e4, unit="kg m^2", gt=0.0, plants=_3D, doc="carbody roll inertia")
    I_carbody_zz_kgm2: float = param(1.2e6, unit="kg m^2", gt=0.0, plants=_3D, doc="carbody yaw inertia")
    I_bogie_xx_kgm2: float = param(6.0e3, unit="kg m^2", gt=0.0, plants=_3D, doc="bogie roll inertia")
    I_bogie_zz_kgm2: float = param(1.2e4, unit="kg m^2", gt=0.0, plants=_3D, doc="bogie yaw inertia")
    half_axlebox_spacing_m: float = param(1.0, unit="m", gt=0.0, plants=_3D,
                                          doc="lateral half-distance of the primary suspensions")
    k_py_N_m: float = param(5.0e6, unit="N/m", gt=0.0, plants=_3D,
                            doc="primary lateral (bushing) stiffness per axlebox")
    c_py_Ns_m: float = param(1.0e4, unit="N s/m", ge=0.0, plants=_3D, doc="primary lateral damping per axlebox")
    half_flexicoil_spacing_y_m: float = param(1.0, unit="m", gt=0.0, plants=_3D,
                                              doc="lateral half-distance of the flexicoil springs "
                                                  "(4 per bogie, at +-half_secondary_spacing_m along x)")
    k_sy_N_m: float = param(3.0e5, unit="N/m", ge=0.0, plants=_3D,
                            doc="secondary lateral (flexicoil shear) stiffness per bogie")
    c_sy_Ns_m: float = param(4.0e4, unit="N s/m", ge=0.0, plants=_3D, doc="secondary lateral damper per bogie")
    c_antiyaw_Ns_m: float = param(4.0e5, unit="N s/m", ge=0.0, plants=_3D,
                                  doc="anti-yaw damper, one per bogie side (longitudinal)")
    half_antiyaw_spacing_m: float = param(1.35, unit="m", gt=0.0, plants=_3D,
                                          doc="lateral half-distance of the anti-yaw dampers")
    bumpstop_clearance_m: float = param(0.03, unit="m", ge=0.0, plants=_3D,
                                        doc="lateral clearance carbody-bogie before the bump-stop")
    k_bumpstop_N_m: float = param(2.0e6, unit="N/m", ge=0.0, plants=_3D, doc="lateral bump-stop stiffness")
    k_antiroll_Nm_rad: float = param(1.5e6, unit="N m/rad", ge=0.0, plants=_3D,
                                     doc="anti-roll bar torsional stiffness per bogie (carbody-bogie roll)")
    k_tr_y_N_m: float = param(0.0, unit="N/m", ge=0.0, plants=_3D,
                              doc="lateral stiffness of the traction rod (0: a pinned rod, longitudinal only)")

