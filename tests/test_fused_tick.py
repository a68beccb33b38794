"""The fused HIL tick (cdso_twin.hil_tick, ``[hil] tick = "fused"``, the default) against the blocks
path (``tick = "blocks"``): the same run, signal for signal.

- the nominal run on the reduced plant, bit for bit, stopping distance 301.2833498127689 m;
- the builtin WSP behind a realistic interface (models/wsp_io_e464.toml: not ideal, so the WSP
  runs from Python), with the running resistance (the vehicle's external forces in the kernel);
- a ``python`` WSP device (bench/wsp/builtin_wsp_python.py);
- an adhesion profile with rail memory (the track in the kernel), its memory grid growing;
- a short run on the 3D plant;
- the block objects' public attributes are the kernel's arrays (nothing copied back).
"""

from __future__ import annotations

import numpy as np
import pytest

from cdso_twin import SCENARIOS_DIR
from cdso_twin.hil import HILLoop
from cdso_twin.hil_tick import FIELDS, FusedTick
from cdso_twin.params import ParameterError
from cdso_twin.scenario import load_scenario

NOMINAL = SCENARIOS_DIR / "nominal_braking.toml"
WSP_TEST = SCENARIOS_DIR / "wsp_test.toml"
PYTHON_WSP = SCENARIOS_DIR.parent / "bench" / "wsp" / "builtin_wsp_python.py"
NOMINAL_STOP_M = 301.2833498127689
TOL = 1e-12


def _loops(path, overrides=(), plant="reduced"):
    return {mode: HILLoop(load_scenario(path, [*overrides, f"hil.tick={mode}"]), plant=plant)
            for mode in ("blocks", "fused")}


def _runs(path, overrides=(), plant="reduced", prepare=None):
    out = {}
    for mode, loop in _loops(path, overrides, plant).items():
        if prepare is not None:
            prepare(loop)
        out[mode] = loop.run(progress=False)
    return out["blocks"], out["fused"]


def _assert_same(a, b, tol=TOL):
    """Every recorded signal within tol (relative to its scale), the same status, error and summary."""
    assert a.status == b.status and a.error == b.error
    assert set(a.signals) == set(b.signals)
    for name in a.signals:
        x, y = np.asarray(a.signals[name]), np.asarray(b.signals[name])
        assert x.shape == y.shape and x.dtype == y.dtype, name
        if x.tobytes() == y.tobytes():
            continue
        scale = max(1.0, float(np.nanmax(np.abs(x)))) if x.size else 1.0
        assert np.array_equal(np.isnan(x), np.isnan(y)), name
        assert float(np.nanmax(np.abs(x - y))) <= tol * scale, name
    for k in a.summary:
        if k in ("wall_time_s", "real_time_factor"):
            continue
        va, vb = a.summary[k], b.summary[k]
        assert va == vb or (np.isnan(va) and np.isnan(vb)) or abs(va - vb) <= tol * max(1.0, abs(va)), k
    assert a.validity == b.validity and a.grading == b.grading


def _bit_identical(a, b) -> bool:
    return all(np.asarray(a.signals[k]).tobytes() == np.asarray(b.signals[k]).tobytes() for k in a.signals)


@pytest.fixture(scope="module")
def nominal():
    return _runs(NOMINAL)


def test_the_default_tick_is_fused_and_blocks_can_be_chosen():
    assert load_scenario(NOMINAL).spec.hil.tick == "fused"
    loops = _loops(NOMINAL)
    assert isinstance(loops["fused"]._fused, FusedTick) and loops["blocks"]._fused is None
    with pytest.raises(ParameterError, match="hil.tick"):
        load_scenario(NOMINAL, ["hil.tick=turbo"])


def test_nominal_run_fused_is_the_blocks_run_bit_for_bit(nominal):
    blocks, fused = nominal
    assert blocks.status == fused.status == "completed"
    assert blocks.summary["stopping_distance_m"] == fused.summary["stopping_distance_m"] == NOMINAL_STOP_M
    _assert_same(blocks, fused)
    assert _bit_identical(blocks, fused)
    assert len(fused.signals["t"]) > 26000


def test_builtin_wsp_behind_a_realistic_interface_runs_from_python_the_same():
    # wsp_test: 10 ms cycle, 80-tooth sensors, latencies (not ideal: DeviceUnderTest.tick from Python)
    # and the running resistance (the vehicle's external forces, in the kernel)
    blocks, fused = _runs(WSP_TEST, ["test.max_time_s=3.0"])
    loop = _loops(WSP_TEST)["fused"]
    assert not loop.wsp.fast and not loop._fused.wsp_fast and loop.vehicle._use_ext
    _assert_same(blocks, fused)
    assert _bit_identical(blocks, fused)
    assert np.any(fused.signals["wsp_command"] != 0)                # the WSP worked


def test_python_wsp_device_runs_the_same():
    over = ["test.max_time_s=2.0", "wsp_device.kind=python", f"wsp_device.python_class={PYTHON_WSP}:BuiltinAsPython"]
    blocks, fused = _runs(WSP_TEST, over)
    assert _loops(WSP_TEST, over)["fused"].wsp.kind_run == "python"
    _assert_same(blocks, fused)
    assert _bit_identical(blocks, fused)
    assert np.any(fused.signals["wsp_command"] != 0)


