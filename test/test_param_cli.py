"""``furuta param`` and ``furuta topic`` against running nodes, through the standard services.

Each test starts the nodes it needs on a domain of its own and runs the
command as a user would, in a separate process (``python -m furuta_cli.cli``),
then reads the result back through the node's own service.
"""
import json
import subprocess
import sys

import pytest

from conftest import PARAMS, node_argv
from furuta_common.params import load_yaml_parameters
from furuta_common.processes import ros_environment

pytestmark = pytest.mark.graph
CONTROLLER = "furuta_controller"


def furuta(domain: int, *argv: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "furuta_cli.cli", *argv], capture_output=True,
                          text=True, timeout=timeout, env=ros_environment(domain))


@pytest.fixture
def controller(graph, ros_domain):
    group, client = graph
    group.start(CONTROLLER, node_argv("furuta_control.controller_node",
                                      [PARAMS / "furuta_controller.yaml"]))
    client.wait_for_nodes([CONTROLLER], timeout_s=30.0)
    return client, ros_domain


@pytest.mark.quick      # the quick loop's one live tuning from the command line
def test_set_then_get_reaches_the_node(controller):
    client, domain = controller
    out = furuta(domain, "param", "set", "/furuta_controller", "lqr.R", "2.5")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "Set parameter successful"
    assert client.get_parameters(CONTROLLER, ["lqr.R"])["lqr.R"] == 2.5
    out = furuta(domain, "param", "get", "furuta_controller", "lqr.R")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "Double value is: 2.5"
    out = furuta(domain, "--json", "param", "get", "furuta_controller", "lqr.R")
    assert json.loads(out.stdout) == {"node": "/furuta_controller", "name": "lqr.R",
                                      "type": "double", "value": 2.5}


def test_a_refused_value_prints_the_nodes_reason_exits_1_and_keeps_the_old(controller):
    client, domain = controller
    before = client.get_parameters(CONTROLLER, ["lqr.R"])["lqr.R"]
    out = furuta(domain, "param", "set", "/furuta_controller", "lqr.R", "-5")
    assert out.returncode == 1
    assert out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("furuta param set: error: setting parameter failed: ")
    assert "out of range" in lines[0]
    assert client.get_parameters(CONTROLLER, ["lqr.R"])["lqr.R"] == before
    # the wrong type: the node's own reason, too
    out = furuta(domain, "param", "set", "/furuta_controller", "lqr.R", "soft")
    assert out.returncode == 1 and "setting parameter failed" in out.stderr
    assert client.get_parameters(CONTROLLER, ["lqr.R"])["lqr.R"] == before


def test_an_integer_for_a_double_is_that_double(controller):
    client, domain = controller
    out = furuta(domain, "param", "set", "/furuta_controller", "lqr.R", "3")
    assert out.returncode == 0, out.stderr
    value = client.get_parameters(CONTROLLER, ["lqr.R"])["lqr.R"]
    assert value == 3.0 and isinstance(value, float)


def test_dump_then_load_restores_every_value_and_starts_a_node(controller, graph, tmp_path):
    client, domain = controller
    group, _ = graph
    out = furuta(domain, "param", "dump", "/furuta_controller")
    assert out.returncode == 0, out.stderr
    dump = tmp_path / "dump.yaml"
    dump.write_text(out.stdout)
    dumped = load_yaml_parameters([dump], CONTROLLER)
    assert dumped["lqr.R"] == client.get_parameters(CONTROLLER, ["lqr.R"])["lqr.R"]
    assert len(dumped["lqr.Q"]) == 16
    changed = {"lqr.R": 7.0, "integral.enabled": not dumped["integral.enabled"]}
    assert client.set_parameters(CONTROLLER, changed) == (True, "")
    out = furuta(domain, "param", "load", "/furuta_controller", str(dump))
    assert out.returncode == 0, out.stderr
    assert "Set parameter lqr.R successful" in out.stdout.splitlines()
    now = client.get_parameters(CONTROLLER, list(dumped))
    assert now == dumped
    # the same file starts a node (--params-file): its values are the dump's
    group.start("second", node_argv("furuta_control.controller_node", [dump])
                + ["-r", "__node:=furuta_controller_2"])
    client.wait_for_nodes(["furuta_controller_2"], timeout_s=30.0)
    second = client.get_parameters("furuta_controller_2", list(dumped))
    assert {k: v for k, v in second.items() if k != "use_sim_time"} == \
        {k: v for k, v in dumped.items() if k != "use_sim_time"}


