#!/usr/bin/env python3
"""Benchmarks of the asim graph; prints numbers (medians and p99s), asserts nothing.

  scripts/bench.py --sim            simulator alone: lockstep steps/s with a trivial torque
                                    responder, real-time factor in realtime mode
  scripts/bench.py --graph          the whole graph (default framework: proposed): MPC solve
                                    times and rate, per-node step times, state-to-torque latency,
                                    real-time factor and late steps in realtime mode, real-time
                                    factor in lockstep mode, peak memory per node
  scripts/bench.py --mpc            the controllers alone, in one process without ROS
                                    (scripts/_closed_loop.py): MPC solve and torque times over
                                    12 s of balance with three pushes, free of the graph's
                                    scheduling (the --graph figures include it)
  scripts/bench.py --mpc --set NODE.PARAM=VALUE
                                    the same with a parameter of the packages' YAML changed
  scripts/bench.py ... --json FILE  also write the figures as JSON

Each graph runs in its own ROS domain through scripts/run.sh and is torn down at the end.
This machine is shared and noisy: rerun and compare medians, not single figures.
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import _bootstrap

ROOT = Path(__file__).resolve().parents[1]


def ensure_environment():
    """Re-run under the project's environment when started from a bare shell."""
    _bootstrap.ensure_environment(__file__)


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
        # Period of /clock as the probe sees it (clock_period, plus DDS delivery jitter).
        gaps = np.diff(window[:, 0]) * 1e3
        results['sim_realtime_clock_period_ms_p50'] = round(float(np.median(gaps)), 3)
        results['sim_realtime_clock_period_ms_p99'] = round(float(np.percentile(gaps, 99)), 3)
    finally:
        probe.close()
        graph.stop()
    return results


def diagnostics_values(messages, name: str) -> dict:
    """Key/values of the last /diagnostics status of node `name`."""
    for msg in reversed(messages):
        for status in msg.status:
            if status.name == name:
                return {kv.key: kv.value for kv in status.values}
    return {}


