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

Geometry: the longitudinal positions (bogie pivots, wheelbase), heights and the secondary springs'
spacing along x come from the 2D set; this set adds the lateral spacings, the carbody length (the
axial links hold the carbody at its ends), the length of the traction rods and of the anti-yaw
dampers, and the axle arrangement. A second locomotive is a new pair of files (2D + 3D set), not a
code change: docs/vehicle_3d.md lists the keys and the steps.

Axle arrangement: the twin models a Bo'Bo' (2 bogies of 2 wheelsets, 4 wheelsets on the rig's 8
rollers). The virtual vehicle (17-DOF 2D model), the HIL blocks (4 wheelset channels, 8 roller
drives) and the 3D plant's rig element are built for that layout, so :attr:`n_bogies` and
:attr:`n_wheelsets_per_bogie` state it in the set and a set that asks for another layout is refused
with a clear message rather than run as a Bo'Bo'.
"""

from __future__ import annotations

from dataclasses import dataclass

from .params import ParameterError, Validated, param
from .plant import MULTIBODY_PLANTS

_3D = MULTIBODY_PLANTS

#: the axle arrangement the twin models (Bo'Bo'): bogies and wheelsets per bogie
N_BOGIES = 2
N_WHEELSETS_PER_BOGIE = 2


@dataclass(frozen=True, kw_only=True)
class Vehicle3DParams(Validated):
    """3D model of the locomotive (default: the E464): the values the 2D model does not have (see
    the module doc; the E464's are estimates unless ``models/e464_3d.toml`` names a source)."""

    name: str = param("E464 3D", doc="label")
    n_bogies: int = param(unit="1", ge=1, plants=_3D,
                          doc="number of bogies (the twin models a Bo'Bo': 2)")
    n_wheelsets_per_bogie: int = param(unit="1", ge=1, plants=_3D,
                                       doc="wheelsets per bogie (the twin models a Bo'Bo': 2)")
    carbody_length_m: float = param(unit="m", gt=0.0, le=40.0, plants=_3D,
                                    doc="carbody length between its ends, where the axial links are "
                                        "attached (front end at +L/2, rear at -L/2 from the centre)")
    traction_rod_length_m: float = param(unit="m", gt=0.0, le=5.0, plants=_3D,
                                         doc="traction rod, longitudinal, from the bogie pivot inboard "
                                             "(towards the carbody centre) to its carbody bracket, at "
                                             "vehicle.h_traction_rod_m")
    antiyaw_damper_length_m: float = param(unit="m", gt=0.0, le=5.0, plants=_3D,
                                           doc="anti-yaw damper, longitudinal, from the bogie frame "
                                               "side (at the bogie centre) outboard to its carbody "
                                               "bracket, at vehicle.h_secondary_m")
    m_axlebox_kg: float = param(unit="kg", ge=0.0, plants=_3D,
                                doc="mass of one axlebox, lumped into its wheelset (taken off the bogie)")
    I_ws_xz_kgm2: float = param(unit="kg m^2", gt=0.0, plants=_3D,
                                doc="wheelset roll and yaw inertia (without axleboxes)")
    I_carbody_xx_kgm2: float = param(unit="kg m^2", gt=0.0, plants=_3D, doc="carbody roll inertia")
    I_carbody_zz_kgm2: float = param(unit="kg m^2", gt=0.0, plants=_3D, doc="carbody yaw inertia")
    I_bogie_xx_kgm2: float = param(unit="kg m^2", gt=0.0, plants=_3D, doc="bogie roll inertia")
    I_bogie_zz_kgm2: float = param(unit="kg m^2", gt=0.0, plants=_3D, doc="bogie yaw inertia")
    half_axlebox_spacing_m: float = param(unit="m", gt=0.0, plants=_3D,
                                          doc="lateral half-distance of the primary suspensions")
    k_py_N_m: float = param(unit="N/m", gt=0.0, plants=_3D,
                            doc="primary lateral (bushing) stiffness per axlebox")
    c_py_Ns_m: float = param(unit="N s/m", ge=0.0, plants=_3D, doc="primary lateral damping per axlebox")
    half_flexicoil_spacing_y_m: float = param(unit="m", gt=0.0, plants=_3D,
                                              doc="lateral half-distance of the flexicoil springs "
                                                  "(4 per bogie, at +-half_secondary_spacing_m along x)")
    k_sy_N_m: float = param(unit="N/m", ge=0.0, plants=_3D,
                            doc="secondary lateral (flexicoil shear) stiffness per bogie")
    c_sy_Ns_m: float = param(unit="N s/m", ge=0.0, plants=_3D, doc="secondary lateral damper per bogie")
    c_antiyaw_Ns_m: float = param(unit="N s/m", ge=0.0, plants=_3D,
                                  doc="anti-yaw damper, one per bogie side (longitudinal)")
    half_antiyaw_spacing_m: float = param(unit="m", gt=0.0, plants=_3D,
                                          doc="lateral half-distance of the anti-yaw dampers")
    bumpstop_clearance_m: float = param(unit="m", ge=0.0, plants=_3D,
                                        doc="lateral clearance carbody-bogie before the bump-stop")
    k_bumpstop_N_m: float = param(unit="N/m", ge=0.0, plants=_3D, doc="lateral bump-stop stiffness")
    k_antiroll_Nm_rad: float = param(unit="N m/rad", ge=0.0, plants=_3D,
                                     doc="anti-roll bar torsional stiffness per bogie (carbody-bogie roll)")
    k_tr_y_N_m: float = param(unit="N/m", ge=0.0, plants=_3D,
                              doc="lateral stiffness of the traction rod (0: a pinned rod, longitudinal only)")

    def _check(self, source: str, prefix: str) -> None:
        p = f"{prefix}." if prefix else ""
        layout = (f"the twin models a Bo'Bo' only ({N_BOGIES} bogies of {N_WHEELSETS_PER_BOGIE} wheelsets: "
                  f"4 wheelsets on the rig's 8 rollers, the layout of the virtual vehicle, the HIL blocks "
                  f"and the 3D rig element)")
        if self.n_bogies != N_BOGIES:
            raise ParameterError(source, p + "n_bogies", f"{layout}; got {self.n_bogies} bogies")
        if self.n_wheelsets_per_bogie != N_WHEELSETS_PER_BOGIE:
            raise ParameterError(source, p + "n_wheelsets_per_bogie",
                                 f"{layout}; got {self.n_wheelsets_per_bogie} wheelsets per bogie")


def check_geometry(vehicle, v3: Vehicle3DParams, source: str = "") -> None:
    """Rules between the 2D set (``vehicle``, :class:`cdso_twin.vehicle.VehicleParams`) and the 3D
    set that the 3D plant needs: the carbody reaches beyond the outer wheelsets, the traction rods do
    not cross the carbody centre, the anti-yaw dampers end on the carbody. Raises
    :class:`~cdso_twin.params.ParameterError` naming the 3D key (``vehicle_3d.<key>``)."""
    a, b = vehicle.half_pivot_distance_m, vehicle.half_wheelbase_m
    half = 0.5 * v3.carbody_length_m
    if half <= a + b:
        raise ParameterError(source, "vehicle_3d.carbody_length_m",
                             f"{v3.carbody_length_m:g} m does not reach beyond the outer wheelsets "
                             f"(2 (half_pivot_distance_m + half_wheelbase_m) = {2 * (a + b):g} m)")
    if v3.traction_rod_length_m >= a:
        raise ParameterError(source, "vehicle_3d.traction_rod_length_m",
                             f"{v3.traction_rod_length_m:g} m: the rod, inboard from the pivot, would reach "
                             f"the carbody centre (half_pivot_distance_m = {a:g} m)")
    if a + v3.antiyaw_damper_length_m >= half:
        raise ParameterError(source, "vehicle_3d.antiyaw_damper_length_m",
                             f"{v3.antiyaw_damper_length_m:g} m: the damper, outboard from the pivot, would "
                             f"end beyond the carbody end ({half:g} m from the centre)")
