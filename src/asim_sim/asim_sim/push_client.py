"""Command-line client of /asim/push (and /asim/reset): what `ros2 service call` would do, except
that before it pushes or resets it makes sure that the sim's answers reach it (`answers_reach_us`),
and that a reset whose answer is lost anyway is looked for on /asim/robot_state."""
from __future__ import annotations

import argparse
import sys

import rclpy
from asim_msgs.msg import RobotState
from asim_msgs.srv import Push
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from asim_ros.services import PROBE_WAIT_S, answer, answers_reach_us, spin_until
from asim_ros.topics import PUSH_SERVICE, RESET_SERVICE, ROBOT_STATE

# s a reset whose answer was lost is looked for on /asim/robot_state (it takes effect on the
# next replanning instant, 10 ms of simulation time after the request)
RESET_SEEN_WAIT_S = 2.0


def parse(argv=None):
    p = argparse.ArgumentParser(
        prog='push.sh', description='Push a body of the running asim robot through /asim/push.',
        epilog='Example: scripts/push.sh --body link3 --fx 40 --pz 1.0 --duration 0.1')
    p.add_argument('--body', default='link3', help='body to push (foot, link1 ... link5; default link3)')
    for axis in 'xyz':
        p.add_argument(f'--f{axis}', type=float, default=0.0, help=f'force {axis} in N, world frame')
    for axis in 'xyz':
        p.add_argument(f'--p{axis}', type=float, default=0.0, help=f'point {axis} in m, body frame')
    p.add_argument('--duration', type=float, default=0.1, help='s (default 0.1)')
    p.add_argument('--at', type=float, default=0.0, metavar='T',
                   help='start at T s of simulation time (default 0: with the next step)')
    p.add_argument('--reset', action='store_true', help='call /asim/reset instead of pushing')
    p.add_argument('--timeout', type=float, default=10.0,
                   help='s to wait for the service, and then for its answer (default 10)')
    return p.parse_args(argv)


def spinner(node):
    return lambda seconds: rclpy.spin_once(node, timeout_sec=seconds)


def push(node, request, timeout) -> int:
    client = node.create_client(Push, PUSH_SERVICE)
    if not client.wait_for_service(timeout_sec=timeout):
        print(f'no answer from /asim/push within {timeout} s: is the graph running?')
        return 2
    if not answers_reach_us(client, timeout, spinner(node)):
        print(f'/asim/push is there, but none of its answers reached this client within {timeout} s: '
              f'nothing was pushed')
        return 2
    response = answer(client, request, timeout, spinner(node))
    if response is None:
        print(f'no answer from /asim/push within {timeout} s of the request: the push may have been '
              f'applied (see /asim/push_event)')
        return 2
    print(('accepted: ' if response.accepted else 'rejected: ') + response.message)
    return 0 if response.accepted else 1


class EpisodeWatch:
    """The episode of the newest /asim/robot_state: how a client sees a reset take effect."""

    def __init__(self, node):
        self.episode = None
        node.create_subscription(RobotState, ROBOT_STATE, self._take,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))

    def _take(self, state):
        self.episode = state.episode


def reset(node, timeout) -> int:
    # Probed from a client created after it (asim_ros.services): /asim/reset takes no argument
    # that could make a harmless probe of its own.
    client = node.create_client(Trigger, RESET_SERVICE)
    probe_client = node.create_client(Push, PUSH_SERVICE)
    watch = EpisodeWatch(node)
    if not client.wait_for_service(timeout_sec=timeout):
        print(f'no answer from /asim/reset within {timeout} s: is the graph running?')
        return 2
    if not (probe_client.wait_for_service(timeout_sec=timeout)
            and answers_reach_us(probe_client, timeout, spinner(node))):
        print(f'/asim/reset is there, but none of the sim\'s answers reached this client within {timeout} s: '
              f'nothing was reset')
        return 2
    spin_once = spinner(node)
    spin_until(lambda: watch.episode is not None, PROBE_WAIT_S, spin_once)
    before = watch.episode
    response = answer(client, Trigger.Request(), timeout, spin_once)
    if response is not None:
        print(('reset: ' if response.success else 'reset failed: ') + response.message)
        return 0 if response.success else 1
    # A second request would reset once more if the first one took effect: look for it instead.
    if before is not None and spin_until(lambda: watch.episode != before, RESET_SEEN_WAIT_S, spin_once):
        print(f'reset: its answer was lost, but /asim/robot_state shows the new episode {watch.episode}')
        return 0
    print(f'no answer from /asim/reset within {timeout} s of the request: the reset may have been applied '
          f'(see the episode on /asim/robot_state)')
    return 2


def main(argv=None) -> int:
    args = parse(argv)
    rclpy.init()
    node = None
    try:
        node = rclpy.create_node('asim_push_client')
        if args.reset:
            return reset(node, args.timeout)
        request = Push.Request()
        request.body = args.body
        request.force.x, request.force.y, request.force.z = args.fx, args.fy, args.fz
        request.point.x, request.point.y, request.point.z = args.px, args.py, args.pz
        request.duration = args.duration
        request.start_time = args.at
        return push(node, request, args.timeout)
    except KeyboardInterrupt:
        # rclpy has shut its context down on the signal already (hence try_shutdown below).
        print('push.sh: interrupted (a request it had sent may still take effect)', file=sys.stderr)
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
