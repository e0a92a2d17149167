"""The recorder's parameter table and the types of the recordable topics (no rclpy)."""
from __future__ import annotations

from typing import Any, Mapping, Optional

from furuta_common import topics as T
from furuta_common.params import ParamSpec, ParamTable

#: Types of the topics the project publishes (what can be recorded).
TOPIC_TYPES: dict[str, str] = {
    T.JOINT_STATES: "sensor_msgs/msg/JointState",
    T.COMMAND: "std_msgs/msg/Float64MultiArray",
    T.CONTROLLER_STATUS: "std_msgs/msg/Float64MultiArray",
    T.FRICTION_ESTIMATE: "std_msgs/msg/Float64MultiArray",
    T.SIM_TRUE_STATE: "sensor_msgs/msg/JointState",
    T.SIM_STATUS: "std_msgs/msg/Float64MultiArray",
    T.REFERENCE: "std_msgs/msg/Float64",
    T.DRIVER_OUTPUT: "std_msgs/msg/Float64MultiArray",
}
DEFAULT_TOPICS = ",".join(TOPIC_TYPES)


def _check(values: Mapping[str, Any]) -> Optional[str]:
    unknown = [t for t in values["topics"].split(",") if t and t not in TOPIC_TYPES]
    if unknown:
        return f"topics: cannot record {', '.join(unknown)} (known: {', '.join(TOPIC_TYPES)})"
    return None


RECORDER_TABLE = ParamTable(
    node="furuta_recorder",
    specs=[
        ParamSpec("bag_path", "", "Directory of the bag to write (must not exist)", "",
                  read_only=True),
        ParamSpec("topics", DEFAULT_TOPICS, "Comma-separated topics to record", "",
                  read_only=True),
        ParamSpec("segment_s", 1.0, "Longest span of one closed bag segment (what a "
                  "SIGKILL can lose)", "s", 0.05, 60.0),
        ParamSpec("metadata_file", "", "YAML mapping of strings stored in the bag's "
                  "custom_data (what made the run)", "", read_only=True),
    ],
    cross_checks=(_check,),
)
