"""The states of the 3D plant recorded during a run, for replaying it (``cdso-twin render RUN.h5``).

The 3D plant's full Exudyn state is recorded at ``output.state_rate_hz`` (default 50 Hz; 0 = off)
into the ``/states`` group of the run file: the time, every ODE2 coordinate and every ODE2
velocity of the plant's system (:meth:`cdso_twin.rig3d.Rig3DPlant.ode2_coordinates`: Exudyn's
``GetODE2Coordinates`` and ``GetODE2Coordinates_t``, configuration Current, or the same vectors
from the numba integrator while it runs). Decisions and their reasons:

- **Coordinates and velocities.** The coordinates pose the bodies; the velocities are needed so
  that re-evaluating the rig element at a recorded state (``plant.measure(exact=True)`` after
  :func:`set_state`) gives the contact forces the run had: the creep forces depend on the
  wheel and roller speeds.
- **The whole ODE2 vector, not a selection.** Replaying is then ``SetODE2Coordinates`` on a plant
  rebuilt from the run file's parameters: no layout of its own to keep in step with the plant
  (the number of coordinates is checked when a run file is replayed).
- **Sampled at the HIL tick, after the plant is sampled** (step 1 of the tick: the state at
  t_k), every ``round(hil.rate_hz / state_rate_hz)`` ticks from tick 0, so the state rows fall on
  signal rows whenever the two rates divide the HIL rate (the default 50 Hz and 1 kHz at 5 kHz
  do). The rate follows the rule of ``output.signal_rate_hz``: at most ``hil.rate_hz``, rounded
  to a whole number of ticks.
- **Cheap.** One method call and one modulo per tick, two Exudyn vector copies per recorded
  row (50 rows per second by default: 1 per 100 ticks at 5 kHz); ``bench/bench_render.py``
  measures the overhead on the 3D run (target: at most 2 %).
- **The reduced plant records none**: it has no bodies on the rig to look at (a run file without
  ``/states`` stays readable; ``render`` refuses it with a message).

Run-file layout (netCDF-4 conformant: dimension scales inside the group)::

    /states             group, attrs: rate_hz, every_ticks, n_coordinates, long_name
    /states/time        (time,) s: the recorded times (the group's own dimension "time")
    /states/coordinate  (coordinate,) 0..n-1: the global ODE2 index (a dimension scale)
    /states/q           (time, coordinate) ODE2 coordinates (m, rad), gzip + shuffle
    /states/q_t         (time, coordinate) ODE2 velocities (m/s, rad/s), gzip + shuffle

``xarray.open_dataset(run_file, engine="h5netcdf", group="states")`` opens it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: the run-file group of the states
STATES_GROUP = "states"
#: rows per chunk of the recorder (and of the HDF5 datasets)
CHUNK_ROWS = 1024


def nearest_row(times: np.ndarray, t: float) -> int:
    """Row of the sorted ``times`` nearest to t (the earlier one on a tie; the first or last row
    outside them)."""
    i = int(np.searchsorted(times, t))
    if i <= 0:
        return 0
    if i >= len(times):
        return len(times) - 1
    return i if times[i] - t < t - times[i - 1] else i - 1


@dataclass(eq=False)
class RunStates:
    """The recorded states of a run: ``t`` (n,) s, ``q`` and ``q_t`` (n, n_coordinates), the
    plant's ODE2 coordinates and velocities, recorded at ``rate_hz`` (every ``every_ticks`` HIL
    ticks)."""

    t: np.ndarray
    q: np.ndarray
    q_t: np.ndarray
    rate_hz: float
    every_ticks: int

    def __len__(self) -> int:
        return len(self.t)

    @property
    def n_coordinates(self) -> int:
        return int(self.q.shape[1]) if self.q.ndim == 2 else 0

    def nearest(self, t: float) -> int:
        """Row of the recorded state nearest to time t (the earlier one on a tie).

        Replay takes the nearest recorded state, it does not interpolate: the rotation vectors
        of the spinning wheelsets turn by about a radian between two rows at 50 Hz and cannot be
        interpolated linearly, and the contact forces re-evaluated at an interpolated state
        would be those of a state the solver never reached."""
        return nearest_row(self.t, t)

    def differences(self, other: RunStates | None) -> list[str]:
        """What differs from ``other`` (bit for bit), one line each ([] if the same)."""
        if other is None:
            return ["states: only in one run"]
        out = []
        for name in ("t", "q", "q_t"):
            a, b = np.asarray(getattr(self, name)), np.asarray(getattr(other, name))
            if a.shape != b.shape or a.dtype != b.dtype or a.tobytes() != b.tobytes():
                out.append(f"states {name!r} differ")
        if float(self.rate_hz) != float(other.rate_hz) or int(self.every_ticks) != int(other.every_ticks):
            out.append("states rate differs")
        return out


def states_every(hil_rate_hz: float, state_rate_hz: float) -> int:
    """HIL ticks between two recorded states (0: off), the rule of ``output.signal_rate_hz``."""
    if state_rate_hz <= 0.0:
        return 0
    return max(1, int(round(hil_rate_hz / state_rate_hz)))


class StateRecorder:
    """Records the plant's ODE2 state every ``every`` ticks (:meth:`sample`, called once per HIL
    tick after the plant is sampled); :meth:`result` gives the :class:`RunStates` (None when off:
    the rate is 0 or the plant has no bodies on the rig)."""

    def __init__(self, plant, multibody: bool, hil_rate_hz: float, state_rate_hz: float):
        self.every = states_every(hil_rate_hz, state_rate_hz) if multibody else 0
        self.rate_hz = hil_rate_hz / self.every if self.every else 0.0
        self.n = 0
        self._t: list[np.ndarray] = []
        self._q: list[np.ndarray] = []
        self._qt: list[np.ndarray] = []
        self._row = CHUNK_ROWS
        if not self.every:
            self.sample = self._off                            # type: ignore[method-assign]
            return
        # either integrator's state (Rig3DPlant.ode2_coordinates); a plant without that method: its
        # Exudyn system's current configuration
        self._now = getattr(plant, "ode2_coordinates", None) or self._exudyn_state(plant)
        self._nq = len(self._now()[0])

    @staticmethod
    def _exudyn_state(plant):
        import exudyn as exu
        sd, cur = plant.mbs.systemData, exu.ConfigurationType.Current
        return lambda: (np.asarray(sd.GetODE2Coordinates(cur)), np.asarray(sd.GetODE2Coordinates_t(cur)))

    @staticmethod
    def _off(k: int, t: float) -> None:
        return None

    def sample(self, k: int, t: float) -> None:
        """Tick k at time t: record the state if k is a multiple of ``every``."""
        if k % self.every:
            return
        if self._row == CHUNK_ROWS:
            self._t.append(np.zeros(CHUNK_ROWS))
            self._q.append(np.zeros((CHUNK_ROWS, self._nq)))
            self._qt.append(np.zeros((CHUNK_ROWS, self._nq)))
            self._row = 0
        r = self._row
        self._t[-1][r] = t
        self._q[-1][r], self._qt[-1][r] = self._now()
        self._row = r + 1
        self.n += 1

    def result(self) -> RunStates | None:
        """The recorded states (None if the recorder is off)."""
        if not self.every:
            return None
        n = self.n
        if self._t:
            t, q, qt = (np.concatenate(c)[:n] for c in (self._t, self._q, self._qt))
        else:
            t, q, qt = np.zeros(0), np.zeros((0, self._nq)), np.zeros((0, self._nq))
        return RunStates(t, q, qt, self.rate_hz, self.every)


# ------------------------------------------------------------------------------- run files


def write_states(f, states: RunStates) -> None:
    """Write ``states`` into the open h5py File ``f`` as the group /states (see the layout above)."""
    g = f.create_group(STATES_GROUP)
    g.attrs["rate_hz"] = float(states.rate_hz)
    g.attrs["every_ticks"] = int(states.every_ticks)
    g.attrs["n_coordinates"] = int(states.n_coordinates)
    g.attrs["long_name"] = ("states of the 3D plant: every Exudyn ODE2 coordinate and velocity "
                            "(configuration Current), for replaying the run (cdso-twin render RUN.h5)")
    n, nq = len(states.t), states.n_coordinates
    rows = max(1, min(n, CHUNK_ROWS))
    kw = {"compression": "gzip", "compression_opts": 4, "shuffle": True}
    t = g.create_dataset("time", data=np.asarray(states.t, dtype=np.float64), chunks=(rows,), **kw)
    t.attrs.update({"units": "s", "long_name": "time of the recorded state"})
    t.make_scale("time")          # the group's own dimension "time"
    c = g.create_dataset("coordinate", data=np.arange(nq, dtype=np.int32))
    c.attrs.update({"units": "1", "long_name": "global ODE2 coordinate index of the plant's Exudyn system"})
    c.make_scale("coordinate")
    for name, data, unit, desc in (("q", states.q, "m or rad", "ODE2 coordinates"),
                                   ("q_t", states.q_t, "m/s or rad/s", "ODE2 velocities")):
        d = g.create_dataset(name, data=np.asarray(data, dtype=np.float64).reshape(n, nq),
                             chunks=(rows, max(1, nq)), **kw)
        d.attrs.update({"units": unit, "long_name": f"{desc} (configuration Current)"})
        d.dims[0].attach_scale(t)
        d.dims[1].attach_scale(c)


def read_states(f) -> RunStates | None:
    """The /states of the open h5py File ``f`` (None if the file has none)."""
    if STATES_GROUP not in f:
        return None
    g = f[STATES_GROUP]
    t = np.asarray(g["time"][()], dtype=np.float64)
    q = np.asarray(g["q"][()], dtype=np.float64)
    qt = np.asarray(g["q_t"][()], dtype=np.float64)
    return RunStates(t, q, qt, float(g.attrs.get("rate_hz", 0.0)), int(g.attrs.get("every_ticks", 0)))


def set_state(plant, states: RunStates, row: int) -> float:
    """Put the plant into recorded state ``row`` (coordinates and velocities, configuration
    Current) and re-evaluate its outputs and contacts there (``plant.measure(exact=True)``:
    ``plant.diag``, ``plant.res``, ``T_c``, ``N_c``, ...). Returns the state's time."""
    import exudyn as exu

    sd = plant.mbs.systemData
    cfg = exu.ConfigurationType.Current
    sd.SetODE2Coordinates(states.q[row], cfg)
    sd.SetODE2Coordinates_t(states.q_t[row], cfg)
    plant.measure(exact=True)
    return float(states.t[row])


def model_coordinates(plant) -> int:
    """Number of ODE2 coordinates of the plant's Exudyn system."""
    import exudyn as exu
    return len(plant.mbs.systemData.GetODE2Coordinates(exu.ConfigurationType.Current))
