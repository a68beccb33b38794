"""The flange zone's strips (cdso_twin.contact.strips, issue 8): Hertz and Kalker on a parabolic gap,
continuity through the flange root, the tread unchanged, the zone's bounds and diagnostics."""

import math

import numpy as np
import pytest

from cdso_twin.contact.detection import C_ZHI, C_ZLO
from cdso_twin.contact.profiles import Profile, ProfileError, wheel_s1002
from cdso_twin.contact.wheel_roller import (
    D,
    DIAG_SIZE,
    NCACHE,
    NCONT,
    ND,
    WheelRollerPair,
    detect_contacts,
    flange_zone_bounds,
)
from cdso_twin.contact.zone import I_ZH, I_ZS0, I_ZS1

V = 20.0


def _synthetic(Rc, zone, **kw):
    """A cylindrical wheel (r 0.625 m) on a straight rail crowned with radius Rc: the gap across
    the patch is exactly parabolic and the rolling radius the same over it. ``zone``: strips over
    the whole wheel (True) or Hertz points (False)."""
    s = np.linspace(-0.065, 0.06, 1251)
    wheel = Profile(s, 1e-9 * s, kind="wheel", name="cylinder")
    y = np.linspace(-0.035, 0.035, 701)
    rail = Profile(y, -y ** 2 / (2 * Rc), kind="rail", name=f"crown R{Rc}")
    pair = WheelRollerPair(side="left", r_wheel=0.625, r_roller=math.inf, wheel_profile=wheel, roller_profile=rail,
                           mu=0.3, tangential_law="fastsim", flange_zone_deg=None, **kw)
    if zone:
        pair.params[[I_ZS0, I_ZS1, I_ZH]] = 0.08, 0.07, 1e-4        # lambda = 1 over the whole wheel
    return pair


def _eval(pair, dz, xi=0.0, vz=0.0):
    b = np.zeros(DIAG_SIZE)
    f = pair.evaluate([0.0, 0.0, dz], [0.0, 0.0, 0.0], [V, 0.0, vz], [0.0, V / 0.625 * (1.0 + xi), 0.0], 0.0, out=b)
    return f, b


@pytest.mark.parametrize("Rc", [0.08, 0.3, 1.0])          # a/b = 3.8, 1.6, 0.73
@pytest.mark.parametrize("dz", [-5e-5, -1.3e-4])
def test_strips_of_a_parabolic_gap_carry_hertz_and_kalker(Rc, dz):
    pts, stp = _synthetic(Rc, False), _synthetic(Rc, True)
    _, bp = _eval(pts, dz)
    _, bs = _eval(stp, dz)
    assert bs[D["active"]] == 2.0 and bp[D["active"]] == 1.0          # one strip block, one point
    assert bs[D["N"]] == pytest.approx(bp[D["N"]], rel=5e-4)          # Hertz: int c delta = K delta0^1.5
    # linear creep: the slope of T over the creepage equals the point's FASTSIM = Kalker's G a b C11
    slope = {}
    for name, pair in (("points", pts), ("strips", stp)):
        t0 = _eval(pair, dz, 0.0)[1][D["T_long"]]
        t1 = _eval(pair, dz, 1e-5)[1][D["T_long"]]
        slope[name] = (t1 - t0) / 1e-5
    assert slope["strips"] == pytest.approx(slope["points"], rel=0.015)
    # full slip: mu N, strip by strip (to 1e-5: off the middle a strip's normal tilts across the
    # crown, so it spins a little, and its traction turns along it)
    _, bs = _eval(stp, dz, 0.1)
    assert math.hypot(bs[D["T_long"]], bs[D["T_lat"]]) == pytest.approx(0.3 * bs[D["N"]], rel=1e-5)


