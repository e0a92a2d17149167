"""``furuta bench``'s measurements: the real-time loop's latency and lockstep speed.

Latency, per sample period: the simulated plant runs in real time with the
controller, and a probe node takes every state and command for the given
seconds. For each sample:

* *lateness*: its stamp (the plant's timer callback, after the integration
  step) minus the latest point of the timer's grid at or before it
  (:func:`grid_lateness`), so a late wake-up or a slow step shows; median,
  p99, max; a callback more than a period late cannot be told from a later
  tick and counts from that one (the timer skips the ticks it missed:
  ``skipped_ticks``);
* *echo*: the command answering it (``data[1]`` is the state's stamp)
  arrived at the probe this long after the stamp: state out, through the
  controller, command back; a *deadline miss* is an echo longer than the
  period (the answer missed the next sample).

The baseline, measured in the same run right before: a bare Python loop that
sleeps to each deadline of the same period for the same time (no ROS), its
wake-up lateness. Lockstep: simulated seconds per wall second of the seed
scenario's first phase on the graph, against the same closed loop run in
process (no ROS) as the baseline.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from furuta_common import topics
from furuta_common.graph import GraphClient
from furuta_common.processes import ProcessGroup
from furuta_common.qos import CONTROL_QOS
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .runner import CONTROLLER_NODE, PLANT_NODE, write_params
from .tables import TABLES


def quantiles(values_s: np.ndarray) -> dict:
    """Median, 99th percentile and largest of times given in s, in us."""
    us = np.asarray(values_s) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "max_us": float(np.max(us))}


def grid_lateness(stamps_s: np.ndarray, period_s: float) -> tuple[np.ndarray, float, int]:
    """Each stamp's lateness (s) behind a fixed grid, the grid's period (s), skipped ticks.

    The grid's rate is the straight line through the stamps numbered by
    rounding (a timer's rate may differ slightly from ``period_s``: a drift,
    not a latency). Its phase is not the line's: lateness is never
    negative, so the grid sits at the stamp phase from which the stamps are
    least late on average (on the circle of phases). Numbering by rounding alone
    puts a stamp more than half a period late on the next tick, where it
    looks early, and made every other stamp look late by that much.
    """
    stamps = np.asarray(stamps_s, float)
    k = np.round((stamps - stamps[0]) / period_s)
    slope, intercept = np.polyfit(k, stamps, 1)
    phase = np.mod(stamps - intercept, slope)
    candidates = np.unique(np.floor(phase * 1e6) / 1e6)     # 1 us apart is close enough
    mean_late = [np.mean(np.mod(phase - c, slope)) for c in candidates]
    start = candidates[int(np.argmin(mean_late))]
    lateness = np.mod(stamps - intercept - start, slope)
    ticks = np.round((stamps - lateness - stamps[0] + lateness[0]) / slope)
    skipped = int(np.sum(np.maximum(np.diff(ticks) - 1, 0)))
    return lateness, float(slope), skipped


def sleep_loop_lateness(period_s: float, seconds: float) -> np.ndarray:
    """Wake-up lateness (s) of a plain Python loop sleeping to each deadline."""
    n = max(1, int(seconds / period_s))
    late = np.empty(n)
    start = time.monotonic()
    for k in range(n):
        deadline = start + (k + 1) * period_s
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        late[k] = time.monotonic() - deadline
    return late


def loop_latency(period_s: float, seconds: float, work: Path, env: dict) -> dict:
    """Plant (real time) and controller at ``period_s``: lateness and echo figures."""
    substeps = max(1, math.ceil(period_s / 0.001 - 1e-9))
    values = {
        PLANT_NODE: TABLES[PLANT_NODE].resolve({"clock_mode": "realtime",
                                                "sample_period_s": period_s,
                                                "substeps": substeps,
                                                "initial_state": [0.0, 0.0, 0.0, 0.0]}),
        CONTROLLER_NODE: TABLES[CONTROLLER_NODE].resolve({"sample_period_s": period_s}),
    }
    work.mkdir(parents=True, exist_ok=True)
    params = work / f"bench_{period_s * 1e3:g}ms.yaml"
    write_params(values, params)
    group = ProcessGroup(env=env, log_dir=work / "logs")
    client = None
    try:
        for node, module in ((CONTROLLER_NODE, "furuta_control.controller_node"),
                             (PLANT_NODE, "furuta_sim.plant_node")):
            group.start(node, [sys.executable, "-m", module, "--ros-args", "--params-file",
                               str(params)])
        client = GraphClient("furuta_bench")
        states: list = []
        echoes: list = []
        client.node.create_subscription(
            JointState, topics.JOINT_STATES,
            lambda m: states.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9),
            CONTROL_QOS)

        def on_command(msg: Float64MultiArray) -> None:
            if len(msg.data) >= 2 and math.isfinite(msg.data[1]):
                now = client.node.get_clock().now().nanoseconds * 1e-9
                echoes.append(now - msg.data[1])
        client.node.create_subscription(Float64MultiArray, topics.COMMAND, on_command,
                                        CONTROL_QOS)
        client.wait_for(lambda: len(states) > 10 and len(echoes) > 10, 60.0,
                        "the plant and controller to run")
        states.clear()
        echoes.clear()
        client.spin_for(seconds)
    finally:
        if client is not None:
            client.close()
        group.stop()
    lateness, measured_period, skipped = grid_lateness(np.array(states), period_s)
    echo = np.array(echoes)
    out = {"period_s": period_s, "samples": int(lateness.size), **quantiles(lateness),
           "measured_period_s": measured_period, "skipped_ticks": skipped,
           "deadline_misses": int(np.sum(echo > period_s)),
           "echo_median_us": float(np.median(echo) * 1e6),
           "echo_p99_us": float(np.percentile(echo, 99) * 1e6)}
    return out


def lockstep_factor(sim_seconds: float, work: Path) -> dict:
    """Simulated seconds per wall second in lockstep (graph start-up excluded), and the
    same closed loop in process (no ROS) as the baseline."""
    from furuta_control.control_params import CONTROL_TABLE, config_from_values
    from furuta_control.controller import Controller
    from furuta_control.offline import run_closed_loop
    from furuta_sim.plant_params import PLANT_TABLE, plant_from_values

    from .runner import RunOptions, run_graph
    from .scenario import parse_scenario
    start = time.perf_counter()
    run_closed_loop(plant_from_values(PLANT_TABLE.resolve({})),
                    Controller(config_from_values(CONTROL_TABLE.resolve({}))), sim_seconds)
    offline = sim_seconds / (time.perf_counter() - start)
    scenario = parse_scenario({"name": "bench", "duration_s": sim_seconds, "phases": []})
    facts, _ = run_graph(RunOptions(scenario=scenario, run_dir=work / "lockstep.run",
                                    lockstep=True))
    return {"lockstep_realtime_factor": sim_seconds / facts["play_wall_s"],
            "lockstep_wall_s": facts["play_wall_s"], "in_process_realtime_factor": offline}
