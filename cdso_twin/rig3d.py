"""The 3D plant: an Exudyn model of the CDSO roller rig with a Bo'Bo' locomotive standing on it
(the E464 by default; paper 3.1).

Exudyn model (global frame: x along the direction of travel, y left, z up, z = 0 at the roller
crowns under the nominal wheel contact)::

    carbody, 2 bogie frames, 4 wheelsets   rigid bodies on Lie-group nodes (RotationRotationVector),
                                           gravity; axleboxes lumped into the wheelsets
                                           (cdso_twin.vehicle3d)
    primary suspension (8)                 CartesianSpringDamper bogie <-> axle axis (kx, ky, kz, c),
                                           preloaded by the static load (offset)
    flexicoil springs (4 per bogie)        CartesianSpringDamper bogie <-> carbody, vertical and
                                           lateral dampers in the same elements
    traction rods (2), anti-yaw dampers(4) SpringDamper along x
    lateral bump-stops, anti-roll bars     inside the rig element below (non-linear / roll coupling)
    axial links front and rear             SpringDamper along the link (k_c, c_c) to an anchor on the
                                           rig + CartesianSpringDamper in y (and z for dof = 5)
    8 rollers                              3 Node1D each: spin (RotationalMass1D, J_r + J_mot),
                                           support x and z (Mass1D, m_r) on the load-cell springs
    rig element                            one ObjectGenericODE2 over the wheelsets, bogies, carbody
                                           and rollers (66 coordinates) whose forceUserFunction (numba)
                                           returns the 8 wheel–roller contacts (cdso_twin.contact
                                           hot path, tread and flange, Hertz + Polach with the rig's
                                           real adhesion), the roller supports, the motor torques, the
                                           brake torques C_s with their reactions on the bogies, the
                                           bump-stops and the anti-roll bars. One element for the
                                           8 contacts, not 8 elements: one Python crossing per
                                           residual instead of eight. The contact detection is
                                           warm-started between calls (contact_points_cached).

Where the suspension is computed (``[solver] suspension``, issue 11): by default ("element") the
spring-dampers above (primary, flexicoils, traction rods, anti-yaw dampers, axial links) and the
bodies' weights are computed inside the rig element as well (:func:`suspension_forces`: the same
forces as Exudyn's connectors, to 1e-13, tests/test_rig3d_levers.py), in 1.4 us a residual instead
of the 16 us of 26 Exudyn connectors that recompute the markers' rotation matrices; "connectors"
builds them as Exudyn items, as before. :attr:`Rig3DPlant.spring_lines` lists them either way.
The element also gives Exudyn its Jacobian (``[solver] jacobian = "element"``: coloured forward
differences in numba, :func:`rig3d_jacobian`, 0.2 ms instead of 133 Python calls of the element),
which the run loop refreshes after steps that needed a second Newton iteration
(``jacobian_refresh_steps``, cdso_twin.solver.run_sampled): most steps then converge in one.
Who integrates the model (``[solver] integrator``): by default the same generalized-alpha method
and Newton rules in numba, one call per HIL period (:mod:`cdso_twin.integrator`, 1.7x faster on
the nominal test), or Exudyn's implicit solver (``"exudyn"``), which calls the element's functions
through Python; the connectors and Exudyn's own Jacobian need the latter.

Every dimension of the locomotive comes from its parameter sets (:class:`~cdso_twin.vehicle.VehicleParams`
and :class:`~cdso_twin.vehicle3d.Vehicle3DParams`, docs/vehicle_3d.md): a second locomotive is a new
pair of TOML files. The axle arrangement is fixed to a Bo'Bo' (:data:`N_BOGIES`,
:data:`N_WHEELSETS_PER_BOGIE`): the virtual vehicle, the HIL blocks and the rig element's coordinate
layout are built for 4 wheelsets on 8 rollers, and the 3D set is refused if it asks for another.
:class:`Rig3DPlant` builds the model in named steps (its class docstring lists them).

The contact is evaluated in the frame of each roller's support (the roller only translates by
microns and is a body of revolution): the wheelset pose and velocity are taken relative to the
roller centre, and the contact force acts on the roller's x and z coordinates with opposite sign.
The load cell reads the support reaction T_mis = k_x x_r + c_x x_r_dot (longitudinal),
N_mis = -(k_z z_r + c_z z_r_dot) (vertical, roller weight tared), which differs from the contact
force by the roller's inertia force.

Interface (shared with :class:`cdso_twin.rig_reduced.ReducedRigPlant`): :meth:`measure`,
:meth:`hold_speed`, :meth:`actuate`, :meth:`run`, and the arrays ``theta_r``, ``omega_r``,
``omega_w``, ``T_c``, ``N_c``, ``T_lc``, ``N_lc``, ``T_motor``, ``C_s``, ``C_applied``; the 3D
signals are listed in :data:`SIGNALS_3D` and filled by :meth:`record`.

Initial state: the bodies start at their static positions (suspensions preloaded by the static
loads of the mass distribution, wheels at the Hertz approach of the static wheel load), then
:meth:`settle` integrates without the HIL (brake held, motors balancing it) so that the creep,
the Hertz deflections and the suspensions reach their equilibrium before the test starts.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from .constants import G_ACC, N_ROLLERS, N_WHEELSETS
from .contact.frames import rotation_matrix as _rotation
from .contact.polach import PolachSet
from .contact.profiles import Profile, rail_60e1, wheel_s1002
from .contact.rails import DEFAULT_RAIL_HEAD, RAIL_HEADS, rail_head_profile
from .contact.wheel_roller import (
    D,
    DIAG_SIZE,
    NCACHE,
    NCONT,
    ND,
    WheelRollerPair,
    tread_free_play,
    wheel_roller_kernel,
    wheel_roller_kernel_cached,
)
from .jit import FastCall
from .rig import RigParams, drive_step as _drive, friction_brake, load_profile_ref
from .safety import supervise_3d
from .solver import SolverSettings, run_sampled
from .vehicle import VehicleParams, wheelset_x_positions
from .vehicle3d import N_BOGIES, N_WHEELSETS_PER_BOGIE, Vehicle3DParams, check_geometry

# ---- layout: a Bo'Bo' on the rig's 8 rollers (see the module docstring) -----------------------------
# N_WHEELSETS (4) and N_ROLLERS (8: one under each wheel, roller i under wheel i % 2 (0 left) of
# wheelset i // 2) are the whole twin's (cdso_twin.constants); N_BOGIES and N_WHEELSETS_PER_BOGIE
# come from cdso_twin.vehicle3d, which refuses a parameter set that asks for another layout
assert N_WHEELSETS == N_BOGIES * N_WHEELSETS_PER_BOGIE and N_ROLLERS == 2 * N_WHEELSETS
#: flexicoil springs per bogie: at (+-half_secondary_spacing_m, +-half_flexicoil_spacing_y_m)
N_FLEXICOILS = 4

# coordinate layout of the rig element: 6 per wheelset, bogie and the carbody, then 1 per roller for
# its spin, its support x and its support z
NW = 0                                   # wheelsets 0..23
NB = NW + 6 * N_WHEELSETS                # bogies 24..35
NC = NB + 6 * N_BOGIES                   # carbody 36..41
NTH = NC + 6                             # roller spin 42..49
NX = NTH + N_ROLLERS                     # roller support x 50..57
NZ = NX + N_ROLLERS                      # roller support z 58..65
NCOORD = NZ + N_ROLLERS                  # 66
#: per-roller results of the rig element: contact force, load cell, contact geometry
R_TC, R_NC, R_TLC, R_NLC, R_FY, R_YC, R_NCT, R_TR, R_FLANGE = range(9)
NRES = 9
#: the bodies in the rig element's order (wheelsets, bogies, carbody; body k owns coordinates
#: 6 k ... 6 k + 5) and the index that stands for the ground in a spring-damper row
N_BODIES = N_WHEELSETS + N_BOGIES + 1
BODY_GROUND = -1
CARBODY = N_WHEELSETS + N_BOGIES
#: the spring-dampers of the suspension and the axial links (:attr:`Rig3DPlant.spring_lines`)
SPRING_KINDS = ("primary", "flexicoil", "traction_rod", "traction_rod_lateral", "antiyaw", "link",
                "link_lateral")
#: columns of a spring-damper row of :func:`suspension_forces`: type (S_CARTESIAN or S_ALONG),
#: body a, body b, point on a (3, body frame; global for the ground), point on b (3), stiffness
#: (3; S_ALONG: the first), damping (3; the first), offset (3, S_CARTESIAN), reference length (S_ALONG)
S_TYPE, S_A, S_B, S_PA, S_PB, S_K, S_C, S_OFF, S_L0 = 0, 1, 2, 3, 6, 9, 12, 15, 18
NSPR = 19
S_CARTESIAN, S_ALONG = 0.0, 1.0

# ---- graphics (the pictures of cdso_twin.render only: no effect on the dynamics) --------------------
# The wheels' lateral position is not a vehicle parameter: the contact library places the tape
# circles at y = +-0.75 m (standard gauge, cdso_twin.contact.wheel_roller.Y_TAPE); the discs are
# drawn about them, the rollers below them.
GFX_AXLE_RADIUS_M, GFX_AXLE_HALF_LENGTH_M = 0.08, 0.8
GFX_WHEEL_INNER_Y_M, GFX_WHEEL_WIDTH_M = 0.70, 0.07       # disc from |y| = 0.70 to 0.77 m
GFX_BOGIE_OVERHANG_M = 1.2                                  # frame length beyond the wheelbase (both ends)
GFX_BOGIE_WIDTH_M, GFX_BOGIE_HEIGHT_M = 2.2, 0.35
GFX_CARBODY_WIDTH_M, GFX_CARBODY_HEIGHT_M = 3.0, 2.4
GFX_CARBODY_Z_M = 0.4                                       # box centre above the centre of gravity
GFX_CARBODY_RGBA = (0.75, 0.1, 0.1, 0.6)                    # translucent red
GFX_ROLLER_INNER_Y_M, GFX_ROLLER_WIDTH_M = 0.55, 0.4        # roller from |y| = 0.55 to 0.95 m

#: the 3D plant's signals beyond the HIL core's (name -> unit, columns, description)
SIGNALS_3D: dict[str, tuple[str, int, str]] = {
    "x_disp": ("m", 0, "longitudinal displacement of the carbody on the rig (from the roller crowns)"),
    "y_disp": ("m", N_WHEELSETS, "lateral displacement of each wheelset on the rig (from the rollers' centre line)"),
    "y_carbody": ("m", 0, "lateral displacement of the carbody"),
    "z_carbody": ("m", 0, "vertical displacement of the carbody from its static position"),
    "yaw_w": ("rad", N_WHEELSETS, "wheelset yaw angle (of the axle about z)"),
    "N_c": ("N", N_ROLLERS, "wheel-roller normal (vertical) force per roller"),
    "F_lat": ("N", N_ROLLERS, "wheel-roller lateral force on the wheel per roller"),
    "N_mis": ("N", N_ROLLERS, "load-cell vertical force per roller (true, before noise)"),
    "T_lc": ("N", N_ROLLERS, "load-cell longitudinal force per roller (true, before noise)"),
    "y_contact": ("m", N_ROLLERS, "contact position on the roller profile: lateral coordinate y_p of the head "
                                  "(0 at the head centre before canting, + to the left)"),
    "flange": ("1", N_ROLLERS, "1 where a flange contact (contact angle above 45 deg) is active"),
    "F_link": ("N", 4, "axial-link forces: front x, front y, rear x, rear y"),
    "omega_motor": ("rad/s", N_ROLLERS, "motor (= roller) speed"),
}


def _alpha(rig: RigParams) -> float:
    n = rig.contact3d.laying_angle_inv
    return 0.0 if n == 0 else 1.0 / n


def make_pairs(rig: RigParams, vehicle: VehicleParams, x_rollers) -> list[WheelRollerPair]:
    """The 8 wheel–roller pairs (roller i under wheel i % 2 (0 left) of wheelset i // 2)."""
    c3 = rig.contact3d
    wheel = load_profile_ref(c3.wheel_profile, "wheel") or wheel_s1002()
    roller = load_profile_ref(c3.roller_profile, "rail")
    friction = PolachSet(k_A=rig.patch.k_A, k_S=rig.patch.k_S, mu_0=rig.mu_rig, A=1.0, B=0.0)
    pairs = []
    for i in range(N_ROLLERS):
        side = "left" if i % 2 == 0 else "right"
        if roller is None and c3.roller_profile in RAIL_HEADS and c3.roller_profile != DEFAULT_RAIL_HEAD:
            rp = rail_head_profile(c3.roller_profile, _alpha(rig), side)      # a named head: UIC60, 60E2
        elif roller is None:
            rp = rail_60e1(_alpha(rig), side)
        elif side == "left":
            rp = roller
        else:                                   # mirror a measured (left) roller profile
            rp = Profile(-roller.y[::-1], roller.z[::-1].copy(), kind="rail", name=roller.name,
                         meta={k: (-v if k == "gauge_point_y" else v) for k, v in roller.meta.items()})
        pairs.append(WheelRollerPair(side=side, r_wheel=vehicle.r_w_m, r_roller=rig.r_r_m,
                                     alpha=_alpha(rig), wheel_profile=wheel, roller_profile=rp,
                                     origin=(float(x_rollers[i // 2]), 0.0, vehicle.r_w_m),
                                     G=rig.patch.G_Pa, damping=rig.contact3d.damping_Ns_m,
                                     friction=friction, v_min=rig.contact3d.v_min_m_s,
                                     tangential_law=rig.patch.tangential_law,       # the rig patch's law
                                     kalker_factor=rig.patch.kalker_factor,
                                     flange_zone_deg=((c3.flange_zone_start_deg, c3.flange_zone_end_deg)
                                                      if c3.flange_strips else None),
                                     strip_step=1e-3 * c3.strip_step_mm))
    return pairs


@njit(cache=True)
def _body_point(q, qt, ref, Rb, a, lx, ly, lz):
    """Position and velocity (global) of the point l of body a (its body frame; for the ground,
    a = BODY_GROUND, l is global and at rest): p = x + R l, v = x' + R (w x l), w the body-frame
    angular velocity (the velocity coordinates of a Lie-group rotation-vector node)."""
    if a < 0:
        return lx, ly, lz, 0.0, 0.0, 0.0
    o = 6 * a
    R = Rb[a]
    px = q[o] + ref[o] + R[0] * lx + R[1] * ly + R[2] * lz
    py = q[o + 1] + ref[o + 1] + R[3] * lx + R[4] * ly + R[5] * lz
    pz = q[o + 2] + ref[o + 2] + R[6] * lx + R[7] * ly + R[8] * lz
    wx, wy, wz = qt[o + 3], qt[o + 4], qt[o + 5]
    cx, cy, cz = wy * lz - wz * ly, wz * lx - wx * lz, wx * ly - wy * lx
    vx = qt[o] + R[0] * cx + R[1] * cy + R[2] * cz
    vy = qt[o + 1] + R[3] * cx + R[4] * cy + R[5] * cz
    vz = qt[o + 2] + R[6] * cx + R[7] * cy + R[8] * cz
    return px, py, pz, vx, vy, vz


@njit(cache=True)
def _body_force(gf, Rb, a, lx, ly, lz, fx, fy, fz):
    """Add the force f (global) acting at the point l of body a to the generalized forces: f on
    the position coordinates, the body-frame moment l x (R^T f) on the rotation coordinates (the
    virtual work of a Lie-group node's local rotation). Nothing for the ground."""
    if a < 0:
        return
    o = 6 * a
    R = Rb[a]
    gx = R[0] * fx + R[3] * fy + R[6] * fz
    gy = R[1] * fx + R[4] * fy + R[7] * fz
    gz = R[2] * fx + R[5] * fy + R[8] * fz
    gf[o] += fx
    gf[o + 1] += fy
    gf[o + 2] += fz
    gf[o + 3] += ly * gz - lz * gy
    gf[o + 4] += lz * gx - lx * gz
    gf[o + 5] += lx * gy - ly * gx


@njit(cache=True)
def suspension_forces(q, qt, ref, spr, grav, Rb, gf, F_spr):
    """The suspension, the axial links and gravity inside the rig element: adds to gf (66,) the
    generalized forces of the spring-dampers ``spr`` (n, NSPR) between the bodies and of the weights
    ``grav`` (N_BODIES,: m g, N, down -z); writes each spring-damper's force on body a (global, N)
    into F_spr (n, 3). Rb (N_BODIES, 9) is work space for the body rotation matrices.

    The forces are Exudyn's connectors' (ObjectConnectorCartesianSpringDamper,
    ObjectConnectorSpringDamper) with their marker kinematics (MarkerBodyPosition): with
    d = p_b - p_a and d' = v_b - v_a,

        S_CARTESIAN   f = k o (d - offset) + c o d'            (componentwise, global axes)
        S_ALONG       f = (k (|d| - L0) + c n . d') n,   n = d / |d|

    acting +f on body a at its point and -f on body b at its point.
    """
    for k in range(N_BODIES):
        o = 6 * k
        Rb[k, :] = _rotation(q[o + 3] + ref[o + 3], q[o + 4] + ref[o + 4], q[o + 5] + ref[o + 5])
        gf[o + 2] -= grav[k]
    for j in range(spr.shape[0]):
        r = spr[j]
        a, b = int(r[S_A]), int(r[S_B])
        ax, ay, az, vax, vay, vaz = _body_point(q, qt, ref, Rb, a, r[S_PA], r[S_PA + 1], r[S_PA + 2])
        bx, by, bz, vbx, vby, vbz = _body_point(q, qt, ref, Rb, b, r[S_PB], r[S_PB + 1], r[S_PB + 2])
        dx, dy, dz = bx - ax, by - ay, bz - az
        ex, ey, ez = vbx - vax, vby - vay, vbz - vaz
        if r[S_TYPE] == S_CARTESIAN:
            fx = r[S_K] * (dx - r[S_OFF]) + r[S_C] * ex
            fy = r[S_K + 1] * (dy - r[S_OFF + 1]) + r[S_C + 1] * ey
            fz = r[S_K + 2] * (dz - r[S_OFF + 2]) + r[S_C + 2] * ez
        else:
            L = math.sqrt(dx * dx + dy * dy + dz * dz)
            nx, ny, nz = dx / L, dy / L, dz / L
            f = r[S_K] * (L - r[S_L0]) + r[S_C] * (nx * ex + ny * ey + nz * ez)
            fx, fy, fz = f * nx, f * ny, f * nz
        F_spr[j, 0], F_spr[j, 1], F_spr[j, 2] = fx, fy, fz
        _body_force(gf, Rb, a, r[S_PA], r[S_PA + 1], r[S_PA + 2], fx, fy, fz)
        _body_force(gf, Rb, b, r[S_PB], r[S_PB + 1], r[S_PB + 2], -fx, -fy, -fz)


@njit(cache=True)
def rig3d_forces(q, qt, ref, P8, WTL, RTL, WTR, RTR, KT, sup, T_motor, C_s, veh, gf, diag, res,
                 C_applied, cache, spr, grav, Rb, F_spr, q_last, qt_last):
    """Generalized forces (66,) of the rig element; fills diag (8, DIAG_SIZE), res (8, NRES),
    C_applied (4,) and F_spr (the spring-dampers' forces, see :func:`suspension_forces`).

    q, qt : element coordinates and velocities (without reference); ref : reference coordinates.
    sup : (k_x, c_x, k_z, c_z) of a roller support. veh : (x_bogie0, x_bogie1 relative to the
    carbody, bump-stop clearance, bump-stop stiffness, anti-roll stiffness, brake omega_eps).
    spr, grav : the suspension's and links' spring-dampers and the bodies' weights computed here
    (no rows and zeros when Exudyn's connectors and loads carry them: ``suspension = "connectors"``).
    q_last, qt_last : get a copy of q, qt (the state of the last evaluation, which Newton makes at
    the converged state of a step: :meth:`Rig3DPlant.measure` samples the plant from it).
    """
    for k in range(NCOORD):
        gf[k] = 0.0
        q_last[k] = q[k]
        qt_last[k] = qt[k]
    suspension_forces(q, qt, ref, spr, grav, Rb, gf, F_spr)
    _contact_forces(q, qt, ref, P8, WTL, RTL, WTR, RTR, KT, sup, T_motor, gf, diag, res, cache)
    _coupling_forces(q, qt, C_s, veh, gf, C_applied)
    return gf


@njit(cache=True)
def _contact_forces(q, qt, ref, P8, WTL, RTL, WTR, RTR, KT, sup, T_motor, gf, diag, res, cache):
    """The rig element's share of the 8 rollers: each wheel-roller contact (on its wheelset and
    its roller), the roller support (load cell) and the motor torque; fills diag and res."""
    kx, cx, kz, cz = sup[0], sup[1], sup[2], sup[3]
    for i in range(N_ROLLERS):
        w = i // 2
        o = NW + 6 * w
        xr = q[NX + i]
        zr = q[NZ + i]
        vxr = qt[NX + i]
        vzr = qt[NZ + i]
        d = diag[i]
        if i % 2 == 0:
            WT, RT = WTL, RTL
        else:
            WT, RT = WTR, RTR
        if cache.shape[0] > 0:       # warm-started contact detection (see contact_points_cached)
            Fx, Fy, Fz, Mx, My, Mz, TR = wheel_roller_kernel_cached(
                q[o] + ref[o] - xr, q[o + 1] + ref[o + 1], q[o + 2] + ref[o + 2] - zr,
                q[o + 3] + ref[o + 3], q[o + 4] + ref[o + 4], q[o + 5] + ref[o + 5],
                qt[o] - vxr, qt[o + 1], qt[o + 2] - vzr, qt[o + 3], qt[o + 4], qt[o + 5],
                q[NTH + i], qt[NTH + i], P8[i], WT, RT, KT, d, cache[i])
        else:
            Fx, Fy, Fz, Mx, My, Mz, TR = wheel_roller_kernel(
                q[o] + ref[o] - xr, q[o + 1] + ref[o + 1], q[o + 2] + ref[o + 2] - zr,
                q[o + 3] + ref[o + 3], q[o + 4] + ref[o + 4], q[o + 5] + ref[o + 5],
                qt[o] - vxr, qt[o + 1], qt[o + 2] - vzr, qt[o + 3], qt[o + 4], qt[o + 5],
                q[NTH + i], qt[NTH + i], P8[i], WT, RT, KT, d)
        gf[o] += Fx
        gf[o + 1] += Fy
        gf[o + 2] += Fz
        gf[o + 3] += Mx
        gf[o + 4] += My
        gf[o + 5] += Mz
        gf[NTH + i] += TR + T_motor[i]
        T_lc = kx * xr + cx * vxr
        N_lc = -(kz * zr + cz * vzr)
        gf[NX + i] += -Fx - T_lc
        gf[NZ + i] += -Fz + N_lc
        res[i, R_TC] = -Fx
        res[i, R_NC] = Fz
        res[i, R_TLC] = T_lc
        res[i, R_NLC] = N_lc
        res[i, R_FY] = Fy
        res[i, R_YC] = d[D_YROLLER]
        n = 0
        fl = 0.0
        for k in range(NCONT):
            if d[k * ND] > 0.0:
                n += 1
                if abs(d[k * ND + D_ANGLE]) > 0.785398:
                    fl = 1.0
        res[i, R_NCT] = n
        res[i, R_TR] = TR
        res[i, R_FLANGE] = fl


@njit(cache=True)
def _coupling_forces(q, qt, C_s, veh, gf, C_applied):
    """The rig element's forces between the vehicle's bodies other than the suspension: the
    friction brakes (on the wheelsets, reacted by the bogies; fills C_applied), the lateral
    bump-stops and the anti-roll bars."""
    # friction brakes: C_s (negative: braking a forward-turning wheelset), reaction on the bogie
    eps = veh[5]
    for w in range(N_WHEELSETS):
        o = NW + 6 * w
        ob = NB + 6 * (w // N_WHEELSETS_PER_BOGIE)
        c = friction_brake(C_s[w], qt[o + 4] - qt[ob + 4], eps)      # relative to the bogie
        C_applied[w] = c
        gf[o + 4] += c
        gf[ob + 4] -= c
    # lateral bump-stops (carbody-bogie, with clearance) and anti-roll bars (carbody-bogie roll);
    # small-angle forms: these bodies do not spin and their rotations stay at mrad
    clear, kb, kar = veh[2], veh[3], veh[4]
    for j in range(N_BOGIES):
        ob = NB + 6 * j
        xj = veh[j]
        dy = q[ob + 1] - (q[NC + 1] + q[NC + 5] * xj)
        F = 0.0
        if dy > clear:
            F = -kb * (dy - clear)
        elif dy < -clear:
            F = -kb * (dy + clear)
        gf[ob + 1] += F
        gf[NC + 1] -= F
        gf[NC + 5] -= xj * F
        M = -kar * (q[ob + 3] - q[NC + 3])
        gf[ob + 3] += M
        gf[NC + 3] -= M


#: relative step and minimum coordinate size of the Jacobian's finite differences (Exudyn's
#: numerical differentiation defaults, NumericalDifferentiationSettings)
JAC_EPS, JAC_MIN_COORD = 1e-7, 1e-2


@njit(cache=True)
def _jac_step(qk, vk, ratio):
    """The finite-difference step d of a column: JAC_EPS max(JAC_MIN_COORD, |q_k|), made smaller
    where the velocity's step d fv / fq would exceed JAC_EPS max(JAC_MIN_COORD, |q_t,k|) (a roller's
    angle grows without bound, its speed does not: a step from the angle alone made the velocity's
    too large and the Jacobian 4 % wrong, Newton then needing two iterations a step)."""
    d = JAC_EPS * max(JAC_MIN_COORD, abs(qk))
    dv = JAC_EPS * max(JAC_MIN_COORD, abs(vk))
    if ratio * d > dv:
        d = dv / ratio
    return d


@njit(cache=True)
def _jac_columns(q, qt, fq, fv, tangent, f0, qp, qtp, col_ptr, col_idx, pattern, J, part, ref, P8, WTL, RTL, WTR,
                 RTR, KT, sup, T_motor, C_s, veh, gf, diag, res, C_applied, cache, cache0, spr, grav, Rb, F_spr):
    """Add to J the columns of one part of the element's forces (part 0: the contacts and the
    rollers, :func:`_contact_forces`; part 1: the suspension, brakes, bump-stops and anti-roll
    bars) by coloured forward differences against that part's forces f0 at (q, qt)."""
    n = q.shape[0]
    ratio = fv / fq if fq != 0.0 else 0.0
    for c in range(col_ptr.shape[0] - 1):
        qp[:] = q
        qtp[:] = qt
        for m in range(col_ptr[c], col_ptr[c + 1]):
            k = col_idx[m]
            if fq != 0.0:
                d = _jac_step(q[k], qt[k], ratio)
                if tangent.shape[0] > 0 and k < NTH and k % 6 >= 3:     # along tangent[b] e_j
                    o, j = k - k % 6 + 3, k % 6 - 3
                    for i in range(3):
                        qp[o + i] += d * tangent[k // 6, 3 * i + j]
                else:
                    qp[k] += d
                qtp[k] += d * ratio
            else:
                qtp[k] += JAC_EPS * max(JAC_MIN_COORD, abs(qt[k]))
        for k in range(n):
            gf[k] = 0.0
        if part == 0:
            cache[:, :] = cache0           # every evaluation from the same warm start
            _contact_forces(qp, qtp, ref, P8, WTL, RTL, WTR, RTR, KT, sup, T_motor, gf, diag, res, cache)
        else:
            suspension_forces(qp, qtp, ref, spr, grav, Rb, gf, F_spr)
            _coupling_forces(qp, qtp, C_s, veh, gf, C_applied)
        for m in range(col_ptr[c], col_ptr[c + 1]):
            k = col_idx[m]
            if fq != 0.0:
                s = -fq / _jac_step(q[k], qt[k], ratio)
            else:
                s = -fv / (JAC_EPS * max(JAC_MIN_COORD, abs(qt[k])))
            for r in range(n):
                if pattern[r, k]:
                    J[r, k] += s * (gf[r] - f0[r])


@njit(cache=True)
def rig3d_jacobian(q, qt, fq, fv, tangent, ref, P8, WTL, RTL, WTR, RTR, KT, sup, T_motor, C_s, veh, gf, diag, res,
                   C_applied, cache, spr, grav, Rb, F_spr, cols_c, pattern_c, cols_r, pattern_r, J, f0, qp, qtp,
                   cache0):
    """The rig element's Jacobian as Exudyn's jacobianUserFunction wants it,
    J = -(fq dF/dq + fv dF/dq_t) (F the generalized forces of :func:`rig3d_forces`, a right-hand
    side), by forward differences along the direction (fq, fv): a column k is
    -(F(q + d e_k, q_t + d fv / fq e_k) - F) fq / d (d from :func:`_jac_step`). With ``tangent`` of
    no rows the rotation coordinates are perturbed additively, as Exudyn's own numerical
    differentiation does: that is the Jacobian its Newton wants (with it, a full Newton step
    reduces the residual 1e5-fold). With ``tangent`` (N_BODIES, 9) the position part of the
    rotation column j of body b is perturbed along tangent[b] e_j (a 3 x 3 matrix row by row): the
    derivative along a body's rotation increment (cdso_twin.integrator); its velocity part stays
    along e_j.

    Coloured, in two parts: the columns of one colour touch disjoint rows of a part's pattern
    (True where row r depends on column k), so one evaluation of the part gives them all. The
    contacts (13 us an evaluation) have 12 colours (the four wheelsets together, the even and the
    odd rollers), the rest (2 us) 30: 42 evaluations of 0.2 ms in all, against Exudyn's 133 calls
    of the whole element through Python (one per coordinate and one per velocity). ``cols_c``,
    ``cols_r`` are (col_ptr, col_idx) of :func:`colour_columns`. The work buffers (gf ... F_spr) are
    not the measured outputs. Every contact evaluation starts from the warm-start cache of the
    contact detection as it was (else the detection's own tolerance shows in the differences),
    and the cache is left as it was, so a Jacobian does not change the residuals that follow.
    """
    n = q.shape[0]
    cache0[:, :] = cache
    J[:, :] = 0.0
    for part in range(2):
        for k in range(n):
            gf[k] = 0.0
        if part == 0:
            _contact_forces(q, qt, ref, P8, WTL, RTL, WTR, RTR, KT, sup, T_motor, gf, diag, res, cache)
            cols, pattern = cols_c, pattern_c
        else:
            suspension_forces(q, qt, ref, spr, grav, Rb, gf, F_spr)
            _coupling_forces(q, qt, C_s, veh, gf, C_applied)
            cols, pattern = cols_r, pattern_r
        f0[:] = gf
        _jac_columns(q, qt, fq, fv, tangent, f0, qp, qtp, cols[0], cols[1], pattern, J, part, ref, P8, WTL, RTL,
                     WTR, RTR, KT, sup, T_motor, C_s, veh, gf, diag, res, C_applied, cache, cache0, spr, grav, Rb,
                     F_spr)
    cache[:, :] = cache0
    return J


def jacobian_pattern(springs, part: int | None = None) -> np.ndarray:
    """Which rows of the rig element's forces depend on which coordinates (NCOORD, NCOORD), from
    its structure: a contact couples its wheelset and its roller (spin, support x and z) (part 0),
    a brake its wheelset and its bogie, the bump-stops and anti-roll bars a bogie and the carbody,
    a spring-damper (rows of ``springs``) its two bodies (part 1); None: both."""
    blocks = [list(range(6 * k, 6 * k + 6)) for k in range(N_BODIES)]
    roller = [[NTH + i, NX + i, NZ + i] for i in range(N_ROLLERS)]
    pat = np.zeros((NCOORD, NCOORD), dtype=np.bool_)

    def couple(A, B):
        for r in A + B:
            for k in A + B:
                pat[r, k] = True

    if part in (None, 0):
        for i in range(N_ROLLERS):
            couple(blocks[i // 2], roller[i])
    if part in (None, 1):
        for w in range(N_WHEELSETS):
            couple(blocks[w], blocks[N_WHEELSETS + w // N_WHEELSETS_PER_BOGIE])
        for j in range(N_BOGIES):
            couple(blocks[N_WHEELSETS + j], blocks[CARBODY])
        for row in springs:
            a, b = int(row[S_A]), int(row[S_B])
            couple(blocks[a] if a >= 0 else [], blocks[b] if b >= 0 else [])
    return pat


def colour_columns(pattern: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Greedy colouring of the columns of a sparsity pattern: columns of one colour touch disjoint
    rows. Returns (col_ptr, col_idx): the columns of colour c are col_idx[col_ptr[c]:col_ptr[c + 1]]."""
    n = pattern.shape[1]
    colours: list[list[int]] = []
    used: list[np.ndarray] = []
    for k in range(n):
        rows = pattern[:, k]
        for c, u in enumerate(used):
            if not np.any(u & rows):
                colours[c].append(k)
                u |= rows
                break
        else:
            colours.append([k])
            used.append(rows.copy())
    col_ptr = np.cumsum([0] + [len(c) for c in colours]).astype(np.int64)
    return col_ptr, np.array([k for c in colours for k in c], dtype=np.int64)


@njit(cache=True)
def _yaw(q, ref, o):
    """Yaw angle (rad) of the axle of the body at coordinates o: the axle direction R e_y turned
    about z (the rotation vector's z component mixes yaw and roll with the spin angle)."""
    R = _rotation(q[o + 3] + ref[o + 3], q[o + 4] + ref[o + 4], q[o + 5] + ref[o + 5])
    return math.atan2(-R[1], R[4])


D_YROLLER = D["y_roller"]
D_ANGLE = D["contact_angle"]
#: diagnostics columns the safety supervisor reads (normal force, contact angle, active flag, the
#: size of one contact point's block, and the lateral / normal force columns of the results)
SUP_IDX = np.array([D["N"], D["contact_angle"], D["active"], ND, R_FY, R_NC], dtype=np.int64)


@njit(cache=True)
def link_forces_kernel(q, qt, ref, geom, out):
    """Axial-link forces on the carbody (N): front x, front y, rear x, rear y, as Exudyn's
    connectors compute them (a SpringDamper along the link plus a CartesianSpringDamper in y, z).

    geom (2, 16) per link: anchor of the spring-damper (3), carbody-local end point (3), reference
    length, k, c, anchor of the Cartesian spring-damper (3), its stiffness (k_y, k_z) and damping
    (c_y, c_z).
    """
    px, py, pz = q[NC] + ref[NC], q[NC + 1] + ref[NC + 1], q[NC + 2] + ref[NC + 2]
    R = _rotation(q[NC + 3] + ref[NC + 3], q[NC + 4] + ref[NC + 4], q[NC + 5] + ref[NC + 5])
    wx, wy, wz = qt[NC + 3], qt[NC + 4], qt[NC + 5]          # body-frame angular velocity
    for j in range(2):
        g = geom[j]
        lx, ly, lz = g[3], g[4], g[5]
        ex = px + R[0] * lx + R[1] * ly + R[2] * lz
        ey = py + R[3] * lx + R[4] * ly + R[5] * lz
        ez = pz + R[6] * lx + R[7] * ly + R[8] * lz
        # velocity of the end point: v_c + R (w x l)
        cx, cy, cz = wy * lz - wz * ly, wz * lx - wx * lz, wx * ly - wy * lx
        vx = qt[NC] + R[0] * cx + R[1] * cy + R[2] * cz
        vy = qt[NC + 1] + R[3] * cx + R[4] * cy + R[5] * cz
        vz = qt[NC + 2] + R[6] * cx + R[7] * cy + R[8] * cz
        dx, dy, dz = ex - g[0], ey - g[1], ez - g[2]
        L = math.sqrt(dx * dx + dy * dy + dz * dz)
        nx, ny, nz = dx / L, dy / L, dz / L
        f = g[7] * (L - g[6]) + g[8] * (nx * vx + ny * vy + nz * vz)
        fy = f * ny + g[12] * (ey - g[10]) + g[14] * vy
        out[2 * j] = -(f * nx)
        out[2 * j + 1] = -fy
    return out


@njit(cache=True)
def supervise_outputs(out, ref, geom, y0, F_link, y_ws, T_motor, consts, work, lim, dt, r_w, r_r, idx):
    """The supervisor's tick on the 3D plant in one call: link forces, lateral positions, monitors,
    on the plant's outputs (``out``: the buffer of :data:`BUFFER_LAYOUT`)."""
    q, qt = out[B_Q:B_Q + NCOORD], out[B_QT:B_QT + NCOORD]
    omega_w, omega_r = out[B_OMW:B_OMW + N_WHEELSETS], out[B_OMR:B_OMR + N_ROLLERS]
    T_lc, N_lc = out[B_TLC:B_TLC + N_ROLLERS], out[B_NLC:B_NLC + N_ROLLERS]
    res = out[B_RES:B_RES + N_ROLLERS * NRES].reshape((N_ROLLERS, NRES))
    diag = out[B_DIAG:B_DIAG + N_ROLLERS * DIAG_SIZE].reshape((N_ROLLERS, DIAG_SIZE))
    link_forces_kernel(q, qt, ref, geom, F_link)
    for w in range(N_WHEELSETS):
        y_ws[w] = q[NW + 1 + 6 * w] + y0
    return supervise_3d(omega_w, omega_r, T_motor, T_lc, N_lc, consts, work, lim, dt, r_w, r_r, res, diag, y_ws,
                        F_link, idx)


#: the plant's flat buffers (:func:`plant_buffers`): the element's last evaluation and the plant's
#: outputs in one array each, so that the sampling is one block copy and one call of 2 arrays:
#: name -> shape, in this order (the spring-dampers' forces, of variable length, last)
BUFFER_LAYOUT: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("q", (NCOORD,)), ("qt", (NCOORD,)), ("diag", (N_ROLLERS, DIAG_SIZE)), ("res", (N_ROLLERS, NRES)),
    ("C_applied", (N_WHEELSETS,)), ("theta_r", (N_ROLLERS,)), ("omega_r", (N_ROLLERS,)),
    ("omega_w", (N_WHEELSETS,)), ("T_c", (N_ROLLERS,)), ("N_c", (N_ROLLERS,)), ("T_lc", (N_ROLLERS,)),
    ("N_lc", (N_ROLLERS,)))


def _offsets() -> tuple[dict[str, int], int]:
    off, o = {}, 0
    for name, shape in BUFFER_LAYOUT:
        off[name] = o
        o += int(np.prod(shape))
    return off, o


_OFF, _LAYOUT_END = _offsets()
#: offsets: the state and results the element writes (copied by the sampling), the outputs derived
#: from them, the spring-dampers' forces
B_STATE_END, B_F_SPR = _OFF["theta_r"], _LAYOUT_END
B_Q, B_QT, B_RES, B_DIAG = _OFF["q"], _OFF["qt"], _OFF["res"], _OFF["diag"]
B_TH, B_OMR, B_OMW, B_TC, B_NC, B_TLC, B_NLC = (_OFF[k] for k in ("theta_r", "omega_r", "omega_w", "T_c", "N_c",
                                                                 "T_lc", "N_lc"))


def plant_buffers(n_spr: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A flat buffer of :data:`BUFFER_LAYOUT` plus ``F_spr`` (n_spr, 3), and its named views."""
    buf = np.zeros(B_F_SPR + 3 * n_spr)
    views = {name: buf[_OFF[name]:_OFF[name] + int(np.prod(shape))].reshape(shape) for name, shape in BUFFER_LAYOUT}
    views["F_spr"] = buf[B_F_SPR:].reshape(n_spr, 3)
    return buf, views


@njit(cache=True)
def sample_outputs(last, out, copy):
    """The plant's outputs (``out``, :data:`BUFFER_LAYOUT`) from the state and results of the rig
    element's last evaluation (``last``, the same layout; copied first if ``copy``, else ``out``
    holds them already) in one call: :meth:`Rig3DPlant.measure`."""
    if copy:
        out[:B_STATE_END] = last[:B_STATE_END]
        out[B_F_SPR:] = last[B_F_SPR:]
    for i in range(N_ROLLERS):
        out[B_TH + i] = out[B_Q + NTH + i]
        out[B_OMR + i] = out[B_QT + NTH + i]
        r = B_RES + i * NRES
        out[B_TC + i] = out[r + R_TC]
        out[B_NC + i] = out[r + R_NC]
        out[B_TLC + i] = out[r + R_TLC]
        out[B_NLC + i] = out[r + R_NLC]
    for w in range(N_WHEELSETS):
        out[B_OMW + w] = out[B_QT + NW + 6 * w + 4]


#: the 3D plant's signals by how :func:`record_3d` writes them: scalars, then per-wheelset,
#: per-roller and per-link arrays
REC3D_SCALARS = ("x_disp", "y_carbody", "z_carbody")
REC3D_ARRAYS = ("y_disp", "yaw_w", "N_c", "F_lat", "N_mis", "T_lc", "y_contact", "flange", "F_link", "omega_motor")
assert sorted(REC3D_SCALARS + REC3D_ARRAYS) == sorted(SIGNALS_3D)


@njit(cache=True)
def record_3d(r, d1, d2, out, ref, x0, y0, geom, F_link):
    """Row r of the 3D plant's signals in one call (:meth:`Rig3DPlant.record`; chunks d1, d2 in the
    orders REC3D_SCALARS, REC3D_ARRAYS; the plant's outputs ``out``, :data:`BUFFER_LAYOUT`), the
    values the numpy assignments it replaced wrote."""
    q, qt = out[B_Q:B_Q + NCOORD], out[B_QT:B_QT + NCOORD]
    res = out[B_RES:B_RES + N_ROLLERS * NRES].reshape((N_ROLLERS, NRES))
    N_c, N_lc, T_lc = out[B_NC:B_NC + N_ROLLERS], out[B_NLC:B_NLC + N_ROLLERS], out[B_TLC:B_TLC + N_ROLLERS]
    omega_r = out[B_OMR:B_OMR + N_ROLLERS]
    d1[0][r] = q[NC] + x0
    d1[1][r] = q[NC + 1] + y0
    d1[2][r] = q[NC + 2]
    link_forces_kernel(q, qt, ref, geom, F_link)
    for w in range(N_WHEELSETS):
        o = NW + 6 * w
        d2[0][r, w] = q[o + 1] + y0
        d2[1][r, w] = _yaw(q, ref, o)
    for i in range(N_ROLLERS):
        d2[2][r, i] = N_c[i]
        d2[3][r, i] = res[i, R_FY]
        d2[4][r, i] = N_lc[i]
        d2[5][r, i] = T_lc[i]
        d2[6][r, i] = res[i, R_YC]
        d2[7][r, i] = res[i, R_FLANGE]
        d2[9][r, i] = omega_r[i]
    for k in range(4):
        d2[8][r, k] = F_link[k]


class Rig3DPlant:
    """A Bo'Bo' locomotive (the E464 by default) on the CDSO rig in 3D, behind the plant interface
    of the HIL core.

    ``__init__`` builds the model in named steps, each a method with the equations it uses, called
    in this order (the order of the Exudyn items, hence of the solver's coordinates and of its force
    summation: keep it, or the results change in the last bits):

    1. :meth:`_masses_and_static_loads` — body masses (axleboxes lumped) and static loads;
    2. :meth:`_geometry` — body positions, wheel–roller pairs, reference heights, initial speeds;
    3. :meth:`_bodies` — wheelsets, bogie frames, carbody (Exudyn rigid bodies);
    4. :meth:`_primary_suspension` — axlebox springs and dampers;
    5. :meth:`_secondary_suspension` — flexicoil springs with their dampers, traction rods,
       anti-yaw dampers (:meth:`_flexicoils`, :meth:`_traction_rod`, :meth:`_antiyaw_dampers`);
    6. :meth:`_axial_links` — the links holding the carbody ends to the rig;
    7. :meth:`_rollers` — the rollers' spin and support coordinates;
    8. :meth:`_rig_element` — the user-function element (contacts, supports, motors, brakes,
       bump-stops, anti-roll bars), assembly;
    9. :meth:`_outputs` — the plant's output arrays, then :meth:`measure`.

    Parameters: ``rig``, ``vehicle`` (2D set), ``v3`` (3D set), ``dt`` HIL period (s), ``v0`` speed
    (m/s), ``solver``; ``x_disp``, ``y_disp`` (m) place the vehicle off the roller crowns with the
    links anchored there, ``z_disp`` (m) raises the links' anchors; ``preload`` is the fraction of the
    static load the suspensions carry in the reference configuration (1: it is the static
    equilibrium; < 1 lets gravity deflect them, for the tests); ``gravity`` (m/s^2);
    ``warm_start`` the warm-started contact detection.
    """

    kind = "3d"
    signals = SIGNALS_3D

    def __init__(self, rig: RigParams, vehicle: VehicleParams, v3: Vehicle3DParams, dt: float,
                 v0: float, solver: SolverSettings, x_disp: float = 0.0, y_disp: float = 0.0,
                 z_disp: float = 0.0, preload: float = 1.0, gravity: float = G_ACC,
                 warm_start: bool = True):
        import exudyn as exu

        self._exu = exu
        self.rig, self.vehicle, self.v3, self.dt, self.solver = rig, vehicle, v3, dt, solver
        self.v0 = v0
        #: where the suspension, the links and gravity are computed (SolverSettings.suspension):
        #: in the rig element (numba) or as Exudyn connectors and loads
        self.in_element = solver.suspension == "element"
        self._springs: list[list[float]] = []
        #: the spring-dampers of the suspension and the axial links, in the order they are built:
        #: (kind, a, pa, b, pb) with kind one of SPRING_KINDS, a and b body indices (0-3 wheelsets,
        #: 4-5 bogies, 6 carbody, BODY_GROUND) and pa, pb the attachment points in their body frames
        #: (global for the ground); the same with either ``suspension`` setting
        self.spring_lines: list[tuple[str, int, tuple, int, tuple]] = []
        #: the connectors' Exudyn items, in the order of spring_lines (suspension = "connectors")
        self.spring_items: list[int] = []
        check_geometry(vehicle, v3)
        self._masses_and_static_loads(gravity)
        self._geometry(x_disp, y_disp, z_disp, preload)
        self.SC = exu.SystemContainer()
        self.mbs = self.SC.AddSystem()
        self._ground = self.mbs.CreateGround(referencePosition=[0, 0, 0])
        self._bodies(gravity)
        self._primary_suspension()
        self._secondary_suspension()
        self._axial_links()
        self._rollers()
        self._rig_element(warm_start)
        self._outputs()
        self.measure(exact=True)

    # ---- set-up steps ---------------------------------------------------------------------------
    def _masses_and_static_loads(self, g: float) -> None:
        """Body masses and the static loads the suspensions carry.

        The two axleboxes of a wheelset (``m_axlebox_kg`` each) are lumped into it and taken off
        the bogie of the 2D set, so the total mass is the 2D set's::

            m_ws    = m_w + 2 m_ab
            m_bogie = m_bogie(2D) - 2 n_wb m_ab                        (n_wb wheelsets per bogie)
            M       = m_c + n_b (m_bogie + n_wb m_ws) = vehicle.mass_kg  (n_b bogies)

        Static loads, rigid-body statics: the carbody's centre of gravity lies midway between the
        pivots (the 2D set has no offset), so the moment balance about either pivot gives each
        bogie m_c g / n_b, shared by its N_FLEXICOILS springs; each bogie stands on 2 n_wb
        axleboxes, each axlebox on its wheel::

            F_sec = m_c g / (n_b N_FLEXICOILS)                 per flexicoil spring
            F_pri = (m_c g / n_b + m_bogie g) / (2 n_wb)       per axlebox
            W     = F_pri + m_ws g / 2                          per wheel (the static wheel load)

        Sets ``m_ws``, ``m_bogie``, ``m_carbody``, ``mass_total``, ``F_sec``, ``F_pri``, ``W_wheel``.
        """
        p, v3 = self.vehicle, self.v3
        m_ab = v3.m_axlebox_kg
        self.m_ws = p.m_w_kg + 2.0 * m_ab
        self.m_bogie = p.m_bogie_kg - (2 * N_WHEELSETS_PER_BOGIE) * m_ab
        if self.m_bogie <= 0.0:
            raise ValueError("vehicle_3d.m_axlebox_kg: four axleboxes outweigh the bogie of the 2D set")
        m_c = self.m_carbody = p.m_carbody_kg
        self.mass_total = m_c + N_BOGIES * (self.m_bogie + N_WHEELSETS_PER_BOGIE * self.m_ws)
        self.F_sec = m_c * g / (N_BOGIES * N_FLEXICOILS)
        self.F_pri = (m_c * g / N_BOGIES + self.m_bogie * g) / (2 * N_WHEELSETS_PER_BOGIE)
        self.W_wheel = self.F_pri + self.m_ws * g / 2.0

    def _geometry(self, x_disp: float, y_disp: float, z_disp: float, preload: float) -> None:
        """Positions of the bodies in the reference configuration, the wheel–roller pairs and the
        initial speeds.

        Along x (carbody centre at 0, front positive; 2D set): bogie pivots at x_b = +-a
        (``half_pivot_distance_m``), wheelsets at x_b +- b (``half_wheelbase_m``), wheelset 1 at
        the front (:func:`cdso_twin.vehicle.wheelset_x_positions`, the virtual vehicle's); the rig
        sets a roller pair under each wheelset, so the rollers stand at the wheelsets' x. The
        vehicle stands ``x_disp`` ahead of and ``y_disp`` left of the roller crowns.

        Heights (z = 0 at the roller crowns): the Hertz approach delta0 of the static wheel load W
        (:meth:`_static_contact`), the support deflection dz_sup = W / k_z and, standing x_disp
        off the crowns, the drop of the wheel centre on the circle of radius R = r_w + r_r about
        the roller axis, dz_x = R - sqrt(R^2 - x_disp^2)::

            z_ws = r_w - delta0 - dz_sup - dz_x
            z_b  = h_bogie - dz_sup - dz_x,     z_c = h_carbody - dz_sup - dz_x

        Speeds: omega_w0 = v0 / r_c0, omega_r0 = -v0 / rho_c0 with the rolling radii at the static
        contact. Laterally the wheelsets and bogies cannot stand beyond the wheels' free play on
        the treads: placed at y_disp, a flange would start inside its roller (8 mm: 1.6 mm deep,
        4 MN) and throw the wheelset across the rig (docs/contact.md "Flange contact"). They start
        at the edge of the free play instead (y_ws0), the carbody at y_disp; settle() lets the
        suspension find the rest.
        """
        p, r = self.vehicle, self.rig
        a = p.half_pivot_distance_m
        self.x_bogie = np.array([a, -a])
        self.x_ws = wheelset_x_positions(p)                      # wheelset 1 at the front
        self.pairs = make_pairs(r, p, self.x_ws)
        self.delta0, c0 = self._static_contact(self.W_wheel)
        self.r_c0, self.rho_c0 = c0["rolling_radius"], c0["roller_radius"]
        self.preload = float(preload)
        dz_sup = self.W_wheel / r.support.k_z_N_m
        R_sum = p.r_w_m + r.r_r_m
        dz_x = R_sum - math.sqrt(R_sum * R_sum - x_disp * x_disp)
        self.z_ws0 = p.r_w_m - self.delta0 - dz_sup - dz_x
        self.z_bogie0, self.z_carbody0 = p.h_bogie_m - dz_sup - dz_x, p.h_carbody_m - dz_sup - dz_x
        self.omega_w0 = self.v0 / self.r_c0
        self.omega_r0 = -self.v0 / self.rho_c0
        self.x_disp0, self.y_disp0, self.z_disp0 = x_disp, y_disp, z_disp
        fp_left, fp_right = tread_free_play(self.pairs[0], self.pairs[1])
        self.y_ws0 = min(max(y_disp, -fp_right), fp_left)

    def _body(self, mass, I, pos, omega_y=0.0, graphics=(), dy=0.0):
        """One rigid body (RotationRotationVector node, principal inertias I) at pos, spinning at
        omega_y about y, displaced by dy laterally from its reference position. Its weight is an
        Exudyn load with ``suspension = "connectors"``, else the rig element's (``_grav``)."""
        from exudyn.utilities import RigidBodyInertia
        self._pos0.append([pos[0], pos[1] + dy, pos[2]])
        self._mass.append(mass)
        return self.mbs.CreateRigidBody(inertia=RigidBodyInertia(mass=mass, inertiaTensor=np.diag(I)),
                                        referencePosition=list(pos), initialAngularVelocity=[0.0, omega_y, 0.0],
                                        initialDisplacement=[0.0, dy, 0.0],
                                        nodeType=self._exu.NodeType.RotationRotationVector,
                                        gravity=[0.0, 0.0, 0.0] if self.in_element else self._gvec,
                                        graphicsDataList=list(graphics))

    def _spring(self, kind: str, along: bool, a: int, pa, b: int, pb, k, c, offset=(0.0, 0.0, 0.0)) -> None:
        """One spring-damper of the suspension or the links between body a at pa and body b at pb
        (body indices and frames as :attr:`spring_lines`): ``along`` a SpringDamper along the line
        (stiffness k, damping c, unstressed in the initial configuration), else a
        CartesianSpringDamper (k, c, offset per global axis). Computed in the rig element
        (:func:`suspension_forces`) or, with ``suspension = "connectors"``, built as the Exudyn
        connector with the same data."""
        pa, pb = [float(x) for x in pa], [float(x) for x in pb]
        self.spring_lines.append((kind, a, tuple(pa), b, tuple(pb)))
        ga = pa if a < 0 else [x + y for x, y in zip(self._pos0[a], pa)]      # initial configuration:
        gb = pb if b < 0 else [x + y for x, y in zip(self._pos0[b], pb)]      # no rotation yet
        L0 = math.dist(ga, gb)
        kk = [float(k), 0.0, 0.0] if along else [float(x) for x in k]
        cc = [float(c), 0.0, 0.0] if along else [float(x) for x in c]
        self._springs.append([S_ALONG if along else S_CARTESIAN, a, b, *pa, *pb, *kk, *cc,
                              *(float(x) for x in offset), L0])
        if self.in_element:
            return
        items = self.b_ws + self.b_bg + [self.b_cb]
        it = [self._ground if a < 0 else items[a], self._ground if b < 0 else items[b]]
        if along:
            self.spring_items.append(self.mbs.CreateSpringDamper(itemNumbers=it, localPosition0=pa, localPosition1=pb,
                                                                 stiffness=k, damping=c, show=False))
        else:
            self.spring_items.append(self.mbs.CreateCartesianSpringDamper(
                itemNumbers=it, localPosition0=pa, localPosition1=pb, stiffness=list(k), damping=list(c),
                offset=list(offset), show=False))

    def _bodies(self, g: float) -> None:
        """The wheelsets, the bogie frames and the carbody (in this order), with gravity.

        Principal inertias (roll x, pitch y, yaw z)::

            wheelset  (I_ws_xz + I_ab, J_w, I_ws_xz + I_ab),  I_ab = 2 m_ab y_ab^2
                      (the two axleboxes as point masses at +-half_axlebox_spacing_m; not in J_w:
                      the axle spins in their bearings)
            bogie     (I_bogie_xx, I_bogie (2D pitch), I_bogie_zz)
            carbody   (I_carbody_xx, I_carbody (2D pitch), I_carbody_zz)

        Positions from :meth:`_geometry`, moved by (x_disp, y_disp); the wheelsets and bogies start
        displaced by y_ws0 - y_disp (the free-play limit), the wheelsets spinning at omega_w0.
        """
        p, v3 = self.vehicle, self.v3
        gr = self._exu.graphics
        self._gvec = [0.0, 0.0, -g]
        self._pos0: list[list[float]] = []          # initial body positions, in the element's order
        self._mass: list[float] = []
        x_disp, y_disp = self.x_disp0, self.y_disp0
        dy_ws = self.y_ws0 - y_disp
        m_ab = v3.m_axlebox_kg
        Iab = 2 * m_ab * v3.half_axlebox_spacing_m ** 2
        ya, wa = GFX_WHEEL_INNER_Y_M, GFX_WHEEL_WIDTH_M
        ws_gfx = [gr.Cylinder([0, -GFX_AXLE_HALF_LENGTH_M, 0], [0, 2 * GFX_AXLE_HALF_LENGTH_M, 0],
                              GFX_AXLE_RADIUS_M, gr.color.grey),
                  gr.Cylinder([0, ya, 0], [0, wa, 0], p.r_w_m, gr.color.steelblue, nTiles=32),
                  gr.Cylinder([0, -(ya + wa), 0], [0, wa, 0], p.r_w_m, gr.color.steelblue, nTiles=32)]
        self.b_ws = [self._body(self.m_ws, [v3.I_ws_xz_kgm2 + Iab, p.J_w_kgm2, v3.I_ws_xz_kgm2 + Iab],
                                [x + x_disp, y_disp, self.z_ws0], self.omega_w0, ws_gfx, dy_ws) for x in self.x_ws]
        bg_gfx = [gr.Brick([0, 0, 0], [2 * p.half_wheelbase_m + GFX_BOGIE_OVERHANG_M, GFX_BOGIE_WIDTH_M,
                                       GFX_BOGIE_HEIGHT_M], gr.color.darkgrey)]
        self.b_bg = [self._body(self.m_bogie, [v3.I_bogie_xx_kgm2, p.I_bogie_kgm2, v3.I_bogie_zz_kgm2],
                                [x + x_disp, y_disp, self.z_bogie0], 0.0, bg_gfx, dy_ws) for x in self.x_bogie]
        cb_gfx = [gr.Brick([0, 0, GFX_CARBODY_Z_M], [v3.carbody_length_m, GFX_CARBODY_WIDTH_M, GFX_CARBODY_HEIGHT_M],
                           list(GFX_CARBODY_RGBA))]
        self.b_cb = self._body(self.m_carbody, [v3.I_carbody_xx_kgm2, p.I_carbody_kgm2, v3.I_carbody_zz_kgm2],
                               [x_disp, y_disp, self.z_carbody0], 0.0, cb_gfx)
        node = lambda b_: self.mbs.GetObject(b_)["nodeNumber"]
        self.n_ws = [node(b_) for b_ in self.b_ws]
        self.n_bg = [node(b_) for b_ in self.b_bg]
        self.n_cb = node(self.b_cb)

    def _primary_suspension(self) -> None:
        """The primary suspension: one CartesianSpringDamper per axlebox (2 per wheelset, at
        y = +-half_axlebox_spacing_m on the axle axis), between the wheelset and its bogie.

        Stiffness (k_px, k_py, k_pz) and damping (c_px, c_py, c_pz) per axlebox, along the global
        axes (small rotations of the bogie). Preload: the vertical spring carries ``preload`` F_pri
        in the reference configuration (offset preload F_pri / k_pz), so with preload = 1 the
        reference is the static equilibrium and with preload < 1 gravity deflects the spring by
        (1 - preload) F_pri / k_pz.
        """
        p, v3 = self.vehicle, self.v3
        yp = v3.half_axlebox_spacing_m
        dz = self.z_ws0 - self.z_bogie0
        for w in range(N_WHEELSETS):
            j = w // N_WHEELSETS_PER_BOGIE
            for s in (1.0, -1.0):
                self._spring("primary", False, w, [0.0, s * yp, 0.0], N_WHEELSETS + j,
                             [self.x_ws[w] - self.x_bogie[j], s * yp, dz],
                             [p.k_px_N_m, v3.k_py_N_m, p.k_pz_N_m], [p.c_px_Ns_m, v3.c_py_Ns_m, p.c_pz_Ns_m],
                             [0.0, 0.0, self.preload * self.F_pri / p.k_pz_N_m])

    def _secondary_suspension(self) -> None:
        """The secondary suspension of each bogie in turn: its flexicoil springs, its traction
        rod, its anti-yaw dampers (the lateral bump-stops and the anti-roll bars are in the rig
        element: :func:`rig3d_forces`)."""
        for j in range(N_BOGIES):
            self._flexicoils(j)
            self._traction_rod(j)
            self._antiyaw_dampers(j)

    def _flexicoils(self, j: int) -> None:
        """N_FLEXICOILS (4) CartesianSpringDampers between bogie j and the carbody at
        (+-half_secondary_spacing_m, +-half_flexicoil_spacing_y_m) on the bogie, at the spring
        seats' height h_secondary_m.

        Each carries a quarter of the bogie's values: stiffness (k_sx, k_sy, k_sz) / 4, damping
        (0, c_sy, c_sz) / 4 (the lateral and vertical dampers are in the same elements). Vertical
        preload: ``preload`` F_sec (offset preload F_sec / (k_sz / 4)), as the primary springs.
        """
        p, v3 = self.vehicle, self.v3
        ls, ys = p.half_secondary_spacing_m, v3.half_flexicoil_spacing_y_m
        hs = p.h_secondary_m
        z_b, z_c = self.z_bogie0, self.z_carbody0
        n = N_FLEXICOILS
        for sx in (1.0, -1.0):
            for sy in (1.0, -1.0):
                self._spring("flexicoil", False, N_WHEELSETS + j, [sx * ls, sy * ys, hs - z_b], CARBODY,
                             [self.x_bogie[j] + sx * ls, sy * ys, hs - z_c],
                             [p.k_sx_N_m / n, v3.k_sy_N_m / n, p.k_sz_N_m / n],
                             [0.0, v3.c_sy_Ns_m / n, p.c_sz_Ns_m / n],
                             [0.0, 0.0, self.preload * self.F_sec / (p.k_sz_N_m / n)])

    def _traction_rod(self, j: int) -> None:
        """The traction rod of bogie j: a SpringDamper (k_tr, c_tr) along x at h_traction_rod_m,
        from the bogie pivot to its carbody bracket ``traction_rod_length_m`` inboard (towards the
        carbody centre), unstressed in the reference configuration (reference length = installed
        length); pinned at both ends, so it carries only the force along it (small angles: the
        longitudinal force). With ``k_tr_y_N_m`` > 0 a lateral CartesianSpringDamper at the pivot
        adds a lateral stiffness."""
        p, v3 = self.vehicle, self.v3
        ht = p.h_traction_rod_m
        z_b, z_c = self.z_bogie0, self.z_carbody0
        xb = self.x_bogie[j]
        self._spring("traction_rod", True, N_WHEELSETS + j, [0.0, 0.0, ht - z_b], CARBODY,
                     [xb - math.copysign(v3.traction_rod_length_m, xb), 0.0, ht - z_c], p.k_tr_N_m, p.c_tr_Ns_m)
        if v3.k_tr_y_N_m > 0.0:
            self._spring("traction_rod_lateral", False, N_WHEELSETS + j, [0.0, 0.0, ht - z_b], CARBODY,
                         [xb, 0.0, ht - z_c], [0.0, v3.k_tr_y_N_m, 0.0], [0.0, 0.0, 0.0])

    def _antiyaw_dampers(self, j: int) -> None:
        """The two anti-yaw dampers of bogie j: SpringDampers with damping c_antiyaw only, along x
        at y = +-half_antiyaw_spacing_m and the height h_secondary_m, from the bogie frame side (at
        the bogie centre) to their carbody brackets ``antiyaw_damper_length_m`` outboard. A bogie
        yaw psi stretches them by +-y_a psi: the yaw damping moment is 2 c_antiyaw y_a^2 psi'."""
        p, v3 = self.vehicle, self.v3
        hs = p.h_secondary_m
        z_b, z_c = self.z_bogie0, self.z_carbody0
        xb = self.x_bogie[j]
        for sy in (1.0, -1.0):
            ya = sy * v3.half_antiyaw_spacing_m
            self._spring("antiyaw", True, N_WHEELSETS + j, [0.0, ya, hs - z_b], CARBODY,
                         [xb + math.copysign(v3.antiyaw_damper_length_m, xb), ya, hs - z_c], 0.0, v3.c_antiyaw_Ns_m)

    def _axial_links(self) -> None:
        """The axial links front and rear (paper 3.1.2, Table 2; ``rig.links``).

        Each link is attached at a carbody end, (+-carbody_length_m / 2, 0, h_link - z_c) in the
        carbody frame, and runs ``length_m`` outwards to its anchor on the rig at
        (x_disp +- (L / 2 + length_m), y_disp, h_link + z_disp): a SpringDamper (k_c, c_c) along
        the link, unstressed as installed (so a z_disp inclines it without a preload), plus a
        CartesianSpringDamper at the carbody end anchored at the end's own position (x_disp + x_end,
        y_disp, z_c + z_end): stiffness and damping k_c, c_c laterally and, for ``dof = 5``, vertically
        (dof 5 holds x, y, z, pitch and yaw of the carbody; dof 2 x, y and yaw). Fills
        ``_link_geom`` for :func:`link_forces_kernel`.
        """
        lk = self.rig.links
        half_len = 0.5 * self.v3.carbody_length_m
        x_disp, y_disp, z_disp, z_c = self.x_disp0, self.y_disp0, self.z_disp0, self.z_carbody0
        self.link_items = []
        self._link_geom = np.zeros((2, 16))
        for sx in (1.0, -1.0):
            end = [sx * half_len, 0.0, lk.height_m - z_c]
            anchor = [x_disp + sx * (half_len + lk.length_m), y_disp, lk.height_m + z_disp]
            self._spring("link", True, BODY_GROUND, anchor, CARBODY, end, lk.k_c_N_m, lk.c_c_Ns_m)
            kz = lk.k_c_N_m if lk.dof == 5 else 0.0
            cz = lk.c_c_Ns_m if lk.dof == 5 else 0.0
            self._spring("link_lateral", False, BODY_GROUND, [x_disp + end[0], y_disp, z_c + end[2]], CARBODY, end,
                         [0.0, lk.k_c_N_m, kz], [0.0, lk.c_c_Ns_m, cz])
            if not self.in_element:
                self.link_items.append((self.spring_items[-2], self.spring_items[-1]))
            g = self._link_geom[0 if sx > 0 else 1]
            g[0:3] = anchor
            g[3:6] = end
            # the reference length Exudyn's connector computed (the same to round-off) or ours
            g[6] = self._springs[-2][S_L0] if self.in_element else \
                self.mbs.GetObject(self.spring_items[-2])["referenceLength"]
            g[7], g[8] = lk.k_c_N_m, lk.c_c_Ns_m
            g[9:12] = [x_disp + end[0], y_disp, z_c + end[2]]
            g[12], g[13], g[14], g[15] = lk.k_c_N_m, kz, lk.c_c_Ns_m, cz

    def _rollers(self) -> None:
        """The 8 rollers, one under each wheel at its wheelset's x, each on three Node1D
        coordinates: the spin (RotationalMass1D, inertia J_r + J_mot, axis along global y, at the
        height of the pair's roller axis) starting at omega_r0, and the support's x and z (Mass1D,
        m_r each) on the load-cell springs of the rig element, z starting at the static deflection
        -W / k_z. Support damping from the damping ratio: c = 2 zeta sqrt(k m_r) (``_sup``)."""
        from exudyn.utilities import (
            Node1D,
            ObjectMass1D,
            ObjectRotationalMass1D,
            VObjectMass1D,
            VObjectRotationalMass1D,
        )
        r, mbs = self.rig, self.mbs
        gr = self._exu.graphics
        ks = r.support
        self._sup = np.array([ks.k_x_N_m, 2 * ks.damping_ratio * math.sqrt(ks.k_x_N_m * r.m_r_kg),
                              ks.k_z_N_m, 2 * ks.damping_ratio * math.sqrt(ks.k_z_N_m * r.m_r_kg)])
        z_axis = [pr.params[4] for pr in self.pairs]
        self.n_th, self.n_x, self.n_z = [], [], []
        for i in range(N_ROLLERS):
            side = 1.0 if i % 2 == 0 else -1.0
            # local z of the rotational mass = global +y (the roller axis)
            gfx = [gr.Cylinder([0, 0, side * GFX_ROLLER_INNER_Y_M], [0, 0, side * GFX_ROLLER_WIDTH_M], r.r_r_m,
                               gr.color.orange, nTiles=32)]
            nt = mbs.AddNode(Node1D(referenceCoordinates=[0.0], initialVelocities=[self.omega_r0]))
            mbs.AddObject(ObjectRotationalMass1D(nodeNumber=nt, inertia=r.J_roller,
                                                 referencePosition=[self.x_ws[i // 2], 0.0, z_axis[i]],
                                                 referenceRotation=np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]]),
                                                 visualization=VObjectRotationalMass1D(graphicsData=gfx)))
            nx_ = mbs.AddNode(Node1D(referenceCoordinates=[0.0]))
            mbs.AddObject(ObjectMass1D(nodeNumber=nx_, mass=r.m_r_kg,
                                       visualization=VObjectMass1D(show=False)))
            nz_ = mbs.AddNode(Node1D(referenceCoordinates=[0.0],
                                     initialCoordinates=[-self.W_wheel / ks.k_z_N_m]))
            mbs.AddObject(ObjectMass1D(nodeNumber=nz_, mass=r.m_r_kg,
                                       visualization=VObjectMass1D(show=False)))
            self.n_th.append(nt)
            self.n_x.append(nx_)
            self.n_z.append(nz_)

    def _rig_element(self, warm_start: bool) -> None:
        """The rig element: one ObjectGenericODE2 (no mass of its own) over the NCOORD coordinates
        of the wheelsets, bogies, carbody and rollers (layout NW, NB, NC, NTH, NX, NZ), whose
        force user function :func:`rig3d_forces` returns the 8 wheel–roller contacts, the roller
        supports, the motor torques T_motor, the brake torques C_s with their reactions on the
        bogies, the lateral bump-stops and the anti-roll bars. Then assembles the system and maps
        the element's coordinates to the global ODE2 indices (``_idx``, for :meth:`measure`)."""
        from exudyn.utilities import ObjectGenericODE2, VObjectGenericODE2
        exu, mbs, r, v3 = self._exu, self.mbs, self.rig, self.v3
        self.T_motor = np.zeros(N_ROLLERS)
        self.C_s = np.zeros(N_WHEELSETS)
        self._P8 = np.ascontiguousarray(np.array([pr.params for pr in self.pairs]))
        L, R = self.pairs[0], self.pairs[1]
        self._tables = (L.wheel_table, L.roller_table, R.wheel_table, R.roller_table, L.kalker)
        self._veh = np.array([self.x_bogie[0], self.x_bogie[1], v3.bumpstop_clearance_m,
                              v3.k_bumpstop_N_m, v3.k_antiroll_Nm_rad, r.brake_omega_eps_rad_s])
        bodies = self.n_ws + self.n_bg + [self.n_cb]
        nodes = bodies + self.n_th + self.n_x + self.n_z
        ref = np.zeros(NCOORD)
        for k, n in enumerate(bodies):
            ref[6 * k:6 * k + 6] = mbs.GetNode(n)["referenceCoordinates"]
        self._ref = ref
        self._gf = np.zeros(NCOORD)
        self._cache = np.zeros((N_ROLLERS, NCACHE)) if warm_start else np.zeros((0, NCACHE))
        # the spring-dampers and weights the element computes (none with suspension = "connectors")
        self._spr = np.array(self._springs, dtype=float).reshape(-1, NSPR) if self.in_element \
            else np.zeros((0, NSPR))
        self._grav = np.array(self._mass) * (-self._gvec[2]) if self.in_element else np.zeros(N_BODIES)
        self._Rb = np.zeros((N_BODIES, 9))
        # the element's last evaluation (state and results) and the plant's outputs: two flat buffers
        # of the same layout (plant_buffers), their parts as views
        self._last, lv = plant_buffers(len(self._spr))
        self._out, ov = plant_buffers(len(self._spr))
        self._q_uf, self._qt_uf, self._diag_uf, self._res_uf = lv["q"], lv["qt"], lv["diag"], lv["res"]
        self._Capp_uf, self._F_spr_uf = lv["C_applied"], lv["F_spr"]
        self._q, self._qt, self.diag, self.res = ov["q"], ov["qt"], ov["diag"], ov["res"]
        self.C_applied, self.F_spr = ov["C_applied"], ov["F_spr"]
        self.theta_r, self.omega_r, self.omega_w = ov["theta_r"], ov["omega_r"], ov["omega_w"]
        self.T_c, self.N_c, self.T_lc, self.N_lc = ov["T_c"], ov["N_c"], ov["T_lc"], ov["N_lc"]
        args = (self._ref, self._P8, *self._tables, self._sup, self.T_motor, self.C_s, self._veh,
                self._gf, self._diag_uf, self._res_uf, self._Capp_uf, self._cache, self._spr, self._grav,
                self._Rb, self._F_spr_uf, self._q_uf, self._qt_uf)
        self._element_args = args
        self._n_calls = [0]
        kernel = FastCall(rig3d_forces)          # its compiled entry point: 0.6 us a call less
        asarray = np.asarray
        calls = self._n_calls

        def rig_uf(mbs_, t, itemNumber, q, q_t):
            calls[0] += 1
            return kernel(asarray(q), asarray(q_t), *args).tolist()

        self._rig_uf = rig_uf
        jac_uf: Any = 0                  # 0: Exudyn's numerical differentiation of the element
        self._n_jac = [0]
        if self.solver.jacobian_of("3d") == "element":
            jargs = (np.zeros((0, 9)), *self.jacobian_args())
            jac = rig3d_jacobian
            njac = self._n_jac

            def rig_jac(mbs_, t, itemNumber, q, q_t, fODE2, fODE2_t):
                njac[0] += 1
                return jac(asarray(q), asarray(q_t), fODE2, fODE2_t, *jargs)

            self._rig_jac = rig_jac
            jac_uf = rig_jac
        self.rig_item = mbs.AddObject(ObjectGenericODE2(nodeNumbers=nodes,
                                                        massMatrix=exu.MatrixContainer(np.zeros((NCOORD, NCOORD))),
                                                        forceUserFunction=rig_uf,
                                                        jacobianUserFunction=jac_uf,
                                                        visualization=VObjectGenericODE2(show=False)))
        mbs.Assemble()
        # global ODE2 indices of the element coordinates, for measure()
        idx: list[int] = []
        for n in nodes:
            i0 = mbs.GetNodeODE2Index(n)
            idx.extend(range(i0, i0 + (6 if n in bodies else 1)))
        self._idx = np.array(idx)
        self._beta = 1.0 - math.exp(-2.0 * math.pi * r.drive_bandwidth_hz * self.dt)

    def jacobian_args(self) -> tuple:
        """The arguments of :func:`rig3d_jacobian` after (q, q_t, fq, fv, tangent): the element's
        data and work buffers of its own (not the measured outputs), the column colouring of the
        two parts (sets ``_pattern`` and ``_cols``)."""
        self._pattern = jacobian_pattern(self._spr)
        pat_c, pat_r = jacobian_pattern(self._spr, 0), jacobian_pattern(self._spr, 1)
        self._cols = (colour_columns(pat_c), colour_columns(pat_r))
        return (self._ref, self._P8, *self._tables, self._sup, self.T_motor, self.C_s, self._veh,
                np.zeros(NCOORD), np.zeros((N_ROLLERS, DIAG_SIZE)), np.zeros((N_ROLLERS, NRES)),
                np.zeros(N_WHEELSETS), self._cache, self._spr, self._grav, np.zeros((N_BODIES, 9)),
                np.zeros((len(self._spr), 3)), self._cols[0], pat_c, self._cols[1], pat_r,
                np.zeros((NCOORD, NCOORD)), np.zeros(NCOORD), np.zeros(NCOORD), np.zeros(NCOORD),
                self._cache.copy())

    def _outputs(self) -> None:
        """The plant's output arrays at their static values (W on every wheel, speeds v0) and the
        work buffers of :meth:`measure`, :meth:`supervise` and :meth:`record`."""
        self.omega_r[:] = self.omega_r0            # (views of the output buffer, see _rig_element)
        self.omega_w[:] = self.omega_w0
        self.N_c[:] = self.W_wheel
        self.N_lc[:] = self.W_wheel
        self._gf_m = np.zeros(NCOORD)
        self._calls_measured = -1
        self._ga: Any = None                      # the numba integrator's state, once it has run,
        self._ga_for: Any = None                  # for these settings (integrator.state_of)
        self._ga_live = False                     # True while it runs
        #: static wheel load (N), the reference of the wheel-unloading monitor
        self.static_wheel_load = self.W_wheel
        self._y_ws = np.zeros(N_WHEELSETS)
        self._F_link = np.zeros(4)
        self._F_rec = np.zeros(4)
        # the per-tick kernels through their compiled entry points (cdso_twin.jit)
        self._sample, self._supervise = FastCall(sample_outputs), FastCall(supervise_outputs)
        self._record, self._rec_first = FastCall(record_3d), None

    # ---- set-up helpers -------------------------------------------------------------------------
    def _static_contact(self, W: float):
        """Hertz approach delta (m) of the centred level wheelset under the wheel load W (N), and
        the contact there."""
        from scipy.optimize import brentq
        pair = self.pairs[0]
        buf = np.zeros(DIAG_SIZE)
        z0 = self.vehicle.r_w_m

        def fz(dz):
            return pair.evaluate([pair.params[2], 0.0, z0 + dz], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.0, out=buf)[2]

        dz = brentq(lambda d: fz(d) - W, -2e-3, -1e-9, xtol=1e-14)
        fz(dz)
        return -dz, dict(zip(("rolling_radius", "roller_radius"),
                             (buf[D["rolling_radius"]], buf[D["roller_radius"]])))

    # ---- plant interface ------------------------------------------------------------------------
    def measure(self, exact: bool = False) -> None:
        """Refresh the plant outputs from the current Exudyn state.

        The state and the contact results are those of the rig element's last evaluation, which
        Newton made at the converged state of the step just finished (no copy of Exudyn's
        coordinate vectors: 5 us a tick less); ``exact=True``, or no evaluation since the last
        call, reads the state from Exudyn and evaluates the element there (the same numbers to
        the Newton tolerance, 25 us more per call)."""
        copy = not (exact or self._n_calls[0] == self._calls_measured)
        if not copy:
            if self._ga_live:                    # the numba integrator's state (cdso_twin.integrator)
                self._q[:] = self._ga.q0
                self._qt[:] = self._ga.v0
            else:
                sd = self.mbs.systemData
                cfg = self._exu.ConfigurationType.Current
                self._q[:] = np.asarray(sd.GetODE2Coordinates(cfg))[self._idx]
                self._qt[:] = np.asarray(sd.GetODE2Coordinates_t(cfg))[self._idx]
            rig3d_forces(self._q, self._qt, self._ref, self._P8, *self._tables, self._sup, self.T_motor,
                         self.C_s, self._veh, self._gf_m, self.diag, self.res, self.C_applied, self._cache,
                         self._spr, self._grav, self._Rb, self.F_spr, self._q, self._qt)
        self._calls_measured = self._n_calls[0]
        self._sample(self._last, self._out, copy)

    def hold_speed(self, C_s: np.ndarray) -> np.ndarray:
        """Brakes applied at C_s (4,) N m and the motor torques that balance them (each roller
        carries half a wheelset's torque): T_motor = r_r C_s / (2 r_w). Returns T_motor (8,)."""
        self.C_s[:] = C_s
        self.T_motor[:] = np.repeat(np.asarray(C_s, dtype=float), 2) * self.rho_c0 / (2.0 * self.r_c0)
        return self.T_motor.copy()

    def actuate(self, u: np.ndarray, C_s: np.ndarray) -> None:
        """Drive commands u (8,) N m and brake torques C_s (4,) N m for the next HIL period."""
        r = self.rig
        _drive(u, self.T_motor, self._beta, self.omega_r, r.T_nom_Nm, r.omega_base_rad_s, r.omega_max_rad_s)
        self.C_s[:] = C_s

    def settle(self, duration: float) -> None:
        """Integrate ``duration`` s without the HIL (inputs held), then restart the clock at t = 0
        from the state reached: the vehicle settles on the rollers before a test."""
        if duration <= 0.0:
            return
        self.run(lambda t: True, duration)
        sd = self.mbs.systemData
        C, I = self._exu.ConfigurationType.Current, self._exu.ConfigurationType.Initial
        sd.SetODE2Coordinates(sd.GetODE2Coordinates(C), I)
        sd.SetODE2Coordinates_t(sd.GetODE2Coordinates_t(C), I)
        self.measure(exact=True)

    def run(self, tick, t_end: float) -> None:
        """Integrate to t_end (s) from Exudyn's initial configuration, calling ``tick(t)`` at every
        HIL sample (False stops): by Exudyn's solver (:func:`cdso_twin.solver.run_sampled`) or, with
        ``[solver] integrator = "numba"``, by :mod:`cdso_twin.integrator`, which leaves the state
        reached in Exudyn's current configuration as Exudyn's solver does."""
        if self.solver.integrator_of("3d") == "numba":
            self._run_numba(tick, t_end)
        else:
            run_sampled(self.mbs, self.solver, "3d", self.dt, t_end, tick)

    def _run_numba(self, tick, t_end: float) -> None:
        """:meth:`run` by the numba integrator (:func:`cdso_twin.integrator.run`)."""
        from . import integrator as ga
        st, run_steps = ga.state_of(self, N_BODIES, self._ref, self._element_args, self.jacobian_args())
        ga.run(self, st, run_steps, tick, t_end)

    def _ga_global(self) -> tuple[np.ndarray, np.ndarray]:
        """The numba integrator's coordinates and velocities in Exudyn's global ODE2 order."""
        from .integrator import global_state
        return global_state(self._ga, self._idx, NCOORD)

    def ode2_coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """The system's ODE2 coordinates and velocities now (Exudyn's order and convention: the
        displacements from the reference configuration), during a run of either integrator."""
        if self._ga_live:
            return self._ga_global()
        sd, cur = self.mbs.systemData, self._exu.ConfigurationType.Current
        return np.asarray(sd.GetODE2Coordinates(cur)), np.asarray(sd.GetODE2Coordinates_t(cur))

    def supervise(self, work: np.ndarray, lim: np.ndarray, consts: np.ndarray, dt: float) -> int:
        """One tick of the rig safety supervisor (cdso_twin.safety) on the current outputs."""
        return self._supervise(self._out, self._ref, self._link_geom, self.y_disp0, self._F_link, self._y_ws,
                               self.T_motor, consts, work, lim, dt, self.r_c0, self.rho_c0, SUP_IDX)

    # ---- 3D outputs -------------------------------------------------------------------------------
    def link_forces(self) -> np.ndarray:
        """Axial-link forces on the carbody (N): front x, front y, rear x, rear y, from Exudyn's
        connectors or the rig element's spring-dampers (at the last :meth:`measure`)."""
        exu = self._exu
        out = np.zeros(4)
        if self.in_element:                      # the element's own: -f on the carbody (body b)
            rows = [j for j, line in enumerate(self.spring_lines) if line[0] in ("link", "link_lateral")]
            for k in range(2):
                f = self.F_spr[rows[2 * k]] + self.F_spr[rows[2 * k + 1]]
                out[2 * k], out[2 * k + 1] = -f[0], -f[1]
            return out
        for k, (sd, cart) in enumerate(self.link_items):
            # connector force vectors (tension positive, along marker0 -> marker1): the force on
            # the carbody (marker 1) is their negative
            f = np.asarray(self.mbs.GetObjectOutput(sd, exu.OutputVariableType.Force))
            f = f + np.asarray(self.mbs.GetObjectOutput(cart, exu.OutputVariableType.Force))
            out[2 * k] = -f[0]
            out[2 * k + 1] = -f[1]
        return out

    def record(self, ch, r: int) -> None:
        """Fill the 3D signals of recorder row r (``ch(name)`` gives the chunk): one numba call,
        :func:`record_3d` (the chunks looked up again only when the recorder starts new ones)."""
        first = ch(REC3D_SCALARS[0])
        if first is not self._rec_first:
            self._rec_first = first
            self._rec_dst = (tuple(ch(k) for k in REC3D_SCALARS), tuple(ch(k) for k in REC3D_ARRAYS))
        d1, d2 = self._rec_dst
        self._record(r, d1, d2, self._out, self._ref, self.x_disp0, self.y_disp0, self._link_geom, self._F_rec)
