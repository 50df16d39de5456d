"""Small helpers every node uses on messages: stamps as integer nanoseconds, validated joint
states, and a counter of dropped messages by reason (a node never crashes on bad input)."""
from __future__ import annotations

import math
import struct
import time

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from asim_description import robot

NS = 1_000_000_000


def stamp_from_ns(ns: int) -> Time:
    return Time(sec=ns // NS, nanosec=ns % NS)


def set_stamp(stamp: Time, ns: int) -> None:
    """Refill `stamp` in place: the per-step messages are kept and refilled, not rebuilt."""
    stamp.sec, stamp.nanosec = divmod(ns, NS)


def ns_from_stamp(stamp: Time) -> int:
    return stamp.sec * NS + stamp.nanosec


def seconds(stamp: Time) -> float:
    """A stamp (or any sec/nanosec pair, e.g. Clock.clock) in seconds, for figures and reports."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_ns(msg) -> int:
    """Header stamp of a message in integer nanoseconds (exact, so stamps can be matched)."""
    return ns_from_stamp(msg.header.stamp)


class MalformedMessage(ValueError):
    """A message that must be dropped; the text is the reason."""


def joint_order(names, joint_names=robot.ACTUATED_JOINTS) -> list[int] | None:
    """Where each of `joint_names` stands in a message's `names`: None when they are already in
    that order (what asim's own nodes send: no reordering, no sorting, on every message),
    MalformedMessage when they are not the same joints."""
    if tuple(names) == tuple(joint_names):
        return None
    if sorted(names) != sorted(joint_names):
        raise MalformedMessage(f'joint names {list(names)} are not {list(joint_names)}')
    return [list(names).index(n) for n in joint_names]


def joint_vectors(msg, joint_names=robot.ACTUATED_JOINTS) -> tuple[np.ndarray, np.ndarray]:
    """(q, v) of a sensor_msgs/JointState in `joint_names` order, or MalformedMessage."""
    names = msg.name
    if len(msg.position) != len(names) or len(msg.velocity) != len(names):
        raise MalformedMessage('joint state lengths differ from its names')
    q = np.asarray(msg.position, dtype=float)
    v = np.asarray(msg.velocity, dtype=float)
    index = joint_order(names, joint_names)
    if index is not None:
        q, v = q[index], v[index]
    if not (np.isfinite(q).all() and np.isfinite(v).all()):
        raise MalformedMessage('joint state has non-finite values')
    return q, v


def finite(*values: float) -> bool:
    return all(math.isfinite(x) for x in values)


class Throttle:
    """True at most once per `period` s of wall time. rclpy's own log throttling inspects the
    caller's frame on every call, which costs more than a control step; this costs nothing."""

    def __init__(self, period: float = 2.0):
        self.period = period
        self._next = 0.0

    def __call__(self) -> bool:
        now = time.monotonic()
        if now < self._next:
            return False
        self._next = now + self.period
        return True


class DropCounter:
    """Counts dropped messages per reason and logs them at most every few seconds."""

    def __init__(self, logger, period: float = 2.0):
        self.logger = logger
        self.counts: dict[str, int] = {}
        self._throttle = Throttle(period)

    def drop(self, topic: str, reason: str):
        key = f'{topic}: {reason}'
        self.counts[key] = self.counts.get(key, 0) + 1
        if self._throttle():
            self.logger.warn(f'dropped a message on {key} ({self.counts[key]} so far)')

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def peek_stamp_ns(raw: bytes) -> int:
    """Header stamp of a serialized (CDR) message that starts with a std_msgs/Header, read
    without deserializing it: a node that needs one message in ten skips the rest cheaply."""
    if len(raw) < 12:
        raise MalformedMessage('serialized message too short for a header')
    little = raw[1] & 0x01   # CDR encapsulation: 0x0001 little endian, 0x0000 big endian
    sec, nanosec = struct.unpack_from('<iI' if little else '>iI', raw, 4)
    return sec * NS + nanosec


# Subscriptions of the control loop. In realtime they keep only the newest sample: a node that
# falls behind skips to the present instead of answering a backlog of states nobody waits for
# any more (a state pushed out by a foreign message costs one late step, which is counted). In
# lockstep there is one state in flight, so there is no backlog to skip, and a few samples keep
# a burst of foreign (or malformed) messages from pushing out the state the sim waits for.
def control_qos(mode: str) -> QoSProfile:
    return QoSProfile(depth=1 if mode == 'realtime' else 4, reliability=ReliabilityPolicy.RELIABLE)


# Events where every one counts (pushes).
STATE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
# Plans come ten times less often and each one matters to the states of its period: keep a few.
# In lockstep the states wait for their period's plan, so every plan must arrive: reliable. In
# realtime only the newest matters, and a reliable reader that lost one (a datagram dropped on a
# link) would hold every newer plan back until the writer's next heartbeat repaired it: best
# effort, one deep, the next plan replaces a lost one a replanning period later.
PLAN_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def plan_qos(mode: str) -> QoSProfile:
    if mode == 'realtime':
        return QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    return PLAN_QOS


def take_waiting(subscription, msg_type) -> list:
    """Every message waiting in `subscription`'s reader, oldest first, taken now. A node whose
    control step needs a slower input (the plan) takes it at the start of the step, as a
    ros2_control controller reads its reference at the start of its update: in a composed
    process the events executor dispatched the plans late or not at all (measured: 9% of realtime
    steps on a stale plan, plans reaching the interface up to 160 ms after they were published),
    whereas the reader held them in time."""
    handle, taken = subscription.handle, []
    with handle:
        while True:
            got = handle.take_message(msg_type, subscription.raw)
            if got is None:
                return taken
            taken.append(got[0])


# Every publisher of the graph keeps its last seconds of messages for late readers: discovery
# between two given processes sometimes takes seconds here, and a recorder (or a probe) that
# matches a publisher late still receives what it missed. Volatile readers (the controllers)
# are compatible with it and get nothing old.


def history_qos(depth: int) -> QoSProfile:
    """Reliable, transient local, KEEP_LAST(depth): a publisher that keeps its last `depth`
    messages for late readers, or a reader that asks for them."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


PUBLISH_QOS = history_qos(5000)         # 5 s of a 1 kHz topic
PLAN_PUBLISH_QOS = history_qos(500)     # plans (100 Hz, a few kB each): the same 5 s

# How long a publisher that is going away waits for its reliable readers to acknowledge what it
# sent. A sample a busy reader missed is resent only after the writer's next heartbeat, and a
# reliable reader holds back everything after the hole until then. asim's profile sends one every
# 100 ms (asim_ros/profiles/participant.xml); a profile of the user's own may keep Fast DDS's
# default of 3 s, and a wait shorter than that lost the last seconds of a run with the process.
FINAL_ACK_WAIT_S = 8.0


def wait_for_acks(publishers, timeout_s: float = FINAL_ACK_WAIT_S) -> bool:
    """Waits until every reliable reader of `publishers` has acknowledged everything, all of
    them within one shared `timeout_s` (an unresponsive reader costs it once, not once per
    publisher). Returns whether they all did."""
    from rclpy.duration import Duration
    deadline = time.monotonic() + timeout_s
    acked = True
    for pub in publishers:
        remaining = max(0.0, deadline - time.monotonic())
        acked = pub.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9))) and acked
    return acked
