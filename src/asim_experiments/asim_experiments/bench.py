"""Benchmarks of the asim graph and of its controllers alone: numbers (medians and p99s), no
assertions. scripts/bench.py is the command line; its --help lists what each part measures.

Each graph runs in its own ROS domain through scripts/run.sh and is torn down at the end.
This machine is shared and noisy: rerun and compare medians, not single figures.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from asim_ros.diagnostics import latest_status
from asim_ros.messages import ns_from_stamp, stamp_ns
from asim_ros.messages import seconds as stamp_seconds
from asim_ros.topics import CLOCK, DIAGNOSTICS, JOINT_STATES, JOINT_TORQUE, LIP_TRAJECTORY, ROBOT_STATE

from .procfs import cpu_seconds, graph_processes, status_mb, thread_cpu_seconds


def bench_sim(seconds: float, log_dir: Path) -> dict:
    import numpy as np
    from asim_msgs.msg import JointTorque
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from asim_experiments.harness import Graph, Probe

    results = {}
    # Lockstep: a responder answers each state with zero torque as fast as it can.
    graph = Graph(log_dir, '--only', 'sim', '--mode', 'lockstep')
    probe = Probe(graph.domain_id)
    try:
        pub = probe.node.create_publisher(JointTorque, JOINT_TORQUE, 100)
        seen = []

        def answer(js):
            msg = JointTorque()
            msg.header.stamp = js.header.stamp
            msg.name = list(js.name)
            msg.effort = [0.0] * len(js.name)
            pub.publish(msg)
            seen.append((time.monotonic(), stamp_ns(js)))

        probe.node.create_subscription(JointState, JOINT_STATES, answer, 100)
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
            Clock, CLOCK, lambda c: ticks.append((time.monotonic(), ns_from_stamp(c.clock))), 100)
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


class CpuWindow:
    """CPU time each process of a graph uses between two instants of simulation time, per
    simulated second; for the process that steps the sim, also its busiest thread (the loop)."""

    def __init__(self, processes: dict[str, int], loop_process: str):
        self.processes, self.loop_process = processes, loop_process
        self.marks: list[tuple[float, dict, dict]] = []

    def mark(self, sim_time: float):
        cpu = {}
        for name, pid in self.processes.items():
            try:
                cpu[name] = cpu_seconds(pid)
            except (FileNotFoundError, ProcessLookupError):
                pass
        try:
            threads = thread_cpu_seconds(self.processes[self.loop_process])
        except (KeyError, FileNotFoundError, ProcessLookupError):
            threads = {}
        self.marks.append((sim_time, cpu, threads))

    def ms_per_sim_second(self) -> dict:
        """{process: CPU ms per simulated second} between the first and the last mark, with
        'total' and 'loop_thread'."""
        (t0, cpu0, th0), (t1, cpu1, th1) = self.marks[0], self.marks[-1]
        span = t1 - t0
        out = {name: round(1e3 * (cpu1[name] - cpu0[name]) / span, 1) for name in cpu1 if name in cpu0}
        out['total'] = round(sum(out.values()), 1)
        if th1:
            out['loop_thread'] = round(1e3 * max(c - th0.get(tid, 0.0) for tid, c in th1.items()) / span, 1)
        return out


def realtime_run(log_dir: Path, framework: str, compose: str, seconds: float, extra_subscriber: bool,
                 sets=()) -> dict:
    """One realtime run of the whole graph (recorder and markers included); the figures the sim,
    the mpc and the controllers report, and, with `extra_subscriber`, this process also takes
    every /joint_states and /asim/robot_state (as `ros2 topic echo` or a user's logger would)."""
    import numpy as np
    from asim_msgs.msg import LipTrajectory, RobotState
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from asim_experiments.harness import Graph, Probe, set_arguments

    results = {}
    # No --wait-for: the probe measures from the first /clock it gets, and takes no 1 kHz topic
    # unless asked to (extra_subscriber).
    graph = Graph(log_dir, '--framework', framework, '--mode', 'realtime', '--duration', str(seconds),
                  '--compose', compose, '--bag-dir', str(log_dir), *set_arguments(sets))
    probe = Probe(graph.domain_id)
    try:
        plans = probe.record(LipTrajectory, LIP_TRAJECTORY, depth=1000)
        diags = probe.record(DiagnosticArray, DIAGNOSTICS, depth=1000)
        ticks = []
        probe.node.create_subscription(
            Clock, CLOCK, lambda c: ticks.append((time.monotonic(), stamp_seconds(c.clock))), 100)
        fallen = []
        if extra_subscriber:
            counts = {JOINT_STATES: 0, ROBOT_STATE: 0}

            def count(topic):
                def take(msg):
                    counts[topic] += 1
                    if topic == ROBOT_STATE and msg.fallen:
                        fallen.append(msg)
                return take
            probe.node.create_subscription(JointState, JOINT_STATES, count(JOINT_STATES), 1000)
            probe.node.create_subscription(RobotState, ROBOT_STATE, count(ROBOT_STATE), 1000)
        probe.spin_until(lambda: len(ticks) > 10, 120, 'the realtime run to start')
        probe.spin_until(lambda: ticks[-1][1] >= seconds - 0.5, seconds * 3 + 30, 'the end of the realtime run')
        # Per process: the composed nodes share one (COMPOSED_PROCESS), counted once.
        rss = {name: status_mb(pid, 'VmHWM') for name, pid in graph_processes(graph.node_pids()).items()}
        probe.spin_until(lambda: graph.proc.poll() is not None, 60, 'the graph to stop')
        t = np.array(ticks)
        wall = t[-1, 0] - t[0, 0]
        results['rtf'] = round(float((t[-1, 1] - t[0, 1]) / wall), 3)
        solve = np.array([p.solve_time_ms for p in plans])
        results['mpc_solve_ms_p50'] = round(float(np.percentile(solve, 50)), 3)
        results['mpc_solve_ms_p99'] = round(float(np.percentile(solve, 99)), 3)
        # Plans per second of simulation time: the mpc re-plans on sim time (100 Hz at RTF 1).
        results['mpc_rate_hz'] = round(len(plans) / max(t[-1, 1] - t[0, 1], 1e-9), 1)
        sim = latest_status(diags, 'sim')
        for key in ('latency_ms_p50', 'latency_ms_p99', 'late_fraction', 'overruns'):
            if key in sim:
                results[key if key != 'late_fraction' else 'late_step_fraction'] = float(sim[key])
        for node in ('interface', 'wbc'):
            values = latest_status(diags, node)
            for q in ('p50', 'p99'):
                if f'step_ms_{q}' in values:
                    results[f'{node}_step_ms_{q}'] = float(values[f'step_ms_{q}'])
        interface = latest_status(diags, 'interface')
        if 'stale_plan' in interface:
            results['stale_plan_steps'] = int(interface['stale_plan'])
        results['fallen'] = sim.get('fallen', 'unknown')
        if extra_subscriber:
            results['extra_subscriber_received'] = dict(counts)
        results['peak_rss_mb'] = rss
    finally:
        probe.close()
        graph.stop()
    return results


# Lockstep runs per deployment: one run's real-time factor varied from 1.1 to 2.2 on this
# shared machine with the same code, so the figure is the median of a few.
LOCKSTEP_RUNS = 3


def lockstep_run(log_dir: Path, framework: str, compose: str, seconds: float, sets=()) -> dict:
    """Wall time of `seconds` of lockstep simulation of the whole graph (recorder, markers):
    the median real-time factor of LOCKSTEP_RUNS runs, and each run's."""
    import numpy as np
    from rosgraph_msgs.msg import Clock

    from asim_experiments.harness import Graph, Probe, set_arguments

    factors, cpu = [], []
    # CPU is counted from 1 s of simulation (start-up and the first plans are over) to 0.5 s
    # before the end (the graph is still whole).
    first_mark, last_mark = min(1.0, seconds / 4), seconds - min(0.5, seconds / 4)
    for _ in range(LOCKSTEP_RUNS):
        graph = Graph(log_dir, '--framework', framework, '--mode', 'lockstep', '--duration', str(seconds),
                      '--compose', compose, '--bag-dir', str(log_dir), *set_arguments(sets))
        probe = Probe(graph.domain_id)
        window = None
        try:
            ticks = []

            def on_clock(c):
                nonlocal window
                t = stamp_seconds(c.clock)
                ticks.append((time.monotonic(), t))
                if window is None and t >= first_mark:
                    processes = graph_processes(graph.node_pids())
                    window = CpuWindow(processes, 'control' if 'control' in processes else 'sim')
                    window.mark(t)
                elif window is not None and len(window.marks) == 1 and t >= last_mark:
                    window.mark(t)

            probe.node.create_subscription(Clock, CLOCK, on_clock, 100)
            probe.spin_until(lambda: graph.proc.poll() is not None, seconds * 20 + 60, 'the lockstep run')
            t = np.array(ticks)
            factors.append(round(float((t[-1, 1] - t[0, 1]) / (t[-1, 0] - t[0, 0])), 3))
            if window is not None and len(window.marks) == 2:
                cpu.append(window.ms_per_sim_second())
        finally:
            probe.close()
            graph.stop()
    figures = {'rtf_lockstep': float(np.median(factors)), 'rtf_lockstep_runs': factors}
    if cpu:
        figures['lockstep_cpu_ms_per_sim_s'] = {name: float(np.median([c[name] for c in cpu if name in c]))
                                                for name in cpu[0]}
        figures['lockstep_cpu_ms_per_sim_s_runs'] = [c['total'] for c in cpu]
    return figures


def bench_graph(seconds: float, lockstep_seconds: float, framework: str, deployments, log_dir: Path,
                sets=()) -> dict:
    """The whole graph in each deployment, one after the other on the same machine: realtime
    (with and without an extra 1 kHz subscriber process) and lockstep; `sets`, run.sh's --set
    overrides (NODE.PARAM=VALUE)."""
    results = {}
    for compose in deployments:
        figures = realtime_run(log_dir, framework, compose, seconds, extra_subscriber=False, sets=sets)
        extra = realtime_run(log_dir, framework, compose, seconds / 2, extra_subscriber=True, sets=sets)
        figures.update({f'extra_subscriber_{k}': v for k, v in extra.items()
                        if k in ('rtf', 'late_step_fraction', 'latency_ms_p99', 'fallen',
                                 'extra_subscriber_received')})
        figures.update(lockstep_run(log_dir, framework, compose, lockstep_seconds, sets))
        results[DEPLOYMENTS[compose]] = figures
    return results


# Where the time of one control step goes in the composed process (bench --step): the parts of
# the cProfile of its loop, (label, function), cumulative.
STEP_PARTS = (
    ('step: physics, /joint_states and the chain within it', 'sim_node.py', ('advance',)),
    ('  interface: task state, u_task, /asim/momentum_rate', 'interface_node.py', ('on_joint_state',)),
    ('  wbc: feedback linearization, /asim/joint_torque', 'wbc_node.py', ('on_joint_state', 'on_command')),
    ('  sim: the torque taken in', 'sim_node.py', ('on_torque',)),
    ('after the answer: ground truth on /asim/robot_state', 'sim_node.py', ('publish_robot_state',)),
    ('after the answer: certificate (idle work)', 'interface_node.py', ('idle_work',)),
    ('DDS publish calls, all of the above', 'publisher.py', ('publish',)),
)


def bench_step(seconds: float, framework: str, log_dir: Path, sets=()) -> dict:
    """cProfile of the composed process over a realtime run with recorder and markers: per
    control step, the cumulative time of each part (cProfile slows Python code about twofold:
    read the shares)."""
    import pstats

    from asim_experiments.harness import Graph, set_arguments

    prefix = log_dir / 'step-profile'
    os.environ['ASIM_PROFILE'] = str(prefix)
    try:
        graph = Graph(log_dir, '--framework', framework, '--mode', 'realtime', '--duration', str(seconds),
                      '--bag-dir', str(log_dir), *set_arguments(sets))
        graph.wait(seconds * 3 + 120)
        graph.stop()
    finally:
        del os.environ['ASIM_PROFILE']
    profiles = sorted(log_dir.glob('step-profile.*'))
    stats = None
    for path in profiles:          # the composed process is the one whose loop stepped the sim
        candidate = pstats.Stats(str(path))
        if any(fn[2] == 'advance' and fn[0].endswith('sim_node.py') for fn in candidate.stats):
            stats = candidate
    if stats is None:
        raise RuntimeError(f'no profile of the control process among {profiles}')
    steps = next(v[1] for fn, v in stats.stats.items() if fn[2] == 'advance' and fn[0].endswith('sim_node.py'))
    results = {'step_profile_steps': steps}
    for label, file, functions in STEP_PARTS:
        cumulative = sum(v[3] for fn, v in stats.stats.items() if fn[2] in functions and fn[0].endswith(file))
        results[f'step_us {label}'] = round(1e6 * cumulative / steps, 1)
    return results


DEPLOYMENTS = {'control': 'composed', 'none': 'process_per_node'}
# The side-by-side table of --md: (label, key, format), the targets of the realtime work.
TABLE_ROWS = (
    ('realtime: real-time factor (≥ 0.99)', 'rtf', '{:.3f}'),
    ('realtime: steps answered late (< 1%)', 'late_step_fraction', '{:.2%}'),
    ('state → torque latency at the sim, median', 'latency_ms_p50', '{:.2f} ms'),
    ('state → torque latency at the sim, p99 (≤ 1 ms)', 'latency_ms_p99', '{:.2f} ms'),
    ('MPC plans per second of simulation (≥ 95)', 'mpc_rate_hz', '{:.0f}'),
    ('MPC solve in the graph, median', 'mpc_solve_ms_p50', '{:.2f} ms'),
    ('MPC solve in the graph, p99 (≤ 5 ms)', 'mpc_solve_ms_p99', '{:.2f} ms'),
    ('steps on a stale plan', 'stale_plan_steps', '{}'),
    ('fell', 'fallen', '{}'),
    ('realtime: peak resident memory by process, MB', 'peak_rss_mb', '{}'),
    ('with an extra 1 kHz subscriber: late (< 1%)', 'extra_subscriber_late_step_fraction', '{:.2%}'),
    ('with an extra 1 kHz subscriber: latency p99', 'extra_subscriber_latency_ms_p99', '{:.2f} ms'),
    ('with an extra 1 kHz subscriber: fell', 'extra_subscriber_fallen', '{}'),
    ('lockstep: real-time factor, whole graph, median of 3 runs (≥ 2)', 'rtf_lockstep', '{:.2f}'),
    ('lockstep: each run', 'rtf_lockstep_runs', '{}'),
    ('lockstep: CPU ms per simulated second, whole graph (≤ 1000 for 2× on 2 cores)',
     'lockstep_cpu_ms_per_sim_s.total', '{:.0f}'),
    ('lockstep: … of which the loop thread of the sim (≤ 500 for 2×)', 'lockstep_cpu_ms_per_sim_s.loop_thread',
     '{:.0f}'),
    ('lockstep: … by process', 'lockstep_cpu_ms_per_sim_s', '{}'),
)


def markdown_table(results: dict) -> str:
    """The deployments side by side, one row per figure."""
    columns = [name for name in DEPLOYMENTS.values() if name in results]
    lines = ['| figure | ' + ' | '.join(c.replace('_', ' ') for c in columns) + ' |',
             '|---|' + '---|' * len(columns)]
    for label, key, fmt in TABLE_ROWS:
        cells = []
        for column in columns:
            value = results[column]
            for part in key.split('.'):      # 'a.b': the figure b inside the figures a
                value = value.get(part) if isinstance(value, dict) else None
            if isinstance(value, dict):
                value = ', '.join(f'{k} {v:.0f}' for k, v in value.items() if k not in ('total', 'loop_thread'))
            try:
                cells.append(fmt.format(float(value) if fmt != '{}' else value) if value is not None else '—')
            except (TypeError, ValueError):
                cells.append(str(value))
        lines.append(f'| {label} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


# (time s, body, point in the body frame, impulse N*s along x) of bench --mpc: pushes the
# recovery of which makes the MPC work hardest, below both frameworks' limits.
MPC_BENCH_PUSHES = ((1.0, 'link3', (0.0, 0.0, 1.0), 4.0), (5.0, 'link3', (0.0, 0.0, 1.0), -4.0),
                    (9.0, 'link4', (0.0, 0.0, 1.05), 2.5))
MPC_BENCH_SECONDS = 12.0


def bench_mpc(framework: str, sets=(), runs: int = 1) -> dict:
    """The controllers alone (asim_experiments.closed_loop) over MPC_BENCH_SECONDS with
    MPC_BENCH_PUSHES, `runs` times in this process. The times are the median over the runs of
    each run's figure, with each run's figures alongside (alone_runs_*): this machine's speed
    changes in spells of seconds, so a single run's p99 is often the slow spell's median. The
    counts are the first run's: the runs are deterministic, so they repeat them."""
    import numpy as np

    per_run = [_bench_mpc_once(framework, sets) for _ in range(runs)]
    results = dict(per_run[0])
    if runs > 1:
        for key in TIMED_MPC_FIGURES:
            values = [r[key] for r in per_run]
            results[key] = round(float(np.median(values)), 3)
            results[f'alone_runs_{key[len("alone_"):]}'] = values
        results['alone_runs'] = runs
    return results


# The figures of bench_mpc that are times (the rest are counts).
TIMED_MPC_FIGURES = ('alone_mpc_solve_ms_p50', 'alone_mpc_solve_ms_p99', 'alone_mpc_solve_ms_max',
                     'alone_control_ms_p50', 'alone_control_ms_p99')


def _bench_mpc_once(framework: str, sets) -> dict:
    import numpy as np
    from asim_experiments.closed_loop import ClosedLoop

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
        results['alone_anchor_not_certified'] = loop.not_certified
    results.update({f'alone_control_ms_{q}': round(float(np.percentile(control, p)), 3)
                    for q, p in (('p50', 50), ('p99', 99))})
    results['alone_fallen'] = str(fell)
    return results


def flatten(results: dict) -> dict:
    """{'deployment.key': value} for the nested figures of `results`."""
    flat = {}
    for key, value in results.items():
        if isinstance(value, dict):
            flat.update({f'{key}.{k}': v for k, v in value.items()})
        else:
            flat[key] = value
    return flat
