"""Starting the asim graph from Python as a user would (through scripts/run.sh) and watching it
from a probe node: shared by the integration tests, the benchmarks and the push sweep.

Each graph runs in its own ROS domain and its own process group; `stop()` always tears every
process down, hard if it has to.
"""
from __future__ import annotations

import itertools
import os
import signal
import subprocess
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

from asim_msgs.srv import Push
from asim_ros.launch import log_excerpt
from asim_ros.messages import history_qos
from asim_ros.services import answer, answers_reach_us, spin_until
from asim_ros.topics import PUSH_SERVICE

ROOT = Path(os.environ.get('ASIM_ROOT', Path(__file__).resolve().parents[3]))
# The probe's node name: what a graph started with `--wait-for PROBE_NODE` waits for.
PROBE_NODE = f'test_probe_{os.getpid()}'
_domains = itertools.count()


def set_arguments(sets) -> list[str]:
    """run.sh's arguments for NODE.PARAM=VALUE overrides."""
    return [argument for override in sets for argument in ('--set', override)]


def domain_range() -> range:
    """The ROS domains the graphs started from here choose from: 101-200, or LO-HI from the
    environment variable ASIM_DOMAIN_RANGE (for a machine whose users share out the domains)."""
    text = os.environ.get('ASIM_DOMAIN_RANGE', '')
    if not text:
        return range(101, 201)
    try:
        lo, hi = (int(x) for x in text.split('-'))
    except ValueError:
        raise ValueError(f'ASIM_DOMAIN_RANGE must be LO-HI, got {text!r}') from None
    if not 0 <= lo <= hi <= 232:
        raise ValueError(f'ASIM_DOMAIN_RANGE {text!r} is not within the ROS domains 0-232')
    return range(lo, hi + 1)


def unique_domain_id() -> int:
    """A ROS domain no other test run (nor a developer's graph on domain 0) is using; successive
    calls of one process give different domains (as many as the range holds)."""
    domains = domain_range()
    return domains[(os.getpid() * 13 + next(_domains)) % len(domains)]


def _default_sigint():
    # A runner started in the background (`cmd &` in a script) ignores SIGINT, its children
    # inherit that, and bash cannot trap a signal ignored on entry: run.sh would not stop on
    # Ctrl-C (stop()) and its nodes would be killed without their summaries.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Graph:
    """scripts/run.sh in its own process group, with its output kept in a log file."""

    def __init__(self, tmp_path: Path, *args: str, domain_id: int | None = None, prefix: tuple = (),
                 name: str = ''):
        # prefix: a command run.sh runs under (e.g. `ip netns exec NS`); name: for the log file
        self.domain_id = domain_id if domain_id is not None else unique_domain_id()
        self.log_path = tmp_path / f'run_{self.domain_id}{name}.log'
        self.pid_file = tmp_path / f'pids_{self.domain_id}{name}.txt'
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain_id),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ASIM_PID_FILE=str(self.pid_file),
                   ASIM_PARENT_PID=str(os.getpid()))
        self._log = open(self.log_path, 'w')
        self.proc = subprocess.Popen([*prefix, str(ROOT / 'scripts' / 'run.sh'), *args], stdout=self._log,
                                     stderr=subprocess.STDOUT, env=env, start_new_session=True,
                                     preexec_fn=_default_sigint)

    def log(self) -> str:
        if not self._log.closed:       # stop() closes it; the file stays
            self._log.flush()
        return self.log_path.read_text()

    def excerpt(self, lines: int = 40) -> str:
        """What of the log says why the graph stopped (asim_ros.launch.log_excerpt)."""
        return log_excerpt(self.log(), lines)

    def wait(self, timeout: float) -> int:
        return self.proc.wait(timeout=timeout)

    def stop(self, sig=signal.SIGINT, timeout: float = 30.0) -> int | None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, sig) if sig != signal.SIGINT else self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                pass
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)
        self._kill_leftover_nodes()
        self._log.close()
        return self.proc.returncode

    def node_pids(self) -> dict[str, int]:
        if not self.pid_file.exists():
            return {}
        pairs = (line.split() for line in self.pid_file.read_text().splitlines() if line.strip())
        return {name: int(pid) for name, pid in pairs}

    def _kill_leftover_nodes(self):
        # run.sh stops its nodes itself; this only matters if run.sh was killed hard.
        for pid in self.node_pids().values():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


