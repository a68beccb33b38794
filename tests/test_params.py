"""Parameter sets and scenarios: clear errors for bad input, before anything runs."""

import dataclasses
import importlib
import re
import tomllib

import pytest
from conftest import shipped_file_with

from cdso_twin import MODELS_DIR, SCENARIOS_DIR
from cdso_twin.params import ParameterError, apply_overrides, load, read_toml
from cdso_twin.rig import RigParams
from cdso_twin.scenario import MODEL_KINDS, load_scenario
from cdso_twin.vehicle import VehicleParams

NOMINAL = SCENARIOS_DIR / "nominal_braking.toml"


def _declared_class(path):
    """The dataclass a model file names in its first line ('... — cdso_twin.module.Class')."""
    m = re.search(r"cdso_twin\.([\w.]+)\.(\w+)", path.read_text(encoding="utf-8").splitlines()[0])
    assert m, f"{path.name}: the first line must name its dataclass (cdso_twin.module.Class)"
    return getattr(importlib.import_module(f"cdso_twin.{m.group(1)}"), m.group(2))


@pytest.mark.parametrize("path", sorted(MODELS_DIR.glob("*.toml")), ids=lambda p: p.name)
def test_every_model_file_loads_to_its_dataclass(path):
    cls = _declared_class(path)
    assert cls in MODEL_KINDS.values()
    obj = load(cls, path)
    assert isinstance(obj, cls)
    assert dataclasses.replace(obj) == obj            # what the file gives passes the constructor's checks


def test_table1_values():
    rig = load(RigParams, MODELS_DIR / "cdso_rig.toml")
    veh = load(VehicleParams, MODELS_DIR / "e464.toml")
    assert (rig.r_r_m, rig.J_r_kgm2, rig.J_mot_kgm2, rig.T_nom_Nm, rig.omega_max_rad_s) == (0.725, 705, 200, 38500, 141)
    assert (veh.r_w_m, veh.m_w_kg, veh.J_w_kgm2) == (0.445, 1300, 160)
    assert veh.mass_kg == pytest.approx(72000.0)
    real = load(VehicleParams, MODELS_DIR / "e464_real_wheel.toml")
    assert real.r_w_m == 0.625


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, key, reason", [
    ("r_r_m = 0.725\nroller_mass = 3\n", "roller_mass", "unknown key"),
    ("r_r_m = 0.0\n", "r_r_m", "must be > 0"),
    ("m_r_kg = -2980.0\n", "m_r_kg", "must be > 0"),
    ("r_r_m = 'big'\n", "r_r_m", "must be a number"),
    ("r_r_m = true\n", "r_r_m", "must be a number"),
    ("[sensors]\nencoder_bits = 2.5\n", "sensors.encoder_bits", "must be an integer"),
    ("omega_base_rad_s = 200.0\n", "omega_base_rad_s", "must not exceed omega_max_rad_s"),
])
def test_bad_rig_file_names_file_and_key(tmp_path, text, key, reason):
    p = _write(tmp_path, "rig.toml", shipped_file_with("cdso_rig", tomllib.loads(text)))   # one key changed
    with pytest.raises(ParameterError) as exc:
        load(RigParams, p)
    msg = str(exc.value)
    assert str(p) in msg and f"'{key}'" in msg and reason in msg


def test_a_rig_file_lacking_a_key_names_file_and_key(tmp_path):
    """Every physical value must be in the file: there is no default to fall back on."""
    text = (MODELS_DIR / "cdso_rig.toml").read_text(encoding="utf-8")
    p = _write(tmp_path, "rig.toml", re.sub(r"(?m)^r_r_m\s*=.*$", "", text))
    with pytest.raises(ParameterError) as exc:
        load(RigParams, p)
    assert str(exc.value) == f"{p}: 'r_r_m': missing (no default)"
    p = _write(tmp_path, "rig.toml", re.sub(r"(?m)^encoder_bits\s*=.*$", "", text))
    with pytest.raises(ParameterError, match=r"rig.toml: 'sensors.encoder_bits': missing \(no default\)$"):
        load(RigParams, p)


