"""take_waiting: a control step takes the plans waiting in its reader itself, on real rclpy
nodes and real DDS (two participants of one process), without the executor spinning."""
from __future__ import annotations

import os
import time

import pytest
import rclpy
from asim_msgs.msg import LipTrajectory

from asim_ros.messages import PLAN_PUBLISH_QOS, plan_qos, take_waiting


@pytest.fixture
def contexts():
    domain = 150 + (os.getpid() + 7) % 50
    made = []
    for _ in range(2):
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain)
        made.append(context)
    yield made
    for context in made:
        context.try_shutdown()


def plan(stamp_ms: int) -> LipTrajectory:
    msg = LipTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ms * 1_000_000, 1_000_000_000)
    return msg


def stamps(msgs) -> list[int]:
    return [m.header.stamp.sec * 1000 + m.header.stamp.nanosec // 1_000_000 for m in msgs]


def taken_after_publishing(contexts, mode: str, count: int) -> list[int]:
    mpc = rclpy.create_node('mpc_probe', context=contexts[0])
    interface = rclpy.create_node('interface_probe', context=contexts[1])
    sub = interface.create_subscription(LipTrajectory, '/take_waiting_test', lambda m: None, plan_qos(mode))
    pub = mpc.create_publisher(LipTrajectory, '/take_waiting_test', PLAN_PUBLISH_QOS)
    deadline = time.monotonic() + 20
    # Both ends matched: a best-effort reader drops what comes before it knows the writer.
    while (pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert pub.get_subscription_count() == 1 and sub.get_publisher_count() == 1, 'not discovered'
    for i in range(1, count + 1):
        pub.publish(plan(10 * i))
    # Wait until the last plan is in the reader; nothing spins either node.
    taken, deadline = [], time.monotonic() + 20
    while (not taken or stamps(taken)[-1] != 10 * count) and time.monotonic() < deadline:
        taken += take_waiting(sub, LipTrajectory)
        time.sleep(0.005)
    assert take_waiting(sub, LipTrajectory) == []        # taken once only
    return stamps(taken)


def test_lockstep_takes_every_waiting_plan_oldest_first(contexts):
    assert taken_after_publishing(contexts, 'lockstep', 5) == [10, 20, 30, 40, 50]


def test_realtime_keeps_only_the_newest_plan(contexts):
    got = taken_after_publishing(contexts, 'realtime', 5)
    assert got[-1] == 50 and got == sorted(got)
