#!/usr/bin/env python3
"""Benchmarks of the asim graph; prints numbers (medians and p99s), asserts nothing.

  scripts/bench.py --sim            simulator alone: lockstep steps/s with a trivial torque
                                    responder, real-time factor in realtime mode
  scripts/bench.py ... --json FILE  also write the figures as JSON

Each graph runs in its own ROS domain through scripts/run.sh and is torn down at the end.
This machine is shared and noisy: rerun and compare medians, not single figures.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def ensure_environment():
    """Re-run under the project's environment (setup + env.sh) when started from a bare shell."""
    if os.environ.get('ASIM_BENCH_ENV') == '1':
        return
    import subprocess
    subprocess.run([str(ROOT / 'scripts' / 'setup.sh')], check=True)
    cmd = f'source "{ROOT}/scripts/env.sh" && ASIM_BENCH_ENV=1 exec python "{Path(__file__).resolve()}" "$@"'
    os.execvp('bash', ['bash', '-c', cmd, 'bench', *sys.argv[1:]])


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def bench_sim(seconds: float, log_dir: Path) -> dict:
    import numpy as np
    from asim_msgs.msg import JointTorque
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from asim_sim.graph import Graph, Probe

    results = {}
    # Lockstep: a responder answers each state with zero torque as fast as it can.
    graph = Graph(log_dir, '--only', 'sim', '--mode', 'lockstep')
    probe = Probe(graph.domain_id)
    try:
        pub = probe.node.create_publisher(JointTorque, '/asim/joint_torque', 100)
        seen = []

        def answer(js):
            msg = JointTorque()
            msg.header.stamp = js.header.stamp
            msg.name = list(js.name)
            msg.effort = [0.0] * len(js.name)
            pub.publish(msg)
            seen.append((time.monotonic(), stamp_ns(js)))

        probe.node.create_subscription(JointState, '/joint_states', answer, 100)
        probe.spin_until(lambda: len(seen) > 200, 120, 'lockstep to start')
        t0 = time.monotonic()
        probe.spin_until(lambda: time.monotonic() - t0 > seconds, seconds + 5, 'the measurement')
        window = [(w, s) for w, s in seen if w >= t0]
        wall = window[-1][0] - window[0][0]
        sim = (window[-1][1] - window[0][1]) / 1e9
        results['sim_lockstep_steps_per_s'] = round(len(window) / wall, 1)
        results['sim_lockstep_rtf'] = round(sim / wall, 3)
    finally:
        probe.close()
        graph.stop()

    # Realtime: sim time against wall time from /clock, no controller.
    graph = Graph(log_dir, '--only', 'sim', '--mode', 'realtime')
    probe = Probe(graph.domain_id)
    try:
        ticks = []
        probe.node.create_subscription(
            Clock, '/clock', lambda c: ticks.append((time.monotonic(), c.clock.sec * 1e9 + c.clock.nanosec)), 100)
        probe.spin_until(lambda: len(ticks) > 200, 120, 'realtime to start')
        t0 = time.monotonic()
        probe.spin_until(lambda: time.monotonic() - t0 > seconds, seconds + 5, 'the measurement')
        window = np.array([(w, s) for w, s in ticks if w >= t0])
        wall = window[-1, 0] - window[0, 0]
        results['sim_realtime_rtf'] = round((window[-1, 1] - window[0, 1]) / 1e9 / wall, 3)
        # Jitter of the step period as the probe sees it (includes DDS delivery).
        gaps = np.diff(window[:, 0]) * 1e3
        results['sim_realtime_period_ms_p50'] = round(float(np.median(gaps)), 3)
        results['sim_realtime_period_ms_p99'] = round(float(np.percentile(gaps, 99)), 3)
    finally:
        probe.close()
        graph.stop()
    return results


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--sim', action='store_true', help='benchmark the simulator alone')
    parser.add_argument('--seconds', type=float, default=10.0, help='measurement window per case (s)')
    parser.add_argument('--json', type=Path, help='write the figures to this JSON file')
    args = parser.parse_args()
    if not args.sim:
        parser.error('choose what to benchmark: --sim')
    ensure_environment()
    results = {}
    with tempfile.TemporaryDirectory(prefix='asim-bench-') as tmp:
        if args.sim:
            results.update(bench_sim(args.seconds, Path(tmp)))
    width = max(len(k) for k in results)
    for key, value in results.items():
        print(f'{key:<{width}}  {value}')
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + '\n')


if __name__ == '__main__':
    main()
