"""Declare a node's parameters from its :class:`~furuta_common.params.ParamTable`.

Every change, from ``ros2 param set``, a scenario or ``set_parameters_atomically``,
passes the table's checks and the node's own ``prepare`` step (which may
compute derived data such as gains) before it is accepted. A refused change
returns its reason through the standard service and leaves every value and
derived object as it was; an accepted one is applied by ``apply`` between
two callbacks of the node's executor, so a sample never sees half of it.
"""
from __future__ import annotations

from typing import Any, Callable, Generic, Optional, TypeVar

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

from .params import ParamError, ParamSpec, ParamTable, ParamValue

Derived = TypeVar("Derived")


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ROS descriptor of one table row (description, range, read-only)."""
    desc = ParameterDescriptor(name=spec.name, description=spec.describe(),
                               read_only=spec.read_only)
    if spec.kind is float and (spec.min_value is not None or spec.max_value is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(spec.min_value if spec.min_value is not None else -1e308),
            to_value=float(spec.max_value if spec.max_value is not None else 1e308), step=0.0)]
    elif spec.kind is int and (spec.min_value is not None or spec.max_value is not None):
        desc.integer_range = [IntegerRange(
            from_value=int(spec.min_value if spec.min_value is not None else -2 ** 63),
            to_value=int(spec.max_value if spec.max_value is not None else 2 ** 63 - 1), step=1)]
    if spec.choices:
        desc.additional_constraints = "one of: " + ", ".join(spec.choices)
    return desc


class NodeParameters(Generic[Derived]):
    """The parameters of a node, declared, validated and applied from one table.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the parameters.
    table : ParamTable
        Its table.
    prepare : callable, keyword-only
        ``prepare(values) -> derived``: builds what the node runs on from a full
        set of values; raises :class:`ParamError` or ``ValueError`` to refuse.
    apply : callable, keyword-only
        ``apply(derived, changed_names)``: swaps the prepared object in.

    Raises
    ------
    ParamError
        At construction, if the start-up values (defaults and parameter files)
        are refused; the message is the one-line reason.
    """

    def __init__(self, node: Node, table: ParamTable, *,
                 prepare: Callable[[dict[str, ParamValue]], Derived],
                 apply: Callable[[Derived, set[str]], None]) -> None:
        self._node = node
        self._table = table
        self._prepare = prepare
        self._apply = apply
        for spec in table:
            node.declare_parameter(spec.name, spec.default, descriptor(spec))
        start = {spec.name: node.get_parameter(spec.name).value for spec in table}
        self.values = table.check(table.defaults(), start)
        try:
            self.derived: Derived = prepare(self.values)
        except ValueError as exc:
            raise ParamError(str(exc)) from None
        self._pending: Optional[tuple[dict[str, ParamValue], Derived, set[str]]] = None
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._commit)

    def __getitem__(self, name: str) -> ParamValue:
        return self.values[name]

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        for param in parameters:
            if param.name not in self._table:
                continue
            changes[param.name] = param.value
        if not changes:
            return SetParametersResult(successful=True)
        try:
            merged = self._table.check(self.values, changes, live=True)
            derived = self._prepare(merged)
        except (ParamError, ValueError) as exc:
            reason = str(exc)
            self._node.get_logger().warning(f"refused: {reason}")
            self._pending = None
            return SetParametersResult(successful=False, reason=reason)
        self._pending = (merged, derived, set(changes))
        return SetParametersResult(successful=True)

    def _commit(self, parameters: list[Parameter]) -> None:
        if self._pending is None:
            return
        merged, derived, changed = self._pending
        self._pending = None
        self.values, self.derived = merged, derived
        self._apply(derived, changed)
        self._node.get_logger().info(
            "set " + ", ".join(f"{n}={merged[n]}" for n in sorted(changed)))
