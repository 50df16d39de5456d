"""The one table of the asim graph: its nodes, where each lives, what it reads, how it runs.

The launcher (asim_ros.launch, behind scripts/run.sh) asks it which processes to start and with
which parameter files; the container loads node classes from it; asim_ros.config reads the
parameter files it names. Plain Python: no ROS import.
"""
from __future__ import annotations

from dataclasses import dataclass

# The robot's physical limits (friction, torque limit) reach every node from this file.
ROBOT_CONFIG = ('asim_description', 'robot')


@dataclass(frozen=True)
class GraphNode:
    package: str
    executable: str          # its console script, which runs `main` of `module` (asim_ros.entry)
    module: str
    node_class: str          # class in `module`, for the composed process ('' if it has a main of its own)
    role: str                # what the process asks of the OS (asim_ros.process)
    configs: tuple           # (package, file) of config/<file>.yaml, in the order they are passed

    @property
    def component(self) -> str:
        """MODULE:CLASS, as the container loads it."""
        return f'{self.module}:{self.node_class}' if self.node_class else ''


NODES = {
    'sim': GraphNode('asim_sim', 'sim', 'asim_sim.sim_node', 'SimNode', 'control',
                     (ROBOT_CONFIG, ('asim_sim', 'sim'))),
    'mpc': GraphNode('asim_mpc', 'mpc', 'asim_mpc.mpc_node', 'MpcNode', 'planner',
                     # the approximate-simulation design is shared by the interface and the MPC
                     (ROBOT_CONFIG, ('asim_interface', 'interface'), ('asim_mpc', 'mpc'))),
    'interface': GraphNode('asim_interface', 'interface', 'asim_interface.interface_node', 'InterfaceNode',
                           'control', (ROBOT_CONFIG, ('asim_interface', 'interface'))),
    # the contact-consistent anchor layer realises the same design's u_task
    'wbc': GraphNode('asim_wbc', 'wbc', 'asim_wbc.wbc_node', 'WbcNode', 'control',
                     (ROBOT_CONFIG, ('asim_interface', 'interface'), ('asim_wbc', 'wbc'))),
    # The tools drain queues and poll on schedules of their own: each keeps its own process.
    'markers': GraphNode('asim_viz', 'markers', 'asim_viz.markers_node', '', 'background',
                         (ROBOT_CONFIG, ('asim_viz', 'markers'))),
    'recorder': GraphNode('asim_bag', 'recorder', 'asim_bag.recorder_node', '', 'background',
                          (ROBOT_CONFIG, ('asim_bag', 'recorder'))),
}

# The graph of each framework: the standard one has no approximate-simulation interface.
FRAMEWORK_NODES = {'proposed': ('sim', 'mpc', 'interface', 'wbc'), 'standard': ('sim', 'mpc', 'wbc')}
# The 1 kHz chain, which shares one process in the composed deployment, and that process's name.
CONTROL_CHAIN = ('sim', 'interface', 'wbc')
COMPOSED_PROCESS = 'control'
CONTAINER = ('asim_ros', 'container')
# Parameters that the launcher gives every node from its own options, whether or not its YAML has them.
RUN_PARAMETERS = ('framework', 'mode', 'use_sim_time')


def nodes_of(framework: str, markers: bool = True, record: bool = True, only: str = '') -> list[str]:
    """The nodes a run starts: the framework's graph and the tools, or exactly `only`."""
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
        out.append((COMPOSED_PROCESS, 'control', *CONTAINER, composed))
    out += [(n, NODES[n].role, NODES[n].package, NODES[n].executable, [n]) for n in nodes if n not in composed]
    return out
