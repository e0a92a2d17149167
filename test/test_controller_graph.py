"""The controller on the graph: separate processes, lockstep, the seed-like plant."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from conftest import PARAMS, node_argv
from furuta_common import msgs, topics

pytestmark = pytest.mark.graph
LAYOUT = topics.CONTROLLER_STATUS_LAYOUT
L_COLUMNS = [LAYOUT.index(n) for n in ("L_theta", "L_theta_dot", "L_phi", "L_phi_dot")]


@pytest.fixture
def isolated_env(ros_domain, monkeypatch):
    """The run's processes and the in-process client on the test's own domain."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def _run(tmp_path, scenario_doc, seed=0):
    """Run the graph with a recorder; the signals come from the bag (every sample)."""
    from furuta_analysis.analyze import signals_from_bag
    from furuta_bag.bagfile import read_bag
    from furuta_bringup.runner import RunOptions, run_graph
    from furuta_bringup.scenario import parse_scenario
    scenario = parse_scenario(scenario_doc)
    facts, values = run_graph(RunOptions(scenario=scenario, run_dir=tmp_path / "run",
                                            seed=seed, bag_path=tmp_path / "bag"))
    signals, bag_facts = signals_from_bag(read_bag(tmp_path / "bag"))
    return signals, {**facts, **bag_facts}, values


def test_caught_within_5_s_and_held_for_30_s(isolated_env, tmp_path):
    signals, facts, _ = _run(tmp_path, {"name": "hold", "duration_s": 36.0,
                                     "params": ["seed_like_plant.yaml"]})
    assert facts["samples"] >= 3590          # every sample answered and seen
    caught = np.flatnonzero(signals.mode == 1)
    assert caught.size, "never caught"
    t_catch = signals.t[caught[0]]
    assert t_catch < 5.0
    after = (signals.t >= t_catch + 0.5) & (signals.t <= t_catch + 30.5)
    assert signals.t[after][-1] - signals.t[after][0] > 29.9
    assert np.all(signals.mode[signals.t >= t_catch] == 1), "fell back to swing-up"
    assert np.max(np.abs(signals.theta[after])) < 0.05


def test_live_q_and_r_change_retunes_and_stays_up(isolated_env, tmp_path):
    new_q = [2.0, 0, 0, 0, 0, 0.2, 0, 0, 0, 0, 5.0, 0, 0, 0, 0, 0.2]
    signals, _, _ = _run(tmp_path, {
        "name": "retune", "duration_s": 20.0, "params": ["seed_like_plant.yaml"],
        "events": [{"at_s": 10.0, "set": {"furuta_controller": {"lqr.Q": new_q,
                                                                 "lqr.R": 2.0}}}]})
    gains = signals.status[:, L_COLUMNS]
    before, after = gains[signals.t < 10.0], gains[signals.t >= 10.0]
    assert np.all(before == before[0]) and np.all(after == after[0])
    assert not np.allclose(before[0], after[0])
    from furuta_control.control_params import CONTROL_TABLE, design
    expected, _, _ = design(CONTROL_TABLE.resolve({"lqr.Q": new_q, "lqr.R": 2.0}))
    np.testing.assert_allclose(after[0], expected.L[0], rtol=1e-9)
    up = signals.t >= 5.0
    assert np.all(signals.mode[up] == 1) and np.max(np.abs(signals.theta[up])) < 0.05


def _status_l(client, status):
    n = len(status)
    client.wait_for(lambda: len(status) > n, 10.0, "a status")
    return [status[-1].data[i] for i in L_COLUMNS]


def test_invalid_q_is_refused_and_the_old_gains_stay(graph):
    group, client = graph
    group.start("controller", node_argv("furuta_control.controller_node",
                                        [PARAMS / "furuta_controller.yaml"]))
    status = client.collect(Float64MultiArray, topics.CONTROLLER_STATUS)
    client.wait_for_nodes(["furuta_controller"])
    before = _status_l(client, status)         # watchdog output carries the gains too
    bad_q = [1.0, 0.5, 0, 0, 0, 0.1, 0, 0, 0, 0, 15.0, 0, 0, 0, 0, 0.1]   # not symmetric
    ok, reason = client.set_parameters("furuta_controller", {"lqr.Q": bad_q})
    assert not ok and "Q must be symmetric" in reason
    ok, reason = client.set_parameters("furuta_controller", {"lqr.Q": [-1.0] + [0.0] * 15})
    assert not ok and "positive semi-definite" in reason
    ok, reason = client.set_parameters("furuta_controller", {"lqr.R": 0.0})
    assert not ok
    assert _status_l(client, status) == before
    assert client.get_parameters("furuta_controller", ["lqr.R"]) == {"lqr.R": 1.0}


