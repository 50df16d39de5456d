"""Soak run of the asim graph: realtime, recorded, pushed at random times, watched from outside.

  scripts/soak.sh MINUTES [--framework proposed|standard] [--seed N] [--sample S]
                          [--json FILE] [--md FILE] [--keep-bag DIR]

Every --sample seconds of wall time it reads each node's resident memory (/proc) and the sim's
counters from /diagnostics (steps, late and missing answers), and prints a line. Pushes come at
random times (at least 5 s apart, on average one every 20 s) on link3, link4 or link5, in +x or
-x, with an impulse below the lockstep recovery limits (0.5 to 2 N*s over 0.1 s); a fall, should
one happen, is counted, marked on the push before it and followed by /asim/reset. At the end the
bag is checked (asim_bag.check): readable, not truncated, every topic of one publisher gap-free
from its first message, one joint state per control step.

Reported: memory per node over time and its growth after warm-up (the first quarter of the run,
at least 60 s), the late-step fraction per sample and its first-half/second-half comparison,
pushes and falls, the bag check. Numbers only: nothing is asserted.

The run's log (and the bag, without --keep-bag) goes to a temporary folder. It is removed when
the run ended normally with a complete bag, and kept, with its path printed, when it did not.
"""
from __future__ import annotations

import random
import shutil
import sys
import tempfile
import time
from pathlib import Path
from asim_ros.topics import DIAGNOSTICS, PUSH_SERVICE, RESET_SERVICE

from .procfs import graph_processes, status_mb


def push_gap(rng) -> float:
    """Wall seconds to the next push: at least 5 s (the robot settles from the last one), 20 s
    on average."""
    return 5.0 + rng.expovariate(1 / 15.0)


def soak(args) -> dict:
    """Run the soak in a temporary folder; remove the folder if the run passed, else keep it."""
    work = Path(tempfile.mkdtemp(prefix='asim-soak-'))
    try:
        result = soak_in(args, work)
    except BaseException:
        print(f'[soak] stopped; the run log is kept in {work}', file=sys.stderr, flush=True)
        raise
    if passed(result):
        shutil.rmtree(work, ignore_errors=True)
    else:
        print(f'[soak] the run failed; its log is kept in {work}', file=sys.stderr, flush=True)
    return result


def passed(result: dict) -> bool:
    """The run ended normally and its bag is complete."""
    return bool(result['bag'].get('complete')) and result['graph_exit_status'] == 0


def soak_in(args, work: Path) -> dict:
    from asim_msgs.srv import Push
    from diagnostic_msgs.msg import DiagnosticArray
    from std_srvs.srv import Trigger

    from asim_bag.check import completeness
    from asim_ros.config import yaml_parameters
    from asim_ros.diagnostics import latest_status
    from asim_experiments.harness import Graph, Probe

    rng = random.Random(args.seed)
    seconds = args.minutes * 60.0
    bag_dir = Path(args.keep_bag) if args.keep_bag else work / 'bags'
    graph = Graph(work, '--framework', args.framework, '--mode', 'realtime', '--bag-dir', str(bag_dir),
                  '--duration', str(seconds))
    probe = Probe(graph.domain_id)
    samples, pushes, falls = [], [], 0
    try:
        diags = probe.record(DiagnosticArray, DIAGNOSTICS, depth=200)
        probe.spin_until(lambda: latest_status(diags, 'sim').get('steps'), 120, 'the graph to run')
        # One memory figure per process: the composed control chain shares one.
        pids = graph_processes(graph.node_pids())
        start = time.monotonic()
        next_sample = start
        next_push = start + push_gap(rng)
        previous = None
        while graph.proc.poll() is None:
            now = time.monotonic()
            if now >= next_push:
                body = rng.choice(['link3', 'link4', 'link5'])
                impulse = rng.uniform(0.5, 2.0) * rng.choice([1, -1])
                request = Push.Request()
                request.body, request.point.z, request.duration = body, 1.0, 0.1
                request.force.x = impulse / 0.1
                try:
                    answer = probe.call(Push, PUSH_SERVICE, request, timeout=5.0)
                    pushes.append({'wall_s': round(now - start, 1), 'body': body,
                                   'impulse': round(impulse, 2), 'accepted': answer.accepted})
                except AssertionError:
                    pushes.append({'wall_s': round(now - start, 1), 'body': body,
                                   'impulse': round(impulse, 2), 'accepted': False})
                next_push = now + push_gap(rng)
            sim = latest_status(diags, 'sim')
            if sim.get('fallen') == 'True':
                falls += 1
                if pushes:
                    pushes[-1]['fell'] = True
                probe.call(Trigger, RESET_SERVICE, Trigger.Request(), timeout=5.0)
                deadline = time.monotonic() + 10
                probe.spin_until(lambda: latest_status(diags, 'sim').get('fallen') != 'True'
                                 or time.monotonic() > deadline, 20, 'the reset')
            if now >= next_sample and sim:
                counts = {k: int(float(sim.get(k, 0))) for k in ('steps', 'late', 'missing', 'overruns')}
                sample = {'wall_s': round(now - start, 1), 'sim_time_s': float(sim.get('sim_time', 'nan')),
                          'rss_mb': {name: status_mb(pid, 'VmRSS') for name, pid in pids.items()}, **counts}
                if previous is not None and counts['steps'] > previous['steps']:
                    d_steps = counts['steps'] - previous['steps']
                    d_late = counts['late'] + counts['missing'] - previous['late'] - previous['missing']
                    sample['late_fraction'] = round(d_late / d_steps, 4)
                samples.append(sample)
                previous = sample
                rss = ' '.join(f'{n} {v:.0f}' for n, v in sample['rss_mb'].items())
                print(f'[soak] {sample["wall_s"]:7.1f} s  sim {sample["sim_time_s"]:8.2f} s  '
                      f'late {sample.get("late_fraction", float("nan")):.3f}  RSS MB: {rss}  '
                      f'pushes {len(pushes)} falls {falls}', flush=True)
                next_sample = now + args.sample
            probe.executor.spin_once(timeout_sec=0.2)
        returncode = graph.proc.returncode
    finally:
        probe.close()
        graph.stop()
    bags = sorted(bag_dir.glob('*.mcap'))
    period = yaml_parameters('sim')['control_period']
    bag = completeness(bags[-1], period) if bags else {'complete': False, 'problem': 'no bag written'}
    return summarise(args, samples, pushes, falls, bag, returncode)


