"""``furuta run``'s engine: start the graph, play a scenario, stop everything.

The nodes run as separate processes with one merged parameter file written
into the run's folder. A scenario's parameter changes go through the nodes'
standard ``set_parameters_atomically`` services, as ``ros2 param set`` would.
In lockstep the plant is held (``/furuta/sim/hold_until``) at each event
time until the changes are applied, so they land on an exact sample and a
run is repeatable for its seed.

Safety of a run. Every process discovers on this host only unless the
``furuta`` command was told otherwise (``furuta_common.processes``). The
runner watches its processes at every step of every wait: a node that dies
or is stopped ends the run at once, with its name, exit code and last log
line. However the run ends (its end, an error, Ctrl-C, SIGTERM), the nodes
are stopped in order: the plant or driver first (the driver sends zero to
the motor as it stops), then the controller and estimator, then the device
emulator, and the recorder last, with time to merge its bag; signals that
come meanwhile do not cut that short.
"""
from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Optional

import yaml
from rosgraph_msgs.msg import Clock
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.publisher import Publisher
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from furuta_common import topics
from furuta_common.graph import GraphClient, GraphError
from furuta_common.params import ParamError, load_yaml_parameters
from furuta_common.processes import ProcessGroup
from furuta_common.qos import CLOCK_QOS, LATCHED_QOS, RECORD_QOS
from furuta_common.console import progress
from furuta_common.yaml_numbers import load_yaml
from furuta_recorder.recorder_params import TOPIC_TYPES

from .errors import RunError
from .paths import params_dir
from .scenario import Scenario
from .tables import TABLES

PLANT_NODE = "furuta_sim"
DRIVER_NODE = "furuta_driver"
CONTROLLER_NODE = "furuta_controller"
ESTIMATOR_NODE = "furuta_friction"
RECORDER_NODE = "furuta_recorder"
EMULATOR = "furuta_device_emulator"
_NODE_MODULES = {PLANT_NODE: "furuta_sim.plant_node",
                 DRIVER_NODE: "furuta_driver.driver_node",
                 CONTROLLER_NODE: "furuta_control.controller_node",
                 ESTIMATOR_NODE: "furuta_friction.estimator_node"}
_RECORDER_MODULE = "furuta_recorder.recorder_node"
_EMULATOR_MODULE = "furuta_driver.emulator"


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
    plant: str = "sim"                       # "sim" or "driver"
    device: Optional[str] = None             # driver: the rig's port (None: the emulator)

    @property
    def plant_node(self) -> str:
        """The node that publishes the state: the simulated plant or the driver."""
        return DRIVER_NODE if self.plant == "driver" else PLANT_NODE

    @property
    def nodes(self) -> list[str]:
        """The nodes this run starts (the recorder aside)."""
        return [self.plant_node, CONTROLLER_NODE, ESTIMATOR_NODE]

    @property
    def records_states(self) -> bool:
        """A bag is recorded and it holds the state topic."""
        return self.bag_path is not None and (self.record_topics is None
                                              or topics.JOINT_STATES in self.record_topics)

    @property
    def device_path(self) -> str:
        """The port the driver opens: the user's, or the emulator's pty link."""
        return self.device or str(self.run_dir / "device")


def parse_set(text: str) -> tuple[str, str, Any]:
    """``NODE.PARAM=VALUE`` to (node, param, value); the value is read as YAML."""
    key, sep, raw = text.partition("=")
    node, dot, param = key.partition(".")
    if not (sep and dot and node and param):
        raise RunError(f"--set {text!r}: expected NODE.PARAM=VALUE")
    if node not in TABLES:
        raise RunError(f"--set {text!r}: unknown node {node!r} (known: {', '.join(TABLES)})")
    return node, param, load_yaml(raw)


