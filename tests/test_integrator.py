"""The 3D plant's numba integrator (cdso_twin.integrator, issue 11) against rotation algebra
(scipy), against Exudyn's own solver of the same model, and on its Newton tolerance, step size and
error paths."""

import numpy as np
import pytest
from numba import njit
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
    Exudyn's sigma-modified one), both second order; measured 3.2e-6 rad/s and 0.04 N apart, the
    time-step error of this transient being 4.5e-4 ... 5.7e-4 rad/s."""
    a, b = transients[("numba", 1e-8)], transients[("exudyn", 1e-8)]
    assert np.max(np.abs(a.omega_w - b.omega_w)) < 2e-5
    assert np.max(np.abs(a.T_lc - b.T_lc)) < 1.0
    # Exudyn's state was left where the integrator ended (render, replay and settle read it)
    sd, cfg = a.mbs.systemData, a._exu.ConfigurationType.Current
    np.testing.assert_array_equal(np.asarray(sd.GetODE2Coordinates(cfg))[a._idx], a._ga.q0)
    np.testing.assert_array_equal(np.asarray(sd.GetODE2Coordinates_t(cfg))[a._idx], a._ga.v0)


def test_newton_tolerance_as_exudyns(transients):
    """The default tolerance against a 1e-8 solve: both integrators within the bounds of
    test_rig3d.py::test_newton_tolerance_of_the_3d_plant (1e-4 rad/s, 5 N), and the numba
    integrator's error within 2x Exudyn's (measured 9.9e-6 rad/s and 0.03 N; Exudyn's solver
    8.1e-6 rad/s and 0.03 N)."""
    err = {}
    for k in ("numba", "exudyn"):
        a, b = transients[(k, None)], transients[(k, 1e-8)]
        err[k] = np.max(np.abs(a.omega_w - b.omega_w)), np.max(np.abs(a.T_lc - b.T_lc))
        assert err[k][0] < 1e-4 and err[k][1] < 5.0, (k, err[k])
    assert err["numba"][0] < 2 * err["exudyn"][0] and err["numba"][1] < 2 * err["exudyn"][1] + 0.01, err
    cnt = transients[("numba", None)]._ga.cnt
    assert cnt[C_STEPS] == 1500 and 1500 * 2 <= cnt[C_RESIDUALS] < 1500 * 2.5 and 0 < cnt[C_JACOBIANS] < 60


def test_one_against_ten_steps_a_period():
    """The time-step error of the transient, 1 against 10 steps per HIL period, is no worse with
    the numba integrator than with Exudyn's solver (measured 4.5e-4 rad/s and 0.04 N against
    5.7e-4 rad/s and 4.5 N), and it converges: 10 against 40 steps is an order of magnitude closer.
    (Exudyn's solver converges less well with sub-steps: at 10 steps it is 1.2e-4 rad/s and 4.4 N
    off the numba integrator's 40, against the numba integrator's own 3.8e-5 rad/s and 0.009 N. A
    likely cause: its rotation vectors run up to |nu| = 2 pi, where the tangent operator of the
    rotation vector is singular; the numba integrator keeps |nu| <= pi.)"""
    d = lambda a, b: (np.max(np.abs(a.omega_w - b.omega_w)), np.max(np.abs(a.T_lc - b.T_lc)))
    n1, n10, n40 = (_transient("numba", steps=k) for k in (1, 10, 40))
    e1, e10 = _transient("exudyn"), _transient("exudyn", steps=10)
    numba, exudyn, fine = d(n1, n10), d(e1, e10), d(n10, n40)
    assert numba[0] <= 1.2 * exudyn[0] and numba[0] < 1e-3, (numba, exudyn)
    assert numba[1] <= max(1.2 * exudyn[1], 1.0), (numba, exudyn)
    assert fine[0] < 0.2 * numba[0], (fine, numba)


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
    """A step whose state becomes NaN ends the run as failed, saying when and why (a step whose
    Newton does not converge in 25 iterations says so instead; no test case reaches that)."""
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
    assert res.error.endswith("(the state became NaN or infinite)"), res.error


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


@njit
def _field(st, i):
    """The integrator's S, par or r (the arrays themselves, not copies)."""
    return st.S if i == 0 else (st.par.reshape(1, -1) if i == 1 else st.r.reshape(1, -1))


@njit
def _state(st):
    return st.q, st.v, st.a, st.dlt