def test_unknown_key_suggests_the_close_name(tmp_path):
    p = _write(tmp_path, "veh.toml", "m_carbdy_kg = 1.0\n")
    with pytest.raises(ParameterError, match="did you mean 'm_carbody_kg'"):
        load(VehicleParams, p)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ParameterError, match="cannot read file"):
        read_toml(tmp_path / "missing.toml")
    p = _write(tmp_path, "bad.toml", "a = [1, 2\n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        read_toml(p)


def test_nominal_scenario_resolves():
    sc = load_scenario(NOMINAL)
    assert sc.name == "nominal_braking"
    assert (sc.adhesion.mu_c, sc.adhesion.mu_rec, sc.adhesion.tau_m_per_J) == (0.08, 0.15, 1.9e-4)
    assert sc.dt == pytest.approx(2e-4)
    assert (sc.controller.k_Nm, sc.controller.delta_rad_s, sc.controller.sigma_s_rad) == (2e4, 0.03, 10.0)
    assert sc.estimator.cutoff_hz == 1000.0
    assert "mu_c" in sc.parameters_json()


@pytest.mark.parametrize("override, key, reason", [
    ("test.sped_kmh=80", "test.sped_kmh", "unknown key"),
    ("testt.speed_kmh=80", "testt", "unknown key"),
    ("adhesion.mu_c=-0.1", "adhesion.mu_c", "must be >= 0"),
    ("adhesion.mu_rec=0.05", "adhesion.mu_rec", "must be >= mu_c"),
    ("hil.rate_hz=0", "hil.rate_hz", "must be >= 1000"),
    ("estimator.cutoff_hz=3000", "estimator.cutoff_hz", "Nyquist"),
    ("controller.k_Nm='high'", "controller.k_Nm", "must be a number"),
    ("vehicle.m_w_kg=-1300", "vehicle.m_w_kg", "must be > 0"),
    ("models.rig='no_such_rig'", "models.rig", "not found"),
    ("test.speed_kmh=500", "test.speed_kmh", "must be <= 400"),
    ("test.speed_kmh=380", "test.speed_kmh", "omega_max"),
    ("test.brake_start_s=1.0", "test.brake_start_s", "initial_brake_applied"),
    ("rig.sensors.encoder_bits=4", "rig.sensors.encoder_bits", "must be >= 8"),
    ("rig.contact3d.wheel_profile='profiles/missing.txt'", "rig.contact3d.wheel_profile", "profile file not found"),
    ("rig.contact3d.roller_profile='S1002'", "rig.contact3d.roller_profile", "is not a rail profile"),
    ("rig.contact3d.laying_angle_inv=-20", "rig.contact3d.laying_angle_inv", "must be >= 0"),
    ("test.settle_s=-1", "test.settle_s", "must be >= 0"),
])

def test_bad_scenario_values(override, key, reason):
    with pytest.raises(ParameterError) as exc:
        load_scenario(NOMINAL, [override])
    assert f"'{key}'" in str(exc.value) and reason in str(exc.value)


def test_unreadable_profile_file_is_refused(tmp_path):
    bad = tmp_path / "wheel.txt"
    bad.write_text("# s F\n1 2\n3 x\n")
    with pytest.raises(ParameterError) as exc:
        load_scenario(NOMINAL, [f"rig.contact3d.wheel_profile='{bad}'"])
    assert "'rig.contact3d.wheel_profile'" in str(exc.value) and "not a number" in str(exc.value)


def test_measured_profile_file_is_accepted():
    sc = load_scenario(NOMINAL, ["rig.contact3d.wheel_profile='profiles/wheel_measured_example.txt'"])
    assert sc.rig.contact3d.wheel_profile.endswith("wheel_measured_example.txt")


def test_set_overrides_reach_the_parameter_sets():
    sc = load_scenario(NOMINAL, ["controller.k_Nm=1e4", "test.speed_kmh=60", "rig.sensors.encoder_bits=20"])
    assert sc.controller.k_Nm == 1e4 and sc.spec.test.speed_kmh == 60 and sc.rig.sensors.encoder_bits == 20
    assert "# controller.k_Nm=1e4" in sc.text


def test_apply_overrides_does_not_touch_the_input():
    data = {"a": {"b": 1}}
    out = apply_overrides(data, ["a.b=2", "c=x"])
    assert data == {"a": {"b": 1}} and out == {"a": {"b": 2}, "c": "x"}
