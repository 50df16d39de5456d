#!/usr/bin/env python3
"""Figures and a summary of one recorded asim run.

  scripts/plot.py BAG [-o DIR]

BAG is a bag written by the recorder (scripts/run.sh): a .mcap file or a rosbag2 bag directory.
Writes into DIR (default: <bag stem>_plots/ next to the bag):

  certificate.png   output error, simulation function V and certified bound over time
                    (/asim/certificate, log scale), the spans in which the bound restarted
                    shaded by reason
  com_cop.png       CoM x (/asim/robot_state), template LIP x (/asim/momentum_rate x_lip[0])
                    and CoP x against the sole limits (foot_x + heel / toe of the sole)
  momentum.png      centroidal angular momentum k (/asim/robot_state)
  torques.png       joint torques (/asim/joint_torque), one line per joint
  anchor.png        the contact-consistent anchor (/asim/anchor): the smallest CWC margin of the
                    momentum rate it realised, the part of the interface's u_task it did not
                    realise, and the steps it did not certify or released, shaded
  summary.json      max error, certificate compliance (% of certificates with holds), the bound's
                    restarts (count per reason, spans, the longest certified stretch), minimum
                    CoP margin while in contact, pushes, fallen and why, run duration, messages
                    per topic, whether the bag is truncated, and why any figure was skipped;
                    with the contact-consistent anchor (/asim/anchor) its answers per stage,
                    the shares it certified and answered exactly, its smallest CWC margin and
                    the largest part of u_task it did not realise (anchor: null without the
                    topic)

After a fall the figures end AFTER_FALL_S past it, with the axes of the standing part.

Pushes (/asim/push_event) are shaded on every figure, with their impulse in the legend, and so
are the stretches the recorder marked as recorded late or lost (/asim/recording_gaps, listed in
summary.json as recording_gaps). Time is simulation time (header stamps), in seconds.

A figure whose topic is not in the bag (a standard-framework run has no /asim/certificate) is
skipped and the summary says why. A bag cut short (recorder killed) is plotted as far as it can
be read, with a warning ("bag truncated: ..."), exit code 0. A path that is not a readable bag
is reported in one line, exit code 2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _bootstrap


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='plot.py', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag', metavar='BAG', type=Path, help='a .mcap file or a rosbag2 bag directory')
    p.add_argument('-o', '--output', metavar='DIR', type=Path, default=None,
                   help='where to write the figures and summary.json '
                        '(default: <bag stem>_plots/ next to the bag)')
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    _bootstrap.ensure_environment(__file__)
    from asim_viz.plots import plot, say

    try:
        return plot(args)
    except KeyboardInterrupt:
        say('interrupted')
        return 130


if __name__ == '__main__':
    sys.exit(main())
