"""The contact package's module split: names, array layouts, rotation helper."""

import numpy as np
from scipy.spatial.transform import Rotation

from cdso_twin.contact import detection, kernel, layout
from cdso_twin.contact.frames import rotation_matrix


def test_public_names_still_importable_from_wheel_roller():
    from cdso_twin.contact.wheel_roller import (  # noqa: F401
        D,
        DAMPING_RAMP,
        DIAG_NAMES,
        DIAG_SIZE,
        I_ESTAR,
        NCACHE,
        NCONT,
        ND,
        WheelRollerPair,
        contact_points,
        contact_points_cached,
        generalized_forces,
        make_force_user_function,
        tread_free_play,
        wheel_roller_kernel,
        wheel_roller_kernel_cached,
    )
    assert (ND, NCONT, DIAG_SIZE, NCACHE) == (33, 4, 132, 27)
    assert I_ESTAR == 13 and D["delta"] == 13


def test_named_indices_match_the_name_tables():
    for name, i in layout.D.items():
        const = "D_" + {"a": "SEMI_A", "b": "SEMI_B", "A": "CURV_A", "B": "CURV_B"}.get(name, name.upper())
        assert getattr(layout, const) == i, name
    assert detection.NCAND * detection.L_SIZE <= layout.ND
    assert detection.C_U_SCAN + detection.NCAND == detection.C_ZLO       # then the flange zone's u-range
    assert detection.C_ZHI + 1 == detection.NCACHE
    assert kernel.NQ == 7


def test_rotation_matrix_is_exp_of_the_rotation_vector():
    rng = np.random.default_rng(3)
    for rv in [np.zeros(3), np.array([1e-8, -2e-8, 3e-9])] + [rng.normal(size=3) for _ in range(5)]:
        R = np.array(rotation_matrix(*rv)).reshape(3, 3)
        assert np.allclose(R, Rotation.from_rotvec(rv).as_matrix(), atol=1e-14)


def test_generalized_forces_array_form_equals_the_user_function():
    """The array form (an ObjectGenericODE2 over [wheelset, roller]) gives the user function's
    7 generalized forces, reference coordinates added."""
    import numpy as np

    from cdso_twin.contact.profiles import rail_60e1, wheel_s1002
    from cdso_twin.contact.wheel_roller import DIAG_SIZE, WheelRollerPair, generalized_forces, make_force_user_function
    pair = WheelRollerPair(side="left", r_wheel=0.445, r_roller=0.725, alpha=1 / 20, wheel_profile=wheel_s1002(),
                           roller_profile=rail_60e1(1 / 20, "left"), origin=(0.0, 0.0, 0.445))
    ref = np.array([0.0, 0.0, 0.445, 0.0, 0.3, 0.0, 0.1])
    q = np.array([1e-4, 2e-4, -1.3e-4, 0.0, 0.0, -2e-3, 0.0])
    q_t = np.array([22.0, 0.01, 0.0, 0.0, 49.0, 0.0, -30.2])
    gf = generalized_forces(q, q_t, ref, pair.params, pair.wheel_table, pair.roller_table, pair.kalker,
                            np.zeros(DIAG_SIZE), np.zeros(7))
    uf = make_force_user_function(pair, reference=tuple(ref))(None, 0.0, 0, list(q), list(q_t))
    assert np.any(gf != 0.0)
    np.testing.assert_array_equal(gf, np.array(uf))
