"""The 3D plant's HIL tick in one numba call: sampling, the fused blocks, actuation, supervisor.

On the 3D plant a tick of the run (:meth:`cdso_twin.hil.HILLoop.run`) calls, besides the recorder,
four numba kernels from Python: the plant's sampling (:meth:`Rig3DPlant.measure`, one call of
:func:`cdso_twin.rig3d.sample_outputs`), the fused tick of the blocks
(:func:`cdso_twin.hil_tick.fused_tick`), the drives (:meth:`Rig3DPlant.actuate`,
:func:`cdso_twin.rig.drive_step`) and the rig safety supervisor (:meth:`Rig3DPlant.supervise`,
:func:`cdso_twin.rig3d.supervise_outputs`). Each crossing costs its Python method, the argument
conversion and the dispatch: together about a sixth of the 3D hook (issue 11's target: at most
15 us a tick). :func:`tick_3d` makes the four in one call, in the same order on the same arrays,
so the run's numbers are the same bit for bit (``tests/test_fused_tick.py``).

The plant's and the supervisor's arrays are held by a :class:`PlantTickState` (a numba structure
of references, built once per run like :class:`cdso_twin.hil_tick.FusedState`); the call passes
the two structures and five scalars.

Where it applies (:meth:`Tick3D.usable`): the 3D plant, the fused tick of the blocks with the
builtin WSP at ideal I/O (``FusedTick.wsp_fast``) and a plant sample from the element's last
evaluation (the normal case: Newton evaluated the element at the converged state of the step).
Otherwise, and during the controlled stop after a trip, the run calls the four one by one.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

from numba import njit, typeof, types
from numba.experimental import structref

from .hil_tick import GROW_TRACK, NOT_FINITE, OVERSPEED, fused_tick
from .rig import drive_step
from .rig3d import SUP_IDX, Rig3DPlant, sample_outputs, supervise_outputs

if TYPE_CHECKING:
    from .hil import HILLoop


@structref.register
class PlantTickStateType(types.StructRef):
    """The numba type of :class:`PlantTickState`."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class PlantTickState(structref.StructRefProxy):
    """References to the 3D plant's and the supervisor's arrays and constants (:data:`PLANT_FIELDS`)."""


_F1 = types.float64[::1]
_F2 = types.float64[:, ::1]
_F = types.float64

#: the fields of PlantTickState: name -> numba type (the order of new_plant_tick_state's arguments)
PLANT_FIELDS: dict[str, types.Type] = {
    # the plant's flat buffers (the element's last evaluation, the outputs) and the outputs' views
    "last": _F1, "out": _F1, "theta_r": _F1, "T_lc": _F1, "N_lc": _F1, "omega_w": _F1, "omega_r": _F1,
    # the drives and brakes
    "T_motor": _F1, "beta": _F, "T_nom": _F, "omega_base": _F, "omega_max": _F, "C_s": _F1,
    # the supervisor on the 3D plant
    "ref": _F1, "geom": _F2, "y0": _F, "F_link": _F1, "y_ws": _F1, "consts": _F1, "work": _F2, "lim": _F2,
    "dt": _F, "r_w": _F, "r_r": _F, "idx": types.int64[::1],
}
PLANT_TICK_STATE_TYPE = PlantTickStateType(list(PLANT_FIELDS.items()))
structref.define_boxing(PlantTickStateType, PlantTickState)


@njit(cache=True)
def new_plant_tick_state(last, out, theta_r, T_lc, N_lc, omega_w, omega_r, T_motor, beta, T_nom, omega_base,
                         omega_max, C_s, ref, geom, y0, F_link, y_ws, consts, work, lim, dt, r_w, r_r, idx):
    """A PlantTickState holding these arrays (references, not copies) and constants."""
    st = structref.new(PLANT_TICK_STATE_TYPE)
    st.last = last
    st.out = out
    st.theta_r = theta_r
    st.T_lc = T_lc
    st.N_lc = N_lc
    st.omega_w = omega_w
    st.omega_r = omega_r
    st.T_motor = T_motor
    st.beta = beta
    st.T_nom = T_nom
    st.omega_base = omega_base
    st.omega_max = omega_max
    st.C_s = C_s
    st.ref = ref
    st.geom = geom
    st.y0 = y0
    st.F_link = F_link
    st.y_ws = y_ws
    st.consts = consts
    st.work = work
    st.lim = lim
    st.dt = dt
    st.r_w = r_w
    st.r_r = r_r
    st.idx = idx
    return st


