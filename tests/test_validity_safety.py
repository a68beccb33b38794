"""HIL validity verdict and rig safety supervisor (issue 8): each criterion and monitor trips
alone, the heavy-roller run is invalid, injected unsafe scenarios trip their monitor."""

import json
import math

import h5py
import numpy as np
import pytest
from conftest import shipped_set

from cdso_twin import SCENARIOS_DIR, safety as S
from cdso_twin.cli import main
from cdso_twin.hil import HILLoop
from cdso_twin.output import read_run, write_run
from cdso_twin.scenario import load_scenario
from cdso_twin.validity import CRITERIA, evaluate

NOMINAL = SCENARIOS_DIR / "nominal_braking.toml"
R_W = 0.445
RIG = dict(T_nom=38500.0, omega_base=100.0, omega_max=141.0)


# ------------------------------------------------------------------ validity criteria, one by one

def _clean_signals(n: int = 2001, t_end: float = 20.0) -> dict:
    """A perfectly tracked stop from 80 km/h: every criterion at zero."""
    t = np.linspace(0.0, t_end, n)
    v = np.maximum(22.2 * (1 - t / t_end), 0.0)
    omega = np.repeat((v / R_W)[:, None], 4, axis=1)
    return {"t": t, "omega_ws": omega, "e_omega": np.zeros((n, 4)), "e_c": np.zeros((n, 4)),
            "T_motor": np.full((n, 8), 15000.0), "omega_r": np.repeat((-v / 0.725)[:, None], 8, axis=1),
            "mu_mis": np.full((n, 4), 0.08), "mu_sim": np.full((n, 4), 0.08)}


def _verdict(s, p=None, t_end=20.0):
    return evaluate(s, p or shipped_set("validity"), transient_s=1.0, t_end=t_end, C_demand_Nm=-19000.0, r_w=R_W, **RIG)


def test_clean_run_is_valid():
    v = _verdict(_clean_signals())
    assert v.validity == "valid" and v.reasons == []
    assert set(v.criteria) == set(CRITERIA)
    assert all(c["value"] == 0.0 for c in v.criteria.values())


def _perturb(kind: str, level: str) -> dict:
    """Signals that exceed one criterion's `level` threshold and stay below every other one."""
    s = _clean_signals()
    t = s["t"]
    p = shipped_set("validity")
    th = getattr(p, kind)
    x = 1.2 * (th.degraded if level == "degraded" else th.invalid)
    k = np.searchsorted(t, 10.0)                                  # one sample, mid-run
    if kind == "speed_tracking":
        s["e_omega"][k, 1] = x * s["omega_ws"][k, 1]
    elif kind == "torque_tracking":
        s["e_c"][k, 2] = x * 19000.0                              # one spike: the mean stays tiny
    elif kind == "estimator_bias":
        s["e_c"][:, 0] = x * 19000.0                              # a constant bias below the spike limit
    elif kind == "drive_limit":
        m = int(math.ceil(x * np.sum(t >= 1.0)))
        idx = np.nonzero(t >= 1.0)[0][:m]
        s["T_motor"][idx, 3] = 38500.0                            # motor 2R on its envelope
    elif kind == "adhesion_gap":                                  # held for longer than adhesion_gap_hold_s
        m = int(math.ceil(p.adhesion_gap_hold_s / (t[1] - t[0]))) + 2
        s["mu_mis"][k:k + m, 3] += x
    return s


def test_an_adhesion_gap_spike_shorter_than_the_hold_time_is_not_a_gap():
    """A step of the virtual adhesion (a contaminated stretch's edge) that the rig follows within a
    few milliseconds does not count; held, or with adhesion_gap_hold_s = 0, it does."""
    import dataclasses
    p = shipped_set("validity")
    s = _clean_signals()
    k = np.searchsorted(s["t"], 10.0)
    s["mu_mis"][k, 3] += 2.0 * p.adhesion_gap.invalid              # one 10 ms sample
    assert _verdict(s).validity == "valid"
    assert _verdict(s, dataclasses.replace(p, adhesion_gap_hold_s=0.0)).validity == "invalid"
    from cdso_twin.validity import held_level
    t = np.arange(100) * 0.01
    x = np.zeros(100)
    x[40:47] = 1.0                                                 # 60 ms at 1, with 0.5 around it
    x[30:40] = x[47:60] = 0.5
    assert held_level(x, t, 0.05) == 1.0 and held_level(x, t, 0.1) == 0.5 and held_level(x, t, 0.0) == 1.0


