"""Rig safety supervisor: the monitors a rig operator trusts, evaluated at every HIL tick.

Each monitor watches one quantity at each of its places (a roller, a wheelset, a link, the rig)
and has a ``warn`` and a ``trip`` threshold in ``models/rig_safety.toml`` (sources or "estimate"
beside each) and a persistence time ``persist_s`` (the value must stay beyond the threshold that
long; 0 = at once):

======================= ========= ===================================================== ========
monitor                 places    value                                                 plants
======================= ========= ===================================================== ========
wheel_unloading         8 wheels  Delta Q / Q = (Q_static - Q) / Q_static                3d
derailment_quotient     8 wheels  (|Y| / Q) / Nadal limit (tan g - mu) / (1 + mu tan g)  3d
flange_contact          8 wheels  normal force of the flange contact (N)                3d
lateral_displacement    4 ws      |y| of the wheelset on the rollers (m)                 3d
roller_overspeed        8 rollers |omega_r| / omega_max                                  both
motor_torque_limit      8 motors  time continuously at the torque envelope (s)           both
drive_power             rig       sum |T_motor omega_r| / rig.drive_power_supply_W       both
axial_link_force        2 links   |F_link| / rig.links.rating_N                           3d
load_cell_range         8 cells   max(|T_lc| / range_x, |N_lc| / range_z)                both
macro_slip              8 wheels  |wheel-roller creepage| (the demanded torque cannot    both
                                  be carried: the creep runs away); below
                                  slip_v_floor_m_s relative to that speed
======================= ========= ===================================================== ========

Nadal's limit is taken at the actual contact angle g of the wheel's steepest contact point when
that is a flange contact (g > 45 deg), otherwise at the profile's flange angle
(``flange_angle_deg``): a wheel can only climb on its flange, and a tread contact (g of a few
degrees) has no meaningful climb limit. mu is the rig's wheel-roller friction ``rig.mu_rig``.

A warn is logged on its rising edge (re-armed when the value falls below 95 % of the warn
threshold); a trip stops the test the way the rig does (a controlled stop: the brake is released
and the motors ramp the rollers down at ``stop_deceleration_m_s2``), and the run ends with
``status = "tripped"``. Every event goes to the run file's ``/events`` table.

Cost: one numba call per tick, which computes every value and checks it
(``bench/bench_hil_tick.py`` gives the figure).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .constants import N_ROLLERS, N_WHEELSETS
from .params import ParameterError, Validated, param
from .plant import MULTIBODY_PLANTS, PLANTS
from .rig import motor_torque_limit


@dataclass(frozen=True, kw_only=True)
class MonitorLimits(Validated):
    """Warn and trip thresholds of one monitor."""

    warn: float = param(ge=0.0, doc="a warn event when the value exceeds this (every monitored value is >= 0)")
    trip: float = param(ge=0.0, doc="the test is stopped when the value exceeds this")
    persist_s: float = param(unit="s", ge=0.0, doc="the value must stay beyond a threshold this long")

    def _check(self, source: str, prefix: str) -> None:
        if self.trip < self.warn:
            raise ParameterError(source, f"{prefix}.trip" if prefix else "trip",
                                 f"must not be below warn ({self.warn:g})")


@dataclass(frozen=True, kw_only=True)
class SafetyParams(Validated):
    """Rig safety supervisor (models/rig_safety.toml gives the source of every value)."""

    enabled: bool = param(True, doc="false: no monitor runs (every run says so)")
    wheel_unloading: MonitorLimits
    derailment_quotient: MonitorLimits
    flange_angle_deg: float = param(unit="deg", gt=45.0, lt=90.0,
                                    doc="flange angle of the wheel profile (Nadal's limit off the flange)")
    flange_contact: MonitorLimits
    lateral_displacement: MonitorLimits
    roller_overspeed: MonitorLimits
    motor_torque_limit: MonitorLimits
    drive_power: MonitorLimits
    axial_link_force: MonitorLimits
    load_cell_range: MonitorLimits
    macro_slip: MonitorLimits
    slip_v_floor_m_s: float = param(unit="m/s", gt=0.0,
                                    doc="macro-slip: below this speed the creepage is taken relative to it")
    stop_deceleration_m_s2: float = param(unit="m/s^2", gt=0.0,
                                          doc="controlled stop after a trip: roller surface deceleration")
    stop_max_s: float = param(unit="s", gt=0.0,
                              doc="the controlled stop is simulated at most this long after the trip")


#: the plants that feed a monitor: every plant (the drives, speeds and load cells every plant has),
#: or only the multibody plants (wheel loads, contact geometry, lateral positions, links)
_ALL, _MB = PLANTS, MULTIBODY_PLANTS

#: monitor -> (unit of its value, places, plants that model it, description)
MONITORS: dict[str, tuple[str, str, tuple[str, ...], str]] = {
    "wheel_unloading": ("1", "wheel", _MB, "wheel unloading Delta Q / Q"),
    "derailment_quotient": ("1", "wheel", _MB, "Y/Q as a fraction of Nadal's limit"),
    "flange_contact": ("N", "wheel", _MB, "flange contact normal force on a roller"),
    "lateral_displacement": ("m", "wheelset", _MB, "lateral wheelset displacement |y|"),
    "roller_overspeed": ("1", "wheel", _ALL, "roller speed / omega_max"),
    "motor_torque_limit": ("s", "wheel", _ALL, "time continuously at the motor torque limit"),
    "drive_power": ("1", "rig", _ALL, "total drive power / supply rating"),
    "axial_link_force": ("1", "link", _MB, "axial-link force / rating"),
    "load_cell_range": ("1", "wheel", _ALL, "load-cell force / range"),
    "macro_slip": ("1", "wheel", _ALL, "wheel-roller creepage |e_rig|"),
}
_COUNT = {"wheel": N_ROLLERS, "wheelset": N_WHEELSETS, "link": 2, "rig": 1}
_OFFSETS: dict[str, int] = {}
_n = 0
for _name, _row in MONITORS.items():
    _OFFSETS[_name] = _n
    _n += _COUNT[_row[1]]
#: number of monitored values (all monitors, all places)
N_VALUES = _n
#: value index -> (monitor, place index)
_VALUE_OWNER = [(m, k) for m, (_, place, _, _) in MONITORS.items() for k in range(_COUNT[place])]
# value offsets, as module constants for the kernels
O_UNLOAD, O_YQ, O_FLANGE, O_LAT, O_SPEED, O_TLIM, O_POWER, O_LINK, O_CELL, O_SLIP = (
    _OFFSETS[k] for k in MONITORS)
# columns of the work array: value, ticks beyond warn, ticks beyond trip, state (0 armed, 1 warned,
# 2 tripped), auxiliary (the torque-limit timers), largest value seen, new event of this tick
# (1 warn, 2 trip; cleared by Supervisor.log)
W_VAL, W_NWARN, W_NTRIP, W_STATE, W_AUX, W_MAX, W_NEW = range(7)
N_WORK = 7
# columns of the limits array: warn, trip, persistence (ticks), monitored (1/0)
L_WARN, L_TRIP, L_PERSIST, L_ON = range(4)


def nadal_limit(gamma_rad: float, mu: float) -> float:
    """Nadal's flange-climb limit (Y/Q)_lim = (tan g - mu) / (1 + mu tan g) at the contact angle g
    (rad) and friction mu (docs/decisions.md#safety-limits: 1.2 at 70 deg and mu = 0.36)."""
    t = math.tan(gamma_rad)
    return (t - mu) / (1.0 + mu * t)


def place_label(monitor: str, k: int) -> str:
    place = MONITORS[monitor][1]
    if place == "wheel":
        return f"roller {k // 2 + 1}{'LR'[k % 2]}"
    if place == "wheelset":
        return f"wheelset {k + 1}"
    if place == "link":
        return ("front link", "rear link")[k]
    return "rig"


def monitored(plant: str) -> tuple[list[str], list[str]]:
    """(monitors that run on this plant, monitors reported as not monitored)."""
    on = [m for m, v in MONITORS.items() if plant in v[2]]
    return on, [m for m in MONITORS if m not in on]


def limits_array(p: SafetyParams, plant: str, dt: float) -> np.ndarray:
    """(N_VALUES, 4) warn, trip, persistence in ticks, monitored flag."""
    lim = np.zeros((N_VALUES, 4))
    on, _ = monitored(plant)
    for m, (_, place, _, _) in MONITORS.items():
        o, n = _OFFSETS[m], _COUNT[place]
        ml: MonitorLimits = getattr(p, m)
        lim[o:o + n, L_WARN] = ml.warn
        lim[o:o + n, L_TRIP] = ml.trip
        lim[o:o + n, L_PERSIST] = round(ml.persist_s / dt)
        lim[o:o + n, L_ON] = 1.0 if (p.enabled and m in on) else 0.0
    return lim


@njit(cache=True)
def _check(work, lim) -> int:
    """Update the counters and states; 2: a new trip, 1: a new warn, 0: nothing new."""
    new = 0
    for m in range(work.shape[0]):
        if lim[m, L_ON] == 0.0:
            continue
        v = work[m, W_VAL]
        st = work[m, W_STATE]
        if v > work[m, W_MAX]:
            work[m, W_MAX] = v
        if v > lim[m, L_WARN]:
            work[m, W_NWARN] += 1.0
        else:
            work[m, W_NWARN] = 0.0
            if st == 1.0 and v < 0.95 * lim[m, L_WARN]:
                work[m, W_STATE] = 0.0
                st = 0.0
        if v > lim[m, L_TRIP]:
            work[m, W_NTRIP] += 1.0
        else:
            work[m, W_NTRIP] = 0.0
        if st < 2.0 and work[m, W_NTRIP] > lim[m, L_PERSIST]:
            work[m, W_STATE] = 2.0
            work[m, W_NEW] = 2.0
            new = 2
        elif st == 0.0 and work[m, W_NWARN] > lim[m, L_PERSIST]:
            work[m, W_STATE] = 1.0
            work[m, W_NEW] = 1.0
            if new == 0:
                new = 1
    return new


@njit(cache=True)
def _common(omega_w, omega_r, T_motor, T_lc, N_lc, c, work, dt, r_w, r_r):
    """Monitors both plants have. c: consts (see Supervisor)."""
    T_nom, omega_base, omega_max, P_supply, range_x, range_z, v_min = c[0], c[1], c[2], c[3], c[4], c[5], c[6]
    P = 0.0
    for i in range(N_ROLLERS):
        wr = omega_r[i]
        a = abs(wr)
        work[O_SPEED + i, W_VAL] = a / omega_max
        lim = motor_torque_limit(wr, T_nom, omega_base, omega_max)
        tm = T_motor[i]
        if abs(tm) >= 0.995 * lim or a >= omega_max:
            work[O_TLIM + i, W_AUX] += dt
        else:
            work[O_TLIM + i, W_AUX] = 0.0
        work[O_TLIM + i, W_VAL] = work[O_TLIM + i, W_AUX]
        P += abs(tm * wr)
        x = abs(T_lc[i]) / range_x
        z = abs(N_lc[i]) / range_z
        work[O_CELL + i, W_VAL] = x if x > z else z
        ww = omega_w[i // 2]
        s = -ww * r_w - wr * r_r
        V = 0.5 * (abs(ww) * r_w + a * r_r)
        if V < v_min:
            V = v_min
        work[O_SLIP + i, W_VAL] = abs(s) / V
    work[O_POWER, W_VAL] = P / P_supply


@njit(cache=True)
def supervise_reduced(omega_w, omega_r, T_motor, T_lc, N_lc, c, work, lim, dt, r_w, r_r) -> int:
    """One tick of the supervisor on the reduced plant; returns _check's code."""
    _common(omega_w, omega_r, T_motor, T_lc, N_lc, c, work, dt, r_w, r_r)
    return _check(work, lim)


@njit(cache=True)
def supervise_3d(omega_w, omega_r, T_motor, T_lc, N_lc, c, work, lim, dt, r_w, r_r, res, diag, y_ws,
                 F_link, idx) -> int:
    """One tick on the 3D plant. res, diag: the rig element's per-roller results; y_ws (4,) lateral
    wheelset positions; F_link (4,) link forces (front x, y, rear x, y); idx: diagnostics columns
    (N, contact angle, active, size of one point, R_FY, R_NC)."""
    _common(omega_w, omega_r, T_motor, T_lc, N_lc, c, work, dt, r_w, r_r)
    Q0, mu, tan_fl, rating = c[7], c[8], c[9], c[10]
    iN, iang, iact, nd, ify, inc = idx[0], idx[1], idx[2], idx[3], idx[4], idx[5]
    for i in range(N_ROLLERS):
        Q = res[i, inc]
        work[O_UNLOAD + i, W_VAL] = (Q0 - Q) / Q0
        g = 0.0
        Nf = 0.0
        for k in range(diag.shape[1] // nd):         # every contact point of the wheel
            if diag[i, k * nd + iact] > 0.0:
                a = abs(diag[i, k * nd + iang])
                if a > g:
                    g = a
                if a > 0.785398:
                    Nf += diag[i, k * nd + iN]
        work[O_FLANGE + i, W_VAL] = Nf
        t = math.tan(g) if g > 0.785398 else tan_fl
        nadal = (t - mu) / (1.0 + mu * t)
        yq = abs(res[i, ify]) / Q if Q > 1.0 else 0.0
        work[O_YQ + i, W_VAL] = yq / nadal
    for w in range(N_WHEELSETS):
        work[O_LAT + w, W_VAL] = abs(y_ws[w])
    for j in range(2):
        work[O_LINK + j, W_VAL] = math.sqrt(F_link[2 * j] ** 2 + F_link[2 * j + 1] ** 2) / rating
    return _check(work, lim)


#: dtype of the /events table of a run file
EVENT_DTYPE = np.dtype([("t", "f8"), ("monitor", "S24"), ("level", "S4"), ("value", "f8"),
                        ("limit", "f8"), ("unit", "S4"), ("place", "S12")])


class Supervisor:
    """The monitors of one run: fed by the HIL loop at every tick, events kept in a list."""

    MAX_EVENTS = 10000

    def __init__(self, p: SafetyParams, plant: str, dt: float, rig, r_w: float, r_r: float):
        self.p, self.plant, self.dt = p, plant, dt
        self.lim = limits_array(p, plant, dt)
        self.work = np.zeros((N_VALUES, N_WORK))
        self.on, self.off = monitored(plant)
        if not p.enabled:
            self.on, self.off = [], list(MONITORS)
        self.r_w, self.r_r = r_w, r_r
        self.consts = np.zeros(11)
        self.consts[:7] = (rig.T_nom_Nm, rig.omega_base_rad_s, rig.omega_max_rad_s, rig.drive_power_supply_W,
                           rig.sensors.load_cell_range_x_N, rig.sensors.load_cell_range_z_N, p.slip_v_floor_m_s)
        self.consts[8] = rig.mu_rig
        self.consts[9] = math.tan(math.radians(p.flange_angle_deg))
        self.consts[10] = rig.links.rating_N
        self.events: list[tuple] = []
        self.trip: tuple | None = None
        self.dropped = 0

    def set_static_wheel_load(self, Q0: float) -> None:
        self.consts[7] = Q0

    def log(self, t: float) -> None:
        """Log the events the last check reported (called only when it reported one)."""
        new = self.work[:, W_NEW]
        for j in np.nonzero(new)[0]:
            m, k = _VALUE_OWNER[j]
            level = "trip" if new[j] == 2.0 else "warn"
            limit = self.lim[j, L_TRIP if level == "trip" else L_WARN]
            ev = (t, m, level, float(self.work[j, W_VAL]), float(limit), MONITORS[m][0], place_label(m, k))
            if level == "trip" and self.trip is None:
                self.trip = ev
            if len(self.events) < self.MAX_EVENTS:
                self.events.append(ev)
            else:
                self.dropped += 1
        new[:] = 0.0

    def events_array(self) -> np.ndarray:
        return np.array([(t, m.encode(), lv.encode(), v, lim, u.encode(), pl.encode())
                         for t, m, lv, v, lim, u, pl in self.events], dtype=EVENT_DTYPE)

    def peaks(self) -> dict[str, float]:
        """Largest value each monitor saw over its places (NaN: not monitored on this plant)."""
        out = {}
        for m, (_, place, _, _) in MONITORS.items():
            o, n = _OFFSETS[m], _COUNT[place]
            out[m] = float(self.work[o:o + n, W_MAX].max()) if m in self.on else math.nan
        return out
