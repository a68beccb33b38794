"""Notebook API (cdso_twin.api, docs/api.md): run, overrides, open_run equality, to_xarray, plot,
one default plant, the examples. Every run here is the reduced plant at 20 km/h (a few seconds)."""

import dataclasses
import inspect
import json
import os
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure

import cdso_twin
from cdso_twin import SCENARIOS_DIR, ParameterError
from cdso_twin.hil import DEFAULT_PLANT, HILLoop, RunResult
from cdso_twin.scenario import load_scenario as load_scenario_strings

ROOT = Path(__file__).resolve().parent.parent
NOMINAL = SCENARIOS_DIR / "nominal_braking.toml"
DICT = {"adhesion.mu_c": 0.06, "test": {"speed_kmh": 20}}            # dotted and nested
STRINGS = ["adhesion.mu_c=0.06", "test.speed_kmh=20"]


@pytest.fixture(scope="module")
def res() -> RunResult:
    return cdso_twin.run(NOMINAL, plant="reduced", overrides=DICT)


@pytest.fixture(scope="module")
def saved(res, tmp_path_factory) -> Path:
    return res.save(tmp_path_factory.mktemp("api") / "run.h5")


def _bit_identical(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), k


# ----------------------------------------------------------------------------- run and overrides


def test_dict_overrides_give_the_run_of_string_overrides(res):
    other = cdso_twin.run(NOMINAL, plant="reduced", overrides=STRINGS)
    _bit_identical(res.signals, other.signals)
    assert res == other, res.differences(other)
    assert not res.equals(other, timing=True)           # two runs: the wall times differ
    assert res.status == "completed" and res.plant == "reduced"
    assert res.scenario.adhesion.mu_c == 0.06 and res.scenario.spec.test.speed_kmh == 20.0
    assert res.scenario.text == other.scenario.text      # the override lines, in --set syntax


def test_the_overridden_scenario_is_the_one_of_the_cli():
    cli = load_scenario_strings(NOMINAL, STRINGS)                        # the --set path
    for overrides in (DICT, STRINGS, {"test.speed_kmh": np.int64(20), "adhesion": {"mu_c": np.float64(0.06)}}):
        assert cdso_twin.load_scenario(NOMINAL, overrides).parameters() == cli.parameters()
    assert cdso_twin.load_scenario(NOMINAL, STRINGS).text == cli.text
    # overrides on a Scenario object apply to its resolved values
    base = cdso_twin.load_scenario(NOMINAL)
    assert cdso_twin.load_scenario(base, DICT).parameters() == cli.parameters()
    assert cdso_twin.load_scenario(base) is base


@pytest.mark.parametrize("overrides, key, message", [
    ({"adhesion.mu_cc": 0.06}, "adhesion.mu_cc", "unknown key (did you mean 'mu_c'?)"),
    ({"adhesion": {"mu_cc": 0.06}}, "adhesion.mu_cc", "unknown key"),
    (["adhesion.mu_cc=0.06"], "adhesion.mu_cc", "unknown key"),
    ({"test": {"speed_kmh": "fast"}}, "test.speed_kmh", "must be a number, got str 'fast'"),
    ({"seed": 2.0}, "seed", "must be an integer, got float 2.0"),              # a float for an int, as in TOML
    (["seed=2.0"], "seed", "must be an integer, got float 2.0"),
    ({"test.wsp_enabled": 1}, "test.wsp_enabled", "must be true or false"),
    ({"controller.k_Nm": True}, "controller.k_Nm", "must be a number"),
    ({"seed": None}, "seed", "must be a TOML value"),                          # TOML has no None
    ({"test.speed_kmh": -20}, "test.speed_kmh", "must be > 0"),
    ({"test.stop_speed_kmh": 90.0}, "test.stop_speed_kmh", "must be below test.speed_kmh"),
    ({"test.speed_kmh": 20, "test": {"speed_kmh": 30}}, "test.speed_kmh", "given twice"),
    ({"test.speed_kmh.x": 1}, "test.speed_kmh.x", "is not a section"),
])
def test_a_bad_override_is_a_parameter_error_naming_the_key(overrides, key, message):
    for target in (NOMINAL, cdso_twin.load_scenario(NOMINAL)):
        with pytest.raises(ParameterError) as e:
            cdso_twin.run(target, plant="reduced", overrides=overrides)
        assert e.value.key == key and f"'{key}'" in str(e.value) and message in str(e.value)


