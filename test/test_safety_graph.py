"""Safety on a live graph: the simulated plant in real time with the controller.

A parameter change never stops the control loop (the LQR design runs beside
it, bounded in time), the controller's watchdog follows the state stream,
commands expire at the plant (a dead or stalled controller gives zero; a
backlog of answers to old states is dropped). Figures are printed (-s).
"""
import math
import signal
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import qos_profile_parameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from conftest import PARAMS, node_argv
from furuta_common import msgs, topics
from furuta_common.qos import STATUS_QOS

pytestmark = pytest.mark.graph
PLANT_FILES = [PARAMS / "furuta_sim.yaml", PARAMS / "seed_like_plant.yaml"]
CONTROLLER = "furuta_controller"
SIM_COMMAND = topics.SIM_STATUS_LAYOUT.index("command")
SIM_STALE = topics.SIM_STATUS_LAYOUT.index("stale_commands")
MODE = topics.CONTROLLER_STATUS_LAYOUT.index("mode")


class Stream(list):
    """A topic's messages with their arrival times (time.monotonic())."""

    def __init__(self, client, msg_type, topic, qos=STATUS_QOS):
        super().__init__()
        self.times = []
        client.node.create_subscription(msg_type, topic, self._on, qos)

    def _on(self, msg):
        self.times.append(time.monotonic())
        self.append(msg)

    def between(self, t0, t1=math.inf):
        return [m for m, t in zip(self, self.times) if t0 <= t < t1]


def stamp(msg):
    return msgs.stamp_seconds(msg.header.stamp)


class Loop:
    """The plant in real time, started near upright, and (optionally) the controller."""

    def __init__(self, graph, controller=True, plant_args=()):
        self.group, self.client = graph
        self.states = Stream(self.client, JointState, topics.JOINT_STATES)
        self.true = Stream(self.client, JointState, topics.SIM_TRUE_STATE)
        self.commands = Stream(self.client, Float64MultiArray, topics.COMMAND)
        self.sim = Stream(self.client, Float64MultiArray, topics.SIM_STATUS)
        self.status = Stream(self.client, Float64MultiArray, topics.CONTROLLER_STATUS)
        self.plant = self.group.start("plant", node_argv(
            "furuta_sim.plant_node", PLANT_FILES,
            ["initial_state:=[0.05, 0.0, 0.0, 0.0]", *plant_args]))
        self.controller = None
        if controller:
            self.controller = self.group.start("controller", node_argv(
                "furuta_control.controller_node", [PARAMS / "furuta_controller.yaml"]))
            self.client.wait_for_nodes([CONTROLLER], 30.0)
            self.client.wait_for(lambda: sum(1 for s in self.status if s.data[MODE] == 1) > 100,
                                 30.0, "100 balancing samples")

    def answered(self, t0, t1):
        """(states stamped in the window, how many of them a command answers)."""
        window = [stamp(s) for s in self.states.between(t0, t1)]
        answers = {round(c.data[1], 6) for c in self.commands.between(t0, t1 + 0.5)
                   if len(c.data) > 1 and math.isfinite(c.data[1])}
        return len(window), sum(round(s, 6) in answers for s in window)

    def baseline(self, seconds):
        """The share of states answered over the next ``seconds`` with nothing changing."""
        t0 = time.monotonic()
        self.client.spin_for(seconds + 0.5)
        states, answered = self.answered(t0, t0 + seconds)
        return answered / states

    def max_theta(self, t0, t1):
        return max(abs(msgs.read_joint_state(s)[0]) for s in self.true.between(t0, t1))

    def max_command_gap(self, t0, t1):
        times = [t for t in self.commands.times if t0 <= t < t1]
        return max(np.diff(times)) if len(times) > 1 else math.inf

    def design_lines(self):
        return self.controller_log().count("design for")

    def controller_log(self):
        return self.controller.log_path.read_text(errors="replace")


