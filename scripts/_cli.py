"""Command-line pieces that several scripts share. Standard library only: scripts parse their
arguments before the project's environment is in force."""
from __future__ import annotations

import argparse
import math


def add_push_case_arguments(parser, default_note: str = 'the default cases') -> None:
    """--body, --point, --duration, --directions: which pushes a sweep or a bound tries."""
    parser.add_argument('--body', help=f'push this body only (default: {default_note})')
    parser.add_argument('--point', type=float, nargs=3, metavar=('X', 'Y', 'Z'),
                        help='point of application in the body frame, m (with --body)')
    parser.add_argument('--duration', type=float, default=0.1, help='push duration, s (default 0.1)')
    parser.add_argument('--directions', nargs='+', default=['+x', '-x'], choices=['+x', '-x'],
                        help='push directions (default both; write a single -x as --directions=-x)')


def refuse_out_of_range(parser, checks, impulses, ranges: str) -> None:
    """Stop with a usage error naming every option out of its range. `checks` holds (option,
    value, ok) with value a number or None (not given): a value that is not finite is out of range
    whatever ok says. Every impulse must be finite and in (0, 50] N*s. `ranges` closes the message
    with each option's range."""
    bad = [f'{name} {value}' for name, value, ok in checks
           if not (ok and (value is None or math.isfinite(value)))]
    bad += [f'--impulses {j}' for j in impulses if not (math.isfinite(j) and 0.0 < j <= 50.0)]
    if bad:
        parser.error('out of range: ' + ', '.join(bad) + f' ({ranges}, impulses (0, 50] N*s)')


def add_cone_margin_arguments(parser, cop_margin: float, friction_scale: float, notes=('', '')) -> None:
    """--cop-margin and --friction-scale: the margins of the contact cone a plan keeps to
    (asim_experiments.recovery_bound.planning_contact), with these defaults; `notes` end their helps."""
    parser.add_argument('--cop-margin', type=float, default=cop_margin, metavar='M',
                        help=f'm of sole the plans keep from heel and toe (default {cop_margin:g}{notes[0]})')
    parser.add_argument('--friction-scale', type=float, default=friction_scale, metavar='S',
                        help=f'share of the friction coefficient the plans use (default {friction_scale:g}{notes[1]})')


def cone_margin_checks(args) -> tuple:
    """The range checks of add_cone_margin_arguments' options, for refuse_out_of_range (their
    ranges: CONE_MARGIN_RANGES)."""
    return (('--cop-margin', args.cop_margin, 0.0 <= args.cop_margin < 0.1),
            ('--friction-scale', args.friction_scale, 0.0 < args.friction_scale <= 1.0))


CONE_MARGIN_RANGES = 'cop-margin [0, 0.1) m, friction-scale (0, 1]'


def require_point_with_body(parser, args) -> None:
    """Stop with a usage error when --body comes without --point: for the scripts whose model has
    no default point on a body (push_sweep.py takes the body's origin instead)."""
    if args.body and args.point is None:
        parser.error('--body needs --point')


class _Preset(argparse.Action):
    # Kept as ('preset', NAME) in the --set list, in order: the script expands it once in the
    # environment (asim_ros.config.expand_presets), which reads the presets' YAML.
    def __call__(self, parser, namespace, value, option_string=None):
        setattr(namespace, self.dest, [*(getattr(namespace, self.dest) or []), ('preset', value)])


def add_override_arguments(parser, applies_to: str = '') -> None:
    """--set NODE.PARAM=VALUE and --preset NAME, both into args.set in the order given (a later
    override wins), as scripts/run.sh takes them; `applies_to` starts their help."""
    parser.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                        help=applies_to + "override a parameter of the packages' YAML (repeatable)")
    parser.add_argument('--preset', action=_Preset, dest='set', metavar='NAME',
                        help=applies_to + 'the --set options of a named preset of src/asim_ros/config/presets.yaml '
                        '(e.g. contact_consistent_release)')
