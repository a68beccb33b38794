"""Wheel–roller / wheel–rail geometry report: ``cdso-twin contact-geometry``.

For lateral shifts of a rigid wheelset (no penetration, the wheelset lowered and rolled until both
wheels touch), the contact positions on wheel and roller profiles, the rolling radii and their
difference and the contact angles, written to CSV and plotted to PNG.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from .profiles import read_profile
from .wheel_roller import WheelRollerPair

COLUMNS = ("shift_mm", "z_mm", "roll_mrad", "rrd_mm",
           "r_left_mm", "s_left_mm", "y_roller_left_mm", "gamma_left_deg", "n_contacts_left",
           "r_right_mm", "s_right_mm", "y_roller_right_mm", "gamma_right_deg", "n_contacts_right")


def rigid_contact(left: WheelRollerPair, right: WheelRollerPair, shift: float, yaw: float = 0.0,
                  tol: float = 1e-11):
    """Rigid contact of a wheelset shifted laterally by ``shift`` (m, + to the left) and yawed by
    ``yaw`` (rad): finds height z (m) and roll (rad) such that both wheels just touch.

    For a roll angle, each wheel's touching height follows from its smallest gap (the gap moves
    one to one with the height); the roll is then found where both heights agree (Brent). This is
    robust at the switch from tread to flange contact, where the smallest gap has a kink.
    Returns (z, roll, contacts_left, contacts_right); contact lists as from
    :meth:`WheelRollerPair.contacts` (first entry = touching point).
    """
    from scipy.optimize import brentq

    def min_gap(pair, z, roll):
        c = pair.contacts([0.0, shift, z], _rotvec(roll, yaw), margin=1.0)
        if not c:
            raise RuntimeError(f"no contact candidate at shift {shift * 1e3:.2f} mm, roll {roll:.3g}")
        return c[0]["gap"]

    def touch_height(pair, roll):
        z = 0.0
        for _ in range(60):
            g = min_gap(pair, z, roll)
            z -= g
            if abs(g) < tol:
                return z
        raise RuntimeError(f"touching height not found at shift {shift * 1e3:.2f} mm")

    h = lambda roll: touch_height(left, roll) - touch_height(right, roll)
    a, b = -1e-3, 1e-3
    ha, hb = h(a), h(b)
    while ha * hb > 0.0 and b < 0.05:
        a, b = 2.0 * a, 2.0 * b
        ha, hb = h(a), h(b)
    if ha * hb > 0.0:
        raise RuntimeError(f"rigid contact not found at shift {shift * 1e3:.2f} mm")
    roll = brentq(h, a, b, xtol=1e-13, rtol=1e-12)
    z = touch_height(left, roll)
    rv = _rotvec(roll, yaw)
    cl = left.contacts([0.0, shift, z], rv, margin=1e-8)
    cr = right.contacts([0.0, shift, z], rv, margin=1e-8)
    return z, roll, cl, cr


def _rotvec(roll, yaw):
    from scipy.spatial.transform import Rotation
    return Rotation.from_euler("ZX", [yaw, roll]).as_rotvec()


def geometry_table(left: WheelRollerPair, right: WheelRollerPair, shifts, yaw: float = 0.0):
    """Rows (dicts with COLUMNS) of the rigid-contact geometry for each lateral shift (m)."""
    rows = []
    for y in shifts:
        z, roll, cl, cr = rigid_contact(left, right, float(y), yaw)
        L, R = cl[0], cr[0]
        rows.append({
            "shift_mm": y * 1e3, "z_mm": z * 1e3, "roll_mrad": roll * 1e3,
            "rrd_mm": (L["rolling_radius"] - R["rolling_radius"]) * 1e3,
            "r_left_mm": L["rolling_radius"] * 1e3, "s_left_mm": L["s_wheel"] * 1e3,
            "y_roller_left_mm": L["y_roller"] * 1e3,
            "gamma_left_deg": math.degrees(L["contact_angle"]), "n_contacts_left": len(cl),
            "r_right_mm": R["rolling_radius"] * 1e3, "s_right_mm": R["s_wheel"] * 1e3,
            "y_roller_right_mm": R["y_roller"] * 1e3,
            "gamma_right_deg": math.degrees(R["contact_angle"]), "n_contacts_right": len(cr),
        })
    return rows


def write_csv(rows, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def plot(rows, path: Path, title: str) -> None:
    from matplotlib.figure import Figure

    y = np.array([r["shift_mm"] for r in rows])
    fig = Figure(figsize=(11, 7.5), constrained_layout=True)
    ax = fig.subplots(2, 2)
    ax[0, 0].plot(y, [r["rrd_mm"] for r in rows], "k.-")
    ax[0, 0].set(xlabel="lateral shift (mm)", ylabel="r_L - r_R (mm)", title="rolling-radius difference")
    ax[0, 1].plot(y, [r["gamma_left_deg"] for r in rows], ".-", label="left")
    ax[0, 1].plot(y, [r["gamma_right_deg"] for r in rows], ".-", label="right")
    ax[0, 1].set(xlabel="lateral shift (mm)", ylabel="contact angle (deg)", title="contact angle")
    ax[0, 1].legend()
    ax[1, 0].plot(y, [r["s_left_mm"] for r in rows], ".-", label="left")
    ax[1, 0].plot(y, [r["s_right_mm"] for r in rows], ".-", label="right")
    ax[1, 0].set(xlabel="lateral shift (mm)", ylabel="s on wheel (mm)", title="contact on the wheel profile")
    ax[1, 0].legend()
    ax[1, 1].plot(y, [r["y_roller_left_mm"] for r in rows], ".-", label="left")
    ax[1, 1].plot(y, [r["y_roller_right_mm"] for r in rows], ".-", label="right")
    ax[1, 1].set(xlabel="lateral shift (mm)", ylabel="y on roller/rail profile (mm)",
                 title="contact on the roller/rail profile")
    ax[1, 1].legend()
    fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``contact-geometry`` subcommand on an argparse subparsers object."""
    p = subparsers.add_parser(
        "contact-geometry",
        help="wheel-roller / wheel-rail contact geometry over lateral shift (CSV + PNG)",
        description="Rigid-contact geometry of a wheelset on its rollers (or on straight rails) "
                    "for lateral shifts: contact positions, rolling-radius difference, contact angles.")
    p.add_argument("--scenario", type=Path, default=None,
                   help="take the rig's laying angle, roller radius, wheel radius and wheel profile from this "
                        "scenario's parameter sets (default: the shipped nominal_braking scenario); the "
                        "options below override them")
    p.add_argument("--laying-angle", type=float, default=None, metavar="N",
                   help="laying angle 1:N of the roller/rail profile (20, 40; 0 = upright; else 5..1000); "
                        "default: rig.contact3d.laying_angle_inv")
    p.add_argument("--roller-radius", type=float, default=None,
                   help="roller radius (m, 0.1..10); default: rig.r_r_m")
    p.add_argument("--rail", action="store_true", help="straight rail (infinite counter-body radius)")
    p.add_argument("--wheel-radius", type=float, default=None,
                   help="nominal wheel rolling radius (m, 0.1..5); default: vehicle.r_w_m")
    p.add_argument("--wheel-profile", type=Path, default=None,
                   help="measured wheel profile (.prw or two-column y z in mm); "
                        "default: rig.contact3d.wheel_profile")
    p.add_argument("--shift-min", type=float, default=-10.0,
                   help="smallest lateral shift (mm, within +-30), default -10")
    p.add_argument("--shift-max", type=float, default=10.0, help="largest lateral shift (mm, within +-30), default 10")
    p.add_argument("--shift-step", type=float, default=0.25,
                   help="shift step (mm, > 0; at most 100001 shifts), default 0.25")
    p.add_argument("--yaw", type=float, default=0.0, help="yaw angle of the wheelset (mrad, within +-100), default 0")
    p.add_argument("--output", type=Path, default=Path("results/contact_geometry"),
                   help="output path without suffix (writes .csv and .png), default results/contact_geometry")
    p.set_defaults(func=run)
    return p


