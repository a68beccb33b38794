"""The 3D plant's numba integrator (cdso_twin.integrator, issue 11) against rotation algebra
(scipy), against Exudyn's own solver of the same model, and on its Newton tolerance, step size and
error paths."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cdso_twin import SCENARIOS_DIR
from cdso_twin.hil import HILLoop
from cdso_twin.integrator import (
    C_JACOBIANS,
    C_RESIDUALS,
    C_STEPS,
    compose_rotation_vectors,
    generalized_alpha_parameters,
    plant_masses,
    tangent_operator,
)
from cdso_twin.params import ParameterError
from cdso_twin.rig3d import NCOORD, NTH, NX, NZ, Rig3DPlant
from cdso_twin.scenario import load_scenario
from cdso_twin.solver import SolverSettings

NOMINAL = SCENARIOS_DIR / "nominal_braking.toml"
SC = load_scenario(NOMINAL)


def test_composition_is_the_product_of_the_rotations():
    rng = np.random.default_rng(3)
    out = np.zeros(3)
    for _ in range(200):
        a = rng.normal(size=3) * rng.uniform(0, 3)
        d = rng.normal(size=3) * rng.choice([1e-9, 1e-3, 0.5])
        compose_rotation_vectors(a, d, out)
        R = Rotation.from_rotvec(a) * Rotation.from_rotvec(d)          # d in the frame of R(a)
        assert np.linalg.norm(out) <= np.pi + 1e-12
        np.testing.assert_allclose(Rotation.from_rotvec(out).as_matrix(), R.as_matrix(), atol=1e-12)


def test_tangent_operator_gives_the_body_frame_angular_velocity():
    """w = T(nu) nu' (body frame), against R^T R' from central differences of R(nu + t nu')."""
    rng = np.random.default_rng(5)
    T = np.zeros((3, 3))
    for _ in range(50):
        nu = rng.normal(size=3) * rng.choice([1e-7, 0.3, 2.5])
        nud = rng.normal(size=3)
        tangent_operator(nu, T)
        e = 1e-6
        Rd = (Rotation.from_rotvec(nu + e * nud).as_matrix() - Rotation.from_rotvec(nu - e * nud).as_matrix()) / (2 * e)
        W = Rotation.from_rotvec(nu).as_matrix().T @ Rd
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        np.testing.assert_allclose(T @ nud, w, atol=1e-8)


def test_generalized_alpha_parameters_are_exudyns():
    # Exudyn 1.13.6 at spectral radius 0.8 (its verbose output): alphaM = 0.333.., alphaF = 0.444..
    am, af, beta, gamma = generalized_alpha_parameters(0.8)
    assert (am, af) == pytest.approx((0.6 / 1.8, 0.8 / 1.8), rel=1e-15)
    assert gamma == pytest.approx(0.5 + af - am) and beta == pytest.approx(0.25 * (gamma + 0.5) ** 2)
    assert generalized_alpha_parameters(1.0) == pytest.approx((0.5, 0.5, 0.25, 0.5))      # trapezoidal


def _plant(**solver):
    return Rig3DPlant(SC.rig, SC.vehicle, SC.vehicle_3d, 2e-4, 80 / 3.6, SolverSettings(**solver))


def test_masses_are_read_from_the_exudyn_items():
    pl = _plant()
    m = plant_masses(pl.mbs, pl._idx)
    p, v3 = SC.vehicle, SC.vehicle_3d
    Iab = 2 * v3.m_axlebox_kg * v3.half_axlebox_spacing_m ** 2
    np.testing.assert_allclose(m[0:6], [pl.m_ws] * 3 + [v3.I_ws_xz_kgm2 + Iab, p.J_w_kgm2, v3.I_ws_xz_kgm2 + Iab])
    np.testing.assert_allclose(m[36:39], pl.m_carbody)
    np.testing.assert_allclose(m[NX:NZ + 8], SC.rig.m_r_kg)
    assert np.all(m[NTH:NX] > 0.0)
    assert m.sum() > 0 and len(m) == NCOORD
    # with Exudyn's connectors and loads the model is not the element's alone
    with pytest.raises(ValueError, match="loads"):
        plant_masses(_plant(suspension="connectors", jacobian="exudyn").mbs, pl._idx)


@pytest.mark.parametrize("sets, reason", [
    (["solver.integrator=numba", "solver.suspension=connectors"], 'needs suspension = "element"'),
    (["solver.integrator=numba", "solver.jacobian=exudyn"], 'needs jacobian = "element"'),
])
def test_numba_with_what_it_cannot_integrate_is_refused(sets, reason):
    with pytest.raises(ParameterError) as ei:
        load_scenario(NOMINAL, sets)
    assert "solver.integrator" in str(ei.value) and reason in str(ei.value)


def _transient(integrator, rel=None, steps=1, dt=2e-4):
    """The transient of test_rig3d.py::test_newton_tolerance_of_the_3d_plant: brake held at
    19 kN m, a motor-torque step, 0.3 s."""
    pl = Rig3DPlant(SC.rig, SC.vehicle, SC.vehicle_3d, dt, 80 / 3.6,
                    SolverSettings(integrator=integrator, newton_relative_tolerance=rel, steps_per_tick=steps))
    pl.hold_speed(np.full(4, -19000.0))

    def tick(t):
        if 0.05 < t < 0.1:
            pl.T_motor[:] = -12000.0
        return True

    pl.run(tick, 0.3)
    pl.measure(exact=True)
    return pl


@pytest.fixture(scope="module")
def transients():
    return {k: _transient(*k) for k in (("numba", None), ("exudyn", None), ("numba", 1e-8), ("exudyn", 1e-8))}


def test_the_same_transient_as_exudyns_solver(transients):
    """The two integrators of the same model: the Lie-group updates differ (Brüls-Cardona against
    Exudyn's sigma-modified one), both second order; measured 2.6e-6 rad/s and 0.07 N apart, the
    time-step error of this transient being 6e-4 rad/s and ~500 N."""
    a, b = transients[("numba", 1e-8)], transients[("exudyn", 1e-8)]
    assert np.max(np.abs(a.omega_w - b.omega_w)) < 2e-5
    assert np.max(np.abs(a.T_lc - b.T_lc)) < 1.0
    # Exudyn's state was left where the integrator ended (render, replay and settle read it)
    sd, cfg = a.mbs.systemData, a._exu.ConfigurationType.Current
    np.testing.assert_array_equal(np.asarray(sd.GetODE2Coordinates(cfg))[a._idx], a._ga.q0)
    np.testing.assert_array_equal(np.asarray(sd.GetODE2Coordinates_t(cfg))[a._idx], a._ga.v0)


def test_newton_tolerance_as_exudyns(transients):
    """The default tolerance against a 1e-8 solve, as test_rig3d.py's for Exudyn's solver: no worse
    (measured 2.5e-6 rad/s and 0.06 N)."""
    for k in ("numba", "exudyn"):
        a, b = transients[(k, None)], transients[(k, 1e-8)]
        assert np.max(np.abs(a.omega_w - b.omega_w)) < 1e-4, k
        assert np.max(np.abs(a.T_lc - b.T_lc)) < 5.0, k
    cnt = transients[("numba", None)]._ga.cnt
    assert cnt[C_STEPS] == 1500 and 1500 * 2 <= cnt[C_RESIDUALS] < 1500 * 2.5 and 0 < cnt[C_JACOBIANS] < 60


def test_one_against_ten_steps_a_period():
    """The time-step error of the transient with the numba integrator, 1 against 10 steps per HIL
    period, is Exudyn's (test_rig3d.py): within 1e-3 rad/s and 1 kN."""
    a, b = _transient("numba"), _transient("numba", steps=10)
    assert np.max(np.abs(a.omega_w - b.omega_w)) < 1e-3
    assert np.max(np.abs(a.T_lc - b.T_lc)) < 1000.0


def test_states_and_outputs_come_from_the_integrator():
    """During a run the plant samples, and the state recorder records, the integrator's state (not
    Exudyn's, which it updates at the end): the replayed state gives the recorded signals back."""
    from cdso_twin.states import set_state
    sc = load_scenario(NOMINAL, ["test.max_time_s=0.2", "test.settle_s=0.05", "output.state_rate_hz=1000"])
    loop = HILLoop(sc, plant="3d")
    res = loop.run(progress=False)
    st, sig = res.states, res.signals
    assert st is not None and len(st.t) > 150, res.error
    assert np.ptp(st.q[:, loop.plant._idx[NTH]]) > 1.0            # the roller angle moved
    pl = loop.plant
    row = len(st.t) // 2
    t = set_state(pl, st, row)
    k = int(np.argmin(np.abs(sig["t"] - t)))
    assert sig["t"][k] == pytest.approx(t, abs=1e-9)
    np.testing.assert_allclose(pl.N_c, sig["N_c"][k], rtol=1e-9)
    np.testing.assert_allclose(pl.omega_w, sig["omega_w"][k], rtol=1e-12)


def test_a_diverged_step_is_a_clear_failure():
    """A step whose Newton does not converge ends the run as failed, saying when."""
    sc = load_scenario(NOMINAL, ["test.max_time_s=0.3", "test.settle_s=0.0"])
    loop = HILLoop(sc, plant="3d")
    pl = loop.plant
    run = pl._run_numba

    def poisoned(tick, t_end):
        def tick2(t):
            go = tick(t)
            if t > 0.1:
                pl.T_motor[:] = np.nan                # a NaN torque reaches the element
            return go
        return run(tick2, t_end)

    pl._run_numba = poisoned
    res = loop.run(progress=False)
    assert res.status == "failed"
    assert res.error.startswith("simulation diverged: numba integrator failed at t = 0.10"), res.error


# ---- the reduced plant (an option there: Exudyn's solver stays its default) ----------------------------
def test_the_reduced_plant_keeps_exudyns_solver_unless_asked():
    s = SolverSettings()
    assert s.integrator_of("reduced") == "exudyn" and s.jacobian_of("reduced") == "exudyn"
    s = SolverSettings(integrator="numba")
    assert s.integrator_of("reduced") == "numba" and s.jacobian_of("reduced") == "element"
    assert s.refresh_steps_of("reduced") == 4


@pytest.fixture(scope="module")
def reduced_runs():
    out = {}
    for integ in ("exudyn", "numba"):
        loop = HILLoop(load_scenario(NOMINAL, [f"solver.integrator={integ}"]), plant="reduced")
        out[integ] = (loop, loop.run(progress=False))
    return out


def test_the_reduced_nominal_test_under_either_integrator(reduced_runs):
    """The reduced plant's nominal test: the numba integrator (with the analytic Jacobian) against
    Exudyn's solver (the reference of the paper's figures, 301.28 m): measured 301.32 m, max
    e_omega 0.0746 against 0.0739 rad/s, max e_c 1714 against 1693 N m."""
    (_, a), (loop, b) = reduced_runs["exudyn"], reduced_runs["numba"]
    assert a.status == b.status == "completed"
    assert b.summary["stopping_distance_m"] == pytest.approx(a.summary["stopping_distance_m"], rel=2e-3)
    for k, rel in (("max_abs_e_omega_after_transient", 0.05), ("max_abs_e_c_after_transient", 0.10)):
        assert b.summary[k] == pytest.approx(a.summary[k], rel=rel), k
    # the first 0.1 s, before the WSP's first decisions part the two runs (a switch a tick apart at
    # 0.1-0.15 s, 4e-5 rad/s): the same speeds within 3.3e-8 rad/s (measured)
    k = int(np.searchsorted(a.signals["t"], 0.1))
    np.testing.assert_allclose(b.signals["omega_w"][:k], a.signals["omega_w"][:k], rtol=0, atol=1e-6)
    np.testing.assert_allclose(b.signals["omega_r"][:k], a.signals["omega_r"][:k], rtol=0, atol=1e-6)
    cnt = loop.plant._ga.cnt
    assert cnt[C_STEPS] > 130000 and cnt[C_RESIDUALS] < 4 * cnt[C_STEPS]