@pytest.mark.parametrize("Rc", [0.08, 0.3, 1.0])
@pytest.mark.parametrize("dz", [-5e-5, -1.3e-4])
def test_strips_of_a_parabolic_gap_carry_kalkers_spin_force(Rc, dz):
    """The spin's lateral force (Kalker's C23): the strips' slope over the spin equals the point's
    FASTSIM within 1 % (measured 0.66-0.87 %): the spin marched along each strip, L3 scaled by
    kappa3 = 32 w / (9 pi b)."""
    slope = {}
    for name, pair in (("points", _synthetic(Rc, False)), ("strips", _synthetic(Rc, True))):
        T = []
        for wz in (0.0, 0.02):                    # spin phi = wz / V about the contact normal
            b = np.zeros(DIAG_SIZE)
            pair.evaluate([0.0, 0.0, dz], [0.0, 0.0, 0.0], [V, 0.0, 0.0], [0.0, V / 0.625, wz], 0.0, out=b)
            T.append(b[D["T_lat"]])
        slope[name] = (T[1] - T[0]) / (0.02 / V)
    assert slope["points"] < 0.0
    assert slope["strips"] == pytest.approx(slope["points"], rel=0.01)


def _damping(pair, dz):
    return (_eval(pair, dz, vz=-1e-3)[1][D["N"]] - _eval(pair, dz)[1][D["N"]]) / 1e-3   # closing at 1 mm/s


def test_strip_damping_is_the_pairs_damping_less_the_faded_edges():
    """The strips share the pair's normal damping D by sqrt(B) ds / (pi sqrt(delta)), which sums to 1
    over an isolated contact; the damping ramp (the first 10 um of approach) fades the strips at the
    patch's edges, where that share is largest: 0.80 of D at 50 um approach, 0.88 at 130 um, 0.94
    at 0.5 mm. The point carries D exactly."""
    D_damp = 2e5
    assert _damping(_synthetic(0.3, False, damping=D_damp), -1.3e-4) == pytest.approx(D_damp, rel=1e-6)
    stp = _synthetic(0.3, True, damping=D_damp)
    shares = [_damping(stp, dz) / D_damp for dz in (-5e-5, -1.3e-4, -5e-4)]
    assert shares == pytest.approx([0.80, 0.88, 0.94], abs=0.01)


def _sweep(zone, ys):
    pair = WheelRollerPair(side="left", r_wheel=0.625, r_roller=0.725, mu=0.3, flange_zone_deg=zone)
    return np.array([pair.evaluate([0.0, y, -1.0e-4], [0, 0, 0], [0, 0, 0], [0, V / 0.625, 0], -V / 0.725,
                                   out=np.zeros(DIAG_SIZE))[:3] for y in ys])


def test_forces_are_continuous_up_the_flange():
    """A level wheelset pressed 0.1 mm and moved sideways from the tread up the flange to the gauge
    corner, in 0.2 um steps: with Hertz points a contact appears at the gauge corner with 340 kN in
    one step (docs/contact.md, "Flange contact"); with the strips no step changes the force by more
    than 1 kN, and halving the step halves the largest change (a slope, not a jump)."""
    ys = np.arange(5.8e-3, 6.8e-3, 0.2e-6)
    jump_points = np.abs(np.diff(_sweep(None, ys), axis=0)).max()
    assert jump_points > 1e5
    F = _sweep((14.0, 18.0), ys)
    d = np.abs(np.diff(F, axis=0)).max(axis=1)
    assert d.max() < 1.0e3
    assert np.abs(F[:, 1]).max() > 3e5                                # it did get onto the flange
    k = int(np.argmax(d))
    fine = _sweep((14.0, 18.0), ys[k] + np.arange(3) * 0.1e-6)
    assert np.abs(np.diff(fine, axis=0)).max() == pytest.approx(d[k] / 2, rel=0.2)


