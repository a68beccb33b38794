"""Reduced roller-rig plant in Exudyn: the rotational dynamics of 8 rollers and 4 wheelsets.

Exudyn model::

    wheelset w (w = 0..3):  Node1D (rotation angle) + ObjectRotationalMass1D, inertia J_w
    roller i   (i = 0..7):  Node1D + ObjectRotationalMass1D, inertia J_r + J_mot (direct drive);
                            roller i carries the wheel on side i % 2 (0 left, 1 right) of wheelset i // 2
    rig forces:             one ObjectGenericODE2 over all 12 nodes whose forceUserFunction returns
                            the 8 wheel–roller creep contacts (the rig patch's tangential law:
                            Polach by default, FASTSIM or FaStrip; the rig's high real adhesion,
                            static wheel loads), the motor torques on the rollers and the brake
                            torques C_s on the wheelsets.

All axes are parallel to the rig's +y axis (the wheelset axle). A forward-rolling wheelset has
omega_w > 0 and turns its rollers the other way, omega_r = -(r_w / r_r) omega_w. The slip velocity
of the wheel relative to the roller at the contact is s = -omega_w r_w - omega_r r_r; the creepage
e = s / max(V, v_min) with V the mean rolling speed is positive when the wheel is braked. The creep
force T_c = F(e) (positive braking) puts the torque r_w T_c on the wheelset and r_r T_c on the
roller. The motor torque u acts on the roller about +y; its drive follows the command through a
first-order lag (bandwidth parameter) and is saturated at the motor envelope
(:func:`cdso_twin.rig.drive_step`). The brake torque C_s (negative) is a friction torque: it
opposes the wheelset's rotation and, regularised below ``brake_omega_eps_rad_s``, holds the
wheelset at rest instead of reversing it (:func:`cdso_twin.rig.friction_brake`). The parameters,
the drive and the brake are the rig's (:mod:`cdso_twin.rig`), shared with the 3D plant; this module
imports neither the virtual vehicle, the controllers nor the estimator.

The motor and brake torques are applied inside the same user function (from arrays the HIL tick
writes) rather than through LoadCoordinate items: it saves 12 SetLoadParameter calls per tick.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

from .constants import G_ACC, N_ROLLERS, N_WHEELSETS
from .contact.tangential import TANGENTIAL_LAWS, longitudinal_creep_force
from .jit import FastCall
from .patch import hertz_ab
from .plant import PLANT_REDUCED
from .rig import RigParams, drive_lag_factor, drive_step, friction_brake
from .safety import supervise_reduced
from .solver import SolverSettings, run_sampled

if TYPE_CHECKING:                      # the plant needs the vehicle's data, not the virtual vehicle's module
    from .vehicle import VehicleParams


#: coordinates of the rig element: the wheelsets' rotations, then the rollers'
NW = N_WHEELSETS
NCOORD = N_WHEELSETS + N_ROLLERS


@njit(cache=True)
def _slip(ww, wr, r_w, r_r, v_min):
    """Slip s = -omega_w r_w - omega_r r_r of a wheel on its roller, the rolling speed
    V = (|omega_w| r_w + |omega_r| r_r) / 2 (v_min below it) and dV/d(omega_w), dV/d(omega_r)
    (0 where V is clipped): the kinematics :func:`rig_forces` and :func:`rig_jacobian` share."""
    s = -ww * r_w - wr * r_r
    V = 0.5 * (abs(ww) * r_w + abs(wr) * r_r)
    if V < v_min:
        return s, v_min, 0.0, 0.0
    return s, V, 0.5 * r_w * math.copysign(1.0, ww), 0.5 * r_r * math.copysign(1.0, wr)


@njit(cache=True)
def rig_forces(omega, r_w, r_r, N_wheel, mu, G, ab_ref, Q_ref, C11, k_A, k_S, tlaw, kf, v_min, w_eps,
               T_motor, C_s, out, T_c, C_applied):
    """Generalized forces (12,) of the reduced rig at the node velocities omega (12,) rad/s.

    The creep force is the tangential law ``tlaw`` (TANGENTIAL_LAWS; kf its factor on C11, not
    used by Polach). Also fills T_c (8,), the contact forces, and C_applied (4,), the brake
    torques acting.
    """
    for k in range(NCOORD):
        out[k] = 0.0
    ab = hertz_ab(N_wheel, ab_ref, Q_ref)
    for i in range(N_ROLLERS):
        w = i // 2
        s, V, _, _ = _slip(omega[w], omega[NW + i], r_w, r_r, v_min)
        F, dF = longitudinal_creep_force(tlaw, s / V, N_wheel, mu, G, ab, C11, k_A, k_S, kf)
        T_c[i] = F
        out[w] += r_w * F
        out[NW + i] += r_r * F + T_motor[i]
    for w in range(N_WHEELSETS):
        c = friction_brake(C_s[w], omega[w], w_eps)      # the rig's frame carries the brake
        C_applied[w] = c
        out[w] += c


#: the number of arguments of :func:`element_forces` after (q, q_t)
ELEMENT_ARGS = 8


@njit(cache=True)
def element_forces(q, q_t, q_last, qt_last, c, T_motor, C_s, out, T_c, C_applied):
    """:func:`rig_forces` as the solvers call it (into ``out``, which it returns), keeping a copy
    of the state (q_last, qt_last): the last evaluation is Newton's at the converged state of a
    step, which :meth:`ReducedRigPlant.measure` samples. ``c`` holds rig_forces' 14 constants in
    its order (the law's code as a float), so that a call unboxes 10 arguments, not 23."""
    for k in range(NCOORD):
        q_last[k] = q[k]
        qt_last[k] = q_t[k]
    rig_forces(q_t, c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], int(c[10]), c[11], c[12], c[13],
               T_motor, C_s, out, T_c, C_applied)
    return out


