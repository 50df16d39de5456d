"""Typed ROS parameters read from each package's YAML, the one place their values live.

Nodes declare parameters by type only; the values come from `config/<node>.yaml` passed with
--params-file. A parameter missing from the file, of the wrong type or out of range stops the
node at start-up with a message naming it.
"""
from __future__ import annotations

import math
from pathlib import Path

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.parameter import Parameter

from asim_ros.graph import NODES, RUN_PARAMETERS, parameter_files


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
    param = node.get_parameter(name)
    if param.type_ == Parameter.Type.NOT_SET:
        raise ParameterError(f'parameter {full} is not set '
                             f'(pass the package config with --params-file)')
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


def override_error(item: str, source_root: Path | None = None) -> str:
    """Why the override NODE.PARAM=VALUE would not set a parameter, or '' if it would.

    The nodes take a parameter file entry they do not declare without a word, so a misspelt
    override would leave a run at its defaults: it is checked against the YAML files."""
    import yaml

    who, name, value = _split_override(item)
    if not (who and name and value is not None):
        return f'{item!r} is not NODE.PARAM=VALUE'
    nodes = list(NODES)
    if who not in (*nodes, 'all'):
        return f'{item!r}: unknown node {who!r} (one of {", ".join(nodes)}, or all)'
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError as exc:
        return f'{item!r}: the value is not YAML ({str(exc).splitlines()[0]})'
    known = set()
    current = {}
    for node in (nodes if who == 'all' else [who]):
        names, values = known_parameters(node, source_root)
        known |= names
        current.update(values)
    if name not in known:
        return f'{item!r}: {who} has no parameter {name!r}'
    if _is_number(current.get(name)) and not _is_number(parsed):
        # YAML reads 1e-4 as a string; the node would refuse it, the single-process loop crash.
        return (f'{item!r}: {name} is a number, and YAML reads {value!r} as {type(parsed).__name__}'
                + (' (write exponents with a decimal point, e.g. 1.0e-4)' if isinstance(parsed, str) else ''))
    return ''


def override_errors(items, source_root: Path | None = None) -> list[str]:
    """One line per override of `items` that would not set a parameter (see override_error)."""
    return [f'--set {e}' for e in (override_error(item, source_root) for item in items) if e]


def _split_override(item: str) -> tuple[str, str, str | None]:
    """NODE.PARAM=VALUE as (NODE, PARAM, VALUE); VALUE None without '='."""
    target, equals, value = item.partition('=')
    who, _, name = target.partition('.')
    return who, name, value if equals else None


def known_parameters(node: str, source_root: Path | None = None) -> tuple[set, dict]:
    """(every parameter name `node` takes, the values its files or defaults give them)."""
    values = yaml_parameters(node, (), source_root)
    return set(RUN_PARAMETERS) | values.keys(), values


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def yaml_parameters(node: str, overrides=(), source_root: Path | None = None) -> dict:
    """The parameters `node` gets from scripts/run.sh's YAML files, then NODE.PARAM=VALUE
    overrides (`all.PARAM` for every node): for ROS-free code (scripts/push_sweep.py
    --single-process) and tests. `source_root`: read the YAML of that checkout (config_file)."""
    import yaml

    params = {}
    for path in parameter_files(node, source_root):
        sections = yaml.safe_load(path.read_text())
        for key in ('/**', node):
            params.update((sections.get(key) or {}).get('ros__parameters', {}))
    for item in overrides:
        who, name, value = _split_override(item)
        if who in (node, 'all'):
            params[name] = yaml.safe_load(value)
    return params


def main(argv=None) -> int:
    """python -m asim_ros.params [--root CHECKOUT] NODE.PARAM=VALUE ...: exit 2 with the reasons
    if an override names no parameter (scripts/run.sh checks its --set options this way, against
    the YAML files of its checkout)."""
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    root = None
    if args[:1] == ['--root'] and len(args) >= 2:
        root, args = Path(args[1]), args[2:]
    errors = override_errors(args, root)
    for error in errors:
        print(error, file=sys.stderr)
    return 2 if errors else 0


if __name__ == '__main__':
    raise SystemExit(main())
