"""Issue 9 (installable): where parameter sets and profiles are looked up, the shipped data,
`cdso-twin models`, `cdso-twin init`, `--version`."""

import re
import shutil
import zipfile
from importlib.metadata import version
from pathlib import Path

import pytest

import cdso_twin
from cdso_twin import MODELS_DIR, SCENARIOS_DIR, resources
from cdso_twin.cli import main
from cdso_twin.params import ParameterError
from cdso_twin.scenario import MODEL_KINDS, load_scenario, resolve_model_path

ROOT = Path(__file__).resolve().parent.parent
NOMINAL = SCENARIOS_DIR / "nominal_braking.toml"
SHIPPED_RIG = MODELS_DIR / "cdso_rig.toml"


def rig_with_mass(path: Path, m_r_kg: float) -> Path:
    """A copy of the shipped rig set with another roller mass (to see which file was read)."""
    text = SHIPPED_RIG.read_text(encoding="utf-8")
    text, n = re.subn(r"(?m)^m_r_kg = [0-9.e+]+", f"m_r_kg = {m_r_kg}", text)
    assert n == 1
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture
def scenario(tmp_path):
    p = tmp_path / "nominal.toml"
    shutil.copy(NOMINAL, p)
    return p


# ------------------------------------------------------------------------------- shipped data


def test_source_checkout_reads_the_top_level_folders():
    assert Path(str(resources.models_dir())).resolve() == (ROOT / "models").resolve()
    assert Path(str(resources.scenarios_dir())).resolve() == (ROOT / "scenarios").resolve()
    assert MODELS_DIR.resolve() == (ROOT / "models").resolve()           # compatibility names
    assert SCENARIOS_DIR.resolve() == (ROOT / "scenarios").resolve()
    assert (ROOT / "cdso_twin" / "py.typed").is_file()
    names = resources.shipped_model_names()
    assert "cdso_rig" in names and "e464" in names and len(names) == len(list((ROOT / "models").glob("*.toml")))


#: the modules that look up parameter sets, profiles and scenarios
LOOKUP_MODULES = ("resources.py", "scenario.py", "rig.py", "rig_reduced.py", "rig3d.py", "study.py", "cli.py")


@pytest.mark.parametrize("module", LOOKUP_MODULES)
def test_library_code_uses_the_resource_lookup(module):
    """The lookups go through cdso_twin.resources, not through the repository root (the names
    MODELS_DIR, SCENARIOS_DIR, REPO_ROOT of cdso_twin/__init__.py stay for compatibility only)."""
    text = (ROOT / "cdso_twin" / module).read_text(encoding="utf-8")
    for name in ("MODELS_DIR", "SCENARIOS_DIR", "REPO_ROOT"):
        assert not re.search(rf"\b{name}\b", text), f"cdso_twin/{module} uses {name}"


def test_real_path_of_a_zipped_resource(tmp_path):
    z = tmp_path / "pkg.zip"
    with zipfile.ZipFile(z, "w") as f:
        f.writestr("models/x.toml", "a = 1\n")
    p = resources.real_path(zipfile.Path(z, "models/x.toml"))
    assert isinstance(p, Path) and p.read_text() == "a = 1\n"


# ------------------------------------------------------------------------------- parameter sets


def test_shipped_sets_when_nothing_is_beside_the_scenario(scenario):
    sc = load_scenario(scenario)
    assert Path(sc.sources["rig"]).resolve() == SHIPPED_RIG.resolve()
    assert sc.rig.m_r_kg == 2980.0


