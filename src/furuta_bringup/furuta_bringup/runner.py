"""``furuta run``'s engine: start the graph, play a scenario, stop everything.

The nodes run as separate processes with one merged parameter file written
into the run's folder. A scenario's parameter changes go through the nodes'
standard ``set_parameters_atomically`` services, as ``ros2 param set`` would.
In lockstep the plant is held (``/furuta/sim/hold_until``) at each event
time until the changes are applied, so they land on an exact sample and a
run is repeatable for its seed.
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import yaml
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from furuta_common import topics
from furuta_common.graph import GraphClient, GraphError
from furuta_common.params import ParamError, load_yaml_parameters
from furuta_common.processes import ProcessGroup
from furuta_common.qos import CLOCK_QOS, LATCHED_QOS, RECORD_QOS

from .output import CliError, progress
from .paths import params_dir
from .scenario import Scenario
from .recorder_params import TOPIC_TYPES
from .tables import TABLES

PLANT_NODE = "furuta_sim"
CONTROLLER_NODE = "furuta_controller"
ESTIMATOR_NODE = "furuta_friction"
RECORDER_NODE = "furuta_recorder"
_NODE_MODULES = {PLANT_NODE: "furuta_sim.plant_node",
                 CONTROLLER_NODE: "furuta_control.controller_node",
                 ESTIMATOR_NODE: "furuta_friction.estimator_node"}
_RECORDER_MODULE = "furuta_bringup.recorder_node"


@dataclass
class RunOptions:
    """What ``furuta run`` was asked for."""

    scenario: Scenario
    run_dir: Path
    param_files: list[str] = field(default_factory=list)
    sets: list[str] = field(default_factory=list)
    seed: int = 0
    lockstep: bool = True
    bag_path: Optional[Path] = None          # record the run here (None: no bag)
    record_topics: Optional[list[str]] = None  # None: every recordable topic


def parse_set(text: str) -> tuple[str, str, Any]:
    """``NODE.PARAM=VALUE`` to (node, param, value); the value is read as YAML."""
    key, sep, raw = text.partition("=")
    node, dot, param = key.partition(".")
    if not (sep and dot and node and param):
        raise CliError(f"--set {text!r}: expected NODE.PARAM=VALUE")
    if node not in TABLES:
        raise CliError(f"--set {text!r}: unknown node {node!r} (known: {', '.join(TABLES)})")
    return node, param, yaml.safe_load(raw)


def node_values(options: RunOptions) -> dict[str, dict[str, Any]]:
    """Every node's checked start-up values: defaults, scenario files, user files, --set."""
    base = params_dir()
    sets: dict[str, dict[str, Any]] = {}
    for text in options.sets:
        node, param, value = parse_set(text)
        sets.setdefault(node, {})[param] = value
    run_specific = {PLANT_NODE: {"clock_mode": "lockstep" if options.lockstep else "realtime",
                                 "start_held": options.lockstep, "seed": options.seed}}
    result = {}
    for node in _NODE_MODULES:
        files = [base / f"{node}.yaml"] + [base / f for f in options.scenario.params] \
            + [Path(f) for f in options.param_files]
        try:
            values = load_yaml_parameters(files, node)
            values.update(sets.get(node, {}))
            values.update(run_specific.get(node, {}))
            result[node] = TABLES[node].resolve(values)
        except ParamError as exc:
            raise CliError(f"{node}: {exc}") from None
    return result


def write_params(values: dict[str, dict[str, Any]], path: Path) -> None:
    """One parameter file with every node's values (what the run started with)."""
    text = "\n".join(TABLES[node].to_yaml(v) for node, v in values.items())
    path.write_text(text)


def run_graph(options: RunOptions) -> tuple[dict, dict[str, dict[str, Any]]]:
    """Start the graph, play the scenario, stop it.

    Returns facts of the run (wall time, real-time factor, parameter file)
    and every node's start-up parameter values; the signals are in the bag
    (``options.bag_path``), read with :func:`furuta_bringup.analysis.signals_from_bag`.
    """
    options.run_dir.mkdir(parents=True, exist_ok=True)
    values = node_values(options)
    params_file = options.run_dir / "params.yaml"
    write_params(values, params_file)
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    group = ProcessGroup(env=env, log_dir=options.run_dir / "logs")
    client: Optional[GraphClient] = None
    wall_start = time.monotonic()
    try:
        if options.bag_path is not None:
            _start_recorder(group, options, values, params_file)
        for node, module in _NODE_MODULES.items():
            argv = [sys.executable, "-m", module, "--ros-args", "--params-file", str(params_file)]
            if options.lockstep and node != PLANT_NODE:
                argv += ["-p", "use_sim_time:=true"]
            group.start(node, argv)
        client = GraphClient("furuta_run", use_sim_time=options.lockstep)
        collected = _Collector(client)
        _wait_for_graph(client, group, recording=options.bag_path is not None
                        and (options.record_topics is None
                             or topics.JOINT_STATES in options.record_topics))
        progress(f"furuta run: graph up ({'lockstep' if options.lockstep else 'real time'}), "
                 f"playing {options.scenario.name} for {options.scenario.duration_s} s")
        _play(client, group, collected, options)
        wall = time.monotonic() - wall_start
        if options.bag_path is not None:
            _drain_recorder(client, group, collected)
    except GraphError as exc:
        raise CliError(f"{exc}{_logs(group)}") from None
    finally:
        if client is not None:
            client.close()
        # The recorder last, with time to close and merge its bag.
        group.stop(names=[n for n in _NODE_MODULES])
        group.stop(grace_s=60.0)
    facts = {"wall_time_s": wall,
             "realtime_factor": options.scenario.duration_s / wall if wall > 0 else None,
             "params_file": str(params_file)}
    return facts, values


