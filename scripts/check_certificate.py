#!/usr/bin/env python3
"""The certificate checked on a recorded run: error <= V at every step, the bound's decay over
each stretch between restarts (recomputed from the recorded V, classified by whether the foot
stayed flat), and the contact-consistent anchor's share of exact answers.

  scripts/check_certificate.py BAG [--json FILE]
  scripts/check_certificate.py --record DIR [--set NODE.PARAM=VALUE] [--json FILE]
                                 record a 16 s lockstep run with four pushes first (into DIR/bags)

Prints the figures as JSON (asim_experiments.certificate_check); exit code 2 if BAG is not a bag.
"""
from __future__ import annotations

import sys

import _bootstrap


def main(argv=None) -> int:
    _bootstrap.ensure_environment(__file__)
    from asim_experiments.certificate_check import main as check

    return check(argv)


if __name__ == '__main__':
    sys.exit(main())