@pytest.mark.parametrize("kind", list(CRITERIA))
@pytest.mark.parametrize("level", ["degraded", "invalid"])
def test_each_criterion_trips_alone(kind, level):
    v = _verdict(_perturb(kind, level))
    assert v.validity == level
    assert [c for c, r in v.criteria.items() if r["verdict"] != "valid"] == [kind]
    assert len(v.reasons) == 1 and CRITERIA[kind][0] in v.reasons[0]


def test_transient_and_trip_phase_are_not_judged():
    s = _perturb("torque_tracking", "invalid")
    s["e_c"][:] = 0.0
    s["e_c"][5, :] = 19000.0                                      # inside the transient (t = 0.05 s)
    assert _verdict(s).validity == "valid"
    s = _perturb("speed_tracking", "invalid")                     # the spike is at t = 10 s
    assert _verdict(s, t_end=9.0).validity == "valid"             # HIL phase ended (a trip) at 9 s


def test_nothing_to_judge_is_invalid():
    v = _verdict(_clean_signals(), t_end=0.5)
    assert v.validity == "invalid" and "nothing to judge" in v.reasons[0]


def test_thresholds_come_from_the_parameter_set():
    sc = load_scenario(NOMINAL, ["validity.torque_tracking.degraded=0.001"])
    assert sc.validity.torque_tracking.degraded == 0.001
    s = _perturb("torque_tracking", "degraded")
    assert _verdict(s, sc.validity).validity == "degraded"
    with pytest.raises(Exception, match="invalid.*must not be below degraded"):
        load_scenario(NOMINAL, ["validity.adhesion_gap.invalid=0.001"])


# ------------------------------------------------------------------ the heavy roller, end to end

def test_heavy_roller_run_is_invalid_with_exit_3(tmp_path, capsys):
    out = tmp_path / "heavy.h5"
    code = main(["run", str(NOMINAL), "--plant", "reduced", "--set", "rig.J_r_kgm2=20000", "--out", str(out),
                 "--no-progress", "--no-plots"])
    text = capsys.readouterr().out
    assert code == 3
    r = read_run(out)
    assert r["attrs"]["status"] == "completed" and r["attrs"]["validity"] == "invalid"
    reasons = json.loads(r["attrs"]["validity_reasons"])
    assert any("speed tracking" in x for x in reasons) and any("drive limit" in x for x in reasons)
    crit = json.loads(r["attrs"]["validity_criteria"])
    assert crit["speed_tracking"]["value"] > 1.0 and crit["drive_limit"]["value"] > 0.5
    assert "invalid" in text and "speed tracking" in text
    # the safety supervisor warns (motors saturated for seconds) but does not stop the test
    ev = r["events"]
    assert len(ev) and set(ev["level"]) == {b"warn"} and set(ev["monitor"]) == {b"motor_torque_limit"}


# ------------------------------------------------------------------ supervisor kernels

def test_nadal_limit_published_value():
    assert S.nadal_limit(math.radians(70.0), 0.36) == pytest.approx(1.2, abs=0.005)


def test_check_persistence_and_rearm():
    lim = np.zeros((S.N_VALUES, 4))
    work = np.zeros((S.N_VALUES, S.N_WORK))
    j = S.O_POWER
    lim[j] = (1.0, 2.0, 3, 1.0)                    # warn 1, trip 2, 3 ticks of persistence
    seq = [1.5, 1.5, 1.5, 0.5, 1.5, 1.5, 1.5, 1.5, 2.5, 2.5, 2.5, 2.5]
    codes = []
    for v in seq:
        work[j, S.W_VAL] = v
        codes.append(S._check(work, lim))
    # warn only after more than 3 ticks beyond it: never in the first burst of 3, at the 4th tick of
    # the second burst; the trip after more than 3 ticks beyond 2
    assert codes == [0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 2]
    assert work[j, S.W_MAX] == 2.5


def test_a_warn_that_fires_again_is_logged_again():
    sc = load_scenario(NOMINAL)
    sup = S.Supervisor(sc.safety, "reduced", sc.dt, sc.rig, R_W, 0.725)
    j = S.O_SPEED + 3                                 # roller 2R, warn 0.95, re-armed below 0.9025
    codes = []
    for k, v in enumerate([0.96, 0.96, 0.5, 0.96, 0.94, 0.97, 0.5, 0.991]):
        sup.work[j, S.W_VAL] = v
        code = S._check(sup.work, sup.lim)
        codes.append(code)
        if code:
            sup.log(k * 0.1)
    assert codes == [1, 0, 0, 1, 0, 0, 0, 2]
    ev = sup.events_array()
    assert list(ev["level"]) == [b"warn", b"warn", b"trip"]
    assert list(ev["t"]) == pytest.approx([0.0, 0.3, 0.7])
    assert set(ev["place"]) == {b"roller 2R"} and sup.trip[1] == "roller_overspeed"


