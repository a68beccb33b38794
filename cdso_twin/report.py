"""Study report: the comparison of paper section 4.3 (Figs. 8 and 9) from a study index.

For every case: the maximum torque-estimation error e_c, angular-speed error e_omega and the
longitudinal / lateral displacements x_disp, y_disp after the initial transient, each beside the
nominal case (ratio), with each case's status and validity (``valid`` | ``degraded`` |
``invalid``, empty when not evaluated) and the validity reasons. Writes ``report.md``,
``report.csv`` and one bar chart per metric.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from .metrics import REPORT_METRICS
from .study import read_index

#: (summary key, column label, unit, chart file suffix, chart title) of the report's metrics: the
#: entries of cdso_twin.metrics.METRICS with a study chart, in the order of the paper's figures
METRICS = REPORT_METRICS


def _val(rec: dict, key: str) -> float:
    v = rec["summary"].get(key)
    return math.nan if v is None else float(v)


def _fmt(v: float, digits: int = 4) -> str:
    return "n/a" if math.isnan(v) else f"{v:.{digits}g}"


def _cell(text: str) -> str:
    """Text safe inside a Markdown table cell."""
    return text.replace("|", "\\|").replace("\n", " ")


def write_report(index_path: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write the Markdown table, the CSV and the bar charts; returns the files written."""
    from .output import subplots  # no pyplot: the caller's backend is left alone

    idx = read_index(index_path)
    out = Path(out_dir) if out_dir else Path(index_path).parent
    out.mkdir(parents=True, exist_ok=True)
    cases = idx["cases"]
    nominal = next((c for c in cases if c["id"] == "nominal"), cases[0] if cases else None)
    files = []

    rows = []
    for c in cases:
        row = {"case": c["id"], "status": c["status"], "validity": c.get("validity", ""),
               "parameters": "; ".join(f"{k}={v}" for k, v in c["parameters"].items()) or "(nominal)"}
        for key, _label, _unit, _, _ in METRICS:
            v = _val(c, key)
            ref = _val(nominal, key) if nominal else math.nan
            row[key] = v
            row[key + "_vs_nominal"] = v / ref if ref and not math.isnan(ref) and not math.isnan(v) else math.nan
        row["stopping_distance_m"] = _val(c, "stopping_distance_m")
        row["validity_reasons"] = "; ".join(c.get("validity_reasons") or [])
        row["note"] = (c["error"] or "") + (
            f" not modelled by the {idx['plant']} plant: {', '.join(c['ignored_parameters'])}"
            if c["ignored_parameters"] else "")
        rows.append(row)

    csv_path = out / "report.csv"
    with open(csv_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["case"])
        w.writeheader()
        w.writerows(rows)
    files.append(csv_path)

    md = [f"# Study `{idx['study']}` on the {idx['plant']} plant", "",
          f"Maxima after the initial transient; ratio to case `{nominal['id'] if nominal else '-'}` in brackets.", "",
          "| case | status | validity | parameters | " + " | ".join(f"{lab} ({u})" for _, lab, u, _, _ in METRICS)
          + " | stopping distance (m) | note |",
          "|---" * (len(METRICS) + 6) + "|"]
    for r in rows:
        cells = []
        for key, *_ in METRICS:
            v, q = r[key], r[key + "_vs_nominal"]
            cells.append(_fmt(v) if math.isnan(q) else f"{_fmt(v)} ({q:.2f})")
        note = "; ".join(x for x in (r["note"].strip(), f"validity: {r['validity_reasons']}"
                                     if r["validity_reasons"] else "") if x)
        md.append(f"| {r['case']} | {r['status']} | {r['validity'] or 'not evaluated'} | {r['parameters']} | "
                  + " | ".join(cells) + f" | {_fmt(r['stopping_distance_m'], 5)} | {_cell(note)} |")
    md_path = out / "report.md"
    md_path.write_text("\n".join(md) + "\n")
    files.append(md_path)

    for key, label, unit, suffix, title in METRICS:
        vals = [r[key] for r in rows]
        fig, ax = subplots(figsize=(max(6.0, 0.55 * len(rows) + 2), 4.2))
        xs = range(len(rows))
        colors = ["tab:gray" if r["case"] == (nominal or {}).get("id") else
                  "tab:red" if r["status"] != "completed" else
                  "tab:orange" if r["validity"] in ("degraded", "invalid") else "tab:blue" for r in rows]
        bars = ax.bar(xs, [0 if math.isnan(v) else v for v in vals], color=colors)
        for b, c in zip(bars, cases):
            if c["ignored_parameters"]:          # same as nominal: the plant does not model the change
                b.set_hatch("//")
                b.set_alpha(0.45)
        ref = _val(nominal, key) if nominal else math.nan
        if not math.isnan(ref):
            ax.axhline(ref, color="k", ls="--", lw=0.8, label="nominal")
            ax.legend()
        for x, v in zip(xs, vals):
            if math.isnan(v):
                ax.text(x, 0, "n/a", ha="center", va="bottom", fontsize=7, rotation=90)
        ax.set_xticks(list(xs), [r["case"] for r in rows], rotation=60, ha="right", fontsize=8)
        hatched = any(c["ignored_parameters"] for c in cases)
        ax.set(ylabel=f"{label} ({unit})",
               title=title + (f" — hatched: perturbation not modelled by the {idx['plant']} plant" if hatched else ""))
        ax.title.set_fontsize(9)
        ax.grid(axis="y", alpha=0.3)
        fig.tight_layout()
        p = out / f"report_{suffix}.png"
        fig.savefig(p, dpi=110)
        files.append(p)
    return files