def summarise(args, samples, pushes, falls, bag, returncode) -> dict:
    import numpy as np

    warm = max(60.0, 0.25 * args.minutes * 60.0)
    after = [s for s in samples if s['wall_s'] >= warm]
    growth = {}
    if len(after) >= 2:
        for name in after[0]['rss_mb']:
            first, last = after[0]['rss_mb'][name], after[-1]['rss_mb'][name]
            growth[name] = {'after_warmup_mb': first, 'end_mb': last,
                            'growth_percent': round(100 * (last - first) / first, 2)}
    late = [s['late_fraction'] for s in samples if 'late_fraction' in s]
    half = len(late) // 2
    return {
        'minutes': args.minutes, 'framework': args.framework, 'seed': args.seed,
        'graph_exit_status': returncode,
        'samples': samples,
        'memory_growth_after_warmup': growth, 'warmup_s': warm,
        'late_fraction_first_half_median': float(np.median(late[:half])) if half else None,
        'late_fraction_second_half_median': float(np.median(late[half:])) if half else None,
        'late_fraction_p99': float(np.percentile(late, 99)) if late else None,
        'pushes': len(pushes), 'pushes_accepted': sum(p['accepted'] for p in pushes), 'falls': falls,
        'push_list': pushes, 'bag': bag,
    }


def markdown(result: dict) -> str:
    lines = [f'Soak: {result["minutes"]} min realtime, {result["framework"]} framework, seed {result["seed"]}; '
             f'{result["pushes"]} pushes ({result["pushes_accepted"]} accepted), {result["falls"]} falls.', '',
             '| process | RSS after warm-up (MB) | RSS at the end (MB) | growth |', '|---|---|---|---|']
    for name, g in result['memory_growth_after_warmup'].items():
        lines.append(f'| {name} | {g["after_warmup_mb"]:.0f} | {g["end_mb"]:.0f} | {g["growth_percent"]:+.1f}% |')
    lines += ['', f'Late-step fraction per {result["samples"][1]["wall_s"] - result["samples"][0]["wall_s"]:.0f} s sample: '
              f'median {result["late_fraction_first_half_median"]:.3f} in the first half, '
              f'{result["late_fraction_second_half_median"]:.3f} in the second, p99 {result["late_fraction_p99"]:.3f}.'
              if result['late_fraction_first_half_median'] is not None and len(result['samples']) > 1 else '', '']
    fell = [p for p in result['push_list'] if p.get('fell')]
    if fell:
        lines += ['Falls after: ' + ', '.join(f'{p["body"]} {p["impulse"]:+.2f} N*s' for p in fell) + '.', '']
    bag = result['bag']
    lines.append(f'Bag complete: {bag.get("complete")} (truncated: {bag.get("truncated")}; joint states '
                 f'{bag.get("joint_states", {}).get("distinct_stamps")} of '
                 f'{bag.get("joint_states", {}).get("expected")} steps; gaps per topic: '
                 + ', '.join(f'{t} {v["gaps"]}' for t, v in bag.get('topics', {}).items()) + ').')
    nodes = result['samples'][0]['rss_mb']
    lines += ['', '| wall (s) | sim (s) | late fraction | ' + ' | '.join(f'{n} MB' for n in nodes) + ' |',
              '|---' * (3 + len(result['samples'][0]['rss_mb'])) + '|']
    for s in result['samples']:
        lines.append(f'| {s["wall_s"]:.0f} | {s["sim_time_s"]:.1f} | {s.get("late_fraction", float("nan")):.3f} | '
                     + ' | '.join(f'{v:.0f}' for v in s['rss_mb'].values()) + ' |')
    return '\n'.join(lines) + '\n'
