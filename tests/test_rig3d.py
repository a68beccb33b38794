"""The 3D plant: static loads, free rolling, torque balance, solver step, the nominal test in 3D."""

import math

import numpy as np
import pytest

from cdso_twin import SCENARIOS_DIR
from cdso_twin.estimator import RigSensors, TorqueEstimator
from cdso_twin.hil import HILLoop
from cdso_twin.rig3d import NB, NC, NW, NX, S_L0, Rig3DPlant
from cdso_twin.scenario import load_scenario
from cdso_twin.solver import SolverSettings
from cdso_twin.vehicle import G_ACC

NOMINAL = SCENARIOS_DIR / "nominal_braking.toml"
SC = load_scenario(NOMINAL)


def _plant(v0, dt=2e-4, **kw):
    return Rig3DPlant(SC.rig, SC.vehicle, SC.vehicle_3d, dt, v0, SolverSettings(), **kw)


def test_static_loads_and_suspension_deflections():
    # suspensions preloaded with 90 % of their static load: gravity deflects them by the rest.
    # The axial links hold x and y only here (dof 2): with dof 5 their z springs, installed at
    # the preloaded position, would carry the rest of the weight.
    sc = load_scenario(NOMINAL, ["rig.links.dof=2"])
    pl = Rig3DPlant(sc.rig, sc.vehicle, sc.vehicle_3d, 1e-3, 0.0, SolverSettings(), preload=0.9)
    z0 = pl._q.copy()
    pl.settle(5.0)
    W = SC.vehicle.mass_kg * G_ACC                 # the 2D set's mass: the same locomotive
    assert pl.N_c.sum() == pytest.approx(W, rel=5e-3)
    # symmetric mass distribution: left = right, front = rear (each wheel W / 8)
    np.testing.assert_allclose(pl.N_c, W / 8, rtol=5e-3)
    np.testing.assert_allclose(pl.N_lc, W / 8, rtol=5e-3)                 # the load cells agree
    # deflections = (unpreloaded part of the load) / stiffness
    p = SC.vehicle
    F_pri = (p.m_carbody_kg * G_ACC / 2 + pl.m_bogie * G_ACC) / 4
    F_sec = p.m_carbody_kg * G_ACC / 8
    dz = pl._q - z0
    dz_ws = dz[NW + 2:NW + 24:6].mean()
    dz_bogie = dz[[NB + 2, NB + 8]].mean()
    dz_car = dz[NC + 2]
    assert dz_bogie - dz_ws == pytest.approx(-0.1 * F_pri / p.k_pz_N_m, rel=1e-2)
    assert dz_car - dz_bogie == pytest.approx(-0.1 * F_sec / (p.k_sz_N_m / 4), rel=1e-2)
    assert abs(dz_ws) < 2e-6                       # the wheels already carried the full load


def test_preloaded_reference_is_the_static_equilibrium():
    # links holding x and y only, so that they cannot hide a vertical imbalance
    sc = load_scenario(NOMINAL, ["rig.links.dof=2"])
    pl = Rig3DPlant(sc.rig, sc.vehicle, sc.vehicle_3d, 1e-3, 0.0, SolverSettings())
    z0 = pl._q.copy()
    pl.settle(0.5)
    assert np.max(np.abs(pl._q[NW:NC + 3] - z0[NW:NC + 3])) < 2e-6        # nothing moves (m)
    np.testing.assert_allclose(pl.N_c, pl.W_wheel, rtol=1e-3)