def test_bad_arguments_are_refused():
    with pytest.raises(ParameterError, match="'plant': must be one of"):
        cdso_twin.run(NOMINAL, plant="2d")
    with pytest.raises(ParameterError, match="not one string"):
        cdso_twin.load_scenario(NOMINAL, "seed=2")
    with pytest.raises(ParameterError, match="'models.rig'"):
        cdso_twin.load_scenario(cdso_twin.load_scenario(NOMINAL), {"models.rig": "cdso_rig"})
    with pytest.raises(ParameterError, match="is a study file"):
        cdso_twin.load_scenario(SCENARIOS_DIR / "robustness_table2.toml")


def test_notices_are_warnings():
    with pytest.warns(cdso_twin.Notice) as notices:
        r = cdso_twin.run(NOMINAL, plant="reduced",
                          overrides={"test": {"speed_kmh": 20, "max_time_s": 0.2, "x_disp_m": 0.001}})
    messages = [str(w.message) for w in notices]
    assert any("does not model test.x_disp_m" in m for m in messages)
    assert any("test.max_time_s = 0.2 s is shorter" in m for m in messages)
    assert r.status == "failed" and "did not stop within test.max_time_s" in r.error


# ----------------------------------------------------------------------------- one run per plant, one default


def test_a_loop_runs_once():
    sc = cdso_twin.load_scenario(NOMINAL, {"test": {"speed_kmh": 20, "max_time_s": 0.1}})
    loop = HILLoop(sc, plant="reduced")
    assert loop.run(progress=False).status == "failed"                     # stopped at max_time_s
    with pytest.raises(RuntimeError, match="has run already"):
        loop.run(progress=False)


def test_one_default_plant_for_the_cli_the_api_and_studies():
    from cdso_twin.cli import build_parser
    from cdso_twin.study import StudyHeader

    assert DEFAULT_PLANT == "3d"
    assert inspect.signature(HILLoop).parameters["plant"].default == DEFAULT_PLANT
    assert inspect.signature(cdso_twin.run).parameters["plant"].default == DEFAULT_PLANT
    assert StudyHeader.__dataclass_fields__["plant"].default == DEFAULT_PLANT
    assert build_parser().parse_args(["run", str(NOMINAL)]).plant == DEFAULT_PLANT


# ----------------------------------------------------------------------------- save / open_run


def test_save_then_open_run_gives_an_equal_result(res, saved):
    back = cdso_twin.open_run(saved)
    assert isinstance(back, RunResult)
    _bit_identical(back.signals, res.signals)
    assert back == res, back.differences(res)
    assert back.equals(res, timing=True)                 # the file keeps the wall time too
    assert back.scenario.parameters() == res.scenario.parameters()
    assert back.scenario.text == res.scenario.text
    assert (back.status, back.validity, back.validity_reasons, back.plant) == \
        (res.status, res.validity, res.validity_reasons, res.plant)
    np.testing.assert_equal(back.summary, res.summary)                   # NaN-aware (monitors a plant lacks)
    assert back.events.tobytes() == res.events.tobytes()


def test_open_run_rebuilds_a_scenario_that_runs_the_same_test(res, saved):
    again = cdso_twin.run(cdso_twin.open_run(saved).scenario, plant="reduced")
    assert again == res, again.differences(res)


def test_equality_sees_every_difference(res):
    sig = {k: v.copy() for k, v in res.signals.items()}
    sig["omega_w"][10, 2] = np.nextafter(sig["omega_w"][10, 2], np.inf)       # one bit
    changed = dataclasses.replace(res, signals=sig)
    assert changed != res and "signal 'omega_w': 1 of" in changed.differences(res)[0]
    assert dataclasses.replace(res, status="failed") != res
    assert dataclasses.replace(res, summary={**res.summary, "stopping_distance_m": 1.0}) != res
    assert dataclasses.replace(res, validity_reasons=["x"]) != res
    other = cdso_twin.load_scenario(res.scenario, {"seed": 2})
    assert "scenario parameters differ in scenario" in dataclasses.replace(res, scenario=other).differences(res)
    assert dataclasses.replace(res, wall_time_s=res.wall_time_s + 1) == res   # timing: only with timing=True
    assert res != "a run" and res == res


