"""One room per concept (docs/architecture.md): the plant registry and interface, the rig's shared
parts, the one metrics table, the Polach patch, no private imports between modules."""

import ast
import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from cdso_twin import SCENARIOS_DIR, metrics, output, report, safety, solver, study
from cdso_twin.adhesion import AdhesionParams
from cdso_twin.cli import build_parser
from cdso_twin.params import ParameterError
from cdso_twin.patch import PolachPatch
from cdso_twin.plant import (
    DEFAULT_PLANT,
    MULTIBODY_PLANTS,
    PLANT_3D,
    PLANT_REDUCED,
    PLANTS,
    REGISTRY,
    Plant,
    make_plant,
)
from cdso_twin.rig import RigParams
from cdso_twin.rig3d import Rig3DPlant
from cdso_twin.rig_reduced import ReducedRigPlant
from cdso_twin.scenario import MODEL_KINDS, load_scenario

PACKAGE = Path(__file__).resolve().parent.parent / "cdso_twin"
NOMINAL = SCENARIOS_DIR / "nominal_braking.toml"

#: what the HIL core uses of a plant (cdso_twin.plant.Plant)
METHODS = ("measure", "hold_speed", "settle", "actuate", "run", "record", "supervise")
ARRAYS = {"theta_r": 8, "omega_r": 8, "omega_w": 4, "T_c": 8, "N_c": 8, "T_lc": 8, "N_lc": 8, "T_motor": 8,
          "C_s": 4, "C_applied": 4}


# ------------------------------------------------------------------------------- plants


def test_the_registry_is_the_one_list_of_plants():
    assert PLANTS == tuple(REGISTRY) == (PLANT_3D, PLANT_REDUCED) and DEFAULT_PLANT in PLANTS
    for name, entry in REGISTRY.items():
        assert entry.name == name and callable(entry.factory) and len(entry.newton) == 3
    assert MULTIBODY_PLANTS == (PLANT_3D,)
    # everything that lists plants reads the registry
    assert set(solver.PLANT_NEWTON) == set(PLANTS)
    assert solver.SolverSettings().newton(PLANT_3D) == REGISTRY[PLANT_3D].newton
    assert study.StudyHeader.__dataclass_fields__["plant"].metadata["choices"] == PLANTS
    actions = {a.dest: a for a in build_parser()._subparsers._group_actions[0].choices["run"]._actions}
    assert tuple(actions["plant"].choices) == PLANTS and actions["plant"].default == DEFAULT_PLANT
    for m, (_, _, plants, _) in safety.MONITORS.items():
        assert set(plants) <= set(PLANTS) and plants, m
    assert safety.monitored(PLANT_REDUCED)[0] == [m for m, v in safety.MONITORS.items() if v[2] == PLANTS]


def _plants_metadata(obj):
    """The ``plants=`` of every parameter in the tree below ``obj``."""
    for f in dataclasses.fields(obj):
        if f.metadata.get("plants"):
            yield f.metadata["plants"]
        sub = getattr(obj, f.name)
        if dataclasses.is_dataclass(sub):
            yield from _plants_metadata(sub)


def test_plant_restricted_parameters_name_registered_plants():
    sc = load_scenario(NOMINAL)
    found = [p for kind in ("spec", *MODEL_KINDS) for p in _plants_metadata(getattr(sc, kind))]
    assert len(found) > 20 and all(set(p) <= set(PLANTS) for p in found)


def test_both_plants_have_the_plant_interface():
    for cls in (Rig3DPlant, ReducedRigPlant):
        for name in METHODS:
            assert callable(getattr(cls, name, None)), f"{cls.__name__}.{name}"
        assert cls.kind in REGISTRY and isinstance(cls.signals, dict)
    sc = load_scenario(NOMINAL)
    pl = make_plant(sc, PLANT_REDUCED)
    assert isinstance(pl, ReducedRigPlant) and pl.kind == PLANT_REDUCED
    for name, n in ARRAYS.items():
        assert getattr(pl, name).shape == (n,), name
    assert pl.static_wheel_load > 0
    members = set(Plant.__annotations__) | {m for m in vars(Plant) if not m.startswith("_")}
    assert members >= set(METHODS) | set(ARRAYS) | {"kind", "signals", "static_wheel_load"}
    with pytest.raises(ValueError, match="unknown plant 'x' .available: 3d, reduced"):
        make_plant(sc, "x")


def test_the_reduced_plant_imports_no_hil_block():
    code = ("import sys, cdso_twin.rig_reduced; "
            "print(sorted(m for m in ('cdso_twin.controller', 'cdso_twin.estimator', 'cdso_twin.vehicle', "
            "'cdso_twin.wsp', 'cdso_twin.hil') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "[]"


# ------------------------------------------------------------------------------- modules


def _private_imports(path: Path) -> list[str]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("cdso_twin")):
            out += [f"{path.relative_to(PACKAGE)}:{node.lineno} {a.name}" for a in node.names
                    if a.name.startswith("_") and not a.name.startswith("__")]
    return out


def test_no_private_name_is_imported_from_another_module():
    bad = [x for p in sorted(PACKAGE.rglob("*.py")) for x in _private_imports(p)]
    assert bad == []


def test_the_metric_names_are_one_table():
    assert output.SUMMARY_FIELDS is metrics.SUMMARY_FIELDS and output.summary_fields is metrics.summary_fields
    assert study.INDEX_METRICS is metrics.INDEX_METRICS and report.METRICS is metrics.REPORT_METRICS
    assert [k for k, *_ in report.METRICS] == ["max_abs_e_c_after_transient", "max_abs_e_omega_after_transient",
                                              "max_abs_x_disp_after_transient", "max_abs_y_disp_after_transient"]
    assert set(metrics.PRINTED) <= set(metrics.METRICS) and set(metrics.INDEX_METRICS) <= set(metrics.METRICS)


# ------------------------------------------------------------------------------- the Polach patch


def test_the_virtual_track_and_the_rig_share_one_patch_shape():
    sc = load_scenario(NOMINAL)
    assert type(sc.adhesion.patch) is PolachPatch and type(sc.rig.patch) is PolachPatch
    assert (sc.rig.patch.k_A, sc.rig.patch.C11) == (1.0, 3.436)                   # models/cdso_rig.toml [patch]
    assert (sc.adhesion.patch.k_A, sc.adhesion.patch.C11) == (0.30, 3.530)        # adhesion_degraded.toml
    for cls in (RigParams, AdhesionParams):                   # the files are the only copy of the patch
        (f,) = [f for f in dataclasses.fields(cls) if f.name == "patch"]
        assert f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    over = load_scenario(NOMINAL, ["rig.patch.k_A=0.9", "adhesion.patch.k_S=0.2"])
    assert over.rig.patch.k_A == 0.9 and over.rig.patch.C11 == 3.436 and over.adhesion.patch.k_S == 0.2
    with pytest.raises(ParameterError, match=r"'rig.k_A': unknown key \(did you mean 'rig.patch.k_A'\?\)"):
        load_scenario(NOMINAL, ["rig.k_A=0.9"])
