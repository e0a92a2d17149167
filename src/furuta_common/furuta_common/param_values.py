"""Typed ROS parameter values to and from Python and text, as ``ros2 param`` reads them.

A value typed on the command line (``2.0``, ``[1, 2, 3]``, ``true``) is read
as a ROS parameter file's scalar is (:mod:`furuta_common.yaml_numbers`:
``1e-06`` is a double), then given the type the node declared where that is
a widening: an integer for a double parameter is that double (``ros2 param
set`` would send an integer and have it refused as the wrong type).
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Optional

import yaml
from rcl_interfaces.msg import ParameterType, ParameterValue

from .yaml_numbers import load_yaml

#: ParameterType -> the name ros2cli prints for it.
TYPE_NAMES: dict[int, str] = {
    ParameterType.PARAMETER_NOT_SET: "not set",
    ParameterType.PARAMETER_BOOL: "boolean",
    ParameterType.PARAMETER_INTEGER: "integer",
    ParameterType.PARAMETER_DOUBLE: "double",
    ParameterType.PARAMETER_STRING: "string",
    ParameterType.PARAMETER_BYTE_ARRAY: "byte array",
    ParameterType.PARAMETER_BOOL_ARRAY: "boolean array",
    ParameterType.PARAMETER_INTEGER_ARRAY: "integer array",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double array",
    ParameterType.PARAMETER_STRING_ARRAY: "string array",
}

_FIELDS: dict[int, str] = {
    ParameterType.PARAMETER_BOOL: "bool_value",
    ParameterType.PARAMETER_INTEGER: "integer_value",
    ParameterType.PARAMETER_DOUBLE: "double_value",
    ParameterType.PARAMETER_STRING: "string_value",
    ParameterType.PARAMETER_BYTE_ARRAY: "byte_array_value",
    ParameterType.PARAMETER_BOOL_ARRAY: "bool_array_value",
    ParameterType.PARAMETER_INTEGER_ARRAY: "integer_array_value",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double_array_value",
    ParameterType.PARAMETER_STRING_ARRAY: "string_array_value",
}

_ARRAY_OF = {bool: ParameterType.PARAMETER_BOOL_ARRAY, int: ParameterType.PARAMETER_INTEGER_ARRAY,
             float: ParameterType.PARAMETER_DOUBLE_ARRAY, str: ParameterType.PARAMETER_STRING_ARRAY}
_SCALAR_OF = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
              float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


def to_python(value: ParameterValue) -> Any:
    """The Python value of ``value`` (lists for arrays, None when not set)."""
    field = _FIELDS.get(value.type)
    if field is None:
        return None
    result = getattr(value, field)
    if value.type == ParameterType.PARAMETER_BYTE_ARRAY:
        return [bytes(b) for b in result]
    if field.endswith("_array_value"):
        return [float(v) if value.type == ParameterType.PARAMETER_DOUBLE_ARRAY
                else v for v in result]
    return result


def descriptor_row(name: str, descriptor: Any) -> dict:
    """A ParameterDescriptor as plain data: type name, description, read-only, range, choices."""
    ranges = list(descriptor.floating_point_range) or list(descriptor.integer_range)
    extra = descriptor.additional_constraints
    choices = ([c.strip() for c in extra[len("one of: "):].split(",")]
               if extra.startswith("one of: ") else [])
    return {"name": name, "type": TYPE_NAMES.get(descriptor.type, str(descriptor.type)),
            "description": descriptor.description, "read_only": bool(descriptor.read_only),
            "min": ranges[0].from_value if ranges else None,
            "max": ranges[0].to_value if ranges else None,
            "step": ranges[0].step if ranges else None,
            "additional_constraints": extra, "choices": choices}


def parse_text(text: str) -> Any:
    """A value typed by a user, read as ROS reads a parameter file's scalar.

    Text that is not YAML, or is YAML null, stays the text (``ros2 param set``'s rule).
    """
    try:
        value = load_yaml(text)
    except yaml.YAMLError:
        return text
    return text if value is None else value


def from_python(value: Any, declared: Optional[int] = None) -> ParameterValue:
    """A ParameterValue of ``value``, widened to the ``declared`` type where it fits.

    An int for a double (or a list of ints for a double array) becomes the
    double; an empty list takes the declared array type. Everything else
    keeps its own type, and the node refuses it if it is the wrong one.

    Raises
    ------
    ValueError
        For a value no parameter can hold (a mapping, a list of mixed types).
    """
    out = ParameterValue()
    if isinstance(value, (list, tuple)):
        kinds = {bool if isinstance(v, bool) else type(v) for v in value}
        if declared == ParameterType.PARAMETER_DOUBLE_ARRAY and kinds <= {int, float}:
            kinds = {float}
            value = [float(v) for v in value]
        if not value:
            kind = declared if declared in _ARRAY_OF.values() else \
                ParameterType.PARAMETER_BOOL_ARRAY
        elif len(kinds) == 1 and next(iter(kinds)) in _ARRAY_OF:
            kind = _ARRAY_OF[next(iter(kinds))]
        else:
            names = ", ".join(sorted(k.__name__ for k in kinds))
            raise ValueError(f"a list of mixed types ({names}) is no parameter value")
        out.type = kind
        setattr(out, _FIELDS[kind], list(value))
        return out
    if isinstance(value, Mapping):
        raise ValueError("a mapping is no parameter value (give one parameter at a time)")
    kind = bool if isinstance(value, bool) else type(value)
    if kind is int and declared == ParameterType.PARAMETER_DOUBLE:
        kind, value = float, float(value)
    if kind not in _SCALAR_OF:
        kind, value = str, str(value)
    out.type = _SCALAR_OF[kind]
    setattr(out, _FIELDS[out.type], value)
    return out


def nested(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted names to nested mappings (``a.b: 1`` -> ``a: {b: 1}``), as a parameter file has."""
    tree: dict[str, Any] = {}
    for name in sorted(flat):
        node = tree
        *parents, leaf = name.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = flat[name]
    return tree


class _ParamsDumper(yaml.SafeDumper):
    """PyYAML's safe dumper, but infinities and NaN as ROS reads them (``inf``, not ``.inf``)."""


def _represent_float(dumper: yaml.SafeDumper, value: float) -> yaml.Node:
    if math.isfinite(value):
        return dumper.represent_float(value)
    # Written plain, as ROS's parser takes it (strtod); PyYAML alone would read a string.
    text = "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return yaml.ScalarNode("tag:yaml.org,2002:str", text)


def _represent_str(dumper: yaml.SafeDumper, value: str) -> yaml.Node:
    # A string ROS would read as another type plain (``inf``, ``y``, ``1e-06``) is quoted.
    try:
        plain = load_yaml(value)
    except yaml.YAMLError:
        plain = None
    style = "'" if plain is not None and plain != value else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_ParamsDumper.add_representer(float, _represent_float)
_ParamsDumper.add_representer(str, _represent_str)


def parameter_file(node: str, flat: Mapping[str, Any]) -> str:
    """A ROS parameter file (``/node: ros__parameters: ...``) of ``flat`` values.

    What ``--ros-args --params-file`` and ``furuta param load`` read back to the
    same values and types: names nested at their dots, doubles with a dot.
    """
    doc = {node: {"ros__parameters": nested(flat)}}
    return yaml.dump(doc, Dumper=_ParamsDumper, default_flow_style=False, sort_keys=True)
