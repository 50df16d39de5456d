"""The one `main` of every asim process: init, construct its node(s), spin one events executor,
stop cleanly.

A process holds one node (one process per node) or several (the composed deployment, see
asim_ros.container): each keeps its own name, parameters and topics; they share the executor.
A node with a `drive(executor, idle)` method (the sim, which owns time) runs the process's loop;
otherwise the executor spins until a signal. When the loop ends by itself (the run's duration),
every node's reliable readers are given time to acknowledge the last messages
(asim_ros.messages.wait_for_acks). A node's `idle_work()` (the interface's certificate)
is what can wait: the loop calls it once the urgent callbacks are done (the driver: when the
step's answer is in), so that composed nodes do not hold up each other's answers with it.

The events executor dispatches a message in about a quarter of the time of the default
single-threaded executor (measured here: 50 us against 225 us per publish and callback).
"""
from __future__ import annotations

import os
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor

from asim_ros.messages import wait_for_acks
from asim_ros.params import ParameterError
from asim_ros.process import role_from_environment


def make_executor():
    return EventsExecutor()


def _profiler():
    """cProfile of the process's loop when ASIM_PROFILE names a file prefix (a developer's tool:
    where the time of a control step goes; docs/speed.md)."""
    if not os.environ.get('ASIM_PROFILE'):
        return None
    import cProfile
    profile = cProfile.Profile()
    profile.enable()
    return profile


def run_nodes(factories, name: str, args=None):
    """Construct each `factory()` (in order) and spin them on one executor until a signal or
    until the driving node's loop ends. A ParameterError exits with status 2 and the message
    naming the parameter."""
    role = role_from_environment()

    def say(lines):
        for line in lines:
            print(f'[{name}] {line}', file=sys.stderr, flush=True)

    say(role.prepare())
    rclpy.init(args=args)
    nodes = []
    try:
        for factory in factories:
            nodes.append(factory())
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        drivers = [node for node in nodes if hasattr(node, 'drive')]
        idle_work = [node.idle_work for node in nodes if hasattr(node, 'idle_work')]

        def idle():
            for work in idle_work:
                work()
        say(role.enter_loop())
        profile = _profiler()
        try:
            if drivers:
                drivers[0].drive(executor, idle)
                if rclpy.ok():
                    # The run ended by itself: let reliable readers (the recorder, a test's probe)
                    # take the last messages of every node of this process before its publishers
                    # go with it.
                    if not wait_for_acks([pub for node in nodes for pub in node.publishers]):
                        say(['not every reliable subscriber acknowledged the last messages'])
            else:
                # spin_once in a loop: the events executor's spin() does not return on a signal.
                while rclpy.ok():
                    executor.spin_once(timeout_sec=0.1)
                    idle()
        except Exception:  # noqa: BLE001
            # A signal can invalidate the context mid-publish; that is a normal stop.
            if rclpy.ok():
                raise
        finally:
            if profile is not None:
                profile.disable()
                profile.dump_stats(os.environ['ASIM_PROFILE'] + f'.{os.getpid()}')
    except ParameterError as exc:
        print(f'{name}: {exc}', flush=True)
        raise SystemExit(2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in reversed(nodes):
            # After a signal the context is gone and with it /rosout: print the summary.
            summary = getattr(node, 'summary', None)
            if summary is not None:
                print(f'[{node.get_name()}] {summary()}', flush=True)
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def run_node(node_factory, name: str, args=None):
    """One node in its own process."""
    run_nodes([node_factory], name, args=args)
