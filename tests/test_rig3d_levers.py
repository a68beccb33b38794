"""The 3D plant's speed levers (issue 11) give the answers of the model they replace: the
suspension, the links and gravity inside the rig element against Exudyn's connectors and loads,
the element's coloured numba Jacobian against plain central differences, and the Jacobian refresh
after a step that needed a second Newton iteration."""

import numpy as np
import pytest

from cdso_twin import SCENARIOS_DIR
from cdso_twin.hil import HILLoop
from cdso_twin.rig3d import (
    N_BODIES,
    NCOORD,
    NSPR,
    S_ALONG,
    S_L0,
    S_TYPE,
    SPRING_KINDS,
    Rig3DPlant,
    colour_columns,
    jacobian_pattern,
    rig3d_forces,
    suspension_forces,
)
from cdso_twin.scenario import load_scenario
from cdso_twin.solver import SolverSettings

NOMINAL = SCENARIOS_DIR / "nominal_braking.toml"
#: a state with every spring working: the vehicle off the roller crowns (links stretched, pitched),
#: braked for 0.3 s
OFF_CROWNS = ["test.max_time_s=0.3", "test.x_disp_m=0.01", "test.z_disp_m=0.05", "test.y_disp_m=0.0005"]


def _run(*sets):
    sc = load_scenario(NOMINAL, list(OFF_CROWNS) + list(sets))
    loop = HILLoop(sc, plant="3d")
    res = loop.run(progress=False)
    assert res.status == "failed" and "did not stop" in res.error       # stopped by max_time_s
    return loop.plant, res


@pytest.fixture(scope="module")
def connectors():
    return _run("solver.suspension=connectors", "solver.jacobian=exudyn", "solver.jacobian_refresh_steps=0")


@pytest.fixture(scope="module")
def element():
    """The element's suspension and Jacobian under Exudyn's solver (the levers of this file; the
    numba integrator, which uses them too, is tests/test_integrator.py's)."""
    return _run("solver.integrator=exudyn")


def test_the_default_is_the_element_with_its_jacobian():
    s = SolverSettings()
    assert s.suspension == "element"
    assert (s.integrator_of("3d"), s.jacobian_of("3d"), s.refresh_steps_of("3d")) == ("numba", "element", 8)
    assert (s.integrator_of("reduced"), s.jacobian_of("reduced"), s.refresh_steps_of("reduced")) == \
        ("exudyn", "exudyn", 0)
    # Exudyn's solver on the 3D plant keeps its refresh rule; the connectors or Exudyn's Jacobian
    # need Exudyn's solver, which an unset integrator then is
    assert SolverSettings(integrator="exudyn").refresh_steps_of("3d") == 4
    assert SolverSettings(suspension="connectors").integrator_of("3d") == "exudyn"
    assert SolverSettings(jacobian="exudyn").integrator_of("3d") == "exudyn"


def test_spring_table_lists_the_26_connectors(connectors, element):
    for pl, _ in (connectors, element):
        kinds = [line[0] for line in pl.spring_lines]
        assert set(kinds) <= set(SPRING_KINDS)
        # 8 axlebox springs, 8 flexicoils, 2 traction rods, 4 anti-yaw dampers, 2 + 2 link springs
        assert [kinds.count(k) for k in ("primary", "flexicoil", "traction_rod", "antiyaw", "link",
                                         "link_lateral")] == [8, 8, 2, 4, 2, 2]
    pl_c, pl_e = connectors[0], element[0]
    assert pl_c.spring_lines == pl_e.spring_lines
    assert len(pl_c.spring_items) == 26 and pl_e.spring_items == []
    # the element's model has no connectors and no loads: gravity is in the element
    types = {pl_e.mbs.GetObject(i)["objectType"] for i in range(pl_e.mbs.systemData.NumberOfObjects())}
    assert not any("Connector" in t for t in types)
    assert pl_e.mbs.systemData.NumberOfLoads() == 0 and pl_c.mbs.systemData.NumberOfLoads() == N_BODIES
    np.testing.assert_allclose(pl_e._grav.sum(), pl_e.mass_total * 9.81, rtol=1e-12)