def test_an_endless_design_is_refused_in_bounded_time_while_every_sample_is_answered(graph):
    loop = Loop(graph)
    quiet = loop.baseline(1.0)
    t0 = time.monotonic()
    ok, reason = loop.client.set_parameters(CONTROLLER, {
        "lqr.R": 1e9, "lqr.tolerance": 1e-15, "sample_period_s": 0.0005,
        "lqr.max_iterations": 10_000_000}, timeout_s=60.0)
    t1 = time.monotonic()
    loop.client.spin_for(0.3)
    states, answered = loop.answered(t0, t1)
    print(f"\nrefused after {t1 - t0:.3f} s: {reason}; {answered} of {states} states "
          f"answered meanwhile ({quiet:.1%} in a quiet second before), largest gap "
          f"between commands "
          f"{loop.max_command_gap(t0, t1) * 1e3:.1f} ms, max |theta| "
          f"{loop.max_theta(t0, t1):.4f} rad")
    assert not ok and "did not finish within 1 s" in reason
    assert states >= 50 and answered >= min(0.95, quiet - 0.05) * states
    assert loop.max_theta(t0, t1 + 0.3) < 0.1
    kept = loop.client.get_parameters(CONTROLLER, ["lqr.R", "sample_period_s",
                                                   "lqr.max_iterations"])
    assert kept == {"lqr.R": 1.0, "sample_period_s": 0.01, "lqr.max_iterations": 100000}


def test_a_burst_of_valid_changes_keeps_the_loop_and_lands_in_order(graph):
    loop = Loop(graph)
    quiet = loop.baseline(2.0)
    # A history deep enough for 100 requests in flight (the default, 10, would
    # drop requests at the client before the node saw them).
    client = AsyncParameterClient(loop.client.node, CONTROLLER,
                                  qos_profile=qos_profile_parameters)
    assert client.wait_for_services(10.0)
    values = [1.0 + 0.01 * k for k in range(1, 101)]
    t0 = time.monotonic()
    futures = []
    for v in values:        # 100 changes in 1 s
        futures.append(client.set_parameters([Parameter("lqr.R", value=v)]))
        loop.client.spin_for(0.01)
    loop.client.wait_for(lambda: all(f.done() for f in futures), 120.0, "100 answers")
    t1 = time.monotonic()
    loop.client.spin_for(0.3)
    results = [f.result().results[0] for f in futures]
    states, answered = loop.answered(t0, t1)
    print(f"\n100 lqr.R changes answered in {t1 - t0:.3f} s; {answered} of {states} states "
          f"answered meanwhile ({quiet:.1%} in 2 quiet seconds before), largest gap "
          f"between commands "
          f"{loop.max_command_gap(t0, t1) * 1e3:.1f} ms, max |theta| "
          f"{loop.max_theta(t0, t1):.4f} rad")
    assert all(r.successful for r in results)
    assert loop.client.get_parameters(CONTROLLER, ["lqr.R"])["lqr.R"] == pytest.approx(2.0)
    assert states >= 10 and answered >= min(0.95, quiet - 0.05) * states
    assert loop.max_theta(t0, t1 + 0.3) < 0.1
    assert loop.design_lines() == 100


def test_only_what_changes_the_gains_runs_a_design(graph):
    loop = Loop(graph)
    for change in ({"reference.phi": 0.2}, {"catch.theta": 0.25},
                   {"compensation.enabled": True}, {"safety.max_phi_dot": 30.0}):
        ok, reason = loop.client.set_parameters(CONTROLLER, change)
        assert ok, reason
    assert loop.design_lines() == 0
    ok, reason = loop.client.set_parameters(CONTROLLER, {"lqr.R": 1.5})
    assert ok, reason
    assert loop.design_lines() == 1
    asymmetric = [1.0, 0.5, 0, 0, 0, 0.1, 0, 0, 0, 0, 15.0, 0, 0, 0, 0, 0.1]
    ok, reason = loop.client.set_parameters(CONTROLLER, {"lqr.Q": asymmetric})
    assert not ok and "Q must be symmetric" in reason     # the design's own check
    assert loop.client.get_parameters(CONTROLLER, ["lqr.R"])["lqr.R"] == 1.5


def test_the_watchdog_follows_the_state_stream_not_the_parameter(graph):
    loop = Loop(graph)
    ok, reason = loop.client.set_parameters(CONTROLLER, {"sample_period_s": 0.0005})
    assert ok, reason
    t0 = time.monotonic()
    loop.client.spin_for(2.0)
    zeros = [c for c in loop.commands.between(t0) if not math.isfinite(c.data[1])]
    faults = [s for s in loop.status.between(t0) if s.data[MODE] == 2]
    print(f"\nh = 0.5 ms set, states every 10 ms: {len(zeros)} watchdog zeros and "
          f"{len(faults)} fault samples in 2 s")
    assert not zeros and not faults


