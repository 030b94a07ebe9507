"""Node parameters declared with a description, a range or choices, and checked once.

Every stage node declares its parameters through :func:`declare`, so a bad value is refused
the same way everywhere: :class:`ParameterError`, one line naming the parameter, the value
given and what is allowed (``run_nodes`` prints it as ``NODE: error: ...`` and exits 2).
rclpy's own refusals (a value outside the descriptor's range, an integer given for a float,
a string given for a list) are turned into the same error instead of a traceback.

Parameters are read-only by default: nodes read them once at start.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from mhstp_ros.errors import ConfigError

#: What each parameter type is called in error messages and ``--help``.
TYPE_NAMES = {
    Parameter.Type.BOOL: 'a boolean',
    Parameter.Type.INTEGER: 'an integer',
    Parameter.Type.DOUBLE: 'a float',
    Parameter.Type.STRING: 'a string',
    Parameter.Type.BYTE_ARRAY: 'a list of bytes',
    Parameter.Type.BOOL_ARRAY: 'a list of booleans',
    Parameter.Type.INTEGER_ARRAY: 'a list of integers',
    Parameter.Type.DOUBLE_ARRAY: 'a list of floats',
    Parameter.Type.STRING_ARRAY: 'a list of strings',
}


class ParameterError(ConfigError):
    """A node parameter value that is not allowed.

    Attributes:
        name: the parameter.
        value: the value given (as rclpy parsed it).
        allowed: what the parameter accepts, in words (``'a float in [0.1, 60.0]'``).
    """

    def __init__(self, name: str, value: Any, allowed: str) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f'parameter {name}:={format_value(value)} is not allowed; '
                         f'expected {allowed}')


def format_value(value: Any) -> str:
    """A parameter value as it would be written on the command line (``-p name:=VALUE``)."""
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_value(v) for v in value) + ']'
    if hasattr(value, 'tolist'):  # numpy arrays rclpy returns for numeric lists
        return format_value(list(value.tolist()))
    return str(value).lower() if isinstance(value, bool) else str(value)


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: what ``--help`` prints and what a value is checked against.

    ``range`` is inclusive ``(low, high)`` (for numbers and, element-wise, numeric lists);
    ``choices`` lists the allowed strings (element-wise for string lists).
    """

    name: str
    default: Any
    description: str
    type: Parameter.Type
    range: tuple[float, float] | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = True

    def allowed(self) -> str:
        """What the parameter accepts, in words."""
        text = TYPE_NAMES.get(self.type, self.type.name.lower())
        if self.choices is not None:
            text += ' from ' if self.type == Parameter.Type.STRING_ARRAY else ', one of '
            text += ' | '.join(c if c else "''" for c in self.choices)
        if self.range is not None:
            text += f' in [{self.range[0]}, {self.range[1]}]'
        return text

    def check(self, value: Any) -> None:
        """Raise :class:`ParameterError` unless ``value`` is allowed."""
        items = list(value) if _is_array(self.type) else [value]
        for item in items:
            if self.choices is not None and item not in self.choices:
                raise ParameterError(self.name, value, self.allowed())
            if self.range is not None and not self.range[0] <= item <= self.range[1]:
                raise ParameterError(self.name, value, self.allowed())

    def help_lines(self) -> list[str]:
        """``--help`` text: the name, type, default and allowed values, then the description."""
        head = f'  {self.name} ({self.allowed()}; default {format_value(self.default)})'
        return [head, f'      {self.description}']


def _is_array(kind: Parameter.Type) -> bool:
    return kind in (Parameter.Type.BOOL_ARRAY, Parameter.Type.INTEGER_ARRAY,
                    Parameter.Type.DOUBLE_ARRAY, Parameter.Type.STRING_ARRAY,
                    Parameter.Type.BYTE_ARRAY)


class _Collector:
    """Records the specs of every declared parameter while ``--help`` builds a node."""

    specs: list[ParamSpec] | None = None


def collect_specs(start: bool) -> list[ParamSpec]:
    """Start (``start=True``) or stop recording declared parameters; returns what was seen."""
    seen = _Collector.specs or []
    _Collector.specs = [] if start else None
    return seen


def declare(node: Node, name: str, default: Any, description: str, *,
            range: tuple[float, float] | None = None,  # noqa: A002 - the design's name
            choices: Sequence[str] | None = None, read_only: bool = True,
            type: Parameter.Type | None = None) -> Any:  # noqa: A002
    """Declare one parameter on ``node`` and return its checked value.

    Args:
        node: the node (its parameter overrides come from ``--ros-args`` / params files).
        name: parameter name.
        default: default value; its Python type fixes the parameter type (float defaults
            make float parameters: ``-p x:=5`` is refused, ``-p x:=5.0`` is not).
        description: what the parameter does, with units.
        range: inclusive ``(low, high)`` for numbers (element-wise for numeric lists).
        choices: allowed strings (element-wise for string lists).
        read_only: refuse changes after start (the nodes read parameters once).
        type: the parameter type when ``default`` cannot show it (an empty list).

    Raises:
        ParameterError: the given value has the wrong type, is out of range or not a choice.
    """
    kind = type if type is not None else Parameter.Type.from_parameter_value(default)
    spec = ParamSpec(name, default, description, kind,
                     None if range is None else (range[0], range[1]),
                     None if choices is None else tuple(choices), read_only)
    if _Collector.specs is not None:
        _Collector.specs.append(spec)
    descriptor = ParameterDescriptor(name=name, type=kind.value, description=description,
                                     read_only=read_only, additional_constraints=spec.allowed())
    if range is not None and kind in (Parameter.Type.DOUBLE, Parameter.Type.DOUBLE_ARRAY):
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(range[0]), to_value=float(range[1]), step=0.0)]
    elif range is not None and kind in (Parameter.Type.INTEGER, Parameter.Type.INTEGER_ARRAY):
        descriptor.integer_range = [IntegerRange(
            from_value=int(range[0]), to_value=int(range[1]), step=1)]
    empty_list = isinstance(default, (list, tuple)) and len(default) == 0
    if empty_list and type is None:
        raise TypeError(f'parameter {name}: an empty-list default needs type=')
    try:
        # An empty list has no parameter type of its own: declare the type, unset.
        value = node.declare_parameter(name, kind if empty_list else default,
                                       descriptor).value
    except (InvalidParameterTypeException, InvalidParameterValueException):
        given_value = _given_value(node, name)
        if not (_is_array(kind) and isinstance(given_value, (list, tuple))
                and len(given_value) == 0):
            raise ParameterError(name, given_value, spec.allowed()) from None
        # An empty list given in-process (rclpy calls its type a byte array): allowed.
        value = node.declare_parameter(name, kind, descriptor, ignore_override=True).value
    if value is None:  # unset: not given, or given as an empty list (``:=[]``)
        value = list(default)
    spec.check(value)
    return value


def given(node: Node, name: str) -> bool:
    """Whether ``name`` was set on the command line or in a params file.

    Also true for an explicit empty list (``-p name:=[]`` or ``name: []``), which rcl passes
    on as an unset value.
    """
    return name in getattr(node, '_parameter_overrides', {})


def _given_value(node: Node, name: str) -> Any:
    """The override rclpy refused (command line or params file), as it parsed it."""
    override = getattr(node, '_parameter_overrides', {}).get(name)
    return '?' if override is None else override.value