def test_load_reports_each_refusal_and_exits_1(controller, tmp_path):
    client, domain = controller
    bad = tmp_path / "bad.yaml"
    bad.write_text("/furuta_controller:\n  ros__parameters:\n    lqr:\n      R: -1.0\n"
                   "    catch:\n      theta: 0.25\n")
    out = furuta(domain, "param", "load", "furuta_controller", str(bad))
    assert out.returncode == 1
    assert "Set parameter catch.theta successful" in out.stdout
    assert "1 of 2 refused: lqr.R:" in out.stderr
    assert client.get_parameters(CONTROLLER, ["catch.theta"])["catch.theta"] == 0.25
    empty = tmp_path / "other.yaml"
    empty.write_text("/someone_else:\n  ros__parameters:\n    x: 1\n")
    out = furuta(domain, "param", "load", "furuta_controller", str(empty), "--no-use-wildcard")
    assert out.returncode == 1 and "holds no parameters for /furuta_controller" in out.stderr


def test_describe_list_and_missing_names(controller):
    client, domain = controller
    out = furuta(domain, "param", "describe", "/furuta_controller", "lqr.R")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[:2] == ["Parameter name: lqr.R", "  Type: double"]
    assert "  Constraints:" in lines and "    Min value: 1e-09" in lines
    out = furuta(domain, "--json", "param", "describe", "/furuta_controller", "discretisation")
    (row,) = json.loads(out.stdout)["parameters"]
    assert row["type"] == "string" and "zoh" in row["additional_constraints"]
    out = furuta(domain, "param", "list", "/furuta_controller", "--filter", "lqr\\.",
                 "--param-type")
    assert out.returncode == 0, out.stderr
    assert "  lqr.R (type: double)" in out.stdout.splitlines()
    assert all(line.startswith("  lqr.") for line in out.stdout.splitlines())
    # discovery of a fresh process under CI's load took over 3 s there: the documented knob
    out = furuta(domain, "param", "list", "--spin-time", "5")
    assert "/furuta_controller:" in out.stdout.splitlines()
    assert "_furuta_param" not in out.stdout          # its own hidden node is not listed
    out = furuta(domain, "param", "get", "/furuta_controller", "no.such")
    assert out.returncode == 1 and "has no parameter no.such" in out.stderr
    out = furuta(domain, "param", "get", "/nobody", "x", "--timeout", "3")
    assert out.returncode == 1 and "node /nobody not found" in out.stderr
    assert "/furuta_controller" in out.stderr          # the nodes it saw


def test_topic_list_echo_and_hz_on_a_running_plant(graph, ros_domain):
    group, client = graph
    group.start("furuta_sim", node_argv("furuta_sim.plant_node", [PARAMS / "furuta_sim.yaml"]))
    client.wait_for(lambda: client.node.count_publishers("/furuta/joint_states") > 0, 30.0,
                    "the plant's state publisher")
    out = furuta(ros_domain, "topic", "list", "-t", "--spin-time", "5")
    assert out.returncode == 0, out.stderr
    assert "/furuta/joint_states [sensor_msgs/msg/JointState]" in out.stdout.splitlines()
    out = furuta(ros_domain, "--json", "topic", "echo", "/furuta/joint_states", "--once")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["type"] == "sensor_msgs/msg/JointState"
    (msg,) = result["messages"]
    assert len(msg["position"]) == 2 and set(msg["header"]["stamp"]) == {"sec", "nanosec"}
    out = furuta(ros_domain, "topic", "echo", "/furuta/joint_states", "--times", "2",
                 "--field", "position", "--csv")
    lines = out.stdout.splitlines()
    assert len(lines) == 2 and all(len(line.split(",")) == 2 for line in lines)
    out = furuta(ros_domain, "--json", "topic", "hz", "/furuta/joint_states", "--duration", "3")
    assert out.returncode == 0, out.stderr
    hz = json.loads(out.stdout)
    # 100 Hz plant: at least some of its samples seen, and the rate of that order
    assert hz["messages"] > 20 and 20.0 < hz["rate_hz"] < 500.0
    out = furuta(ros_domain, "topic", "echo", "/no/such/topic", "--once")
    assert out.returncode == 1 and "not on the graph" in out.stderr