def node_values(options: RunOptions) -> dict[str, dict[str, Any]]:
    """Every node's checked start-up values: defaults, scenario files, user files, --set."""
    base = params_dir()
    sets: dict[str, dict[str, Any]] = {}
    for text in options.sets:
        node, param, value = parse_set(text)
        sets.setdefault(node, {})[param] = value
    run_specific = {PLANT_NODE: {"clock_mode": "lockstep" if options.lockstep else "realtime",
                                 "start_held": True, "seed": options.seed},
                    DRIVER_NODE: {"device": options.device_path}}
    _check_run_specific(options, sets, run_specific)
    result = {}
    # The plant's values are resolved for a driver run too: the emulator runs on them.
    for node in [PLANT_NODE] + options.nodes[1:] + ([DRIVER_NODE] if options.plant == "driver"
                                                    else []):
        files = [base / f"{node}.yaml"] + [base / f for f in options.scenario.params] \
            + [Path(f) for f in options.param_files]
        try:
            values = load_yaml_parameters(files, node)
            values.update(sets.get(node, {}))
            values.update(run_specific.get(node, {}))
            result[node] = TABLES[node].resolve(values)
        except ParamError as exc:
            raise RunError(f"{node}: {exc}") from None
    return result


#: What furuta run decides itself, and the option that says it.
_RUN_SPECIFIC_OPTIONS = {"clock_mode": "use --lockstep or --realtime", "seed": "use --seed",
                         "start_held": "the plant is always held until the scenario's start",
                         "device": "use --device"}


def _check_run_specific(options: RunOptions, sets: dict, run_specific: dict) -> None:
    """--set of what the run decides itself is an error; a user file's is a warning."""
    for node, forced in run_specific.items():
        for name, value in forced.items():
            asked = sets.get(node, {})
            if name in asked and asked[name] != value:
                text = next((t for t in options.sets if t.startswith(f"{node}.{name}=")),
                            f"{node}.{name}={asked[name]}")
                raise RunError(f"--set {text}: furuta run sets {name} itself ({value}); "
                               f"{_RUN_SPECIFIC_OPTIONS[name]}")
        try:
            from_files = load_yaml_parameters([Path(f) for f in options.param_files], node)
        except ParamError as exc:
            raise RunError(f"{node}: {exc}") from None
        for name, value in forced.items():
            if name in from_files and from_files[name] != value:
                progress(f"furuta run: warning: a --params file sets {node}.{name}="
                         f"{from_files[name]}; this run uses {value} "
                         f"({_RUN_SPECIFIC_OPTIONS[name]})")


def write_params(values: dict[str, dict[str, Any]], path: Path) -> None:
    """One parameter file with every node's values (what the run started with)."""
    text = "\n".join(TABLES[node].to_yaml(v) for node, v in values.items())
    path.write_text(text)


def run_graph(options: RunOptions) -> tuple[dict, dict[str, dict[str, Any]]]:
    """Start the graph, play the scenario, stop it.

    Returns facts of the run (wall time, real-time factor, parameter file)
    and every node's start-up parameter values; the signals are in the bag
    (``options.bag_path``), read with :func:`furuta_analysis.analyze.signals_from_bag`.
    """
    values = node_values(options)            # refusals before anything is made
    options.run_dir.mkdir(parents=True, exist_ok=True)
    params_file = options.run_dir / "params.yaml"
    write_params(values, params_file)
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    group = ProcessGroup(env=env, log_dir=options.run_dir / "logs")
    client: Optional[GraphClient] = None
    wall_start = time.monotonic()
    watch = _Watch(group)
    try:
        if options.bag_path is not None:
            _start_recorder(group, options, values, params_file)
        if options.plant == "driver" and options.device is None:
            _start_emulator(group, options, params_file)
        for node in options.nodes:
            argv = [sys.executable, "-m", _NODE_MODULES[node], "--ros-args", "--params-file",
                    str(params_file)]
            if options.lockstep and node != PLANT_NODE:
                argv += ["-p", "use_sim_time:=true"]
            group.start(node, argv)
        client = GraphClient("furuta_run", use_sim_time=options.lockstep)
        client.watch = watch
        collected = _Collector(client)
        if options.plant == "driver":
            client.wait_for_nodes([DRIVER_NODE], timeout_s=60.0)
            _driver_transition(client, Transition.TRANSITION_CONFIGURE, "configure")
        # Made before the graph is awaited, so that the wait covers its match too.
        hold = client.publisher(Float64, topics.SIM_HOLD_UNTIL, LATCHED_QOS)
        _wait_for_graph(client, group, options.nodes, recording=options.records_states,
                        hold=hold if PLANT_NODE in options.nodes else None)
        if not options.lockstep:
            # The t = 0 events land before the first state does: a state answered in the
            # controller's default mode would be a swing-up command on a rig running
            # identify (found in CI: states answered in SWING_UP at the start of identify).
            _apply(client, options.scenario, 0.0, options.nodes)
        if options.plant == "driver":
            # Active (states out, motor driven) only now, so the run starts at t = 0.
            _driver_transition(client, Transition.TRANSITION_ACTIVATE, "activate")
        progress(f"furuta run: graph up ({'lockstep' if options.lockstep else 'real time'}), "
                 f"playing {options.scenario.name} for {options.scenario.duration_s} s")
        play_start = time.monotonic()
        _play(client, hold, collected, options)
        wall = time.monotonic() - wall_start
        play_wall = time.monotonic() - play_start
        if options.bag_path is not None:
            if not options.lockstep:
                # In real time the plant (or the rig) streams on: stop the sources
                # first, so that the recorder's count comes to rest.
                client.watch = None
                with _shielded():
                    _zero_driver(client, options)
                    _stop_sources(group, options)
            client.watch = None         # the recorder is watched by the drain itself
            _drain_recorder(client, group, collected, _expected_states(options, values))
    except GraphError as exc:
        raise RunError(f"{exc}{_logs(group, exc)}") from None
    finally:
        with _shielded():
            if client is not None:
                client.watch = None
                _zero_driver(client, options)
                client.close()
            # The recorder last, with time to close and merge its bag.
            _stop_sources(group, options)
            group.stop(grace_s=60.0)
    facts = {"wall_time_s": wall, "play_wall_s": play_wall,
             "realtime_factor": options.scenario.duration_s / wall if wall > 0 else None,
             "params_file": str(params_file)}
    return facts, values