def test_track_profile_rail_memory_and_a_growing_grid_run_the_same():
    over = ["test.max_time_s=2.0", "adhesion.profile=[[0.0, 0.08], [15.0, 0.05], [30.0, 0.1]]",
            "adhesion.rail_memory=0.5", "test.gradient_permille=5.0"]

    def small_grid(loop):                      # the grid grows during the run (Track.grow, asked by the kernel)
        loop.vehicle.track.mem = np.zeros((4, 40))

    blocks, fused = _runs(NOMINAL, over, prepare=small_grid)
    _assert_same(blocks, fused)
    assert _bit_identical(blocks, fused)
    assert np.ptp(fused.signals["mu_c_track"]) > 0.0 and np.max(fused.signals["W_mem"]) > 0.0


def test_the_3d_plant_runs_the_same():
    blocks, fused = _runs(NOMINAL, ["test.max_time_s=0.3"], plant="3d")
    assert len(fused.signals["t"]) > 250
    _assert_same(blocks, fused)


@pytest.mark.parametrize("sets", [["test.max_time_s=0.4"], ["rig.links.rating_N=8.0e4", "test.max_time_s=1.2"]],
                         ids=["running", "tripped"])
def test_the_3d_one_call_tick_is_the_four_calls_bit_for_bit(monkeypatch, sets):
    """On the 3D plant the sampling, the fused blocks, the drives and the supervisor run in one call
    (cdso_twin.hil_tick3d) on every tick but the controlled stop's: the same numbers, events and
    trip as the four calls one by one."""
    from cdso_twin import hil_tick3d
    calls = [0]
    advance = hil_tick3d.Tick3D.advance

    def counted(self, t, C_brake):
        calls[0] += 1
        return advance(self, t, C_brake)

    monkeypatch.setattr(hil_tick3d.Tick3D, "advance", counted)
    one = HILLoop(load_scenario(NOMINAL, sets), plant="3d").run(progress=False)
    n_one = calls[0]
    monkeypatch.setattr(hil_tick3d.Tick3D, "usable", lambda self: False)
    four = HILLoop(load_scenario(NOMINAL, sets), plant="3d").run(progress=False)
    assert calls[0] == n_one                                     # the second run made the four calls
    assert _bit_identical(one, four) and one.status == four.status and one.error == four.error
    assert np.array_equal(one.events, four.events)
    ticks = int(round(float(one.signals["t"][-1]) / 2e-4))
    if one.status == "tripped":
        assert {e["monitor"] for e in one.events if e["level"] == b"trip"} == {b"axial_link_force"}
        assert 0 < n_one < ticks                                 # not during the controlled stop
    else:
        assert n_one >= ticks - 1


def test_the_blocks_attributes_are_the_kernels_arrays():
    # the kernel writes the blocks' own arrays: their attributes (what the recorder, the grading and
    # the API read) change in place, and the latched outputs are theirs
    loop = _loops(NOMINAL, ["test.initial_brake_applied=false"])["fused"]       # the cylinders fill
    veh, est, ctrl, wsp, sens, L = loop.vehicle, loop.estimator, loop.controllers, loop.wsp, loop.sensors, loop.L
    assert len(FIELDS) > 80
    C_brake = -1e3 * loop.sc.spec.test.brake_torque_kNm
    loop._initialise(C_brake)
    loop.plant.measure()
    arrays = {"y": veh.y, "omega_ws": veh.omega_ws, "T_sim": veh.T_sim, "C_hat_s": est.C_hat_s, "u": ctrl.u,
              "C_s": wsp.C_s, "p_cyl": wsp.p_cyl, "T_mis": sens.T_mis}
    noise = sens.noise                         # refilled in place every 4096 samples (RigSensors.next_row)
    before = {k: a.copy() for k, a in arrays.items()}
    v0 = veh.v
    for k in range(20):
        assert loop.advance_blocks(k * loop.sc.dt, C_brake) == ""
    for k, a in arrays.items():
        assert not np.array_equal(a, before[k]), k
    assert veh.v < v0 and veh.y is arrays["y"] and sens.noise is noise and wsp.C_s is arrays["C_s"]
    for k, a in (("u", ctrl.u), ("C_s", wsp.C_s), ("C_hat_s", est.C_hat_s), ("T_sim", veh.T_sim),
                 ("omega_ws", veh.omega_ws), ("T_mis", sens.T_mis), ("C", loop.C_demand)):
        assert np.array_equal(L[k], a), k
    assert np.all(loop.C_demand == C_brake) and np.all(wsp.p_cyl > 0.0)


def test_divergence_is_reported_as_by_the_blocks_path():
    msgs = {}
    for mode, loop in _loops(NOMINAL).items():
        C_brake = -1e3 * loop.sc.spec.test.brake_torque_kNm
        loop._initialise(C_brake)
        loop.plant.measure()
        assert loop.advance_blocks(0.0, C_brake) == ""
        loop.plant.omega_r[3] = 2.0 * loop.omega_limit
        over = loop.advance_blocks(loop.sc.dt, C_brake)
        loop.plant.omega_r[3] = np.nan
        nan = loop.advance_blocks(2 * loop.sc.dt, C_brake)
        msgs[mode] = (over, nan)
    assert msgs["fused"] == msgs["blocks"]
    assert msgs["fused"][0].startswith("roller speed ") and "exceeds 1.5 x omega_max" in msgs["fused"][0]
    assert msgs["fused"][1] == "a state became NaN or infinite"


def test_a_replaced_block_method_gets_the_blocks_path():
    # a test that injects a fault by replacing a block's method (tests/test_validity_safety.py) must
    # see it called: the run then ticks block by block
    loop = _loops(NOMINAL, ["test.max_time_s=0.05"])["fused"]
    assert loop._fused.stock()
    calls = []
    orig = loop.controllers.update

    def update(*a):
        calls.append(1)
        orig(*a)

    loop.controllers.update = update
    assert not loop._fused.stock()
    loop.run(progress=False)
    assert loop._fused is None and len(calls) > 200
