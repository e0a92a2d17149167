"""The dashboard node's parameter table (no rclpy)."""
from __future__ import annotations

from furuta_common.params import ParamSpec, ParamTable

DASHBOARD_TABLE = ParamTable(
    node="furuta_dashboard",
    specs=[
        ParamSpec("host", "127.0.0.1", "Address the page is served on; anything but this "
                  "host (127.0.0.1) lets other machines drive the rig", "", read_only=True),
        ParamSpec("port", 8765, "TCP port of the page (0: any free one, logged)", "", 0, 65535,
                  read_only=True),
        ParamSpec("push_rate_hz", 20.0, "Updates pushed to the page per second", "Hz",
                  1.0, 60.0),
        ParamSpec("max_rate_hz", 100.0, "Most samples per second of each signal sent to the "
                  "page (the graph's rate above it is decimated)", "Hz", 1.0, 1000.0),
        ParamSpec("window_s", 20.0, "Time span of the plots", "s", 1.0, 300.0),
        ParamSpec("stale_s", 1.0, "No state for this long: the page says the graph is lost",
                  "s", 0.05, 60.0),
        ParamSpec("nice", 10, "Scheduling niceness the node gives itself at start: the "
                  "control loop's nodes, at 0, go first when the machine is busy", "", 0, 19,
                  read_only=True),
        ParamSpec("runs_dir", "runs", "Folder of the bags it records and the runs it lists",
                  "", read_only=True),
        ParamSpec("nodes", "furuta_sim,furuta_controller,furuta_friction",
                  "Comma-separated nodes whose parameters the page shows", "", read_only=True),
    ],
)
