"""Hertz (check point, circular limit, hot-path form) and Kalker's coefficients."""


import numpy as np
import pytest

from cdso_twin.contact.hertz import (
    effective_modulus,
    elliptic_ke,
    hertz_circular,
    hertz_from_load,
    hertz_from_penetration,
)
from cdso_twin.contact.kalker import KALKER_G, KALKER_NU025, kalker_coefficients, kalker_lookup, kalker_table

E_STAR = effective_modulus(82e9, 0.28)


def test_hertz_check_point_of_the_decisions_page():
    # N = 106.7 kN, A = 0.8e-3 1/mm, B = 0.2814e-3 1/mm, G = 82 GPa, nu = 0.28
    h = hertz_from_load(106.7e3, 0.8, 0.2814, E_STAR)
    assert h.a == pytest.approx(6.304e-3, rel=5e-3)
    assert h.b == pytest.approx(12.61e-3, rel=5e-3)
    assert h.p0 == pytest.approx(641e6, rel=5e-3)
    fast = hertz_from_penetration(h.delta, 0.8, 0.2814, E_STAR)
    assert fast[0] == pytest.approx(106.7e3, rel=1e-12)
    assert fast[1] == pytest.approx(h.a, rel=1e-12)
    assert fast[2] == pytest.approx(h.b, rel=1e-12)
    assert fast[3] == pytest.approx(h.p0, rel=1e-12)


def test_circular_limit_closed_form():
    R = 0.3
    c = hertz_circular(80e3, R, E_STAR)
    assert c.a == pytest.approx((3 * 80e3 * R / (4 * E_STAR)) ** (1 / 3), rel=1e-14)
    for eps in (0.0, 1e-9, 1e-6):
        h = hertz_from_load(80e3, 1 / (2 * R), (1 + eps) / (2 * R), E_STAR)
        assert h.a == pytest.approx(c.a, rel=1e-5)
        assert h.b == pytest.approx(c.b, rel=1e-5)
        assert h.delta == pytest.approx(c.delta, rel=1e-5)
        assert h.p0 == pytest.approx(c.p0, rel=1e-5)
        f = hertz_from_penetration(c.delta, 1 / (2 * R), (1 + eps) / (2 * R), E_STAR)
        assert f[0] == pytest.approx(80e3, rel=1e-5)


@pytest.mark.parametrize("ratio", [1.0 + 1e-7, 1.3, 3.0, 20.0, 300.0, 0.5, 0.01])
def test_hot_path_hertz_equals_exact(ratio):
    A, N = 2.0, 75e3
    h = hertz_from_load(N, A, A * ratio, E_STAR)
    Nf, a, b, p0 = hertz_from_penetration(h.delta, A, A * ratio, E_STAR)
    assert Nf == pytest.approx(N, rel=1e-10)
    assert a == pytest.approx(h.a, rel=1e-10) and b == pytest.approx(h.b, rel=1e-10)
    # the larger curvature sum has the shorter semi-axis
    assert (a < b) == (A > A * ratio)


def test_hertz_scales_with_load():
    h1 = hertz_from_load(50e3, 1.8, 0.4, E_STAR)
    h2 = hertz_from_load(400e3, 1.8, 0.4, E_STAR)
    assert h2.a / h1.a == pytest.approx(2.0, rel=1e-10)           # a ~ N^(1/3)
    assert h2.delta / h1.delta == pytest.approx(4.0, rel=1e-10)   # delta ~ N^(2/3)


def test_agm_elliptic_integrals():
    from scipy.special import ellipe, ellipkm1
    for kp in (1.0, 0.9, 0.3, 1e-2, 1e-5):
        K, E = elliptic_ke(kp)
        assert K == pytest.approx(ellipkm1(kp * kp), rel=1e-13)   # K(m), m = 1 - kp^2 without rounding
        assert E == pytest.approx(ellipe(1 - kp * kp), rel=1e-13)


def test_kalker_table_points_reproduced():
    for i, g in enumerate(KALKER_G):
        c = kalker_coefficients(g, 0.25)
        for k, name in enumerate(("C11", "C22", "C23", "C33")):
            assert c[k] == pytest.approx(KALKER_NU025[name][i], rel=1e-12)
            assert kalker_lookup(kalker_table(0.25), g)[k] == pytest.approx(KALKER_NU025[name][i], rel=1e-12)
    # spot values of docs/decisions.md#kalker
    assert kalker_coefficients(0.5, 0.25) == pytest.approx((3.62, 3.01, 0.929, 1.93))
    assert kalker_coefficients(1 / 0.2, 0.25) == pytest.approx((7.78, 8.14, 6.63, 0.601))


def test_kalker_interpolation_monotone():
    g = np.concatenate([np.linspace(0.1, 1.0, 400), 1.0 / np.linspace(0.999, 0.1, 400)])
    C11, C22, C23, C33 = kalker_coefficients(g, 0.25)
    assert np.all(np.diff(C11) >= 0) and np.all(np.diff(C22) >= 0) and np.all(np.diff(C23) >= 0)
    assert np.all(np.diff(C33) <= 0)
    # between two table points the value stays between them
    c = kalker_coefficients(0.45, 0.25)
    assert 3.53 < c[0] < 3.62 and 1.93 < c[3] < 2.32
    hot = np.array([kalker_lookup(kalker_table(0.25), x) for x in g])
    assert np.allclose(hot[:, 0], C11, rtol=1e-12) and np.allclose(hot[:, 3], C33, rtol=1e-12)


def test_kalker_poisson_interpolation():
    assert kalker_coefficients(1.0, 0.0)[0] == pytest.approx(kalker_coefficients(1.0, 0.0)[1])  # C11 = C22 at nu = 0
    c25, c50, c28 = (kalker_coefficients(0.7, nu) for nu in (0.25, 0.5, 0.28))
    for k in range(4):
        assert c28[k] == pytest.approx(c25[k] + 0.12 * (c50[k] - c25[k]), rel=1e-12)
    with pytest.raises(ValueError):
        kalker_table(0.6)
