#!/usr/bin/env python3
"""The certificate checked on a recorded run: error <= V at every step, the bound's decay over
each stretch between restarts (recomputed from the recorded V, classified by whether the foot
stayed flat), and the contact-consistent anchor's share of exact answers.

  scripts/check_certificate.py BAG [--json FILE]
  scripts/check_certificate.py --record DIR [--set NODE.PARAM=VALUE | --preset NAME] [--json FILE]
                                 record a 16 s lockstep run with four pushes first (into DIR/bags)

Prints the figures as JSON (asim_experiments.certificate_check); exit code 2 if BAG is not a bag.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _bootstrap
from _cli import add_override_arguments


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', type=Path, nargs='?', help='a bag written by the recorder')
    parser.add_argument('--record', type=Path, metavar='DIR',
                        help='record a lockstep run with pushes into DIR first, and check its bag')
    add_override_arguments(parser, 'with --record: ')
    parser.add_argument('--json', type=Path, help='also write the figures to this file')
    args = parser.parse_args()
    if (args.bag is None) == (args.record is None):
        parser.error('give a BAG or --record DIR')
    if args.set and args.record is None:
        parser.error('--set and --preset need --record')
    _bootstrap.ensure_environment(__file__)
    from asim_experiments.certificate_check import run
    from asim_ros.config import checked_overrides

    try:
        args.set = checked_overrides(args.set, _bootstrap.ROOT)
    except ValueError as exc:
        parser.error(str(exc))
    return run(args.bag, args.record, args.set, args.json)


if __name__ == '__main__':
    sys.exit(main())
