"""Run files: one HDF5 file per run (written atomically) and the PNG figures beside it.

Layout::

    /                attrs: scenario (TOML text), parameters (JSON), cdso_twin_version, plant,
                            status ('completed' | 'failed' | 'tripped'), error, wall_time_s,
                            validity ('valid' | 'degraded' | 'invalid'), validity_reasons (JSON
                            list of strings), validity_criteria (JSON: criterion -> value,
                            thresholds, verdict), monitored / not_monitored (JSON lists of the
                            safety supervisor's monitors on this plant)
    /signals/<name>  one dataset per signal, attr 'unit' and 'description'; (n,), (n, 4) per
                     wheelset or (n, 8) per roller (index 2*(wheelset-1) + side, side 0 = left)
    /summary         attrs: stopping_distance_m, stopping_time_s, max_abs_e_omega_after_transient,
                     max_abs_e_c_after_transient, adhesion_utilisation, validity_<criterion>,
                     peak_<monitor>, n_warn_events, n_trip_events, ...
    /events          the safety supervisor's warn and trip events (cdso_twin.safety.EVENT_DTYPE):
                     t (s), monitor, level ('warn' | 'trip'), value, limit, unit, place

The file is written to ``<name>.h5.tmp`` and renamed when complete, so a file that exists is whole.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from . import __version__


def write_run(path: str | Path, res) -> Path:
    """Write a :class:`cdso_twin.hil.RunResult` to ``path`` (atomic rename)."""
    import json

    import h5py

    from .hil import SIGNALS
    from .safety import EVENT_DTYPE

    table = dict(SIGNALS, **getattr(res, "signal_info", {}))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["scenario"] = res.scenario.text
            f.attrs["parameters"] = res.scenario.parameters_json()
            f.attrs["cdso_twin_version"] = __version__
            f.attrs["plant"] = res.plant
            f.attrs["status"] = res.status
            f.attrs["error"] = res.error
            f.attrs["wall_time_s"] = res.wall_time_s
            f.attrs["validity"] = res.validity
            f.attrs["validity_reasons"] = json.dumps(list(res.validity_reasons))
            f.attrs["validity_criteria"] = json.dumps(res.validity_criteria, sort_keys=True)
            f.attrs["monitored"] = json.dumps(list(res.monitored))
            f.attrs["not_monitored"] = json.dumps(list(res.not_monitored))
            ev = np.asarray(res.events, dtype=EVENT_DTYPE) if len(res.events) else np.zeros(0, EVENT_DTYPE)
            f.create_dataset("events", data=ev, maxshape=(None,))
            g = f.create_group("signals")
            for name, arr in res.signals.items():
                unit, _, desc = table.get(name, ("", 0, ""))
                d = g.create_dataset(name, data=arr, compression="gzip", compression_opts=4, shuffle=True)
                d.attrs["unit"] = unit
                d.attrs["description"] = desc
            s = f.create_group("summary")
            fields = summary_fields()
            for k, v in res.summary.items():
                s.attrs[k] = float(v)
            s.attrs["units"] = json.dumps({k: fields.get(k, ("", ""))[1] for k in res.summary}, sort_keys=True)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_run(path: str | Path) -> dict:
    """Read a run file back: {'attrs': {...}, 'signals': {...}, 'units': {...}, 'summary': {...},
    'events': structured array (cdso_twin.safety.EVENT_DTYPE)}."""
    import h5py

    with h5py.File(path, "r") as f:
        return {
            "attrs": {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()},
            "signals": {k: f["signals"][k][()] for k in f["signals"]},
            "units": {k: f["signals"][k].attrs["unit"] for k in f["signals"]},
            "summary": {k: float(v) for k, v in f["summary"].attrs.items() if k != "units"},
            "events": f["events"][()] if "events" in f else np.zeros(0),
        }


#: summary key -> (label, unit) of the metrics a run file's /summary holds, in display order;
#: ``validity_<criterion>`` and ``peak_<monitor>`` entries are added from their tables below
SUMMARY_FIELDS: dict[str, tuple[str, str]] = {
    "stopping_distance_m": ("stopping distance", "m"),
    "stopping_time_s": ("stopping time", "s"),
    "ideal_stopping_distance_mu_rec_m": ("ideal distance at mu_rec", "m"),
    "mean_adhesion_used": ("mean adhesion used", "1"),
    "adhesion_utilisation": ("adhesion utilisation (of mu_rec)", "1"),
    "max_abs_e_omega_after_transient": ("max |e_omega| after transient", "rad/s"),
    "max_abs_e_c_after_transient": ("max |e_c| after transient", "N m"),
    "max_abs_x_disp_after_transient": ("max |x_disp| after transient", "m"),
    "max_abs_y_disp_after_transient": ("max |y_disp| after transient", "m"),
    "min_wheel_load_N": ("min wheel-roller normal force", "N"),
    "max_wsp_active_fraction": ("largest fraction of time a WSP channel is active", "1"),
    "n_warn_events": ("safety warn events", "1"),
    "n_trip_events": ("safety trip events", "1"),
    "wall_time_s": ("wall time", "s"),
    "real_time_factor": ("wall / simulated time", "1"),
}


def summary_fields() -> dict[str, tuple[str, str]]:
    """Every summary key with its label and unit (the validity criteria and the monitors' peaks
    included)."""
    from .safety import MONITORS
    from .validity import CRITERIA

    out = dict(SUMMARY_FIELDS)
    for k, (label, formula) in CRITERIA.items():
        out[f"validity_{k}"] = (f"validity: {label} ({formula})", "1")
    for m, (unit, _, _, desc) in MONITORS.items():
        out[f"peak_{m}"] = (f"peak {desc}", unit)
    return out


#: the rows of the printed summary (the rest is in the run file and its report)
_PRINTED = ("stopping_distance_m", "stopping_time_s", "ideal_stopping_distance_mu_rec_m", "mean_adhesion_used",
            "adhesion_utilisation", "max_abs_e_omega_after_transient", "max_abs_e_c_after_transient",
            "max_abs_x_disp_after_transient", "max_abs_y_disp_after_transient", "min_wheel_load_N",
            "wall_time_s", "real_time_factor")


def format_summary(summary: dict, status: str, error: str = "", *, validity: str = "",
                   reasons=(), events=None, not_monitored=()) -> str:
    """Human-readable summary block: status, HIL validity with its reasons, the safety
    supervisor's events, then the metrics."""
    rows = [("status", status, ""), ("HIL validity", validity or None, "")]
    for key in _PRINTED:
        label, unit = SUMMARY_FIELDS[key]
        rows.append((label, summary.get(key), "" if unit == "1" else unit))
    lines = []
    for label, v, unit in rows:
        if v is None:                      # a metric this plant does not produce
            continue
        if isinstance(v, float):
            v = "n/a" if math.isnan(v) else f"{v:.4g}"
        lines.append(f"  {label:<34} {v} {unit}".rstrip())
    vi = next((i for i, ln in enumerate(lines) if ln.startswith("  HIL validity")), None)
    if vi is not None:
        lines[vi + 1:vi + 1] = [f"    - {r}" for r in reasons]
    if events is not None:
        n_warn = int(sum(1 for e in events if e["level"] == b"warn"))
        n_trip = int(sum(1 for e in events if e["level"] == b"trip"))
        lines.append(f"  {'safety events':<34} {n_warn} warn, {n_trip} trip")
        for e in list(events)[:8]:
            lines.append(f"    - t = {e['t']:.3f} s  {e['level'].decode()}  {e['monitor'].decode()} at "
                         f"{e['place'].decode()}: {e['value']:.4g} > {e['limit']:.4g} ({e['unit'].decode()})")
        if len(events) > 8:
            lines.append(f"    - ... {len(events) - 8} more in /events")
    if not_monitored:
        lines.append(f"  {'not monitored on this plant':<34} {', '.join(not_monitored)}")
    if error:
        lines.append(f"  error: {error}")
    return "\n".join(lines)


