"""Command-line client of /asim/push (and /asim/reset): what `ros2 service call` would do."""
from __future__ import annotations

import argparse
import sys

import rclpy
from asim_msgs.srv import Push
from std_srvs.srv import Trigger
from asim_ros.topics import PUSH_SERVICE, RESET_SERVICE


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
    p.add_argument('--timeout', type=float, default=10.0, help='s to wait for the service (default 10)')
    return p.parse_args(argv)


def call(node, srv_type, name, request, timeout):
    client = node.create_client(srv_type, name)
    if not client.wait_for_service(timeout_sec=timeout):
        return None
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    return future.result() if future.done() else None


def main(argv=None) -> int:
    args = parse(argv)
    rclpy.init()
    node = rclpy.create_node('asim_push_client')
    try:
        if args.reset:
            response = call(node, Trigger, RESET_SERVICE, Trigger.Request(), args.timeout)
            if response is None:
                print(f'no answer from /asim/reset within {args.timeout} s: is the graph running?')
                return 2
            print(('reset: ' if response.success else 'reset failed: ') + response.message)
            return 0 if response.success else 1
        request = Push.Request()
        request.body = args.body
        request.force.x, request.force.y, request.force.z = args.fx, args.fy, args.fz
        request.point.x, request.point.y, request.point.z = args.px, args.py, args.pz
        request.duration = args.duration
        request.start_time = args.at
        response = call(node, Push, PUSH_SERVICE, request, args.timeout)
        if response is None:
            print(f'no answer from /asim/push within {args.timeout} s: is the graph running?')
            return 2
        print(('accepted: ' if response.accepted else 'rejected: ') + response.message)
        return 0 if response.accepted else 1
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == '__main__':
    sys.exit(main())
