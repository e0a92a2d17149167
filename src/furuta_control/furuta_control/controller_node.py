"""The controller node: one command per state sample, and a status.

Topics
------
subscribes ``/furuta/joint_states`` (every state is answered at once, so
the controller adds no sample of delay), ``/furuta/reference``
(std_msgs/Float64, the arm reference, rad, latched) and
``/furuta/friction/estimate`` (the newest estimate, used when
``compensation.source`` is ``estimator``);
publishes ``/furuta/command`` (``[u, stamp of the state answered]``) and
``/furuta/controller/status`` (``CONTROLLER_STATUS_LAYOUT``).

Safety
------
Only the newest state is answered (a depth-1 subscription: after a stall the
queued states are history), and never one older than a state already
answered. A non-finite, unusable or implausible state (a velocity beyond
``safety.max_theta_dot`` / ``safety.max_phi_dot``) gives u = 0 for that
sample; no state for ``safety.state_timeout_periods`` sample periods of the
state stream (measured from its stamps, whatever ``sample_period_s`` says)
gives u = 0 (mode FAULT) every period until states return; an arm beyond
``safety.arm_limit`` latches u = 0 until the ``~/reset`` service. u is
always saturated.

Parameters
----------
A change of the LQR's inputs (``DESIGN_INPUTS``: the model, h, the
discretisation, ``lqr.*``) is designed in a worker process, bounded by
``lqr.design_timeout_s``, while this node goes on answering states with the
gains in force; the parameter service answers, and the new gains are
swapped in between two samples, when the design is done. Other changes
(``reference.phi``, the catch, compensation, ...) reuse the gains in force.
"""
from __future__ import annotations

import math
import statistics
import time
from collections import deque
from typing import Optional

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from furuta_common import msgs, topics
from furuta_common.loop_timing import LoopTiming
from furuta_common.node_main import loop_priority, run_node, save_timing
from furuta_common.qos import CONTROL_QOS, LATCHED_QOS, NEWEST_QOS, RECORD_QOS, STATUS_QOS
from furuta_common.ros_params import NodeParameters, SlowStep

from .control_params import (CONTROL_TABLE, DESIGN_INPUTS, Design, config_from_values)
from .controller import FAULT, ControlOutput, Controller, ControllerConfig

_KEEP_ESTIMATES = 8

#: The LQR design, off the executor (see the module docstring).
DESIGN_STEP: SlowStep[ControllerConfig] = SlowStep(
    inputs=DESIGN_INPUTS, target="furuta_control.control_params:design_gains",
    assemble=config_from_values, current=lambda c: Design(L=c.L, l_r=c.l_r),
    timeout_s=lambda values: values["lqr.design_timeout_s"],
    what="the LQR design (bound: lqr.design_timeout_s)")


class StreamPeriod:
    """The state stream's sample period, s: the median of its recent stamp intervals.

    Parameters
    ----------
    nominal : float
        The period assumed until three intervals are known, s.
    keep : int
        How many recent intervals the median is over.
    """

    def __init__(self, nominal: float, keep: int = 15) -> None:
        self.nominal = nominal
        self._last: Optional[float] = None
        self._intervals: deque[float] = deque(maxlen=keep)
        self._median: Optional[float] = None       # kept with the intervals, not per call

    def add(self, stamp: float) -> None:
        """One more state stamp (s); repeats and gaps over 1 s are not intervals."""
        if self._last is not None and 0.0 < stamp - self._last < 1.0:
            self._intervals.append(stamp - self._last)
            if len(self._intervals) >= 3:
                self._median = statistics.median(self._intervals)
        if self._last is None or stamp > self._last:
            self._last = stamp

    @property
    def value(self) -> float:
        """The measured period, s (the nominal one until three intervals are known)."""
        return self.nominal if self._median is None else self._median


