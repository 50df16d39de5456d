"""The one `main` of every asim node: init, spin on the events executor, stop cleanly.

The events executor dispatches a message in about a quarter of the time of the default
single-threaded executor (measured here: 50 us against 225 us per publish and callback), which is
what lets a 1 kHz loop through three Python nodes keep up on two cores.
"""
from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor

from .params import ParameterError


def make_executor():
    return EventsExecutor()


def run_node(node_factory, name: str, spin=None, args=None):
    """Create the node and spin it until a signal; a ParameterError exits with status 2 and
    the message naming the parameter. `spin(node, executor)` replaces the plain spin."""
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        executor = make_executor()
        executor.add_node(node)
        try:
            if spin is None:
                # spin_once in a loop: the events executor's spin() does not return on a signal.
                while rclpy.ok():
                    executor.spin_once(timeout_sec=0.1)
            else:
                spin(node, executor)
        except Exception:  # noqa: BLE001
            # A signal can invalidate the context mid-publish; that is a normal stop.
            if rclpy.ok():
                raise
    except ParameterError as exc:
        print(f'{name}: {exc}', flush=True)
        raise SystemExit(2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            # After a signal the context is gone and with it /rosout: print the summary.
            summary = getattr(node, 'summary', None)
            if summary is not None:
                print(f'[{node.get_name()}] {summary()}', flush=True)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
