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
import time
from pathlib import Path

import _bootstrap

PROG = 'render.py'
T_ROBOT_STATE = '/asim/robot_state'
T_PLAN = '/asim/lip_trajectory'
T_PUSH = '/asim/push_event'
EXIT_NOT_A_BAG = 2
EXIT_NO_GL = 3


def say(text: str) -> None:
    print(f'{PROG}: {text}', file=sys.stderr, flush=True)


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


class BagRun:
    """What the pictures need from a bag: the states chosen for the frames, plans, pushes."""

    def __init__(self, path: Path, fps: float):
        from rclpy.serialization import deserialize_message
        from asim_msgs.msg import LipTrajectory, PushEvent

        from asim_sim import bag
        from asim_sim import markers as mk
        from asim_sim.messages import MalformedMessage, peek_stamp_ns
        from asim_sim.render import FramePicker

        self.picker = FramePicker(fps)
        self.plans, self.pushes = [], []
        self.skipped = {}
        reader = bag.BagReader(path)
        for m in reader.messages(topics=[T_ROBOT_STATE, T_PLAN, T_PUSH]):
            try:
                if m.topic == T_ROBOT_STATE:
                    self.picker.offer(peek_stamp_ns(m.data), m.data)
                elif m.topic == T_PLAN:
                    self.plans.append(mk.PlanView.from_msg(deserialize_message(m.data, LipTrajectory)))
                else:
                    self.pushes.append(mk.PushView.from_msg(deserialize_message(m.data, PushEvent)))
            except (ValueError, MalformedMessage, RuntimeError) as exc:
                key = f'{m.topic}: {exc}'
                self.skipped[key] = self.skipped.get(key, 0) + 1
        self.plans.sort(key=lambda p: p.stamp_ns)
        self.truncated, self.problem = reader.truncated, reader.problem
        self.framework = ''
        if not self.truncated:
            meta = reader.info().rosbag2_metadata or {}
            self.framework = str((meta.get('custom_data') or {}).get('framework', ''))
        if not self.framework and self.plans:
            self.framework = self.plans[-1].framework
        self.frames = self.picker.finish()


def render(args: argparse.Namespace) -> int:
    from asim_sim import bag
    from asim_sim import render as rd

    try:
        backend = rd.choose_gl_backend()
    except rd.GLUnavailable as exc:
        say(f'error: {exc}')
        return EXIT_NO_GL

    from rclpy.serialization import deserialize_message
    from asim_msgs.msg import RobotState

    from asim_sim import markers as mk

    started = time.monotonic()
    try:
        run = BagRun(args.bag, args.fps)
    except bag.BagReadError as exc:
        say(f'error: not a readable bag: {exc}')
        return EXIT_NOT_A_BAG
    if run.truncated:
        say(f'warning: bag truncated: {run.problem}; rendering what is readable')
    for what, n in run.skipped.items():
        say(f'warning: skipped {n} message(s) of {what}')
    if not run.frames:
        say(f'error: {args.bag} has no readable {T_ROBOT_STATE} messages: nothing to render')
        return 1
    if not run.plans:
        say(f'note: no {T_PLAN} in the bag: the template is not drawn')

    first = round(args.start * args.fps)
    last = len(run.frames) if args.end is None else min(len(run.frames), round(args.end * args.fps))
    if first >= last:
        say(f'error: --start {args.start} / --end {args.end} leave no frame of the '
            f'{len(run.frames) / args.fps:.2f} s recording')
        return 1
    run.frames = run.frames[first:last]
    n = len(run.frames)
    duration = n / args.fps
    say(f'{n} frames ({duration:.2f} s at {args.fps:g} fps, {args.width} x {args.height}), '
        f'OpenGL through {backend}')
    renderer = rd.SceneRenderer(args.width, args.height)
    writer = rd.VideoWriter(args.output, args.width, args.height, args.fps) if args.output else None
    if args.frames:
        args.frames.mkdir(parents=True, exist_ok=True)
    hold = renderer.style.push_hold
    plan_stamps = [p.stamp_ns for p in run.plans]
    state, state_raw, bad_states = None, None, 0
    try:
        for k, (stamp, raw) in enumerate(run.frames):
            if raw is not state_raw:
                try:
                    state = mk.StateView.from_msg(deserialize_message(raw, RobotState))
                    state_raw = raw
                except (ValueError, RuntimeError):
                    bad_states += 1     # keep the previous picture
            if state is None:
                continue
            plan = mk.latest_plan(run.plans, state.stamp_ns, state.episode, plan_stamps)
            caption = mk.caption_text(run.framework, state.stamp_ns, run.pushes, hold, state.fallen)
            image = renderer.render(state, plan, run.pushes, caption)
            if writer is not None:
                writer.write(image)
            if args.frames:
                from PIL import Image
                Image.fromarray(image).save(args.frames / f'frame_{first + k:05d}.png')
            if n >= 20 and (k + 1) % max(1, n // 10) == 0:
                say(f'{k + 1}/{n} frames')
    finally:
        if writer is not None:
            writer.close()
        renderer.close()
    if bad_states:
        say(f'warning: {bad_states} robot state(s) could not be decoded; their frames repeat the previous one')
    wall = time.monotonic() - started
    written = [str(p) for p in (args.output, args.frames) if p]
    print(f'{PROG}: wrote {n} frames ({duration:.2f} s at {args.fps:g} fps, {args.width} x {args.height}) '
          f'to {" and ".join(written)} in {wall:.1f} s')
    return 0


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
    try:
        return render(args)
    except KeyboardInterrupt:
        say('interrupted')
        return 130


if __name__ == '__main__':
    sys.exit(main())
