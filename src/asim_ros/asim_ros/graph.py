"""The one table of the asim graph: its nodes, where each lives, what it reads, how it runs.

scripts/run.sh asks this module which processes to start and with which parameter files
(``python -m asim_ros.graph``); the container loads node classes from it; asim_ros.config reads
the parameter files it names. Plain Python: no ROS import.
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
    # the contact-consistent anchor layer realises the same design's u_task
    'wbc': GraphNode('asim_wbc', 'wbc', 'asim_wbc.wbc_node:WbcNode', 'control',
                     (ROBOT_CONFIG, ('asim_interface', 'interface'), ('asim_wbc', 'wbc'))),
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
    from asim_ros.config import parameter_files

    for node in nodes:
        print('\t'.join(['node', node, *map(str, parameter_files(node, args.root))]))
    for key, role, package, executable, members in processes(nodes, args.compose):
        print('\t'.join(['process', key, role, package, executable, *members]))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
