"""Scenarios: a timeline of parameter changes and named phases (no rclpy, no node tables).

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

This module is the format: its types and the check of its shape, which a
bag's stored scenario needs as much as a run. Checking the changes against
the nodes' parameter tables is the bring-up's (``furuta_bringup.scenario``
passes its check as ``check``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

from .errors import UserError


class ScenarioError(UserError, ValueError):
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


_EVENT_KEYS = ("at_s", "set", "call")


def _event(e: Any, index: int, source: str, strict: bool) -> Event:
    """One event, its shape checked (``strict``: a mistyped key is an error, not ignored)."""
    if not isinstance(e, dict):
        raise ScenarioError(f"{source}: event {index + 1} is not a mapping "
                            f"(keys: {', '.join(_EVENT_KEYS)})")
    extra = [str(k) for k in e if k not in _EVENT_KEYS]
    if strict and extra:
        raise ScenarioError(f"{source}: event {index + 1}: unknown key {', '.join(extra)} "
                            f"(keys: {', '.join(_EVENT_KEYS)})")
    at_s = float(e["at_s"])
    changes = e.get("set") or {}
    if not isinstance(changes, dict) or not all(isinstance(v, dict) for v in changes.values()):
        raise ScenarioError(f"{source}: event at {at_s:g} s: set must map node names to "
                            "{parameter: value} mappings")
    calls = e.get("call") or []
    if isinstance(calls, str) or not isinstance(calls, list):
        raise ScenarioError(f"{source}: event at {at_s:g} s: call must be a list of services")
    return Event(at_s, {str(n): {str(k): v for k, v in values.items()}
                        for n, values in changes.items()},
                 tuple(str(c) for c in calls))


def parse_scenario(doc: Any, source: str = "<scenario>", *, strict: bool = True,
                   check: Optional[Callable[[Event, str], None]] = None) -> Scenario:
    """Check and build a Scenario from its parsed YAML.

    ``strict`` (the default, for a scenario about to run) also refuses
    unknown event keys and calls ``check(event, source)`` on every event
    (the bring-up's check against the nodes' tables, which raises
    :class:`ScenarioError`). With ``strict=False`` only the shape is checked,
    as for a scenario stored in an older bag, whose phases analysis still
    wants when a parameter has since been renamed.
    """
    if not isinstance(doc, dict):
        raise ScenarioError(f"{source}: a scenario is a mapping")
    try:
        duration = float(doc["duration_s"])
        phases = tuple(Phase(str(p["name"]), float(p["start_s"]), float(p["end_s"]))
                       for p in doc.get("phases") or [])
        events = tuple(_event(e, i, source, strict)
                       for i, e in enumerate(doc.get("events") or []))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(f"{source}: malformed scenario ({exc})") from None
    if not duration > 0:
        raise ScenarioError(f"{source}: duration_s must be positive")
    for p in phases:
        if not 0 <= p.start_s < p.end_s <= duration:
            raise ScenarioError(f"{source}: phase {p.name} must lie within [0, duration_s]")
    for e in events:
        if not 0 <= e.at_s <= duration:
            raise ScenarioError(f"{source}: event at {e.at_s} s is outside [0, duration_s]")
        if strict and check is not None:
            check(e, source)
    known = {"name", "description", "duration_s", "params", "phases", "events"}
    return Scenario(name=str(doc.get("name", Path(source).stem)), duration_s=duration,
                    description=str(doc.get("description", "")),
                    params=tuple(str(p) for p in doc.get("params", [])),
                    phases=phases, events=events, path=source,
                    extra={k: v for k, v in doc.items() if k not in known}, doc=dict(doc))