def test_a_nan_after_the_transient_makes_the_run_invalid():
    s = _clean_signals()
    s["mu_mis"][500, 2] = np.nan                      # e.g. 0/0 when a wheel lifts off
    s["e_omega"][700, 1] = 10.0                       # an error the NaN must not hide
    v = _verdict(s)
    assert v.validity == "invalid" and any("non-finite values in mu_mis" in r for r in v.reasons)


def test_monitors_per_plant():
    on, off = S.monitored("reduced")
    assert set(off) == {"wheel_unloading", "derailment_quotient", "flange_contact", "lateral_displacement",
                        "axial_link_force"}
    assert S.monitored("3d")[1] == []


def _run(plant, sets, patch=None):
    sc = load_scenario(NOMINAL, sets)
    loop = HILLoop(sc, plant=plant)
    if patch:
        patch(loop)
    return loop.run(progress=False)


def _trips(res):
    return {e["monitor"].decode() for e in res.events if e["level"] == b"trip"}


# ------------------------------------------------------------------ injected unsafe scenarios

def test_rig_adhesion_below_the_virtual_demand_trips_macro_slip():
    # the virtual track recovers to mu_rec = 0.15, the real wheel-roller contact offers 0.10
    res = _run("reduced", ["rig.mu_rig=0.10", "test.speed_kmh=40"])
    assert res.status == "tripped" and _trips(res) == {"macro_slip"}
    assert "tripped by macro_slip" in res.error


def test_a_small_load_cell_trips_its_range():
    res = _run("reduced", ["rig.sensors.load_cell_range_x_N=2.0e4"])
    assert res.status == "tripped" and _trips(res) == {"load_cell_range"}


def test_a_fast_test_overloads_the_drive_supply():
    # 300 km/h at the nominal brake torque needs ~14 MW at the start (and 23 MW at the first slides)
    res = _run("reduced", ["test.speed_kmh=300"])
    assert res.status == "tripped" and _trips(res) == {"drive_power"}


def test_saturated_motors_trip_the_torque_limit_after_its_time():
    res = _run("reduced", ["rig.J_r_kgm2=20000", "safety.motor_torque_limit.trip=5.0"])
    assert res.status == "tripped" and _trips(res) == {"motor_torque_limit"}
    t_trip = min(e["t"] for e in res.events if e["level"] == b"trip")
    assert t_trip > 5.0


def test_a_torque_step_trips_roller_overspeed_and_the_rig_stops():
    def torque_step(loop):
        ctrl, orig = loop.controllers, loop.controllers.update
        T = loop.sc.rig.T_nom_Nm

        def update(*a):
            orig(*a)
            ctrl.u[0:2] = -2.0 * T                 # both rollers of wheelset 1 driven to the limit

        ctrl.update = update

    res = _run("reduced", ["test.speed_kmh=340", "test.brake_torque_kNm=5"], torque_step)
    assert res.status == "tripped" and _trips(res) == {"roller_overspeed"}
    s = res.signals
    t_trip = min(e["t"] for e in res.events if e["level"] == b"trip")
    after = s["t"] > t_trip + 0.05
    # the controlled stop: brake released, rollers ramped down
    assert np.all(s["C_applied"][after] == 0.0)
    w = np.abs(s["omega_r"][after][:, 4])
    assert w[-1] < w[0] - 0.5 * (s["t"][after][-1] - s["t"][after][0]) * 2.5 / 0.725


def test_events_table_in_the_run_file(tmp_path):
    res = _run("reduced", ["rig.sensors.load_cell_range_x_N=2.0e4"])
    out = write_run(tmp_path / "trip.h5", res)
    with h5py.File(out) as f:
        assert f.attrs["status"] == "tripped"
        ev = f["events"][()]
    assert ev.dtype.names == ("t", "monitor", "level", "value", "limit", "unit", "place")
    trip = ev[ev["level"] == b"trip"][0]
    assert trip["monitor"] == b"load_cell_range" and trip["value"] > trip["limit"] == 1.0
    assert trip["place"].startswith(b"roller ")


def test_supervisor_can_be_disabled():
    res = _run("reduced", ["rig.sensors.load_cell_range_x_N=2.0e4", "safety.enabled=false",
                           "test.speed_kmh=20"])
    assert res.status == "completed" and len(res.events) == 0 and res.monitored == []


