"""Scenarios: a timeline of parameter changes and named phases (no rclpy).

A scenario file (YAML)::

    name: seed
    description: one line
    duration_s: 76
    params: [seed_like_plant.yaml]      # parameter files, relative to params/
    phases:                             # named windows that analysis reports
      - {name: balance_no_comp, start_s: 16, end_s: 36}
    events:                             # parameter changes, through the nodes'
      - at_s: 36                        # standard parameter services
        set: {furuta_controller: {compensation.enabled: true}}
      - at_s: 40                        # std_srvs/Trigger services, by name
        call: [/furuta_friction/reset]

Events at the same time for one node are applied atomically; calls follow
the parameter changes of their time.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .paths import scenarios_dir


class ScenarioError(ValueError):
    """A scenario file is missing or malformed; the message says where."""


@dataclass(frozen=True)
class Phase:
    name: str
    start_s: float
    end_s: float


@dataclass(frozen=True)
class Event:
    at_s: float
    changes: dict[str, dict[str, Any]]      # node -> {param: value}
    calls: tuple[str, ...] = ()             # Trigger services


@dataclass(frozen=True)
class Scenario:
    name: str
    duration_s: float
    description: str = ""
    params: tuple[str, ...] = ()
    phases: tuple[Phase, ...] = ()
    events: tuple[Event, ...] = ()
    path: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    doc: dict[str, Any] = field(default_factory=dict)   # as parsed, for the bag

    def event_times(self) -> list[float]:
        """Distinct event times, sorted, s."""
        return sorted({e.at_s for e in self.events})

    def calls_at(self, t: float) -> list[str]:
        """Trigger services to call at time ``t``, in file order."""
        return [c for e in self.events if e.at_s == t for c in e.calls]

    def changes_at(self, t: float) -> dict[str, dict[str, Any]]:
        """Every change at time ``t``, merged per node."""
        merged: dict[str, dict[str, Any]] = {}
        for event in self.events:
            if event.at_s == t:
                for node, values in event.changes.items():
                    merged.setdefault(node, {}).update(values)
        return merged


def load_scenario(name_or_path: str) -> Scenario:
    """A scenario by built-in name (``seed``) or file path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = scenarios_dir() / f"{name_or_path}.yaml"
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        known = sorted(p.stem for p in scenarios_dir().glob("*.yaml"))
        raise ScenarioError(f"no scenario {name_or_path!r} (built-in: {', '.join(known)})") \
            from None
    except (OSError, yaml.YAMLError) as exc:
        raise ScenarioError(f"cannot read scenario {path}: {' '.join(str(exc).split())}") \
            from None
    return parse_scenario(doc, str(path))


def parse_scenario(doc: Any, source: str = "<scenario>") -> Scenario:
    """Check and build a Scenario from its parsed YAML."""
    if not isinstance(doc, dict):
        raise ScenarioError(f"{source}: a scenario is a mapping")
    try:
        duration = float(doc["duration_s"])
        phases = tuple(Phase(str(p["name"]), float(p["start_s"]), float(p["end_s"]))
                       for p in doc.get("phases", []))
        events = tuple(Event(float(e["at_s"]),
                             {str(n): dict(v) for n, v in (e.get("set") or {}).items()},
                             tuple(str(c) for c in e.get("call", [])))
                       for e in doc.get("events", []))
    except (KeyError, TypeError, ValueError) as exc:
        raise ScenarioError(f"{source}: malformed scenario ({exc})") from None
    if not duration > 0:
        raise ScenarioError(f"{source}: duration_s must be positive")
    for p in phases:
        if not 0 <= p.start_s < p.end_s <= duration:
            raise ScenarioError(f"{source}: phase {p.name} must lie within [0, duration_s]")
    for e in events:
        if not 0 <= e.at_s <= duration:
            raise ScenarioError(f"{source}: event at {e.at_s} s is outside [0, duration_s]")
    known = {"name", "description", "duration_s", "params", "phases", "events"}
    return Scenario(name=str(doc.get("name", Path(source).stem)), duration_s=duration,
                    description=str(doc.get("description", "")),
                    params=tuple(str(p) for p in doc.get("params", [])),
                    phases=phases, events=events, path=source,
                    extra={k: v for k, v in doc.items() if k not in known}, doc=dict(doc))