class ControllerNode(Node):
    """The swing-up / balance controller on the graph."""

    def __init__(self, node_name: str = CONTROL_TABLE.node) -> None:
        # Parameter services of our own: their sets wait for a design without
        # blocking this node's executor (furuta_common.ros_params).
        super().__init__(node_name, start_parameter_services=False)
        self.params: NodeParameters[ControllerConfig] = NodeParameters(
            self, CONTROL_TABLE, prepare=config_from_values, apply=self._apply,
            slow=DESIGN_STEP)
        self.controller = Controller(self.params.derived)
        self._reference = self.params["reference.phi"]
        self._last_state_wall = time.monotonic()
        self._last_stamp = -math.inf
        self._silent = False
        self.older_states = 0
        self._period = StreamPeriod(self.params["sample_period_s"])
        self._estimates: list[tuple[float, list[float]]] = []
        self._timing = LoopTiming() if self.params["timing_log"] else None
        self._cmd_pub = self.create_publisher(Float64MultiArray, topics.COMMAND, RECORD_QOS)
        self._status_pub = self.create_publisher(Float64MultiArray, topics.CONTROLLER_STATUS,
                                                 STATUS_QOS)
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, NEWEST_QOS)
        self.create_subscription(Float64, topics.REFERENCE, self._on_reference, LATCHED_QOS)
        self.create_subscription(Float64MultiArray, topics.FRICTION_ESTIMATE, self._on_estimate,
                                 CONTROL_QOS)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self._watchdog = None
        self._start_watchdog(self._period.value)
        # a lockstep run (simulated time) is paced by the plant, not by the wall clock
        loop_priority(self, self.params["realtime_priority"],
                      applies=not self.get_parameter("use_sim_time").value)
        self.get_logger().info(f"controller up: L = {list(self.params.derived.L)}, "
                               f"l_r = {self.params.derived.l_r:.4f}")

    def destroy_node(self) -> None:
        if self.params.service is not None:
            self.params.service.close()
        save_timing(self, self._timing, self.params["timing_log"])
        super().destroy_node()

    def _apply(self, config: ControllerConfig, changed: set[str]) -> None:
        self.controller.configure(config)
        if "reference.phi" in changed:
            self._reference = self.params["reference.phi"]
        self._period.nominal = config.h

    def _start_watchdog(self, period: float) -> None:
        """The state watchdog at the stream's period, on wall (steady) time on purpose:
        in lockstep simulated time stops when the states stop."""
        if self._watchdog is not None:
            self.destroy_timer(self._watchdog)
        self._watchdog_period = period
        self._watchdog = self.create_timer(period, self._check_silence,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_reference(self, msg: Float64) -> None:
        if math.isfinite(msg.data):
            self._reference = msg.data
        else:
            self.get_logger().error(f"reference {msg.data} refused", throttle_duration_sec=1.0)

    def _on_estimate(self, msg: Float64MultiArray) -> None:
        layout = topics.FRICTION_ESTIMATE_LAYOUT
        if len(msg.data) != len(layout):
            self.get_logger().error("friction estimate with a wrong layout ignored",
                                    throttle_duration_sec=5.0)
            return
        stamp = msg.data[layout.index("stamp_s")]
        self._estimates.append((stamp, [msg.data[layout.index(n)]
                                        for n in ("coulomb", "viscous", "offset")]))
        del self._estimates[:-_KEEP_ESTIMATES]

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.controller.reset()
        response.success = True
        response.message = "controller reset: swing-up, integral cleared, faults cleared"
        return response

    def _on_state(self, msg: JointState) -> None:
        if self._timing is not None:
            self._timing.tick_started()
        stamp = msgs.stamp_seconds(msg.header.stamp)
        if stamp < self._last_stamp - 1e-9:
            # Older than one answered already (a delayed or replayed sample).
            self.older_states += 1
            return
        self._last_state_wall = time.monotonic()
        self._silent = False
        self._last_stamp = stamp
        self._period.add(stamp)
        # The newest estimate from samples before this one: in lockstep it has a
        # whole cycle to arrive, so which estimate is used does not depend on
        # which of the two nodes answered this sample first.
        earlier = [e for t, e in self._estimates if t < stamp - 1e-6]
        if earlier:
            self.controller.set_estimate(*earlier[-1])
        out = self.controller.step(msgs.read_joint_state(msg), self._reference)
        if self._timing is not None:
            self._timing.stepped()
        self._publish(out, stamp)
        if out.mode == FAULT:
            self.get_logger().error(f"fault: {self.controller.fault}: u = 0",
                                    throttle_duration_sec=1.0)
        if abs(self._period.value - self._watchdog_period) > 0.2 * self._watchdog_period:
            self._start_watchdog(self._period.value)

    def _check_silence(self) -> None:
        timeout = self.params["safety.state_timeout_periods"] * self._period.value
        if time.monotonic() - self._last_state_wall <= timeout:
            return
        if not self._silent:
            self.get_logger().error(f"no state for {timeout:.3f} s: u = 0")
            self._silent = True
        self._publish(ControlOutput(0.0, FAULT, integral=self.controller.integral,
                                    phi_offset=self.controller.phi_offset), None)

    def _publish(self, out: ControlOutput, stamp: Optional[float]) -> None:
        u = out.u if math.isfinite(out.u) else 0.0
        # A NaN stamp: this answers no sample (a lockstep plant holds it, no step).
        self._cmd_pub.publish(msgs.command(u, math.nan if stamp is None else stamp))
        if self._timing is not None and stamp is not None:
            self._timing.published(stamp)
        c = self.controller.config
        self._status_pub.publish(msgs.float_array(
            (out.mode, u, out.u_lqr, out.u_ff, out.u_int, out.u_comp, out.u_swing,
             out.integral, c.l_r, *c.L, out.reference, out.phi_offset, out.energy,
             stamp if stamp is not None else math.nan),
            topics.CONTROLLER_STATUS_LAYOUT))


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of ``furuta_controller`` (``ros2 run furuta_control furuta_controller``)."""
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
