"""The HIL loop: virtual vehicle, WSP, controllers and estimator around a roller-rig plant.

Block diagram (one HIL period dt; every arrow is a signal latched at the previous tick)::

                    C (brake demand, scenario)
                    │
                    ▼
      omega_w ──► [ WSP ] ──C_s──────────────────────────────┐
         ▲                                                    ▼
         │                                           ┌────────────────┐
         │     u ───────────────────────────────────►│  roller rig    │── theta_r, T_mis, N_mis ──┐
         │     ▲                                     │  (plant)       │── omega_w ─────────────┐  │
         │     │                                     └────────────────┘                        │  │
         │  [ controllers x8 ] ◄── omega_hat_w, C_hat_s ────── [ estimator ] ◄── sensors ◄────│──┘
         │     ▲                                                    │                          │
         │     └── T_sim, omega_ws ── [ virtual vehicle ] ◄── C_hat_s┘                          │
         └──────────────────────────────────────────────────────────────────────────────────────┘

Latch-then-advance semantics (FMI doStep / Chrono Synchronize-Advance). At tick k (time t_k):

1. the plant is sampled: its state at t_k gives the sensor readings and omega_w (outputs P_k);
2. every block (WSP, virtual vehicle, estimator, controllers) advances one period using only the
   outputs latched at tick k-1 (L_{k-1}, which holds P_{k-1}); the order of the blocks does not
   matter, and the one-sample delay of each real I/O path is modelled on purpose;
3. the new outputs, with P_k, are latched as L_k, and the plant is advanced over [t_k, t_k+1]
   with the actuator commands of L_k (u, C_s) held (zero-order hold).

So a sensor reading reaches the motors two samples later (estimator, then controller), as on
a rig whose sensors, estimator and controller are separate sampled devices.

Steps 2-3 (without the plant's actuation), with the divergence check, are
:meth:`HILLoop.advance_blocks`: one numba call on the blocks' own arrays with ``hil.tick = "fused"``
(the default, :mod:`cdso_twin.hil_tick`), or block by block with ``"blocks"``; the same numbers.
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from . import grading as _grading, validity as _validity
from .constants import G_ACC
from .controller import RollerControllers
from .estimator import RigSensors, TorqueEstimator
from .hil_tick import FusedTick
from .jit import FastCall
from .metrics import AFTER_TRANSIENT_MAXIMA
from .plant import DEFAULT_PLANT, PLANTS, Plant, make_plant  # noqa: F401  (PLANTS: reached from here too)
from .safety import Supervisor
from .scenario import Scenario
from .vehicle import VirtualVehicle
from .wsp_device import DeviceUnderTest, WSPDeviceError

#: run statuses: the run reached standstill / stopped with an error / was stopped by the rig safety
#: supervisor (a controlled stop) / was interrupted by the user (Ctrl-C)
STATUSES = ("completed", "failed", "tripped", "interrupted")

_interrupt = [False]


def request_interrupt() -> None:
    """Ask a running :meth:`HILLoop.run` to stop at its next tick (status "interrupted"); safe to
    call from a signal handler."""
    _interrupt[0] = True


def clear_interrupt() -> None:
    """Forget a pending :func:`request_interrupt` (a run also forgets it when it ends)."""
    _interrupt[0] = False


#: signal name -> (unit, number of columns (0: scalar), description)
SIGNALS: dict[str, tuple[str, int, str]] = {
    "t": ("s", 0, "time"),
    "v_vehicle": ("m/s", 0, "virtual vehicle (carbody) speed"),
    "x_vehicle": ("m", 0, "distance travelled by the virtual vehicle"),
    "omega_ws": ("rad/s", 4, "simulated wheelset angular speeds (virtual vehicle)"),
    "omega_w": ("rad/s", 4, "rig wheelset angular speeds (true)"),
    "omega_hat_w": ("rad/s", 8, "estimated wheelset angular speed, per roller"),
    "omega_r": ("rad/s", 8, "roller angular speeds (true)"),
    "mu_sim": ("1", 4, "simulated adhesion coefficient T_sim / N_cs"),
    "mu_est": ("1", 4, "estimated adhesion coefficient from the load cells"),
    "mu_mis": ("1", 4, "rig adhesion coefficient T_c / N_c (wheel-roller contact)"),
    "T_sim": ("N", 4, "simulated tangential force per wheelset (braking positive)"),
    "N_cs": ("N", 4, "simulated wheelset normal load"),
    "T_c": ("N", 8, "rig contact tangential force per roller (braking positive)"),
    "T_mis": ("N", 8, "load-cell longitudinal force per roller"),
    "C": ("N m", 4, "brake torque demand"),
    "C_s": ("N m", 4, "brake torque after the WSP's valves and the brake cylinders (the rig's brake command)"),
    "p_cyl": ("bar", 4, "brake-cylinder gauge pressure (cdso_twin.brake)"),
    "air_free_l": ("l", 4, "free air dumped by the WSP's valves since the start (cumulative, at 1 atm)"),
    "C_applied": ("N m", 4, "brake torque acting on the rig wheelset (friction: zero at rest)"),
    "C_hat_s": ("N m", 4, "estimated wheelset torque"),
    "e_c": ("N m", 4, "torque estimation error C_applied - C_hat_s"),
    "e_omega": ("rad/s", 4, "angular speed error omega_ws - omega_w"),
    "u": ("N m", 8, "roller control torque (controller output)"),
    "T_motor": ("N m", 8, "roller motor torque (after the drive)"),
    "wsp_state": ("1", 4, "WSP sliding state (state_WSP)"),
    "wsp_command": ("1", 4, "WSP valve command: 0 apply, 1 hold, 2 release, 3 periodic release, "
                            "-1 a torque demand (a WSP that works on torques)"),
    "V_ref": ("m/s", 0, "WSP reference speed (NaN if the WSP under test gives none)"),
    "creepage": ("1", 4, "simulated creepage e"),
    "lambda": ("1", 4, "adhesion transition function lambda(W_sp)"),
    "W_sp": ("J/m", 4, "specific dissipated energy"),
    "mu_c_track": ("1", 4, "degraded adhesion level mu_c of the track at each wheelset (adhesion profile)"),
    "W_mem": ("J/m", 4, "rail memory: specific energy left on the rail by the wheelsets ahead"),
}


class Recorder:
    """Signal rows in growing chunks (no size guess needed)."""

    CHUNK = 8192

    def __init__(self, signals: dict[str, tuple[str, int, str]]):
        self.signals = signals
        self._chunks: dict[str, list[np.ndarray]] = {k: [] for k in signals}
        self._row = self.CHUNK
        self.n = 0
        #: how many times new chunks were started (a writer that keeps the chunks checks it)
        self.version = 0

    def row(self) -> int:
        """Index r of the next row in the current chunks: assign into ``chunk(name)[r]``."""
        if self._row == self.CHUNK:
            for k, (_, ncol, _) in self.signals.items():
                shape = (self.CHUNK,) if ncol == 0 else (self.CHUNK, ncol)
                self._chunks[k].append(np.zeros(shape))
            self._row = 0
            self.version += 1
        r = self._row
        self._row += 1
        self.n += 1
        return r

    def chunk(self, name: str) -> np.ndarray:
        return self._chunks[name][-1]

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.concatenate(v)[: self.n] if v else np.zeros(0) for k, v in self._chunks.items()}


#: the HIL core's recorded signals by how :func:`record_row` writes them: scalars, copies of a
#: block's array, copies of a read-only view (the track's rows of the adhesion law), the WSP's
#: int8 states, and the three computed from others (mu_mis, e_c, e_omega)
REC_SCALARS = ("t", "v_vehicle", "x_vehicle", "V_ref")
REC_COPIED = ("omega_ws", "omega_w", "omega_hat_w", "omega_r", "mu_sim", "mu_est", "T_sim", "N_cs", "T_c", "T_mis",
              "C", "C_s", "C_applied", "C_hat_s", "u", "T_motor", "p_cyl", "air_free_l", "creepage", "lambda",
              "W_sp")
REC_VIEWS = ("mu_c_track", "W_mem")
REC_INT = ("wsp_state", "wsp_command")
REC_DERIVED = ("mu_mis", "e_c", "e_omega")
assert sorted(REC_SCALARS + REC_COPIED + REC_VIEWS + REC_INT + REC_DERIVED) == sorted(SIGNALS)


@njit(cache=True)
def record_row(r, d_scalar, sv, d_copy, src, d_view, views, d_int, ints, d_der, T_c, N_c, C_applied, C_hat_s,
               omega_ws, omega_w):
    """Row r of the HIL core's signals in one call (HILLoop._record): the scalars sv, the arrays
    src, views and ints copied into their chunks (tuples in the orders REC_*), and

        mu_mis = (T_c,L + T_c,R) / (N_c,L + N_c,R),   e_c = C_applied - C_hat_s,   e_omega = omega_ws - omega_w

    per wheelset, as numpy computes them (the same bits)."""
    for j in range(len(d_scalar)):
        d_scalar[j][r] = sv[j]
    for j in range(len(src)):
        a, d = src[j], d_copy[j]
        for k in range(a.shape[0]):
            d[r, k] = a[k]
    for j in range(len(views)):
        a, d = views[j], d_view[j]
        for k in range(a.shape[0]):
            d[r, k] = a[k]
    for j in range(len(ints)):
        b, d = ints[j], d_int[j]
        for k in range(b.shape[0]):
            d[r, k] = b[k]
    mu, ec, eo = d_der[0], d_der[1], d_der[2]
    for w in range(omega_w.shape[0]):
        mu[r, w] = (T_c[2 * w] + T_c[2 * w + 1]) / (N_c[2 * w] + N_c[2 * w + 1])
        ec[r, w] = C_applied[w] - C_hat_s[w]
        eo[r, w] = omega_ws[w] - omega_w[w]


@dataclass
class RunResult:
    """Signals, summary, status, HIL validity verdict and safety events of one run.

    ``status`` says whether the run finished (:data:`STATUSES`); ``validity`` whether the rig still
    reproduced the virtual vehicle (cdso_twin.validity: "valid", "degraded", "invalid"), with
    ``validity_reasons`` and every criterion's value in ``validity_criteria``; ``events`` holds
    the supervisor's warn and trip events (cdso_twin.safety.EVENT_DTYPE rows), ``monitored`` and
    ``not_monitored`` its monitors on this plant.
    """

    scenario: Scenario
    plant: str
    signals: dict[str, np.ndarray]
    summary: dict[str, float]
    status: str = "completed"
    error: str = ""
    wall_time_s: float = 0.0
    validity: str = ""
    validity_reasons: list[str] = field(default_factory=list)
    validity_criteria: dict = field(default_factory=dict)
    events: np.ndarray = field(default_factory=lambda: np.zeros(0))
    monitored: list[str] = field(default_factory=list)
    not_monitored: list[str] = field(default_factory=list)
    #: signal name -> (unit, columns, description) of every recorded signal (the plant's included)
    signal_info: dict = field(default_factory=dict)
    #: the WSP grade (cdso_twin.grading.Grading.to_json(); '' if it could not be computed); its
    #: run-level values are the summary's wsp_* keys
    grading: str = ""
    #: the 3D plant's recorded states (cdso_twin.states.RunStates; None: none recorded)
    states: Any = None

    # ---------------------------------------------------------------- notebook API (cdso_twin.api)

    #: summary keys that measure the machine, not the run: left out of :meth:`equals` by default
    TIMING_KEYS = ("wall_time_s", "real_time_factor")

    def differences(self, other: RunResult, timing: bool = False) -> list[str]:
        """What differs between two runs, one line per difference ([] if :meth:`equals`).

        Compared: plant, status, error, the scenario's parameters (``Scenario.parameters()``:
        every resolved value and the parameter-set sources; not the scenario text, which only
        records how the values were given), every signal bit for bit (same names, dtype, shape
        and bytes: NaN equals NaN, 0.0 differs from -0.0), the signal units and descriptions,
        the summary (exact floats, NaN equals NaN), validity, its reasons and criteria, the
        WSP grade, the safety events and the monitor lists. The wall time (``wall_time_s`` and the summary's
        :attr:`TIMING_KEYS`) differs between two runs of the same scenario, so it is compared
        only with ``timing=True``.
        """
        if not isinstance(other, RunResult):
            return [f"not a RunResult: {type(other).__name__}"]
        out: list[str] = []
        for name in ("plant", "status", "error", "validity"):
            a, b = getattr(self, name), getattr(other, name)
            if a != b:
                out.append(f"{name}: {a!r} != {b!r}")
        for name in ("validity_reasons", "monitored", "not_monitored"):
            a, b = list(getattr(self, name)), list(getattr(other, name))
            if a != b:
                out.append(f"{name}: {a!r} != {b!r}")
        if not _same(self.validity_criteria, other.validity_criteria):
            out.append("validity_criteria differ")
        if self.grading != other.grading:
            out.append("grading differs")
        if self.scenario is not other.scenario:
            pa, pb = self.scenario.parameters(), other.scenario.parameters()
            keys = [k for k in sorted(set(pa) | set(pb)) if not _same(pa.get(k), pb.get(k))]
            if keys:
                out.append(f"scenario parameters differ in {', '.join(keys)}")
        sa, sb = set(self.signals), set(other.signals)
        if sa != sb:
            out.append(f"signals: only in one run: {', '.join(sorted(sa ^ sb))}")
        for name in sorted(sa & sb):
            why = _array_difference(np.asarray(self.signals[name]), np.asarray(other.signals[name]))
            if why:
                out.append(f"signal {name!r}: {why}")
        ia, ib = _info(self), _info(other)
        bad = sorted(k for k in set(ia) | set(ib) if ia.get(k) != ib.get(k))
        if bad:
            out.append(f"signal units or descriptions differ: {', '.join(bad)}")
        skip = () if timing else self.TIMING_KEYS
        ka = {k for k in self.summary if k not in skip}
        kb = {k for k in other.summary if k not in skip}
        if ka != kb:
            out.append(f"summary: only in one run: {', '.join(sorted(ka ^ kb))}")
        for k in sorted(ka & kb):
            if not _same(self.summary[k], other.summary[k]):
                out.append(f"summary {k!r}: {self.summary[k]!r} != {other.summary[k]!r}")
        ea, eb = _events(self.events), _events(other.events)
        if len(ea) != len(eb) or ea.tobytes() != eb.tobytes():
            out.append(f"events differ ({len(ea)} and {len(eb)} events)")
        if self.states is not None:
            out.extend(self.states.differences(other.states))
        elif other.states is not None:
            out.append("states: only in one run")
        if timing and not _same(float(self.wall_time_s), float(other.wall_time_s)):
            out.append(f"wall_time_s: {self.wall_time_s!r} != {other.wall_time_s!r}")
        return out

    def equals(self, other: RunResult, timing: bool = False) -> bool:
        """The same run result: see :meth:`differences` for what is compared (``==`` is
        ``equals(other)``, without the wall time)."""
        return not self.differences(other, timing=timing)

    def __eq__(self, other) -> bool:
        if not isinstance(other, RunResult):
            return NotImplemented
        return self.equals(other)

    __hash__ = None  # type: ignore[assignment]   # mutable, compared by value: not hashable

    def __repr__(self) -> str:
        t = self.signals.get("t")
        t_end = f", t = 0..{float(t[-1]):.3g} s" if t is not None and len(t) else ""
        validity = f", {self.validity}" if self.validity else ""
        return (f"<RunResult {self.scenario.name!r} on the {self.plant} plant: {self.status}{validity}{t_end}, "
                f"{len(self.signals)} signals, {len(self.events)} safety events>")

    def __str__(self) -> str:
        """The summary block the CLI prints (status, validity and reasons, events, metrics)."""
        from .output import format_summary
        return format_summary(self.summary, self.status, self.error, validity=self.validity,
                              reasons=self.validity_reasons, events=self.events, not_monitored=self.not_monitored,
                              grading=self.grading)

    def summary_with_units(self) -> dict:
        """Every summary value with its label and unit: key -> ``SummaryValue(label, value, unit)``
        (``cdso_twin.output.summary_fields``; unit "1": dimensionless), in display order."""
        from .api import summary_with_units
        return summary_with_units(self)

    def save(self, path, figures: bool = False) -> Path:
        """Write the run file (``cdso_twin.output.write_run``: HDF5, atomic); ``figures=True`` also
        writes the PNG figures beside it, as ``cdso-twin run`` does. Returns the path."""
        from .output import write_figures, write_run
        out = write_run(path, self)
        if figures:
            write_figures(out, self)
        return out

    def to_xarray(self):
        """The signals as an ``xarray.Dataset`` (dims time, wheelset, roller; CF units)."""
        from .api import to_xarray
        return to_xarray(self)

    def plot(self, *names: str) -> list:
        """Figures (``matplotlib.figure.Figure``, no pyplot state, the backend untouched): with
        no names the run's figures (those ``cdso-twin run`` writes), else one figure per named
        signal against time. In a notebook a Figure shows itself; ``fig.savefig(path)`` writes it."""
        from .api import plot
        return plot(self, *names)


def _same(a, b) -> bool:
    """Equal plain data (dicts, lists, numbers, strings, arrays), NaN equal to NaN."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return not _array_difference(np.asarray(a), np.asarray(b))
    if isinstance(a, (bool, np.bool_)) or isinstance(b, (bool, np.bool_)):
        return isinstance(a, (bool, np.bool_)) and isinstance(b, (bool, np.bool_)) and bool(a) == bool(b)
    if isinstance(a, numbers.Real) and isinstance(b, numbers.Real):
        fa, fb = float(a), float(b)
        return fa == fb or (math.isnan(fa) and math.isnan(fb))
    return type(a) is type(b) and bool(a == b)


