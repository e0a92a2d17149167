"""The simulated plant node on the graph, started as its own process."""
import math
import signal

import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from conftest import PARAMS, node_argv
from furuta_common import msgs, topics
from furuta_common.qos import CLOCK_QOS, LATCHED_QOS

pytestmark = pytest.mark.graph
PLANT = "furuta_sim.plant_node"
DEFAULTS = PARAMS / "furuta_sim.yaml"
SEED_LIKE = PARAMS / "seed_like_plant.yaml"


def start_plant(group, *extra, files=(DEFAULTS, SEED_LIKE)):
    return group.start("plant", node_argv(PLANT, list(files), list(extra)))


class Responder:
    """Answers every state with a command, like a controller (u = policy(t, x))."""

    def __init__(self, client, policy=lambda t, x: 0.0, answer=True):
        self.client = client
        self.policy = policy
        self.answer = answer
        self.states: list[JointState] = []
        self.pub = client.publisher(Float64MultiArray, topics.COMMAND)
        client.node.create_subscription(JointState, topics.JOINT_STATES, self._on_state, 10)

    def _on_state(self, msg):
        self.states.append(msg)
        if self.answer:
            t = msgs.stamp_seconds(msg.header.stamp)
            self.pub.publish(msgs.command(self.policy(t, msgs.read_joint_state(msg)), t))


def stamps(states):
    return np.array([s.header.stamp.sec * 10 ** 9 + s.header.stamp.nanosec for s in states])


def test_realtime_publishes_contract_states_at_h(graph):
    group, client = graph
    start_plant(group)
    states = client.collect(JointState, topics.JOINT_STATES)
    client.wait_for(lambda: len(states) >= 5, 20.0, "first states")
    first = len(states)
    client.spin_for(1.0)
    msg = states[-1]
    assert list(msg.name) == ["arm", "pendulum"]
    assert len(msg.position) == 2 and len(msg.velocity) == 2
    phi, theta = msg.position
    assert -math.pi < theta <= math.pi and abs(abs(theta) - math.pi) < 0.01  # hanging
    assert abs(phi) < 0.01 and max(abs(v) for v in msg.velocity) < 0.05     # at rest
    intervals = np.diff(stamps(states[first:])) * 1e-9
    assert np.median(intervals) == pytest.approx(0.01, rel=0.2)
    assert len(states) - first > 50   # about 100 in 1 s


def test_lockstep_waits_for_commands_and_publishes_clock(graph):
    group, client = graph
    start_plant(group, "clock_mode:=lockstep")
    clocks = client.collect(Clock, "/clock", CLOCK_QOS)
    responder = Responder(client, answer=False)
    client.wait_for(lambda: len(responder.states) >= 1, 20.0, "sample 0")
    client.spin_for(0.5)
    assert set(stamps(responder.states)) == {0}, "advanced without a command"
    responder.answer = True
    responder._on_state(responder.states[-1])   # answer sample 0
    client.wait_for(lambda: len(set(stamps(responder.states))) >= 200, 30.0, "200 samples")
    unique = np.unique(stamps(responder.states))
    np.testing.assert_array_equal(unique[:200], np.arange(200) * 10_000_000)
    assert clocks and max(c.clock.sec * 10 ** 9 + c.clock.nanosec for c in clocks) >= unique[199]


def test_lockstep_times_out_and_holds_last_command(graph):
    group, client = graph
    start_plant(group, "clock_mode:=lockstep", "lockstep_timeout_s:=0.05")
    status = client.collect(Float64MultiArray, topics.SIM_STATUS)
    responder = Responder(client, policy=lambda t, x: 0.2)
    client.wait_for(lambda: len(responder.states) >= 20, 20.0, "20 samples")
    responder.answer = False
    n = len(responder.states)
    client.wait_for(lambda: len(responder.states) >= n + 5, 10.0, "timeout advances")
    layout = topics.SIM_STATUS_LAYOUT
    # The status is its own topic: it may arrive after the state of its sample.
    client.wait_for(lambda: status[-1].data[layout.index("lockstep_timeouts")] >= 4, 10.0,
                    "the timeouts counted in the status")
    last = status[-1].data
    assert last[layout.index("command")] == pytest.approx(0.2)   # held


def _lockstep_run(group, client, n=150):
    start_plant(group, "clock_mode:=lockstep", "seed:=7")
    responder = Responder(client, policy=lambda t, x: 0.3 * math.sin(5 * t))
    client.wait_for(lambda: len(responder.states) >= n, 30.0, f"{n} samples")
    return [(tuple(s.position), tuple(s.velocity)) for s in responder.states[:n]]


def test_lockstep_is_repeatable_for_a_seed(ros_domain, tmp_path):
    from furuta_common.graph import GraphClient
    from furuta_common.processes import ProcessGroup, ros_environment
    runs = []
    for i in range(2):
        domain = ros_domain + i * 3 if ros_domain + 3 < 230 else ros_domain - i * 3
        with ProcessGroup(env=ros_environment(domain), log_dir=tmp_path / f"r{i}") as group, \
                GraphClient("probe", domain_id=domain) as client:
            runs.append(_lockstep_run(group, client))
    assert runs[0] == runs[1]
    assert len({r[0] for r in runs[0]}) > 100   # the plant moved and noise was drawn


