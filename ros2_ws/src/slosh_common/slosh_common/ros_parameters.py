"""Declare a :class:`~slosh_common.parameter_spec.ParameterSpec` table on an rclpy node."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from slosh_common.parameter_spec import ParameterSpec


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """ParameterDescriptor of a spec: description with unit, read-only flag and range.

    rclpy applies ranges to scalar doubles and integers only; array rules stay in
    ``additional_constraints`` and the node's on-set callback.
    """
    text = f'{spec.description} [{spec.unit}]' if spec.unit else spec.description
    result = ParameterDescriptor(description=text, read_only=spec.read_only,
                                 additional_constraints=spec.constraints)
    bounded = spec.minimum is not None or spec.maximum is not None
    if bounded and not spec.array and spec.type is float:
        result.floating_point_range = [FloatingPointRange(
            from_value=-sys.float_info.max if spec.minimum is None else float(spec.minimum),
            to_value=sys.float_info.max if spec.maximum is None else float(spec.maximum),
            step=0.0)]
    elif bounded and not spec.array and spec.type is int:
        result.integer_range = [IntegerRange(
            from_value=-2 ** 63 if spec.minimum is None else int(spec.minimum),
            to_value=2 ** 63 - 1 if spec.maximum is None else int(spec.maximum), step=1)]
    return result


def declare_parameters(node: Node, specs: Sequence[ParameterSpec]) -> dict[str, Any]:
    """Declare every spec on ``node`` and return the values in force (overrides applied)."""
    values = {}
    for spec in specs:
        default = list(spec.default) if spec.array else spec.default
        parameter = node.declare_parameter(spec.name, default, descriptor(spec))
        values[spec.name] = spec.coerce(parameter.value)
    return values


def parameter_changes(parameters: Sequence[Parameter]) -> dict[str, Any]:
    """Name-to-value mapping of the parameters of an on-set or post-set callback."""
    return {parameter.name: parameter.value for parameter in parameters}