def test_summary_with_units(res):
    s = res.summary_with_units()
    assert list(s)[0] == "stopping_distance_m"
    assert s["stopping_distance_m"].unit == "m" and s["stopping_distance_m"].value == res.summary["stopping_distance_m"]
    assert s["max_abs_e_c_after_transient"].unit == "N m"
    assert set(s) == set(res.summary)
    assert "HIL validity" in str(res) and res.validity in str(res)


# ----------------------------------------------------------------------------- xarray, figures


def test_to_xarray(res):
    pytest.importorskip("xarray")
    ds = res.to_xarray()
    n = len(res.signals["t"])
    assert ds.sizes["time"] == n and ds.sizes["wheelset"] == 4 and ds.sizes["roller"] == 8
    assert ds["omega_w"].dims == ("time", "wheelset") and ds["omega_r"].dims == ("time", "roller")
    assert ds["v_vehicle"].dims == ("time",)
    assert ds["omega_w"].attrs["units"] == "rad/s"
    np.testing.assert_array_equal(ds["omega_w"].values, res.signals["omega_w"])


def test_plot_gives_figures_and_leaves_the_backend(res, tmp_path):
    from cdso_twin.output import write_figures

    before = matplotlib.get_backend()
    figs = res.plot()
    assert [f.get_label() for f in figs] == ["adhesion", "e_c", "e_omega", "speeds"]
    # the figures cdso-twin run writes as PNGs (<stem>_<name>.png)
    assert [p.stem.split("run_", 1)[1] for p in write_figures(tmp_path / "run.h5", res)] == \
        [f.get_label() for f in figs]
    chosen = res.plot("omega_w", "v_vehicle")
    assert [f.get_label() for f in chosen] == ["omega_w", "v_vehicle"]
    assert all(isinstance(f, Figure) for f in figs + chosen)
    assert len(chosen[0].axes[0].lines) == 4
    with pytest.raises(KeyError, match="did you mean 'omega_w'"):
        res.plot("omega_ww")
    assert matplotlib.get_backend() == before


def test_no_backend_switch_and_no_pyplot_in_a_fresh_process(saved):
    # a process with its own backend (svg) opens the run file and plots: backend kept, no pyplot
    code = ("import sys, matplotlib; matplotlib.use('svg'); import cdso_twin; "
            f"r = cdso_twin.open_run({str(saved)!r}); figs = r.plot(); "
            f"r.plot('C_s')[0].savefig({str(saved)!r} + '.png'); "
            "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend(); "
            "assert 'matplotlib.pyplot' not in sys.modules; print(len(figs))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "4"


def test_import_cdso_twin_stays_light():
    code = "import sys, cdso_twin; assert 'cdso_twin.hil' not in sys.modules; print(cdso_twin.run.__module__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "cdso_twin.api"


#: library files still calling matplotlib.use (not the API's files; to be fixed by their owners)
_USE_PENDING: set[str] = set()


def test_library_code_does_not_switch_the_backend():
    pkg = ROOT / "cdso_twin"
    calls = {p.relative_to(pkg).as_posix() for p in pkg.rglob("*.py") if "matplotlib.use(" in p.read_text()}
    assert calls <= _USE_PENDING, calls - _USE_PENDING


# ----------------------------------------------------------------------------- examples


def test_quickstart_script(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "quickstart.py"), str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert out.returncode == 0, out.stderr
    assert "open_run gives the same RunResult" in out.stdout and "HIL validity" in out.stdout
    assert (tmp_path / "quickstart.h5").is_file()
    assert {p.name for p in tmp_path.glob("*.png")} >= {"quickstart_adhesion.png", "quickstart_omega_w.png"}


def test_quickstart_notebook(tmp_path, monkeypatch):
    """The notebook's code cells, executed in order in one namespace (no Jupyter needed)."""
    nb = json.loads((ROOT / "examples" / "quickstart.ipynb").read_text(encoding="utf-8"))
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert code and all(c["outputs"] == [] and c["execution_count"] is None for c in code)   # no outputs stored
    monkeypatch.setenv("CDSO_TWIN_OUT", str(tmp_path))
    before = matplotlib.get_backend()
    ns: dict = {"__name__": "__main__"}
    for i, cell in enumerate(code):
        exec(compile("".join(cell["source"]), f"quickstart.ipynb[{i}]", "exec"), ns)
    assert ns["again"] == ns["res"]
    assert (tmp_path / "quickstart.h5").is_file() and (tmp_path / "quickstart_speeds.png").is_file()
    assert matplotlib.get_backend() == before
    assert os.environ["CDSO_TWIN_OUT"] == str(tmp_path)
