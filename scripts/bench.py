#!/usr/bin/env python3
"""Benchmarks of the asim graph; prints numbers (medians and p99s), asserts nothing.

  scripts/bench.py --sim            simulator alone: lockstep steps/s with a trivial torque
                                    responder, real-time factor in realtime mode
  scripts/bench.py --graph          the whole graph with recorder and markers, in both
                                    deployments one after the other (composed control chain,
                                    then one process per node; --compose): real-time factor,
                                    late steps, state-to-torque latency, MPC rate and solve
                                    times, per-node step times and peak memory in realtime; the
                                    same with an extra process taking /joint_states and
                                    /asim/robot_state at 1 kHz; real-time factor in lockstep
  scripts/bench.py --mpc            the controllers alone, in one process without ROS
                                    (asim_experiments.closed_loop): MPC solve and torque times over
                                    12 s of balance with three pushes
  scripts/bench.py --mpc --set NODE.PARAM=VALUE
                                    the same with a parameter of the packages' YAML changed (also
                                    --graph and --step, where it goes to run.sh)
  scripts/bench.py --mpc --runs N   the same N times: each time's median over the runs, and each
                                    run's own (the machine's speed changes in spells of seconds)
  scripts/bench.py --step           where the time of one control step goes in the composed
                                    process (cProfile of its loop, per step)
  scripts/bench.py --multihost      the graph across two hosts made of network namespaces (needs
                                    root and iproute2; asim_experiments.multihost): the bytes per
                                    second of the recording and on the link, plan latency from
                                    host B to host A, plan age at use; a 2 s cut and a 4 s thin link
  scripts/bench.py ... --json FILE  also write the figures as JSON

The measurements are asim_experiments.bench. This machine is shared and noisy: rerun and
compare medians, not single figures.
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import _bootstrap
from _cli import add_override_arguments


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--sim', action='store_true', help='benchmark the simulator alone')
    parser.add_argument('--graph', action='store_true', help='benchmark the whole graph')
    parser.add_argument('--mpc', action='store_true', help='benchmark the controllers alone, without ROS')
    parser.add_argument('--step', action='store_true',
                        help='where the time of one control step goes in the composed process (cProfile)')
    parser.add_argument('--multihost', action='store_true', help='the graph across two hosts (network namespaces)')
    parser.add_argument('--framework', choices=('proposed', 'standard'), default='proposed')
    parser.add_argument('--compose', default='control,none', metavar='LIST',
                        help='--graph: the deployments to measure, in order (run.sh --compose values; '
                             'default control,none: composed, then one process per node)')
    parser.add_argument('--seconds', type=float, default=None,
                        help='measurement window (s; default 10 for --sim, 60 for --graph realtime; '
                             'the run with an extra subscriber takes half of it)')
    parser.add_argument('--lockstep-seconds', type=float, default=10.0,
                        help='simulated seconds of the --graph lockstep run (default 10)')
    parser.add_argument('--json', type=Path, help='write the figures to this JSON file')
    parser.add_argument('--md', type=Path, help='--graph: also write the deployments side by side as a Markdown table')
    parser.add_argument('--runs', type=int, default=1,
                        help='--mpc: measure this many times and report the medians over the runs (default 1)')
    add_override_arguments(parser, '--mpc, --graph, --step: ')
    args = parser.parse_args()
    if not (args.sim or args.graph or args.mpc or args.step or args.multihost):
        parser.error('choose what to benchmark: --sim, --graph, --mpc, --step and/or --multihost')
    if args.set and (args.sim or args.multihost):
        parser.error('--set and --preset apply to --mpc, --graph and --step only')
    if args.runs < 1 or (args.runs > 1 and not args.mpc):
        parser.error('--runs takes a count >= 1 and applies to --mpc only')
    deployments = args.compose.split(',')
    if any(d not in ('control', 'none') for d in deployments):
        parser.error(f'--compose: unknown deployment in {args.compose!r} (control, none)')
    _bootstrap.ensure_environment(__file__)
    from asim_experiments import bench
    from asim_ros.config import checked_overrides

    try:
        args.set = checked_overrides(args.set, _bootstrap.ROOT)
    except ValueError as exc:
        parser.error(str(exc))
    results = {}
    with tempfile.TemporaryDirectory(prefix='asim-bench-') as tmp:
        if args.sim:
            results.update(bench.bench_sim(args.seconds or 10.0, Path(tmp)))
        if args.mpc:
            results.update(bench.bench_mpc(args.framework, args.set, args.runs))
        if args.step:
            results.update(bench.bench_step(args.seconds or 20.0, args.framework, Path(tmp), args.set))
        if args.graph:
            results.update(bench.bench_graph(args.seconds or 60.0, args.lockstep_seconds, args.framework,
                                             deployments, Path(tmp), args.set))
        if args.multihost:
            from asim_experiments import multihost
            results.update(multihost.bench(Path(tmp), args.seconds or 20.0))
    flat = bench.flatten(results)
    width = max(len(k) for k in flat)
    for key, value in flat.items():
        print(f'{key:<{width}}  {value}')
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + '\n')
    if args.md and any(name in results for name in bench.DEPLOYMENTS.values()):
        args.md.write_text(bench.markdown_table(results))


if __name__ == '__main__':
    main()
