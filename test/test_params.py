"""Parameter tables: validation, and the YAML in params/ they generate."""
import subprocess
import sys

import pytest
import yaml

from conftest import PARAMS
from furuta_common.params import ParamError, ParamSpec, ParamTable, load_yaml_parameters
from furuta_sim.plant_params import PLANT_TABLE, effects_from_values, plant_from_values


def test_range_type_and_choice_checks():
    spec = ParamSpec("x", 1.0, "a number", "rad", 0.0, 2.0)
    assert spec.check(1) == 1.0 and isinstance(spec.check(1), float)
    with pytest.raises(ParamError, match=r"x = 3 rad is out of range \[0, 2\]"):
        spec.check(3.0)
    with pytest.raises(ParamError, match="must be float"):
        spec.check("1.0")
    with pytest.raises(ParamError, match="not a finite"):
        spec.check(float("nan"))
    with pytest.raises(ParamError, match="not one of"):
        ParamSpec("mode", "a", "", choices=("a", "b")).check("c")
    with pytest.raises(ParamError, match="4 elements"):
        ParamSpec("v", [0.0] * 4, "", length=4).check([1.0, 2.0])
    with pytest.raises(ParamError, match="must be int"):
        ParamSpec("n", 1, "").check(True)


def test_table_check_keeps_current_values_on_refusal():
    current = PLANT_TABLE.defaults()
    snapshot = dict(current)
    with pytest.raises(ParamError, match="read-only"):
        PLANT_TABLE.check(current, {"model.l": 0.5}, live=True)
    with pytest.raises(ParamError, match="5 ms"):
        PLANT_TABLE.check(current, {"substeps": 1, "sample_period_s": 0.05})
    with pytest.raises(ParamError, match="no parameter"):
        PLANT_TABLE.check(current, {"nonsense": 1.0})
    assert current == snapshot
    merged = PLANT_TABLE.check(current, {"arm_friction.coulomb": 0.02}, live=True)
    assert merged["arm_friction.coulomb"] == 0.02 and current == snapshot


def test_duplicate_names_are_refused():
    with pytest.raises(ValueError, match="duplicate"):
        ParamTable("n", [ParamSpec("a", 1.0, ""), ParamSpec("a", 2.0, "")])


def test_defaults_files_are_generated_from_the_tables():
    out = subprocess.run([sys.executable, "-m", "furuta_cli.cli", "params",
                          "--check", str(PARAMS)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_the_parameters_page_is_generated_from_the_tables(tmp_path):
    from furuta_bringup.tables import parameters_markdown
    from furuta_cli.verbs.params import TABLES       # a run's nodes and the dashboard
    page = PARAMS.parent / "docs" / "parameters.md"
    assert page.read_text() == parameters_markdown(TABLES), \
        "docs/parameters.md is stale: furuta params --doc docs/parameters.md"
    for node, table in TABLES.items():
        assert f"## {node}" in page.read_text()
        assert all(f"| `{s.name}` |" in page.read_text() for s in table)
    out = subprocess.run([sys.executable, "-m", "furuta_cli.cli", "params", "--doc",
                          str(tmp_path / "p.md")], capture_output=True, text=True)
    assert out.returncode == 0 and (tmp_path / "p.md").read_text() == parameters_markdown(TABLES)


@pytest.mark.parametrize("name", ["furuta_sim.yaml", "seed_like_plant.yaml"])
def test_every_params_file_is_valid_for_its_node(name):
    doc = yaml.safe_load((PARAMS / name).read_text())
    assert "furuta_sim" in doc
    values = load_yaml_parameters([PARAMS / name], "furuta_sim")
    resolved = PLANT_TABLE.resolve(values)
    plant_from_values(resolved)


def test_seed_like_plant_has_the_documented_friction():
    values = PLANT_TABLE.resolve(load_yaml_parameters(
        [PARAMS / "furuta_sim.yaml", PARAMS / "seed_like_plant.yaml"], "furuta_sim"))
    arm = effects_from_values(values).arm_friction
    assert (arm.coulomb, arm.stiction, arm.viscous, arm.offset) == (0.03, 0.035, 0.002, 0.003)
    assert effects_from_values(values).sensors.noise_sigma == (
        0.209e-3, 3.847e-3, 2.282e-3, 1.585e-3)


def test_unreadable_parameter_file_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("furuta_sim: [unclosed\n")
    with pytest.raises(ParamError, match="cannot read parameter file"):
        load_yaml_parameters([bad], "furuta_sim")
