"""The simulated plant node: the plant on the graph, in real time or lockstep.

Topics
------
publishes ``/furuta/joint_states`` (one sample per period h, CONTRACT.md),
``/furuta/sim/true_state`` (noise-free state, same layout),
``/furuta/sim/status`` (``SIM_STATUS_LAYOUT``) and, in lockstep, ``/clock``;
subscribes ``/furuta/command`` and ``/furuta/sim/hold_until``.

Clocks
------
``realtime``
    A wall timer at h. Each tick integrates one period with the newest
    command (zero-order hold) and publishes the new sample, stamped with the
    wall time of the tick.
    With ``start_held`` it publishes nothing and stands still at its
    initial state until a positive ``/furuta/sim/hold_until`` arrives (a
    scenario's t = 0); after that real time is not held. Commands expire as
    on a rig (:class:`furuta_common.commands.CommandGate`): one answering a
    state older than ``command_max_state_age_s`` when it arrives is dropped,
    and ``command_timeout_s`` after the newest one arrived the plant gets
    u = 0; only the newest command is taken (a depth-1 subscription).
``lockstep``
    Simulated time, published on ``/clock``. After publishing sample k the
    node waits for the command answering it (``data[1]`` equal to the
    sample's stamp; a command without ``data[1]`` counts as the answer, one
    with a NaN ``data[1]`` answers no sample and is only held),
    then integrates one period and publishes sample k + 1. If no answer comes
    within ``lockstep_timeout_s`` (wall time) it advances with the last
    command held and counts a timeout. It starts when the first command
    arrives, re-publishing sample 0 every 0.1 s until then, so a run does not
    depend on start-up order and is repeatable for a given seed.

Safety
------
A non-finite command is refused and logged; the plant then holds u = 0.
"""
from __future__ import annotations

import math
import time
from typing import Optional

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from furuta_common import msgs, topics
from furuta_common.commands import CommandGate
from furuta_common.loop_timing import LoopTiming
from furuta_common.node_main import loop_priority, run_node, save_timing
from furuta_common.qos import (CLOCK_QOS, CONTROL_QOS, LATCHED_QOS, NEWEST_QOS, RECORD_QOS,
                               STATUS_QOS)
from furuta_common.ros_params import NodeParameters

from .model import wrap_angle
from .plant import Plant
from .plant_params import PLANT_TABLE, effects_from_values, plant_from_values

_STAMP_TOLERANCE_S = 1e-6
_START_REPUBLISH_S = 0.1