def test_a_set_beside_the_scenario_comes_before_the_shipped_one(scenario):
    d = scenario.parent
    rig_with_mass(d / "models" / "cdso_rig.toml", 3100.0)
    sc = load_scenario(scenario)
    assert Path(sc.sources["rig"]) == d / "models" / "cdso_rig.toml" and sc.rig.m_r_kg == 3100.0
    rig_with_mass(d / "cdso_rig.toml", 3200.0)                       # <dir>/<name>.toml before models/
    sc = load_scenario(scenario)
    assert Path(sc.sources["rig"]) == d / "cdso_rig.toml" and sc.rig.m_r_kg == 3200.0
    assert resolve_model_path("cdso_rig", d) == d / "cdso_rig.toml"
    assert Path(sc.sources["vehicle"]).resolve() == (MODELS_DIR / "e464.toml").resolve()   # others shipped


def test_a_toml_path_is_relative_to_the_scenario(scenario):
    d = scenario.parent
    rig_with_mass(d / "sets" / "heavy.toml", 3300.0)
    rig_with_mass(d / "models" / "sets" / "heavy.toml", 1.0)         # not searched for a path
    sc = load_scenario(scenario, ["models.rig='sets/heavy.toml'"])
    assert Path(sc.sources["rig"]) == d / "sets" / "heavy.toml" and sc.rig.m_r_kg == 3300.0


