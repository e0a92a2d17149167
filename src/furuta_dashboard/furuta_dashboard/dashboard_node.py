"""The dashboard node: the graph's signals, parameters, recordings and scenarios on a page.

It watches the state, the controller's status and the friction estimate
with best-effort subscriptions (MONITOR_QOS: a slow page never makes the
control loop's publishers re-send), keeps decimated windows of them
(:mod:`furuta_dashboard.stream`), and serves the page on ``host:port``
(127.0.0.1 unless told otherwise) from a thread of its own
(:mod:`furuta_dashboard.server`). ``ros2 run furuta_dashboard
furuta_dashboard``, or ``furuta dashboard`` with a simulated graph.
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from furuta_common import msgs, topics
from furuta_common.node_main import run_node
from furuta_common.params import ParamError
from furuta_common.qos import MONITOR_QOS
from furuta_common.ros_params import NodeParameters

from .assets import vendor_dir
from .dashboard_params import DASHBOARD_TABLE
from .operations import Operations
from .server import DashboardServer
from .stream import STREAMS, Stream, columns

#: The controller's modes, by the status's mode field.
MODE_NAMES = {0: "swing_up", 1: "balance", 2: "fault", 3: "velocity", 4: "off", 5: "identify"}
_STATUS = {name: topics.CONTROLLER_STATUS_LAYOUT.index(name)
           for name in ("mode", "sample_stamp_s", "reference", "energy") + STREAMS["control"]}
_ESTIMATE = {name: topics.FRICTION_ESTIMATE_LAYOUT.index(name)
             for name in ("stamp_s", "model", "updates") + STREAMS["estimate"]}


class DashboardNode(Node):
    """Serves the dashboard page (see module docstring)."""

    def __init__(self, node_name: str = DASHBOARD_TABLE.node) -> None:
        super().__init__(node_name)
        self.params = NodeParameters(self, DASHBOARD_TABLE, prepare=dict, apply=self._apply)
        values = self.params.values
        # Watching must not load the loop it watches: on a busy machine it yields first.
        os.nice(max(0, values["nice"] - os.nice(0)))
        self.streams = {name: Stream(channels, values["window_s"], values["max_rate_hz"])
                        for name, channels in STREAMS.items()}
        self.mode = None
        self.catch_s = None               # state stamp of the last catch (s)
        self.extra: dict = {}
        self.last_state_wall = None
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, MONITOR_QOS)
        self.create_subscription(Float64MultiArray, topics.CONTROLLER_STATUS, self._on_status,
                                 MONITOR_QOS)
        self.create_subscription(Float64MultiArray, topics.FRICTION_ESTIMATE, self._on_estimate,
                                 MONITOR_QOS)
        runs_dir = Path(values["runs_dir"])
        vendor = vendor_dir()
        if not (vendor / "uPlot.iife.min.js").is_file():
            raise ParamError(f"the page's plot library is not installed in {vendor} "
                             "(python3 -m furuta_dashboard.assets install --lock "
                             "web-assets.lock)")
        self.ops = Operations(runs_dir, [n for n in values["nodes"].split(",") if n])
        self.server = DashboardServer(values["host"], values["port"], self.ops, self.snapshot,
                                      self.frame, lambda: 1.0 / self.params.values["push_rate_hz"],
                                      runs_dir=runs_dir, vendor_dir=vendor)
        try:
            self.server.start()
        except OSError as exc:
            raise ParamError(f"cannot serve on {values['host']}:{values['port']}: {exc}") from None
        # The line the furuta command and the tests look for.
        self.get_logger().info(f"dashboard at http://{values['host']}:{self.server.port}/")

    def _apply(self, values: dict, changed: set[str]) -> None:
        for stream in self.streams.values():
            stream.configure(values["window_s"], values["max_rate_hz"])

    # ------------------------------------------------------------- streams
    def _on_state(self, msg: JointState) -> None:
        state = topics.joint_values(msg.name, msg.position, msg.velocity)
        if state is None:
            return
        self.last_state_wall = time.monotonic()
        self.streams["state"].add(msgs.stamp_seconds(msg.header.stamp), state)

    def _on_status(self, msg: Float64MultiArray) -> None:
        data = msg.data
        if len(data) < len(topics.CONTROLLER_STATUS_LAYOUT):
            return
        t = data[_STATUS["sample_stamp_s"]]
        mode = int(data[_STATUS["mode"]]) if math.isfinite(data[_STATUS["mode"]]) else None
        if mode == 1 and self.mode != 1 and math.isfinite(t):
            self.catch_s = t
        self.mode = mode
        self.extra = {"reference": data[_STATUS["reference"]],
                      "energy": data[_STATUS["energy"]]}
        if math.isfinite(t):
            self.streams["control"].add(t, [data[_STATUS[c]] for c in STREAMS["control"]])

    def _on_estimate(self, msg: Float64MultiArray) -> None:
        data = msg.data
        if len(data) < len(topics.FRICTION_ESTIMATE_LAYOUT):
            return
        t = data[_ESTIMATE["stamp_s"]]
        if math.isfinite(t):
            self.streams["estimate"].add(t, [data[_ESTIMATE[c]] for c in STREAMS["estimate"]])

    # ---------------------------------------------------------- the pushes
    def status(self) -> dict:
        """Mode, the graph's health, recording and scenario (every push carries it)."""
        age = None if self.last_state_wall is None else time.monotonic() - self.last_state_wall
        latest = self.streams["state"].latest()
        return {"mode": self.mode, "mode_name": MODE_NAMES.get(self.mode, "unknown"),
                "caught": self.mode == 1,
                "caught_for_s": (latest[0] - self.catch_s) if latest and self.mode == 1
                and self.catch_s is not None else None,
                "state_age_s": age,
                "lost": age is None or age > self.params.values["stale_s"],
                "recording": self.ops.recording, "scenario": self.ops.scenario,
                "window_s": self.params.values["window_s"], **self.extra}

    def frame(self) -> dict:
        """What the streams kept since the last frame, and the status."""
        return {"type": "data", "status": self.status(),
                "streams": {name: columns(s.channels, s.take_new())
                            for name, s in self.streams.items()}}

    def snapshot(self) -> dict:
        """Every stream's whole window, and the status (a page that connects)."""
        return {"type": "snapshot", "status": self.status(),
                "streams": {name: columns(s.channels, s.snapshot())
                            for name, s in self.streams.items()}}

    def destroy_node(self) -> None:
        server = getattr(self, "server", None)
        if server is not None:
            server.stop()
        ops = getattr(self, "ops", None)
        if ops is not None:
            ops.close()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(DashboardNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