def _drain_recorder(client: GraphClient, group: ProcessGroup, collected: "_Collector") -> None:
    """Wait until the recorder has written what the (held) graph published."""
    progress("furuta run: waiting for the recorder to catch up")
    last = [-1.0, time.monotonic()]

    def drained() -> bool:
        if group.failed():
            raise GraphError("the recorder exited before the end")
        if not collected.recorder:
            return False
        count = collected.recorder[-1].data[1]     # joint states: the rest may go on (watchdog)
        if count != last[0]:
            last[:] = [count, time.monotonic()]
        return time.monotonic() - last[1] > 1.0
    client.wait_for(drained, 600.0, "the recorder to write the run")


def _logs(group: ProcessGroup) -> str:
    dead = group.failed()
    if not dead:
        return ""
    tails = "; ".join(f"{p.name} exited ({p.popen.returncode}): "
                      f"{(p.log_tail(3) or '').splitlines()[-1:] }" for p in dead)
    return f" [{tails}]"


class _Collector:
    """What the player needs to follow the run: the clock and the recorder's progress.

    The run's signals come from its bag; the player does not collect them too
    (it would compete with the lockstep graph for the CPU).
    """

    def __init__(self, client: GraphClient) -> None:
        self.recorder = client.collect(Float64MultiArray, topics.RECORDER_STATUS, RECORD_QOS)
        self.clock_ns = -1
        client.node.create_subscription(Clock, "/clock", self._on_clock, CLOCK_QOS)

    def _on_clock(self, msg: Clock) -> None:
        self.clock_ns = max(self.clock_ns, msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)


def _start_recorder(group: ProcessGroup, options: RunOptions, values: dict,
                    params_file: Path) -> None:
    """The recorder first, so that it has subscribed before the first sample."""
    from . import __version__
    record = options.record_topics or list(TOPIC_TYPES)
    meta = {"scenario": yaml.safe_dump(options.scenario.doc, sort_keys=False),
            "params": params_file.read_text(), "seed": str(options.seed),
            "clock": "lockstep" if options.lockstep else "realtime", "plant": "sim",
            "furuta_version": __version__, "topics": ",".join(record),
            "param_files": yaml.safe_dump(
                [str(params_dir() / f"{node}.yaml") for node in _NODE_MODULES]
                + [str(params_dir() / f) for f in options.scenario.params]
                + [str(Path(f).resolve()) for f in options.param_files]),
            "sets": yaml.safe_dump(list(options.sets))}
    meta_file = options.run_dir / "bag_metadata.yaml"
    meta_file.write_text(yaml.safe_dump(meta, sort_keys=False))
    argv = [sys.executable, "-m", _RECORDER_MODULE, "--ros-args",
            "-p", f"bag_path:={options.bag_path}", "-p", f"topics:={','.join(record)}",
            "-p", f"metadata_file:={meta_file}"]
    if options.lockstep:
        argv += ["-p", "use_sim_time:=true"]
    group.start(RECORDER_NODE, argv)


def _wait_for_graph(client: GraphClient, group: ProcessGroup, recording: bool = False) -> None:
    def ready() -> bool:
        if group.failed():
            raise GraphError("a node exited at start")
        node = client.node
        # controller and estimator (and the recorder) take the state
        return (node.count_subscribers(topics.JOINT_STATES) >= 2 + int(recording)
                and node.count_publishers(topics.COMMAND) >= 1
                and node.count_subscribers(topics.COMMAND) >= 2
                and node.count_subscribers(topics.FRICTION_ESTIMATE) >= 1)
    client.wait_for_nodes(list(_NODE_MODULES) + ([RECORDER_NODE] if recording else []),
                          timeout_s=60.0)
    client.wait_for(ready, 60.0, "the nodes' topics to connect")


def _apply(client: GraphClient, scenario: Scenario, t: float) -> None:
    for node, changes in scenario.changes_at(t).items():
        ok, reason = client.set_parameters(node, changes, atomically=True)
        if not ok:
            raise GraphError(f"at t = {t} s {node} refused {changes}: {reason}")
        progress(f"  t = {t:6.2f} s  {node}: " + ", ".join(f"{k}={v}" for k, v in changes.items()))
    for service in scenario.calls_at(t):
        response = client.call(Trigger, service)
        if not response.success:
            raise GraphError(f"at t = {t} s {service} failed: {response.message}")
        progress(f"  t = {t:6.2f} s  called {service}")


def _play(client: GraphClient, group: ProcessGroup, collected: _Collector,
          options: RunOptions) -> None:
    scenario = options.scenario
    marks = sorted(set(scenario.event_times()) | {scenario.duration_s})
    if options.lockstep:
        hold = client.publisher(Float64, topics.SIM_HOLD_UNTIL, LATCHED_QOS)
        for t in marks:
            hold.publish(Float64(data=t))
            target_ns = int(round(t * 1e9)) - 1000

            def reached(target_ns=target_ns) -> bool:
                if group.failed():
                    raise GraphError("a node exited during the run")
                return collected.clock_ns >= target_ns
            client.wait_for(reached, 60.0 + 20.0 * t, f"simulated time {t} s")
            _apply(client, scenario, t)
    else:
        start = time.monotonic()
        for t in marks:
            client.wait_for(lambda t=t: time.monotonic() - start >= t, t + 60.0, f"t = {t} s")
            if group.failed():
                raise GraphError("a node exited during the run")
            _apply(client, scenario, t)