@njit(cache=True)
def tick_3d(fs, ps, t, C_brake, row, mem):
    """One tick on the 3D plant: sample the plant (from the element's last evaluation), the fused
    tick of the blocks, the drives and brakes on the latched commands, and, unless the blocks
    diverged, the supervisor. Returns (the fused tick's code, the supervisor's result)."""
    sample_outputs(ps.last, ps.out, True)
    code = fused_tick(fs, t, C_brake, row, ps.theta_r, ps.T_lc, ps.N_lc, ps.omega_w, ps.omega_r, mem)
    drive_step(fs.L_u, ps.T_motor, ps.beta, ps.omega_r, ps.T_nom, ps.omega_base, ps.omega_max)
    ps.C_s[:] = fs.L_C_s
    sup = 0
    if code & (NOT_FINITE | OVERSPEED) == 0:
        sup = supervise_outputs(ps.out, ps.ref, ps.geom, ps.y0, ps.F_link, ps.y_ws, ps.T_motor, ps.consts, ps.work,
                         ps.lim, ps.dt, ps.r_w, ps.r_r, ps.idx)
    return code, sup


class Tick3D:
    """The one-call tick of a :class:`cdso_twin.hil.HILLoop` on the 3D plant (module docstring)."""

    def __init__(self, loop: HILLoop):
        pl, sup, fused = cast(Rig3DPlant, loop.plant), loop.supervisor, loop._fused
        assert fused is not None
        self.loop, self.fused, self.plant = loop, fused, pl
        r = pl.rig
        fields = dict(
            last=pl._last, out=pl._out, theta_r=pl.theta_r, T_lc=pl.T_lc, N_lc=pl.N_lc, omega_w=pl.omega_w,
            omega_r=pl.omega_r, T_motor=pl.T_motor, beta=float(pl._beta), T_nom=float(r.T_nom_Nm),
            omega_base=float(r.omega_base_rad_s), omega_max=float(r.omega_max_rad_s), C_s=pl.C_s,
            ref=pl._ref, geom=pl._link_geom, y0=float(pl.y_disp0), F_link=pl._F_link, y_ws=pl._y_ws,
            consts=sup.consts, work=sup.work, lim=sup.lim, dt=float(loop.sc.dt), r_w=float(pl.r_c0),
            r_r=float(pl.rho_c0), idx=SUP_IDX)
        for name, ty in PLANT_FIELDS.items():      # every array as the kernel expects it (no copy is made)
            if isinstance(ty, types.Array) and typeof(fields[name]) != ty:
                raise TypeError(f"Tick3D: {name} is {typeof(fields[name])}, not {ty}")
        self.state = new_plant_tick_state(**fields)
        track = fused.track
        sig = (typeof(fused.state), typeof(self.state), types.float64, types.float64, types.int64,
               typeof(track.mem))
        self._call = tick_3d.compile(sig)

    def usable(self) -> bool:
        """Whether this tick can be the one call: the builtin WSP at ideal I/O in the fused tick
        and a fresh evaluation of the element to sample from (as :meth:`Rig3DPlant.measure` would
        without ``exact``)."""
        pl = self.plant
        return self.fused.wsp_fast and pl._n_calls[0] != pl._calls_measured

    def advance(self, t: float, C_brake: float) -> tuple[str, int]:
        """The tick (the caller has checked :meth:`usable`): returns ('' or why the blocks
        diverged, the supervisor's result)."""
        pl, fused = self.plant, self.fused
        pl._calls_measured = pl._n_calls[0]
        row = self.loop.sensors.next_row()
        code, sup = self._call(fused.state, self.state, t, C_brake, row, fused.track.mem)
        if code:
            if code & GROW_TRACK:
                fused.track.grow()
            if code & NOT_FINITE:
                return "a state became NaN or infinite", 0
            if code & OVERSPEED:
                return f"roller speed {fused.diag[0]:.1f} rad/s exceeds 1.5 x omega_max", 0
        return "", sup
