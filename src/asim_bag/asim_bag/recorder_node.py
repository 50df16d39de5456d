"""The ``recorder`` node: every topic of the public contract into one MCAP bag (see asim_bag.bag).

Usage (scripts/run.sh starts it; by hand, after ``source scripts/env.sh``)::

    install/asim_bag/lib/asim_bag/recorder --ros-args \
        --params-file src/asim_bag/config/recorder.yaml -p bag_path:=/tmp/run.mcap

Parameters
    In config/recorder.yaml, each with its meaning. An existing bag is never overwritten (the
    node exits with an error); a topic type this installation does not have is skipped with a
    warning.

How messages are taken
    Subscriptions are raw (the CDR bytes as the middleware delivered them, never deserialized).
    The node is not spun by an executor: one loop takes every queued message from every
    subscription each ``poll_period`` and writes them in order of reception. At a few thousand
    messages per second this costs a small fraction of what an executor callback per message
    costs in Python, and the deep reader queues absorb the polling gaps, so nothing is lost while
    the loop sleeps. Because the node does not spin, it serves no parameter services.

QoS
    Reliable, transient-local, KEEP_LAST(``queue_depth``) readers, created at start so that they
    match publishers as soon as those appear. Every publisher of the graph is transient local
    with a history of a few seconds (asim_ros.messages.PUBLISH_QOS): when discovery between the
    recorder and a node is slow, the messages published before they matched still arrive.
    KEEP_LAST (not KEEP_ALL) so that a recorder that falls behind can never block or slow down
    the publishers of the control loop. If a publisher that only offers best effort or volatile
    durability shows up (a reader asking for more would never match it), the topic's reader is
    re-created with what that publisher offers, and a warning says so.

Times (the choice rosbag2 makes too)
    log time     = reception time of the message (the middleware's receive timestamp, system
                   clock, ns since the Unix epoch). Replay paces by it. History that a publisher
                   delivers when it matches the recorder late is logged when it arrives.
    publish time = the publisher's source timestamp (system clock when it was sent).
    sequence     = the publisher's sequence number (mod 2**32).
    Simulation time is not a per-message MCAP field: it is in /clock (recorded like any topic)
    and in every message header, which is where users of sim time look for it. Keeping both
    MCAP times on one clock (the wall clock) keeps them comparable: publish->receive latency is
    simply their difference.

Stopping
    SIGINT or SIGTERM: the loop keeps taking messages until none has arrived for
    ``linger_idle`` seconds (at most ``linger_max``), so that messages in flight when the signal
    came are not lost, then closes the bag: summary, indexes, rosbag2 metadata record (and
    metadata.yaml for a directory bag). A second signal skips the lingering. After a kill -9 the
    bag has no summary; everything up to the last flush is readable (asim_bag.bag.BagReader
    reports it as truncated).
"""
from __future__ import annotations

import importlib
import signal
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Dict, List, Optional, Tuple

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from asim_bag import bag, gaps as recording_gaps
from asim_ros import topics as names
from asim_ros.diagnostics import OK, WARN, Diagnostics
from asim_ros.params import ParameterError, declare
from asim_ros.process import prepare

_POLICY_NAMES = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                    4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                   4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 2: 'manual_by_node',
                   3: 'manual_by_topic', 4: 'unknown', 5: 'best_available'},
}