def _array_difference(a: np.ndarray, b: np.ndarray) -> str:
    """Why two arrays are not bit-identical ('' if they are)."""
    if a.dtype != b.dtype:
        return f"dtype {a.dtype} != {b.dtype}"
    if a.shape != b.shape:
        return f"shape {a.shape} != {b.shape}"
    if a.tobytes() == b.tobytes():
        return ""
    if a.dtype.kind == "f":
        n = int(np.sum(~((a == b) | (np.isnan(a) & np.isnan(b)))))
        d = np.abs(a - b)
        return f"{n} of {a.size} values differ (max |difference| {np.nanmax(d) if n else 0.0:.3g})"
    return "values differ"


def _info(res: RunResult) -> dict:
    """Unit, columns and description of each recorded signal."""
    table = dict(SIGNALS, **res.signal_info)
    return {k: tuple(table.get(k, ("", 0, ""))) for k in res.signals}


def _events(ev) -> np.ndarray:
    from .safety import EVENT_DTYPE
    return np.asarray(ev, dtype=EVENT_DTYPE) if len(ev) else np.zeros(0, EVENT_DTYPE)


class HILLoop:
    """One braking test: the blocks of the HIL core wired around a plant (``plant``: a name of
    the registry cdso_twin.plant.REGISTRY; the plant has the interface cdso_twin.plant.Plant)."""

    def __init__(self, sc: Scenario, plant: str = DEFAULT_PLANT):
        self.sc = sc
        dt = sc.dt
        v0 = sc.spec.test.speed_kmh / 3.6
        veh, rig = sc.vehicle, sc.rig
        self.plant: Plant = make_plant(sc, plant)
        self.plant_kind = plant
        #: recorded signals: the HIL core's and the plant's own (the 3D plant's displacements, ...)
        self.signals = dict(SIGNALS, **self.plant.signals)
        self.vehicle = VirtualVehicle(veh, sc.adhesion, dt, v0, gradient_permille=sc.spec.test.gradient_permille)
        #: the WSP under test with its sensors, cycle and latencies, and the vehicle's brake
        self.wsp = DeviceUnderTest(sc, dt)
        self.sensors = RigSensors(rig.sensors, sc.spec.seed)
        self.estimator = TorqueEstimator(sc.estimator, rig.r_r_m, veh.r_w_m, veh.J_w_kgm2, dt)
        self.controllers = RollerControllers(sc.controller, veh.J_w_kgm2, rig.J_roller, rig.r_r_m,
                                             veh.r_w_m, rig.T_nom_Nm, rig.omega_base_rad_s,
                                             rig.omega_max_rad_s)
        self.supervisor = Supervisor(sc.safety, plant, dt, rig, veh.r_w_m, rig.r_r_m)
        self.supervisor.set_static_wheel_load(self.plant.static_wheel_load)
        self.C_demand = np.zeros(4)
        self._brake_start = sc.spec.test.brake_start_s
        self._ran = False
        # latched outputs L_{k-1}
        self.L = {name: np.zeros(n) for name, n in (
            ("C", 4), ("omega_w", 4), ("C_s", 4), ("C_hat_s", 4), ("T_sim", 4), ("omega_ws", 4),
            ("omega_hat_w", 8), ("omega_r_meas", 8), ("u", 8),
            ("theta", 8), ("T_mis", 8), ("N_mis", 8))}
        #: a run diverges beyond this roller speed (rad/s): 1.5 x omega_max
        self.omega_limit = 1.5 * rig.omega_max_rad_s
        #: how advance_blocks advances the blocks (hil.tick): "fused", one numba call on the blocks'
        #: own arrays (cdso_twin.hil_tick), or "blocks", block by block; the same numbers
        self.tick_mode = sc.spec.hil.tick
        self._rec_of: Recorder | None = None      # the recorder and chunks record_row writes into
        self._rec_version = -1
        self._rec_sv = np.zeros(len(REC_SCALARS))
        self._rec_row = FastCall(record_row)
        self._fused = FusedTick(self, self.omega_limit) if self.tick_mode == "fused" else None

    def _initialise(self, C_brake: float) -> None:
        pl = self.plant
        L = self.L
        test = self.sc.spec.test
        if test.initial_brake_applied:
            # the rig holds the test speed with the brake applied; the HIL engages at t = 0
            self.C_demand[:] = C_brake
            L["C"][:] = C_brake
            L["C_s"][:] = C_brake
            L["u"][:] = pl.hold_speed(L["C_s"])
        pl.settle(test.settle_s)             # 3D: the vehicle settles on the spinning rollers
        pl.measure()
        # the latched sensor values stand for tick -1 (t = -dt): the rig was already running
        self.sensors.sample(pl.theta_r - pl.omega_r * self.sc.dt, pl.T_lc, pl.N_lc)
        self.estimator.reset(self.sensors.theta, pl.omega_r)
        self.wsp.reset(pl.omega_w, self.vehicle.v, self.C_demand, filled=test.initial_brake_applied)
        L["omega_w"][:] = pl.omega_w
        L["omega_ws"][:] = self.vehicle.omega_ws
        L["omega_hat_w"][:] = self.estimator.omega_hat_w
        L["omega_r_meas"][:] = self.estimator.omega_r
        L["theta"][:] = self.sensors.theta
        L["T_mis"][:] = self.sensors.T_mis
        L["N_mis"][:] = self.sensors.N_mis

    def advance_blocks(self, t: float, C_brake: float) -> str:
        """One HIL tick of the blocks, after the plant has been sampled (``plant.measure``).

        Samples the sensors, advances every block on the outputs latched at the previous tick,
        then latches the new outputs (the plant's inputs u and C_s among them). Returns '' or why
        the run diverged (a state NaN or infinite, a roller beyond :attr:`omega_limit`).

        With ``hil.tick = "fused"`` (the default) all of it is one numba call on the blocks' own
        arrays (:class:`cdso_twin.hil_tick.FusedTick`); with ``"blocks"`` each block is called in
        turn, as below. Both give the same numbers.
        """
        if self._fused is not None:
            return self._fused.advance(t, C_brake)
        pl, sens, wsp, veh, est, ctrl, L = (self.plant, self.sensors, self.wsp, self.vehicle,
                                            self.estimator, self.controllers, self.L)
        sens.sample(pl.theta_r, pl.T_lc, pl.N_lc)
        C = self.C_demand
        C[:] = C_brake if t >= self._brake_start - 1e-12 else 0.0
        wsp.tick(t, L["C"], L["omega_w"], veh.v)
        veh.update(L["C_hat_s"])
        est.update(L["theta"], L["T_mis"], L["N_mis"])
        ctrl.update(L["T_sim"], L["omega_ws"], L["omega_hat_w"], L["C_hat_s"], L["omega_r_meas"])
        L["C"][:] = C
        L["omega_w"][:] = pl.omega_w
        L["C_s"][:] = wsp.C_s
        L["C_hat_s"][:] = est.C_hat_s
        L["T_sim"][:] = veh.T_sim
        L["omega_ws"][:] = veh.omega_ws
        L["omega_hat_w"][:] = est.omega_hat_w
        L["omega_r_meas"][:] = est.omega_r
        L["u"][:] = ctrl.u
        L["theta"][:] = sens.theta
        L["T_mis"][:] = sens.T_mis
        L["N_mis"][:] = sens.N_mis
        return _check_finite(veh.v, pl.omega_w, pl.omega_r, self.omega_limit)

    def run(self, progress: bool = True, wall_time_limit_s: float | None = None) -> RunResult:
        """Run the test to standstill; a run beyond ``wall_time_limit_s`` (s) stops as failed.

        A loop runs once: its plant and blocks end in the state the run left them, so a second
        call raises RuntimeError (build a new HILLoop for another run).
        """
        if self._ran:
            raise RuntimeError("this HILLoop has run already; build a new one for another run")
        self._ran = True
        sc, spec = self.sc, self.sc.spec
        test = spec.test
        dt = sc.dt
        record_every = max(1, int(round(spec.hil.rate_hz / spec.output.signal_rate_hz)))
        rec = Recorder(self.signals)
        from .plant import plant_entry
        from .states import StateRecorder  # the 3D plant's states for replay (cdso_twin.states)
        states = StateRecorder(self.plant, plant_entry(self.plant_kind).multibody, spec.hil.rate_hz,
                               spec.output.state_rate_hz)
        sample_state = states.sample
        C_brake = -1e3 * test.brake_torque_kNm
        stop_v = test.stop_speed_kmh / 3.6
        veh, pl, L, sup = self.vehicle, self.plant, self.L, self.supervisor
        state: dict[str, Any] = {"k": 0, "status": "running", "error": "", "t_stop": math.nan, "x_stop": math.nan,
                 "t_hil_end": math.nan}
        try:
            self._initialise(C_brake)
        except WSPDeviceError as exc:           # the WSP under test failed in reset()
            state["status"], state["error"] = "failed", str(exc)
        except RuntimeError as exc:             # the solver gave up while the vehicle settled
            state["status"] = "failed"
            state["error"] = f"simulation diverged while the vehicle settled on the rig (before t = 0): {exc}"
        if self._fused is not None and not self._fused.stock():
            self._fused = None                  # a block's method was replaced (a fault injected): call the blocks
        one = None                              # the 3D plant's tick in one call (cdso_twin.hil_tick3d)
        if self._fused is not None and self.plant_kind == "3d" and state["status"] == "running":
            from .hil_tick3d import Tick3D
            one = Tick3D(self)
        bar = _progress(progress, test.speed_kmh - test.stop_speed_kmh, sc.name)
        stop = _ControlledStop(sc, pl)
        no_brake = np.zeros(4)
        supervise = pl.supervise
        work, lim = sup.work, sup.lim
        interrupt = _interrupt
        t_max = test.max_time_s - 0.5 * dt

        t_start = time.perf_counter()
        limit = wall_time_limit_s

        def tick(t: float) -> bool:
            k = state["k"]
            if limit is not None and k % 1000 == 0 and time.perf_counter() - t_start > limit:
                if stop.active:                            # a tripped run stays tripped: end its stop
                    return False
                state["status"] = "failed"
                state["error"] = f"wall-time limit of {limit:g} s exceeded at t = {t:.3f} s (simulated)"
                return False
            if interrupt[0]:                               # the user aborts (even a controlled stop)
                state["status"], state["error"] = "interrupted", f"interrupted at t = {t:.3f} s"
                return False
            if one is not None and not stop.active and t <= t_max and one.usable():
                sample_state(k, t)                         # the states for replay, every n ticks
                bad, tripping = one.advance(t, C_brake)    # 1.-3. and the supervisor, in one call
            else:
                pl.measure()                               # 1. sample the plant (state at t_k)
                sample_state(k, t)                         # its states for replay, every n ticks
                if stop.active:                            # after a trip: the rig's controlled stop
                    pl.actuate(stop.command(t), no_brake)
                    if k % record_every == 0:
                        self._record(rec, t)
                    state["k"] = k + 1
                    return stop.go_on(t, stop_v)
                if t > t_max:                              # not stopped in time: failed (below)
                    return False
                try:
                    bad = self.advance_blocks(t, C_brake)  # 2.-3. blocks on L_{k-1}, latch L_k; diverged?
                except WSPDeviceError as exc:              # the device under test failed: the case fails
                    state["status"], state["error"] = "failed", str(exc)
                    self._record(rec, t)
                    return False
                pl.actuate(L["u"], L["C_s"])               # 3. actuate over [t_k, t_k+1]
                tripping = -1                              # the supervisor: below
            recorded = k % record_every == 0
            if recorded:
                self._record(rec, t)
                if bar is not None and k % (record_every * 100) == 0:
                    bar.update(round((test.speed_kmh - veh.v * 3.6) - bar.n, 2))
            state["k"] = k + 1
            v = veh.v
            if bad:
                state["status"], state["error"] = "failed", f"simulation diverged at t = {t:.4f} s: {bad}"
                if not recorded:
                    self._record(rec, t)
                return False
            if tripping < 0:                               # the rig safety supervisor (one numba call)
                tripping = supervise(work, lim, sup.consts, dt)
            if tripping:
                sup.log(t)
                if sup.trip is not None:
                    _, m, _, value, lim_v, unit, place = sup.trip
                    state["status"], state["t_hil_end"] = "tripped", t
                    state["error"] = (f"tripped by {m} at t = {t:.3f} s: {value:.4g} > {lim_v:.4g} "
                                      f"({unit}) at {place}")
                    if not recorded:
                        self._record(rec, t)
                    stop.start(t, pl.omega_r)
                    return True
            if v <= stop_v:
                state["status"], state["t_stop"], state["x_stop"] = "completed", t, veh.x
                state["t_hil_end"] = t
                if not recorded:
                    self._record(rec, t)
                return False
            return True

        t0 = time.perf_counter()
        try:
            if state["status"] == "running":
                pl.run(tick, test.max_time_s + (sc.safety.stop_max_s if sc.safety.enabled else 0.0))
        except RuntimeError as exc:             # the plant's solver gave up: a diverged run
            if state["status"] != "tripped":
                state["status"], state["error"] = "failed", f"simulation diverged: {exc}"
        finally:
            if bar is not None:
                bar.close()
            interrupt[0] = False
            self.wsp.close()
        wall = time.perf_counter() - t0
        if state["status"] == "running":
            state["status"] = "failed"
            state["error"] = (f"the vehicle did not stop within test.max_time_s = {test.max_time_s:g} s "
                              f"(speed {veh.v * 3.6:.2f} km/h)")
        signals = rec.arrays()
        t_rec = signals["t"]
        t_hil_end = state["t_hil_end"]
        if math.isnan(t_hil_end):
            t_hil_end = float(t_rec[-1]) if len(t_rec) else 0.0
        summary = summarize(signals, sc, state["t_stop"], state["x_stop"], t_hil_end)
        summary["wall_time_s"] = wall
        summary["real_time_factor"] = wall / max(t_rec[-1], dt) if len(t_rec) else math.nan
        verdict = _validity.evaluate(
            signals, sc.validity, transient_s=test.transient_s, t_end=t_hil_end,
            C_demand_Nm=C_brake, r_w=sc.vehicle.r_w_m, T_nom=sc.rig.T_nom_Nm,
            omega_base=sc.rig.omega_base_rad_s, omega_max=sc.rig.omega_max_rad_s)
        for key, c in verdict.criteria.items():
            summary[f"validity_{key}"] = float(c["value"])
        events = sup.events_array()
        summary["n_warn_events"] = float(np.sum(events["level"] == b"warn")) if len(events) else 0.0
        summary["n_trip_events"] = float(np.sum(events["level"] == b"trip")) if len(events) else 0.0
        summary["n_events_dropped"] = float(sup.dropped)      # beyond Supervisor.MAX_EVENTS
        for m, v in sup.peaks().items():
            summary[f"peak_{m}"] = v
        grade = _grading.grade(signals, sc.vehicle, sc.adhesion, test, sc.grading, t_end=t_hil_end) \
            if len(t_rec) > 1 else None
        if grade is not None:
            summary.update(grade.summary())
        return RunResult(sc, self.plant_kind, signals, summary, state["status"], state["error"], wall,
                         validity=verdict.validity, validity_reasons=verdict.reasons,
                         validity_criteria=verdict.criteria, events=events,
                         monitored=list(sup.on), not_monitored=list(sup.off), signal_info=dict(self.signals),
                         grading=grade.to_json() if grade is not None else "",
                         states=states.result())

    def _record(self, rec: Recorder, t: float) -> None:
        """One row of the signals: the HIL core's in one numba call (:func:`record_row`, 3 us
        instead of 18 us of numpy assignments), then the plant's own (``plant.record``)."""
        r = rec.row()
        ch = rec.chunk
        veh, wsp, est, ctrl, pl = self.vehicle, self.wsp, self.estimator, self.controllers, self.plant
        if self._rec_of is not rec or self._rec_version != rec.version:   # new chunks: record_row's
            self._rec_of, self._rec_version = rec, rec.version               # destinations
            self._rec_dst = tuple(tuple(ch(k) for k in names)
                                  for names in (REC_SCALARS, REC_COPIED, REC_VIEWS, REC_INT, REC_DERIVED))
        sv = self._rec_sv
        sv[0], sv[1], sv[2], sv[3] = t, veh.v, veh.x, wsp.V_ref
        d_scalar, d_copy, d_view, d_int, d_der = self._rec_dst
        args = (r, d_scalar, sv, d_copy,
                (veh.omega_ws, pl.omega_w, est.omega_hat_w, pl.omega_r, veh.mu_sim, est.mu_est, veh.T_sim,
                 veh.N_cs, pl.T_c, self.sensors.T_mis, self.C_demand, pl.C_s, pl.C_applied, est.C_hat_s, ctrl.u,
                 pl.T_motor, wsp.p_cyl, wsp.air_free_l, veh.e, veh.lam, veh.W_sp),
                d_view, (veh.mu_c_track, veh.W_mem), d_int, (wsp.sliding, wsp.command), d_der,
                pl.T_c, pl.N_c, pl.C_applied, est.C_hat_s, veh.omega_ws, pl.omega_w)
        self._rec_row(*args)            # through its compiled entry point (6 -> 4 us)
        pl.record(ch, r)