def test_nan_state_and_silent_sensor_give_zero_command(graph):
    group, client = graph
    group.start("controller", node_argv("furuta_control.controller_node",
                                        [PARAMS / "furuta_controller.yaml"]))
    commands = client.collect(Float64MultiArray, topics.COMMAND)
    status = client.collect(Float64MultiArray, topics.CONTROLLER_STATUS)
    states = client.publisher(JointState, topics.JOINT_STATES)
    client.wait_for(lambda: client.node.count_subscribers(topics.JOINT_STATES) >= 1, 20.0,
                    "controller subscription")
    # A state that would give a large command, then the same with a NaN.
    for k in range(5):
        states.publish(msgs.joint_state(k * 10_000_000, (0.2, 0.5, 0.1, 0.0)))
        client.spin_for(0.005)
    client.wait_for(lambda: any(len(c.data) == 2 and c.data[1] == 0.04 for c in commands),
                    10.0, "answers")
    answered = [c for c in commands if not math.isnan(c.data[1])]
    assert abs(answered[-1].data[0]) > 0.1
    states.publish(msgs.joint_state(50_000_000, (math.nan, 0.5, 0.1, 0.0)))
    client.wait_for(lambda: any(len(c.data) == 2 and c.data[1] == 0.05 for c in commands),
                    10.0, "answer to the NaN state")
    nan_answer = [c for c in commands if len(c.data) == 2 and c.data[1] == 0.05][0]
    assert nan_answer.data[0] == 0.0
    # Silence: the watchdog keeps commanding zero, in fault mode.
    n = len(commands)
    client.spin_for(1.0)
    silent = commands[n:]
    # zero, and stamped NaN: it answers no sample, so a lockstep plant does not step on it
    assert len(silent) >= 10 and all(c.data[0] == 0.0 and math.isnan(c.data[1]) for c in silent)
    assert status[-1].data[LAYOUT.index("mode")] == 2


def furuta(*args, env=None):
    return subprocess.run([sys.executable, "-m", "furuta_cli.cli", *args],
                          capture_output=True, text=True, timeout=300, env=env)


@pytest.mark.quick      # the quick loop's one lockstep `furuta run` with its bag and report
def test_furuta_run_step_scenario_reports_contract_keys(isolated_env, tmp_path):
    import os
    out = furuta("run", "--scenario", "step", "--json", "--bag", str(tmp_path / "r"),
                 env=dict(os.environ))
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout)
    assert "bag" in result and result["catch_time_s"] < 5.0
    names = [p["name"] for p in result["phases"]]
    assert names == ["before_step", "step"]
    for phase in result["phases"]:
        for key in ("name", "t_start_s", "t_end_s", "phi_rms", "phi_p2p", "phi_mean_error",
                    "theta_rms"):
            assert key in phase
    step = result["step"]
    assert 0.1 < step["rise_time_s"] < 3.0 and step["settling_time_s"] is not None
    assert step["overshoot_pct"] < 50.0


def test_furuta_run_refuses_bad_input_in_one_line(isolated_env, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"name": "bad", "duration_s": -1}))
    for args in (("--scenario", "nonexistent"), ("--scenario", str(bad)),
                 ("--scenario", "step", "--set", "furuta_controller.lqr.R=-3")):
        out = furuta("run", *args)
        assert out.returncode == 1
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and "error" in lines[0], out.stderr


def test_reference_topic_moves_the_tracked_reference(graph):
    from std_msgs.msg import Float64
    from furuta_common.qos import LATCHED_QOS
    group, client = graph
    group.start("controller", node_argv("furuta_control.controller_node",
                                        [PARAMS / "furuta_controller.yaml"]))
    status = client.collect(Float64MultiArray, topics.CONTROLLER_STATUS)
    states = client.publisher(JointState, topics.JOINT_STATES)
    reference = client.publisher(Float64, topics.REFERENCE, LATCHED_QOS)
    client.wait_for(lambda: client.node.count_subscribers(topics.JOINT_STATES) >= 1, 20.0,
                    "controller subscription")
    reference.publish(Float64(data=0.5))
    client.spin_for(0.3)
    for k in range(300):                      # upright at rest: caught, then tracking
        states.publish(msgs.joint_state(k * 10_000_000, (0.0, 0.0, 0.0, 0.0)))
        client.spin_for(0.002)
    client.spin_for(0.3)
    answered = [s.data for s in status if not math.isnan(s.data[LAYOUT.index("sample_stamp_s")])]
    assert answered[-1][LAYOUT.index("mode")] == 1
    assert answered[-1][LAYOUT.index("reference")] == pytest.approx(0.5, abs=1e-9)
    ramp = [a[LAYOUT.index("reference")] for a in answered]
    assert np.all(np.diff(ramp) <= 2.0 * 0.01 + 1e-12)   # the speed limit, 2 rad/s
