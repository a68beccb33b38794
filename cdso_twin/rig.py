"""The CDSO roller rig as both plants share it: its parameters, its motors and drives, its brake model.

What is here is the rig's hardware, whichever model of it runs (:mod:`cdso_twin.rig_reduced`,
:mod:`cdso_twin.rig3d`):

- :class:`RigParams` (``models/cdso_rig.toml``, paper Table 1) with its sections: the wheel-roller
  patch (:class:`cdso_twin.patch.PolachPatch`, ``[patch]``: the tangential law, Polach by default,
  of both plants' contacts), the sensors
  (:class:`SensorParams`, ``[sensors]``), the axial links (:class:`AxialLinkParams`, ``[links]``),
  the 3D contact (:class:`Contact3DParams`, ``[contact3d]``) and the roller supports
  (:class:`SupportParams`, ``[support]``); :func:`load_profile_ref` reads a profile reference;
- the motor torque envelope :func:`motor_torque_limit` (T_nom below the base speed, constant power
  above it, zero beyond omega_max): the rig's motor, which the controllers, the safety supervisor
  and the validity verdict all respect;
- the drive model :func:`drive_step`: the command u saturated at the envelope, through a
  first-order lag of bandwidth ``drive_bandwidth_hz`` (:func:`drive_lag_factor`), once per HIL
  period;
- the friction brake on the rig wheelset :func:`friction_brake`: the command C_s (negative) opposes
  the wheel's rotation relative to its bogie (the rig's frame for the reduced plant) and falls
  linearly to zero below ``brake_omega_eps_rad_s`` (regularised Coulomb friction), so a braked
  wheelset is held at rest instead of reversed.

The kernels are numba functions that the plants' own kernels call (inlined by LLVM: no cost).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .constants import N_ROLLERS
from .params import ParameterError, Validated, param
from .patch import PolachPatch
from .plant import MULTIBODY_PLANTS

_3D = MULTIBODY_PLANTS


@dataclass(frozen=True, kw_only=True)
class SensorParams(Validated):
    """Roller-rig sensors."""

    encoder_bits: int = param(ge=8, le=32, doc="absolute encoder resolution (bits per revolution)")
    load_cell_noise_N: float = param(unit="N", ge=0.0, doc="load-cell noise, standard deviation per axis")
    load_cell_range_x_N: float = param(unit="N", gt=0.0,
                                       doc="measuring range of a load cell, longitudinal (+-)")
    load_cell_range_z_N: float = param(unit="N", gt=0.0,
                                       doc="measuring range of a load cell, vertical (+-)")


@dataclass(frozen=True, kw_only=True)
class AxialLinkParams(Validated):
    """Front and rear axial links holding the vehicle on the rig (paper 3.1.2, Table 2).

    Modelled by the 3D plant only (the reduced plant has no translational degrees of freedom).
    """

    dof: int = param(5, choices=(5, 2), plants=_3D,
                     doc="degrees of freedom constrained: 5 (nominal) or 2 (only x and y)")
    k_c_N_m: float = param(unit="N/m", gt=0.0, plants=_3D, doc="constraint stiffness k_c")
    c_c_Ns_m: float = param(unit="N s/m", ge=0.0, plants=_3D, doc="constraint damping c_c")
    length_m: float = param(unit="m", gt=0.0, plants=_3D,
                            doc="length of a link from its carbody end to its anchor on the rig (estimate)")
    height_m: float = param(unit="m", gt=0.0, plants=_3D,
                            doc="height of the link's carbody end above the roller crowns (coupler height)")
    rating_N: float = param(unit="N", gt=0.0, plants=_3D,
                            doc="rated force of one axial link (estimate; the links carry the vehicle's "
                                "whole braking force)")


@dataclass(frozen=True, kw_only=True)
class Contact3DParams(Validated):
    """Wheel–roller contact of the 3D plant (contact library, docs/contact.md)."""

    wheel_profile: str = param(plants=_3D,
                               doc="'S1002' or a profile file (.txt y z in mm, .prw), relative to models/")
    roller_profile: str = param(plants=_3D,
                                doc="a rail head, '60E1' (EN 13674-1), 'UIC60' or '60E2' (canted by "
                                    "laying_angle_inv; docs/rail_heads.md), or a laid roller-profile file (.txt, .prr)")
    laying_angle_inv: float = param(ge=0.0, le=100.0, plants=_3D,
                                    doc="laying angle alpha_p as 1:N (20, 40; 0 = upright)")
    damping_Ns_m: float = param(unit="N s/m", ge=0.0, plants=_3D,
                                doc="normal contact damping per contact (about 10 % of critical)")
    v_min_m_s: float = param(unit="m/s", gt=0.0, plants=_3D,
                             doc="floor of the rolling speed in the creepages")
    flange_strips: bool = param(plants=_3D,
                                doc="the flange root and flange as a distributed (strip) contact, continuous up to "
                                    "the gauge corner; false: Hertz points everywhere (docs/contact.md, "
                                    "'Flange contact')")
    flange_zone_start_deg: float = param(unit="deg", gt=0.0, lt=90.0, plants=_3D,
                                         doc="wheel profile slope where the strips start to take over from the points")
    flange_zone_end_deg: float = param(unit="deg", gt=0.0, lt=90.0, plants=_3D,
                                       doc="wheel profile slope from which the strips carry the whole contact")
    strip_step_mm: float = param(unit="mm", gt=0.0, le=1.0, plants=_3D,
                                 doc="spacing of the strips in the wheel's lateral coordinate")

    def _check(self, source: str, prefix: str) -> None:
        from .contact.profiles import ProfileError
        p = f"{prefix}." if prefix else ""
        if not self.flange_zone_start_deg < self.flange_zone_end_deg:
            raise ParameterError(source, p + "flange_zone_end_deg",
                                 f"must be above flange_zone_start_deg ({self.flange_zone_start_deg!r}), "
                                 f"got {self.flange_zone_end_deg!r}")
        for key in ("wheel_profile", "roller_profile"):
            try:
                prof = load_profile_ref(getattr(self, key), "wheel" if key == "wheel_profile" else "rail")
            except ProfileError as exc:
                raise ParameterError(source, p + key, str(exc)) from None
            if key == "wheel_profile" and self.flange_strips:     # the flange zone must exist on it
                from .contact.profiles import wheel_s1002
                from .contact.wheel_roller import flange_zone_bounds
                try:
                    flange_zone_bounds(prof or wheel_s1002(), self.flange_zone_start_deg, self.flange_zone_end_deg)
                except ProfileError as exc:
                    raise ParameterError(source, p + "flange_zone_end_deg",
                                         f"{exc} (set flange_strips = false for Hertz points everywhere)") from None


def load_profile_ref(ref: str, kind: str):
    """A profile reference: 'S1002' / '60E1' (None is returned: the built-in standard), else the
    file (absolute, or relative to the shipped models/) read as a profile of ``kind``.

    A scenario resolves a relative reference next to the parameter-set file (or the scenario) that
    names it first and passes the file found there as an absolute path
    (:func:`cdso_twin.scenario.load_scenario_data`, :mod:`cdso_twin.resources`)."""
    from . import resources
    from .contact.profiles import ProfileError, read_profile
    if resources.is_builtin_profile(ref):
        if (ref == "S1002") != (kind == "wheel"):
            raise ProfileError(ref, f"is not a {kind} profile")
        return None
    path, _ = resources.find_profile(ref)
    if path is None:
        raise ProfileError(ref, resources.profile_not_found(ref))
    prof = read_profile(path, kind=kind)
    if prof.kind != kind:
        prof = type(prof)(prof.y, prof.z, kind=kind, name=prof.name, meta=prof.meta)
    return prof


@dataclass(frozen=True, kw_only=True)
class SupportParams(Validated):
    """Roller supports with 3-axial load cells (3D plant): the roller's bearing pedestals are
    springs in x and z, so the load cell reads the dynamic reaction k x + c x_dot, not the ideal
    contact force."""

    k_x_N_m: float = param(unit="N/m", gt=0.0, plants=_3D,
                           doc="longitudinal stiffness of a roller support (estimate)")
    k_z_N_m: float = param(unit="N/m", gt=0.0, plants=_3D,
                           doc="vertical stiffness of a roller support (estimate)")
    damping_ratio: float = param(ge=0.0, le=2.0, plants=_3D,
                                 doc="damping ratio of the roller on its supports")


@dataclass(frozen=True, kw_only=True)
class RigParams(Validated):
    """CDSO roller rig (paper Table 1) and the wheel–roller contact of the real rig."""

    r_r_m: float = param(unit="m", gt=0.0, doc="roller radius r_r")
    m_r_kg: float = param(unit="kg", gt=0.0, doc="roller mass m_r")
    J_r_kgm2: float = param(unit="kg m^2", gt=0.0, doc="roller inertia J_r")
    J_mot_kgm2: float = param(unit="kg m^2", ge=0.0, doc="motor inertia J_mot (direct drive)")
    T_nom_Nm: float = param(unit="N m", gt=0.0, doc="motor nominal torque T_nom")
    omega_max_rad_s: float = param(unit="rad/s", gt=0.0, doc="motor maximum speed omega_max")
    omega_base_rad_s: float = param(unit="rad/s", gt=0.0,
                                    doc="motor base speed: constant torque below, constant power above")
    drive_bandwidth_hz: float = param(unit="Hz", gt=0.0, doc="torque-control bandwidth of the drive")
    mu_rig: float = param(gt=0.0, le=1.0, doc="real wheel–roller friction coefficient")
    #: the wheel-roller patch ([patch]: tangential_law, kalker_factor, k_A, k_S, G_Pa, ab_ref_m2, Q_ref_N, C11);
    #: its tangential law is also the 3D plant's (cdso_twin.rig3d.make_pairs)
    patch: PolachPatch
    v_min_m_s: float = param(unit="m/s", gt=0.0, doc="creepage regularisation near standstill")
    drive_power_supply_W: float = param(unit="W", gt=0.0,
                                        doc="rated power of the rig's drive supply, all motors together")
    brake_omega_eps_rad_s: float = param(unit="rad/s", gt=0.0,
                                         doc="friction brake on the rig wheelset: the torque falls linearly "
                                             "to zero below this speed (regularised Coulomb friction)")
    sensors: SensorParams
    links: AxialLinkParams
    contact3d: Contact3DParams
    support: SupportParams

    @property
    def J_roller(self) -> float:
        """Roller plus motor inertia J = J_r + J_mot (docs/decisions.md, decision 5)."""
        return self.J_r_kgm2 + self.J_mot_kgm2

    def _check(self, source: str, prefix: str) -> None:
        p = f"{prefix}." if prefix else ""
        if self.omega_base_rad_s > self.omega_max_rad_s:
            raise ParameterError(source, p + "omega_base_rad_s", "must not exceed omega_max_rad_s")


# ------------------------------------------------------------------------------- motors and drives


@njit(cache=True)
def motor_torque_limit(omega_r: float, T_nom: float, omega_base: float, omega_max: float) -> float:
    """Torque capability (N m) of the direct-drive IPM motor at roller speed omega_r (rad/s)."""
    w = abs(omega_r)
    if w >= omega_max:
        return 0.0
    if w <= omega_base:
        return T_nom
    return T_nom * omega_base / w


@njit(cache=True)
def motor_torque_limits(omega_r: np.ndarray, T_nom: float, omega_base: float, omega_max: float) -> np.ndarray:
    """:func:`motor_torque_limit` of every element of an array of roller speeds (rad/s)."""
    flat = omega_r.ravel()
    out = np.empty(flat.shape[0])
    for i in range(flat.shape[0]):
        out[i] = motor_torque_limit(flat[i], T_nom, omega_base, omega_max)
    return out.reshape(omega_r.shape)


def drive_lag_factor(bandwidth_hz: float, dt: float) -> float:
    """beta of the drive's first-order lag discretised exactly at the HIL period dt (s):
    T <- T + beta (u - T), beta = 1 - exp(-2 pi f dt)."""
    return 1.0 - math.exp(-2.0 * math.pi * bandwidth_hz * dt)


@njit(cache=True)
def drive_step(u, T_motor, beta, omega_r, T_nom, omega_base, omega_max):
    """One HIL period of the 8 drives: each command u[i] (N m) saturated at the motor envelope at
    omega_r[i], then T_motor[i] (updated in place) follows it through the first-order lag beta
    (:func:`drive_lag_factor`)."""
    for i in range(N_ROLLERS):
        lim = motor_torque_limit(omega_r[i], T_nom, omega_base, omega_max)
        c = u[i]
        if c > lim:
            c = lim
        elif c < -lim:
            c = -lim
        T_motor[i] += beta * (c - T_motor[i])


# ------------------------------------------------------------------------------- friction brake


@njit(cache=True, inline="always")
def friction_brake(C: float, omega: float, omega_eps: float) -> float:
    """Brake torque (N m) acting on a wheelset turning at omega (rad/s, relative to the body that
    carries the brake) for the command C: a negative C is friction, opposing the rotation and
    falling linearly to zero below omega_eps (regularised Coulomb friction); a positive C acts as
    it is."""
    if C < 0.0:
        x = omega / omega_eps
        C *= 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
    return C


__all__ = ["RigParams", "SensorParams", "AxialLinkParams", "Contact3DParams", "SupportParams", "PolachPatch",
           "load_profile_ref", "motor_torque_limit", "motor_torque_limits", "drive_lag_factor", "drive_step",
           "friction_brake"]