def test_parameter_file_loads(graph):
    group, client = graph
    start_plant(group)
    client.wait_for_nodes(["furuta_sim"])
    values = client.get_parameters("furuta_sim", ["arm_friction.coulomb", "model.l",
                                                  "noise.theta"])
    assert values == {"arm_friction.coulomb": 0.03, "model.l": 0.413, "noise.theta": 0.000209}


def test_bad_parameters_are_refused_and_old_values_kept(graph):
    group, client = graph
    start_plant(group)
    client.wait_for_nodes(["furuta_sim"])
    ok, reason = client.set_parameters("furuta_sim", {"arm_friction.coulomb": -1.0})
    assert not ok and "out of range" in reason
    ok, reason = client.set_parameters("furuta_sim", {"model.l": 0.5})
    assert not ok and "read-only" in reason
    ok, reason = client.set_parameters("furuta_sim", {"sample_period_s": 0.05, "substeps": 1})
    assert not ok and "substeps" in reason
    ok, reason = client.set_parameters("furuta_sim", {"actuator.delay_samples": 1.5})
    assert not ok
    values = client.get_parameters("furuta_sim", ["arm_friction.coulomb", "model.l",
                                                  "sample_period_s", "substeps"])
    assert values == {"arm_friction.coulomb": 0.03, "model.l": 0.413,
                      "sample_period_s": 0.01, "substeps": 10}
    ok, reason = client.set_parameters("furuta_sim", {"arm_friction.coulomb": 0.05})
    assert ok, reason
    assert client.get_parameters("furuta_sim", ["arm_friction.coulomb"]) == {
        "arm_friction.coulomb": 0.05}


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_command_never_reaches_the_plant(graph, bad):
    group, client = graph
    start_plant(group, "clock_mode:=lockstep")
    status = client.collect(Float64MultiArray, topics.SIM_STATUS)
    truth = client.collect(JointState, topics.SIM_TRUE_STATE)
    responder = Responder(client, policy=lambda t, x: bad if t >= 0.1 else 0.5)
    client.wait_for(lambda: len(responder.states) >= 30, 20.0, "30 samples")
    layout = topics.SIM_STATUS_LAYOUT
    last = status[-1].data
    assert last[layout.index("refused_commands")] >= 15
    assert last[layout.index("applied_input")] == 0.0
    assert all(math.isfinite(v) for m in truth for v in (*m.position, *m.velocity))


def test_reset_service_restores_the_initial_state(graph):
    group, client = graph
    start_plant(group, "clock_mode:=lockstep", "lockstep_timeout_s:=30.0")
    truth = client.collect(JointState, topics.SIM_TRUE_STATE)
    responder = Responder(client, policy=lambda t, x: 0.5)
    client.wait_for(lambda: len(truth) >= 50, 20.0, "50 samples")
    responder.answer = False                            # the plant now waits
    client.spin_for(0.2)
    assert abs(truth[-1].position[0]) > 0.05          # the arm moved
    response = client.call(Trigger, "/furuta_sim/reset")
    assert response.success
    n = len(truth)
    responder.policy = lambda t, x: 0.0
    responder.answer = True
    responder._on_state(responder.states[-1])
    client.wait_for(lambda: len(truth) >= n + 3, 10.0, "samples after reset")
    for after in truth[n:n + 3]:     # hanging at rest (sin(pi) is 1e-16 in floating point)
        np.testing.assert_allclose([*after.position, *after.velocity], [0, math.pi, 0, 0],
                                   atol=1e-12)


def test_hold_until_pauses_and_releases_lockstep(graph):
    group, client = graph
    hold = client.publisher(Float64, topics.SIM_HOLD_UNTIL, LATCHED_QOS)
    start_plant(group, "clock_mode:=lockstep", "start_held:=true")
    responder = Responder(client)
    client.spin_for(1.0)
    assert responder.states == []                       # held before sample 0
    hold.publish(Float64(data=0.5))
    client.wait_for(lambda: len(responder.states) >= 50, 20.0, "samples to the hold")
    client.spin_for(0.5)
    assert max(stamps(responder.states)) == 490_000_000  # stops before t = 0.5 s
    hold.publish(Float64(data=math.inf))
    client.wait_for(lambda: max(stamps(responder.states)) > 600_000_000, 20.0, "release")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_node_stops_cleanly_on_signals(graph, sig):
    group, client = graph
    proc = start_plant(group)
    client.wait_for_nodes(["furuta_sim"])
    proc.popen.send_signal(sig)
    assert proc.popen.wait(timeout=10) == 0


def test_out_of_range_parameter_file_is_refused_at_start(graph, tmp_path):
    group, client = graph
    bad = tmp_path / "bad.yaml"
    bad.write_text("furuta_sim:\n  ros__parameters:\n    arm_friction:\n      coulomb: 7.0\n")
    proc = start_plant(group, files=(DEFAULTS, bad))
    assert proc.popen.wait(timeout=20) == 2
    log = proc.log_tail()
    assert "arm_friction.coulomb" in log and "Traceback" not in log