@pytest.mark.parametrize("y", [-3e-3, 0.0, 2e-3, 4e-3])
@pytest.mark.parametrize("r_roller", [0.725, math.inf])
def test_tread_contact_is_unchanged_by_the_zone(y, r_roller):
    """On the tread the strips carry nothing: the forces equal the points-only model's bit for bit."""
    kw = dict(side="left", r_wheel=0.625, r_roller=r_roller, mu=0.3)
    a, b = WheelRollerPair(**kw), WheelRollerPair(**kw, flange_zone_deg=None)
    om = 0.0 if math.isinf(r_roller) else -V / 0.725
    vel = [V, 0.0, 0.0] if math.isinf(r_roller) else [0.0, 0.0, 0.0]
    for z in (-1e-4, -1.6e-4):
        fa = a.evaluate([0.0, y, z], [0.0, 0.002, 0.0], vel, [0.01, V / 0.625 * 1.001, 0.02], om)
        fb = b.evaluate([0.0, y, z], [0.0, 0.002, 0.0], vel, [0.01, V / 0.625 * 1.001, 0.02], om)
        assert np.array_equal(fa, fb)


def test_the_centred_wheel_does_not_arm_the_strips():
    """Running centred, the flange zone is more than ZONE_ARM open: the warm start's scan leaves the
    strips' u-range empty (no cost in the nominal test); at 5 mm it is armed."""
    pair = WheelRollerPair(side="left", r_wheel=0.625, r_roller=0.725, mu=0.3)
    for y, armed in ((0.0, False), (5e-3, True)):
        cache = np.zeros(NCACHE)
        detect_contacts(0.0, y, -1.3e-4, 0.0, 0.0, 0.0, pair.params, pair.wheel_table, pair.roller_table, 0.0,
                        np.zeros(DIAG_SIZE), cache)
        assert (cache[C_ZLO] <= cache[C_ZHI]) == armed


def test_flange_zone_bounds_of_s1002():
    s0, s1 = flange_zone_bounds(wheel_s1002(), 14.0, 18.0)
    assert s0 == pytest.approx(-26.36e-3, abs=0.02e-3) and s1 == pytest.approx(-29.03e-3, abs=0.02e-3)
    p = WheelRollerPair(side="right")                 # the same s for both wheels
    assert (p.params[I_ZS0], p.params[I_ZS1], p.params[I_ZH]) == pytest.approx((s0, s1, 1e-4))
    with pytest.raises(ValueError, match=r"flange_zone_deg must be two angles 0 < a0 < a1 < 90 deg, "
                                         r"got \(18.0, 14.0\)"):
        flange_zone_bounds(wheel_s1002(), 18.0, 14.0)
    with pytest.raises(ProfileError, match="never reaches 80.0 deg"):
        flange_zone_bounds(wheel_s1002(), 14.0, 80.0)


def test_strip_blocks_split_flange_root_and_flank():
    """Pressed onto the gauge corner, the strips are reported as two blocks (active = 2): the flange
    root (< 45 deg) and the flank (> 45 deg), whose N add up to the strips' normal forces."""
    pair = WheelRollerPair(side="left", r_wheel=0.625, r_roller=0.725, mu=0.3)
    b = np.zeros(DIAG_SIZE)
    pair.evaluate([0.0, 6.6e-3, -1.0e-4], [0, 0, 0], [0, 0, 0], [0, V / 0.625, 0], -V / 0.725, out=b)
    blocks = [b[k * ND:(k + 1) * ND] for k in range(NCONT) if b[k * ND] == 2.0]
    assert len(blocks) == 2
    ang = sorted(math.degrees(blk[D["contact_angle"]]) for blk in blocks)
    assert 20.0 < ang[0] < 45.0 < ang[1] < 72.0
    from cdso_twin.contact.reference import ReferenceContact
    _, cts = ReferenceContact(pair).forces([0.0, 6.6e-3, -1.0e-4], [0, 0, 0], [0, 0, 0], [0, V / 0.625, 0], -V / 0.725)
    flank = sum(c["N"] for c in cts if c.get("strip") and abs(c["contact_angle"]) > math.pi / 4)
    root = sum(c["N"] for c in cts if c.get("strip") and abs(c["contact_angle"]) <= math.pi / 4)
    got = {round(math.degrees(blk[D["contact_angle"]])) > 45: blk[D["N"]] for blk in blocks}
    assert got[True] == pytest.approx(flank, rel=1e-9) and got[False] == pytest.approx(root, rel=1e-9)