@njit(cache=True)
def _sample(q_last, qt_last, T_c_last, C_last, theta_r, omega_r, omega_w, T_c, C_applied):
    """The plant's outputs from the last evaluation of the forces (:meth:`ReducedRigPlant.measure`)."""
    for i in range(N_ROLLERS):
        theta_r[i] = q_last[NW + i]
        omega_r[i] = qt_last[NW + i]
        T_c[i] = T_c_last[i]
    for w in range(N_WHEELSETS):
        omega_w[w] = qt_last[w]
        C_applied[w] = C_last[w]


@njit(cache=True)
def rig_jacobian(omega, fv, r_w, r_r, N_wheel, mu, G, ab_ref, Q_ref, C11, k_A, k_S, tlaw, kf, v_min, w_eps,
                 T_motor, C_s, J):
    """The reduced rig's Jacobian as Exudyn's jacobianUserFunction wants it, J = -fv dF/d(omega)
    (the forces of :func:`rig_forces` depend on the velocities only), analytic: with the slip
    s = -omega_w r_w - omega_r r_r, the rolling speed V = (|omega_w| r_w + |omega_r| r_r) / 2
    (constant v_min below it) and the creepage e = s / V,

        de/d(omega_w) = (-r_w - e dV/d(omega_w)) / V,    dV/d(omega_w) = r_w sign(omega_w) / 2

    (the same for a roller with r_r), dF/d(omega) = F'(e) de/d(omega) from the tangential law's
    own derivative, and the brake's regularised friction C omega / omega_eps below omega_eps."""
    for r in range(NCOORD):
        for k in range(NCOORD):
            J[r, k] = 0.0
    ab = hertz_ab(N_wheel, ab_ref, Q_ref)
    for i in range(N_ROLLERS):
        w = i // 2
        s, V, dVw, dVr = _slip(omega[w], omega[NW + i], r_w, r_r, v_min)
        e = s / V
        _, dF = longitudinal_creep_force(tlaw, e, N_wheel, mu, G, ab, C11, k_A, k_S, kf)
        dFw = dF * (-r_w - e * dVw) / V
        dFr = dF * (-r_r - e * dVr) / V
        J[w, w] -= fv * r_w * dFw
        J[w, NW + i] -= fv * r_w * dFr
        J[NW + i, w] -= fv * r_r * dFw
        J[NW + i, NW + i] -= fv * r_r * dFr
    for w in range(N_WHEELSETS):
        c = C_s[w]
        if c < 0.0 and abs(omega[w]) < w_eps:
            J[w, w] -= fv * c / w_eps
    return J