def _sim_commands(loop, t0, t1):
    return [s.data[SIM_COMMAND] for s in loop.sim.between(t0, t1)]


@pytest.mark.quick      # the quick loop's safety run on the graph
def test_the_plant_drops_answers_to_old_states_and_zeroes_a_silent_controller(graph):
    loop = Loop(graph, controller=False)
    pub = loop.client.publisher(Float64MultiArray, topics.COMMAND)
    answering = [True]

    def answer(msg):
        if answering[0]:
            pub.publish(msgs.command(0.2, stamp(msg)))
    loop.client.node.create_subscription(JointState, topics.JOINT_STATES, answer, 10)
    loop.client.wait_for(lambda: len(loop.sim) > 50, 20.0, "the plant running")
    loop.client.spin_for(0.5)
    assert 0.2 in _sim_commands(loop, time.monotonic() - 0.3, time.monotonic())
    answering[0] = False
    t_silent = time.monotonic()
    loop.client.spin_for(0.3)
    # A stalled controller's backlog: answers to the 10 states of the pause, at u = 1.
    backlog = [s for s in loop.states.between(t_silent)][:10]
    # Counted from here: the probe's own late answers before the pause (on a loaded
    # machine it falls behind too) are dropped as well, and are not this test's.
    stale_before = loop.sim[-1].data[SIM_STALE]
    t_burst = time.monotonic()
    for s in backlog:   # spaced out: each reaches the plant (it keeps the newest only)
        pub.publish(msgs.command(1.0, stamp(s)))
        loop.client.spin_for(0.02)
    loop.client.spin_for(0.3)
    applied = _sim_commands(loop, t_silent + 0.05, math.inf)
    zero_after = next(t for s, t in zip(loop.sim, loop.sim.times)
                      if t > t_silent and s.data[SIM_COMMAND] == 0.0) - t_silent
    stale = loop.sim[-1].data[SIM_STALE] - stale_before
    ages = [t_burst - t for s, t in zip(loop.states, loop.states.times) if s in backlog]
    print(f"\nsilent controller: plant at u = 0 after {zero_after * 1e3:.1f} ms; backlog of "
          f"{len(backlog)} answers to states {min(ages) * 1e3:.0f}-{max(ages) * 1e3:.0f} ms "
          f"old: {stale:.0f} dropped, largest applied u afterwards {max(applied):.3f}")
    assert len(backlog) == 10 and stale == 10
    assert applied and max(applied) == 0.0


def test_a_stopped_or_killed_controller_leaves_the_plant_at_zero(graph):
    loop = Loop(graph)
    t_stop = time.monotonic()
    loop.controller.popen.send_signal(signal.SIGSTOP)
    try:
        loop.client.spin_for(1.0)
    finally:
        loop.controller.popen.send_signal(signal.SIGCONT)
    t_cont = time.monotonic()
    loop.client.spin_for(1.0)
    during = _sim_commands(loop, t_stop + 0.05, t_cont)
    zero_after = next(t for s, t in zip(loop.sim, loop.sim.times)
                      if t > t_stop and s.data[SIM_COMMAND] == 0.0) - t_stop
    stale = loop.sim[-1].data[SIM_STALE]
    print(f"\ncontroller stopped 1 s: plant at u = 0 after {zero_after * 1e3:.1f} ms; "
          f"{len(during)} samples at u = 0 meanwhile; {stale:.0f} answers to old states "
          f"dropped after the resume")
    assert during and all(u == 0.0 for u in during)
    t_kill = time.monotonic()
    loop.controller.popen.kill()
    loop.client.spin_for(1.0)
    after_kill = _sim_commands(loop, t_kill + 0.05, math.inf)
    zero_kill = next(t for s, t in zip(loop.sim, loop.sim.times)
                     if t > t_kill and s.data[SIM_COMMAND] == 0.0) - t_kill
    print(f"controller killed: plant at u = 0 after {zero_kill * 1e3:.1f} ms")
    assert after_kill and all(u == 0.0 for u in after_kill)
