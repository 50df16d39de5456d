#!/usr/bin/env python3
"""What does a whole-body MPC recover that sees only the state, as the project's controllers do?

The witnesses of scripts/recovery_bound.py know the push 20 ms after it starts and plan the
whole recovery at once. Here the same model, torque limit and contact cone are planned over a
receding horizon from the measured joint state, with no push in the model
(asim_experiments.whole_body_mpc), on the MuJoCo robot; after --handover s the standard
framework's controllers take over, as after a witness. The robot waits for each solve: this is
such a controller with unlimited computing. --known-push-after S gives it the witnesses'
knowledge of the push instead, and --push-hold S with it a push observer's (the force seen that
late, held S s ahead, its end not known). Judged by the sweeps' recovery criteria (--max-tilt as
in push_sweep.py).

  scripts/whole_body_mpc.py --max-tilt 0.5                   default cases, impulses 3.5 to 5.5
  scripts/whole_body_mpc.py --body link4 --point 0 0 1.05 --directions +x --impulses 3.5 3.75
  scripts/whole_body_mpc.py --max-tilt 0.5 --known-push-after 0.02

Writes OUT/whole_body_mpc.md and OUT/whole_body_mpc.json: {"cases": [{"body", "point",
"direction", "duration", "trials": [{"impulse", "recovered", "why", "max_tilt_deg", "solves",
"unconverged", "solve_s_median"}], "max_recovered_impulse"}], "settings" (horizon, dt,
replan_period, handover, cop_margin, friction_scale, known_push_after, push_hold),
"max_foot_tilt_deg"} (impulses in N*s; max_recovered_impulse: the largest recovered impulse
below the first failure).
About two minutes per impulse.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _bootstrap
from _cli import (CONE_MARGIN_RANGES, add_cone_margin_arguments, add_push_case_arguments, cone_margin_checks,
                  refuse_out_of_range, require_point_with_body)

ROOT = _bootstrap.ROOT
DEFAULT_IMPULSES = (3.5, 4.0, 4.5, 5.0, 5.5)


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_push_case_arguments(p, 'the default cases of push_sweep.py')
    p.add_argument('--impulses', type=float, nargs='+', default=list(DEFAULT_IMPULSES),
                   help='impulses to try in ascending order until one fails, N*s (default 3.5 to 5.5 in steps of 0.5)')
    p.add_argument('--horizon', type=float, default=1.0, help='planning horizon, s (default 1)')
    p.add_argument('--dt', type=float, default=0.02, help='knot spacing, s (default 0.02)')
    p.add_argument('--replan-period', type=float, default=0.02, metavar='S', help='s between plans (default 0.02)')
    p.add_argument('--handover', type=float, default=2.5, metavar='S',
                   help='s after the push start at which the standard framework takes over (default 2.5)')
    p.add_argument('--max-tilt', type=float, default=None, metavar='DEG',
                   help='stricter criterion: the sole must also stay flat, its tilt never above DEG')
    add_cone_margin_arguments(p, 0.03, 0.95, ('; the witnesses keep 0.05', '; the witnesses use 0.9'))
    p.add_argument('--known-push-after', type=float, default=None, metavar='S',
                   help='the MPC knows the push\'s force and end from S s after it starts, as the witnesses of '
                        'recovery_bound.py do (default: it never knows it)')
    p.add_argument('--push-hold', type=float, default=None, metavar='S',
                   help='with --known-push-after: the MPC does not know the push\'s end, it sees the force '
                        'as it was that long ago (a push observer\'s view) and holds it S s ahead')
    p.add_argument('--all', action='store_true', help='try every impulse, also after a failure')
    p.add_argument('--out', type=Path, default=ROOT / 'results' / 'whole_body_mpc',
                   help='output folder (default results/whole_body_mpc/)')
    args = p.parse_args(argv)
    refuse_out_of_range(p, (
        ('--duration', args.duration, 0.0 < args.duration <= 1.0),
        ('--dt', args.dt, 0.0 < args.dt <= 0.05),
        ('--replan-period', args.replan_period, args.dt <= args.replan_period <= 0.1),
        ('--horizon', args.horizon, args.replan_period < args.horizon <= 3.0),
        ('--handover', args.handover, args.duration <= args.handover <= 4.0),
        ('--max-tilt', args.max_tilt, args.max_tilt is None or 0.0 < args.max_tilt < 5.0),
        *cone_margin_checks(args),
        ('--known-push-after', args.known_push_after,
         args.known_push_after is None or 0.0 <= args.known_push_after <= args.duration),
        ('--push-hold', args.push_hold, args.push_hold is None
         or (args.known_push_after is not None and 0.0 < args.push_hold <= args.horizon)),
    ), args.impulses, 'duration (0, 1] s, dt (0, 0.05] s, replan-period [dt, 0.1] s, horizon '
       '(replan-period, 3] s, handover [duration, 4] s, max-tilt (0, 5) deg, ' + CONE_MARGIN_RANGES
       + ', known-push-after [0, duration] s, push-hold (0, horizon] s with '
       'known-push-after')
    require_point_with_body(p, args)
    return args


def main(argv=None) -> int:
    args = parse(argv)
    _bootstrap.ensure_environment(__file__)
    from asim_experiments.whole_body_mpc import run_case, write_outputs
    from asim_experiments.witness import run_over_cases

    return run_over_cases(args, run_case, write_outputs, 'whole_body_mpc')


if __name__ == '__main__':
    sys.exit(main())