class SimPlantNode(Node):
    """The plant node (see module docstring)."""

    def __init__(self, node_name: str = PLANT_TABLE.node) -> None:
        super().__init__(node_name)
        self.params: NodeParameters[dict] = NodeParameters(
            self, PLANT_TABLE, prepare=self._prepare, apply=self._apply)
        values = self.params.values
        self.plant: Plant = plant_from_values(values)
        self.lockstep = values["clock_mode"] == "lockstep"
        self._h_ns = _period_ns(values["sample_period_s"])
        self._t_ns = 0
        self._command = 0.0
        self._answered = False
        self._started = False
        self._wait_since = time.monotonic()
        self._hold_until = 0.0 if values["start_held"] else math.inf
        self._held = False
        self.refused_commands = 0
        self._last_sample: Optional[JointState] = None
        self.lockstep_timeouts = 0
        self.command_timeouts = 0
        self._gate = CommandGate(values["command_max_state_age_s"], values["command_timeout_s"])
        # Real time only: the hop is this node's to see (state out to command in).
        self._timing = (LoopTiming() if values["timing_log"] and not self.lockstep else None)

        self._state_pub = self.create_publisher(JointState, topics.JOINT_STATES, RECORD_QOS)
        self._true_pub = self.create_publisher(JointState, topics.SIM_TRUE_STATE, STATUS_QOS)
        self._status_pub = self.create_publisher(Float64MultiArray, topics.SIM_STATUS, STATUS_QOS)
        # Lockstep waits for the answer to one sample and must see it behind a
        # watchdog zero; in real time only the newest command counts.
        self.create_subscription(Float64MultiArray, topics.COMMAND, self._on_command,
                                 CONTROL_QOS if self.lockstep else NEWEST_QOS)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_subscription(Float64, topics.SIM_HOLD_UNTIL, self._on_hold, LATCHED_QOS)
        if self.lockstep:
            self._clock_pub = self.create_publisher(Clock, "/clock", CLOCK_QOS)
            # Checks timeouts and start-up re-publishing; wall time on purpose.
            self._timer = self.create_timer(0.005, self._lockstep_watch)
            self._publish_sample()
        else:
            self._timer = self.create_timer(values["sample_period_s"], self._realtime_tick)
        # last: every thread of the process exists now, and takes the priority
        loop_priority(self, values["realtime_priority"], applies=not self.lockstep)
        self.get_logger().info(
            f"plant up: {values['clock_mode']}, h = {values['sample_period_s']} s, "
            f"seed {values['seed']}")

    # -------------------------------------------------------------- parameters
    @staticmethod
    def _prepare(values: dict) -> dict:
        effects_from_values(values)  # raises ValueError on an inconsistent set
        return values

    def _apply(self, values: dict, changed: set[str]) -> None:
        self._gate.max_state_age_s = values["command_max_state_age_s"]
        self._gate.timeout_s = values["command_timeout_s"]
        self.plant.configure(effects_from_values(values), h=values["sample_period_s"],
                             substeps=values["substeps"])
        if "sample_period_s" in changed:
            self._h_ns = _period_ns(values["sample_period_s"])
            if not self.lockstep:
                self._timer.cancel()
                self.destroy_timer(self._timer)
                self._timer = self.create_timer(values["sample_period_s"], self._realtime_tick)

    # -------------------------------------------------------------- callbacks
    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            u, stamp = msgs.read_command(msg)
        except ValueError as exc:
            self._refuse(str(exc))
            return
        if not math.isfinite(u):
            self._refuse(f"non-finite command {u}")
            u = 0.0
        if self.lockstep:
            if stamp is not None and not math.isfinite(stamp):
                self._command = u   # answers no sample (a watchdog's zero): held, no step
                return
            if stamp is not None and abs(stamp - self._t_ns * 1e-9) > _STAMP_TOLERANCE_S:
                return  # answers an older sample (a re-published one): ignore
            self._command = u
            if not self._held:
                self._started = True
                self._step_and_publish()
        else:
            now_s = self.get_clock().now().nanoseconds * 1e-9
            if self._timing is not None and stamp is not None and math.isfinite(stamp):
                self._timing.answered(stamp, now_s)
            if not self._gate.offer(u, stamp, now_s, time.monotonic()):
                self.get_logger().warning(
                    f"command for a state {now_s - stamp:.3f} s old dropped "
                    f"(command_max_state_age_s {self._gate.max_state_age_s})",
                    throttle_duration_sec=1.0)

    def _refuse(self, reason: str) -> None:
        self.refused_commands += 1
        self._command = 0.0
        self._gate.clear()
        self.get_logger().error(f"command refused ({reason}); holding u = 0",
                                throttle_duration_sec=1.0)

    def _on_hold(self, msg: Float64) -> None:
        self._hold_until = msg.data if math.isfinite(msg.data) else math.inf
        if not self.lockstep:
            return  # real time: only the start is held (_realtime_tick)
        if self._held and self._t_ns * 1e-9 < self._hold_until - _STAMP_TOLERANCE_S:
            self._held = False
            self._publish_sample()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.plant.reset(self.params["initial_state"])
        self._command = 0.0
        self._gate.clear()
        response.success = True
        response.message = f"plant reset to {list(self.params['initial_state'])}"
        self.get_logger().info(response.message)
        return response

    def _realtime_tick(self) -> None:
        if self._timing is not None:
            self._timing.tick_started()
        if self._hold_until <= 0.0:
            return  # held at the start: no step, no sample, until the release
        now = time.monotonic()
        if self._gate.lapsed(now):
            self.command_timeouts += 1
            self.get_logger().error(f"no fresh command for {self._gate.timeout_s} s: u = 0",
                                    throttle_duration_sec=1.0)
        self._command = self._gate.output(now)
        self.plant.step(self._command)
        if self._timing is not None:
            self._timing.stepped()
        self._t_ns = self.get_clock().now().nanoseconds
        self._publish_state()

    def _lockstep_watch(self) -> None:
        waited = time.monotonic() - self._wait_since
        if self._held:
            if waited > _START_REPUBLISH_S:
                # Tell late joiners where the held clock stands.
                self._clock_pub.publish(Clock(clock=msgs.time_msg(self._t_ns)))
                self._wait_since = time.monotonic()
            return
        if not self._started:
            if waited > _START_REPUBLISH_S and self._last_sample is not None:
                # The same message again: no new noise draw, so the run stays repeatable.
                self._state_pub.publish(self._last_sample)
                self._wait_since = time.monotonic()
        elif waited > self.params["lockstep_timeout_s"]:
            self.lockstep_timeouts += 1
            self.get_logger().warning(
                f"no command for t = {self._t_ns * 1e-9:.3f} s within "
                f"{self.params['lockstep_timeout_s']} s: advancing with u = {self._command}",
                throttle_duration_sec=1.0)
            self._step_and_publish()

    def destroy_node(self) -> None:
        save_timing(self, self._timing, self.params["timing_log"])
        super().destroy_node()

    # ---------------------------------------------------------------- helpers
    def _step_and_publish(self) -> None:
        self.plant.step(self._command)
        self._t_ns += self._h_ns
        self._publish_sample()

    def _publish_sample(self) -> None:
        """Lockstep: publish /clock, then the sample unless a hold stops it here."""
        self._clock_pub.publish(Clock(clock=msgs.time_msg(self._t_ns)))
        if self._t_ns * 1e-9 >= self._hold_until - _STAMP_TOLERANCE_S:
            self._held = True
            return
        self._publish_state()

    def _publish_state(self) -> None:
        self._wait_since = time.monotonic()
        self._last_sample = msgs.joint_state(self._t_ns, self.plant.measure())
        self._state_pub.publish(self._last_sample)
        if self._timing is not None:
            self._timing.published(self._t_ns * 1e-9)
        theta, theta_dot, phi, phi_dot = self.plant.state
        self._true_pub.publish(msgs.joint_state(self._t_ns, (wrap_angle(theta), theta_dot,
                                                              phi, phi_dot)))
        stuck_pend, stuck_arm = self.plant.stuck
        self._status_pub.publish(msgs.float_array(
            (self.plant.applied_input, self._command, stuck_arm, stuck_pend,
             self.refused_commands, self.lockstep_timeouts, self._gate.stale,
             self.command_timeouts), topics.SIM_STATUS_LAYOUT))


def _period_ns(h: float) -> int:
    return int(round(h * 1e9))


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of ``furuta_sim_plant`` (``ros2 run furuta_sim plant``)."""
    return run_node(SimPlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
