"""What the page asks of the graph, done off the server's event loop.

Every call here blocks (a service round trip, a process start); the server
runs them on one worker thread that owns a :class:`GraphClient` of its own
(its own rclpy context), so the dashboard node's executor, which takes the
streams, never waits for them. A scenario plays on a second thread with a
client of its own, and records a bag of itself.
"""
from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Optional

from furuta_bringup.errors import RunError
from furuta_bringup.live import play_live, start_recorder
from furuta_bringup.scenario import ScenarioError, load_scenario
from furuta_common.graph import GraphClient, GraphError
from furuta_common.param_values import descriptor_row, from_python, to_python
from furuta_common.processes import ProcessGroup

#: The scenarios the page has buttons for.
SCENARIOS = ("step", "rls_convergence")
#: The nodes a scenario changes: their panels are locked while it plays.
LOCKED_DURING_SCENARIO = ("furuta_controller", "furuta_friction", "furuta_sim")


class OperationError(RuntimeError):
    """A request the page made that cannot be done now; the text says why."""


class Operations:
    """The graph work behind the page's buttons (see module docstring).

    Parameters
    ----------
    runs_dir : Path
        Where bags are recorded and runs listed.
    nodes : sequence of str
        The nodes whose parameters the page shows (those on the graph are used).
    """

    def __init__(self, runs_dir: Path, nodes: list[str]) -> None:
        self.runs_dir = Path(runs_dir)
        self.nodes = list(nodes)
        self._client: Optional[GraphClient] = None
        self.group = ProcessGroup(env=dict(os.environ), log_dir=self.runs_dir / ".dashboard-logs")
        self.recording: Optional[dict] = None
        self.scenario: Optional[dict] = None
        self._cancel = threading.Event()
        self._player: Optional[threading.Thread] = None
        self._lock = threading.Lock()

    # The client is made on the worker thread that uses it.
    @property
    def client(self) -> GraphClient:
        if self._client is None:
            self._client = GraphClient("_furuta_dashboard_ops")
            self._client.settle(0.5, max_s=5.0)      # discovery, before the first answer
        return self._client

    def close(self) -> None:
        """Cancel a scenario, stop a recording (its bag merged), destroy the client."""
        self._cancel.set()
        if self._player is not None:
            self._player.join(timeout=10.0)
        self.group.stop(grace_s=30.0)
        if self._client is not None:
            self._client.close()
            self._client = None

    # ------------------------------------------------------------ parameters
    def on_graph(self) -> list[str]:
        """The configured nodes that are on the graph now."""
        seen = set(self.client.node_names())
        return [n for n in self.nodes if "/" + n in seen]

    def panel_nodes(self) -> dict[str, list[str]]:
        """The configured nodes and those of them on the graph now (the page waits for the
        others: a graph starting up shows its nodes one by one)."""
        return {"configured": list(self.nodes), "on_graph": self.on_graph()}

    def describe(self, node: str) -> list[dict]:
        """Every parameter of ``node``: descriptor and value (what a panel is made of)."""
        try:
            # services of a node just discovered can take seconds more to be seen
            names = self.client.list_parameters(node, timeout_s=10.0)
            descriptors = self.client.describe_parameters(node, names)
            values = self.client.parameter_values(node, names)
        except GraphError as exc:
            raise OperationError(f"{node}: {exc}") from None
        return [{**descriptor_row(n, d), "value": to_python(v)}
                for n, d, v in zip(names, descriptors, values)]

    def set(self, node: str, values: dict[str, Any]) -> tuple[bool, str, dict]:
        """Set ``values`` on ``node`` together (all or none); (accepted, reason, values now).

        A scenario playing locks the nodes it changes: the change is refused with that.
        """
        if self.scenario and self.scenario["state"] == "running" \
                and node in LOCKED_DURING_SCENARIO:
            return False, f"the {self.scenario['name']} scenario is playing; wait for its end", {}
        try:
            declared = dict(zip(values, self.client.describe_parameters(node, list(values))))
            # widened to the declared type (an int typed for a double), then set together
            typed = {n: to_python(from_python(v, declared[n].type)) for n, v in values.items()}
            ok, reason = self.client.set_parameters(node, typed, atomically=True, timeout_s=30.0)
            now = self.client.get_parameters(node, list(values))
        except (GraphError, ValueError) as exc:
            return False, str(exc), {}
        return ok, reason, now

    # ------------------------------------------------------------- recording
    def start_recording(self, name: str) -> dict:
        """Record every topic into ``runs_dir/name``."""
        if self.recording is not None:
            raise OperationError(f"already recording into {self.recording['bag']}")
        if self.scenario and self.scenario["state"] == "running":
            raise OperationError("a scenario is playing and records its own bag")
        bag = self._bag_path(name)
        try:
            start_recorder(self.group, self.client, bag, self.on_graph(), name="recorder")
        except RunError as exc:
            raise OperationError(str(exc)) from None
        self.recording = {"bag": str(bag), "started": time.time()}
        return dict(self.recording)

    def stop_recording(self) -> dict:
        """Stop the recorder; its bag is merged and closed when this returns."""
        if self.recording is None:
            raise OperationError("not recording")
        self.group.stop(names=["recorder"], grace_s=30.0)
        done, self.recording = self.recording, None
        return {**done, "stopped": time.time()}

    def _bag_path(self, name: str) -> Path:
        name = name.strip()
        if not name or "/" in name or name.startswith(".") or len(name) > 120:
            raise OperationError(f"bag name {name!r}: a plain file name, not empty, no '/'")
        bag = self.runs_dir / name
        if bag.exists():
            raise OperationError(f"{bag} exists already; a bag is never overwritten")
        return bag

    # ------------------------------------------------------------- scenarios
    def start_scenario(self, name: str) -> dict:
        """Play the built-in scenario ``name`` on the graph, recording it."""
        if name not in SCENARIOS:
            raise OperationError(f"scenario {name!r}: the page plays {', '.join(SCENARIOS)}")
        if self.scenario and self.scenario["state"] == "running":
            raise OperationError(f"the {self.scenario['name']} scenario is playing already")
        if self.recording is not None:
            raise OperationError(f"recording into {self.recording['bag']}: stop it first")
        try:
            scenario = load_scenario(name)
        except ScenarioError as exc:
            raise OperationError(str(exc)) from None
        bag = self._bag_path(time.strftime("%Y%m%d-%H%M%S") + f"-{name}")
        nodes = self.on_graph()
        self._cancel.clear()
        self.scenario = {"name": name, "state": "running", "t": 0.0,
                         "duration_s": scenario.duration_s, "bag": str(bag), "message": ""}
        self._player = threading.Thread(target=self._play, args=(scenario, bag, nodes),
                                        name="scenario", daemon=True)
        self._player.start()
        return dict(self.scenario)

    def cancel_scenario(self) -> None:
        self._cancel.set()

    def _play(self, scenario, bag: Path, nodes: list[str]) -> None:
        state = self.scenario
        client = GraphClient("_furuta_dashboard_player")
        name = "scenario_recorder"
        outcome, message = "failed", ""
        try:
            meta = start_recorder(self.group, client, bag, nodes, scenario=scenario, name=name)

            def progress(t: float, what: str) -> None:
                state["t"] = min(t, scenario.duration_s)
            finished = play_live(client, scenario, nodes, meta_file=meta, progress=progress,
                                 cancel=self._cancel)
            outcome = "done" if finished else "cancelled"
        except (GraphError, RunError) as exc:
            message = str(exc)
        finally:
            # Done only once the bag is merged and closed: the page reads it then.
            self.group.stop(names=[name], grace_s=30.0)
            client.close()
            state["message"], state["state"] = message, outcome

    # ------------------------------------------------------------------ runs
    def runs(self) -> list[dict]:
        """The bags under ``runs_dir``, newest first, with their reports if made."""
        if not self.runs_dir.is_dir():
            return []
        rows = []
        for bag in self.runs_dir.iterdir():
            if not bag.is_dir() or bag.suffix in (".run", ".gap") or bag.name.startswith("."):
                continue
            if not (bag / "metadata.yaml").exists():
                continue
            gap = bag.parent / (bag.name + ".gap") / "report.html"
            rows.append({"name": bag.name, "modified": bag.stat().st_mtime,
                         "report": f"{bag.name}.html"
                         if (bag.parent / (bag.name + ".html")).exists() else None,
                         "gap_report": f"{bag.name}.gap/report.html" if gap.exists() else None})
        return sorted(rows, key=lambda r: -r["modified"])

    def make_report(self, name: str, kind: str) -> str:
        """``furuta report`` (kind "report") or ``furuta gap`` (kind "gap") of a listed bag."""
        if name not in {r["name"] for r in self.runs()}:
            raise OperationError(f"no bag {name!r} in {self.runs_dir}")
        bag = self.runs_dir / name
        argv = [sys.executable, "-m", "furuta_cli.cli", "report" if kind == "report" else "gap",
                str(bag)]
        out = subprocess.run(argv, capture_output=True, text=True, timeout=1800)
        if out.returncode != 0:
            raise OperationError((out.stderr.strip().splitlines() or ["failed"])[-1])
        return out.stdout.strip()
