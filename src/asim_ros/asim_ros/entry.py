"""The console scripts of the graph's nodes: each imports its node's module itself, then runs its
`main`.

A node's module pulls in rclpy, numpy, scipy, pinocchio or MuJoCo, which take seconds to import.
A graph that stops meanwhile (another node refused its parameters, or Ctrl-C during start-up)
interrupts that import; from a console script that names the module directly, the interrupt
comes out as a traceback of the import machinery, which buries the line that said why the graph
stopped. Here it is one line instead. Each package's setup.py names its function below.
"""
from __future__ import annotations

import importlib
import sys

from asim_ros.graph import NODES

# the exit status of a process stopped by SIGINT, as a shell reports it
INTERRUPTED = 130


def interrupted_while_loading(name: str, what: str) -> SystemExit:
    print(f'{name}: interrupted while loading {what}', file=sys.stderr, flush=True)
    return SystemExit(INTERRUPTED)


def run_main(module_name: str, name: str, args=None):
    """Import `module_name` and run its main(args)."""
    try:
        module = importlib.import_module(module_name)
    except KeyboardInterrupt:
        raise interrupted_while_loading(name, module_name) from None
    return module.main(args)


def run(name: str, args=None):
    """The main of the graph's node `name`."""
    return run_main(NODES[name].module, name, args)


def _main_of(name: str):
    def main(args=None):
        return run(name, args)
    main.__name__ = main.__qualname__ = name
    return main


# One console script per node of the graph, named as its executable in asim_ros.graph.NODES.
sim = _main_of('sim')
mpc = _main_of('mpc')
interface = _main_of('interface')
wbc = _main_of('wbc')
markers = _main_of('markers')
recorder = _main_of('recorder')
