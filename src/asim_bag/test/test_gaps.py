"""The recorder's gap records (asim_bag.gaps): late and lost stretches, from what a topic's
messages say about themselves (source time, reception time, sequence numbers, header stamps)."""
from __future__ import annotations

import struct

from asim_bag import gaps

MS = 1_000_000


def stamped(t_ns: int) -> bytes:
    """CDR of a message that starts with a header stamped t_ns (little endian)."""
    return b'\x00\x01\x00\x00' + struct.pack('<iI', t_ns // 1_000_000_000, t_ns % 1_000_000_000) + b'\x00' * 8


def feed(tracker, messages):
    out = []
    for recv, sent, lost, stamp in messages:
        out += tracker.observe('/joint_states', True, recv, sent, lost, stamped(stamp))
    return out


def steady(t0_ms, t1_ms, delay_ms=1, offset_ms=0):
    """One message per ms sent at t (sim time t too), received delay_ms later."""
    return [((t + delay_ms + offset_ms) * MS, (t + offset_ms) * MS, 0, t * MS) for t in range(t0_ms, t1_ms)]


def test_a_steady_topic_has_no_gap_whatever_the_clock_offset_between_hosts():
    tracker = gaps.GapTracker(threshold=0.5)
    assert feed(tracker, steady(0, 3000, offset_ms=-7000)) == []
    assert tracker.finish() == [] and tracker.lagging() == {}


def test_a_cut_link_is_one_late_record_with_its_simulation_time_span():
    tracker = gaps.GapTracker(threshold=0.5)
    before = steady(0, 1000)
    # the link is down from 1.0 s to 3.0 s: what was sent meanwhile arrives at 3.0 s and after
    backlog = [((3000 + (t - 1000) // 100) * MS, t * MS, 0, t * MS) for t in range(1000, 3000)]
    after = steady(3000, 4000)
    records = feed(tracker, before + backlog + after)
    assert len(records) == 1, records
    gap = records[0]
    assert gap.kind == 'late' and not gap.ongoing
    assert gap.from_stamp_ns == 1000 * MS and gap.to_stamp_ns < 3000 * MS
    assert 1.9 <= gap.max_delay_s <= 2.0
    assert gap.messages > 1000
    assert 'late' in gap.describe() and '/joint_states' in gap.describe()


def test_a_topic_still_behind_at_the_end_is_marked_ongoing():
    tracker = gaps.GapTracker(threshold=0.5)
    lagging = [((t + (t - 1000) // 2) * MS, t * MS, 0, t * MS) for t in range(1000, 3000)]   # falls behind
    assert feed(tracker, steady(0, 1000) + lagging) == []
    assert tracker.lagging()['/joint_states'] > 0.9
    (gap,) = tracker.finish()
    assert gap.kind == 'late' and gap.ongoing


def test_lost_messages_are_one_record_per_stretch_between_the_stamps_around_them():
    tracker = gaps.GapTracker(threshold=0.5, merge=1.0)
    messages = steady(0, 1000)
    messages += [(1001 * MS, 1000 * MS, 20, 1020 * MS)]          # 20 lost before this one
    messages += steady(1021, 1200)
    messages += [(1201 * MS, 1200 * MS, 5, 1205 * MS)]           # 5 more, 0.2 s later: same stretch
    messages += steady(1206, 3000)
    records = feed(tracker, messages)
    assert len(records) == 1, records
    gap = records[0]
    assert (gap.kind, gap.messages, gap.from_stamp_ns, gap.to_stamp_ns) == ('lost', 25, 999 * MS, 1205 * MS)


def test_records_go_through_the_bag_message_unchanged():
    gap = gaps.Gap('/asim/robot_state', 'late', 2100, 5 * 10**18, 5 * 10**18 + 2 * 10**9, 4 * 10**9,
                   6 * 10**9, 2.1, ongoing=True)
    msg = gaps.to_message(gap)
    assert msg.status[0].name == '/asim/robot_state' and msg.header.stamp.sec == 4
    assert gaps.from_message(msg) == [gap]


def test_a_steady_topic_that_stops_arriving_is_silent_until_it_comes_again():
    tracker = gaps.GapTracker(threshold=0.5)
    feed(tracker, steady(0, 1000))
    assert tracker.silent(1400 * MS) == {}
    assert abs(tracker.silent(3001 * MS)['/joint_states'] - 2.0) < 0.01
    feed(tracker, steady(3000, 3010, delay_ms=1))
    assert tracker.silent(3011 * MS) == {}
