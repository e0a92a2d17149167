"""The echo floor: the loop's two hops with nothing in between.

``furuta_echo_source`` stands where the plant stands: a wall timer at the
sample period publishes a ``sensor_msgs/JointState`` on the state topic
(the plant's publisher QoS, two joints, stamped with the ROS clock) and takes
``std_msgs/Float64MultiArray`` answers on the command topic (the plant's
real-time subscription QoS), keeping the same :class:`LoopTiming` the plant
keeps. ``furuta_echo_reply`` stands where the controller stands: each state
in (the controller's QoS) is answered at once with ``[0.0, stamp]``. No
model, no control law, no status: what is left is rclpy, the executor and
DDS between two processes, the floor no controller in Python can go below.
``furuta bench`` runs it in the same run as the loop, on its own ROS domain
topics (``/furuta_bench/...``) so the two never meet.
"""
from __future__ import annotations

import math
from typing import Optional

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from furuta_common import topics
from furuta_common.loop_timing import LoopTiming
from furuta_common.node_main import loop_priority, run_node, save_timing
from furuta_common.qos import NEWEST_QOS, RECORD_QOS
from furuta_common.ros_params import NodeParameters

from .echo_params import ECHO_REPLY_TABLE, ECHO_SOURCE_TABLE, FLOOR_COMMAND, FLOOR_STATE


class EchoSource(Node):
    """The plant's side of the floor: states out at the period, answers timed."""

    def __init__(self, node_name: str = ECHO_SOURCE_TABLE.node) -> None:
        super().__init__(node_name)
        self.params: NodeParameters[dict] = NodeParameters(
            self, ECHO_SOURCE_TABLE, prepare=dict, apply=lambda values, changed: None)
        self._timing = LoopTiming()
        # the plant's own QoS on both topics: the floor is of the same hops
        self._pub = self.create_publisher(JointState, FLOOR_STATE, RECORD_QOS)
        self.create_subscription(Float64MultiArray, FLOOR_COMMAND, self._on_answer, NEWEST_QOS)
        self._msg = JointState()
        self._msg.name = list(topics.JOINT_NAMES)
        self._msg.position = [0.0, 0.0]
        self._msg.velocity = [0.0, 0.0]
        self.create_timer(self.params["sample_period_s"], self._tick)
        loop_priority(self, self.params["realtime_priority"])     # as the plant's

    def _tick(self) -> None:
        self._timing.tick_started()
        self._timing.stepped()
        now = self.get_clock().now()
        self._msg.header.stamp = now.to_msg()
        self._pub.publish(self._msg)
        self._timing.published(now.nanoseconds * 1e-9)

    def _on_answer(self, msg: Float64MultiArray) -> None:
        arrival = self.get_clock().now().nanoseconds * 1e-9
        if len(msg.data) >= 2 and math.isfinite(msg.data[1]):
            self._timing.answered(msg.data[1], arrival)

    def destroy_node(self) -> None:
        save_timing(self, self._timing, self.params["timing_log"])
        super().destroy_node()


class EchoReply(Node):
    """The controller's side of the floor: every state answered at once."""

    def __init__(self, node_name: str = ECHO_REPLY_TABLE.node) -> None:
        super().__init__(node_name)
        self.params: NodeParameters[dict] = NodeParameters(
            self, ECHO_REPLY_TABLE, prepare=dict, apply=lambda values, changed: None)
        # the controller's own QoS on both topics
        self._pub = self.create_publisher(Float64MultiArray, FLOOR_COMMAND, RECORD_QOS)
        self.create_subscription(JointState, FLOOR_STATE, self._on_state, NEWEST_QOS)
        self._answer = Float64MultiArray()
        loop_priority(self, self.params["realtime_priority"])     # as the controller's

    def _on_state(self, msg: JointState) -> None:
        stamp = msg.header.stamp
        self._answer.data = [0.0, stamp.sec + stamp.nanosec * 1e-9]
        self._pub.publish(self._answer)


def source_main(args: Optional[list[str]] = None) -> int:
    """Entry point of ``furuta_echo_source``."""
    return run_node(EchoSource, args)


def reply_main(args: Optional[list[str]] = None) -> int:
    """Entry point of ``furuta_echo_reply``."""
    return run_node(EchoReply, args)