#: admissible ranges of the numeric options (beyond them the geometry is not a wheel on a roller/rail)
LIMITS: dict[str, Any] = {
    "wheel_radius": (0.1, 5.0),        # m
    "roller_radius": (0.1, 10.0),      # m
    "shift": 30.0,                     # mm: |lateral shift| (beyond flange contact the wheelset derails)
    "yaw": 100.0,                      # mrad
    "points": 100001,                  # shifts per table
}


def apply_scenario_defaults(args) -> None:
    """Fill the options left unset from the scenario's parameter sets (``--scenario``, default the
    shipped nominal braking test), so that the contact geometry has one source: the TOML sets."""
    from ..resources import real_path, scenarios_dir
    from ..rig import load_profile_ref
    from ..scenario import load_scenario

    path = args.scenario if args.scenario is not None else real_path(scenarios_dir() / "nominal_braking.toml")
    sc = load_scenario(path)
    if args.laying_angle is None:
        args.laying_angle = sc.rig.contact3d.laying_angle_inv
    if args.roller_radius is None:
        args.roller_radius = sc.rig.r_r_m
    if args.wheel_radius is None:
        args.wheel_radius = sc.vehicle.r_w_m
    args.wheel_profile_obj = None
    if args.wheel_profile is None:
        args.wheel_profile_obj = load_profile_ref(sc.rig.contact3d.wheel_profile, "wheel")   # None: S1002


