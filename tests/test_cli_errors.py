"""Every user error of the CLI (issue 8): exit code 2, exactly ONE line 'error: ...' on stderr
naming the file or option and the reason, no traceback, and nothing written (no result file, no
.tmp, no index.h5, no new folder). Each case runs in a fresh folder that is also the working
directory, so default outputs (results/...) would show up there."""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import pytest
from conftest import assert_user_error, tree_snapshot

from cdso_twin import SCENARIOS_DIR
from cdso_twin.cli import main

NOMINAL = (SCENARIOS_DIR / "nominal_braking.toml").as_posix()
FAST = ["--plant", "reduced", "--set", "test.speed_kmh=20", "--no-progress", "--no-plots"]


# ------------------------------------------------------------------------------- fixtures of a case

def _latin1(d: Path) -> str:
    p = d / "latin1.toml"
    p.write_bytes(b'name = "caf\xe9"\n')
    return str(p)


def _study(d: Path, body: str = '[[case]]\nid = "a"\nset = { "test.speed_kmh" = 10.0 }\n',
           scenario: str = NOMINAL, name: str = "st") -> str:
    p = d / "study.toml"
    p.write_text(f'name = "{name}"\nscenario = "{scenario}"\nplant = "reduced"\n' + body)
    return str(p)


def _scenario_named(d: Path, name: str) -> str:
    text = Path(NOMINAL).read_text().replace('name = "nominal_braking"', f'name = "{name}"')
    p = d / "named.toml"
    p.write_text(text)
    return str(p)


def _scenario_with_bad_model(d: Path) -> str:
    (d / "rig_latin1.toml").write_bytes(b"# caf\xe9\n")
    text = Path(NOMINAL).read_text().replace('rig = "cdso_rig"', 'rig = "rig_latin1.toml"')
    p = d / "bad_model.toml"
    p.write_text(text)
    return str(p)


def _a_file(d: Path) -> Path:
    p = d / "README.md"
    p.write_text("a file, not a folder\n")
    return p


def _folder(d: Path, name: str) -> Path:
    p = d / name
    p.mkdir()
    return p


def _not_hdf5(d: Path) -> str:
    p = d / "fake.h5"
    p.write_text("not HDF5\n")
    return str(p)


def _neither_h5(d: Path) -> str:
    p = d / "other.h5"
    with h5py.File(p, "w") as f:
        f["x"] = [1.0, 2.0]
    return str(p)


def _run_file(d: Path) -> str:
    p = d / "run.h5"
    with h5py.File(p, "w") as f:
        f.attrs["status"] = "completed"
        f.create_group("signals")["t"] = [0.0, 1.0]
        f.create_group("summary")
    return str(p)


def _broken_index(d: Path, folder: bool = False) -> str:
    out = d / "st_out"
    out.mkdir()
    p = out / "index.h5"
    with h5py.File(p, "w") as f:
        f.attrs["case_order"] = "not json ["
    return str(out if folder else p)


def _garbage_index(d: Path) -> Path:
    out = d / "st_out"
    out.mkdir()
    (out / "index.h5").write_text("garbage\n")
    return out


