"""Sliding-mode controller (Eqs. 5-8) and the torque estimator (Eqs. 9-10)."""

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import shipped_set

from cdso_twin.controller import RollerControllers, discontinuous_characteristic
from cdso_twin.estimator import RigSensors, TorqueEstimator
from cdso_twin.rig import motor_torque_limit

J_w, J, R, r = 160.0, 905.0, 0.725, 0.445


def test_discontinuous_characteristic():
    d, s = 0.03, 10.0
    assert discontinuous_characteristic(0.02, d, s) == 0.0                  # dead zone
    assert discontinuous_characteristic(0.08, d, s) == pytest.approx(0.5)   # ramp
    assert discontinuous_characteristic(-0.08, d, s) == pytest.approx(-0.5)
    assert discontinuous_characteristic(1.0, d, s) == 1.0                   # saturated
    assert discontinuous_characteristic(-1.0, d, s) == -1.0


def test_motor_envelope():
    assert motor_torque_limit(30.0, 38500, 100, 141) == 38500
    assert motor_torque_limit(-120.0, 38500, 100, 141) == pytest.approx(38500 * 100 / 120)
    assert motor_torque_limit(150.0, 38500, 100, 141) == 0.0


def test_continuous_part_makes_the_rig_wheel_follow_the_virtual_one():
    """Rigid wheel-roller pair: with u from Eq. 6 the rig wheel has the virtual acceleration."""
    ctrl = RollerControllers(replace(shipped_set("controller"), k_Nm=0.0), J_w, J, R, r, 1e9, 1e9, 2e9)
    C_s, T_sim = -12e3, 0.08 * 176.6e3
    omega = np.full(4, 40.0)
    ctrl.update(np.full(4, T_sim), omega, np.full(8, 40.0), np.full(4, C_s), np.full(8, -25.0))
    u = ctrl.u[0]
    # half wheelset on one roller, no slip: J_B domega_w/dt = C_s/2 - u r/R
    J_B = J_w / 2 + J * (r / R) ** 2
    rig_acc = (C_s / 2 - u * r / R) / J_B
    virtual_acc = (C_s + T_sim * r) / J_w
    assert rig_acc == pytest.approx(virtual_acc, rel=1e-12)


def test_discontinuous_part_pushes_towards_the_virtual_speed():
    ctrl = RollerControllers(replace(shipped_set("controller"), continuous_part=False), J_w, J, R, r, 38500, 100, 141)
    # rig wheel faster than the virtual one: positive u (decelerates the wheel)
    ctrl.update(np.zeros(4), np.full(4, 40.0), np.full(8, 40.5), np.zeros(4), np.full(8, -25.0))
    assert np.all(ctrl.u == pytest.approx(2e4))
    ctrl.update(np.zeros(4), np.full(4, 40.0), np.full(8, 39.5), np.zeros(4), np.full(8, -25.0))
    assert np.all(ctrl.u == pytest.approx(-2e4))
    ctrl.update(np.zeros(4), np.full(4, 40.0), np.full(8, 40.01), np.zeros(4), np.full(8, -25.0))
    assert np.all(ctrl.u == 0.0)


def test_estimator_recovers_the_torque_of_a_known_motion():
    """Roller decelerating at a constant rate under a known contact force: C_hat = J_w dw/dt - T r."""
    dt = 2e-4
    sens = RigSensors(replace(shipped_set("rig").sensors, encoder_bits=24, load_cell_noise_N=0.0), seed=1)
    est = TorqueEstimator(shipped_set("estimator"), R, r, J_w, dt)
    omega_r0, alpha_r = -30.0, 20.0                       # rad/s, rad/s^2 (roller slows down)
    T_c = 8000.0
    theta = lambda t: omega_r0 * t + 0.5 * alpha_r * t * t
    sens.sample(np.full(8, theta(-dt)), np.full(8, T_c), np.full(8, 88e3))
    est.reset(sens.theta, np.full(8, omega_r0 - alpha_r * dt))
    for k in range(2000):
        sens.sample(np.full(8, theta(k * dt)), np.full(8, T_c), np.full(8, 88e3))
        est.update(sens.theta, sens.T_mis, sens.N_mis)
    domega_w = -(R / r) * alpha_r
    C_expected = 2 * (J_w / 2 * domega_w - T_c * r)
    assert est.C_hat_s.mean() == pytest.approx(C_expected, rel=0.01)
    assert est.omega_hat_w[0] == pytest.approx(-(R / r) * (omega_r0 + alpha_r * 1999 * dt), rel=1e-3)
    assert est.mu_est[0] == pytest.approx(T_c / 88e3)


def test_encoder_is_absolute_and_quantised():
    sens = RigSensors(replace(shipped_set("rig").sensors, encoder_bits=10, load_cell_noise_N=0.0), seed=0)
    q = 2 * math.pi / 1024
    sens.sample(np.full(8, 7.0), np.zeros(8), np.zeros(8))
    assert sens.theta[0] == pytest.approx(math.floor((7.0 - 2 * math.pi) / q) * q)


def test_load_cell_noise_is_seeded():
    a = RigSensors(replace(shipped_set("rig").sensors, load_cell_noise_N=50.0), seed=3)
    b = RigSensors(replace(shipped_set("rig").sensors, load_cell_noise_N=50.0), seed=3)
    c = RigSensors(replace(shipped_set("rig").sensors, load_cell_noise_N=50.0), seed=4)
    xs = []
    for s in (a, b, c):
        s.sample(np.zeros(8), np.zeros(8), np.zeros(8))
        xs.append(s.T_mis.copy())
    np.testing.assert_array_equal(xs[0], xs[1])
    assert not np.array_equal(xs[0], xs[2])
    assert 5.0 < np.std(xs[0]) < 200.0