def test_a_contact_in_the_blend_band_keeps_hertz_and_kalker():
    """A patch across the band where points hand over to strips (lambda 0.5 at its middle): the
    point's share (1 - lambda) and the strips' (lambda each) add up to Hertz's N and Kalker's
    creep slope (the strips' whole force, normal and tangential, is carried by lambda)."""
    pts, mix = _synthetic(0.3, False), _synthetic(0.3, True)
    s_mid = pts.contacts([0.0, 0.0, -1.3e-4], [0.0, 0.0, 0.0])[0]["s_wheel"]
    mix.params[[I_ZS0, I_ZS1]] = s_mid + 5e-3, s_mid - 5e-3
    _, bp = _eval(pts, -1.3e-4)
    _, bm = _eval(mix, -1.3e-4)
    N_mix = sum(bm[k * ND + D["N"]] for k in range(NCONT))
    assert bm[D["active"]] == 1.0 and 2.0 in [bm[k * ND] for k in range(NCONT)]      # a point and strips
    assert N_mix == pytest.approx(bp[D["N"]], rel=2e-3)
    slope = {}
    for name, pair in (("points", pts), ("blend", mix)):
        t = [sum(_eval(pair, -1.3e-4, xi)[1][k * ND + D["T_long"]] for k in range(NCONT)) for xi in (0.0, 1e-5)]
        slope[name] = (t[1] - t[0]) / 1e-5
    assert slope["blend"] == pytest.approx(slope["points"], rel=0.02)


def test_strip_blocks_take_the_last_slots_when_the_points_fill_them():
    """The two strip groups always get a block each: after 3 or 4 point blocks they take blocks 2
    and 3 (the points' forces are applied all the same)."""
    from cdso_twin.contact.strips import STRIP_SUMS, write_strip_blocks
    sums = np.zeros((2, STRIP_SUMS))
    sums[:, 0] = 1e4, 2e3                                  # N of the root and flank groups
    sums[:, 6], sums[:, 8] = 1e4, 2e3                      # their normals (weighted sums)
    for n_points, used in ((0, 2), (1, 3), (2, 4), (3, 4), (4, 4)):
        out = np.zeros(DIAG_SIZE)
        for k in range(n_points):
            out[k * ND + D["active"]] = 1.0
        assert write_strip_blocks(sums, n_points, out) == used
        blocks = [out[k * ND + D["active"]] for k in range(NCONT)]
        assert blocks.count(2.0) == 2 and blocks[used - 2:used] == [2.0, 2.0]
        assert sorted(out[k * ND + D["N"]] for k in range(NCONT) if blocks[k] == 2.0) == [2e3, 1e4]


@pytest.mark.parametrize("law", ["polach", "fastsim"])
def test_rolling_backwards_is_the_mirror_image_on_the_flange(law):
    """On the flange (strips, spin marched along them; the tread points with the pair's law) the
    state reflected in x, rolling the other way, gives the reflected forces: (-Fx, Fy, Fz). (Polach's
    spin term used to keep its sign: 60 kN of Fy apart at 6.6 mm.)"""
    pair = WheelRollerPair(side="left", r_wheel=0.625, r_roller=0.725, mu=0.3, damping=2e5, tangential_law=law)
    pos, yaw = [1e-4, 6.6e-3, -1.0e-4], 2e-3
    f = pair.evaluate(pos, [0.0, 0.0, yaw], [0.01, 0.002, 0.0], [0.001, V / 0.625 * 1.002, 0.01], -V / 0.725)
    g = pair.evaluate([-pos[0], pos[1], pos[2]], [0.0, 0.0, -yaw], [-0.01, 0.002, 0.0],
                      [0.001, -V / 0.625 * 1.002, -0.01], V / 0.725)
    assert abs(f[0]) > 1e3 and abs(f[1]) > 1e5                        # on the flange, braking
    np.testing.assert_allclose(g[:3], [-f[0], f[1], f[2]], rtol=1e-9, atol=1e-6 * abs(f[1]))
