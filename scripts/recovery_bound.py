#!/usr/bin/env python3
"""What could any controller recover? Witness trajectories of the robot itself.

For each case (body, point, direction, duration, as in push_sweep.py) and each impulse, a
push-recovery trajectory of the fixed-foot rigid-body model is searched by direct transcription
(IPOPT via CasADi): from rest at the nominal posture, through the push, back to rest within the
horizon, with the robot's torque limit and friction (asim_description/config/robot.yaml), the exact contact
wrench cone of the flat sole and the CoM above the fall threshold. The trajectory does not know
the push in advance: for its first --reaction-delay s (default 20 ms) the torque stays the standing
one; from then on it knows the push's force and its end (an idealised disturbance observer: the
project's controllers only see its effect on the state). A trajectory found is then
replayed on the free-foot MuJoCo robot (its torques plus a joint PD with the wbc's posture gains);
when the plan ends, at rest, a standing controller takes over (--finish: by default the standard
framework's, in-process, which takes back the few centimetres the replay drifted from the plan).
The run is judged by the recovery criteria of the sweeps (asim_sim.balance.RecoveryCriteria,
--max-tilt as in push_sweep.py). An impulse counts as witnessed when that replay recovers.

A witnessed impulse shows what the robot can do; no controller of this project is involved. An
impulse without a witness proves nothing (IPOPT is a local method). Impulses are tried in
ascending order, each warm-started from the last trajectory found, then from rest.

  scripts/recovery_bound.py                        default cases, impulses 3 to 7 N*s in steps of 0.5
  scripts/recovery_bound.py --body link4 --point 0 0 1.05 --directions +x --impulses 3.5 4.5
  scripts/recovery_bound.py --max-tilt 0.5         the sole must stay flat as well
  scripts/recovery_bound.py --max-tilt 0.5 --cop-margin 0.08   ... planned further from heel and toe
  scripts/recovery_bound.py --mirror               each push as the mirror image of the opposite one's plan

Writes OUT/recovery_bound.md and OUT/recovery_bound.json: {"cases": [{"body", "point",
"direction", "duration", "trials": [{"impulse", "planned", "recovered", "why",
"max_tilt_deg", "arm_turns"}], "max_witnessed_impulse"}], "dt", "horizon", "reaction_delay", "finish",
"max_foot_tilt_deg", "cop_margin", "friction_scale", "mirror"}
(impulses in N*s; arm_turns: the largest excursion of an arm joint in the plan, in turns).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _bootstrap
from _cli import (CONE_MARGIN_RANGES, add_cone_margin_arguments, add_push_case_arguments, cone_margin_checks,
                  refuse_out_of_range, require_point_with_body)

ROOT = _bootstrap.ROOT
DEFAULT_IMPULSES = (3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0)


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_push_case_arguments(p, 'the default cases of push_sweep.py')
    p.add_argument('--impulses', type=float, nargs='+', default=list(DEFAULT_IMPULSES),
                   help='impulses to try, N*s (default 3 to 7 in steps of 0.5)')
    p.add_argument('--dt', type=float, default=0.01, help='knot spacing of the trajectory, s (default 0.01)')
    p.add_argument('--horizon', type=float, default=3.0,
                   help='s from the push start to rest (default 3; the criteria judge 4 s after the push)')
    p.add_argument('--reaction-delay', type=float, default=0.02, metavar='S',
                   help='s from the push start during which the torque stays the standing one; from then '
                        'on the trajectory knows the push (default 0.02)')
    p.add_argument('--max-tilt', type=float, default=None, metavar='DEG',
                   help='stricter criterion: the sole must also stay flat, its tilt never above DEG')
    # The defaults are asim_experiments.recovery_bound's COP_MARGIN and FRICTION_SCALE (the
    # scripts parse before the project's packages are importable).
    add_cone_margin_arguments(p, 0.05, 0.9, ('; larger margins leave the replay more room to keep the sole flat', ''))
    p.add_argument('--mirror', action='store_true',
                   help='plan each push\'s mirror image (the other direction; the other arm for an arm) and '
                        'replay the plan\'s mirror image: the robot is mirror-symmetric, IPOPT\'s local optima are not')
    p.add_argument('--finish', choices=['standard', 'proposed', 'hold'], default='standard',
                   help='after the plan: that framework\'s controllers, or hold the last posture (default standard)')
    p.add_argument('--out', type=Path, default=ROOT / 'results' / 'recovery_bound',
                   help='output folder (default results/recovery_bound/)')
    args = p.parse_args(argv)
    refuse_out_of_range(p, (
        ('--duration', args.duration, 0.0 < args.duration <= 1.0),
        ('--dt', args.dt, 0.0 < args.dt <= 0.05),
        ('--horizon', args.horizon, args.duration + 0.5 <= args.horizon <= 10.0),
        ('--reaction-delay', args.reaction_delay, 0.0 <= args.reaction_delay <= args.duration),
        ('--max-tilt', args.max_tilt, args.max_tilt is None or 0.0 < args.max_tilt < 5.0),
        *cone_margin_checks(args),
    ), args.impulses, 'duration (0, 1] s, dt (0, 0.05] s, horizon at least duration + 0.5 s and at most '
       '10 s, reaction-delay [0, duration] s, max-tilt (0, 5) deg, ' + CONE_MARGIN_RANGES)
    require_point_with_body(p, args)
    return args


def main(argv=None) -> int:
    args = parse(argv)
    _bootstrap.ensure_environment(__file__)
    from asim_experiments.witness import run_case, run_over_cases, write_outputs

    return run_over_cases(args, run_case, write_outputs, 'recovery_bound')


if __name__ == '__main__':
    sys.exit(main())