def _stop_sources(group: ProcessGroup, options: RunOptions) -> None:
    """The plant or driver first (the driver sends zero as it stops), the other nodes,
    then the emulator."""
    group.stop(names=[options.plant_node])
    group.stop(names=[n for n in options.nodes if n != options.plant_node])
    group.stop(names=[EMULATOR])


def _zero_driver(client: GraphClient, options: RunOptions) -> None:
    """A driver run: deactivate the driver (zero to the motor, reported) before anything stops."""
    if options.plant != "driver":
        return
    try:
        _driver_transition(client, Transition.TRANSITION_DEACTIVATE, "deactivate",
                           timeout_s=2.0)
    except GraphError:
        pass            # not active, or gone: its stop sends zero all the same


@contextmanager
def _shielded() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP do not cut the stopping short; one that came is
    honoured after it (KeyboardInterrupt), unless the stop was already on its way
    out with an exception. Signals the process ignores (``nohup``) stay ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[int] = []

    def note(signum, frame):
        came.append(signum)
        progress(f"furuta run: {signal.Signals(signum).name} while stopping the graph; "
                 "finishing the stop first (zero out, nodes down, bag merged)")
    previous = {sig: signal.signal(sig, note)
                for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
                if signal.getsignal(sig) != signal.SIG_IGN}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if came:
        raise KeyboardInterrupt


class _Watch:
    """Raises GraphError, naming it, when a process of the run has died or is stopped."""

    def __init__(self, group: ProcessGroup, period_s: float = 0.05) -> None:
        self.group = group
        self.period_s = period_s
        self._next = 0.0

    def __call__(self) -> None:
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self.period_s
        for proc in self.group.processes:
            if not proc.running:
                last = (proc.log_tail(1) or "").strip()
                raise GraphError(f"{proc.name} exited with code {proc.popen.returncode} during "
                                 f"the run" + (f": {last}" if last else ""))
            if proc.stopped:
                raise GraphError(f"{proc.name} is stopped (SIGSTOP or a debugger) and answers "
                                 "nothing: the run cannot go on")


def _expected_states(options: RunOptions, values: dict) -> Optional[int]:
    """How many state samples a lockstep plant published (None: not known).

    It publishes sample k at t = k h for every t before the last hold, the
    scenario's end; the recorder must have them all before it is stopped.
    """
    if not options.lockstep or options.plant != "sim" or not options.records_states:
        return None
    h = float(values[PLANT_NODE]["sample_period_s"])
    return int(math.ceil((options.scenario.duration_s - 1e-6) / h))