def test_3d_kernel_flange_and_derailment_monitors():
    """The 3D monitors on a synthetic contact state: wheel 2L on its flange at 70 deg."""
    from cdso_twin.contact.wheel_roller import D, DIAG_SIZE, ND
    from cdso_twin.rig3d import NRES, R_FY, R_NC, SUP_IDX
    p = shipped_set("safety")
    lim = S.limits_array(p, "3d", 2e-4)
    work = np.zeros((S.N_VALUES, S.N_WORK))
    c = np.array([38500.0, 100.0, 141.0, 1.6e7, 1e5, 2.5e5, 2.78, 88290.0, 0.3, math.tan(math.radians(70)), 4e5])
    res = np.zeros((8, NRES))
    diag = np.zeros((8, DIAG_SIZE))
    res[:, R_NC] = 88290.0
    i = 2                                                          # roller 2L
    res[i, R_NC] = 50000.0                                         # unloaded by 43 %
    res[i, R_FY] = 65000.0                                         # Y/Q = 1.3 (> 0.9 x Nadal = 1.21)
    diag[i, D["active"]] = 1.0
    diag[i, D["contact_angle"]] = math.radians(3.0)
    diag[i, ND + D["active"]] = 1.0
    diag[i, ND + D["contact_angle"]] = math.radians(70.0)
    diag[i, ND + D["N"]] = 30000.0
    args = (np.full(4, 50.0), np.full(8, -30.0), np.zeros(8), np.zeros(8), np.full(8, 88290.0), c, work, lim,
            2e-4, R_W, 0.725, res, diag, np.array([0.0, 0.0065, 0.0, 0.0]), np.zeros(4), SUP_IDX)
    for _ in range(int(0.05 / 2e-4) + 2):                          # beyond the Y/Q persistence
        S.supervise_3d(*args)
    nadal = S.nadal_limit(math.radians(70.0), 0.3)
    assert work[S.O_YQ + i, S.W_VAL] == pytest.approx(1.3 / nadal)
    assert work[S.O_UNLOAD + i, S.W_VAL] == pytest.approx(1 - 50000 / 88290)
    assert work[S.O_FLANGE + i, S.W_VAL] == 30000.0
    st = work[:, S.W_STATE]
    assert st[S.O_YQ + i] == 2.0 and st[S.O_UNLOAD + i] == 1.0      # Y/Q trips, unloading 0.43 warns
    assert st[S.O_FLANGE + i] == 0.0                               # 30 kN, but its 0.1 s are not over
    assert st[S.O_LAT + 1] == 1.0                                  # 6.5 mm > 6 mm warn
    others = [j for j in range(S.N_VALUES) if j not in (S.O_YQ + i, S.O_UNLOAD + i, S.O_FLANGE + i, S.O_LAT + 1)]
    assert np.all(st[others] == 0.0)
    for _ in range(int(0.05 / 2e-4) + 2):                          # now beyond the flange's 0.1 s
        S.supervise_3d(*args)
    assert st[S.O_FLANGE + i] == 2.0
    assert np.all(st[others] == 0.0)


# ------------------------------------------------------------------ the per-run report

def test_run_report_of_a_tripped_run(tmp_path):
    from cdso_twin.run_report import write_run_report
    res = _run("reduced", ["rig.mu_rig=0.10", "test.speed_kmh=40"])
    run = write_run(tmp_path / "trip.h5", res)
    files = write_run_report(run, tmp_path / "rep")
    names = {f.name for f in files}
    assert {"trip_report.md", "trip_summary.csv", "trip_events.csv", "trip_events.png", "trip_e_c.png"} <= names
    md = (tmp_path / "rep" / "trip_report.md").read_text()
    assert "status: **tripped**" in md and "tripped by macro_slip" in md
    assert "| trip | macro_slip | roller 1L |" in md
    assert "Not monitored on the reduced plant" in md and "flange_contact" in md
    assert "HIL validity: **invalid**" in md and "nothing to judge" in md
    rows = (tmp_path / "rep" / "trip_summary.csv").read_text().splitlines()
    assert rows[0] == "key,label,value,unit"
    assert any(r.startswith("stopping_time_s,") for r in rows)
    assert any(r.startswith("max_abs_e_c_after_transient,") and r.endswith(",N m") for r in rows)
    ev = (tmp_path / "rep" / "trip_events.csv").read_text().splitlines()
    assert ev[0] == "t_s,monitor,level,value,limit,unit,place" and len(ev) == 1 + len(res.events)
    with h5py.File(run) as f:                  # the summary's units are in the file
        units = json.loads(f["summary"].attrs["units"])
    assert units["stopping_distance_m"] == "m" and units["peak_flange_contact"] == "N"


