"""A graph that runs until it is stopped, and what an operator does on it.

``furuta dashboard`` starts one (:class:`LiveGraph`: the simulated plant in
real time, or the driver, with the controller and the estimator) and the
dashboard node records named bags on it (:func:`start_recorder`) and plays
the built-in scenarios on it (:func:`play_live`) as ``furuta run`` plays them
on a graph of its own: the same parameter changes through the same
standard services, the same bag metadata, so ``furuta analyze``, ``report``
and ``gap`` read a live bag as they read a run's.
"""
from __future__ import annotations

import math
import os
import sys
import threading
import time
from pathlib import Path
from typing import Callable, Optional, Sequence

import yaml
from lifecycle_msgs.msg import Transition
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from furuta_common import topics
from furuta_common.graph import GraphClient, GraphError
from furuta_common.processes import ProcessGroup
from furuta_common.qos import LATCHED_QOS, RECORD_QOS
from furuta_common.scenario import Scenario
from furuta_recorder.recorder_params import TOPIC_TYPES

from .errors import RunError
from .runner import (_NODE_MODULES, CONTROLLER_NODE, DRIVER_NODE, ESTIMATOR_NODE,
                     PLANT_NODE, RunOptions, _apply, _driver_transition, _start_emulator,
                     _stop_sources, _wait_for_graph, _zero_driver, mark_scenario_start,
                     node_values, recorder_argv, write_params)
from .tables import TABLES

#: The live graph's start: the seed-like plant (as ``balance``), no end, no events.
LIVE_SCENARIO = Scenario(name="live", duration_s=math.inf, params=("seed_like_plant.yaml",),
                         description="A graph that runs until it is stopped.")


class LiveGraph:
    """The plant (or driver), controller and estimator in real time, until :meth:`stop`.

    Parameters
    ----------
    run_dir : Path
        Where the start-up parameters and the nodes' logs go.
    plant : {"sim", "driver"}, keyword-only
    device : str, optional, keyword-only
        The driver's port (None: the device emulator).
    param_files, sets, seed : keyword-only
        As ``furuta run``'s ``--params``, ``--set``, ``--seed``.
    """

    def __init__(self, run_dir: Path, *, plant: str = "sim", device: Optional[str] = None,
                 param_files: Sequence[str] = (), sets: Sequence[str] = (),
                 seed: int = 0) -> None:
        self.options = RunOptions(scenario=LIVE_SCENARIO, run_dir=Path(run_dir),
                                  param_files=list(param_files), sets=list(sets), seed=seed,
                                  lockstep=False, plant=plant, device=device)
        self.values = node_values(self.options)          # refusals before anything starts
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        self.group = ProcessGroup(env=env, log_dir=self.options.run_dir / "logs")
        self.client: Optional[GraphClient] = None

    @property
    def nodes(self) -> list[str]:
        """The nodes of the graph (plant or driver, controller, estimator)."""
        return self.options.nodes

    def start(self) -> None:
        """Start the nodes, release the plant; :class:`RunError` if the graph does not come up."""
        options = self.options
        options.run_dir.mkdir(parents=True, exist_ok=True)
        params_file = options.run_dir / "params.yaml"
        write_params(self.values, params_file)
        try:
            if options.plant == "driver" and options.device is None:
                _start_emulator(self.group, options, params_file)
            for node in options.nodes:
                self.group.start(node, [sys.executable, "-m", _NODE_MODULES[node],
                                        "--ros-args", "--params-file", str(params_file)])
            self.client = GraphClient("_furuta_live")
            if options.plant == "driver":
                self.client.wait_for_nodes([DRIVER_NODE], timeout_s=60.0)
                _driver_transition(self.client, Transition.TRANSITION_CONFIGURE, "configure")
            hold = self.client.publisher(Float64, topics.SIM_HOLD_UNTIL, LATCHED_QOS)
            _wait_for_graph(self.client, self.group, options.nodes,
                            hold=hold if PLANT_NODE in options.nodes else None)
            if options.plant == "driver":
                _driver_transition(self.client, Transition.TRANSITION_ACTIVATE, "activate")
            hold.publish(Float64(data=math.inf))
            self.client.spin_for(0.2)      # the latched release on its way
        except GraphError as exc:
            self.stop()
            raise RunError(str(exc)) from None

    def failed(self) -> list[str]:
        """The names of the graph's processes that have exited."""
        return [p.name for p in self.group.failed()]

    def stop(self) -> None:
        """Zero the driver, stop the plant first, then the rest."""
        if self.client is not None:
            _zero_driver(self.client, self.options)
            self.client.close()
            self.client = None
        _stop_sources(self.group, self.options)
        self.group.stop()