class _ControlledStop:
    """What the rig does after a trip: the HIL disengages, the brake is released and every roller
    is ramped down at the supervisor's ``stop_deceleration_m_s2`` by a speed loop on its drive
    (feed-forward of the ramp plus a proportional term), for at most ``stop_max_s``."""

    K_P = 2.0 * math.pi * 5.0       # 1/s: 5 Hz speed loop, well inside the drive's bandwidth

    def __init__(self, sc: Scenario, plant):
        self.active = False
        rig, veh = sc.rig, sc.vehicle
        self.alpha = sc.safety.stop_deceleration_m_s2 / rig.r_r_m        # rad/s^2 of the roller
        self.J = rig.J_roller + 0.5 * veh.J_w_kgm2 * (rig.r_r_m / veh.r_w_m) ** 2
        self.t_max = sc.safety.stop_max_s
        self.r_r = rig.r_r_m
        self.pl = plant

    def start(self, t: float, omega_r: np.ndarray) -> None:
        self.active = True
        self.t0 = t
        self.omega0 = omega_r.copy()

    def command(self, t: float) -> np.ndarray:
        w0 = self.omega0
        mag = np.maximum(np.abs(w0) - self.alpha * (t - self.t0), 0.0)
        target = np.sign(w0) * mag
        ff = np.where(mag > 0.0, -np.sign(w0) * self.J * self.alpha, 0.0)
        return ff + self.K_P * self.J * (target - self.pl.omega_r)

    def go_on(self, t: float, stop_v: float) -> bool:
        return (t - self.t0 < self.t_max) and float(np.max(np.abs(self.pl.omega_r))) * self.r_r > stop_v