# every case: (id, argv builder (tmp folder -> argv), words the one stderr line must contain)
CASES = [
    # --- input files
    ("run-not-utf8", lambda d: ["run", _latin1(d), *FAST], ["latin1.toml", "not valid UTF-8"]),
    ("check-not-utf8", lambda d: ["check", _latin1(d)], ["latin1.toml", "not valid UTF-8"]),
    ("study-not-utf8", lambda d: ["study", _latin1(d), "--no-progress"], ["latin1.toml", "not valid UTF-8"]),
    ("render-not-utf8", lambda d: ["render", _latin1(d)], ["latin1.toml", "not valid UTF-8"]),
    ("study-base-not-utf8", lambda d: ["study", _study(d, scenario=_latin1(d)), "--no-progress"],
     ["latin1.toml", "not valid UTF-8"]),
    ("run-model-not-utf8", lambda d: ["run", _scenario_with_bad_model(d), *FAST], ["rig_latin1.toml", "UTF-8"]),
    ("run-missing-file", lambda d: ["run", str(d / "none.toml"), *FAST], ["none.toml", "cannot read"]),
    ("run-numba-with-connectors", lambda d: ["run", NOMINAL, "--set", "solver.integrator=numba", "--set",
                                             "solver.suspension=connectors", *FAST],
     ["solver.integrator", 'needs suspension = "element"']),
    ("run-bad-integrator", lambda d: ["run", NOMINAL, "--set", "solver.integrator=rk4", *FAST],
     ["solver.integrator", "rk4"]),
    ("check-missing-file", lambda d: ["check", str(d / "none.toml")], ["none.toml", "cannot read"]),
    ("run-a-study", lambda d: ["run", _study(d), *FAST], ["study.toml", "is a study file", "cdso-twin study"]),
    ("run-a-mc-study",
     lambda d: ["run", _study(d, '[monte_carlo]\nn = 2\nuniform = { "adhesion.mu_c" = [0.05, 0.08] }\n'), *FAST],
     ["is a study file"]),
    ("render-a-study", lambda d: ["render", _study(d)], ["is a study file"]),
    ("study-a-scenario", lambda d: ["study", NOMINAL, "--no-progress"], ["nominal_braking.toml", "is a scenario",
                                                                         "cdso-twin run"]),
    ("run-bad-key", lambda d: ["run", NOMINAL, *FAST, "--set", "test.speed=80"], ["'test.speed'", "unknown key"]),
    # --- scenario names that are no file names (default output results/<name>.h5)
    # (cdso_twin.scenario refuses such names itself; the CLI's own check is tested below)
    ("run-name-escapes", lambda d: ["run", _scenario_named(d, "../../x"), *FAST], ["named.toml", "'name'"]),
    ("run-name-slash", lambda d: ["run", _scenario_named(d, "a/b"), *FAST], ["named.toml", "'name'"]),
    ("run-name-empty", lambda d: ["run", _scenario_named(d, ""), *FAST], ["named.toml", "'name'"]),
    ("render-name-escapes", lambda d: ["render", _scenario_named(d, "../../x")], ["named.toml", "'name'"]),
    ("study-name-escapes", lambda d: ["study", _study(d, name="../../st"), "--no-progress"], ["study.toml", "'name'"]),
    # --- output paths (checked before anything runs)
    ("run-out-under-file", lambda d: ["run", NOMINAL, *FAST, "--out", str(_a_file(d) / "x.h5")],
     ["--out", "README.md", "is a file"]),
    ("run-out-deep-under-file", lambda d: ["run", NOMINAL, *FAST, "--out", str(_a_file(d) / "a" / "b" / "x.h5")],
     ["--out", "README.md", "is a file"]),
    ("run-out-is-folder", lambda d: ["run", NOMINAL, *FAST, "--out", str(_folder(d, "x.h5"))],
     ["--out", "x.h5", "folder"]),
    ("run-out-proc", lambda d: ["run", NOMINAL, *FAST, "--out", "/proc/cdso_twin_test/x.h5"],
     ["--out", "/proc", "cannot create files"]),
    ("run-out-suffix", lambda d: ["run", NOMINAL, *FAST, "--out", str(d / "x.txt")], ["--out", "must end in .h5"]),
    ("study-out-under-file", lambda d: ["study", _study(d), "--no-progress", "--out", str(_a_file(d) / "st")],
     ["--out", "README.md", "is a file"]),
    ("study-out-is-file", lambda d: ["study", _study(d), "--no-progress", "--out", str(_a_file(d))],
     ["--out", "README.md", "not a folder"]),
    ("study-out-proc", lambda d: ["study", _study(d), "--no-progress", "--out", "/proc/cdso_twin_test"],
     ["--out", "/proc", "cannot create files"]),
    ("report-out-under-file", lambda d: ["report", _broken_index(d), "--out", str(_a_file(d) / "rep")],
     ["--out", "README.md", "is a file"]),
    ("report-out-proc", lambda d: ["report", _broken_index(d), "--out", "/proc/cdso_twin_test"],
     ["--out", "/proc"]),
    ("render-out-under-file", lambda d: ["render", NOMINAL, "--out", str(_a_file(d) / "x.png")],
     ["--out", "README.md", "is a file"]),
    ("render-out-is-folder", lambda d: ["render", NOMINAL, "--out", str(_folder(d, "x.png"))], ["--out", "folder"]),
    ("render-out-suffix", lambda d: ["render", NOMINAL, "--out", str(d / "x.h5")], ["--out", "must end in .png"]),
    ("geometry-out-under-file", lambda d: ["contact-geometry", "--output", str(_a_file(d) / "geo")],
     ["--output", "README.md", "is a file"]),
    ("geometry-out-proc", lambda d: ["contact-geometry", "--output", "/proc/cdso_twin_test/geo"],
     ["--output", "/proc"]),
    ("geometry-out-is-folder", lambda d: ["contact-geometry", "--output", str(_folder(d, "geo.csv"))[:-4]],
     ["--output", "geo.csv", "folder"]),
    # --- study options and index
    ("study-workers-0", lambda d: ["study", _study(d), "--workers", "0", "--no-progress", "--out", str(d / "o")],
     ["--workers", "'0'", "at least 1"]),
    ("study-workers-negative", lambda d: ["study", _study(d), "--workers", "-2", "--no-progress",
                                          "--out", str(d / "o")], ["--workers", "'-2'", "at least 1"]),
    ("study-workers-not-int", lambda d: ["study", _study(d), "--workers", "two"], ["--workers", "invalid int"]),
    ("study-garbage-index", lambda d: ["study", _study(d), "--no-progress", "--out", str(_garbage_index(d))],
     ["index.h5", "cannot be read", "choose another --out"]),
    ("study-resume-garbage-index", lambda d: ["study", _study(d), "--no-progress", "--resume",
                                              "--out", str(_garbage_index(d))], ["index.h5", "cannot be read"]),
    ("study-bad-executor", lambda d: ["study", _study(d), "--no-progress", "--executor", "slurm",
                                      "--out", str(d / "o")], ["--executor", "slurm"]),
    # --- report inputs
    ("report-not-hdf5", lambda d: ["report", _not_hdf5(d)], ["fake.h5", "not an HDF5 file"]),
    ("report-text-file", lambda d: ["report", _latin1(d)], ["latin1.toml", "not an HDF5 file"]),
    ("report-missing", lambda d: ["report", str(d / "none.h5")], ["none.h5", "no such file"]),
    ("report-folder-without-index", lambda d: ["report", str(_folder(d, "empty"))], ["empty", "no study index"]),
    ("report-neither", lambda d: ["report", _neither_h5(d)], ["other.h5", "neither a study index"]),
    ("report-broken-index", lambda d: ["report", _broken_index(d, folder=True)], ["index.h5", "not a readable"]),
    # --- render options
    ("render-size", lambda d: ["render", NOMINAL, "--size", "big"], ["--size", "WIDTHxHEIGHT"]),
    ("render-time-negative", lambda d: ["render", NOMINAL, "--time", "-1"], ["--time", ">= 0"]),
    ("render-time-nan", lambda d: ["render", NOMINAL, "--time", "nan"], ["--time", "finite"]),
    ("render-zoom", lambda d: ["render", NOMINAL, "--zoom", "0"], ["--zoom", "> 0"]),
    # --- contact-geometry options
    *[(f"geometry{'_'.join(opts)}", (lambda o: lambda d: ["contact-geometry", *o, "--output", str(d / "g")])(opts),
       words) for opts, words in [
        (("--shift-step", "0"), ["--shift-step", "> 0"]),
        (("--shift-step", "-0.5"), ["--shift-step", "> 0"]),
        (("--shift-step", "nan"), ["--shift-step", "finite"]),
        (("--shift-step", "1e-6"), ["--shift-step", "more than"]),
        (("--shift-min", "5", "--shift-max", "-5"), ["--shift-min", "--shift-max"]),
        (("--shift-min", "-40"), ["--shift-min", "30 mm"]),
        (("--shift-max", "inf"), ["--shift-max", "finite"]),
        (("--laying-angle", "-20"), ["--laying-angle"]),
        (("--laying-angle", "1"), ["--laying-angle"]),
        (("--wheel-radius", "0"), ["--wheel-radius"]),
        (("--wheel-radius", "-0.445"), ["--wheel-radius"]),
        (("--roller-radius", "-1"), ["--roller-radius"]),
        (("--roller-radius", "0"), ["--roller-radius"]),
        (("--yaw", "500"), ["--yaw", "mrad"]),
        (("--wheel-profile", "/nonexistent/worn.txt"), ["worn.txt", "cannot read"]),
    ]],
    # --- argparse errors are one line too
    ("run-bad-plant", lambda d: ["run", NOMINAL, "--plant", "4d"], ["--plant", "invalid choice"]),
    ("run-unknown-option", lambda d: ["run", NOMINAL, "--fast"], ["unrecognized arguments", "--fast"]),
    ("no-command", lambda d: [], ["required"]),
]
CASES.append(("report-malformed-run-file", lambda d: ["report", _run_file(d)], ["run.h5", "cdso_twin run file"]))