def test_the_error_lists_the_places_searched(scenario, capsys):
    d = scenario.parent
    with pytest.raises(ParameterError) as exc:
        load_scenario(scenario, ["models.rig='cdso_rg'"])
    msg = str(exc.value)
    assert "'models.rig'" in msg and "parameter set 'cdso_rg' not found: searched" in msg
    places = [str(d / "cdso_rg.toml"), str(d / "models" / "cdso_rg.toml"), str(MODELS_DIR / "cdso_rg.toml")]
    assert all(p in msg for p in places)
    assert msg.index(places[0]) < msg.index(places[1]) < msg.index(places[2])
    assert "did you mean 'cdso_rig'?" in msg
    assert main(["check", str(scenario), "--set", "models.rig='cdso_rg'"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and places[0] in err and places[2] in err
    with pytest.raises(ParameterError, match=r"parameter set 'none/x.toml' not found \(.*none/x.toml; a path"):
        load_scenario(scenario, ["models.rig='none/x.toml'"])


# ------------------------------------------------------------------------------- profiles


PROFILE = MODELS_DIR / "profiles" / "wheel_measured_example.txt"


def test_a_profile_beside_the_parameter_set_comes_first(scenario):
    d = scenario.parent
    rig = rig_with_mass(d / "models" / "myrig.toml", 2980.0)
    rig.write_text(rig.read_text().replace('wheel_profile = "S1002"', 'wheel_profile = "profiles/wheel.txt"'))
    (d / "models" / "profiles").mkdir()
    shutil.copy(PROFILE, d / "models" / "profiles" / "wheel.txt")
    sc = load_scenario(scenario, ["models.rig='myrig'"])
    assert Path(sc.rig.contact3d.wheel_profile) == d / "models" / "profiles" / "wheel.txt"
    # a shipped profile named in a local set: found in the shipped models/, the reference kept
    rig.write_text(rig.read_text().replace("profiles/wheel.txt", "profiles/wheel_measured_example.txt"))
    sc = load_scenario(scenario, ["models.rig='myrig'"])
    assert sc.rig.contact3d.wheel_profile == "profiles/wheel_measured_example.txt"
    from cdso_twin.rig import load_profile_ref
    assert load_profile_ref(sc.rig.contact3d.wheel_profile, "wheel").y.size > 10


def test_a_profile_in_a_scenario_override_is_relative_to_the_scenario(scenario):
    d = scenario.parent
    (d / "profiles").mkdir()
    shutil.copy(PROFILE, d / "profiles" / "worn.txt")
    sc = load_scenario(scenario, ["rig.contact3d.wheel_profile='profiles/worn.txt'"])
    assert Path(sc.rig.contact3d.wheel_profile) == d / "profiles" / "worn.txt"
    sc = load_scenario(scenario, ["rig.contact3d.wheel_profile='profiles/wheel_measured_example.txt'"])
    assert sc.rig.contact3d.wheel_profile == "profiles/wheel_measured_example.txt"      # shipped


def test_a_missing_profile_names_the_places_searched(scenario):
    d = scenario.parent
    with pytest.raises(ParameterError) as exc:
        load_scenario(scenario, ["rig.contact3d.wheel_profile='profiles/nope.txt'"])
    msg = str(exc.value)
    assert "'rig.contact3d.wheel_profile'" in msg and "profile file not found: searched" in msg
    assert str(d / "profiles" / "nope.txt") in msg and str(MODELS_DIR / "profiles" / "nope.txt") in msg
    rig = rig_with_mass(d / "myrig.toml", 2980.0)
    rig.write_text(rig.read_text().replace('wheel_profile = "S1002"', 'wheel_profile = "p/none.txt"'))
    with pytest.raises(ParameterError) as exc:
        load_scenario(scenario, ["models.rig='myrig'"])
    msg = str(exc.value)
    assert msg.startswith(f"{rig}, line ") and "'contact3d.wheel_profile'" in msg
    assert str(d / "p" / "none.txt") in msg and str(MODELS_DIR / "p" / "none.txt") in msg


# ------------------------------------------------------------------------------- commands


def test_models_lists_every_shipped_set_with_its_kind(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    for info in resources.list_models():
        assert info.kind in MODEL_KINDS, info
        line = next(ln for ln in out.splitlines() if ln.split()[:1] == [info.name])
        assert f"{info.kind} ({info.cls})" in line and info.description.split(" [")[0] in line
    kinds = {m.name: m.kind for m in resources.list_models()}
    assert kinds["cdso_rig"] == "rig" and kinds["e464_real_wheel"] == "vehicle" and kinds["wsp_default"] == "wsp"
    assert "CDSO full-scale roller rig, Firenze-Osmannoro" in out
    assert "profiles/wheel_measured_example.txt" in out and "profiles/60E1.txt" in out


def test_init_writes_a_starter_that_is_the_nominal_test(tmp_path, capsys):
    target = tmp_path / "my_test"
    assert main(["init", str(target)]) == 0
    out = capsys.readouterr().out
    f = target / "my_test.toml"
    assert f.is_file() and str(f) in out and "cdso-twin run" in out
    text = f.read_text(encoding="utf-8")
    assert 'name = "my_test"' in text and "cdso-twin run my_test.toml" in text and "cdso-twin models" in text
    a, b = load_scenario(NOMINAL).parameters(), load_scenario(f).parameters()
    assert b["scenario"]["name"] == "my_test"
    for k in ("name", "description"):
        a["scenario"].pop(k), b["scenario"].pop(k)
    assert a == b                                           # the same test as the shipped nominal one
    assert main(["check", str(f)]) == 0


def test_init_refuses_to_overwrite(tmp_path, capsys):
    target = tmp_path / "exp"
    assert main(["init", str(target)]) == 0
    f = target / "exp.toml"
    f.write_text("# mine\n", encoding="utf-8")
    capsys.readouterr()
    assert main(["init", str(target)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith(f"error: {f}: already exists")
    assert f.read_text(encoding="utf-8") == "# mine\n"
    (tmp_path / "afile").write_text("x")
    assert main(["init", str(tmp_path / "afile")]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert (tmp_path / "afile").read_text() == "x"


def test_init_names_the_scenario_after_the_folder(tmp_path, capsys):
    assert resources.starter_name(tmp_path / "brake test 2") == "brake_test_2"
    assert resources.starter_name(tmp_path / ".hidden") == "hidden"
    assert main(["init", str(tmp_path / "brake test 2")]) == 0
    assert load_scenario(tmp_path / "brake test 2" / "brake_test_2.toml").name == "brake_test_2"


def test_version(capsys):
    assert main(["--version"]) == 0
    out = capsys.readouterr().out.strip()
    assert out == f"cdso-twin {cdso_twin.__version__}"
    assert cdso_twin.__version__ == version("cdso_twin")