def test_suspension_forces_equal_exudyns_connectors(connectors):
    """At a state of a run with Exudyn's connectors, the element's spring-damper kernel gives the
    connectors' forces (OutputVariableType.Force) and their reference lengths."""
    import exudyn as exu

    pl = connectors[0]
    pl.measure(exact=True)
    spr = np.array(pl._springs).reshape(-1, NSPR)
    F = np.zeros((len(spr), 3))
    suspension_forces(pl._q, pl._qt, pl._ref, spr, np.zeros(N_BODIES), np.zeros((N_BODIES, 9)), np.zeros(NCOORD), F)
    F_exu = np.array([pl.mbs.GetObjectOutput(it, exu.OutputVariableType.Force) for it in pl.spring_items])
    assert np.abs(F_exu).max() > 5e4                                   # the links hold the braked vehicle
    np.testing.assert_allclose(F, F_exu, rtol=0, atol=1e-9 * np.abs(F_exu).max())
    along = spr[:, S_TYPE] == S_ALONG
    L0 = np.array([pl.mbs.GetObject(it)["referenceLength"] for it, a in zip(pl.spring_items, along) if a])
    np.testing.assert_allclose(spr[along, S_L0], L0, rtol=1e-14)


def test_the_same_run_with_either_suspension(connectors, element):
    """Over the 0.3 s braked transient off the crowns the two models agree to the Newton tolerance."""
    a, b = connectors[1].signals, element[1].signals
    assert len(a["t"]) == len(b["t"])
    assert np.max(np.abs(a["x_disp"] - b["x_disp"])) < 1e-6                   # m (of 10 mm)
    assert np.max(np.abs(a["omega_w"] - b["omega_w"])) < 5e-3                # rad/s (of 49)
    assert np.max(np.abs(a["F_link"] - b["F_link"])) < 1e-3 * np.max(np.abs(a["F_link"]))
    assert np.max(np.abs(a["N_c"] - b["N_c"])) < 1e-4 * np.max(a["N_c"])
    np.testing.assert_allclose(element[0].link_forces(), connectors[0].link_forces(), rtol=2e-3, atol=50.0)


def test_coloured_jacobian_equals_central_differences(element):
    """The numba Jacobian (-(fq dF/dq + fv dF/dq_t), 12 + 30 colours) against column-by-column central
    differences of the element, for the stiffness part, the damping part and the solver's mix."""
    pl = element[0]
    pl.measure(exact=True)
    q, qt = pl._q.copy(), pl._qt.copy()
    args = (pl._ref, pl._P8, *pl._tables, pl._sup, pl.T_motor, pl.C_s, pl._veh)

    def F(qq, vv):
        return rig3d_forces(qq, vv, *args, np.zeros(NCOORD), np.zeros_like(pl.diag), np.zeros_like(pl.res),
                            np.zeros(4), pl._cache.copy(), pl._spr, pl._grav, np.zeros((N_BODIES, 9)),
                            np.zeros((len(pl._spr), 3)), np.zeros(NCOORD), np.zeros(NCOORD)).copy()

    K, D = np.zeros((NCOORD, NCOORD)), np.zeros((NCOORD, NCOORD))
    for k in range(NCOORD):
        e = np.zeros(NCOORD)
        e[k] = 1e-6 * max(1e-2, abs(q[k]))
        K[:, k] = -(F(q + e, qt) - F(q - e, qt)) / (2 * e[k])
        e[k] = 1e-6 * max(1e-2, abs(qt[k]))
        D[:, k] = -(F(q, qt + e) - F(q, qt - e)) / (2 * e[k])
    assert not np.any(K[~pl._pattern]) and not np.any(D[~pl._pattern])      # the pattern holds them all
    cache = pl._cache.copy()
    for fq, fv in ((1.0, 0.0), (0.0, 1.0), (1.0, 2000.0)):
        J = pl._rig_jac(None, 0.0, 0, q, qt, fq, fv)
        ref = fq * K + fv * D
        # per column, against the column's own scale (the columns span 1e5 ... 1e10 N/m); the
        # spin angles, on which the forces depend only through round-off of the contact search
        # (the wheels and rollers are bodies of revolution), against 1e-5 of the largest
        scale = np.maximum(np.abs(ref).max(axis=0), 1e-5 * np.abs(ref).max())
        assert np.max(np.abs(J - ref) / scale) < 1e-3, (fq, fv)          # measured 2e-5 ... 4e-4
    np.testing.assert_array_equal(pl._cache, cache)                  # the warm start is left as it was
    assert [len(ptr) - 1 for ptr, _ in pl._cols] == [12, 30]             # contacts, the rest


