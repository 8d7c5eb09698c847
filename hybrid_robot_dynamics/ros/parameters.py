"""The library's declaration table (:mod:`hybrid_robot_dynamics.params`) as rclpy parameters.

* :func:`descriptor` -- a :class:`ParameterDescriptor` per :class:`ParamSpec`: description with
  unit and valid range, ``FloatingPointRange`` for a bounded double, ``read_only`` as declared;
* :func:`declare_table` -- declares a whole table on a node, taking an *integer* override
  (params file or ``-p``) for a double parameter as the equal double, and turning any other
  wrong-typed override into one :class:`ParameterError` naming the parameter;
* :func:`integers_to_doubles` -- the pre-set parameters callback's conversion (``ros2 param set
  /inverse_dynamics inertia.cylinder_mass 2`` is taken as 2.0); bools and strings are left
  alone so the parameter's static type refuses them;
* :func:`refuse_unknown_overrides` -- a params-file or ``-p`` name the node does not declare
  is an error naming it and the closest declared name (a misspelling must not leave the
  default in force unnoticed).
"""

from __future__ import annotations

import sys
from typing import Any, Iterable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from ..errors import ParameterError
from ..params import (BOOL, DOUBLE, DOUBLE_ARRAY, INTEGER, STRING, ParamSpec, coerce,
                      unknown_reason)

_ROS_TYPE = {
    DOUBLE: Parameter.Type.DOUBLE,
    DOUBLE_ARRAY: Parameter.Type.DOUBLE_ARRAY,
    STRING: Parameter.Type.STRING,
    INTEGER: Parameter.Type.INTEGER,
    BOOL: Parameter.Type.BOOL,
}

_TYPE_WORD = {
    Parameter.Type.NOT_SET: 'nothing', Parameter.Type.BOOL: 'a bool',
    Parameter.Type.INTEGER: 'an integer', Parameter.Type.DOUBLE: 'a double',
    Parameter.Type.STRING: 'a string', Parameter.Type.BYTE_ARRAY: 'a byte array',
    Parameter.Type.BOOL_ARRAY: 'a bool array', Parameter.Type.INTEGER_ARRAY: 'an integer array',
    Parameter.Type.DOUBLE_ARRAY: 'a double array', Parameter.Type.STRING_ARRAY: 'a string array',
}


