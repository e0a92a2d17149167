"""Building and reading the project's messages, with their checks."""
from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .topics import JOINT_NAMES, joint_values

State = Tuple[float, float, float, float]


def time_msg(nanoseconds: int) -> Time:
    """A builtin_interfaces/Time for a count of nanoseconds."""
    return Time(sec=int(nanoseconds // 1_000_000_000), nanosec=int(nanoseconds % 1_000_000_000))


def stamp_seconds(stamp: Time) -> float:
    """Seconds of a builtin_interfaces/Time."""
    return stamp.sec + stamp.nanosec * 1e-9


def joint_state(stamp_ns: int, x: State) -> JointState:
    """The contract's JointState for x = (theta, theta_dot, phi, phi_dot)."""
    msg = JointState()
    msg.header.stamp = time_msg(stamp_ns)
    msg.name = list(JOINT_NAMES)
    msg.position = [float(x[2]), float(x[0])]
    msg.velocity = [float(x[3]), float(x[1])]
    return msg


def read_joint_state(msg: JointState) -> Optional[State]:
    """(theta, theta_dot, phi, phi_dot) from a JointState, or None if it is unusable.

    Joints are found by name, so any order is accepted; a message without
    both joints, without velocities or with a non-finite value is unusable.
    """
    x = joint_values(msg.name, msg.position, msg.velocity)
    if x is None or not all(math.isfinite(v) for v in x):
        return None
    return x  # type: ignore[return-value]


def command(u: float, sample_stamp_s: float, extra: Sequence[float] = ()) -> Float64MultiArray:
    """The contract's command message: data = [u, stamp of the state answered, ...]."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="u, sample_stamp_s", size=2 + len(extra),
                                          stride=2 + len(extra))]
    msg.data = [float(u), float(sample_stamp_s), *map(float, extra)]
    return msg


def read_command(msg: Float64MultiArray) -> Tuple[float, Optional[float]]:
    """(u, stamp answered or None) from a command message; u may be non-finite.

    Raises
    ------
    ValueError
        If the message holds no data.
    """
    if len(msg.data) == 0:
        raise ValueError("command message has no data")
    stamp = float(msg.data[1]) if len(msg.data) > 1 else None
    return float(msg.data[0]), stamp


def float_array(values: Sequence[float], labels: Sequence[str] = ()) -> Float64MultiArray:
    """A Float64MultiArray with an optional comma-separated label layout."""
    msg = Float64MultiArray()
    if labels:
        msg.layout.dim = [MultiArrayDimension(label=",".join(labels), size=len(values),
                                              stride=len(values))]
    msg.data = [float(v) for v in values]
    return msg


def message_class(msgtype: str) -> type:
    """The Python class of a ROS message type name (``sensor_msgs/msg/JointState``)."""
    package, _, name = msgtype.split("/")
    module = __import__(f"{package}.msg", fromlist=[name])
    return getattr(module, name)