def check_args(args) -> int:
    """Refuse impossible numeric options (a ParameterError naming the option); returns the number
    of shifts. Nothing is computed or written before this."""
    from ..params import ParameterError

    if args.laying_angle is None or args.roller_radius is None or args.wheel_radius is None:
        apply_scenario_defaults(args)

    def finite(name, value):
        if not math.isfinite(value):
            raise ParameterError(name, str(value), "must be a finite number")

    for name, value in (("--laying-angle", args.laying_angle), ("--roller-radius", args.roller_radius),
                        ("--wheel-radius", args.wheel_radius), ("--shift-min", args.shift_min),
                        ("--shift-max", args.shift_max), ("--shift-step", args.shift_step), ("--yaw", args.yaw)):
        finite(name, value)
    if not (args.laying_angle == 0 or 5.0 <= args.laying_angle <= 1000.0):
        raise ParameterError("--laying-angle", f"{args.laying_angle:g}",
                             "must be 0 (upright) or N of 1:N between 5 and 1000 (1:20, 1:40, ...)")
    lo, hi = LIMITS["wheel_radius"]
    if not lo <= args.wheel_radius <= hi:
        raise ParameterError("--wheel-radius", f"{args.wheel_radius:g}", f"must be between {lo:g} and {hi:g} m")
    lo, hi = LIMITS["roller_radius"]
    if not args.rail and not lo <= args.roller_radius <= hi:
        raise ParameterError("--roller-radius", f"{args.roller_radius:g}",
                             f"must be between {lo:g} and {hi:g} m (--rail for a straight rail)")
    lim = LIMITS["shift"]
    for name, value in (("--shift-min", args.shift_min), ("--shift-max", args.shift_max)):
        if abs(value) > lim:
            raise ParameterError(name, f"{value:g}", f"must be within +-{lim:g} mm (beyond, the wheelset derails)")
    if args.shift_min > args.shift_max:
        raise ParameterError("--shift-min", f"{args.shift_min:g}",
                             f"must not exceed --shift-max ({args.shift_max:g} mm)")
    if not args.shift_step > 0:
        raise ParameterError("--shift-step", f"{args.shift_step:g}", "must be > 0 mm")
    n = int(round((args.shift_max - args.shift_min) / args.shift_step)) + 1
    if n > LIMITS["points"]:
        raise ParameterError("--shift-step", f"{args.shift_step:g}",
                             f"gives {n} shifts, more than {LIMITS['points']}: choose a larger step")
    if abs(args.yaw) > LIMITS["yaw"]:
        raise ParameterError("--yaw", f"{args.yaw:g}", f"must be within +-{LIMITS['yaw']:g} mrad")
    return n


def run(args) -> int:
    from ..params import ParameterError
    from ..paths import check_output_file

    n = check_args(args)
    out = Path(args.output)
    csv_path, png_path = out.with_suffix(".csv"), out.with_suffix(".png")
    check_output_file(csv_path, (".csv",), key="--output")
    check_output_file(png_path, (".png",), key="--output")
    alpha = 0.0 if args.laying_angle == 0 else 1.0 / args.laying_angle
    rr = math.inf if args.rail else args.roller_radius
    wp = getattr(args, "wheel_profile_obj", None)
    if args.wheel_profile is not None:
        wp = read_profile(args.wheel_profile, kind="wheel")
        if wp.kind != "wheel":
            wp = type(wp)(wp.y, wp.z, kind="wheel", name=wp.name)
    kw = dict(r_wheel=args.wheel_radius, r_roller=rr, alpha=alpha, wheel_profile=wp)
    left, right = WheelRollerPair(side="left", **kw), WheelRollerPair(side="right", **kw)
    shifts = np.linspace(args.shift_min, args.shift_max, n) * 1e-3
    try:
        rows = geometry_table(left, right, shifts, args.yaw * 1e-3)
    except RuntimeError as exc:                  # no rigid contact: the wheelset is off its rollers
        raise ParameterError("--shift-min/--shift-max/--yaw", f"{args.shift_min:g}..{args.shift_max:g} mm",
                             f"{exc}: narrow the shift range or reduce the yaw") from None
    for f in (csv_path, png_path):
        if f.is_file():
            from ..cli import notice
            notice(f"replacing {f}")
    write_csv(rows, csv_path)
    body = "rail" if args.rail else f"roller r_r = {rr:.3f} m"
    plot(rows, png_path, f"{wp.name if wp else 'S1002'} on 60E1 1:{args.laying_angle:g}, {body}, "
                         f"r_w = {args.wheel_radius:.3f} m")
    print(f"wrote {csv_path} and {png_path}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="cdso-twin")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
