"""The one table of the asim graph: its nodes, where each lives, what it reads, how it runs.

scripts/run.sh asks this module which processes to start and with which parameter files
(``python -m asim_ros.graph``); the container loads node classes from it; the parameter check
and the ROS-free closed loop read the same files through it.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

# The robot's physical limits (friction, torque limit) reach every node from this file.
ROBOT_CONFIG = ('asim_description', 'robot')


@dataclass(frozen=True)
class GraphNode:
    package: str
    executable: str
    node_class: str          # MODULE:CLASS, for the composed process ('' if it has a main of its own)
    role: str                # what the process asks of the OS (asim_ros.process)
    configs: tuple           # (package, file) of config/<file>.yaml, in the order they are passed


NODES = {
    'sim': GraphNode('asim_sim', 'sim', 'asim_sim.sim_node:SimNode', 'control',
                     (ROBOT_CONFIG, ('asim_sim', 'sim'))),
    'mpc': GraphNode('asim_mpc', 'mpc', 'asim_mpc.mpc_node:MpcNode', 'planner',
                     # the approximate-simulation design is shared by the interface and the MPC
                     (ROBOT_CONFIG, ('asim_interface', 'interface'), ('asim_mpc', 'mpc'))),
    'interface': GraphNode('asim_interface', 'interface', 'asim_interface.interface_node:InterfaceNode',
                           'control', (ROBOT_CONFIG, ('asim_interface', 'interface'))),
    'wbc': GraphNode('asim_wbc', 'wbc', 'asim_wbc.wbc_node:WbcNode', 'control',
                     (ROBOT_CONFIG, ('asim_wbc', 'wbc'))),
    # The tools drain queues and poll on schedules of their own: each keeps its own process.
    'markers': GraphNode('asim_viz', 'markers', '', 'background', (ROBOT_CONFIG, ('asim_viz', 'markers'))),
    'recorder': GraphNode('asim_bag', 'recorder', '', 'background', (ROBOT_CONFIG, ('asim_bag', 'recorder'))),
}

# The graph of each framework: the standard one has no approximate-simulation interface.
FRAMEWORK_NODES = {'proposed': ('sim', 'mpc', 'interface', 'wbc'), 'standard': ('sim', 'mpc', 'wbc')}
# The 1 kHz chain, which shares one process in the composed deployment.
CONTROL_CHAIN = ('sim', 'interface', 'wbc')
CONTAINER = ('asim_ros', 'container')
# Parameters that run.sh gives every node from its own options, whether or not its YAML has them.
RUN_PARAMETERS = ('framework', 'mode', 'use_sim_time')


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


def nodes_of(framework: str, markers: bool = True, record: bool = True, only: str = '') -> list[str]:
    """The nodes run.sh starts: the framework's graph and the tools, or exactly `only`."""
    if only:
        names = [n for n in only.split(',') if n]
        unknown = [n for n in names if n not in NODES]
        if unknown:
            raise ValueError(f"unknown node '{unknown[0]}' ({', '.join(NODES)})")
        return names
    return [*FRAMEWORK_NODES[framework], *(['markers'] if markers else []), *(['recorder'] if record else [])]


def processes(nodes: list[str], compose: str) -> list[tuple[str, str, str, str, list[str]]]:
    """(process key, role, package, executable, nodes) for each process to start."""
    composed = [n for n in nodes if n in CONTROL_CHAIN] if compose == 'control' else []
    out = []
    if composed:
        out.append(('control', 'control', *CONTAINER, composed))
    out += [(n, NODES[n].role, NODES[n].package, NODES[n].executable, [n]) for n in nodes if n not in composed]
    return out


def main(argv=None) -> int:
    """Print the processes run.sh starts and the parameter files of each node, tab-separated:

        node NAME FILE...
        process KEY ROLE PACKAGE EXECUTABLE NODE...
    """
    parser = argparse.ArgumentParser(prog='python -m asim_ros.graph', description=main.__doc__)
    parser.add_argument('--root', type=Path, help='read the YAML files of this checkout')
    parser.add_argument('--framework', choices=sorted(FRAMEWORK_NODES), default='proposed')
    parser.add_argument('--compose', choices=('control', 'none'), default='control')
    parser.add_argument('--only', default='')
    parser.add_argument('--no-markers', action='store_true')
    parser.add_argument('--no-record', action='store_true')
    args = parser.parse_args(argv)
    try:
        nodes = nodes_of(args.framework, not args.no_markers, not args.no_record, args.only)
    except ValueError as exc:
        print(f'run.sh: {exc}', file=sys.stderr)
        return 2
    for node in nodes:
        print('\t'.join(['node', node, *map(str, parameter_files(node, args.root))]))
    for key, role, package, executable, members in processes(nodes, args.compose):
        print('\t'.join(['process', key, role, package, executable, *members]))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
