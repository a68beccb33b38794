"""Polach's creep-force law: Kalker's linear limit, saturation, falling friction, dry/wet sets."""

import math

import numpy as np
import pytest

from cdso_twin.contact.kalker import kalker_coefficients
from cdso_twin.contact.polach import POLACH_SETS, falling_friction, polach_force, polach_forces, polach_longitudinal

G = 82e9
A_SEMI, B_SEMI = 5.5e-3, 7.5e-3      # semi-axes (m), a in the rolling direction
Q = 100e3
C11, C22, C23, C33 = kalker_coefficients(A_SEMI / B_SEMI, 0.28)


def test_small_creepage_equals_kalker_linear_law():
    ab = A_SEMI * B_SEMI
    for xi in (1e-6, 1e-5):
        Fx, Fy = polach_forces(xi, 0.0, 0.0, Q, 0.3, G, A_SEMI, B_SEMI, C11, C22, C23, 1.0, 1.0)
        assert Fx == pytest.approx(G * ab * C11 * xi, rel=1e-2)
        assert Fy == 0.0
    eta, phi = 1e-5, 2e-4
    Fx, Fy = polach_forces(0.0, eta, phi, Q, 0.3, G, A_SEMI, B_SEMI, C11, C22, C23, 1.0, 1.0)
    assert Fy == pytest.approx(G * ab * (C22 * eta + math.sqrt(ab) * C23 * phi), rel=1e-2)
    # pure spin: the lateral spin force alone
    Fx, Fy = polach_forces(0.0, 0.0, phi, Q, 0.3, G, A_SEMI, B_SEMI, C11, C22, C23, 1.0, 1.0)
    assert Fy == pytest.approx(G * ab * math.sqrt(ab) * C23 * phi, rel=1e-2)
    # combined small creepages (Polach 1999): magnitude G ab sqrt((C11 xi)^2 + (C22 eta)^2),
    # direction along the creepage vector
    Fx, Fy = polach_forces(1e-6, 2e-6, 0.0, Q, 0.3, G, A_SEMI, B_SEMI, C11, C22, C23, 1.0, 1.0)
    assert math.hypot(Fx, Fy) == pytest.approx(G * ab * math.hypot(C11 * 1e-6, C22 * 2e-6), rel=1e-2)
    assert Fy / Fx == pytest.approx(2.0, rel=1e-12)
    # the existing longitudinal kernel agrees
    F, dF = polach_longitudinal(1e-5, Q, 0.3, G, ab, C11, 1.0, 1.0)
    assert F == pytest.approx(G * ab * C11 * 1e-5, rel=1e-2)
    assert dF == pytest.approx(G * ab * C11, rel=1e-2)


def test_2005_initial_slope_reduced_by_k_factors():
    ab = A_SEMI * B_SEMI
    s = POLACH_SETS["dry"]
    Fx, _ = polach_forces(1e-6, 0.0, 0.0, Q, 0.3, G, A_SEMI, B_SEMI, C11, C22, C23, s.k_A, s.k_S)
    assert Fx == pytest.approx(G * ab * C11 * 1e-6 * (s.k_A + s.k_S) / 2, rel=1e-2)


@pytest.mark.parametrize("kA,kS", [(1.0, 1.0), (1.0, 0.4), (0.3, 0.1)])
def test_saturation_at_mu(kA, kS):
    mu = 0.25
    Fx, Fy = polach_forces(20.0, 0.0, 0.0, Q, mu, G, A_SEMI, B_SEMI, C11, C22, C23, kA, kS)
    assert Fx == pytest.approx(mu * Q, rel=2e-3)
    Fx, Fy = polach_forces(10.0, 10.0, 0.0, Q, mu, G, A_SEMI, B_SEMI, C11, C22, C23, kA, kS)
    assert math.hypot(Fx, Fy) == pytest.approx(mu * Q, rel=2e-3)
    assert math.hypot(Fx, Fy) < mu * Q
    # never above mu Q, also with large spin
    for phi in (0.0, 1.0, 10.0):
        for xi in np.logspace(-5, 0, 30):
            Fx, Fy = polach_forces(xi, 0.3 * xi, phi, Q, mu, G, A_SEMI, B_SEMI, C11, C22, C23, kA, kS)
            assert math.hypot(Fx, Fy) <= mu * Q * (1 + 1e-12)


def test_falling_friction_branch_decreases_with_slip_speed():
    s = POLACH_SETS["dry"]
    w = np.linspace(0.0, 20.0, 201)
    mu = np.array([falling_friction(s.mu_0, s.A, s.B, x) for x in w])
    assert mu[0] == pytest.approx(s.mu_0) and np.all(np.diff(mu) < 0)
    assert mu[-1] == pytest.approx(s.mu_0 * (s.A + (1 - s.A) * math.exp(-s.B * 20.0)))
    # creep force beyond its peak falls with the slip speed w = xi V
    V = 20.0
    xi = np.linspace(0.002, 0.5, 400)
    F = np.array([polach_force(x, 0.0, 0.0, Q, G, A_SEMI, B_SEMI, V=V, params="dry")[0] for x in xi])
    i = int(np.argmax(F))
    assert 0 < i < len(xi) // 4
    assert np.all(np.diff(F[i:]) < 0)
    assert np.all(np.diff(F[:i + 1]) > 0)
    # at large creepage the force follows the falling friction mu(w) Q
    assert F[-1] / Q == pytest.approx(falling_friction(s.mu_0, s.A, s.B, xi[-1] * V), rel=1e-2)


def _adhesion_curve(name, V):
    xi = np.concatenate([np.logspace(-5, -2, 200), np.linspace(0.0101, 0.4, 400)])
    f = np.array([polach_force(x, 0.0, 0.0, Q, G, A_SEMI, B_SEMI, V=V, params=name)[0] for x in xi]) / Q
    return xi, f


def test_dry_and_wet_sets_expected_peaks():
    V = 40 / 3.6
    xd, fd = _adhesion_curve("dry", V)
    xw, fw = _adhesion_curve("wet", V)
    dry, wet = POLACH_SETS["dry"], POLACH_SETS["wet"]
    # the peak lies between the sliding limit mu_0 A and mu_0, well inside the curve
    for x, f, s in ((xd, fd, dry), (xw, fw, wet)):
        i = int(np.argmax(f))
        assert 0 < i < len(f) - 1
        assert s.mu_0 * s.A < f[i] < s.mu_0
        # at the peak the friction is the falling-friction value at that slip speed
        assert f[i] <= falling_friction(s.mu_0, s.A, s.B, x[i] * V) + 1e-12
    pd, pw = fd.max(), fw.max()
    assert 0.40 < pd < 0.55          # dry: near mu_0 = 0.55 (k_A = 1: steep rise, little loss)
    assert 0.15 < pw < 0.30          # wet: far below, reached at much larger creepage
    assert xd[np.argmax(fd)] < xw[np.argmax(fw)]
