"""``furuta bench``'s measurements: the real-time loop's latency and lockstep speed.

Latency, per sample period: the simulated plant runs in real time with the
controller for the given seconds, and keeps its own timing
(:mod:`furuta_common.loop_timing`: nothing else listens on the loop's
topics). For each sample:

* *lateness*: its stamp (the plant's timer callback, after the integration
  step) minus the latest point of the timer's grid at or before it
  (:func:`grid_lateness`), so a late wake-up or a slow step shows; median,
  p99, max; a callback more than a period late cannot be told from a later
  tick and counts from that one (the timer skips the ticks it missed:
  ``skipped_ticks``);
* *echo* (the hop): the command answering it (``data[1]`` is the state's
  stamp) arrived at the plant this long after the stamp: state out, through
  the controller, command back, on the plant's one clock; a *deadline miss*
  is a sample answered later than a period, or never;
* the tick's phases: the integration step, and the publish of the state.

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

from furuta_common.graph import GraphClient
from furuta_common.loop_timing import hop_figures, hop_parts
from furuta_common.processes import ProcessGroup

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
    """Plant (real time) and controller at ``period_s``: lateness, hop and the tick's phases.

    The plant keeps its own timing (its ``timing_log``,
    :mod:`furuta_common.loop_timing`): no third process listens on the loop's
    topics. The first seconds (start-up) are left out by the stamps.
    """
    substeps = max(1, math.ceil(period_s / 0.001 - 1e-9))
    work.mkdir(parents=True, exist_ok=True)
    timing = work / f"plant_timing_{period_s * 1e3:g}ms.npz"
    control_timing = work / f"controller_timing_{period_s * 1e3:g}ms.npz"
    for old in (timing, control_timing):
        old.unlink(missing_ok=True)
    values = {
        PLANT_NODE: TABLES[PLANT_NODE].resolve({"clock_mode": "realtime",
                                                "sample_period_s": period_s,
                                                "substeps": substeps,
                                                "timing_log": str(timing),
                                                "initial_state": [0.0, 0.0, 0.0, 0.0]}),
        CONTROLLER_NODE: TABLES[CONTROLLER_NODE].resolve({"sample_period_s": period_s,
                                                          "timing_log": str(control_timing)}),
    }
    params = work / f"bench_{period_s * 1e3:g}ms.yaml"
    write_params(values, params)
    group = _started(env, work, [
        (node, [sys.executable, "-m", module, "--ros-args", "--params-file", str(params)])
        for node, module in ((CONTROLLER_NODE, "furuta_control.controller_node"),
                             (PLANT_NODE, "furuta_sim.plant_node"))])
    since, until = _timed_window(group, [PLANT_NODE, CONTROLLER_NODE], seconds)
    for path in (timing, control_timing):
        if not path.exists():
            raise RuntimeError(f"no timing written ({path})")
    figures = hop_figures(timing, since_s=since, until_s=until)
    row = loop_figures(figures, period_s)
    parts = hop_parts(figures, hop_figures(control_timing, since_s=since, until_s=until))
    # a part of a sample never answered is NaN (no command came back)
    row["hop_parts_median_us"] = {
        name: float(np.nanmedian(v) * 1e6) if np.isfinite(v).any() else math.nan
        for name, v in parts.items()}
    return row


#: Seconds between the nodes' appearance and the measurement (discovery, first samples).
_WARM_UP_S = 3.0


def _started(env: dict, work: Path, commands: list[tuple[str, list[str]]]) -> ProcessGroup:
    """A process group with ``commands`` started; stopped again if one cannot start."""
    group = ProcessGroup(env=env, log_dir=work / "logs")
    try:
        for name, argv in commands:
            group.start(name, argv)
    except BaseException:
        group.stop()
        raise
    return group


def _timed_window(group: ProcessGroup, nodes: list[str], seconds: float) -> tuple[float, float]:
    """Wait for ``nodes``, warm up, then let them run ``seconds``: (since, until) on the
    wall clock (s), the window the figures are taken over; the group stopped after."""
    try:
        with GraphClient("furuta_bench") as client:
            client.wait_for_nodes(nodes, 60.0, unless=group.failed)
        for proc in group.failed():
            raise RuntimeError(f"{proc.name} exited: {proc.log_tail(5)}")
        time.sleep(_WARM_UP_S)
        since = time.time()
        time.sleep(seconds)
        return since, time.time()
    finally:
        group.stop()


def floor_latency(period_s: float, seconds: float, work: Path, env: dict) -> dict:
    """The echo floor at ``period_s`` (:mod:`furuta_bench.echo_floor`): the loop's two hops,
    same QoS and message types, nothing in between; its echo median and p99 (us)."""
    from furuta_bench.echo_params import ECHO_SOURCE_TABLE
    work.mkdir(parents=True, exist_ok=True)
    timing = work / f"floor_timing_{period_s * 1e3:g}ms.npz"
    timing.unlink(missing_ok=True)
    params = work / f"floor_{period_s * 1e3:g}ms.yaml"
    params.write_text(ECHO_SOURCE_TABLE.to_yaml(ECHO_SOURCE_TABLE.resolve(
        {"sample_period_s": period_s, "timing_log": str(timing)})))
    group = _started(env, work, [
        ("furuta_echo_reply", [sys.executable, "-c", _REPLY]),
        ("furuta_echo_source", [sys.executable, "-c", _SOURCE, "--ros-args", "--params-file",
                                str(params)])])
    since, until = _timed_window(group, ["furuta_echo_source", "furuta_echo_reply"], seconds)
    if not timing.exists():
        raise RuntimeError(f"the echo source wrote no timing ({timing})")
    hop = hop_figures(timing, since_s=since, until_s=until)["hop_s"]
    _, median_us, p99_us = _answered(hop, "the echo floor answered no state")
    return {"floor_echo_median_us": median_us, "floor_echo_p99_us": p99_us,
            "floor_unanswered": int(np.isnan(hop).sum())}


def _answered(hop: np.ndarray, none: str) -> tuple[np.ndarray, float, float]:
    """The answered samples' hops (s), their median and p99 (us); RuntimeError(``none``)
    if no sample was answered."""
    answered = hop[np.isfinite(hop)]
    if answered.size == 0:
        raise RuntimeError(none)
    return (answered, float(np.median(answered) * 1e6),
            float(np.percentile(answered, 99) * 1e6))


_SOURCE = "import sys; from furuta_bench.echo_floor import source_main; sys.exit(source_main())"
_REPLY = "import sys; from furuta_bench.echo_floor import reply_main; sys.exit(reply_main())"


def loop_figures(figures: dict, period_s: float) -> dict:
    """``furuta bench``'s row for one period from :func:`hop_figures`' arrays."""
    lateness, measured_period, skipped = grid_lateness(figures["stamps"], period_s)
    answered, median_us, p99_us = _answered(
        figures["hop_s"], "no command answered any sample: the controller did not run")
    out = {"period_s": period_s, "samples": int(lateness.size), **quantiles(lateness),
           "measured_period_s": measured_period, "skipped_ticks": skipped,
           # a sample answered late, or never, missed its deadline
           "deadline_misses": int(np.sum(answered > period_s)) + figures["unanswered"],
           "unanswered": figures["unanswered"],
           "echo_median_us": median_us, "echo_p99_us": p99_us,
           "step_median_us": float(np.median(figures["step_s"]) * 1e6),
           "publish_median_us": float(np.median(figures["publish_s"]) * 1e6)}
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