def qos_to_dict(qos: QoSProfile) -> dict:
    """An rclpy QoS profile (as the graph reports a publisher's offer) in rosbag2's form."""
    def name(kind: str, value) -> str:
        return _POLICY_NAMES[kind].get(int(value), 'unknown')
    return bag.qos_profile(
        history=name('history', qos.history), depth=qos.depth,
        reliability=name('reliability', qos.reliability),
        durability=name('durability', qos.durability),
        deadline_ns=qos.deadline.nanoseconds, lifespan_ns=qos.lifespan.nanoseconds,
        liveliness=name('liveliness', qos.liveliness),
        liveliness_lease_duration_ns=qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


def parse_topic_specs(specs: List[str]) -> List[Tuple[str, str]]:
    """``['/topic:pkg/msg/Type', ...]`` -> ``[('/topic', 'pkg/msg/Type'), ...]``."""
    out = []
    for spec in specs:
        topic, sep, type_name = spec.strip().partition(':')
        if not sep or not topic.startswith('/') or not type_name:
            raise ValueError(f'topic entry {spec!r} is not "/topic:pkg/msg/Type"')
        out.append((topic, bag.normalize_type_name(type_name.strip())))
    return out


def import_message(type_name: str):
    package, namespace, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{namespace}'), name)


class _Topic:
    __slots__ = ('topic', 'type_name', 'msg_type', 'sub', 'reliability', 'durability', 'channel_id',
                 'count', 'warned', 'publishers', 'last_seq', 'gaps', 'stamped', 'judged')

    def __init__(self, topic, type_name, msg_type):
        self.topic = topic
        self.type_name = type_name
        self.msg_type = msg_type
        self.sub = None
        self.reliability = ReliabilityPolicy.RELIABLE
        self.durability = DurabilityPolicy.TRANSIENT_LOCAL
        self.channel_id: Optional[int] = None
        self.count = 0
        self.warned: set = set()
        self.publishers = 0       # matching publishers at the last look at the graph
        self.last_seq = 0
        self.gaps = 0             # messages missing between publisher sequence numbers
        # messages starting with a header (or a clock): stamps for the gap records
        self.stamped = next(iter(msg_type.get_fields_and_field_types()), '') in ('header', 'clock')
        # judged for late delivery: a topic of one publisher (/diagnostics has one per node, and
        # one that ever had several is left alone: their clocks and sequences interleave)
        self.judged = topic != names.DIAGNOSTICS


class Recorder:
    """Raw subscriptions of a node drained into a :class:`asim_bag.bag.BagWriter`."""

    def __init__(self, node, writer: bag.BagWriter, topics: List[Tuple[str, str]],
                 queue_depth: int, gap_threshold: float):
        self.node = node
        self.gap_tracker = recording_gaps.GapTracker(gap_threshold)
        self._gap_channel: Optional[int] = None
        self.writer = writer
        self.queue_depth = queue_depth
        self.log = node.get_logger()
        self.topics: List[_Topic] = []
        self._held: List[tuple] = []    # received after the current pass began: next pass
        for topic, type_name in topics:
            try:
                msg_type = import_message(type_name)
            except (ImportError, AttributeError, ValueError):
                self.log.warning(f'{topic}: message type {type_name} is not installed; '
                                 f'not recording it')
                continue
            entry = _Topic(topic, type_name, msg_type)
            self._subscribe(entry, entry.reliability, entry.durability)
            self.topics.append(entry)

    def _subscribe(self, entry: _Topic, reliability: ReliabilityPolicy,
                   durability: DurabilityPolicy) -> None:
        if entry.sub is not None:
            self.node.destroy_subscription(entry.sub)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.queue_depth,
                         reliability=reliability, durability=durability)
        entry.sub = self.node.create_subscription(entry.msg_type, entry.topic, _never_called,
                                                  qos, raw=True)
        entry.reliability = reliability
        entry.durability = durability

    # -- the hot path ------------------------------------------------------------------------
    def drain(self) -> int:
        """Takes everything queued now; writes it in reception order. Returns how many."""
        pass_start = time.time_ns()
        batch = self._held
        self._held = []
        taken = 0
        for entry in self.topics:
            handle = entry.sub.handle
            msg_type = entry.msg_type
            with handle:
                take = handle.take_message
                while True:
                    got = take(msg_type, True)
                    if got is None:
                        break
                    data, info = got
                    recv = info.get('received_timestamp') or time.time_ns()
                    batch.append((recv, info.get('source_timestamp') or recv,
                                  info.get('publication_sequence_number') or 0, data, entry))
                    taken += 1
        if not batch:
            return 0
        batch.sort(key=_first)
        # Anything received after this pass began may still be overtaken by a message another
        # queue receives before the next pass: keep it for the next pass, so that the file stays
        # in order of reception.
        cut = len(batch)
        while cut and batch[cut - 1][0] >= pass_start:
            cut -= 1
        self._held = batch[cut:]
        self._write(batch[:cut])
        return taken

    def flush_held(self) -> None:
        batch, self._held = self._held, []
        self._write(batch)

    def _write(self, batch) -> None:
        write = self.writer.write
        for recv, sent, seq, data, entry in batch:
            cid = entry.channel_id
            if cid is None:
                cid = self._register(entry)
            write(cid, data, recv, sent, seq)
            entry.count += 1
            # With one publisher on the topic its sequence numbers count every message it
            # sent: a jump is a message the middleware lost (e.g. the publisher's history
            # overflowed before this reader acknowledged). With several, they interleave.
            last = entry.last_seq
            lost = 0
            if seq > last:
                if last and seq > last + 1 and entry.publishers == 1:
                    lost = seq - last - 1
                    entry.gaps += lost
                entry.last_seq = seq
            if entry.judged and entry.publishers == 1:
                for gap in self.gap_tracker.observe(entry.topic, entry.stamped, recv, sent, lost, data):
                    self._write_gap(gap)

    def _write_gap(self, gap: recording_gaps.Gap) -> None:
        """A record of what could not be recorded as it happened, into the bag (asim_bag.gaps)."""
        from rclpy.serialization import serialize_message
        if self._gap_channel is None:
            self._gap_channel = self.writer.add_topic(recording_gaps.TOPIC, recording_gaps.TYPE)
        now = time.time_ns()
        self.writer.write(self._gap_channel, serialize_message(recording_gaps.to_message(gap)), now, now,
                          len(self.gap_tracker.written))
        self.log.warning(f'recording gap: {gap.describe()}')

    def finish_gaps(self) -> None:
        for gap in self.gap_tracker.finish():
            self._write_gap(gap)

    # -- topics and the graph ----------------------------------------------------------------
    def _register(self, entry: _Topic) -> int:
        offers, type_hash = [], ''
        for info in self.node.get_publishers_info_by_topic(entry.topic):
            if info.topic_type == entry.type_name:
                offers.append(qos_to_dict(info.qos_profile))
                type_hash = type_hash or _hash(info)
        entry.publishers = len(offers)
        # None: the hash of the installed type description
        entry.channel_id = self.writer.add_topic(entry.topic, entry.type_name, offers,
                                                 type_hash or None)
        self.log.info(f'recording {entry.topic} ({entry.type_name}, '
                      f'{len(offers)} publisher(s))')
        return entry.channel_id

    def check_graph(self) -> None:
        """Adapts a reader to publishers that offer less (best effort, volatile); warns about
        publishers of another type."""
        for entry in self.topics:
            infos = self.node.get_publishers_info_by_topic(entry.topic)
            entry.publishers = sum(1 for i in infos if i.topic_type == entry.type_name)
            entry.judged = entry.judged and entry.publishers <= 1
            for info in infos:
                if info.topic_type != entry.type_name and info.topic_type not in entry.warned:
                    entry.warned.add(info.topic_type)
                    self.log.warning(f'{entry.topic}: a publisher offers type {info.topic_type},'
                                     f' the recorder expects {entry.type_name}; not recorded')
            offers = [info.qos_profile for info in infos if info.topic_type == entry.type_name]
            best_effort = any(int(q.reliability) == int(ReliabilityPolicy.BEST_EFFORT)
                              for q in offers)
            volatile = any(int(q.durability) == int(DurabilityPolicy.VOLATILE) for q in offers)
            reliability, durability = entry.reliability, entry.durability
            if best_effort and reliability == ReliabilityPolicy.RELIABLE:
                reliability = ReliabilityPolicy.BEST_EFFORT
                self.log.warning(f'{entry.topic}: a publisher offers only best effort; '
                                 f'recording it best effort (messages can be lost)')
            if volatile and durability == DurabilityPolicy.TRANSIENT_LOCAL:
                durability = DurabilityPolicy.VOLATILE
                self.log.warning(f'{entry.topic}: a publisher is volatile; recording it volatile '
                                 f'(what it sent before the recorder matched it is lost)')
            if (reliability, durability) != (entry.reliability, entry.durability):
                self.drain()
                self._subscribe(entry, reliability, durability)

    def counts(self) -> Dict[str, int]:
        return {e.topic: e.count for e in self.topics if e.count}

    def gaps(self) -> Dict[str, int]:
        return {e.topic: e.gaps for e in self.topics if e.gaps}

    def report(self):
        """Status for /diagnostics: the bag, the messages written, and any publisher gaps."""
        counts, gaps = self.counts(), self.gaps()
        lagging, silent = self.gap_tracker.lagging(), self.gap_tracker.silent(time.time_ns())
        values = {'messages': sum(counts.values()), 'topics': len(counts), 'missing': sum(gaps.values()),
                  'gap_records': len(self.gap_tracker.written), 'behind_s': round(max(lagging.values(), default=0.0), 3),
                  'silent_s': round(max(silent.values(), default=0.0), 3)}
        if lagging:
            return WARN, (f'writing {self.writer.bag_path}; behind by up to {values["behind_s"]:.1f} s on '
                          f'{", ".join(sorted(lagging))}'), values
        if silent:
            return WARN, (f'writing {self.writer.bag_path}; nothing received for {values["silent_s"]:.1f} s on '
                          f'{", ".join(sorted(silent))}'), values
        if gaps:
            return WARN, f'writing {self.writer.bag_path}; messages lost on {", ".join(sorted(gaps))}', values
        return OK, f'writing {self.writer.bag_path}', values


