"""The composed deployment: several asim nodes in one process, on one executor.

    container --node NODE [--ros-args ...] [--node NODE [--ros-args ...]] ...

Each `--node` names a node of the graph (sim, interface, wbc, mpc), or any node class as
MODULE:CLASS (a component, as rclcpp_components loads by name), followed by the ROS
arguments of that node alone: its name remap, parameter files and overrides, exactly those that
it would get in a process of its own. The nodes keep their names, parameters, topics and
diagnostics, and stay wired by their topics; what composition removes is the crossing of
process boundaries (and the scheduler) at every step of the 1 kHz chain.

The container imports the classes by name, so it depends on no controller package itself.
scripts/run.sh starts one with sim, interface and wbc (`--compose control`, the default).
"""
from __future__ import annotations

import importlib
import sys

from asim_ros.entry import interrupted_while_loading
from asim_ros.graph import NODES


# The classes of the graph's nodes that can share a process (the recorder and the markers node
# have mains of their own: they drain queues and poll on their own schedules).
NODE_CLASSES = {name: node.component for name, node in NODES.items() if node.component}


class UsageError(ValueError):
    pass


def parse(argv: list[str]) -> list[tuple[str, list[str]]]:
    """[(MODULE:CLASS, node arguments)] from the command line."""
    specs: list[tuple[str, list[str]]] = []
    for arg in argv:
        if arg == '--node':
            specs.append(('', []))
        elif not specs:
            raise UsageError(f'expected --node NODE first, got {arg!r}')
        elif not specs[-1][0]:
            target = NODE_CLASSES.get(arg, arg)
            if ':' not in target:
                raise UsageError(f'--node takes one of {", ".join(NODE_CLASSES)} or MODULE:CLASS, got {arg!r}')
            specs[-1] = (target, [])
        else:
            specs[-1][1].append(arg)
    if not specs or any(not target for target, _ in specs):
        raise UsageError('usage: container --node NODE [--ros-args ...] ...')
    return specs


def load(target: str):
    module_name, _, class_name = target.partition(':')
    try:
        return getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError) as exc:
        raise UsageError(f'cannot load node class {target}: {exc}') from exc


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    try:
        specs = [(load(target), args) for target, args in parse(argv)]
        # rclpy and the nodes' modules (scipy, pinocchio, MuJoCo) take seconds to import, and a
        # graph that stops meanwhile (another node refused its parameters) would bury its cause
        # under a traceback of the import: they are imported here, where the interrupt is caught.
        from asim_ros import intra_process
        from asim_ros.node_main import run_nodes
    except UsageError as exc:
        print(f'container: {exc}', file=sys.stderr)
        raise SystemExit(2)
    except KeyboardInterrupt:
        raise interrupted_while_loading('container', 'its nodes') from None
    print(f'[container] {intra_process.enable()}', file=sys.stderr, flush=True)
    factories = [lambda cls=cls, args=args: cls(cli_args=args) for cls, args in specs]
    run_nodes(factories, 'container', args=[sys.argv[0]])


if __name__ == '__main__':
    main()
