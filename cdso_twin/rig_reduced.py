"""Reduced roller-rig plant in Exudyn: the rotational dynamics of 8 rollers and 4 wheelsets.

Exudyn model::

    wheelset w (w = 0..3):  Node1D (rotation angle) + ObjectRotationalMass1D, inertia J_w
    roller i   (i = 0..7):  Node1D + ObjectRotationalMass1D, inertia J_r + J_mot (direct drive);
                            roller i carries the wheel on side i % 2 (0 left, 1 right) of wheelset i // 2
    rig forces:             one ObjectGenericODE2 over all 12 nodes whose forceUserFunction returns
                            the 8 wheel–roller creep contacts (Polach law, the rig's high real
                            adhesion, static wheel loads), the motor torques on the rollers and the
                            brake torques C_s on the wheelsets.

All axes are parallel to the rig's +y axis (the wheelset axle). A forward-rolling wheelset has
omega_w > 0 and turns its rollers the other way, omega_r = -(r_w / r_r) omega_w. The slip velocity
of the wheel relative to the roller at the contact is s = -omega_w r_w - omega_r r_r; the creepage
e = s / max(V, v_min) with V the mean rolling speed is positive when the wheel is braked. The creep
force T_c = F(e) (positive braking) puts the torque r_w T_c on the wheelset and r_r T_c on the
roller. The motor torque u acts on the roller about +y; its drive follows the command through a
first-order lag (bandwidth parameter) and is saturated at the motor envelope. The brake torque
C_s (negative) is a friction torque: it opposes the wheelset's rotation and, regularised below
``brake_omega_eps_rad_s``, holds the wheelset at rest instead of reversing it.

The motor and brake torques are applied inside the same user function (from arrays the HIL tick
writes) rather than through LoadCoordinate items: it saves 12 SetLoadParameter calls per tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .contact.polach import polach_longitudinal
from .controller import motor_torque_limit
from .estimator import SensorParams
from .params import ParameterError, Validated, param
from .safety import supervise_reduced
from .solver import SolverSettings, run_sampled
from .vehicle import G_ACC, VehicleParams


@dataclass(frozen=True)
class AxialLinkParams(Validated):
    """Front and rear axial links holding the vehicle on the rig (paper 3.1.2, Table 2).

    Modelled by the 3D plant only (the reduced plant has no translational degrees of freedom).
    """

    dof: int = param(5, choices=(5, 2), plants=("3d",),
                     doc="degrees of freedom constrained: 5 (nominal) or 2 (only x and y)")
    k_c_N_m: float = param(1e8, unit="N/m", gt=0.0, plants=("3d",), doc="constraint stiffness k_c")
    c_c_Ns_m: float = param(1e5, unit="N s/m", ge=0.0, plants=("3d",), doc="constraint damping c_c")
    length_m: float = param(3.0, unit="m", gt=0.0, plants=("3d",),
                            doc="length of a link from its carbody end to its anchor on the rig (estimate)")
    height_m: float = param(1.06, unit="m", gt=0.0, plants=("3d",),
                            doc="height of the link's carbody end above the roller crowns (coupler height)")
    rating_N: float = param(4.0e5, unit="N", gt=0.0, plants=("3d",),
                            doc="rated force of one axial link (estimate; the links carry the vehicle's "
                                "whole braking force)")


@dataclass(frozen=True)
class Contact3DParams(Validated):
    """Wheel–roller contact of the 3D plant (contact library, docs/contact.md)."""

    wheel_profile: str = param("S1002", plants=("3d",),
                               doc="'S1002' or a profile file (.txt y z in mm, .prw), relative to models/")
    roller_profile: str = param("60E1", plants=("3d",),
                                doc="'60E1' (canted by laying_angle_inv) or a laid roller-profile file (.txt, .prr)")
    laying_angle_inv: float = param(20.0, ge=0.0, le=100.0, plants=("3d",),
                                    doc="laying angle alpha_p as 1:N (20, 40; 0 = upright)")
    damping_Ns_m: float = param(2.0e5, unit="N s/m", ge=0.0, plants=("3d",),
                                doc="normal contact damping per contact (about 10 % of critical)")
    v_min_m_s: float = param(0.5, unit="m/s", gt=0.0, plants=("3d",),
                             doc="floor of the rolling speed in the creepages")

    def _check(self, source: str, prefix: str) -> None:
        from .contact.profiles import ProfileError
        p = f"{prefix}." if prefix else ""
        for key in ("wheel_profile", "roller_profile"):
            try:
                load_profile_ref(getattr(self, key), "wheel" if key == "wheel_profile" else "rail")
            except ProfileError as exc:
                raise ParameterError(source, p + key, str(exc)) from None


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


@dataclass(frozen=True)
class SupportParams(Validated):
    """Roller supports with 3-axial load cells (3D plant): the roller's bearing pedestals are
    springs in x and z, so the load cell reads the dynamic reaction k x + c x_dot, not the ideal
    contact force."""

    k_x_N_m: float = param(2.0e10, unit="N/m", gt=0.0, plants=("3d",),
                           doc="longitudinal stiffness of a roller support (estimate)")
    k_z_N_m: float = param(2.0e10, unit="N/m", gt=0.0, plants=("3d",),
                           doc="vertical stiffness of a roller support (estimate)")
    damping_ratio: float = param(0.1, ge=0.0, le=2.0, plants=("3d",),
                                 doc="damping ratio of the roller on its supports")


@dataclass(frozen=True)
class RigParams(Validated):
    """CDSO roller rig (paper Table 1) and the wheel–roller contact of the real rig."""

    r_r_m: float = param(0.725, unit="m", gt=0.0, doc="roller radius r_r")
    m_r_kg: float = param(2980.0, unit="kg", gt=0.0, doc="roller mass m_r")
    J_r_kgm2: float = param(705.0, unit="kg m^2", gt=0.0, doc="roller inertia J_r")
    J_mot_kgm2: float = param(200.0, unit="kg m^2", ge=0.0, doc="motor inertia J_mot (direct drive)")
    T_nom_Nm: float = param(38500.0, unit="N m", gt=0.0, doc="motor nominal torque T_nom")
    omega_max_rad_s: float = param(141.0, unit="rad/s", gt=0.0, doc="motor maximum speed omega_max")
    omega_base_rad_s: float = param(100.0, unit="rad/s", gt=0.0,
                                    doc="motor base speed: constant torque below, constant power above")
    drive_bandwidth_hz: float = param(200.0, unit="Hz", gt=0.0, doc="torque-control bandwidth of the drive")
    mu_rig: float = param(0.30, gt=0.0, le=1.0, doc="real wheel–roller friction coefficient")
    k_A: float = param(1.0, gt=0.0, le=1.0, doc="Polach k_A of the wheel–roller contact (clean, dry)")
    k_S: float = param(0.4, gt=0.0, le=1.0, doc="Polach k_S of the wheel–roller contact")
    G_Pa: float = param(82e9, unit="Pa", gt=0.0, doc="shear modulus")
    ab_ref_m2: float = param(5.0269e-5, unit="m^2", gt=0.0, doc="Hertz a*b of the wheel–roller patch at Q_ref_N")
    Q_ref_N: float = param(88290.0, unit="N", gt=0.0, doc="reference wheel load of ab_ref_m2")
    C11: float = param(3.436, gt=0.0, doc="Kalker C11 at the wheel–roller patch's a/b")
    v_min_m_s: float = param(0.1, unit="m/s", gt=0.0, doc="creepage regularisation near standstill")
    drive_power_supply_W: float = param(1.6e7, unit="W", gt=0.0,
                                        doc="rated power of the rig's drive supply, all motors together")
    brake_omega_eps_rad_s: float = param(0.2, unit="rad/s", gt=0.0,
                                         doc="friction brake on the rig wheelset: the torque falls linearly "
                                             "to zero below this speed (regularised Coulomb friction)")
    sensors: SensorParams = field(default_factory=SensorParams)
    links: AxialLinkParams = field(default_factory=AxialLinkParams)
    contact3d: Contact3DParams = field(default_factory=Contact3DParams)
    support: SupportParams = field(default_factory=SupportParams)

    @property
    def J_roller(self) -> float:
        """Roller plus motor inertia J = J_r + J_mot (facts decision 5)."""
        return self.J_r_kgm2 + self.J_mot_kgm2

    def _check(self, source: str, prefix: str) -> None:
        p = f"{prefix}." if prefix else ""
        if self.omega_base_rad_s > self.omega_max_rad_s:
            raise ParameterError(source, p + "omega_base_rad_s", "must not exceed omega_max_rad_s")
        if self.k_S > self.k_A:
            raise ParameterError(source, p + "k_S", "Polach requires k_S <= k_A")


@njit(cache=True)
def rig_forces(omega, r_w, r_r, N_wheel, mu, G, ab_ref, Q_ref, C11, k_A, k_S, v_min, w_eps,
               T_motor, C_s, out, T_c, C_applied):
    """Generalized forces (12,) of the reduced rig at the node velocities omega (12,) rad/s.

    Also fills T_c (8,), the contact forces, and C_applied (4,), the brake torques acting.
    """
    for k in range(12):
        out[k] = 0.0
    ab = ab_ref * (N_wheel / Q_ref) ** (2.0 / 3.0)
    for i in range(8):
        w = i // 2
        ww = omega[w]
        wr = omega[4 + i]
        s = -ww * r_w - wr * r_r
        V = 0.5 * (abs(ww) * r_w + abs(wr) * r_r)
        if V < v_min:
            V = v_min
        F, dF = polach_longitudinal(s / V, N_wheel, mu, G, ab, C11, k_A, k_S)
        T_c[i] = F
        out[w] += r_w * F
        out[4 + i] += r_r * F + T_motor[i]
    for w in range(4):
        c = C_s[w]
        if c < 0.0:                      # friction brake: opposes the rotation, regularised at rest
            x = omega[w] / w_eps
            c *= 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
        C_applied[w] = c
        out[w] += c


@njit(cache=True)
def _drive(u, T_motor, beta, omega_r, T_nom, omega_base, omega_max):
    for i in range(8):
        lim = motor_torque_limit(omega_r[i], T_nom, omega_base, omega_max)
        c = u[i]
        if c > lim:
            c = lim
        elif c < -lim:
            c = -lim
        T_motor[i] += beta * (c - T_motor[i])


class ReducedRigPlant:
    """The reduced plant behind the plant interface shared with the 3D rig.

    Interface: :meth:`measure` refreshes ``theta_r`` (8,), ``omega_r`` (8,), ``omega_w`` (4,),
    ``T_c`` (8,), ``N_c`` (8,), ``T_lc``, ``N_lc`` (8,, the load cells' forces), ``T_motor`` (8,),
    ``C_applied`` (4,) from the current state; :meth:`hold_speed` sets the pre-test state and
    :meth:`settle` lets it settle; :meth:`actuate` sets the drive commands u (8,) and brake torques
    C_s (4,) for the next HIL period; :meth:`run` integrates, calling ``tick(t)`` once per HIL
    period (return False to stop); :meth:`record` fills the plant's own ``signals``.
    """

    kind = "reduced"
    #: signals beyond the HIL core's: none (the 3D plant has its displacements, ...)
    signals: dict = {}

    def __init__(self, rig: RigParams, vehicle: VehicleParams, dt: float, v0: float,
                 solver: SolverSettings):
        import exudyn as exu
        from exudyn.itemInterface import Node1D, ObjectGenericODE2, ObjectRotationalMass1D, VObjectGenericODE2

        self.rig, self.vehicle, self.dt, self.solver = rig, vehicle, dt, solver
        self._exu = exu
        self.N_wheel = vehicle.mass_kg * G_ACC / 8.0
        r_w, r_r = vehicle.r_w_m, rig.r_r_m
        omega_w0 = v0 / r_w
        omega_r0 = -v0 / r_r
        self.SC = exu.SystemContainer()
        mbs = self.mbs = self.SC.AddSystem()
        nodes = []
        for w in range(4):
            n = mbs.AddNode(Node1D(referenceCoordinates=[0.0], initialCoordinates=[0.0],
                                   initialVelocities=[omega_w0]))
            mbs.AddObject(ObjectRotationalMass1D(nodeNumber=n, inertia=vehicle.J_w_kgm2))
            nodes.append(n)
        for i in range(8):
            n = mbs.AddNode(Node1D(referenceCoordinates=[0.0], initialCoordinates=[0.0],
                                   initialVelocities=[omega_r0]))
            mbs.AddObject(ObjectRotationalMass1D(nodeNumber=n, inertia=rig.J_roller))
            nodes.append(n)
        self.T_motor = np.zeros(8)
        self.C_s = np.zeros(4)
        self._out = np.zeros(12)
        self._T_c_uf = np.zeros(8)
        self._C_uf = np.zeros(4)
        self._consts = (r_w, r_r, self.N_wheel, rig.mu_rig, rig.G_Pa, rig.ab_ref_m2, rig.Q_ref_N, rig.C11,
                        rig.k_A, rig.k_S, rig.v_min_m_s, rig.brake_omega_eps_rad_s)
        consts, T_motor, C_s, out, T_c_uf, C_uf = (self._consts, self.T_motor, self.C_s, self._out,
                                                   self._T_c_uf, self._C_uf)

        def force_uf(mbs_, t, itemNumber, q, q_t):
            rig_forces(np.asarray(q_t), *consts, T_motor, C_s, out, T_c_uf, C_uf)
            return out.tolist()

        self._force_uf = force_uf
        mbs.AddObject(ObjectGenericODE2(nodeNumbers=nodes,
                                        massMatrix=exu.MatrixContainer(np.zeros((12, 12))),
                                        forceUserFunction=force_uf,
                                        visualization=VObjectGenericODE2(show=False)))
        mbs.Assemble()
        self._beta = 1.0 - math.exp(-2.0 * math.pi * rig.drive_bandwidth_hz * dt)
        self.theta_r = np.zeros(8)
        self.omega_r = np.full(8, omega_r0)
        self.omega_w = np.full(4, omega_w0)
        self.T_c = np.zeros(8)
        self.C_applied = np.zeros(4)
        self.N_c = np.full(8, self.N_wheel)
        # the load cells of this plant read the contact forces themselves (no support dynamics)
        self.T_lc, self.N_lc = self.T_c, self.N_c
        self._q = np.zeros(12)
        self._w = np.zeros(12)
        #: static wheel load (N), the reference of the wheel-unloading monitor
        self.static_wheel_load = self.N_wheel

    def supervise(self, work: np.ndarray, lim: np.ndarray, consts: np.ndarray, dt: float) -> int:
        """One tick of the rig safety supervisor (cdso_twin.safety) on the current outputs."""
        return supervise_reduced(self.omega_w, self.omega_r, self.T_motor, self.T_lc, self.N_lc, consts,
                                 work, lim, dt, self.vehicle.r_w_m, self.rig.r_r_m)

    def measure(self) -> None:
        """Refresh the plant outputs from the current Exudyn state."""
        sd = self.mbs.systemData
        cfg = self._exu.ConfigurationType.Current
        self._q[:] = sd.GetODE2Coordinates(cfg)
        self._w[:] = sd.GetODE2Coordinates_t(cfg)
        self.theta_r[:] = self._q[4:]
        self.omega_r[:] = self._w[4:]
        self.omega_w[:] = self._w[:4]
        rig_forces(self._w, *self._consts, self.T_motor, self.C_s, self._out, self.T_c, self.C_applied)

    def hold_speed(self, C_s: np.ndarray) -> np.ndarray:
        """Pre-test state: brakes applied at C_s (4,) N m while the motors hold the rollers' speed.

        Sets the brake torques and the motor torques that balance them without acceleration
        (wheel: C_s + 2 r_w T_c = 0; roller: T_motor + r_r T_c = 0); returns T_motor (8,).
        """
        self.C_s[:] = C_s
        T_c = -np.repeat(np.asarray(C_s, dtype=float), 2) / (2.0 * self.vehicle.r_w_m)
        self.T_motor[:] = -self.rig.r_r_m * T_c
        # start with the creep that carries T_c, so the contact is in steady state at t = 0
        r_w, r_r = self.vehicle.r_w_m, self.rig.r_r_m
        w = self._exu.ConfigurationType.Initial
        sd = self.mbs.systemData
        qt = np.array(sd.GetODE2Coordinates_t(w))
        for i in range(8):
            ww = qt[i // 2]
            V = ww * r_w
            e = self._creepage_for(T_c[i], V)
            qt[4 + i] = -(ww * r_w + e * V) / r_r
        sd.SetODE2Coordinates_t(qt.tolist(), w)
        sd.SetODE2Coordinates_t(qt.tolist(), self._exu.ConfigurationType.Current)
        self.omega_r[:] = qt[4:]
        return self.T_motor.copy()

    def _creepage_for(self, T: float, V: float) -> float:
        """Creepage at which the wheel–roller contact carries T (N), by bisection."""
        c = self._consts
        lo, hi = (0.0, 0.2) if T >= 0 else (-0.2, 0.0)
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            ab = c[5] * (c[2] / c[6]) ** (2.0 / 3.0)
            F = polach_longitudinal(mid, c[2], c[3], c[4], ab, c[7], c[8], c[9])[0]
            if F < T:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def actuate(self, u: np.ndarray, C_s: np.ndarray) -> None:
        """Drive commands u (8,) N m and brake torques C_s (4,) N m for the next HIL period."""
        r = self.rig
        _drive(u, self.T_motor, self._beta, self.omega_r, r.T_nom_Nm, r.omega_base_rad_s, r.omega_max_rad_s)
        self.C_s[:] = C_s

    def settle(self, duration: float) -> None:
        """Nothing to settle: the plant has no suspensions or translational coordinates (the
        contact starts in steady state, see :meth:`hold_speed`)."""

    def record(self, ch, r: int) -> None:
        """No signals beyond the HIL core's."""

    def run(self, tick, t_end: float) -> None:
        """Integrate to t_end (s), calling ``tick(t)`` at every HIL sample (False stops); see
        :func:`cdso_twin.solver.run_sampled`."""
        run_sampled(self.mbs, self.solver, "reduced", self.dt, t_end, tick)
