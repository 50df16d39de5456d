"""What the recorder could not record as it happened, marked in the bag itself.

Across a network a topic can stop arriving (a cut link) or fall behind (a link thinner than the
recording) while its publisher goes on. Reliable delivery then brings the messages late, or the
publisher's history overflows first and they never come. A bag that held only what arrived would
look complete in the first case and silently miss a stretch in the second. So the recorder marks
both, as records of its own on /asim/recording_gaps (diagnostic_msgs/DiagnosticArray, one
status per record, level WARN), written straight into the bag:

- ``late``: messages that arrived more than ``threshold`` seconds later than the topic usually
  takes (reception minus source time, beyond the smallest seen on that topic, so that an
  offset between the two hosts' clocks cancels out);
- ``lost``: messages that never arrived (the publisher's sequence numbers jump).

Only topics with one publisher are judged (their sequence numbers and source times are one
clock's). A record is written when its episode ends (for ``late``, once a message arrives
within half the threshold again; ``lost`` stretches less than ``merge`` seconds apart are one
record), or at the end of the recording, marked ``ongoing``. Each gives the topic, the kind,
how many messages, the largest delay, the reception times (wall clock, ns) and the header
stamps (simulation time, ns) of the affected stretch, where the topic's messages have a header.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Dict, List, Optional

from asim_ros import topics
from asim_ros.messages import MalformedMessage, peek_stamp_ns

TOPIC = topics.RECORDING_GAPS
TYPE = topics.TYPES[TOPIC]


@dataclass
class Gap:
    topic: str
    kind: str                       # 'late' or 'lost'
    messages: int                   # late: how many arrived late; lost: how many never arrived
    first_log_ns: int               # reception (wall clock) of the first message concerned ...
    last_log_ns: int                # ... and of the last (lost: the first one after the loss)
    from_stamp_ns: Optional[int]    # simulation time of the stretch: late, first and last late
    to_stamp_ns: Optional[int]      # message; lost, the messages before and after the loss
    max_delay_s: float = 0.0        # late: the largest delay beyond the topic's usual one
    ongoing: bool = False           # still late when the recording ended

    def describe(self) -> str:
        span = ''
        if self.from_stamp_ns is not None and self.to_stamp_ns is not None:
            span = f' (simulation time {self.from_stamp_ns / 1e9:.3f}-{self.to_stamp_ns / 1e9:.3f} s)'
        if self.kind == 'late':
            return (f'{self.topic}: {self.messages} messages arrived up to {self.max_delay_s:.2f} s late'
                    f'{span}{", still late at the end of the recording" if self.ongoing else ""}')
        return f'{self.topic}: {self.messages} messages lost{span}'


class _Episode:
    __slots__ = ('messages', 'first_log', 'last_log', 'from_stamp', 'to_stamp', 'max_excess')

    def __init__(self, recv, stamp, messages=0):
        self.messages = messages
        self.first_log = self.last_log = recv
        self.from_stamp = self.to_stamp = stamp
        self.max_excess = 0


class _State:
    __slots__ = ('min_delay', 'late', 'lost', 'last_stamp', 'last_recv', 'interval')

    def __init__(self, delay, recv):
        self.min_delay = delay
        self.late: Optional[_Episode] = None
        self.lost: Optional[_Episode] = None
        self.last_stamp: Optional[int] = None
        self.last_recv = recv
        self.interval = None          # smoothed time between receptions (ns)


class GapTracker:
    """Watches every message the recorder writes; returns the records of episodes that ended.
    `threshold`: the recorder's gap_threshold (config/recorder.yaml)."""

    def __init__(self, threshold: float, merge: float = 1.0):
        self.threshold_ns = int(threshold * 1e9)
        self.merge_ns = int(merge * 1e9)
        self._topics: Dict[str, _State] = {}
        self.written: List[Gap] = []

    def observe(self, topic: str, stamped: bool, recv: int, sent: int, lost: int, data: bytes) -> List[Gap]:
        """One message of a single-publisher topic: its reception and source times (ns), how
        many messages its sequence number says were lost just before it, its CDR bytes."""
        delay = recv - sent
        state = self._topics.get(topic)
        if state is None:
            state = self._topics[topic] = _State(delay, recv)
        else:
            gap = recv - state.last_recv
            state.interval = gap if state.interval is None else 0.9 * state.interval + 0.1 * gap
            state.last_recv = recv
        if delay < state.min_delay:
            state.min_delay = delay
        excess = delay - state.min_delay
        stamp = None
        if stamped:
            try:
                stamp = peek_stamp_ns(data)
            except MalformedMessage:
                stamp = None
        done: List[Gap] = []
        late = state.late
        if excess > self.threshold_ns or (late is not None and excess > self.threshold_ns // 2):
            if late is None:
                late = state.late = _Episode(recv, stamp)
            late.messages += 1
            late.last_log, late.to_stamp = recv, stamp
            late.max_excess = max(late.max_excess, excess)
        elif late is not None:
            done.append(self._close(topic, 'late', late))
            state.late = None
        gone = state.lost
        if gone is not None and (lost or recv - gone.last_log > self.merge_ns):
            if lost and recv - gone.last_log <= self.merge_ns:
                gone.messages += lost
                gone.last_log, gone.to_stamp = recv, stamp
                lost = 0
            else:
                done.append(self._close(topic, 'lost', gone))
                state.lost = None
        if lost:
            gone = state.lost = _Episode(recv, state.last_stamp, lost)
            gone.to_stamp = stamp
        state.last_stamp = stamp
        return done

    def _close(self, topic: str, kind: str, episode: _Episode, ongoing: bool = False) -> Gap:
        gap = Gap(topic, kind, episode.messages, episode.first_log, episode.last_log, episode.from_stamp,
                  episode.to_stamp, round(episode.max_excess / 1e9, 3), ongoing)
        self.written.append(gap)
        return gap

    def lagging(self) -> Dict[str, float]:
        """Topics late right now, with how late (s) at most so far."""
        return {t: s.late.max_excess / 1e9 for t, s in self._topics.items() if s.late is not None}

    def silent(self, now_ns: int) -> Dict[str, float]:
        """Topics that came steadily (ten or more messages per threshold) and from which nothing
        has arrived for more than the threshold, with how long (s): what a cut link looks like
        while it lasts, before anything arrives late."""
        return {t: (now_ns - s.last_recv) / 1e9 for t, s in self._topics.items()
                if s.interval is not None and s.interval < self.threshold_ns / 10
                and now_ns - s.last_recv > self.threshold_ns}

    def finish(self) -> List[Gap]:
        """Records of the episodes still open when the recording ends."""
        done = []
        for topic, state in self._topics.items():
            if state.late is not None:
                done.append(self._close(topic, 'late', state.late, ongoing=True))
                state.late = None
            if state.lost is not None:
                done.append(self._close(topic, 'lost', state.lost))
                state.lost = None
        return done


def to_message(gap: Gap):
    """The record as it goes into the bag."""
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    if gap.from_stamp_ns is not None:
        msg.header.stamp = Time(sec=gap.from_stamp_ns // 1_000_000_000, nanosec=gap.from_stamp_ns % 1_000_000_000)
    values = {k: ('' if v is None else str(v).lower() if isinstance(v, bool) else str(v))
              for k, v in asdict(gap).items()}
    msg.status = [DiagnosticStatus(level=DiagnosticStatus.WARN, name=gap.topic, message=gap.describe(),
                                   hardware_id='recorder',
                                   values=[KeyValue(key=k, value=v) for k, v in values.items()])]
    return msg


def from_message(msg) -> List[Gap]:
    gaps = []
    for status in msg.status:
        v = {kv.key: kv.value for kv in status.values}

        def number(key, kind=int):
            return kind(v[key]) if v.get(key, '') != '' else None
        gaps.append(Gap(v.get('topic', status.name), v.get('kind', ''), number('messages') or 0,
                        number('first_log_ns') or 0, number('last_log_ns') or 0, number('from_stamp_ns'),
                        number('to_stamp_ns'), number('max_delay_s', float) or 0.0, v.get('ongoing') == 'true'))
    return gaps


def read(path) -> List[Gap]:
    """The gap records of a bag (none in a bag recorded without gaps, or before they existed)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from asim_bag.bag import BagReader

    out = []
    for m in BagReader(path).messages(topics=[TOPIC]):
        out.extend(from_message(deserialize_message(m.data, DiagnosticArray)))
    return out