class ReducedRigPlant:
    """The reduced plant behind the plant interface (:class:`cdso_twin.plant.Plant`).

    Interface: :meth:`measure` refreshes ``theta_r`` (8,), ``omega_r`` (8,), ``omega_w`` (4,),
    ``T_c`` (8,), ``N_c`` (8,), ``T_lc``, ``N_lc`` (8,, the load cells' forces), ``T_motor`` (8,),
    ``C_applied`` (4,) from the current state; :meth:`hold_speed` sets the pre-test state and
    :meth:`settle` lets it settle; :meth:`actuate` sets the drive commands u (8,) and brake torques
    C_s (4,) for the next HIL period; :meth:`run` integrates, calling ``tick(t)`` once per HIL
    period (return False to stop); :meth:`record` fills the plant's own ``signals``.
    """

    kind = PLANT_REDUCED
    #: signals beyond the HIL core's: none (the 3D plant has its displacements, ...)
    signals: dict = {}

    def __init__(self, rig: RigParams, vehicle: VehicleParams, dt: float, v0: float,
                 solver: SolverSettings):
        import exudyn as exu
        from exudyn.itemInterface import Node1D, ObjectGenericODE2, ObjectRotationalMass1D, VObjectGenericODE2

        self.rig, self.vehicle, self.dt, self.solver = rig, vehicle, dt, solver
        self._exu = exu
        self.N_wheel = vehicle.mass_kg * G_ACC / N_ROLLERS
        r_w, r_r = vehicle.r_w_m, rig.r_r_m
        omega_w0 = v0 / r_w
        omega_r0 = -v0 / r_r
        self.SC = exu.SystemContainer()
        mbs = self.mbs = self.SC.AddSystem()
        nodes = []
        for _ in range(N_WHEELSETS):
            n = mbs.AddNode(Node1D(referenceCoordinates=[0.0], initialCoordinates=[0.0],
                                   initialVelocities=[omega_w0]))
            mbs.AddObject(ObjectRotationalMass1D(nodeNumber=n, inertia=vehicle.J_w_kgm2))
            nodes.append(n)
        for _ in range(N_ROLLERS):
            n = mbs.AddNode(Node1D(referenceCoordinates=[0.0], initialCoordinates=[0.0],
                                   initialVelocities=[omega_r0]))
            mbs.AddObject(ObjectRotationalMass1D(nodeNumber=n, inertia=rig.J_roller))
            nodes.append(n)
        self.T_motor = np.zeros(N_ROLLERS)
        self.C_s = np.zeros(N_WHEELSETS)
        self._out = np.zeros(NCOORD)
        self._T_c_uf = np.zeros(N_ROLLERS)
        self._C_uf = np.zeros(N_WHEELSETS)
        pt = rig.patch
        self._consts = (r_w, r_r, self.N_wheel, rig.mu_rig, pt.G_Pa, pt.ab_ref_m2, pt.Q_ref_N, pt.C11,
                        pt.k_A, pt.k_S, TANGENTIAL_LAWS[pt.tangential_law], pt.kalker_factor,
                        rig.v_min_m_s, rig.brake_omega_eps_rad_s)
        cvec = np.array(self._consts, dtype=float)        # the constants as one array (element_forces)
        forces, asarray = FastCall(element_forces), np.asarray
        consts, T_motor, C_s, out, T_c_uf, C_uf = (self._consts, self.T_motor, self.C_s, self._out,
                                                   self._T_c_uf, self._C_uf)

        calls = self._n_calls = [0]

        q_last, qt_last = self._q_last, self._qt_last = np.zeros(NCOORD), np.zeros(NCOORD)

        def force_uf(mbs_, t, itemNumber, q, q_t):
            calls[0] += 1
            forces(asarray(q), asarray(q_t), q_last, qt_last, cvec, T_motor, C_s, out, T_c_uf, C_uf)
            return out.tolist()

        self._force_uf = force_uf
        jac_uf: Any = 0                   # 0: Exudyn's numerical differentiation (25 calls of force_uf)
        self._n_jac = [0]
        J = np.zeros((NCOORD, NCOORD))
        self._element_args = (q_last, qt_last, cvec, T_motor, C_s, out, T_c_uf, C_uf)
        self._jacobian_args = (*consts, T_motor, C_s, J)
        if solver.jacobian_of(PLANT_REDUCED) == "element" and solver.integrator_of(PLANT_REDUCED) == "exudyn":
            njac = self._n_jac

            def jac_uf(mbs_, t, itemNumber, q, q_t, fODE2, fODE2_t):
                njac[0] += 1
                return rig_jacobian(np.asarray(q_t), fODE2_t, *consts, T_motor, C_s, J)

            self._jac_uf = jac_uf
        mbs.AddObject(ObjectGenericODE2(nodeNumbers=nodes,
                                        # (exudyn's stub omits MatrixContainer's matrix argument)
                                        massMatrix=exu.MatrixContainer(np.zeros((NCOORD, NCOORD))),  # type: ignore[call-arg]
                                        forceUserFunction=force_uf, jacobianUserFunction=jac_uf,
                                        visualization=VObjectGenericODE2(show=False)))
        mbs.Assemble()
        self._idx = np.array([mbs.GetNodeODE2Index(n) for n in nodes])    # the element's coordinates
        self._ga: Any = None                      # the numba integrator's state, once it has run,
        self._ga_for: Any = None                  # for these settings (integrator.state_of)
        self._ga_live = False                     # True while it runs
        self._beta = drive_lag_factor(rig.drive_bandwidth_hz, dt)
        self.theta_r = np.zeros(N_ROLLERS)
        self.omega_r = np.full(N_ROLLERS, omega_r0)
        self.omega_w = np.full(N_WHEELSETS, omega_w0)
        self.T_c = np.zeros(N_ROLLERS)
        self.C_applied = np.zeros(N_WHEELSETS)
        self.N_c = np.full(N_ROLLERS, self.N_wheel)
        # the load cells of this plant read the contact forces themselves (no support dynamics)
        self.T_lc, self.N_lc = self.T_c, self.N_c
        self._q = np.zeros(NCOORD)
        self._w = np.zeros(NCOORD)
        #: static wheel load (N), the reference of the wheel-unloading monitor
        self.static_wheel_load = self.N_wheel
        self._calls_measured = -1
        self._sample_fast = FastCall(_sample)

    def supervise(self, work: np.ndarray, lim: np.ndarray, consts: np.ndarray, dt: float) -> int:
        """One tick of the rig safety supervisor (cdso_twin.safety) on the current outputs."""
        return supervise_reduced(self.omega_w, self.omega_r, self.T_motor, self.T_lc, self.N_lc, consts,
                                 work, lim, dt, self.vehicle.r_w_m, self.rig.r_r_m)

    def measure(self) -> None:
        """Refresh the plant outputs from the current Exudyn state: that of the last evaluation of
        the forces, Newton's at the converged state of the step just finished (one numba call, no
        copy of Exudyn's vectors: 3 us a tick less), or, before any or with none since the last
        call, Exudyn's own."""
        n = self._n_calls[0]
        if n > 0 and n != self._calls_measured:
            self._calls_measured = n
            self._sample_fast(self._q_last, self._qt_last, self._T_c_uf, self._C_uf, self.theta_r, self.omega_r,
                              self.omega_w, self.T_c, self.C_applied)
            return
        self._calls_measured = n
        if self._ga_live:                        # the numba integrator's state (cdso_twin.integrator)
            self._q[self._idx], self._w[self._idx] = self._ga.q0, self._ga.v0
        else:
            sd = self.mbs.systemData
            cfg = self._exu.ConfigurationType.Current
            self._q[:] = sd.GetODE2Coordinates(cfg)
            self._w[:] = sd.GetODE2Coordinates_t(cfg)
        self.theta_r[:] = self._q[NW:]
        self.omega_r[:] = self._w[NW:]
        self.omega_w[:] = self._w[:NW]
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
        for i in range(N_ROLLERS):
            ww = qt[i // 2]
            V = ww * r_w
            e = self._creepage_for(T_c[i], V)
            qt[NW + i] = -(ww * r_w + e * V) / r_r
        sd.SetODE2Coordinates_t(qt.tolist(), w)
        sd.SetODE2Coordinates_t(qt.tolist(), self._exu.ConfigurationType.Current)
        self.omega_r[:] = qt[NW:]
        return self.T_motor.copy()

    def _creepage_for(self, T: float, V: float) -> float:
        """Creepage at which the wheel–roller contact carries T (N), by bisection."""
        c = self._consts
        ab = self.rig.patch.ab_at(self.N_wheel)
        lo, hi = (0.0, 0.2) if T >= 0 else (-0.2, 0.0)
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            F = longitudinal_creep_force(c[10], mid, c[2], c[3], c[4], ab, c[7], c[8], c[9], c[11])[0]
            if F < T:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def actuate(self, u: np.ndarray, C_s: np.ndarray) -> None:
        """Drive commands u (8,) N m and brake torques C_s (4,) N m for the next HIL period."""
        r = self.rig
        drive_step(u, self.T_motor, self._beta, self.omega_r, r.T_nom_Nm, r.omega_base_rad_s, r.omega_max_rad_s)
        self.C_s[:] = C_s

    def settle(self, duration: float) -> None:
        """Nothing to settle: the plant has no suspensions or translational coordinates (the
        contact starts in steady state, see :meth:`hold_speed`)."""

    def record(self, ch, r: int) -> None:
        """No signals beyond the HIL core's."""

    def run(self, tick, t_end: float) -> None:
        """Integrate to t_end (s), calling ``tick(t)`` at every HIL sample (False stops): by Exudyn's
        solver (:func:`cdso_twin.solver.run_sampled`, the default) or, with ``[solver] integrator =
        "numba"``, by :func:`cdso_twin.integrator.run` with the analytic Jacobian."""
        if self.solver.integrator_of(PLANT_REDUCED) == "numba":
            from . import integrator as ga
            st, run_steps = ga.state_of(self, 0, np.zeros(NCOORD), self._element_args, self._jacobian_args)
            ga.run(self, st, run_steps, tick, t_end)
        else:
            run_sampled(self.mbs, self.solver, PLANT_REDUCED, self.dt, t_end, tick)