def current_parameters(client: GraphClient, nodes: Sequence[str]) -> str:
    """Every node's values now, as one parameter file (what a live bag started with)."""
    parts = []
    for node in nodes:
        values = client.get_parameters(node, [spec.name for spec in TABLES[node]])
        parts.append(TABLES[node].to_yaml(TABLES[node].resolve(values)))
    return "\n".join(parts)


def start_recorder(group: ProcessGroup, client: GraphClient, bag_path: Path, nodes: Sequence[str],
                   *, scenario: Optional[Scenario] = None, plant: str = "sim",
                   name: str = "furuta_recorder") -> Path:
    """Start recording every topic to ``bag_path`` as process ``name``; the metadata file.

    The bag's metadata holds the nodes' parameters at its start (read from
    the nodes), the scenario if one is played (else the live graph's),
    ``clock: realtime`` and the start of the recording as ``scenario_start_s``
    until :func:`play_live` moves it to the scenario's t = 0.

    Raises
    ------
    RunError
        If ``bag_path`` exists, or the recorder does not come up within 30 s.
    """
    from . import __version__
    bag_path = Path(bag_path)
    if bag_path.exists():
        raise RunError(f"{bag_path} exists already; a bag is never overwritten")
    run_dir = bag_path.parent / (bag_path.name + ".run")
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        params = current_parameters(client, nodes)
    except GraphError as exc:
        raise RunError(f"reading the nodes' parameters: {exc}") from None
    (run_dir / "params.yaml").write_text(params)
    shown = scenario or LIVE_SCENARIO
    meta = {"scenario": yaml.safe_dump(shown.doc or {"name": shown.name,
                                                     "description": shown.description},
                                       sort_keys=False),
            "params": params, "seed": "", "clock": "realtime", "plant": plant,
            "furuta_version": __version__, "topics": ",".join(TOPIC_TYPES),
            "scenario_start_s": f"{client.node.get_clock().now().nanoseconds * 1e-9:.9f}"}
    meta_file = run_dir / "bag_metadata.yaml"
    meta_file.write_text(yaml.safe_dump(meta, sort_keys=False))
    status: list = []
    watch = client.node.create_subscription(Float64MultiArray, topics.RECORDER_STATUS,
                                            status.append, RECORD_QOS)
    group.start(name, recorder_argv(bag_path, list(TOPIC_TYPES), meta_file))
    # Recording means every stream is in: discovery matches the recorder with each
    # publisher on its own, a second or more apart on a loaded machine, and a
    # bag whose topics start at different times is not the run it claims to be.
    streams = [t for t in TOPIC_TYPES if client.node.count_publishers(t) > 0]
    seen = topics.RECORDER_STATUS_LAYOUT.index("topics_seen")
    try:
        client.wait_for(lambda: bool(status) and status[-1].data[seen] >= len(streams), 30.0,
                        f"the recorder to take each of {', '.join(streams)}")
    except GraphError as exc:
        group.stop(names=[name])
        raise RunError(f"the recorder did not start: {exc}") from None
    finally:
        client.node.destroy_subscription(watch)
    mark_scenario_start(meta_file, client.node.get_clock().now().nanoseconds)
    return meta_file


def play_live(client: GraphClient, scenario: Scenario, nodes: Sequence[str], *,
              meta_file: Optional[Path] = None,
              progress: Callable[[float, str], None] = lambda t, what: None,
              cancel: Optional[threading.Event] = None) -> bool:
    """Play ``scenario`` on a running graph in real time; False if cancelled.

    On the simulated plant the plant, controller and estimator are reset
    first (the pendulum hanging at rest, as a run starts); a rig cannot be
    put back, so its scenario starts where it is. ``progress(t, what)`` is
    called at every event and about ten times a second.

    Raises
    ------
    GraphError
        If a node refuses a change or a service fails (the node's reason).
    """
    if PLANT_NODE in nodes:
        for node in (PLANT_NODE, CONTROLLER_NODE, ESTIMATOR_NODE):
            response = client.call(Trigger, f"/{node}/reset")
            if not response.success:
                raise GraphError(f"/{node}/reset failed: {response.message}")
    _apply(client, scenario, 0.0, list(nodes))
    start = time.monotonic()
    if meta_file is not None:
        mark_scenario_start(meta_file, client.node.get_clock().now().nanoseconds)
    progress(0.0, "started")
    for t in [m for m in scenario.event_times() if m > 0.0] + [scenario.duration_s]:
        while time.monotonic() - start < t:
            if cancel is not None and cancel.is_set():
                progress(time.monotonic() - start, "cancelled")
                return False
            client.spin_for(min(0.1, max(0.0, t - (time.monotonic() - start))))
            progress(time.monotonic() - start, "")
        if t < scenario.duration_s or t in scenario.event_times():
            _apply(client, scenario, t, list(nodes))
            progress(t, "event")
    progress(scenario.duration_s, "done")
    return True
