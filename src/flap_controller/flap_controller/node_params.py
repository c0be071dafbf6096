"""ROS parameters of the controller and recorder nodes -> their frozen config dataclasses."""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node

from flap_controller.core.config import from_mapping


def undeclared_overrides(node: Node) -> list[str]:
    """Names given to ``node`` (``-p``, ``--params-file``) that it never declared.

    rclpy keeps them aside (``automatically_declare_parameters_from_overrides`` is off) and
    offers no public list of them, so the node's private ``_parameter_overrides`` is read.
    """
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    return sorted(name for name in overrides if not node.has_parameter(name))


def declare_config(node: Node, cls: type) -> Any:
    """Declare one parameter per field of ``cls`` and build ``cls`` from their values.

    A value of the wrong ROS type or out of range raises ``ValueError`` naming the field (the
    node then exits with code 2). An undeclared parameter cannot be refused in every case
    (a ``/**:`` block of a shared params file legitimately holds other nodes' settings), so
    each one is logged as a warning naming it and the known parameters.
    """
    values: dict[str, Any] = {}
    for f in fields(cls):
        default = f.default
        if isinstance(default, tuple):
            default = list(default) or ['']  # a typed (string array) declaration
        try:
            values[f.name] = node.declare_parameter(f.name, default).value
        except (InvalidParameterTypeException, InvalidParameterValueException) as err:
            raise ValueError(f'parameter {f.name}: {err}') from err
    unknown = undeclared_overrides(node)
    if unknown:
        node.get_logger().warning(
            f'unknown parameter(s) ignored: {", ".join(unknown)} (known: '
            f'{", ".join(f.name for f in fields(cls))}, use_sim_time)')
    return from_mapping(cls, values)
