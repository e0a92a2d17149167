"""What ``furuta run`` decides itself cannot be overridden silently (no ROS graph)."""
import subprocess
import sys

import pytest

from furuta_bringup.errors import RunError
from furuta_bringup.runner import RunOptions, node_values
from furuta_bringup.scenario import load_scenario


def options(tmp_path, **kwargs):
    return RunOptions(scenario=load_scenario("step"), run_dir=tmp_path / "run", **kwargs)


@pytest.mark.parametrize("setting, option", [
    ("furuta_sim.clock_mode=realtime", "--lockstep or --realtime"),
    ("furuta_sim.seed=3", "--seed"),
    ("furuta_sim.start_held=false", "held until the scenario's start"),
])
def test_a_set_of_what_the_run_decides_is_refused(tmp_path, setting, option):
    with pytest.raises(RunError, match=option) as info:
        node_values(options(tmp_path, sets=[setting]))
    assert "\n" not in str(info.value) and setting in str(info.value)


def test_a_set_that_agrees_with_the_run_is_taken(tmp_path):
    values = node_values(options(tmp_path, sets=["furuta_sim.seed=4"], seed=4))
    assert values["furuta_sim"]["seed"] == 4


def test_a_params_file_that_disagrees_is_overridden_with_a_warning(tmp_path, capsys):
    path = tmp_path / "mine.yaml"
    path.write_text("furuta_sim:\n  ros__parameters:\n    clock_mode: realtime\n"
                    "    arm_friction:\n      coulomb: 0.04\n")
    values = node_values(options(tmp_path, param_files=[str(path)]))
    assert values["furuta_sim"]["clock_mode"] == "lockstep"
    assert values["furuta_sim"]["arm_friction.coulomb"] == 0.04
    err = capsys.readouterr().err
    assert "warning" in err and "furuta_sim.clock_mode=realtime" in err and "lockstep" in err


def test_the_command_line_refuses_in_one_line_before_starting_anything(tmp_path):
    bag = tmp_path / "bag"
    out = subprocess.run([sys.executable, "-m", "furuta_cli.cli", "run", "--scenario",
                          "step", "--set", "furuta_sim.clock_mode=realtime", "--bag", str(bag)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1 and out.stdout == ""
    assert out.stderr.strip().count("\n") == 0 and "use --lockstep or --realtime" in out.stderr
    assert not bag.exists() and not (tmp_path / "bag.run").exists()