def peak_rss_mb(pid: int) -> float:
    """Peak resident memory (VmHWM) of a running process, MB."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmHWM:'):
            return round(int(line.split()[1]) / 1024, 1)
    return float('nan')


def bench_graph(seconds: float, lockstep_seconds: float, framework: str, log_dir: Path) -> dict:
    import numpy as np
    from asim_msgs.msg import LipTrajectory
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from asim_sim.graph import Graph, Probe

    results = {}
    probe_name = f'test_probe_{os.getpid()}'
    graph = Graph(log_dir, '--framework', framework, '--mode', 'realtime', '--duration', str(seconds),
                  '--no-record', '--wait-for', probe_name)
    probe = Probe(graph.domain_id)
    try:
        plans = probe.record(LipTrajectory, '/asim/lip_trajectory', depth=1000)
        diags = probe.record(DiagnosticArray, '/diagnostics', depth=1000)
        ticks = []
        probe.node.create_subscription(
            Clock, '/clock', lambda c: ticks.append((time.monotonic(), c.clock.sec + c.clock.nanosec * 1e-9)), 100)
        probe.node.create_subscription(JointState, '/joint_states', lambda m: None, 1)
        probe.spin_until(lambda: len(ticks) > 10, 120, 'the realtime run to start')
        probe.spin_until(lambda: ticks[-1][1] >= seconds - 0.5, seconds * 3 + 30, 'the end of the realtime run')
        rss = {name: peak_rss_mb(pid) for name, pid in graph.node_pids().items()}
        probe.spin_until(lambda: graph.proc.poll() is not None, 60, 'the graph to stop')
        t = np.array(ticks)
        results['rtf_realtime'] = round(float((t[-1, 1] - t[0, 1]) / (t[-1, 0] - t[0, 0])), 3)
        solve = np.array([p.solve_time_ms for p in plans])
        results['mpc_solve_ms_p50'] = round(float(np.percentile(solve, 50)), 3)
        results['mpc_solve_ms_p99'] = round(float(np.percentile(solve, 99)), 3)
        results['mpc_rate_hz'] = round(len(plans) / (t[-1, 0] - t[0, 0]), 1)
        results['mpc_horizon_s'] = round(plans[-1].t[-1], 3)
        sim = diagnostics_values(diags, 'sim')
        for key in ('latency_ms_p50', 'latency_ms_p99', 'late_fraction', 'overruns'):
            if key in sim:
                results[key if key != 'late_fraction' else 'late_step_fraction'] = float(sim[key])
        for node in ('interface', 'wbc'):
            values = diagnostics_values(diags, node)
            for q in ('p50', 'p99'):
                if f'step_ms_{q}' in values:
                    results[f'{node}_step_ms_{q}'] = float(values[f'step_ms_{q}'])
        results['fallen_realtime'] = sim.get('fallen', 'unknown')
        for name, mb in rss.items():
            results[f'peak_rss_mb_{name}'] = mb
    finally:
        probe.close()
        graph.stop()

    graph = Graph(log_dir, '--framework', framework, '--mode', 'lockstep', '--duration', str(lockstep_seconds),
                  '--no-record', '--wait-for', probe_name)
    probe = Probe(graph.domain_id)
    try:
        ticks = []
        probe.node.create_subscription(
            Clock, '/clock', lambda c: ticks.append((time.monotonic(), c.clock.sec + c.clock.nanosec * 1e-9)), 100)
        probe.node.create_subscription(JointState, '/joint_states', lambda m: None, 1)
        probe.spin_until(lambda: graph.proc.poll() is not None, lockstep_seconds * 20 + 60, 'the lockstep run')
        t = np.array(ticks)
        results['rtf_lockstep'] = round(float((t[-1, 1] - t[0, 1]) / (t[-1, 0] - t[0, 0])), 3)
    finally:
        probe.close()
        graph.stop()
    return results


# (time s, body, point in the body frame, impulse N*s along x) of bench --mpc: pushes the
# recovery of which makes the MPC work hardest, below both frameworks' limits.
MPC_BENCH_PUSHES = ((1.0, 'link3', (0.0, 0.0, 1.0), 4.0), (5.0, 'link3', (0.0, 0.0, 1.0), -4.0),
                    (9.0, 'link4', (0.0, 0.0, 1.05), 2.5))
MPC_BENCH_SECONDS = 12.0


def bench_mpc(framework: str, sets=()) -> dict:
    import numpy as np
    from _closed_loop import ClosedLoop

    loop = ClosedLoop(framework, sets)
    pushes = {int(round(t / loop.period)): (body, [j / 0.1, 0.0, 0.0], point, 0.1)
              for t, body, point, j in MPC_BENCH_PUSHES}
    fell = loop.run(int(round(MPC_BENCH_SECONDS / loop.period)), pushes)[-1].fallen
    solve, control = np.array(loop.solve_ms), np.array(loop.control_ms)
    results = {f'alone_mpc_solve_ms_{q}': round(float(np.percentile(solve, p)), 3)
               for q, p in (('p50', 50), ('p99', 99))}
    results['alone_mpc_solve_ms_max'] = round(float(solve.max()), 3)
    results['alone_mpc_solves'] = int(solve.size)
    results['alone_mpc_unconverged'] = loop.unconverged
    results['alone_mpc_slack_active'] = loop.slack_active
    results['alone_control_outside_cwc'] = loop.outside_cwc
    if loop.anchor is not None:     # wbc.anchor: contact_consistent
        results['alone_anchor_template_changed'] = loop.template_changed
        results['alone_anchor_not_exact'] = loop.not_exact
    results.update({f'alone_control_ms_{q}': round(float(np.percentile(control, p)), 3)
                    for q, p in (('p50', 50), ('p99', 99))})
    results['alone_fallen'] = str(fell)
    return results


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--sim', action='store_true', help='benchmark the simulator alone')
    parser.add_argument('--graph', action='store_true', help='benchmark the whole graph')
    parser.add_argument('--mpc', action='store_true', help='benchmark the controllers alone, without ROS')
    parser.add_argument('--framework', choices=('proposed', 'standard'), default='proposed')
    parser.add_argument('--seconds', type=float, default=None,
                        help='measurement window (s; default 10 for --sim, 30 for --graph realtime)')
    parser.add_argument('--lockstep-seconds', type=float, default=10.0,
                        help='simulated seconds of the --graph lockstep run (default 10)')
    parser.add_argument('--json', type=Path, help='write the figures to this JSON file')
    parser.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                        help='--mpc only: override a parameter of the packages\' YAML (repeatable)')
    args = parser.parse_args()
    if not (args.sim or args.graph or args.mpc):
        parser.error('choose what to benchmark: --sim, --graph and/or --mpc')
    if args.set and (args.sim or args.graph):
        parser.error('--set applies to --mpc only')
    ensure_environment()
    from asim_sim.params import override_errors
    errors = override_errors(args.set, ROOT)
    if errors:
        parser.error('; '.join(errors))
    results = {}
    with tempfile.TemporaryDirectory(prefix='asim-bench-') as tmp:
        if args.sim:
            results.update(bench_sim(args.seconds or 10.0, Path(tmp)))
        if args.mpc:
            results.update(bench_mpc(args.framework, args.set))
        if args.graph:
            results.update(bench_graph(args.seconds or 30.0, args.lockstep_seconds, args.framework, Path(tmp)))
    width = max(len(k) for k in results)
    for key, value in results.items():
        print(f'{key:<{width}}  {value}')
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + '\n')


if __name__ == '__main__':
    main()
