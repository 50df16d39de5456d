#!/usr/bin/env python3
"""Largest recovered push, by bisection, for each framework: the push-recovery comparison.

For every case (body, point, direction, duration) and framework, pushes of growing impulse are
applied from rest at the nominal posture, with /asim/reset between trials, in lockstep mode, each
push scheduled 0.5 s of simulation time into its trial's episode (so each trial is
deterministic). A trial is recovered when the robot never falls and is back near
rest `--settle` seconds after the push (asim_sim.balance.RecoveryCriteria). The largest
recovered impulse is found to `--resolution` N*s. One graph per framework runs in parallel, each
in its own ROS domain (with --mode realtime one after the other, paced to the wall clock).

With --single-process the same trials run without ROS, in one process per framework: the same
modules (template MPC, interface design, feedback linearization or QP tracker, MuJoCo) with the
parameters of the packages' YAML files (and --set), stepped in lockstep order, each trial on
freshly built controllers. A four-case sweep of both frameworks takes about a minute: a tool to
explore parameters before measuring them in the graph (the results are not the graph's).

  scripts/push_sweep.py                       default cases, both frameworks, results/ outputs
  scripts/push_sweep.py --body link3 --point 0 0 1.0 --directions +x --frameworks proposed
  scripts/push_sweep.py --single-process --set mpc.horizon_steps=25 --out /tmp/sweep
  scripts/push_sweep.py --single-process --max-tilt 0.5 --out results/flat_sole
  scripts/push_sweep.py --mode realtime       the same trials with the graph paced to the wall clock

--max-tilt DEG adds a stricter criterion: the sole must stay flat, never tilting more than DEG
(both controllers assume a flat foot, while the fall threshold lets a robot rock on its toe).

Writes push_sweep.md (a table), push_sweep.png and push_sweep.json in --out (the fields:
docs/results.md, "Output files").

--random N: the random-push benchmark instead of the bisection (asim_experiments.random_pushes).
N pushes drawn from --seed S (numpy's seeded Generator: the same pushes on any machine): the
body uniformly among link2..link5, the point uniformly along its length (its z axis, from the
joint to the tip), +x or -x with equal probability, the duration uniform in --duration-range
(default 0.05-0.2 s, on the 1 ms physics step) and the impulse uniform in --impulse-range
(default 1.0-6.0 N*s: from pushes both frameworks recover to pushes neither does). Each push is
one trial of the bisection's protocol (from rest at the nominal posture, after /asim/reset,
0.5 s into its episode; graph or --single-process, --set as above), run once and judged twice:
by the fall threshold alone and with the sole flat (--max-tilt, default 0.5 deg with --random).
Writes random_pushes.md, random_pushes.png and random_pushes.json in --out (default
results/random_pushes/, with --single-process results/random_pushes/single_process/; the fields:
docs/results.md, "Output files").

  scripts/push_sweep.py --random 100 --seed 1                        graph, both frameworks
  scripts/push_sweep.py --random 100 --seed 1 --single-process --set wbc.anchor=contact_consistent
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _bootstrap
from _cli import add_override_arguments, add_push_case_arguments

ROOT = _bootstrap.ROOT


def parse():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_push_case_arguments(p)
    p.add_argument('--frameworks', nargs='+', default=['proposed', 'standard'], choices=['proposed', 'standard'])
    p.add_argument('--resolution', type=float, default=0.25, help='bisection resolution, N*s (default 0.25)')
    p.add_argument('--max-impulse', type=float, default=16.0, help='upper end of the search, N*s (default 16)')
    p.add_argument('--settle', type=float, default=None,
                   help='s after the push to be back at rest (default: RecoveryCriteria, 4 s)')
    p.add_argument('--max-tilt', type=float, default=None, metavar='DEG',
                   help='stricter criterion: the sole must also stay flat, its tilt never above DEG '
                        '(default: only the fall threshold; with --random both are judged, DEG 0.5)')
    p.add_argument('--out', type=Path, default=ROOT / 'results',
                   help='output folder (default results/; with --random results/random_pushes/)')
    p.add_argument('--json', type=Path,
                   help='also write the JSON here (default: OUT/push_sweep.json, with --random OUT/random_pushes.json)')
    add_override_arguments(p)
    p.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep',
                   help='the graph\'s mode (default lockstep: deterministic trials; realtime: paced to '
                        'the wall clock, one framework after the other; default output: results/realtime/)')
    p.add_argument('--single-process', action='store_true',
                   help='run the trials without ROS, in one process per framework (default output: '
                        'results/single_process/)')
    p.add_argument('--random', type=int, metavar='N',
                   help='the random-push benchmark: N seeded random pushes instead of the bisection')
    p.add_argument('--seed', type=int, default=1, help='seed of the random pushes (default 1)')
    p.add_argument('--impulse-range', type=float, nargs=2, default=[1.0, 6.0], metavar=('LO', 'HI'),
                   help='random pushes: impulse range, N*s (default 1.0 6.0)')
    p.add_argument('--duration-range', type=float, nargs=2, default=[0.05, 0.2], metavar=('LO', 'HI'),
                   help='random pushes: duration range, s (default 0.05 0.2)')
    args = p.parse_args()

    def changed(*dests):
        return ', '.join('--' + d.replace('_', '-') for d in dests if getattr(args, d) != p.get_default(d))

    if args.mode == 'realtime' and args.single_process:
        p.error('--mode realtime: the single-process loop has no wall clock (it is lockstep)')
    if args.random is None:
        if changed('seed', 'impulse_range', 'duration_range'):
            p.error(f'{changed("seed", "impulse_range", "duration_range")}: only with --random')
        if args.out == ROOT / 'results' and (args.single_process or args.mode == 'realtime'):
            args.out = ROOT / 'results' / ('single_process' if args.single_process else 'realtime')
        return args
    bisection_only = ('body', 'point', 'duration', 'directions', 'resolution', 'max_impulse', 'mode')
    if changed(*bisection_only):
        p.error(f'{changed(*bisection_only)}: not with --random (it draws the pushes)')
    if args.random < 1:
        p.error(f'--random N needs N >= 1, got {args.random}')
    for name, (lo, hi) in (('--impulse-range', args.impulse_range), ('--duration-range', args.duration_range)):
        if not (lo == lo and hi == hi and 0.0 < lo <= hi < float('inf')):
            p.error(f'{name} needs 0 < LO <= HI, got {lo} {hi}')
    if args.out == ROOT / 'results':
        args.out = ROOT / 'results' / 'random_pushes'
        if args.single_process:
            args.out = args.out / 'single_process'
    return args


def main() -> int:
    args = parse()
    _bootstrap.ensure_environment(__file__)
    from asim_ros.config import expand_presets

    try:
        args.set = expand_presets(args.set, ROOT)
    except ValueError as exc:
        print(f'push_sweep.py: --preset: {exc}', file=sys.stderr)
        return 2
    if args.random is not None:
        from asim_experiments.random_pushes import run
    else:
        from asim_experiments.push_sweep import run

    return run(args)


if __name__ == '__main__':
    sys.exit(main())