def test_iteration_matrix_is_the_residuals_derivative():
    """S (the iteration matrix, with the rotation columns along the increments and the gyroscopic
    term) against central differences of beta h^2 r along each Newton update direction (q or the
    rotation increment by -e, v by -gamma' e, a by -beta' e), on a spinning, braked state."""
    from cdso_twin.integrator import P_AF, P_AM, P_BETA, P_GAMMA, P_H, _positions, _predict, iteration_matrix, residual
    pl = _plant()
    pl.hold_speed(np.full(4, -19000.0))
    pl.run(lambda t: True, 0.08)                  # the wheelsets turned 2.8 rad: T(nu) far from I
    st = pl._ga
    _predict(st)
    cache = pl._cache.copy()
    assert iteration_matrix(st)
    S, par = _field(st, 0).copy(), _field(st, 1)[0]
    h, beta, gamma, am, af = par[P_H], par[P_BETA], par[P_GAMMA], par[P_AM], par[P_AF]
    bp, gp, sc = (1 - am) / (h * h * beta * (1 - af)), gamma / (h * beta), beta * h * h
    q, v, a, dlt = _state(st)
    base = [x.copy() for x in (q, v, a, dlt)]

    def r_of(k, e):
        for x, y in zip((q, v, a, dlt), base):
            x[...] = y
        if k < 42 and k % 6 >= 3:
            dlt[k // 6, k % 6 - 3] -= e
        else:
            q[k] -= e
        v[k] -= gp * e
        a[k] -= bp * e
        _positions(st)
        pl._cache[:, :] = cache                   # every evaluation from the same warm start
        residual(st)
        return sc * _field(st, 2)[0].copy()

    worst = 0.0
    for k in range(NCOORD):
        e = 1e-7 * max(1e-2, abs(base[0][k]))
        col = -(r_of(k, e) - r_of(k, -e)) / (2 * e)
        scale = max(np.abs(col).max(), 1e-6 * np.abs(S).max())
        worst = max(worst, np.abs(col - S[:, k]).max() / scale)
    for x, y in zip((q, v, a, dlt), base):
        x[...] = y
    assert worst < 2e-3, worst                     # measured 2.3e-5


def test_a_connector_is_refused():
    import exudyn as exu

    pl = _plant()
    mbs = pl.mbs
    m0 = mbs.AddMarker(exu.utilities.MarkerNodeCoordinate(nodeNumber=0, coordinate=0))
    m1 = mbs.AddMarker(exu.utilities.MarkerNodeCoordinate(nodeNumber=1, coordinate=0))
    mbs.AddObject(exu.utilities.CoordinateSpringDamper(markerNumbers=[m0, m1], stiffness=1.0))
    with pytest.raises(ValueError, match=r"CoordinateSpringDamper\): the numba integrator does not model it"):
        plant_masses(mbs, pl._idx)


@pytest.mark.parametrize("sets, tol", [({"solver": "TrapezoidalIndex2"}, 2e-3), ({"modified_newton": False}, 1e-6)])
def test_newmark_and_full_newton(sets, tol):
    """Exudyn's other method (TrapezoidalIndex2: Newmark's trapezoidal rule) and full Newton under
    the numba integrator, each solved to 1e-8: the transient within the time-step error resp. the
    same solution as the default's."""
    def run(**kw):
        pl = Rig3DPlant(SC.rig, SC.vehicle, SC.vehicle_3d, 2e-4, 80 / 3.6,
                        SolverSettings(integrator="numba", newton_relative_tolerance=1e-8, **kw))
        pl.hold_speed(np.full(4, -19000.0))
        pl.run(lambda t: True, 0.1)
        pl.measure(exact=True)
        return pl
    a, b = run(), run(**sets)
    assert np.max(np.abs(a.omega_w - b.omega_w)) < tol
    if "modified_newton" in sets:
        assert b._ga.cnt[C_JACOBIANS] >= b._ga.cnt[C_STEPS]          # a Jacobian at every iteration


def test_new_settings_rebuild_the_integrator():
    pl = _plant()
    pl.run(lambda t: True, 0.01)
    st = pl._ga
    pl.run(lambda t: True, 0.01)
    assert pl._ga is st                              # the same settings: the same state
    pl.solver = SolverSettings(newton_relative_tolerance=1e-8)
    pl.run(lambda t: True, 0.01)
    assert pl._ga is not st and pl._ga.cnt[C_STEPS] == 50