def test_link_force_kernel_equals_exudyn_connectors():
    """The supervisor's (and the recorder's) link forces equal Exudyn's connector outputs."""
    from cdso_twin.rig3d import link_forces_kernel
    sc = load_scenario(NOMINAL, ["test.max_time_s=0.3", "test.z_disp_m=0.1", "test.x_disp_m=0.01"])
    loop = HILLoop(sc, plant="3d")
    res = loop.run(progress=False)
    assert res.status == "failed" and "did not stop" in res.error      # stopped by max_time_s
    pl = loop.plant
    pl.measure(exact=True)
    F = link_forces_kernel(pl._q, pl._qt, pl._ref, pl._link_geom, np.zeros(4))
    F_exu = pl.link_forces()
    assert abs(F_exu[0]) > 3e4                                          # the links hold the braked vehicle
    np.testing.assert_allclose(F, F_exu, rtol=1e-9, atol=1e-6)


def test_an_undersized_axial_link_trips_its_rating_on_the_3d_plant():
    """The links hold the whole braking force of the vehicle (8 x ~21 kN = 170 kN, ~90 kN a link):
    a link rated 80 kN is overloaded as the brake acts, and the rig stops."""
    res = _run("3d", ["rig.links.rating_N=8.0e4", "test.max_time_s=2.0"])
    assert res.status == "tripped" and _trips(res) == {"axial_link_force"}, (res.status, res.error)
    trip = [e for e in res.events if e["level"] == b"trip"][0]
    assert trip["place"] in (b"front link", b"rear link") and trip["value"] > 1.0


# ------------------------------------------------------------------ the 3D wheel monitors on the plant

def test_a_wheelset_pressed_to_its_flange_root_warns_lateral_displacement_on_the_3d_plant():
    """A 10 mm offset with a stiff lateral secondary suspension presses the left wheels onto their
    flange roots (tests/test_rig3d.py): the wheelsets sit beyond 6 mm, the lateral-displacement
    monitor warns at every wheelset; nothing trips (the flange root is at 23-26 deg, below the 45 deg
    of a flange contact, and Y/Q stays far below Nadal's limit)."""
    res = _run("3d", ["test.y_disp_m=0.01", "vehicle_3d.k_sy_N_m=3e7", "test.max_time_s=0.3"])
    warned = {(e["monitor"], e["place"]) for e in res.events if e["level"] == b"warn"}
    assert {m for m, _ in warned} == {b"lateral_displacement"}
    assert {p for _, p in warned} == {b"wheelset 1", b"wheelset 2", b"wheelset 3", b"wheelset 4"}
    assert _trips(res) == set()
    m = res.summary
    assert 0.006 < m["peak_lateral_displacement"] < 0.0065
    assert m["peak_flange_contact"] == 0.0 and m["peak_derailment_quotient"] < 0.3


@pytest.mark.parametrize("monitor, sets", [
    # the wheel-contact monitors fed by the 3D plant's real contact state, with limits below what
    # the nominal test reaches; the flange contact at its shipped limits (20 kN for 0.1 s): a very
    # stiff lateral suspension pushes the left wheels up their flange roots onto the flank
    # (50-55 deg, 23 kN; docs/contact.md "Flange contact")
    ("wheel_unloading", ["safety.wheel_unloading.warn=0.03", "safety.wheel_unloading.trip=0.05"]),
    ("lateral_displacement", ["test.y_disp_m=0.01", "vehicle_3d.k_sy_N_m=3e7",
                              "safety.lateral_displacement.trip=0.006"]),
    ("flange_contact", ["test.y_disp_m=0.01", "vehicle_3d.k_sy_N_m=1e9", "vehicle_3d.k_py_N_m=3e8"]),
    ("derailment_quotient", ["test.y_disp_m=0.01", "vehicle_3d.k_sy_N_m=3e7", "safety.lateral_displacement.warn=0.01",
                             "safety.lateral_displacement.trip=0.01", "safety.derailment_quotient.warn=0.05",
                             "safety.derailment_quotient.trip=0.08", "safety.derailment_quotient.persist_s=0.0"]),
])
def test_3d_wheel_monitors_trip_on_the_plants_contact_state(monitor, sets):
    res = _run("3d", [*sets, "test.max_time_s=0.5"])
    assert res.status == "tripped" and _trips(res) == {monitor}, (res.status, res.error, _trips(res))
