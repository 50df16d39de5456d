"""The parameter files of the graph read without ROS: which files a node gets (in the order
scripts/run.sh passes them), the values they give it, and the check of NODE.PARAM=VALUE
overrides. The YAML files are the one place parameter values live; the ROS-free code (the
closed loop, the experiments, the unit tests) takes its values from here, the nodes from ROS.

    python -m asim_ros.config [--root CHECKOUT] NODE.PARAM=VALUE ...

exits 2 with the reasons when an override names no parameter (the launcher, asim_ros.launch,
checks run.sh's --set options with the same function, against the YAML files of its checkout).
"""
from __future__ import annotations

from pathlib import Path

from asim_ros.graph import NODES, RUN_PARAMETERS


def config_file(package: str, name: str, source_root: Path | None = None) -> Path:
    """Path of `config/<name>.yaml` of an asim package: in the checkout at `source_root` (the
    files scripts/run.sh passes), else installed, else in the source tree of this module."""
    if source_root is not None:
        return Path(source_root) / 'src' / package / 'config' / f'{name}.yaml'
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory(package)) / 'config' / f'{name}.yaml'
        if path.exists():
            return path
    except Exception:  # noqa: BLE001 - not installed: the source tree
        pass
    return Path(__file__).resolve().parents[2] / package / 'config' / f'{name}.yaml'


def parameter_files(node: str, source_root: Path | None = None) -> list[Path]:
    """The YAML files `node` is started with, in order (later ones win)."""
    return [config_file(package, name, source_root) for package, name in NODES[node].configs]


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


def presets(source_root: Path | None = None) -> dict[str, dict]:
    """The named override sets of asim_ros's config/presets.yaml: {name: {'about': what it is,
    'set': [NODE.PARAM=VALUE, ...]}}."""
    import yaml

    return yaml.safe_load(config_file('asim_ros', 'presets', source_root).read_text())


def preset_overrides(name: str, source_root: Path | None = None) -> list[str]:
    """The NODE.PARAM=VALUE overrides the preset `name` stands for, in order; ValueError naming
    the presets when there is none of that name."""
    known = presets(source_root)
    if name not in known:
        raise ValueError(f'unknown preset {name!r} (one of {", ".join(known)})')
    return list(known[name]['set'])


def expand_presets(items, source_root: Path | None = None) -> list[str]:
    """NODE.PARAM=VALUE overrides from `items`, in which ('preset', NAME) stands for the overrides of
    that preset at its place (how scripts/_cli.py keeps --preset among the --set options while it
    parses without this module); ValueError for an unknown preset."""
    out = []
    for item in items:
        out += preset_overrides(item[1], source_root) if isinstance(item, tuple) else [item]
    return out


def checked_overrides(items, source_root: Path | None = None) -> list[str]:
    """The overrides of `items` with their presets expanded (expand_presets), each checked against
    the YAML (override_errors); ValueError saying what is wrong otherwise: a tool's --set and
    --preset options, ready for run.sh or the single-process loop."""
    try:
        overrides = expand_presets(items, source_root)
    except ValueError as exc:
        raise ValueError(f'--preset: {exc}') from None
    errors = override_errors(overrides, source_root)
    if errors:
        raise ValueError('; '.join(errors))
    return overrides


def known_parameters(node: str, source_root: Path | None = None) -> tuple[set, dict]:
    """(every parameter name `node` takes, the values its files or defaults give them)."""
    values = yaml_parameters(node, (), source_root)
    return set(RUN_PARAMETERS) | values.keys(), values


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def yaml_parameters(node: str, overrides=(), source_root: Path | None = None) -> dict:
    """The parameters `node` gets from scripts/run.sh's YAML files, then NODE.PARAM=VALUE
    overrides (`all.PARAM` for every node): for ROS-free code (scripts/push_sweep.py
    --single-process) and tests. `source_root`: read the YAML of that checkout (see config_file)."""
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
    """The command line of the module docstring."""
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