def subplots(nrows: int = 1, ncols: int = 1, figsize=None, **kw):
    """A matplotlib Figure and its axes without pyplot: library code never switches the caller's
    backend (a notebook keeps its own); ``Figure.savefig`` renders with Agg."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kw)


def write_figures(h5_path: str | Path, res) -> list[Path]:
    """PNG figures beside the run file: paper Fig. 5a, 5b, 6a, and speeds / WSP activity."""
    return figures_from_signals(Path(h5_path).with_suffix(""), res.signals, res.scenario.spec.test.transient_s,
                                res.scenario.vehicle.r_w_m)


def figures_from_signals(stem: Path, s: dict, transient_s: float, r_w: float) -> list[Path]:
    """The run figures ``<stem>_<name>.png`` from recorded signals (a run or a run file)."""
    t = s["t"]
    out = []

    def save(fig, suffix):
        p = Path(f"{stem}_{suffix}.png")
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        out.append(p)

    fig, ax = subplots(figsize=(8, 4.5))
    ax.plot(t, s["mu_mis"][:, 0], label=r"$\mu_{mis}$ (rig)", lw=1.0)
    ax.plot(t, s["mu_est"][:, 0], label=r"$\mu_{est}$ (estimator)", lw=0.6, alpha=0.7)
    ax.plot(t, s["mu_sim"][:, 0], label=r"$\mu_{sim}$ (virtual vehicle)", lw=1.2)
    ax.set(xlabel="t (s)", ylabel="adhesion coefficient (-)", title="Adhesion, wheelset I (paper Fig. 5a)")
    ax.grid(alpha=0.3)
    ax.legend()
    save(fig, "adhesion")

    for key, unit, title, suffix in (("e_c", "N m", "Torque estimation error $e_c$ (paper Fig. 5b)", "e_c"),
                                     ("e_omega", "rad/s", r"Angular speed error $e_\omega$ (paper Fig. 6a)",
                                      "e_omega")):
        fig, ax = subplots(figsize=(8, 4.5))
        for w in range(4):
            ax.plot(t, s[key][:, w], lw=0.7, label=f"wheelset {w + 1}")
        ax.axvline(transient_s, color="k", ls=":", lw=0.8, label="end of transient")
        ax.set(xlabel="t (s)", ylabel=f"{key} ({unit})", title=title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, suffix)

    fig, (a1, a2) = subplots(2, 1, figsize=(8, 6.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.4]})
    a1.plot(t, s["v_vehicle"] * 3.6, "k", lw=1.4, label="vehicle")
    a1.plot(t, s["V_ref"] * 3.6, "k:", lw=1.0, label=r"$V_{ref}$ (WSP)")
    for w in range(4):
        a1.plot(t, s["omega_w"][:, w] * r_w * 3.6, lw=0.7, label=f"wheelset {w + 1} (rig)")
    a1.set(ylabel="speed (km/h)", title="Speeds and WSP activity")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8, ncol=2)
    for w in range(4):
        a2.step(t, s["wsp_command"][:, w] + 4 * (3 - w) / 4 * 1.2, where="post", lw=0.7)
    a2.set(xlabel="t (s)", ylabel="WSP command", yticks=[])
    a2.text(0.01, 0.85, "per wheelset (1 top): 0 apply, 1 hold, 2 release, 3 periodic",
            transform=a2.transAxes, fontsize=7)
    save(fig, "speeds")

    if "y_disp" in s:                       # 3D plant: paper Fig. 6b and the vehicle on the rig
        fig, (a1, a2) = subplots(2, 1, figsize=(8, 6.5), sharex=True)
        for w in range(4):
            a1.plot(t, s["y_disp"][:, w] * 1e3, lw=0.8, label=f"wheelset {w + 1}")
        a1.set(ylabel="y_disp (mm)", title="Lateral displacement $y_{disp}$ on the rig (paper Fig. 6b)")
        a1.grid(alpha=0.3)
        a1.legend(fontsize=8)
        a2.plot(t, s["x_disp"] * 1e3, "k", lw=0.9, label="x_disp (carbody)")
        a2.set(xlabel="t (s)", ylabel="x_disp (mm)")
        a2.grid(alpha=0.3)
        a2.legend(fontsize=8)
        save(fig, "displacements")
        fig, ax = subplots(figsize=(8, 4.5))
        for i in range(8):
            ax.plot(t, s["N_c"][:, i] * 1e-3, lw=0.7, label=f"roller {i // 2 + 1}{'LR'[i % 2]}")
        ax.set(xlabel="t (s)", ylabel="normal force (kN)", title="Wheel–roller normal forces")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=4)
        save(fig, "normal_forces")
    return out
