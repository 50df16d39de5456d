"""Replays a recorded bag: every message republished as recorded, with the recorded timing.

Usage: scripts/replay.sh BAG [--rate R] [--topics T ...] [--start S] [--loop] [--delay D]
                             [--no-clock]

Each message is published as the bytes that were recorded (no deserialization), with its
original type, at its original log (reception) time relative to the start, divided by ``--rate``.
/clock is replayed from the bag like every other topic, so nodes with use_sim_time follow the
recorded simulation time; with ``--topics`` it is added unless ``--no-clock`` is given.
Publisher QoS follows what the original publishers offered (reliability, durability).

A bag that was cut short (its recorder was killed) is replayed up to its last complete chunk,
and the script says that it is truncated and where. Errors are reported in one line, without a
traceback: exit code 1 for an unreadable bag or an unknown topic, 2 for bad options.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from typing import Dict, List, Optional

from asim_bag import bag, gaps as recording_gaps
from asim_ros.topics import CLOCK

CLOCK_TOPIC = CLOCK


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='replay.sh',
        description='Republish the messages of an asim bag (MCAP, rosbag2 layout) with their '
                    'original types and timing; /clock comes from the bag.',
        epilog='scripts/replay.sh also takes the network options of run.sh (--network localhost|subnet, '
               '--peer ADDR, --transport default|udp): to replay into a graph or a viewer on another host.')
    p.add_argument('bag', metavar='BAG', nargs='?',
                   help='a .mcap file or a rosbag2 bag directory')
    p.add_argument('--rate', type=float, default=1.0, metavar='R',
                   help='playback speed factor (default 1.0; 2 = twice as fast)')
    p.add_argument('--topics', nargs='+', metavar='T', default=None,
                   help='replay only these topics (plus /clock unless --no-clock)')
    p.add_argument('--start', type=float, default=0.0, metavar='S',
                   help='skip the first S seconds of the bag (default 0)')
    p.add_argument('--loop', action='store_true', help='start over at the end, until Ctrl-C')
    p.add_argument('--delay', type=float, default=0.5, metavar='D',
                   help='at most D seconds to wait for subscribers before the first message '
                        '(default 0.5)')
    p.add_argument('--no-clock', action='store_true', help='do not replay /clock')
    p.add_argument('--quiet', action='store_true', help='no progress line at the end of a pass')
    return p


def _say(text: str) -> None:
    print(f'replay: {text}', file=sys.stderr, flush=True)


def _qos_for(channel: bag.ChannelInfo):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    offers = channel.offered_qos
    best_effort = any(o.get('reliability') == 'best_effort' for o in offers)
    latched = bool(offers) and all(o.get('durability') == 'transient_local' for o in offers)
    depth = max([100] + [int(o.get('depth') or 0) for o in offers])
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def replay(args: argparse.Namespace) -> int:
    if not args.rate > 0:
        _say('--rate must be positive')
        return 2
    if args.start < 0:
        _say('--start must not be negative')
        return 2
    try:
        reader = bag.BagReader(args.bag)
        info = reader.info()
    except bag.BagReadError as exc:
        _say(f'cannot read the bag: {exc}')
        return 1
    if info.truncated:
        _say(f'{args.bag} is TRUNCATED ({info.problem}); replaying the '
             f'{info.message_count} messages before the cut')
    if not info.channels or info.message_count == 0:
        _say(f'{args.bag} holds no messages')
        return 1
    if recording_gaps.TOPIC in info.channels:
        # The recorder marked stretches it got late or not at all: replayed as they were recorded.
        marked = recording_gaps.read(args.bag)
        _say(f'the bag marks {len(marked)} recording gap(s), replayed as recorded:')
        for gap in marked:
            _say(f'  {gap.describe()}')

    if args.topics is None:
        selected = [t for t in info.channels if not (args.no_clock and t == CLOCK_TOPIC)]
    else:
        unknown = [t for t in args.topics if t not in info.channels]
        if unknown:
            _say(f'not in the bag: {" ".join(unknown)} (the bag has: '
                 f'{" ".join(sorted(info.channels))})')
            return 1
        selected = list(dict.fromkeys(args.topics))
        if not args.no_clock and CLOCK_TOPIC in info.channels and CLOCK_TOPIC not in selected:
            selected.append(CLOCK_TOPIC)
        if args.no_clock and CLOCK_TOPIC in selected:
            selected.remove(CLOCK_TOPIC)
    if CLOCK_TOPIC not in info.channels and not args.no_clock:
        _say('the bag has no /clock: nodes using sim time will not follow the replay')

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from asim_bag.recorder_node import import_message

    stop: List[int] = []
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, lambda s, f: stop.append(s))
    signal.signal(signal.SIGTERM, lambda s, f: stop.append(s))
    node = rclpy.create_node('replay', start_parameter_services=False)
    try:
        publishers: Dict[str, object] = {}
        for topic in selected:
            channel = info.channels[topic]
            try:
                msg_type = import_message(bag.normalize_type_name(channel.type_name))
            except (ImportError, AttributeError, ValueError, bag.MessageDefinitionError):
                _say(f'{topic}: type {channel.type_name!r} is not installed here; skipping it')
                continue
            publishers[topic] = node.create_publisher(msg_type, topic, _qos_for(channel))
        if not publishers:
            _say('nothing to replay')
            return 1

        deadline = time.monotonic() + max(0.0, args.delay)
        while (not stop and time.monotonic() < deadline
               and any(p.get_subscription_count() == 0 for p in publishers.values())):
            time.sleep(0.01)

        start_log = (info.start_time or 0) + int(args.start * 1e9)
        passes = 0
        while not stop:
            count, wall = _one_pass(reader, publishers, start_log, args.rate, stop)
            passes += 1
            if not args.quiet:
                _say(f'pass {passes}: published {count} messages in {wall:.1f} s')
            if count == 0:
                _say(f'no messages after --start {args.start:g} s '
                     f'(the bag lasts {info.duration_s:.1f} s)')
                return 1
            if not args.loop:
                break
        if stop:
            _say('stopped')
        else:
            # Let reliable subscribers get the last messages before the publishers go away.
            from asim_ros.messages import wait_for_acks
            wait_for_acks(publishers.values())
        if reader.truncated:
            _say(f'note: the bag is truncated ({reader.problem})')
        return 0
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def _one_pass(reader: bag.BagReader, publishers: Dict[str, object], start_log: int,
              rate: float, stop: List[int]) -> tuple:
    scale = 1e-9 / rate
    wall0 = time.perf_counter()
    count = 0
    perf = time.perf_counter
    for msg in reader.messages(topics=publishers.keys(), start_time=start_log):
        target = wall0 + (msg.log_time - start_log) * scale
        while True:
            if stop:
                return count, perf() - wall0
            wait = target - perf()
            if wait <= 0:
                break
            time.sleep(min(wait, 0.05))
        publishers[msg.topic].publish(msg.data)
        count += 1
    return count, perf() - wall0


def parse_args(argv: Optional[List[str]] = None) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    # "--topics /a /b BAG": --topics took the bag too; a path that exists is not a topic
    if args.bag is None and args.topics and (os.path.exists(args.topics[-1])
                                             or args.topics[-1].endswith('.mcap')):
        args.bag = args.topics.pop()
    if args.bag is None:
        parser.error('the bag to replay (BAG) is missing')
    if args.topics is not None and not args.topics:
        parser.error('--topics needs at least one topic')
    return args


def main(argv: Optional[List[str]] = None) -> int:
    args = parse_args(argv)
    try:
        return replay(args)
    except bag.BagReadError as exc:
        _say(f'cannot read the bag: {exc}')
        return 1
    except KeyboardInterrupt:
        _say('stopped')
        return 0


if __name__ == '__main__':
    sys.exit(main())