@pytest.mark.parametrize("argv_of, words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_user_error_is_one_line_exit_2_and_writes_nothing(tmp_path, monkeypatch, capfd, argv_of, words):
    monkeypatch.chdir(tmp_path)
    argv = argv_of(tmp_path)
    before = tree_snapshot(tmp_path)
    assert_user_error(main(argv), capfd, words, tmp_path, before)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a 0o500 folder: covered by the /proc cases")
def test_read_only_folder_is_refused_before_running(tmp_path, capfd):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["run", NOMINAL, *FAST, "--out", str(ro / "x.h5")]) == 2
        err = capfd.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "cannot create files" in err[0]
        assert not list(ro.iterdir())
    finally:
        ro.chmod(0o700)


def test_probe_is_honest_for_root(tmp_path, monkeypatch):
    """os.access says yes for root everywhere: the probe file decides (and is removed)."""
    from cdso_twin.params import ParameterError
    from cdso_twin.paths import check_output_dir, check_output_file

    monkeypatch.setattr(os, "access", lambda *a, **k: True)
    with pytest.raises(ParameterError, match="cannot create files in '/proc'"):
        check_output_file("/proc/x.h5")
    with pytest.raises(ParameterError, match="cannot create files in '/sys'"):
        check_output_dir("/sys/cdso")
    assert check_output_file(tmp_path / "a" / "b" / "x.h5") == tmp_path / "a" / "b" / "x.h5"
    assert not (tmp_path / "a").exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize("name", ["../../x", "../x", "a/b", "", ".", "..", "a\\b", ".hidden", "x\n"])
def test_default_output_stays_inside_results(tmp_path, monkeypatch, name):
    """The CLI's own check of results/<name>.h5, whatever cdso_twin.scenario accepts."""
    from cdso_twin.params import ParameterError
    from cdso_twin.paths import default_output

    monkeypatch.chdir(tmp_path)
    with pytest.raises(ParameterError, match="'name'"):
        default_output("results", name, ".h5", "s.toml")
    assert default_output("results", "nominal_braking", ".h5", "s.toml") == Path("results/nominal_braking.h5")
    assert not list(tmp_path.iterdir())


def test_default_output_may_be_a_symlink(tmp_path, monkeypatch):
    from cdso_twin.paths import default_output
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results").mkdir()
    (tmp_path / "elsewhere.h5").write_bytes(b"")
    (tmp_path / "results" / "nominal.h5").symlink_to(tmp_path / "elsewhere.h5")
    assert default_output("results", "nominal", ".h5", "s.toml") == Path("results/nominal.h5")
