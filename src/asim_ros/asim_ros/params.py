"""Typed ROS parameters read from each package's YAML, the one place their values live
(asim_ros.config reads the same files without ROS).

Nodes declare parameters by type only; the values come from `config/<node>.yaml` passed with
--params-file. A parameter missing from the file, of the wrong type or out of range stops the
node at start-up with a message naming it.
"""
from __future__ import annotations

import math

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter


class ParameterError(RuntimeError):
    """A parameter is missing or out of range; the message names it."""


_TYPES = {
    float: Parameter.Type.DOUBLE,
    int: Parameter.Type.INTEGER,
    str: Parameter.Type.STRING,
    bool: Parameter.Type.BOOL,
    'floats': Parameter.Type.DOUBLE_ARRAY,
    'strings': Parameter.Type.STRING_ARRAY,
}


_NUMERIC = (Parameter.Type.INTEGER, Parameter.Type.DOUBLE)
_NUMERIC_ARRAYS = (Parameter.Type.INTEGER_ARRAY, Parameter.Type.DOUBLE_ARRAY)


def declare(node, name: str, kind, description: str = '', check=None, why: str = ''):
    """Declare `name` of the given kind and return its value, validated by `check`.

    Numbers are accepted as integers or doubles (a YAML or command line `3` for `3.0`)."""
    full = f'{node.get_name()}.{name}'
    numeric = kind is float or kind == 'floats'
    descriptor = ParameterDescriptor(description=description, dynamic_typing=numeric)
    try:
        if numeric:
            node.declare_parameter(name, None, descriptor)
        else:
            node.declare_parameter(name, _TYPES[kind], descriptor)
    except Exception as exc:  # noqa: BLE001 - rclpy raises several types for a bad override
        raise ParameterError(f'parameter {full}: {exc}') from exc
    try:
        param = node.get_parameter(name)
    except ParameterUninitializedException:
        param = None        # a statically typed parameter declared without a value, and none given
    if param is None or param.type_ == Parameter.Type.NOT_SET:
        raise ParameterError(f'parameter {full} is not set (pass the package config with --params-file, '
                             f'as scripts/run.sh does)')
    value = param.value
    if kind is float:
        if param.type_ not in _NUMERIC:
            raise ParameterError(f'parameter {full}={value!r} must be a number')
        value = float(value)
    elif kind == 'floats':
        if param.type_ not in _NUMERIC_ARRAYS:
            raise ParameterError(f'parameter {full}={value!r} must be a list of numbers')
        value = [float(x) for x in value]
    if kind is float and not math.isfinite(value):
        raise ParameterError(f'parameter {full}={value} must be finite')
    if kind == 'floats' and not all(math.isfinite(x) for x in value):
        raise ParameterError(f'parameter {full}={value} must be finite')
    if check is not None and not check(value):
        raise ParameterError(f'parameter {full}={value!r} is out of range'
                             + (f': {why}' if why else ''))
    return value
