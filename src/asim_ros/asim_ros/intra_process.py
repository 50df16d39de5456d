"""Intra-process communication for the composed deployment: what rclcpp has and rclpy lacks.

In a process that holds several nodes (asim_ros.container), a message published on a topic
reaches the subscriptions of the same process directly, inside `publish()`, and every other
process through DDS as usual. The process's DDS participant ignores its own endpoints
(`fastdds.ignore_local_endpoints`, profiles/composed_participant.xml), so nothing arrives twice.

Why: through DDS, each hop of the 1 kHz chain (sim -> interface -> wbc -> sim) cost a hand-off
between threads and a deserialization, 40-110 us here, several times per step. Directly, the
chain runs as one call stack within the sim's publish, as ros2_control's controllers run within
one update; the nodes keep their names, parameters and topics, and stay wired by topic names.

A local subscriber receives the publisher's message object itself: it reads what it needs in
its callback and keeps no reference (asim's publishers refill their messages every step).
Only nodes built on `Composable` take part; outside a composed process it changes nothing.
"""
from __future__ import annotations

import os
from collections import Counter, defaultdict
from pathlib import Path

from rclpy.node import Node
from rclpy.serialization import serialize_message

# Every asim process gets profiles/participant.xml (scripts/network.sh); a composed process takes
# composed_participant.xml instead, the same with its own endpoints ignored.
PARTICIPANT_PROFILE = Path(__file__).with_name('profiles') / 'participant.xml'
PROFILE = PARTICIPANT_PROFILE.with_name('composed_participant.xml')


class _Process:
    def __init__(self):
        self.enabled = False
        self.subscribers: dict[str, list] = defaultdict(list)
        self.publishers: Counter = Counter()


_PROCESS = _Process()


def enable(environ=os.environ) -> str:
    """Turn intra-process delivery on for this process, before rclpy.init and before any node is
    made; returns a line saying what was done. A DDS profile file of the user's own is left in
    place, and then delivery stays with DDS."""
    own = environ.get('FASTRTPS_DEFAULT_PROFILES_FILE')
    if own and not _same_file(own, PARTICIPANT_PROFILE):
        return ('intra-process delivery off: FASTRTPS_DEFAULT_PROFILES_FILE is set, so the nodes of this '
                'process reach each other through DDS')
    environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(PROFILE)
    _PROCESS.enabled = True
    return 'intra-process delivery on: the nodes of this process reach each other directly'


def _same_file(path: str, profile: Path) -> bool:
    try:
        return Path(path).read_bytes() == profile.read_bytes()
    except OSError:
        return False


def enabled() -> bool:
    return _PROCESS.enabled


class IntraProcessPublisher:
    """A publisher that also calls the process's own subscribers of its topic."""

    __slots__ = ('publisher', 'local')

    def __init__(self, publisher, local: list):
        self.publisher = publisher
        self.local = local          # shared with the process table: later subscribers are seen

    def publish(self, msg):
        self.publisher.publish(msg)
        for callback, raw in self.local:
            callback(serialize_message(msg) if raw else msg)

    def get_subscription_count(self) -> int:
        return self.publisher.get_subscription_count() + len(self.local)

    def __getattr__(self, name):
        return getattr(self.publisher, name)


class Composable(Node):
    """A node whose publishers and subscriptions take part in intra-process delivery when the
    process has it on (rclpy's own TimeSource subscribes /clock through these methods too)."""

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        publisher = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        if not _PROCESS.enabled:
            return publisher
        _PROCESS.publishers[publisher.topic_name] += 1
        return IntraProcessPublisher(publisher, _PROCESS.subscribers[publisher.topic_name])

    def create_subscription(self, msg_type, topic, callback, qos_profile, *, raw=False, **kwargs):
        subscription = super().create_subscription(msg_type, topic, callback, qos_profile, raw=raw, **kwargs)
        if _PROCESS.enabled:
            _PROCESS.subscribers[subscription.topic_name].append((callback, raw))
        return subscription

    def publisher_count(self, subscription) -> int:
        """Publishers of the subscription's topic, in this process and elsewhere."""
        return subscription.get_publisher_count() + _PROCESS.publishers[subscription.topic_name]
