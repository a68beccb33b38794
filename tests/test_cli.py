"""Command line: bad input gives a clear error and writes nothing."""

import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import h5py
import pytest

from cdso_twin import SCENARIOS_DIR, cli
from cdso_twin.cli import main

NOMINAL = str(SCENARIOS_DIR / "nominal_braking.toml")


@pytest.mark.parametrize("args, message", [
    (["--set", "test.speed=80"], "'test.speed': unknown key"),
    (["--set", "adhesion.mu_c=-1"], "'adhesion.mu_c': must be >= 0"),
    (["--set", "vehicle.m_carbody_kg=-5"], "'vehicle.m_carbody_kg': must be > 0"),
    (["--set", "estimator.cutoff_hz=2600"], "Nyquist"),
    (["--set", "models.vehicle=missing"], "'models.vehicle': parameter set 'missing' not found"),
])
def test_bad_input_is_refused_before_running(tmp_path, capsys, args, message):
    out = tmp_path / "res" / "x.h5"
    assert main(["run", NOMINAL, "--out", str(out), "--no-progress", *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "res").exists()


def test_unreadable_scenario(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[test\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "x.h5")]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    assert main(["check", str(tmp_path / "none.toml")]) == 2


def test_check_validates_without_running(capsys):
    assert main(["check", NOMINAL]) == 0
    assert "OK" in capsys.readouterr().out


# ------------------------------------------------------------------------------- issue 8

ROOT = Path(__file__).resolve().parent.parent
FAST = ["--plant", "reduced", "--set", "test.speed_kmh=20", "--no-progress", "--no-plots"]


def _err_lines(capfd):
    out, err = capfd.readouterr()
    assert "Traceback" not in out + err
    return out, [line for line in err.splitlines() if line.strip()]


def test_check_a_monte_carlo_only_study(tmp_path, capfd):
    p = tmp_path / "mc.toml"
    p.write_text(f'name = "mc"\nscenario = "{Path(NOMINAL).as_posix()}"\nplant = "reduced"\n'
                 '[monte_carlo]\nn = 3\nseed = 2\nuniform = { "adhesion.mu_c" = [0.05, 0.08] }\n')
    assert main(["check", str(p)]) == 0
    out, err = _err_lines(capfd)
    assert "OK (study 'mc', 3 cases, plant reduced)" in out and err == []


def test_check_study_with_set_says_it_is_ignored(capfd):
    study = str(Path(NOMINAL).parent / "robustness_table2.toml")
    assert main(["check", study, "--set", "adhesion.mu_c=0.05"]) == 0
    out, err = _err_lines(capfd)
    assert "OK (study" in out
    assert len(err) == 1 and err[0].startswith("notice: ") and "--set is ignored" in err[0]


def test_scenario_notices_are_printed_by_check_and_run(tmp_path, monkeypatch, capfd):
    import cdso_twin.scenario as scenario_module
    seen = []

    def fake(sc, plant):
        seen.append(plant)
        return [f"a notice for the {plant} plant"]

    monkeypatch.setattr(scenario_module, "scenario_notices", fake, raising=False)
    assert main(["check", NOMINAL, "--plant", "reduced"]) == 0
    _, err = _err_lines(capfd)
    assert err == ["notice: a notice for the reduced plant"]
    out = tmp_path / "x.h5"
    assert main(["run", NOMINAL, *FAST, "--out", str(out)]) == 0
    _, err = _err_lines(capfd)
    assert err == ["notice: a notice for the reduced plant"] and out.is_file()
    assert seen == ["reduced", "reduced"]


# exit codes of run: (extra --set, exit code, status); the run file is written in every case
EXIT_CASES = [
    ([], 0, "completed"),
    (["validity.speed_tracking.degraded=1e-4", "validity.speed_tracking.invalid=0.9"], 3, "completed"),
    (["safety.macro_slip.warn=1e-6", "safety.macro_slip.trip=1e-5", "safety.macro_slip.persist_s=0"], 4, "tripped"),
    (["test.max_time_s=1"], 1, "failed"),
]


@pytest.mark.parametrize("sets, code, status", EXIT_CASES, ids=["valid", "degraded", "tripped", "not-stopped"])
def test_run_exit_codes(tmp_path, capfd, sets, code, status):
    out = tmp_path / "x.h5"
    argv = ["run", NOMINAL, *FAST, "--out", str(out)] + [a for s in sets for a in ("--set", s)]
    assert main(argv) == code
    text, err = _err_lines(capfd)
    assert all(line.startswith("notice: ") for line in err)             # e.g. max_time_s too short
    assert f"status                             {status}" in text
    assert "validity" in text
    if code == 3:
        assert "degraded" in text and "speed tracking" in text        # the reason is listed
    with h5py.File(out) as f:
        assert f.attrs["status"] == status
    assert not list(tmp_path.glob("*.tmp"))


def test_replacing_an_output_file_is_a_notice(tmp_path, capfd):
    out = tmp_path / "x.h5"
    out.write_bytes(b"old")
    assert main(["run", NOMINAL, *FAST, "--out", str(out)]) == 0
    _, err = _err_lines(capfd)
    assert err == [f"notice: replacing {out}"]
    assert h5py.is_hdf5(out)


def test_exit_code_rules():
    ns = types.SimpleNamespace
    assert cli.run_exit_code(ns(status="completed", validity="valid")) == 0
    assert cli.run_exit_code(ns(status="completed", validity="")) == 3           # not judged is not valid
    assert cli.run_exit_code(ns(status="completed", validity="degraded")) == 3
    assert cli.run_exit_code(ns(status="completed", validity="invalid")) == 3
    assert cli.run_exit_code(ns(status="failed", validity="valid")) == 1
    assert cli.run_exit_code(ns(status="tripped", validity="invalid")) == 4
    assert cli.run_exit_code(ns(status="interrupted", validity="")) == 130

    def summ(status, validity=None, not_run=0):
        return {"status": status, "validity": validity or {}, "not_run": not_run}
    assert cli.study_exit_code(summ({"completed": 3}, {"valid": 3})) == 0
    assert cli.study_exit_code(summ({"completed": 2, "failed": 1}, {"valid": 2})) == 1
    assert cli.study_exit_code(summ({"completed": 2, "tripped": 1}, {"valid": 2, "invalid": 1})) == 3
    assert cli.study_exit_code(summ({"completed": 3}, {"valid": 2, "degraded": 1})) == 3
    assert cli.study_exit_code(summ({"completed": 2}, {"valid": 2}, not_run=1)) == 1
    assert cli.study_exit_code(summ({"completed": 2}, {"valid": 1, "not evaluated": 1})) == 3


def test_run_help_lists_the_exit_codes(capsys):
    assert main(["run", "--help"]) == 0
    text = capsys.readouterr().out
    for words in ("0    completed", "1    failed", "2    user error", "3    completed, but", "4    tripped",
                  "130  interrupted"):
        assert words in text
    assert main(["study", "--help"]) == 0
    assert "130  interrupted" in capsys.readouterr().out


def test_ctrl_c_while_building_the_model(tmp_path, monkeypatch, capfd):
    import cdso_twin.hil as hil

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(hil.HILLoop, "__init__", interrupted)
    assert main(["run", NOMINAL, *FAST, "--out", str(tmp_path / "x.h5")]) == 130
    _, err = _err_lines(capfd)
    assert len(err) == 1 and err[0].startswith("interrupted")
    assert not list(tmp_path.iterdir())


def test_ctrl_c_during_a_study(tmp_path, monkeypatch, capfd):
    import cdso_twin.study as study_module

    def interrupted(*a, **k):
        raise KeyboardInterrupt                      # run_study re-raises it after cleaning up

    monkeypatch.setattr(study_module, "run_study", interrupted)
    study = str(Path(NOMINAL).parent / "robustness_table2.toml")
    assert main(["study", study, "--out", str(tmp_path / "st"), "--no-progress"]) == 130
    _, err = _err_lines(capfd)
    assert len(err) == 1 and err[0].startswith("interrupted")
    assert not list(tmp_path.iterdir())


def test_interrupt_guard_stops_the_loop_and_restores_the_handler(monkeypatch):
    import cdso_twin.hil as hil

    calls = []
    monkeypatch.setattr(hil, "request_interrupt", lambda: calls.append(1), raising=False)
    before = signal.getsignal(signal.SIGINT)
    with cli.InterruptGuard() as guard:
        os.kill(os.getpid(), signal.SIGINT)          # first Ctrl-C: asks the loop to stop
        time.sleep(0.05)
        assert calls == [1] and guard.interrupted
        with pytest.raises(KeyboardInterrupt):       # second Ctrl-C: the usual KeyboardInterrupt
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
    assert signal.getsignal(signal.SIGINT) is before


def test_report_of_a_run_file_writes_the_run_report(tmp_path, capfd):
    run = tmp_path / "run.h5"
    assert main(["run", NOMINAL, "--plant", "reduced", "--set", "test.speed_kmh=20", "--no-plots", "--no-progress",
                 "--out", str(run)]) == 0
    capfd.readouterr()
    assert main(["report", str(run), "--out", str(tmp_path / "rep")]) == 0
    out, err = _err_lines(capfd)
    assert err == [] and str(tmp_path / "rep" / "run_report.md") in out
    md = (tmp_path / "rep" / "run_report.md").read_text()
    assert "status: **completed**" in md and "HIL validity: **valid**" in md
    assert not [p for p in (tmp_path / "rep").iterdir() if p.name.startswith(".report-")]


def _sigint_run(tmp_path, delay_s):
    out = tmp_path / "x.h5"
    cmd = [str(ROOT / ".venv" / "bin" / "cdso-twin"), "run", "scenarios/nominal_braking.toml", "--plant", "reduced",
           "--out", str(out), "--no-progress"]
    if not Path(cmd[0]).exists():
        cmd[:1] = [sys.executable, "-m", "cdso_twin.cli"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        time.sleep(delay_s)                          # start-up ~2 s, then ~8 s of simulation
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, stdout, stderr


def test_ctrl_c_during_run_writes_nothing(tmp_path):
    for delay in (4.5, 6.5):                         # a slow start-up: try once more, later
        rc, stdout, stderr = _sigint_run(tmp_path, delay)
        if "interrupted at t =" in stderr or rc != 130:
            break
    assert rc == 130, (rc, stdout, stderr)
    assert "interrupted at t =" in stderr, stderr
    assert len(stderr.strip().splitlines()) == 1 and "Traceback" not in stderr, stderr
    assert not list(tmp_path.iterdir())                 # no x.h5, no x.h5.tmp, no figures


def test_study_with_a_degraded_case_exits_3(tmp_path, capfd):
    p = tmp_path / "st.toml"
    p.write_text(f'name = "st"\nscenario = "{Path(NOMINAL).as_posix()}"\nplant = "reduced"\n'
                 '[[case]]\nid = "ok"\nset = { "test.speed_kmh" = 10.0 }\n'
                 '[[case]]\nid = "degraded"\nset = { "test.speed_kmh" = 10.0, '
                 '"validity.speed_tracking.degraded" = 1e-4, "validity.speed_tracking.invalid" = 0.9 }\n')
    out = tmp_path / "out"
    assert main(["study", str(p), "--out", str(out), "--workers", "1", "--no-progress"]) == 3
    text, err = _err_lines(capfd)
    assert "2/2 cases completed" in text and (out / "index.h5").is_file()
