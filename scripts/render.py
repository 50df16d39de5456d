#!/usr/bin/env python3
"""A video (or PNG frames) of a recorded asim run, rendered offscreen with MuJoCo.

  scripts/render.py BAG -o out.mp4 [--fps 30] [--width 960 --height 540] [--frames DIR]
                    [--start S] [--end S]

BAG is a bag written by the recorder (scripts/run.sh): a .mcap file or a rosbag2 bag directory.
The robot is posed from each recorded /asim/robot_state (foot pose and joint positions through
the forward kinematics of the one robot description) and drawn with:

  red sphere      CoM of the moving bodies
  green disc      CoP, on the sole (green outline: the support polygon; grey: no contact)
  blue sphere     the template LIP's point mass at that time, its leg from the template CoP,
                  and the planned CoM (blue) and CoP (teal) over the MPC horizon
                  (/asim/lip_trajectory)
  orange arrow    a push (/asim/push_event), ending at its point of application, with its
                  impulse; kept 0.5 s after the push so that short pushes can be seen

and a caption with the framework, the simulation time and the impulse of the push shown.

The video lasts as long as the recording (simulation time): round(duration x fps) frames, frame
k showing the newest state at or before t0 + k / fps. It is H.264 in MP4 (yuv420p), written with
PyAV; width and height must be even. With --frames DIR every frame is also written as
DIR/frame_00000.png, ...; with --frames and no -o only the PNGs are written. --start and --end
(seconds from the first recorded state) keep a part of the run.

No display is needed: MuJoCo renders through EGL (or OSMesa) with Mesa's software renderer where
there is no GPU; set MUJOCO_GL to force one. When neither works the script says which Debian
package to install and exits with status 3. A path that is not a readable bag: status 2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _bootstrap

PROG = 'render.py'


def positive_even(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a whole number: {text!r}') from None
    if value < 16 or value > 4096 or value % 2:
        raise argparse.ArgumentTypeError(f'must be even and within 16..4096 (H.264 with yuv420p), got {value}')
    return value


def frame_rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not 1 <= value <= 240:
        raise argparse.ArgumentTypeError(f'must be within 1..240 frames per second, got {value}')
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag', metavar='BAG', type=Path, help='a .mcap file or a rosbag2 bag directory')
    p.add_argument('-o', '--output', metavar='OUT.mp4', type=Path, help='the video to write')
    p.add_argument('--fps', type=frame_rate, default=30.0, help='frames per second (default 30)')
    p.add_argument('--width', type=positive_even, default=960, help='pixels (default 960)')
    p.add_argument('--height', type=positive_even, default=540, help='pixels (default 540)')
    p.add_argument('--frames', metavar='DIR', type=Path, help='also write every frame as a PNG here')
    p.add_argument('--start', type=float, default=0.0, metavar='S',
                   help='first frame, s after the first recorded state (default 0)')
    p.add_argument('--end', type=float, default=None, metavar='S',
                   help='stop before this time, s after the first recorded state (default: the end)')
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.output is None and args.frames is None:
        parser.error('nothing to write: give -o OUT.mp4, --frames DIR or both')
    if args.start < 0 or (args.end is not None and args.end <= args.start):
        parser.error('--start must be >= 0 and --end after it')
    if args.output is not None and args.output.suffix.lower() != '.mp4':
        parser.error(f'the video is written as MP4: -o must end in .mp4, got {args.output}')
    _bootstrap.ensure_environment(__file__)
    from asim_viz.video import render, say

    try:
        return render(args)
    except KeyboardInterrupt:
        say('interrupted')
        return 130


if __name__ == '__main__':
    sys.exit(main())
