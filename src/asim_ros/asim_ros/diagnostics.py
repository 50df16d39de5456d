"""Each node's status and counters on /diagnostics (diagnostic_msgs/DiagnosticArray), published
at most once per `period` of wall time from the node's own loop, plus a rolling record of how
long its per-step work takes."""
from __future__ import annotations

import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from asim_ros.messages import history_qos, set_stamp
from asim_ros.topics import DIAGNOSTICS

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


class StepTimer:
    """Durations (ms) of the last `window` steps; percentiles for the diagnostics."""

    def __init__(self, window: int = 2000):
        self.samples: deque[float] = deque(maxlen=window)
        self._start = 0.0

    def start(self):
        self._start = time.perf_counter()

    def stop(self):
        self.samples.append(1e3 * (time.perf_counter() - self._start))

    def percentiles(self) -> dict[str, float]:
        if not self.samples:
            return {}
        a = np.fromiter(self.samples, dtype=float)
        return {'p50': float(np.percentile(a, 50)), 'p99': float(np.percentile(a, 99)),
                'max': float(a.max())}


class Diagnostics:
    """Publishes one DiagnosticStatus named after the node; `report()` supplies its content."""

    def __init__(self, node, report, period: float = 1.0):
        self.node = node
        self.report = report          # () -> (level, message, {key: value})
        self.period = period
        # Transient local like every publisher of the graph: a late recorder still gets it.
        self.pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, history_qos(100))
        self._next = time.monotonic() + period

    def maybe_publish(self, stamp_ns: int | None = None):
        """Publish if `period` has passed; `stamp_ns` (the node's time, integer ns) goes into the
        header: a per-step caller builds no message when nothing is due."""
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self.period
        self.publish(stamp_ns)

    def publish(self, stamp_ns: int | None = None):
        level, message, values = self.report()
        status = DiagnosticStatus(level=level, name=self.node.get_name(), message=message,
                                  hardware_id='asim')
        status.values = [KeyValue(key=k, value=f'{v:.4g}' if isinstance(v, float) else str(v))
                         for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        if stamp_ns is not None:
            set_stamp(msg.header.stamp, stamp_ns)
        self.pub.publish(msg)


def timer_values(prefix: str, timer: StepTimer) -> dict[str, float]:
    return {f'{prefix}_ms_{k}': v for k, v in timer.percentiles().items()}


def latest_statuses(arrays) -> dict[str, dict]:
    """node name -> {'level', 'message', key: value} of its newest status in `arrays`, a list of
    received /diagnostics messages (oldest first)."""
    out = {}
    for array in arrays:
        for status in array.status:
            values = {kv.key: kv.value for kv in status.values}
            level = int.from_bytes(status.level, 'little') if isinstance(status.level, bytes) else int(status.level)
            out[status.name] = dict(values, level=level, message=status.message)
    return out


def latest_status(arrays, name: str) -> dict:
    """The newest status of node `name` as latest_statuses gives it ({} before it reported)."""
    return latest_statuses(arrays).get(name, {})