def test_free_rolling_at_80kmh():
    v0 = 80 / 3.6
    pl = _plant(v0, dt=5e-4, y_disp=0.002)          # Table 2's lateral offset as a disturbance
    y_max, speeds = 0.0, []

    def tick(t):
        nonlocal y_max
        pl.measure()
        y_max = max(y_max, float(np.max(np.abs(pl._q[NW + 1:NW + 24:6]))))
        speeds.append(pl.omega_w.copy())
        return True

    pl.run(tick, 10.0)
    pl.measure()
    d = pl.diag
    for i in range(8):
        r_w, rho = d[i, 11], d[i, 27]                       # rolling radii at the contact
        v_wheel = pl.omega_w[i // 2] * r_w
        v_roller = -pl.omega_r[i] * rho
        assert v_wheel == pytest.approx(v_roller, rel=1e-3)
        assert v_roller == pytest.approx(v0, rel=2e-3)      # nothing drives or brakes
    assert y_max < 0.5e-3                                   # stays centred about its offset
    assert np.all(np.abs(pl._q[NW + 1:NW + 24:6]) < 0.5e-3)
    assert pl.N_c.min() > 0.9 * pl.W_wheel


def test_roller_torque_step_torque_balance():
    """Brake torque C on every wheelset and motor torque T_m on every roller: the wheelset
    decelerates as the power balance says, the load cells read the contact force the wheel needs
    and the estimator's C_hat_s settles to C."""
    v0, dt = 10.0, 2e-4
    pl = _plant(v0, dt=dt)
    C, T_m = -4000.0, -1000.0
    pl.C_s[:] = C
    pl.T_motor[:] = T_m
    est = TorqueEstimator(SC.estimator, SC.rig.r_r_m, SC.vehicle.r_w_m, SC.vehicle.J_w_kgm2, dt)
    sens = RigSensors(SC.rig.sensors, 1)
    sens.sample(pl.theta_r, pl.T_lc, pl.N_lc)
    est.reset(sens.theta, pl.omega_r)
    hist = []

    def tick(t):
        pl.measure()
        sens.sample(pl.theta_r, pl.T_lc, pl.N_lc)
        est.update(sens.theta, sens.T_mis, sens.N_mis)
        hist.append((t, pl.omega_w.copy(), pl.T_lc.copy(), est.C_hat_s.copy()))
        return True

    pl.run(tick, 0.6)
    t = np.array([h[0] for h in hist])
    w = np.array([h[1] for h in hist])
    late = t > 0.3
    alpha = np.polyfit(t[late], w[late, 0], 1)[0]
    r_w, rho = pl.diag[0, 11], pl.diag[0, 27]
    k = r_w / rho
    J_w, J_R = SC.vehicle.J_w_kgm2, SC.rig.J_roller
    alpha_pred = (C - 2 * k * T_m) / (J_w + 2 * J_R * k * k)
    assert alpha == pytest.approx(alpha_pred, rel=1e-2)
    T_t = (J_w * alpha_pred - C) / (2 * r_w)                 # tangential force per wheel (braking +)
    # The braking force pushes the vehicle back on its suspensions and links by Delta x: the
    # line between the wheel and roller centres (and the normal force N) tilts by phi, and the
    # load cell reads T_t cos(phi) - N sin(phi), not T_t.
    dx = np.array([pl._q[NW + 6 * (i // 2)] - pl._q[NX + i] for i in range(8)])
    phi = dx / (r_w + rho)
    assert np.all(dx < -1e-3)                                # a few mm backwards
    T_lc_pred = T_t * np.cos(phi) - pl.N_c * np.sin(phi)
    T_lc = np.array([h[2] for h in hist])[late].mean(axis=0)
    np.testing.assert_allclose(T_lc, T_lc_pred, rtol=3e-3)
    # the estimator (Eq. 10, which takes T_mis for the tangential force) then reads C plus the
    # lever of that normal-force component: C_hat = J_w alpha - r_w (T_mis_L + T_mis_R)
    C_hat = np.array([h[3] for h in hist])[late].mean(axis=0)
    C_hat_pred = J_w * alpha_pred - SC.vehicle.r_w_m * T_lc.reshape(4, 2).sum(axis=1)
    np.testing.assert_allclose(C_hat, C_hat_pred, rtol=1e-2)
    assert np.all(np.abs(C_hat - C) < 0.06 * abs(C))


def test_solver_step_against_ten_times_smaller():
    """The solver settings (one generalized-alpha step per HIL period, the 3D plant's Newton
    settings) against ten steps per period, over the first 0.3 s of the nominal test."""
    out = {}
    for n in (1, 10):
        sc = load_scenario(NOMINAL, ["test.max_time_s=0.3", f"solver.steps_per_tick={n}",
                                     "test.settle_s=0.2"])
        res = HILLoop(sc, plant="3d").run(progress=False)
        out[n] = res.signals
    a, b = out[1], out[10]
    assert len(a["t"]) == len(b["t"])
    # measured: 0.018 rad/s (4e-4 of the speed; the rear wheels, unloaded by the brake reaction,
    # run near the rig's adhesion limit where the creep is sensitive), 6e-5 m/s, T_mis 2.8 %
    assert np.max(np.abs(a["omega_w"] - b["omega_w"])) < 0.05                        # rad/s
    assert np.max(np.abs(a["v_vehicle"] - b["v_vehicle"])) < 2e-4                    # m/s
    assert np.max(np.abs(a["T_mis"] - b["T_mis"])) < 0.04 * np.max(np.abs(b["T_mis"]))
    assert np.max(np.abs(a["N_c"] - b["N_c"])) < 2e-3 * np.max(b["N_c"])


def test_newton_tolerance_of_the_3d_plant():
    """The 3D plant's default Newton settings (relative 1e-4, contractivity 0.1) against a tight
    solve (1e-8), brake held at 19 kN m and a motor-torque step, 0.3 s: far below the time-step
    error (1 against 10 steps per period in the same transient: 4.5e-4 rad/s and 0.04 N under the
    numba integrator, the default, 5.7e-4 rad/s and 4.5 N under Exudyn's solver)."""
    out = []
    for rel in (None, 1e-8):
        pl = _plant(80 / 3.6)
        pl.solver = SolverSettings(newton_relative_tolerance=rel)
        pl.hold_speed(np.full(4, -19000.0))

        def tick(t, pl=pl):
            if 0.05 < t < 0.1:
                pl.T_motor[:] = -12000.0
            return True

        pl.run(tick, 0.3)
        pl.measure(exact=True)
        out.append((pl.omega_w.copy(), pl.T_lc.copy()))
    assert np.max(np.abs(out[0][0] - out[1][0])) < 1e-4            # rad/s
    assert np.max(np.abs(out[0][1] - out[1][1])) < 5.0             # N


def test_axle_yaw_signal():
    from scipy.spatial.transform import Rotation

    from cdso_twin.rig3d import _yaw
    q = np.zeros(24)
    for w, (yaw, spin) in enumerate(((1e-3, 0.0), (1e-3, 3.0), (-2e-3, 5.5), (0.0, 1.0))):
        q[6 * w + 3:6 * w + 6] = Rotation.from_euler("ZXY", [yaw, 1e-4, spin]).as_rotvec()
    np.testing.assert_allclose([_yaw(q, np.zeros(24), 6 * w) for w in range(4)], [1e-3, 1e-3, -2e-3, 0.0],
                               atol=1e-9)


@pytest.fixture(scope="module")
def nominal_3d():
    return HILLoop(load_scenario(NOMINAL), plant="3d").run(progress=False)


@pytest.fixture(scope="module")
def nominal_reduced():
    return HILLoop(load_scenario(NOMINAL), plant="reduced").run(progress=False)


def test_nominal_braking_in_3d(nominal_3d):
    res = nominal_3d
    assert res.status == "completed", res.error
    s, m = res.signals, res.summary
    v0 = 80 / 3.6
    assert 168.0 < m["stopping_distance_m"] < 1.25 * v0 ** 2 / (2 * 0.08 * G_ACC)
    t = s["t"]
    # mu_mis starts near the rig's real adhesion and is pulled to mu_sim within about a second
    assert s["mu_mis"][0, 0] > 0.2
    k1 = np.searchsorted(t, 1.0)
    assert np.max(np.abs(s["mu_mis"][k1:k1 + 500] - s["mu_sim"][k1:k1 + 500])) < 0.05
    # recovery towards mu_rec at low speed
    low = s["v_vehicle"] < 3.0
    assert np.max(s["mu_sim"][low]) > 0.13
    # small errors after the transient, bounded lateral motion, no wheel lifts off
    assert m["max_abs_e_omega_after_transient"] < 0.5
    assert m["max_abs_e_c_after_transient"] < 6000.0
    assert m["max_abs_y_disp_after_transient"] < 1e-3
    assert m["min_wheel_load_N"] > 0.5 * 72000 * G_ACC / 8
    for key in ("x_disp", "y_disp", "N_c", "F_link", "y_contact", "T_lc"):
        assert key in s and np.all(np.isfinite(s[key]))
    # the rig reproduced the virtual vehicle and the safety supervisor saw nothing (issue 8)
    assert res.validity == "valid", res.validity_reasons
    assert len(res.events) == 0 and res.not_monitored == []
    assert 0.05 < m["peak_wheel_unloading"] < 0.4 and m["peak_axial_link_force"] > 0.1
    # regression values of the README's headline (measured 297.7 m, 0.0929 rad/s, 1969 N m with issue
    # 11's solver levers, which changed the Newton path within its tolerance; 297.1 m, 0.0942 rad/s,
    # 1871 N m since the 60E1 flank was corrected, issue 12; 297.3 m, 0.0926, 1985 with the WSP device boundary, issue
    # 10; 297.1 m, 0.0941, 1943 before): the spread that round-off alone gives (issue 11:
    # 297.1-297.9 m), 5 % / 10 % on the error maxima
    assert 296.9 < m["stopping_distance_m"] < 298.0
    assert m["max_abs_e_omega_after_transient"] == pytest.approx(0.0942, rel=0.05)
    assert m["max_abs_e_c_after_transient"] == pytest.approx(1871.0, rel=0.10)


def test_3d_nominal_under_exudyns_solver(nominal_3d):
    """The nominal test under Exudyn's solver and under the numba integrator (the default, issue 11)
    of the same model: within the spread that round-off alone gives (297.1-297.9 m, 5 % / 10 % on
    the error maxima). Measured: 297.68 m, 0.0929 rad/s, 1969 N m under Exudyn's solver; 297.40 m,
    0.0924 rad/s, 1907 N m under the numba integrator."""
    ex = HILLoop(load_scenario(NOMINAL, ["solver.integrator=exudyn"]), plant="3d").run(progress=False)
    a, b = nominal_3d.summary, ex.summary
    assert ex.status == "completed" and ex.validity == "valid", ex.error
    for m in (a, b):
        assert 297.0 < m["stopping_distance_m"] < 298.0
    assert a["max_abs_e_omega_after_transient"] == pytest.approx(b["max_abs_e_omega_after_transient"], rel=0.05)
    assert a["max_abs_e_c_after_transient"] == pytest.approx(b["max_abs_e_c_after_transient"], rel=0.10)


def test_3d_and_reduced_agree_on_stopping_distance(nominal_3d, nominal_reduced):
    a = nominal_3d.summary["stopping_distance_m"]
    b = nominal_reduced.summary["stopping_distance_m"]
    assert a == pytest.approx(b, rel=0.05)
    assert math.isfinite(a)


def test_3d_runs_are_reproducible():
    def run(seed):
        sc = load_scenario(NOMINAL, ["test.max_time_s=0.15", "test.settle_s=0.05", f"seed={seed}"])
        return HILLoop(sc, plant="3d").run(progress=False).signals
    a, b, c = run(3), run(3), run(4)
    for key in ("C_hat_s", "T_mis", "omega_w", "y_disp", "N_c"):
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(a["T_mis"], c["T_mis"])          # the load-cell noise follows the seed


def _flange_run(*overrides):
    sc = load_scenario(NOMINAL, ["test.max_time_s=0.3", *overrides])
    loop = HILLoop(sc, plant="3d")
    return loop, loop.run(progress=False)


@pytest.mark.parametrize("y_disp", [0.0095, -0.01])
def test_lateral_offset_beyond_the_free_play_does_not_diverge(y_disp):
    # placed at y_disp, the flanges would start 1.6-3 mm deep in the rollers (MN forces): the
    # wheelsets and bogies start at the edge of the free play (6.1 mm), the carbody at y_disp
    loop, res = _flange_run(f"test.y_disp_m={y_disp}")
    assert "diverged" not in res.error, res.error
    assert res.status == "failed" and "did not stop" in res.error      # only too short to stop
    y = res.signals["y_disp"]
    assert np.all(np.abs(y) < 6.5e-3) and np.all(y * y_disp > 0)
    assert loop.plant.y_ws0 == pytest.approx(math.copysign(6.1e-3, y_disp), abs=0.1e-3)


def test_wheels_pressed_onto_the_flange_root():
    # with a stiff lateral secondary suspension the 10 mm offset presses the left wheels (about
    # 16 kN) onto the flange root: three contact points at once (tread 1 deg, 6.5 deg and the flange
    # root at 23-26 deg), the case that diverged while only two contacts per wheel were kept
    loop, res = _flange_run("test.y_disp_m=0.01", "vehicle_3d.k_sy_N_m=3e7")
    assert "diverged" not in res.error, res.error
    s = res.signals
    N, Fy = s["N_c"], s["F_lat"]
    W = loop.plant.static_wheel_load
    assert np.all(np.isfinite(N)) and np.all(np.isfinite(Fy))
    assert 0.7 * W < N.min() and N.max() < 1.3 * W
    left = slice(0, 8, 2)
    assert -0.3 * W < Fy[:, left].min() < -0.1 * W             # the roller pushes the flange back
    assert np.max(np.abs(Fy) / N) < 0.3                         # Y/Q far below Nadal's limit
    assert 5.9e-3 < s["y_disp"].min() and s["y_disp"].max() < 6.4e-3
    from cdso_twin.contact.wheel_roller import D, NCONT, ND
    d = loop.plant.diag
    for i in (0, 2, 4, 6):
        ang = [math.degrees(d[i, k * ND + D["contact_angle"]]) for k in range(NCONT) if d[i, k * ND] > 0]
        assert len(ang) == 3 and 20.0 < max(ang) < 45.0, ang
        N_root = max(d[i, k * ND + D["N"]] for k in range(NCONT) if d[i, k * ND] > 0)
        assert 0.0 < N_root < W


def test_wheels_pressed_onto_the_gauge_corner():
    """Pushed harder (k_sy 1e8, k_py 5e7 N/m), the left wheels climb from the flange root towards the
    gauge corner. With Hertz points only the solver failed here within 0.2 s (a contact born at the
    gauge corner with 156 kN in one step); the flange zone's strips (cdso_twin.contact.strips) keep
    the forces continuous, and the run goes on with the flank (> 45 deg) in contact."""
    loop, res = _flange_run("test.y_disp_m=0.01", "vehicle_3d.k_sy_N_m=1e8", "vehicle_3d.k_py_N_m=5e7")
    assert "diverged" not in res.error, res.error
    assert res.status == "failed" and "did not stop" in res.error      # only too short to stop
    s = res.signals
    assert s["flange"].max() == 1.0
    assert np.all(np.isfinite(s["N_c"])) and np.all(np.isfinite(s["F_lat"]))
    assert s["y_disp"].max() < 6.5e-3
    from cdso_twin.contact.wheel_roller import D, NCONT, ND
    d = loop.plant.diag
    flank = [d[i, k * ND + D["N"]] for i in range(0, 8, 2) for k in range(NCONT)
             if d[i, k * ND] == 2.0 and math.degrees(d[i, k * ND + D["contact_angle"]]) > 45.0]
    assert flank and 0.0 < max(flank) < 2e4


def test_flange_strips_come_from_the_rig_set():
    """rig.contact3d's flange_strips, flange_zone_start_deg / _end_deg and strip_step_mm reach the
    8 pairs; with flange_strips = false the pairs have no flange zone (Hertz points everywhere)."""
    from cdso_twin.contact.profiles import wheel_s1002
    from cdso_twin.contact.wheel_roller import flange_zone_bounds
    from cdso_twin.contact.zone import I_ZH, I_ZS0, I_ZS1
    from cdso_twin.rig3d import make_pairs
    x = np.zeros(4)
    for sets, zone in ((["rig.contact3d.flange_zone_start_deg=12", "rig.contact3d.flange_zone_end_deg=20",
                         "rig.contact3d.strip_step_mm=0.05"], (12.0, 20.0, 5e-5)),
                       ([], (14.0, 18.0, 1e-4)), (["rig.contact3d.flange_strips=false"], None)):
        sc = load_scenario(NOMINAL, sets)
        for pair in make_pairs(sc.rig, sc.vehicle, x):
            if zone is None:
                assert pair.params[I_ZH] == 0.0 and pair.flange_zone_deg is None
            else:
                s0, s1 = flange_zone_bounds(wheel_s1002(), zone[0], zone[1])
                assert tuple(pair.params[[I_ZS0, I_ZS1, I_ZH]]) == pytest.approx((s0, s1, zone[2]))


@pytest.mark.parametrize("sets, message", [
    (["rig.contact3d.flange_zone_end_deg=12"],
     "'rig.contact3d.flange_zone_end_deg': must be above flange_zone_start_deg (14.0), got 12.0"),
    (["rig.contact3d.flange_zone_end_deg=85"],
     "'rig.contact3d.flange_zone_end_deg': S1002: the wheel profile's slope never reaches 85.0 deg on the "
     "flange side (set flange_strips = false for Hertz points everywhere)"),
    (["rig.contact3d.strip_step_mm=0"], "'rig.contact3d.strip_step_mm': must be > 0.0, got 0.0"),
])
def test_flange_zone_errors_name_the_key(sets, message):
    from cdso_twin.params import ParameterError
    with pytest.raises(ParameterError) as err:
        load_scenario(NOMINAL, sets)
    assert str(err.value).endswith(message)


def test_points_only_still_fail_at_the_gauge_corner():
    """The run of test_wheels_pressed_onto_the_gauge_corner with rig.contact3d.flange_strips = false
    (Hertz points everywhere, the model before issue 8): the solver gives up while the vehicle
    settles, as it did then."""
    loop, res = _flange_run("test.y_disp_m=0.01", "vehicle_3d.k_sy_N_m=1e8", "vehicle_3d.k_py_N_m=5e7",
                            "rig.contact3d.flange_strips=false")
    assert res.status == "failed" and "diverged" in res.error, res.error


def test_e464_geometry_comes_from_its_sets():
    """The dimensions that were numbers in the code are keys of models/e464_3d.toml now, with the
    E464's values unchanged (issue 9): links at the carbody ends +-15.75 m / 2, 1 m traction rods,
    1.5 m anti-yaw dampers, a Bo'Bo' with the wheelsets at the 2D set's pivots and wheelbase."""
    v3 = SC.vehicle_3d
    assert (v3.carbody_length_m, v3.traction_rod_length_m, v3.antiyaw_damper_length_m) == (15.75, 1.0, 1.5)
    assert (v3.n_bogies, v3.n_wheelsets_per_bogie) == (2, 2)
    pl = _plant(0.0, dt=1e-3)
    np.testing.assert_array_equal(pl._link_geom[:, 3], [7.875, -7.875])
    np.testing.assert_allclose(pl.x_ws, [5.095, 2.445, -2.445, -5.095], rtol=1e-15)
    # the rig element's spring-dampers (the default, solver.suspension = "element") ...
    lengths: dict[str, list[float]] = {}
    for line, row in zip(pl.spring_lines, pl._springs):
        lengths.setdefault(line[0], []).append(row[S_L0])
    np.testing.assert_allclose(lengths["traction_rod"], [1.0, 1.0], rtol=1e-12)
    np.testing.assert_allclose(lengths["antiyaw"], [1.5] * 4, rtol=1e-12)
    # ... and Exudyn's connectors (solver.suspension = "connectors"), as built before issue 11
    pl = Rig3DPlant(SC.rig, SC.vehicle, SC.vehicle_3d, 1e-3, 0.0, SolverSettings(suspension="connectors"))
    lengths = {}
    for i in range(pl.mbs.systemData.NumberOfObjects()):
        o = pl.mbs.GetObject(i)
        if o["objectType"] == "ConnectorSpringDamper" and o["stiffness"] == SC.vehicle.k_tr_N_m:
            lengths.setdefault("rod", []).append(o["referenceLength"])
        elif o["objectType"] == "ConnectorSpringDamper" and o["damping"] == v3.c_antiyaw_Ns_m:
            lengths.setdefault("antiyaw", []).append(o["referenceLength"])
    np.testing.assert_allclose(lengths["rod"], [1.0, 1.0], rtol=1e-12)
    np.testing.assert_allclose(lengths["antiyaw"], [1.5] * 4, rtol=1e-12)
