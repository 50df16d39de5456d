"""Is a recorded bag complete? Truncation, gaps per single-publisher topic, one joint state per
control step: the check of the soak, the recording tests and the two-host runs."""
from __future__ import annotations

from pathlib import Path

from asim_bag.bag import BagReader
from asim_ros import topics
from asim_ros.messages import peek_stamp_ns

# Topics with one publisher each in the graph, so that their sequence numbers must be gap-free.
SINGLE_PUBLISHER_TOPICS = (topics.CLOCK, topics.JOINT_STATES, topics.ROBOT_STATE, topics.LIP_TRAJECTORY,
                           topics.MOMENTUM_RATE, topics.CERTIFICATE, topics.JOINT_TORQUE, topics.PUSH_EVENT,
                           topics.ANCHOR, topics.LATE_TORQUE)


def completeness(path: Path, control_period: float) -> dict:
    """Completeness of a recorded bag: truncation, gaps per single-publisher topic, first
    sequence numbers, joint states against the sim's steps of `control_period` seconds."""
    reader = BagReader(path)
    sequences: dict[str, list[int]] = {}
    stamps = []
    for m in reader.messages():
        sequences.setdefault(m.topic, []).append(m.sequence)
        if m.topic == topics.JOINT_STATES:
            stamps.append(peek_stamp_ns(m.data))
    result = {'bag': str(path), 'truncated': bool(reader.truncated), 'topics': {}}
    for topic in SINGLE_PUBLISHER_TOPICS:
        seq = sorted(sequences.get(topic, []))
        if not seq:
            continue
        gaps = (seq[-1] - seq[0] + 1) - len(set(seq))
        result['topics'][topic] = {'messages': len(seq), 'first_sequence': seq[0], 'gaps': gaps}
    stamps.sort()
    steps = len(set(stamps))
    period_ns = round(control_period * 1e9)
    expected = (stamps[-1] - stamps[0]) // period_ns + 1 if stamps else 0
    result['joint_states'] = {'distinct_stamps': steps, 'expected': int(expected)}
    result['complete'] = (not result['truncated'] and steps == expected
                          and all(t['gaps'] == 0 and t['first_sequence'] == 1
                                  for t in result['topics'].values()))
    return result