#: Real time, or a count not reached: the recorder is done when its count has
#: stood this long (s, wall). A loaded machine can stall a process for a second.
_RECORDER_QUIET_S = 3.0


def _drain_recorder(client: GraphClient, group: ProcessGroup, collected: "_Collector",
                    expected: Optional[int]) -> None:
    """Wait until the recorder has written what the (held or stopped) graph published.

    With ``expected`` (lockstep) it waits for that many state samples; it
    gives up, with a warning, only if the count stands still for
    ``_RECORDER_QUIET_S``. Without, that quiet spell is the end.
    """
    progress("furuta run: waiting for the recorder to catch up")
    last = [-1.0, time.monotonic()]

    def drained() -> bool:
        if any(p.name == RECORDER_NODE for p in group.failed()):
            raise GraphError("the recorder exited before the end")
        if not collected.recorder:
            return False
        count = collected.recorder[-1].data[1]     # joint states: the rest may go on (watchdog)
        if expected is not None and count >= expected:
            return True
        if count != last[0]:
            last[:] = [count, time.monotonic()]
        return time.monotonic() - last[1] > _RECORDER_QUIET_S
    client.wait_for(drained, 600.0, "the recorder to write the run")
    count = int(collected.recorder[-1].data[1])
    if expected is not None and count < expected:
        progress(f"furuta run: warning: the recorder wrote {count} of the {expected} "
                 f"state samples the plant published")


def _logs(group: ProcessGroup, error: Exception) -> str:
    """The dead processes' last log lines, for those the error does not name already."""
    dead = [p for p in group.failed() if p.name not in str(error)]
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
            "clock": "lockstep" if options.lockstep else "realtime", "plant": options.plant,
            "device": options.device or ("emulator" if options.plant == "driver" else ""),
            "furuta_version": __version__, "topics": ",".join(record),
            "param_files": yaml.safe_dump(
                [str(params_dir() / f"{node}.yaml") for node in options.nodes]
                + [str(params_dir() / f) for f in options.scenario.params]
                + [str(Path(f).resolve()) for f in options.param_files]),
            "sets": yaml.safe_dump(list(options.sets))}
    meta_file = options.run_dir / "bag_metadata.yaml"
    meta_file.write_text(yaml.safe_dump(meta, sort_keys=False))
    group.start(RECORDER_NODE, recorder_argv(options.bag_path, record, meta_file,
                                             use_sim_time=options.lockstep))


def recorder_argv(bag_path: Path, record: list[str], meta_file: Path, *,
                  use_sim_time: bool = False) -> list[str]:
    """The recorder node's command line: ``record`` into ``bag_path``, with ``meta_file``."""
    argv = [sys.executable, "-m", _RECORDER_MODULE, "--ros-args",
            "-p", f"bag_path:={bag_path}", "-p", f"topics:={','.join(record)}",
            "-p", f"metadata_file:={meta_file}"]
    if use_sim_time:
        argv += ["-p", "use_sim_time:=true"]
    return argv


def _mark_scenario_start(options: RunOptions, now_ns: int) -> None:
    """Real time: tell the recorder when the scenario's t = 0 is on the stamps' clock.

    Stamps are wall time then; analysis subtracts this so phases line up. The
    recorder re-reads its metadata file and stores the key in the bag.
    """
    meta_file = options.run_dir / "bag_metadata.yaml"
    if options.bag_path is None or not meta_file.exists():
        return
    mark_scenario_start(meta_file, now_ns)


def mark_scenario_start(meta_file: Path, now_ns: int) -> None:
    """Store the scenario's t = 0 (``now_ns``, on the stamps' clock) in a bag's metadata file."""
    meta = yaml.safe_load(meta_file.read_text()) or {}
    meta["scenario_start_s"] = f"{now_ns * 1e-9:.9f}"
    tmp = meta_file.with_suffix(".tmp")
    tmp.write_text(yaml.safe_dump(meta, sort_keys=False))
    tmp.replace(meta_file)


