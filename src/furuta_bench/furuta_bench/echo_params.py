"""The echo floor's topics and its source node's parameter table (no rclpy)."""
from __future__ import annotations

from furuta_common.params import ParamSpec, ParamTable
from furuta_common.loop_timing import timing_log_spec
from furuta_common.realtime import priority_spec

#: The floor's state and answer topics: beside the loop's, never on them.
FLOOR_STATE = "/furuta_bench/state"
FLOOR_COMMAND = "/furuta_bench/command"

ECHO_SOURCE_TABLE = ParamTable(
    node="furuta_echo_source",
    specs=[
        ParamSpec("sample_period_s", 0.01, "Period of the states sent (the loop's h)", "s",
                  0.0005, 0.1, read_only=True),
        priority_spec(),
        timing_log_spec("each state's and each answer's times"),
    ])

#: The reply node's table: its priority only (it answers at once, nothing to tune).
ECHO_REPLY_TABLE = ParamTable(node="furuta_echo_reply", specs=[priority_spec()])