def ros_type(spec: ParamSpec) -> Parameter.Type:
    """The rclpy parameter type of a declared parameter."""
    return _ROS_TYPE[spec.type]


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The descriptor of one declared parameter (what ``ros2 param describe`` shows)."""
    unit = f' [{spec.unit}]' if spec.unit else ''
    d = ParameterDescriptor(
        name=spec.name,
        type=ros_type(spec).value,
        description=f'{spec.description}{unit}',
        additional_constraints=f'{spec.range_text()}'
        + ('; write doubles with a decimal point, e.g. 2.0 (an integer is converted)'
           if spec.type in (DOUBLE, DOUBLE_ARRAY) else ''),
        read_only=spec.read_only,
        dynamic_typing=False,
    )
    if spec.type == DOUBLE and (spec.low is not None or spec.high is not None):
        # rclpy ranges are inclusive; an open lower bound (> low) is enforced by the model.
        d.floating_point_range = [FloatingPointRange(
            from_value=float(spec.low) if spec.low is not None else -sys.float_info.max,
            to_value=float(spec.high) if spec.high is not None else sys.float_info.max,
            step=0.0)]
    if spec.type == INTEGER and (spec.low is not None or spec.high is not None):
        d.integer_range = [IntegerRange(
            from_value=int(spec.low) if spec.low is not None else -2 ** 63,
            to_value=int(spec.high) if spec.high is not None else 2 ** 63 - 1, step=1)]
    return d


def integers_to_doubles(specs: dict[str, ParamSpec],
                        parameters: list[Parameter]) -> list[Parameter]:
    """``parameters`` with an INTEGER value for a double parameter replaced by the equal
    DOUBLE (and an INTEGER_ARRAY for a double array by a DOUBLE_ARRAY). Anything else is
    returned unchanged (a string or bool is then refused by the parameter's static type)."""
    out = []
    for p in parameters:
        spec = specs.get(p.name)
        if spec is not None:
            converted = _convert(spec, p)
            if converted is not None:
                p = converted
        out.append(p)
    return out


def _convert(spec: ParamSpec, p: Parameter) -> Parameter | None:
    if spec.type == DOUBLE and p.type_ == Parameter.Type.INTEGER:
        return Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
    if spec.type == DOUBLE_ARRAY and p.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
    return None


def describe_type(p: Parameter) -> str:
    """'a string', 'an integer', ... for messages."""
    return _TYPE_WORD.get(p.type_, str(p.type_))


def checked_value(spec: ParamSpec, p: Parameter, table=None) -> Any:
    """The value of the rclpy parameter ``p`` checked against its declaration: the ROS type
    first (after :func:`integers_to_doubles`), then :func:`..params.coerce` (against
    ``table`` if given). Raises :class:`..errors.ParameterError` naming the parameter and the
    value (quoted at a bounded length)."""
    if p.type_ != ros_type(spec):
        raise ParameterError(p.name, p.value,
                             f'expected {spec.type}, got {describe_type(p)}')
    value = list(p.value) if spec.type == DOUBLE_ARRAY else p.value
    return coerce(p.name, value, table)


def declare_table(node, table: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare every parameter of ``table`` on ``node`` with its descriptor and return
    ``{name: value}``.

    An integer override (params file, ``-p``) for a double parameter is converted to the equal
    double before declaring (rclpy would otherwise raise ``InvalidParameterTypeException``);
    the conversion edits ``node._parameter_overrides``, the one place rclpy keeps them.
    Any other wrong type or an out-of-range value raises :class:`ParameterError` naming the
    parameter and the value, with a hint to write e.g. ``2.0``.
    """
    overrides = getattr(node, '_parameter_overrides', {})
    values: dict[str, Any] = {}
    for spec in table:
        given = overrides.get(spec.name)
        if given is not None:
            converted = _convert(spec, given)
            if converted is not None:
                overrides[spec.name] = converted
                node.get_logger().info(
                    f'parameter {spec.name}: integer {given.value!r} taken as '
                    f'{converted.value!r} (write doubles with a decimal point, e.g. 2.0)')
                given = converted
        default = list(spec.default) if isinstance(spec.default, list) else spec.default
        try:
            p = node.declare_parameter(spec.name, default, descriptor(spec))
        except InvalidParameterTypeException:
            want = {DOUBLE: 'a double (write e.g. 2.0)',
                    DOUBLE_ARRAY: f'an array of {spec.length} doubles (write e.g. [0.0, 1.0])',
                    STRING: f'a string, {spec.range_text()}',
                    INTEGER: f'an integer, {spec.range_text()}',
                    BOOL: 'a bool (true or false)'}[spec.type]
            raise ParameterError(spec.name, given.value if given is not None else None,
                                 f'expected {want}, got {describe_type(given)} in the '
                                 'parameter overrides (params file or -p)') from None
        except InvalidParameterValueException as err:
            raise ParameterError(spec.name, given.value if given is not None else None,
                                 f'must be {spec.range_text()} ({err})') from None
        values[spec.name] = p.value
    return values


def refuse_unknown_overrides(node, known: Iterable[str]) -> None:
    """Raise :class:`ParameterError` for the first override of ``node`` (params file or
    ``-p``) that names no parameter declared on it -- neither one of ``known`` (call after
    declaring them) nor one of rclpy's own (``use_sim_time``,
    ``start_type_description_service``). The reason gives the closest of ``known`` and
    ``use_sim_time``."""
    overrides = getattr(node, '_parameter_overrides', {})
    unknown = sorted(n for n in overrides if not node.has_parameter(n))
    if unknown:
        name = unknown[0]
        more = f' (and {len(unknown) - 1} more unknown)' if len(unknown) > 1 else ''
        raise ParameterError(name[:200], None,
                             unknown_reason(name, [*known, 'use_sim_time']) + more)
