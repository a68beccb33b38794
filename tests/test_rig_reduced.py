"""Reduced roller-rig plant in Exudyn: torque balance, contact, brake friction, solver accuracy."""

import numpy as np
import pytest
from conftest import shipped_set

from cdso_twin.rig_reduced import ReducedRigPlant
from cdso_twin.solver import SolverSettings
from cdso_twin.vehicle import G_ACC

RIG, VEH = shipped_set("rig"), shipped_set("vehicle")
DT = 2e-4


def _run(v0, C, u, t_end, solver=SolverSettings()):
    pl = ReducedRigPlant(RIG, VEH, DT, v0, solver)
    hist = []

    def tick(t):
        pl.measure()
        pl.actuate(np.asarray(u, float), np.asarray(C, float))
        hist.append((t, *pl.omega_w, *pl.omega_r, *pl.T_c, *pl.T_motor))
        return True

    pl.run(tick, t_end)
    pl.measure()
    return pl, np.array(hist)


def test_free_rolling_keeps_speed_and_rolls_without_slip():
    v0 = 80 / 3.6
    pl, _ = _run(v0, np.zeros(4), np.zeros(8), 0.5)
    np.testing.assert_allclose(pl.omega_w * VEH.r_w_m, v0, rtol=1e-9)
    np.testing.assert_allclose(-pl.omega_r * RIG.r_r_m, v0, rtol=1e-9)
    assert np.all(np.abs(pl.T_c) < 1e-6)


def test_brake_torque_decelerates_wheel_and_rollers_together():
    """No motor torque: J_B domega_w/dt = C with J_B = J_w + 2 J (r_w / r_r)^2; T_c from the torque balance."""
    v0, C = 80 / 3.6, -10e3
    pl, hist = _run(v0, np.full(4, C), np.zeros(8), 1.0)
    r_w, r_r, J_w, J = VEH.r_w_m, RIG.r_r_m, VEH.J_w_kgm2, RIG.J_roller
    J_B = J_w + 2 * J * (r_w / r_r) ** 2
    t, w = hist[:, 0], hist[:, 1]
    late = t > 0.5                                     # after the creep has built up
    acc = np.polyfit(t[late], w[late], 1)[0]
    assert acc == pytest.approx(C / J_B, rel=1e-3)
    T_expected = -C * (1 - J_w / J_B) / (2 * r_w)              # roller decelerated by the contact only
    np.testing.assert_allclose(pl.T_c, T_expected, rtol=1e-3)
    assert np.all(pl.T_c < RIG.mu_rig * pl.N_c)                # far from macro-slip


def test_motor_torque_step_settles_to_the_torque_balance():
    """A roller torque step u on every roller: the drive lag settles, the contact carries it."""
    v0, u = 40 / 3.6, 5000.0
    pl, hist = _run(v0, np.zeros(4), np.full(8, u), 0.2)
    assert pl.T_motor[0] == pytest.approx(u, rel=1e-6)          # first-order drive settled
    r_w, r_r, J_w, J = VEH.r_w_m, RIG.r_r_m, VEH.J_w_kgm2, RIG.J_roller
    J_B = J_w + 2 * J * (r_w / r_r) ** 2
    acc_w = -2 * u * (r_w / r_r) / J_B                            # positive u decelerates the wheel
    T_c = (J_w * acc_w) / (2 * r_w)
    np.testing.assert_allclose(pl.T_c, T_c, rtol=2e-3)


def test_friction_brake_holds_the_wheel_at_rest():
    pl, hist = _run(0.3, np.full(4, -10e3), np.zeros(8), 1.0)
    assert np.all(hist[:, 1:5] > -0.25)                       # never driven backwards
    assert np.all(np.abs(pl.omega_w) < 0.25)


def test_solver_step_against_ten_times_smaller_step():
    """The default settings (one generalized-alpha step per HIL period) vs 10 steps per period.

    Torque steps at t = 0 on a contact without creep excite a ~0.3 ms creep transient that the
    coarse step resolves less well: it leaves a one-off speed offset (measured 1.6e-3 rad/s) and
    then the two runs agree (contact forces within a few newtons after 50 ms, no drift).
    """
    v0 = 30 / 3.6
    C, u = np.full(4, -15e3), np.array([3000.0, -3000.0] * 4)
    a, ha = _run(v0, C, u, 0.5)
    b, hb = _run(v0, C, u, 0.5, SolverSettings(steps_per_tick=10))
    t = ha[:, 0]
    assert len(ha) == len(hb)                                    # one tick per HIL period in both
    d = ha[:, 1:13] - hb[:, 1:13]
    assert np.abs(d).max() < 1e-2                                # rad/s, worst at the first step
    late = t > 0.1
    assert np.abs(d[late] - d[late][0]).max() < 1e-5             # no drift after the transient
    assert np.abs(ha[t > 0.05, 13:21] - hb[t > 0.05, 13:21]).max() < 10.0   # N


def test_a_brake_beyond_the_rig_adhesion_slides_at_coulomb_friction():
    """Macro-slip: a brake torque the contact cannot carry (2 r_w mu_rig N < |C|) locks the wheel
    on its spinning rollers, and the contact force saturates at Coulomb friction mu_rig N of the
    static wheel load (Polach k_A = 1: F -> mu N at large creep)."""
    v0, C = 40 / 3.6, -40e3                      # 2 r_w mu N = 2 * 0.445 * 0.3 * 88.3 kN = 23.6 kN m
    pl, hist = _run(v0, np.full(4, C), np.zeros(8), 0.5)          # rollers coasting (no motor torque)
    N = VEH.mass_kg * G_ACC / 8
    assert np.all(pl.omega_w < 0.05 * v0 / VEH.r_w_m)                # the wheels have (nearly) locked
    assert np.all(-pl.omega_r * RIG.r_r_m > 0.3 * v0)                # on rollers still turning
    assert np.all(pl.T_c <= RIG.mu_rig * N * (1 + 1e-9))
    assert np.all(pl.T_c > 0.9 * RIG.mu_rig * N)
