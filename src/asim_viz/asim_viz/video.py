"""Video of a recorded run: the states chosen for the frames, plans and pushes read from the
bag (asim_bag.series), each frame rendered offscreen (asim_viz.render) and written with PyAV.
scripts/render.py is the command line and describes what is drawn."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from asim_bag import bag, series
from asim_ros import topics
from asim_ros.config import yaml_parameters
from asim_ros.messages import MalformedMessage, peek_stamp_ns
from asim_viz import markers as mk
from asim_viz import render as rd
from asim_viz.render import FramePicker

PROG = 'render.py'
T_ROBOT_STATE, T_PLAN, T_PUSH = topics.ROBOT_STATE, topics.LIP_TRAJECTORY, topics.PUSH_EVENT
EXIT_NOT_A_BAG = 2
EXIT_NO_GL = 3


def say(text: str) -> None:
    print(f'{PROG}: {text}', file=sys.stderr, flush=True)


class BagRun:
    """What the pictures need from a bag: the states chosen for the frames, plans, pushes."""

    def __init__(self, path: Path, fps: float):
        self.picker = FramePicker(fps)
        self.plans, self.pushes = [], []
        self.skipped = {}

        def kept(topic, view, into):
            def handle(msg):
                try:
                    into.append(view(msg))
                except (ValueError, MalformedMessage) as exc:
                    key = f'{topic}: {exc}'
                    self.skipped[key] = self.skipped.get(key, 0) + 1
            return handle

        def state(raw):
            try:
                self.picker.offer(peek_stamp_ns(raw), raw)
            except (ValueError, MalformedMessage) as exc:
                key = f'{T_ROBOT_STATE}: {exc}'
                self.skipped[key] = self.skipped.get(key, 0) + 1

        # The states stay recorded bytes: only those shown in a frame are decoded.
        report = series.read(path, {T_ROBOT_STATE: state,
                                    T_PLAN: kept(T_PLAN, mk.PlanView.from_msg, self.plans),
                                    T_PUSH: kept(T_PUSH, mk.PushView.from_msg, self.pushes)},
                             raw=(T_ROBOT_STATE,))
        for topic, n in report.undecodable.items():
            self.skipped[f'{topic}: not decodable with the installed type'] = n
        self.plans.sort(key=lambda p: p.stamp_ns)
        self.truncated, self.problem = report.truncated, report.problem
        self.framework = report.framework
        if not self.framework and self.plans:
            self.framework = self.plans[-1].framework
        self.frames = self.picker.finish()


def render(args) -> int:
    """The video and/or frames of scripts/render.py's `args`; the exit status."""
    try:
        backend = rd.choose_gl_backend()
    except rd.GLUnavailable as exc:
        say(f'error: {exc}')
        return EXIT_NO_GL

    from asim_msgs.msg import RobotState
    from rclpy.serialization import deserialize_message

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
    style = mk.MarkerStyle.from_parameters(yaml_parameters('markers'))
    renderer = rd.SceneRenderer(args.width, args.height, style=style)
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
