#!/usr/bin/env python3
"""Soak run of the asim graph (asim_experiments.soak): realtime, recorded, pushed at random
times, watched from outside. Usually started as scripts/soak.sh MINUTES [options]."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import _bootstrap


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('minutes', type=float, help='length of the run in minutes of simulation time')
    parser.add_argument('--framework', default='proposed', choices=['proposed', 'standard'])
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--sample', type=float, default=15.0, help='seconds of wall time between samples')
    parser.add_argument('--json', help='write the figures as JSON')
    parser.add_argument('--md', help='write the report as markdown')
    parser.add_argument('--keep-bag', metavar='DIR', help='write the bag here (default: a temporary folder)')
    args = parser.parse_args(argv)
    if not 0 < args.minutes <= 24 * 60:
        parser.error('MINUTES must be positive and at most a day')
    _bootstrap.ensure_environment(__file__)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from asim_experiments import soak

    result = soak.soak(args)
    text = soak.markdown(result)
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + '\n')
    if args.md:
        Path(args.md).write_text(text)
    return 0 if soak.passed(result) else 1


if __name__ == '__main__':
    sys.exit(main())