class Probe:
    """A test-side node in the graph's domain that records topics and calls services."""

    def __init__(self, domain_id: int, name: str = PROBE_NODE):
        """`name` is what `run.sh --wait-for` looks for; a second probe in the same domain needs
        another one (two nodes of one name make every node's rosout complain)."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        # The events executor takes a message in about a quarter of the default executor's time
        # (asim_ros.node_main): a probe reading two 1 kHz topics on a busy machine fell seconds
        # behind with the default one, and a reader more than its depth behind loses states.
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        # Its queue is first come, first served: an answer would wait behind every message
        # queued before it. Service calls go through a node and an executor of their own.
        self.caller = rclpy.create_node(f'{name}_caller', context=self.context)
        self.call_executor = SingleThreadedExecutor(context=self.context)
        self.call_executor.add_node(self.caller)
        self.received: dict[str, list] = {}
        self._readers: dict[str, object] = {}
        self._clients: dict[tuple, object] = {}     # (type, service): its client, in the order made
        self._confirmed: set[tuple] = set()         # those known to get their answers

    def record(self, msg_type, topic: str, depth: int = 1000, history: bool = True):
        """Keeps every message of `topic`. With `history` the reader is transient local, like
        the graph's publishers: what they sent before the probe matched them still arrives."""
        self.received[topic] = []
        qos = history_qos(depth) if history else QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self._readers[topic] = self.node.create_subscription(msg_type, topic, self.received[topic].append, qos)
        return self.received[topic]

    def stop_recording(self, topic: str):
        """Drops the reader `record` made for `topic` (what it received stays with the caller)."""
        self.node.destroy_subscription(self._readers.pop(topic))
        self.received.pop(topic, None)

    def announce(self, msg_type, topic: str):
        """Subscribes `topic` at the least cost, so that this probe counts as its subscriber (what
        `run.sh --wait-for` waits for): raw, best effort, one deep, every message discarded. A
        probe that took every message of a 1 kHz topic it does not need would fall behind a fast
        lockstep, and the writers' histories would then overwrite what it had not yet received
        of the topics it records."""
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(msg_type, topic, lambda _: None, qos, raw=True)

    def spin_until(self, predicate, timeout: float, what: str = 'condition', executor=None):
        executor = executor or self.executor
        if not spin_until(predicate, timeout, lambda seconds: executor.spin_once(timeout_sec=seconds)):
            raise AssertionError(f'timed out after {timeout} s waiting for {what}')

    def call(self, srv_type, name: str, request, timeout: float = 10.0):
        """The answer of the sim's service `name` to `request`. A new client's first answers can
        be lost (asim_ros.services), so each service keeps one client, confirmed before its
        first request."""
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.caller.create_client(srv_type, name)
        client = self._clients[key]
        self.spin_until(lambda: client.service_is_ready(), timeout, f'service {name}', self.call_executor)
        if key not in self._confirmed:
            self._confirm_clients(timeout)
        response = answer(client, request, timeout, self._spin_calls)
        if response is None:
            raise AssertionError(f'timed out after {timeout} s waiting for the answer from {name}')
        return response

    def _spin_calls(self, seconds: float):
        self.call_executor.spin_once(timeout_sec=seconds)

    def _confirm_clients(self, timeout: float):
        # from a client of /asim/push announced after every client so far
        probe = self.caller.create_client(Push, PUSH_SERVICE)
        try:
            self.spin_until(lambda: probe.service_is_ready(), timeout, f'service {PUSH_SERVICE}', self.call_executor)
            known = set(self._clients)
            if not answers_reach_us(probe, timeout, self._spin_calls):
                raise AssertionError(f'no answer from {PUSH_SERVICE} reached the probe within {timeout} s')
            self._confirmed = known
        finally:
            self.caller.destroy_client(probe)

    def close(self):
        self.executor.shutdown()
        self.call_executor.shutdown()
        self.caller.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