@pytest.mark.parametrize("part", [None, 0, 1])
def test_colouring_gives_disjoint_rows(element, part):
    pat = jacobian_pattern(element[0]._spr, part)
    ptr, idx = colour_columns(pat)
    assert sorted(idx) == list(range(NCOORD))
    for c in range(len(ptr) - 1):
        cols = idx[ptr[c]:ptr[c + 1]]
        assert np.all(pat[:, cols].sum(axis=1) <= 1)
    if part is None:
        np.testing.assert_array_equal(pat, jacobian_pattern(element[0]._spr, 0) | jacobian_pattern(element[0]._spr, 1))


@pytest.mark.parametrize("n", [1, 4])
def test_jacobian_refresh_makes_one_newton_iteration_a_step(element, n):
    """With the numba Jacobian refreshed after n steps that needed a second iteration, most steps
    converge in one: fewer element evaluations a step (residual, update, residual) than with
    Exudyn's contractivity rule alone (counts, not timings: deterministic)."""
    pl_old, res = _run("solver.jacobian_refresh_steps=0", "solver.integrator=exudyn")
    pl_new = element[0] if n == 4 else _run(f"solver.jacobian_refresh_steps={n}", "solver.integrator=exudyn")[0]
    steps = (0.3 + res.scenario.spec.test.settle_s) / pl_new.dt       # the settling and the test
    new = pl_new._n_calls[0] / steps
    old = pl_old._n_calls[0] / steps
    assert new < 0.75 * old, (new, old)                               # measured 5.4 against 7.9
    assert 0 < pl_new._n_jac[0] < 0.1 * steps, pl_new._n_jac[0] / steps
    assert pl_old._n_jac[0] < 10


def test_jacobian_exudyn_option_has_no_user_jacobian():
    sc = load_scenario(NOMINAL, ["solver.jacobian=exudyn"])
    pl = Rig3DPlant(sc.rig, sc.vehicle, sc.vehicle_3d, 1e-3, 0.0, sc.solver)
    assert pl.mbs.GetObject(pl.rig_item)["jacobianUserFunction"] == 0


def test_measure_samples_the_state_of_the_last_evaluation():
    """measure() takes the state from the rig element's last evaluation, Newton's at the converged
    state of the step: bit for bit Exudyn's coordinates and velocities after the step (Exudyn's
    solver; the numba integrator's: tests/test_integrator.py)."""
    sc = load_scenario(NOMINAL, ["test.max_time_s=0.1", "test.settle_s=0.05", "solver.integrator=exudyn"])
    loop = HILLoop(sc, plant="3d")
    pl = loop.plant
    worst = [0.0]
    measure = pl.measure

    def checked(exact=False):
        measure(exact)
        sd, cfg = pl.mbs.systemData, pl._exu.ConfigurationType.Current
        for mine, exu_ in ((pl._q, sd.GetODE2Coordinates(cfg)), (pl._qt, sd.GetODE2Coordinates_t(cfg))):
            worst[0] = max(worst[0], float(np.abs(mine - np.asarray(exu_)[pl._idx]).max()))

    pl.measure = checked
    loop.run(progress=False)
    assert worst[0] == 0.0