def _first(item):
    return item[0]


def _never_called(_msg, _info=None):   # the node is never spun: messages are taken directly
    raise AssertionError('recorder subscriptions are drained, not executed')


def _hash(info) -> str:
    text = str(info.topic_type_hash)
    return '' if text == 'INVALID' else text


def _declare_parameters(node) -> SimpleNamespace:
    """Every recorder parameter, from config/recorder.yaml (run.sh passes it, with bag_path)."""
    kinds = {'framework': str, 'layout': str, 'bag_path': str, 'bag_dir': str, 'topics': 'strings',
             'queue_depth': int, 'compression': str, 'chunk_size': int, 'flush_period': float,
             'poll_period': float, 'graph_period': float, 'linger_idle': float, 'linger_max': float,
             'gap_threshold': float}
    positive = {'queue_depth', 'chunk_size', 'flush_period', 'poll_period', 'graph_period', 'gap_threshold'}
    return SimpleNamespace(**{name: declare(node, name, kind, check=(lambda v: v > 0) if name in positive else None,
                                            why='must be positive')
                              for name, kind in kinds.items()})


def main(args=None) -> int:
    # Our own signal handling: rclpy's would shut the context down at the first SIGINT, before
    # the queues are drained and the bag is closed.
    for line in prepare():
        print(line, file=sys.stderr, flush=True)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signals = []

    def on_signal(signum, _frame):
        signals.append(signum)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    node = rclpy.create_node('recorder', start_parameter_services=False)
    log = node.get_logger()
    writer = None
    code = 0
    try:
        p = _declare_parameters(node)
        path = Path(p.bag_path) if p.bag_path else bag.default_bag_path(p.bag_dir, p.framework, layout=p.layout)
        topics = parse_topic_specs(p.topics)
        writer = bag.BagWriter(path, **bag.writer_arguments(vars(p)),
                               custom_data={'framework': p.framework,
                                            'recorded_by': 'asim recorder'})
        recorder = Recorder(node, writer, topics, queue_depth=p.queue_depth, gap_threshold=p.gap_threshold)
        diagnostics = Diagnostics(node, recorder.report)
        log.info(f'writing {writer.bag_path} ({len(recorder.topics)} topics)')
        print(f'recorder: writing {writer.bag_path}', flush=True)

        wall0, cpu0 = time.monotonic(), time.process_time()
        now = wall0
        next_flush = now + p.flush_period
        next_graph = now + 0.2
        while not signals:
            recorder.drain()
            diagnostics.maybe_publish()
            now = time.monotonic()
            if now >= next_graph:
                recorder.check_graph()
                next_graph = now + p.graph_period
            if now >= next_flush:
                writer.flush()
                next_flush = now + p.flush_period
            time.sleep(p.poll_period)

        # Stop requested: take what is still arriving, then close.
        stop_at = time.monotonic()
        last_data = stop_at
        while len(signals) < 2:
            now = time.monotonic()
            if recorder.drain():
                last_data = now
            elif now - last_data >= p.linger_idle or now - stop_at >= p.linger_max:
                break
            time.sleep(0.002)
        recorder.flush_held()
        recorder.finish_gaps()
        wall, cpu = time.monotonic() - wall0, time.process_time() - cpu0
        counts = recorder.counts()
        writer.close()
        total = sum(counts.values())
        size = writer.file_path.stat().st_size
        log.info(f'closed {writer.bag_path}: {total} messages in {wall:.1f} s '
                 f'({total / wall if wall > 0 else 0:.0f} msg/s), CPU {cpu:.2f} s '
                 f'({100 * cpu / wall if wall > 0 else 0:.0f} %), {size / 1e6:.1f} MB')
        gaps = recorder.gaps()
        for topic, n in sorted(counts.items()):
            lost = f' ({gaps[topic]} missing by publisher sequence numbers)' \
                if topic in gaps else ''
            log.info(f'  {topic}: {n}{lost}')
        marked = recorder.gap_tracker.written
        if marked:
            log.warning(f'{len(marked)} recording gap(s) marked on {recording_gaps.TOPIC} in the bag')
        if gaps:
            log.warning(f'messages were lost before reaching the recorder on '
                        f'{", ".join(sorted(gaps))}: deepen those publishers\' history '
                        f'(KEEP_LAST depth) or lighten the machine')
        print(f'recorder: closed {writer.bag_path} ({total} messages)', flush=True)
    except ParameterError as exc:
        print(f'recorder: {exc}', flush=True)
        code = 2
    except (ValueError, FileExistsError, bag.MessageDefinitionError, OSError) as exc:
        log.error(f'recorder: {exc}')
        print(f'recorder: error: {exc}', file=sys.stderr, flush=True)
        code = 1
    finally:
        if writer is not None and not writer.closed:
            try:
                writer.close()
            except Exception as exc:   # noqa: BLE001  (report, still shut down cleanly)
                print(f'recorder: could not close the bag cleanly: {exc}', file=sys.stderr)
                code = 1
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
