"""Bags written by "another program" (rosbags' Writer), shared by the bag and gap tests."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

JS = "/furuta/joint_states"
CMD = "/furuta/command"


def write_contract_bag(path: Path, t: np.ndarray, theta: np.ndarray, phi: np.ndarray,
                       u: np.ndarray | None, *, names=("pendulum", "arm"),
                       recv_offset_ns: int | None = None, cmd_delay_ns: int | None = None,
                       theta_dot: np.ndarray | None = None, phi_dot: np.ndarray | None = None,
                       repeat_states: Sequence[int] = (),
                       custom_data: dict[str, str] | None = None) -> None:
    """A bag written by "another program": rosbags' Writer, Jazzy types, MCAP, version 9.

    JointState with the joints in ``names`` order and header stamps ``t``;
    ``/furuta/command`` with data = [u] only (no stamp echo), received
    ``cmd_delay_ns`` after the state's stamp (default a fifth of the sample
    period, so at any rate it lands before the next state; the state itself is
    received ``recv_offset_ns`` after its stamp, default a twentieth). Receive
    times are on the same clock as the stamps (as a real-time recording on one
    machine).

    The velocities are ``theta_dot`` and ``phi_dot`` when given (a sensor's
    own), else the positions' numerical derivative. The states of the
    samples in ``repeat_states`` are written twice (same stamp, the copy
    received 0.1 ms later), as a driver that re-sends a sample does.
    ``custom_data`` goes into the metadata as it is (the project's keys, such as
    ``scenario_start_s``, as a recorder of this project would write them).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types
    JointState = T["sensor_msgs/msg/JointState"]
    Header = T["std_msgs/msg/Header"]
    Time = T["builtin_interfaces/msg/Time"]
    F64MA = T["std_msgs/msg/Float64MultiArray"]
    Layout = T["std_msgs/msg/MultiArrayLayout"]
    theta_dot = np.gradient(theta, t) if theta_dot is None else np.asarray(theta_dot)
    phi_dot = np.gradient(phi, t) if phi_dot is None else np.asarray(phi_dot)
    repeat = set(int(k) for k in repeat_states)
    period_ns = float(np.median(np.diff(t))) * 1e9 if t.size > 1 else 1e7
    recv_offset_ns = int(round(0.05 * period_ns)) if recv_offset_ns is None else recv_offset_ns
    cmd_delay_ns = int(round(0.2 * period_ns)) if cmd_delay_ns is None else cmd_delay_ns
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    for key, value in (custom_data or {}).items():
        writer.set_custom_data(key, value)
    c_js = writer.add_connection(JS, "sensor_msgs/msg/JointState", typestore=store)
    c_cmd = (writer.add_connection(CMD, "std_msgs/msg/Float64MultiArray", typestore=store)
             if u is not None else None)
    for k in range(t.size):
        ns = int(round(t[k] * 1e9))
        values = {"pendulum": (theta[k], theta_dot[k]), "arm": (phi[k], phi_dot[k])}
        msg = JointState(
            header=Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                          frame_id=""),
            name=list(names),
            position=np.array([values[n][0] for n in names], dtype=np.float64),
            velocity=np.array([values[n][1] for n in names], dtype=np.float64),
            effort=np.array([], dtype=np.float64))
        data = store.serialize_cdr(msg, msg.__msgtype__)
        writer.write(c_js, ns + recv_offset_ns, data)
        if k in repeat:
            writer.write(c_js, ns + recv_offset_ns + 100_000, data)
        if c_cmd is not None:
            cmd = F64MA(layout=Layout(dim=[], data_offset=0),
                        data=np.array([u[k]], dtype=np.float64))
            writer.write(c_cmd, ns + cmd_delay_ns, store.serialize_cdr(cmd, cmd.__msgtype__))
    writer.close()
