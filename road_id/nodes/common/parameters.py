"""Node parameters from one table of :class:`ParamSpec`: descriptors, checks, live changes.

Every parameter is either *live* (a change is validated in the on-set callback and applied after
it, as ros2/demos ``parameters/`` does) or *read-only* (its descriptor says so and rclpy refuses
the change with a reason): never accepted and then ignored.

Double parameters are declared with ``dynamic_typing`` so that an integer literal
(``-p speed_kmh:=80``, ``ros2 param set ... length_m 667``) is accepted; :func:`check_value`
then enforces the type (a number, not a bool or a string), finiteness and the range itself.
Other types are static: a wrong type at start-up becomes a one-line :class:`UserError`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from road_id.errors import UserError

Value = bool | int | float | str | list


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: default, description, accepted values, whether it may change live.

    ``low``/``high`` bound numbers (and each element of a double array), inclusive unless
    ``low_open``/``high_open``; ``choices`` lists the accepted strings.
    """

    default: Value
    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    live: bool = False

    @property
    def kind(self) -> str:
        """ROS parameter type of the default: bool, integer, double, string or double_array."""
        if isinstance(self.default, bool):
            return "bool"
        if isinstance(self.default, int):
            return "integer"
        if isinstance(self.default, float):
            return "double"
        if isinstance(self.default, str):
            return "string"
        return "double_array"

    def value_text(self) -> str:
        """Describe the accepted values in words, e.g. ``>= 0; < 1``."""
        parts = []
        if self.choices:
            parts.append("one of " + ", ".join(repr(c) for c in self.choices))
        if self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high is not None:
            parts.append(f"{'<' if self.high_open else '<='} {self.high:g}")
        return "; ".join(parts)

    def constraint_text(self) -> str:
        """``additional_constraints`` of the descriptor: accepted values, and when it is read."""
        when = "changes live" if self.live else "read at start-up (restart the node to change it)"
        return "; ".join(p for p in (self.value_text(), when) if p)


def descriptor(name: str, spec: ParamSpec) -> ParameterDescriptor:
    """Build the ``ros2 param describe`` view of ``spec``: description, range, read-only flag."""
    d = ParameterDescriptor(
        name=name,
        description=spec.description,
        read_only=not spec.live,
        additional_constraints=spec.constraint_text(),
    )
    if spec.kind == "double":
        d.dynamic_typing = True  # integer literals accepted; check_value enforces the type
        d.floating_point_range = [
            FloatingPointRange(
                from_value=-math.inf if spec.low is None else float(spec.low),
                to_value=math.inf if spec.high is None else float(spec.high),
                step=0.0,
            )
        ]
    elif spec.kind == "integer" and (spec.low is not None or spec.high is not None):
        d.integer_range = [
            IntegerRange(
                from_value=-(2**63) if spec.low is None else int(spec.low),
                to_value=2**63 - 1 if spec.high is None else int(spec.high),
                step=1,
            )
        ]
    elif spec.kind == "double_array":
        d.type = ParameterType.PARAMETER_DOUBLE_ARRAY
    return d


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _in_range(name: str, spec: ParamSpec, v: float) -> str | None:
    if not math.isfinite(v):
        return f"{name} must be finite, got {v}"
    if spec.low is not None and (v <= spec.low if spec.low_open else v < spec.low):
        return f"{name} must be {'>' if spec.low_open else '>='} {spec.low:g}, got {v:g}"
    if spec.high is not None and (v >= spec.high if spec.high_open else v > spec.high):
        return f"{name} must be {'<' if spec.high_open else '<='} {spec.high:g}, got {v:g}"
    return None


def check_value(name: str, spec: ParamSpec, value: object) -> str | None:
    """Return a reason ``value`` is not acceptable for ``name``, or None."""
    kind = spec.kind
    if kind == "double":
        if not _number(value):
            return f"{name} must be a number, got {value!r}"
        return _in_range(name, spec, float(value))
    if kind == "integer":
        if not isinstance(value, int) or isinstance(value, bool):
            return f"{name} must be an integer, got {value!r}"
        return _in_range(name, spec, float(value))
    if kind == "bool":
        return None if isinstance(value, bool) else f"{name} must be true or false, got {value!r}"
    if kind == "string":
        if not isinstance(value, str):
            return f"{name} must be a string, got {value!r}"
        if spec.choices and value not in spec.choices:
            return f"{name} must be one of {', '.join(spec.choices)}, got {value!r}"
        return None
    if isinstance(value, str | bytes) or not all(_number(v) for v in value):
        return f"{name} must be a list of numbers, got {value!r}"
    for v in value:
        reason = _in_range(name, spec, float(v))
        if reason:
            return reason
    return None


def coerce(spec: ParamSpec, value: object) -> Value:
    """``value`` as the spec's Python type (integer literals of doubles become floats)."""
    if spec.kind == "double":
        return float(value)
    if spec.kind == "double_array":
        return [float(v) for v in value]
    return value


def declare_all(node: Node, specs: Mapping[str, ParamSpec]) -> dict[str, Value]:
    """Declare every parameter with its descriptor; the checked, coerced values by name.

    Raises:
        UserError: a value of the wrong type or out of range, with the node name and the reason.
    """
    label = node.get_name()
    values: dict[str, Value] = {}
    for name, spec in specs.items():
        try:
            value = node.declare_parameter(name, spec.default, descriptor(name, spec)).value
        except InvalidParameterTypeException:
            raise UserError(f"{label}: {name} must be of type {spec.kind}") from None
        except InvalidParameterValueException as exc:  # outside the descriptor's range
            detail = str(exc.args[0]).rpartition("Reason: ")[2]
            raise UserError(f"{label}: {name} must be {spec.value_text()} ({detail})") from None
        reason = check_value(name, spec, value)
        if reason:
            raise UserError(f"{label}: {reason}")
        values[name] = coerce(spec, value)
    return values


def live_parameters(
    node: Node,
    specs: Mapping[str, ParamSpec],
    values: dict[str, Value],
    apply: Callable[[Sequence[str]], None],
    extra_check: Callable[[str, Value], str | None] | None = None,
) -> None:
    """Validate live parameter changes, then store them in ``values`` and call ``apply(names)``.

    Read-only ones never reach the callback (rclpy refuses them from the descriptor), nor do
    undeclared names; ``extra_check(name, value)`` adds node-specific refusals.
    """

    def on_set(params) -> SetParametersResult:
        for param in params:
            spec = specs.get(param.name)
            if spec is None:
                continue  # not ours (e.g. use_sim_time): rclpy's own handling
            if not spec.live:
                return SetParametersResult(
                    successful=False,
                    reason=(f"{param.name} is read at start-up; restart the node to change it"),
                )
            reason = check_value(param.name, spec, param.value)
            if reason is None and extra_check is not None:
                reason = extra_check(param.name, coerce(spec, param.value))
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def post_set(params) -> None:
        changed = [p.name for p in params if p.name in specs]
        for name in changed:
            values[name] = coerce(specs[name], node.get_parameter(name).value)
        if changed:
            apply(changed)

    def pre_set(params: list[Parameter]) -> list[Parameter]:
        """Store an integer literal given for a double as a double (``ros2 param get``: double)."""
        return [
            Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            if p.name in specs
            and specs[p.name].kind == "double"
            and p.type_ == Parameter.Type.INTEGER
            else p
            for p in params
        ]

    node.add_pre_set_parameters_callback(pre_set)
    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)
