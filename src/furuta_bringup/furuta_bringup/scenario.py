"""Scenarios of a run: loaded by name or path, checked against the nodes' tables.

The format and its types are :mod:`furuta_common.scenario` (a bag's stored
scenario is read with it); they are imported here for the run's code.

Loading checks every change against the nodes' parameter tables (a node
of :data:`furuta_bringup.tables.TABLES`, a parameter of its table, a value
in its type and range), so that a misspelling is refused at once with the
file, the time and the name, instead of being skipped or refused by a node
minutes into a run. (A driver run still skips the changes to the simulated
plant's physics: the scenario is valid, that graph has no such node.)
"""
from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any

import yaml

from furuta_common import scenario as _format
from furuta_common.params import ParamError
from furuta_common.scenario import Event, Phase, Scenario, ScenarioError
from furuta_common.yaml_numbers import load_yaml

from .paths import scenarios_dir
from .tables import TABLES

__all__ = ["Event", "Phase", "Scenario", "ScenarioError", "check_event", "load_scenario",
           "parse_scenario"]


def load_scenario(name_or_path: str) -> Scenario:
    """A scenario by built-in name (``seed``) or file path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = scenarios_dir() / f"{name_or_path}.yaml"
    try:
        doc = load_yaml(path.read_text())
    except FileNotFoundError:
        known = sorted(p.stem for p in scenarios_dir().glob("*.yaml"))
        raise ScenarioError(f"no scenario {name_or_path!r} (built-in: {', '.join(known)})") \
            from None
    except (OSError, yaml.YAMLError) as exc:
        raise ScenarioError(f"cannot read scenario {path}: {' '.join(str(exc).split())}") \
            from None
    return parse_scenario(doc, str(path))


def _suggest(name: str, known) -> str:
    close = difflib.get_close_matches(name, list(known), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def check_event(event: Event, source: str = "<scenario>") -> None:
    """Refuse unknown nodes, unknown parameters and out-of-range values of ``event``.

    Raises
    ------
    ScenarioError
        One line naming ``source``, the event's time and the node or parameter.
    """
    where = f"{source}: event at {event.at_s:g} s"
    for node, values in event.changes.items():
        if node not in TABLES:
            raise ScenarioError(f"{where}: no node {node!r}{_suggest(node, TABLES)} "
                                f"(nodes: {', '.join(TABLES)})")
        table = TABLES[node]
        for name, value in values.items():
            try:
                spec = table.spec(name)
            except ParamError:
                raise ScenarioError(
                    f"{where}: {node} has no parameter {name!r}"
                    f"{_suggest(name, [s.name for s in table])} "
                    f"(furuta params lists them)") from None
            try:
                spec.check(value)
            except ParamError as exc:
                raise ScenarioError(f"{where}: {node}: {exc}") from None
    for service in event.calls:
        node = service.strip("/").split("/")[0]
        if node not in TABLES:
            raise ScenarioError(f"{where}: call {service}: no node {node!r}"
                                f"{_suggest(node, TABLES)} (nodes: {', '.join(TABLES)})")


def parse_scenario(doc: Any, source: str = "<scenario>", *, strict: bool = True) -> Scenario:
    """:func:`furuta_common.scenario.parse_scenario`, ``strict`` checking the nodes' tables."""
    return _format.parse_scenario(doc, source, strict=strict, check=check_event)
