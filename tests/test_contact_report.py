"""The contact-geometry report command."""

import argparse
import csv

import pytest

from cdso_twin.contact import report


def _run(argv):
    parser = argparse.ArgumentParser(prog="cdso-twin")
    sub = parser.add_subparsers(dest="command", required=True)
    report.add_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.mark.parametrize("extra", [[], ["--rail", "--laying-angle", "40", "--wheel-radius", "0.625"]])
def test_contact_geometry_writes_csv_and_png(tmp_path, extra):
    out = tmp_path / "geo"
    rc = _run(["contact-geometry", "--shift-min", "-8", "--shift-max", "8", "--shift-step", "2",
               "--output", str(out)] + extra)
    assert rc == 0
    rows = list(csv.DictReader(open(out.with_suffix(".csv"))))
    assert [float(r["shift_mm"]) for r in rows] == [-8, -6, -4, -2, 0, 2, 4, 6, 8]
    assert set(report.COLUMNS) == set(rows[0])
    centre = rows[4]
    assert float(centre["rrd_mm"]) == pytest.approx(0.0, abs=1e-6)
    assert float(rows[-1]["gamma_left_deg"]) > 45.0          # flange contact at +8 mm
    assert float(rows[0]["gamma_right_deg"]) > 45.0
    png = out.with_suffix(".png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10000


def test_contact_geometry_bad_profile_file(tmp_path):
    bad = tmp_path / "worn.txt"
    bad.write_text("0 0\n2 1\n1 2\n3 3\n")
    from cdso_twin.contact.profiles import ProfileError
    with pytest.raises(ProfileError, match="worn.txt"):
        _run(["contact-geometry", "--wheel-profile", str(bad), "--output", str(tmp_path / "x")])


def test_contact_geometry_takes_its_defaults_from_a_scenario(tmp_path):
    """One source: without options the geometry is that of the scenario's rig (default the shipped
    nominal scenario); --scenario with a 1:40 rig equals --laying-angle 40."""
    from cdso_twin import SCENARIOS_DIR
    from cdso_twin.cli import main
    sc = tmp_path / "rig40.toml"
    sc.write_text((SCENARIOS_DIR / "nominal_braking.toml").read_text()
                  .replace("[models]", "[rig.contact3d]\nlaying_angle_inv = 40.0\n\n[models]", 1))
    common = ["contact-geometry", "--shift-min", "-3", "--shift-max", "3", "--shift-step", "1"]
    assert main([*common, "--scenario", str(sc), "--output", str(tmp_path / "a")]) == 0
    assert main([*common, "--laying-angle", "40", "--output", str(tmp_path / "b")]) == 0
    assert main([*common, "--output", str(tmp_path / "c")]) == 0
    a, b, c = ((tmp_path / f"{x}.csv").read_text() for x in "abc")
    assert a == b and a != c
