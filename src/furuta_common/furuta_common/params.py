"""One parameter table per node: declaration, ranges, validation and YAML.

This module has no rclpy import. A node's parameters are written once, as a
:class:`ParamTable` of :class:`ParamSpec` rows (name, default, range,
description, unit, read-only flag). From that one table come

* the ROS declarations with their descriptors (``furuta_common.ros_params``),
* the validation of every change, live or from a file (:meth:`ParamTable.check`),
* the defaults file in ``params/`` (:meth:`ParamTable.to_yaml`).

The idea follows generate_parameter_library, without its code generator.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence, Union

import yaml

from .yaml_numbers import load_yaml

ParamValue = Union[bool, int, float, str, list]

#: A check over the whole set of values, run after the per-row checks.
#: It returns ``None`` when the values are acceptable, else a one-line reason.
CrossCheck = Callable[[Mapping[str, ParamValue]], Optional[str]]


class ParamError(ValueError):
    """A parameter value was refused; the message is the one-line reason."""


@dataclass(frozen=True)
class ParamSpec:
    """One row of a parameter table.

    Parameters
    ----------
    name : str
        ROS parameter name; dots group parameters in YAML (``noise.theta``).
    default : bool, int, float, str or list of float
        Default value; its Python type is the parameter's ROS type.
    description : str
        One sentence, shown by ``ros2 param describe``.
    unit : str
        Unit of the value (``rad``, ``s``, ``u`` for the seed's normalised
        motor command); empty for dimensionless values.
    min_value, max_value : float, optional
        Inclusive range for numbers and for every element of a list.
    choices : sequence of str, optional
        Allowed values of a string parameter.
    length : int, optional
        Required length of a list parameter.
    read_only : bool
        ``True`` when the value can only be set at start-up.
    fixed_while_active : bool
        ``True`` when the value may change live, but not while the node
        drives hardware (a lifecycle node's *active* state): what maps the
        command to the motor or the sensors to the state.
    """

    name: str
    default: ParamValue
    description: str
    unit: str = ""
    min_value: Optional[float] = None
    max_value: Optional[float] = None
    choices: Optional[Sequence[str]] = None
    length: Optional[int] = None
    read_only: bool = False
    fixed_while_active: bool = False

    @property
    def kind(self) -> type:
        """The Python type of the value (``bool``, ``int``, ``float``, ``str``, ``list``)."""
        return type(self.default)

    def range_text(self) -> str:
        """The inclusive range as ``[min, max]`` (``-inf``/``inf`` for an open end); '' if none."""
        if self.min_value is None and self.max_value is None:
            return ""
        return f"[{_fmt(self.min_value, '-inf')}, {_fmt(self.max_value)}]"

    def describe(self) -> str:
        """Description with unit and range, as ROS tools show it."""
        text = self.description
        if self.unit:
            text += f" [{self.unit}]"
        if self.range_text():
            text += f" range {self.range_text()}"
        if self.choices:
            text += " one of " + "|".join(self.choices)
        if self.read_only:
            text += " (read-only: set at start-up)"
        elif self.fixed_while_active:
            text += " (fixed while active: deactivate to change)"
        return text

    def check(self, value: Any) -> ParamValue:
        """Return ``value`` in this row's type, or raise :class:`ParamError`."""
        value = self._coerce(value)
        if isinstance(value, list):
            if self.length is not None and len(value) != self.length:
                raise ParamError(
                    f"{self.name} must have {self.length} elements, got {len(value)}")
            for item in value:
                self._check_number(item)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            self._check_number(value)
        elif isinstance(value, str) and self.choices and value not in self.choices:
            raise ParamError(
                f"{self.name} = {value!r} is not one of {', '.join(self.choices)}")
        return value

    def _coerce(self, value: Any) -> ParamValue:
        kind = self.kind
        if kind is bool:
            if isinstance(value, bool):
                return value
        elif kind is int:
            if isinstance(value, int) and not isinstance(value, bool):
                return value
        elif kind is float:
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                return float(value)
        elif kind is str:
            if isinstance(value, str):
                return value
        elif kind is list:
            # ROS hands double arrays over as array.array('d').
            if isinstance(value, Sequence) and not isinstance(value, (str, bytes)) and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                return [float(v) for v in value]
        raise ParamError(
            f"{self.name} must be {kind.__name__}, got {type(value).__name__} {value!r}")

    def _check_number(self, value: float) -> None:
        if not math.isfinite(value):
            raise ParamError(f"{self.name} = {value} is not a finite number")
        low, high = self.min_value, self.max_value
        if (low is not None and value < low) or (high is not None and value > high):
            unit = f" {self.unit}" if self.unit else ""
            raise ParamError(
                f"{self.name} = {value:g}{unit} is out of range "
                f"[{_fmt(low, '-inf')}, {_fmt(high)}]")


def _fmt(bound: Optional[float], missing: str = "inf") -> str:
    if bound is None:
        return missing
    return str(int(bound)) if float(bound).is_integer() else f"{bound:g}"


@dataclass(frozen=True)
class ParamTable:
    """The parameters of one node, and the checks over their combination.

    Parameters
    ----------
    node : str
        The node's default name, the top key of its YAML file.
    specs : sequence of ParamSpec
        The rows; names must be unique.
    cross_checks : sequence of callables
        Checks over the whole set, each returning ``None`` or a reason.
    """

    node: str
    specs: Sequence[ParamSpec]
    cross_checks: Sequence[CrossCheck] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        names = [s.name for s in self.specs]
        dupes = {n for n in names if names.count(n) > 1}
        if dupes:
            raise ValueError(f"duplicate parameter names in {self.node}: {sorted(dupes)}")

    def __iter__(self):
        return iter(self.specs)

    def __contains__(self, name: str) -> bool:
        return any(s.name == name for s in self.specs)

    def spec(self, name: str) -> ParamSpec:
        """The row called ``name``; :class:`ParamError` if there is none."""
        for s in self.specs:
            if s.name == name:
                return s
        raise ParamError(f"{self.node} has no parameter {name!r}")

    def defaults(self) -> dict[str, ParamValue]:
        """Every parameter at its default, by name."""
        return {s.name: (list(s.default) if isinstance(s.default, list) else s.default)
                for s in self.specs}

    def check(self, current: Mapping[str, ParamValue], changes: Mapping[str, Any], *,
              live: bool = False, active: bool = False) -> dict[str, ParamValue]:
        """Validate ``changes`` on top of ``current`` and return the merged set.

        Parameters
        ----------
        current : mapping
            The values in force.
        changes : mapping
            The values asked for.
        live : bool, keyword-only
            ``True`` for a change while the node runs: read-only rows refuse.
        active : bool, keyword-only
            ``True`` while the node drives hardware: ``fixed_while_active``
            rows refuse too.

        Raises
        ------
        ParamError
            With a one-line reason; ``current`` is not modified.
        """
        merged = dict(current)
        for name, value in changes.items():
            spec = self.spec(name)
            if live and spec.read_only and value != current.get(name):
                raise ParamError(f"{name} is read-only: set it at start-up")
            if live and active and spec.fixed_while_active and spec.check(value) != current.get(
                    name):
                raise ParamError(f"{name} cannot change while {self.node} is active: "
                                 "deactivate it first")
            merged[name] = spec.check(value)
        for cross in self.cross_checks:
            reason = cross(merged)
            if reason:
                raise ParamError(reason)
        return merged

    def resolve(self, overrides: Mapping[str, Any] = ()) -> dict[str, ParamValue]:
        """Defaults with ``overrides`` applied and checked (for use without ROS)."""
        return self.check(self.defaults(), dict(overrides))

    def to_yaml(self, values: Optional[Mapping[str, ParamValue]] = None,
                *, node: Optional[str] = None, header: str = "") -> str:
        """The ``ros__parameters`` YAML of ``values`` (defaults if omitted)."""
        values = self.defaults() if values is None else values
        nested: dict[str, Any] = {}
        for spec in self.specs:
            if spec.name not in values:
                continue
            *groups, leaf = spec.name.split(".")
            target = nested
            for group in groups:
                target = target.setdefault(group, {})
            target[leaf] = values[spec.name]
        doc = {node or self.node: {"ros__parameters": nested}}
        body = yaml.dump(doc, Dumper=_ParamDumper, sort_keys=False, default_flow_style=False)
        return (header + "\n" if header else "") + body

    def comments(self) -> str:
        """A YAML comment block documenting every row (description, unit, range)."""
        lines = [f"# {s.name}: {s.describe()}" for s in self.specs]
        return "\n".join(lines)


class _ParamDumper(yaml.SafeDumper):
    """Block style for groups, flow style for number lists ([a, b, c])."""


_ParamDumper.add_representer(
    list, lambda dumper, data: dumper.represent_sequence(
        "tag:yaml.org,2002:seq", data, flow_style=True))


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested YAML groups to dotted parameter names."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def load_yaml_parameters(paths: Iterable[str], node: str, *,
                         wildcard: bool = True) -> dict[str, Any]:
    """Parameters for ``node`` from ROS parameter files, later files winning.

    Reads the ``ros__parameters`` of the node's own key and of ``/**``
    (unless ``wildcard`` is false), as ``--ros-args --params-file`` does, with
    ROS's typing of plain scalars (``1e-06`` is a float;
    :mod:`furuta_common.yaml_numbers`). Values are not checked here.

    Raises
    ------
    ParamError
        If a file cannot be read or is not a parameter file.
    """
    values: dict[str, Any] = {}
    for path in paths:
        try:
            with open(path, encoding="utf-8") as stream:
                doc = load_yaml(stream) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ParamError(f"cannot read parameter file {path}: {exc}") from None
        if not isinstance(doc, Mapping):
            raise ParamError(f"{path} is not a ROS parameter file (no mapping at top)")
        for key in (("/**",) if wildcard else ()) + (node, "/" + node):
            section = doc.get(key)
            if isinstance(section, Mapping) and isinstance(
                    section.get("ros__parameters"), Mapping):
                values.update(flatten(section["ros__parameters"]))
    return values