def _start_emulator(group: ProcessGroup, options: RunOptions, params_file: Path) -> None:
    """The device emulator on a pty linked at the driver's device path, on the run's plant."""
    link = Path(options.device_path)
    group.start(EMULATOR, [sys.executable, "-m", _EMULATOR_MODULE, "--link", str(link),
                           "--params", str(params_file), "--calibration", str(params_file),
                           "--seed", str(options.seed)])
    deadline = time.monotonic() + 30.0
    while not link.is_symlink():
        if group.failed() or time.monotonic() > deadline:
            raise GraphError(f"the device emulator did not make {link}")
        time.sleep(0.05)


def _driver_transition(client: GraphClient, transition: int, name: str,
                       timeout_s: float = 30.0) -> None:
    """One lifecycle transition of the driver (configure: open and handshake)."""
    request = ChangeState.Request()
    request.transition.id = transition
    response = client.call(ChangeState, f"/{DRIVER_NODE}/change_state", request,
                           timeout_s=timeout_s)
    if not response.success:
        raise GraphError(f"the driver refused to {name} (see its log)")
    progress(f"furuta run: driver {name}d")


def _wait_for_graph(client: GraphClient, group: ProcessGroup, nodes: list[str],
                    recording: bool = False, hold: Optional[Publisher] = None) -> None:
    """Wait until every node is up and its topics are connected; with ``hold`` (the
    simulated plant's hold publisher), until the plant has matched it too: a release
    sent before the match arrives only when discovery ends (0.5 s seen under load),
    and t = 0 would be stamped that much before the plant moves."""
    def ready() -> bool:
        if group.failed():
            raise GraphError("a node exited at start")
        node = client.node
        # controller and estimator (and the recorder) take the state
        return (node.count_subscribers(topics.JOINT_STATES) >= 2 + int(recording)
                and node.count_publishers(topics.COMMAND) >= 1
                and node.count_subscribers(topics.COMMAND) >= 2
                and node.count_subscribers(topics.FRICTION_ESTIMATE) >= 1
                and (hold is None or hold.get_subscription_count() > 0))
    client.wait_for_nodes(list(nodes) + ([RECORDER_NODE] if recording else []),
                          timeout_s=60.0)
    client.wait_for(ready, 60.0, "the nodes' topics to connect")


def _apply(client: GraphClient, scenario: Scenario, t: float, nodes: list[str]) -> None:
    for node, changes in scenario.changes_at(t).items():
        if node not in nodes:
            # A real rig's physics cannot be set: the scenario's plant changes are skipped.
            progress(f"  t = {t:6.2f} s  warning: {node} is not in this graph; skipped {changes}")
            continue
        ok, reason = client.set_parameters(node, changes, atomically=True)
        if not ok:
            raise GraphError(f"at t = {t} s {node} refused {changes}: {reason}")
        progress(f"  t = {t:6.2f} s  {node}: " + ", ".join(f"{k}={v}" for k, v in changes.items()))
    for service in scenario.calls_at(t):
        if service.strip("/").split("/")[0] not in nodes:
            progress(f"  t = {t:6.2f} s  warning: {service}: no such node in this graph; skipped")
            continue
        response = client.call(Trigger, service)
        if not response.success:
            raise GraphError(f"at t = {t} s {service} failed: {response.message}")
        progress(f"  t = {t:6.2f} s  called {service}")


def _play(client: GraphClient, hold: Publisher, collected: _Collector,
          options: RunOptions) -> None:
    scenario = options.scenario
    marks = sorted(set(scenario.event_times()) | {scenario.duration_s})
    # The simulated plant starts held: in lockstep it is released up to each
    # event in turn, in real time once, at t = 0 (a rig's driver is activated).
    if options.lockstep:
        for t in marks:
            hold.publish(Float64(data=t))
            target_ns = int(round(t * 1e9)) - 1000

            def reached(target_ns=target_ns) -> bool:
                return collected.clock_ns >= target_ns
            client.wait_for(reached, 60.0 + 20.0 * t, f"simulated time {t} s")
            _apply(client, scenario, t, options.nodes)
    else:
        start = time.monotonic()
        _mark_scenario_start(options, client.node.get_clock().now().nanoseconds)
        hold.publish(Float64(data=math.inf))
        for t in (m for m in marks if m > 0.0):        # t = 0's events: before the start
            client.wait_for(lambda t=t: time.monotonic() - start >= t, t + 60.0, f"t = {t} s")
            _apply(client, scenario, t, options.nodes)
