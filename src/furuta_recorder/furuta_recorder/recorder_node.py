"""The recorder node: the graph's topics into a crash-safe rosbag2 bag.

Raw subscriptions (the bytes exactly as published, CDR) with the deep
RECORD_QOS history; each message is stored with its receive time on the
node's clock (simulated time when ``use_sim_time`` is set, as ``ros2 bag
record`` does). The bag is written by :class:`SegmentedBagWriter`: a
SIGKILL loses at most the open segment (``segment_s``, 1 s by default).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import yaml
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from furuta_common.node_main import run_node
from furuta_common.params import ParamError
from furuta_common.msgs import float_array, message_class
from furuta_common.qos import RECORD_QOS, STATUS_QOS
from furuta_common.topics import JOINT_STATES, RECORDER_STATUS, RECORDER_STATUS_LAYOUT
from std_msgs.msg import Float64MultiArray
from furuta_bag.bagfile import BagError, SegmentedBagWriter
from furuta_common.ros_params import NodeParameters

from .recorder_params import RECORDER_TABLE, TOPIC_TYPES


class RecorderNode(Node):
    """Records topics to a bag (see module docstring)."""

    def __init__(self, node_name: str = RECORDER_TABLE.node) -> None:
        super().__init__(node_name)
        self.params = NodeParameters(self, RECORDER_TABLE, prepare=dict, apply=self._apply)
        values = self.params.values
        if not values["bag_path"]:
            raise ParamError("bag_path is empty: say where the bag goes")
        names = [t for t in values["topics"].split(",") if t]
        custom = _custom_data(values["metadata_file"])
        try:
            self.writer = SegmentedBagWriter(Path(values["bag_path"]),
                                             {t: TOPIC_TYPES[t] for t in names}, custom,
                                             values["segment_s"])
        except BagError as exc:
            raise ParamError(str(exc)) from None
        self._msg_types = {t: message_class(TOPIC_TYPES[t]) for t in names}
        for topic in names:
            self.create_subscription(self._msg_types[topic], topic,
                                     lambda data, topic=topic: self._on_message(topic, data),
                                     RECORD_QOS, raw=True)
        self._status_pub = self.create_publisher(Float64MultiArray, RECORDER_STATUS, STATUS_QOS)
        # Closes a quiet segment too, so the last second is on disk, and tells how
        # far the recording got (players wait for it to drain); wall time on purpose.
        self.create_timer(0.25, self._rotate_if_old, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"recording {', '.join(names)} to {values['bag_path']}")

    def _apply(self, values: dict, changed: set[str]) -> None:
        self.writer.segment_s = values["segment_s"]

    def _on_message(self, topic: str, data: bytes) -> None:
        self.writer.write(topic, self.get_clock().now().nanoseconds, bytes(data))

    def _rotate_if_old(self) -> None:
        # The runner adds what it learns during the run (a real-time run's
        # start) to the metadata file; later segments and the merge carry it.
        path = self.params.values["metadata_file"]
        if path:
            try:
                self.writer.custom_data = _custom_data(path)
            except ParamError:
                pass
        self.writer.write_idle()
        counts = self.writer.counts
        self._status_pub.publish(float_array(
            [sum(counts.values()), counts.get(JOINT_STATES, 0),
             sum(1 for c in counts.values() if c > 0)], RECORDER_STATUS_LAYOUT))

    def destroy_node(self) -> None:
        writer = getattr(self, "writer", None)
        if writer is not None:
            writer.close(merge=True)
            self.writer = None
        super().destroy_node()


def _custom_data(path: str) -> dict[str, str]:
    if not path:
        return {}
    try:
        doc = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ParamError(f"metadata_file {path}: {' '.join(str(exc).split())}") from None
    if not isinstance(doc, dict):
        raise ParamError(f"metadata_file {path}: not a mapping")
    return {str(k): v if isinstance(v, str) else yaml.safe_dump(v) for k, v in doc.items()}


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of ``furuta_recorder``."""
    return run_node(RecorderNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
