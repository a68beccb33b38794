"""Wheel–roller geometry, static equilibrium and hot path == reference."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from cdso_twin.contact.hertz import hertz_from_load
from cdso_twin.contact.reference import ReferenceContact
from cdso_twin.contact.report import geometry_table, rigid_contact
from cdso_twin.contact.wheel_roller import D, DIAG_SIZE, NCONT, ND, WheelRollerPair, make_force_user_function

CASES = [dict(), dict(alpha=1 / 40), dict(alpha=0.0), dict(r_roller=math.inf),
         dict(r_wheel=0.625)]


@pytest.fixture(scope="module")
def pairs():
    return {i: (WheelRollerPair(side="left", **kw), WheelRollerPair(side="right", **kw))
            for i, kw in enumerate(CASES)}


@pytest.mark.parametrize("case", range(len(CASES)))
def test_centred_wheelset_symmetric_tread_contact(pairs, case):
    left, right = pairs[case]
    r0 = left.r_wheel
    z, roll, cl, cr = rigid_contact(left, right, 0.0)
    assert abs(roll) < 1e-12 and abs(z) < 1e-9
    L, R = cl[0], cr[0]
    # positions to 0.1 um: with 60E1 upright the tread contact is nearly conformal (B ~ 0.1 1/m),
    # so its location is ill-conditioned at the 1e-8 m level
    assert L["s_wheel"] == pytest.approx(R["s_wheel"], abs=1e-7)
    assert L["y"] == pytest.approx(-R["y"], abs=1e-7)
    assert L["contact_angle"] == pytest.approx(R["contact_angle"], abs=1e-6)
    assert L["rolling_radius"] == pytest.approx(R["rolling_radius"], abs=1e-8)
    # on the tread, near the nominal rolling radius
    assert abs(L["rolling_radius"] - r0) < 1e-3
    assert -10e-3 < L["s_wheel"] < 25e-3
    assert abs(math.degrees(L["contact_angle"])) < 5.0
    # the symmetric pressed-in wheelset: equal vertical, opposite lateral forces
    buf_l, buf_r = np.zeros(DIAG_SIZE), np.zeros(DIAG_SIZE)
    fl = left.evaluate([0, 0, -5e-5], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.0, out=buf_l)
    fr = right.evaluate([0, 0, -5e-5], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.0, out=buf_r)
    assert fl[2] > 1e4
    tol = 1e-4 if case == 2 else 1e-9       # the nearly conformal upright case, see above
    assert fl[2] == pytest.approx(fr[2], rel=tol)
    assert fl[1] == pytest.approx(-fr[1], rel=tol, abs=1e-6 * fl[2])


@pytest.mark.parametrize("case", [0, 3])
def test_rolling_radius_difference_and_flange_contact(pairs, case):
    left, right = pairs[case]
    shifts = np.arange(0.0, 10.01e-3, 0.25e-3)
    rows = geometry_table(left, right, shifts)
    rrd = np.array([r["rrd_mm"] for r in rows])
    gam = np.array([r["gamma_left_deg"] for r in rows])
    flange = np.nonzero(gam > 60.0)[0]
    assert flange.size > 0, "no flange contact up to 10 mm"
    i_f = flange[0]
    # flangeway clearance of S1002 on 60E1: a few mm
    assert 4e-3 < shifts[i_f] < 9e-3
    assert rows[i_f]["s_left_mm"] < -35.0                     # on the flange flank
    # rolling-radius difference grows with the shift up to (and jumps at) flange contact
    assert rrd[0] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.diff(rrd[:i_f + 1]) > 0)
    assert rrd[i_f] > 10.0 and rrd[i_f] > 2.0 * rrd[i_f - 1] > 0     # jump onto the flange (mm)
    # antisymmetric for the opposite shift
    back = geometry_table(left, right, -shifts[1:i_f:4])
    assert np.allclose([r["rrd_mm"] for r in back], -rrd[1:i_f:4], rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("case", [0, 3])
def test_rolling_direction_curvature(pairs, case):
    left, _ = pairs[case]
    c = left.contacts([0, 0, -1e-5], [0, 0, 0])[0]
    k = 1 / c["rolling_radius"] + (0.0 if math.isinf(left.r_roller) else 1 / left.r_roller)
    assert 2 * c["A"] == pytest.approx(k, rel=2e-3)           # 1/r_w + 1/r_r on a roller


@pytest.mark.parametrize("case", [0, 3])
def test_static_equilibrium_at_hertz_deflection(pairs, case):
    left, _ = pairs[case]
    W = 100e3                                             # wheel load (N)
    buf = np.zeros(DIAG_SIZE)

    def fz(z, zdot=0.0):
        return left.evaluate([0, 0, z], [0, 0, 0], [0, 0, zdot], [0, 0, 0], 0.0, out=buf)[2]

    z_eq = brentq(lambda z: fz(z) - W, -1e-3, -1e-8, xtol=1e-16)
    fz(z_eq)
    N, delta, A, B = buf[D["N"]], buf[D["delta"]], buf[D["A"]], buf[D["B"]]
    nz = buf[D["nz"]]
    assert N * nz == pytest.approx(W, rel=1e-6)
    h = hertz_from_load(N, A, B, left.params[13])
    assert delta == pytest.approx(h.delta, rel=1e-9)
    assert -z_eq == pytest.approx(h.delta / nz, rel=5e-3)   # vertical deflection ~ Hertz approach

    # dynamics: half a wheelset (650 kg) dropped onto the roller with contact damping settles there
    from scipy.integrate import solve_ivp
    m = 650.0
    k_eff = 1.5 * W / h.delta
    c = 2 * 0.5 * math.sqrt(k_eff * m)
    pair = WheelRollerPair(side="left", r_roller=left.r_roller, alpha=left.alpha, damping=c)

    def rhs(t, x):
        f = pair.evaluate([0, 0, x[0]], [0, 0, 0], [0, 0, x[1]], [0, 0, 0], 0.0)[2]
        return [x[1], (f - W) / m]

    sol = solve_ivp(rhs, (0.0, 0.08), [0.0, 0.0], method="LSODA", rtol=1e-9, atol=1e-13)
    assert sol.success
    assert sol.y[0, -1] == pytest.approx(z_eq, rel=1e-4)
    assert abs(sol.y[1, -1]) < 1e-5


def _random_state(rng, side, rail):
    yaw, roll, spin = rng.uniform(-0.03, 0.03), rng.uniform(-1e-4, 1e-4), rng.uniform(-math.pi, math.pi)
    rv = Rotation.from_euler("ZXY", [yaw, roll, spin]).as_rotvec()
    pos = [rng.uniform(-2e-3, 2e-3), rng.uniform(-8e-3, 8e-3), rng.uniform(-1.2e-4, -1e-5)]
    V = rng.uniform(1.0, 30.0)
    vel = [V if rail else rng.uniform(-0.05, 0.05), rng.uniform(-0.2, 0.2), rng.uniform(-0.01, 0.01)]
    wb = [rng.uniform(-0.05, 0.05), V / 0.445 * (1 + rng.uniform(-0.1, 0.1)), rng.uniform(-0.3, 0.3)]
    om = 0.0 if rail else -V / 0.725
    return pos, rv, vel, wb, om


@pytest.mark.parametrize("zone", [(14.0, 18.0), None], ids=["flange-strips", "points-only"])
@pytest.mark.parametrize("side,r_roller,friction", [("left", 0.725, "dry"), ("right", 0.725, "wet"),
                                                    ("left", math.inf, "dry"), ("right", math.inf, "wet")])
def test_hot_path_equals_reference(side, r_roller, friction, zone):
    """The hot path against the reference (:mod:`cdso_twin.contact.reference`), in random states
    that include deep flange contacts: with the flange zone's strips (the default) and with Hertz
    points everywhere (``flange_zone_deg=None``)."""
    pair = WheelRollerPair(side=side, r_roller=r_roller, friction=friction, damping=2e4, flange_zone_deg=zone)
    ref = ReferenceContact(pair)
    rng = np.random.default_rng(7 if side == "left" else 8)
    n_contacts = n_strips = 0
    for _ in range(8):
        pos, rv, vel, wb, om = _random_state(rng, side, math.isinf(r_roller))
        buf = np.zeros(DIAG_SIZE)
        hot = pair.evaluate(pos, rv, vel, wb, om, out=buf)
        slow, cts = ref.forces(pos, rv, vel, wb, om)
        points = [c for c in cts if not c.get("strip")]
        strips = [c for c in cts if c.get("strip")]
        blocks = [buf[k * ND] for k in range(NCONT)]
        assert blocks[:len(points)] == [1.0] * len(points)             # the points first, then strips
        assert set(blocks[len(points):]) <= {0.0, 2.0}
        n_contacts += len(points)
        n_strips += len(strips)
        scale = max(np.max(np.abs(slow)), 1e-300)
        assert np.max(np.abs(hot - slow)) <= 1e-9 * scale, (pos, rv)
        for k, c in enumerate(points):
            assert buf[k * ND + D["N"]] == pytest.approx(c["N"], rel=1e-9)
            assert buf[k * ND + D["xi"]] == pytest.approx(c["xi"], rel=1e-9, abs=1e-12)
        N_blocks = sum(buf[k * ND + D["N"]] for k in range(NCONT) if buf[k * ND] == 2.0)
        assert N_blocks == pytest.approx(sum(c["N"] for c in strips), rel=1e-9, abs=1e-9)
    assert n_contacts >= 6
    if zone is None:
        assert n_strips == 0
    elif (side, r_roller) in (("right", 0.725), ("left", math.inf)):
        assert n_strips > 30                            # these seeds put wheels on their flanges


def test_force_user_function_interface():
    pair = WheelRollerPair(side="left")
    ref = (0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    diag = np.zeros(DIAG_SIZE)
    fuf = make_force_user_function(pair, reference=ref, diagnostics=diag)
    q = [-0.01, 0.001, -5e-5, 0.0, 0.3, 0.0, 1.0]              # displacements (lists, as from Exudyn)
    q_t = [0.0, 0.0, 0.0, 0.0, 20.0 / 0.445, 0.0, -20.0 * 1.01 / 0.725]
    f = fuf(None, 0.0, 0, q, q_t)
    assert isinstance(f, list) and len(f) == 7
    g = pair.evaluate([0.0, 0.001, -5e-5], [0.0, 0.3, 0.0], [0, 0, 0], [0, 20 / 0.445, 0], q_t[6])
    assert np.allclose(f, g, rtol=1e-14, atol=0)
    # roller faster than the wheel (traction on the wheel, braking on the roller):
    assert diag[D["xi"]] > 0                       # creepage positive: wheel slower than the roller
    assert f[4] > 0 and f[6] > 0                  # wheel spun up about +y, roller held back (omega < 0)
    assert diag[D["N"]] > 0 and diag[D["T_long"]] < 0


@pytest.mark.parametrize("r_roller,yaw", [(0.725, 0.0), (0.725, 0.02), (0.725, -0.03), (math.inf, -0.02),
                                        (math.inf, 0.03)])
def test_flange_contact_onset_found_like_the_reference(r_roller, yaw):
    """Sweep the shift through the onset of flange contact: the scan must not miss a shallow
    flange contact (sharply curved, asymmetric gap) that the fine reference search finds."""
    pair = WheelRollerPair(side="left", r_roller=r_roller)
    ref = ReferenceContact(pair)
    rv = Rotation.from_euler("Z", yaw).as_rotvec()
    flange_seen = 0
    for y in np.arange(6.0e-3, 7.6e-3, 0.1e-3):
        pos = [0.0, y, -3e-5]
        hot = pair.contacts(pos, rv)
        slow = ref.contacts(pos, rv)
        assert len(hot) == len(slow), y
        for h, s in zip(hot, slow):
            assert h["u"] == pytest.approx(s["u"], abs=1e-9)
            assert h["gap"] == pytest.approx(s["gap"], rel=1e-7, abs=1e-13)
        flange_seen += any(abs(c["contact_angle"]) > math.radians(60) for c in hot)
    assert flange_seen >= 3


def _walk(pair, poses):
    """Forces of wheel_roller_kernel and of its warm-started variant along a pose sequence."""
    from cdso_twin.contact.wheel_roller import NCACHE, wheel_roller_kernel, wheel_roller_kernel_cached
    P, WT, RT, KT = pair.params, pair.wheel_table, pair.roller_table, pair.kalker
    cache = np.zeros(NCACHE)
    b1, b2 = np.zeros(DIAG_SIZE), np.zeros(DIAG_SIZE)
    rail = math.isinf(pair.r_roller)
    V = 20.0
    om = 0.0 if rail else -V / 0.725
    vel = [V if rail else 0.0, 0.01, 0.0]
    out = []
    for y, z, yaw, roll, spin in poses:
        rv = Rotation.from_euler("ZXY", [yaw, roll, spin]).as_rotvec()
        args = (0.0, y, z, *rv, *vel, 0.0, V / 0.445, 0.0, 0.0, om, P, WT, RT, KT)
        f1 = np.array(wheel_roller_kernel(*args, b1))
        f2 = np.array(wheel_roller_kernel_cached(*args, b2, cache))
        out.append((f1, f2, abs(b1[D["contact_angle"]]) > 0.8 or abs(b1[ND + D["contact_angle"]]) > 0.8,
                    abs(b2[D["contact_angle"]]) > 0.8 or abs(b2[ND + D["contact_angle"]]) > 0.8))
    return out


@pytest.mark.parametrize("r_roller", [0.725, math.inf])
def test_warm_started_detection_in_running(r_roller):
    """The warm start (as the 3D rig uses it) equals the full detection to 1e-9 in running:
    solver-sized steps of a wheelset hunting gently (+-1.5 mm, +-1 mrad yaw) on the tread."""
    pair = WheelRollerPair(side="left", r_roller=r_roller)
    k = np.arange(3000)
    poses = np.c_[1.5e-3 * np.sin(2e-3 * k), -1e-4 + 1e-5 * np.sin(0.05 * k), 1e-3 * np.sin(2e-3 * k + 1),
                  1e-5 * np.cos(0.03 * k), 0.01 * k]
    for f1, f2, _, _ in _walk(pair, poses):
        np.testing.assert_allclose(f2, f1, rtol=1e-9, atol=1e-9 * np.max(np.abs(f1)) + 1e-6)


@pytest.mark.parametrize("r_roller", [0.725, math.inf])
def test_warm_started_detection_onto_the_flange(r_roller):
    """A lateral walk onto the flange: the warm start may see a new tread minimum a few calls
    late (where the gap is almost flat, a second minimum forms between two scans), but near the
    flange it scans at every call, so the flange contact appears at the same call."""
    pair = WheelRollerPair(side="left", r_roller=r_roller)
    k = np.arange(1500)
    poses = np.c_[np.linspace(0.0, 9e-3, k.size), -1e-4 + 2e-5 * np.sin(0.05 * k), 5e-3 * np.sin(0.01 * k),
                  1e-5 * np.cos(0.03 * k), 0.4 * k]
    res = _walk(pair, poses)
    differ = [not np.allclose(f2, f1, rtol=1e-9, atol=1e-9 * np.max(np.abs(f1)) + 1e-6) for f1, f2, _, _ in res]
    fl1 = [r[2] for r in res]
    fl2 = [r[3] for r in res]
    assert sum(fl1) > 100                                        # the walk reached the flange
    assert fl1 == fl2                                            # flange contact at the same calls
    assert sum(differ) < 0.03 * len(res)