def _check_finite(v: float, omega_w: np.ndarray, omega_r: np.ndarray, omega_limit: float) -> str:
    # called every tick: one reduction per array (a NaN or inf anywhere makes the sum non-finite)
    lo, hi = float(omega_r.min()), float(omega_r.max())
    if not math.isfinite(v + float(omega_w.sum()) + lo + hi):
        return "a state became NaN or infinite"
    w = max(-lo, hi)
    if w > omega_limit:
        return f"roller speed {w:.1f} rad/s exceeds 1.5 x omega_max"
    return ""


def _progress(enabled: bool, total: float, name: str):
    if not enabled:
        return None
    from tqdm import tqdm
    # progress is the speed taken off: the run ends at standstill, not at a known time
    return tqdm(total=total, desc=name, mininterval=0.5,
                bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} km/h braked [{elapsed}<{remaining}]")


def summarize(s: dict[str, np.ndarray], sc: Scenario, t_stop: float, x_stop: float,
              t_hil_end: float | None = None) -> dict[str, float]:
    """Summary metrics of a run (see docs/run_files.md), over the HIL phase (up to t_hil_end: a
    tripped run's controlled stop is not part of the test). The keys, labels and units are those
    of cdso_twin.metrics.METRICS."""
    t = s["t"]
    after = t >= sc.spec.test.transient_s
    if t_hil_end is not None:
        after &= t <= t_hil_end + 1e-12
    v0 = sc.spec.test.speed_kmh / 3.6
    out = {
        "stopping_distance_m": float(x_stop),
        "stopping_time_s": float(t_stop),
    }
    # max |signal| after the transient (paper Figs. 6, 8, 9), for the signals this run records
    for key, name in AFTER_TRANSIENT_MAXIMA.items():
        if name in s:
            out[key] = float(np.max(np.abs(s[name][after]))) if after.any() else math.nan
    # mean adhesion used over the stop, weighted by distance (energy): sum T dx / sum N dx
    if len(t) > 1:
        dx = np.gradient(s["x_vehicle"])
        used = float(np.sum(s["T_sim"].sum(axis=1) * dx) / max(np.sum(s["N_cs"].sum(axis=1) * dx), 1e-9))
    else:
        used = math.nan
    out["mean_adhesion_used"] = used
    out["adhesion_utilisation"] = used / sc.adhesion.mu_rec if sc.adhesion.mu_rec > 0 else math.nan
    out["ideal_stopping_distance_mu_rec_m"] = v0 ** 2 / (2 * sc.adhesion.mu_rec * G_ACC) \
        if sc.adhesion.mu_rec > 0 else math.inf
    hil = t <= t_hil_end + 1e-12 if t_hil_end is not None else np.ones(len(t), bool)
    if "N_c" in s and hil.any():
        out["min_wheel_load_N"] = float(np.min(s["N_c"][hil]))
    out["max_wsp_active_fraction"] = float(np.max(np.mean(s["wsp_state"][hil], axis=0))) if hil.any() else math.nan
    return out
