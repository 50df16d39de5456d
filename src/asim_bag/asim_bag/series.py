"""Reading a recorded run back: one pass over a bag, each message of the chosen topics handed to
its handler, decoded (or as recorded bytes, where decoding every message would be too slow), and
a report of what was in the bag and what could not be read.

The plots, the videos and the soak report read bags through this; the bag format itself is
asim_bag.bag.
"""
from __future__ import annotations

import importlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

from asim_bag.bag import BagReader
from asim_ros import topics as names


@dataclass
class BagReport:
    """What a pass over a bag found besides the messages handed out."""
    counts: Counter = field(default_factory=Counter)        # messages per topic read
    undecodable: Counter = field(default_factory=Counter)   # per topic, CDR the installed type rejects
    wrong_type: dict = field(default_factory=dict)          # topic -> the type it was recorded with
    log_start: int | None = None                            # ns, reception time of the first message
    log_end: int | None = None
    truncated: bool = False
    problem: str = ''                                        # why the bag is truncated
    channels: dict = field(default_factory=dict)            # topic -> messages, from the summary when closed
    framework: str = ''                                      # from the recorder's custom data


def message_class(type_name: str):
    package, namespace, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{namespace}'), name)


def read(path: Path, handlers: Mapping[str, Callable], raw: tuple = ()) -> BagReport:
    """Hand every message of the topics in `handlers` to its handler: the deserialized message,
    or the recorded bytes for the topics in `raw`. A message whose type is not the contract's
    (asim_ros.topics.TYPES) or does not decode is counted, not handed out. Raises
    bag.BagReadError when `path` is not a bag."""
    from rclpy.serialization import deserialize_message

    reader = BagReader(path)
    report = BagReport()
    classes = {topic: message_class(names.TYPES[topic]) for topic in handlers if topic not in raw}
    for m in reader.messages():
        report.counts[m.topic] += 1
        if report.log_start is None or m.log_time < report.log_start:
            report.log_start = m.log_time
        if report.log_end is None or m.log_time > report.log_end:
            report.log_end = m.log_time
        handler = handlers.get(m.topic)
        if handler is None:
            continue
        if m.type_name != names.TYPES[m.topic]:
            report.wrong_type[m.topic] = m.type_name
            continue
        if m.topic in raw:
            handler(m.data)
            continue
        try:
            msg = deserialize_message(m.data, classes[m.topic])
        except Exception:   # noqa: BLE001  (rclpy raises plain runtime errors on bad CDR)
            report.undecodable[m.topic] += 1
            continue
        handler(msg)
    report.truncated, report.problem = bool(reader.truncated), reader.problem or ''
    report.channels = dict.fromkeys(report.counts, 0) | dict(report.counts)
    if not report.truncated:
        info = reader.info()   # a closed bag: its summary (also checks the MCAP profile)
        report.channels = {t: c.message_count for t, c in info.channels.items()}
        meta = info.rosbag2_metadata or {}
        report.framework = str((meta.get('custom_data') or {}).get('framework', '') or '')
    return report
