"""Plans as the following nodes keep them: validation and which plan a state uses."""
import math

import pytest
from asim_msgs.msg import LipTrajectory

from asim_interface.plan import Plan, PlanBook, plan_ready_for
from asim_ros.messages import MalformedMessage, stamp_from_ns


def plan_message(stamp_ns: int, x0: float = 0.0, n: int = 3) -> LipTrajectory:
    msg = LipTrajectory()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.replan_period = 0.01
    msg.t = [0.04 * i for i in range(n + 1)]
    msg.lip_x = [x0] * (n + 1)
    msg.lip_l_x = [0.0] * (n + 1)
    msg.u_lip = [x0] * n
    return msg


def test_a_state_uses_the_newest_plan_made_at_or_before_it():
    book = PlanBook()
    for k in range(4):
        assert book.add(Plan(plan_message(k * 10_000_000, x0=0.01 * k))) == ''
    assert book.for_state(25_000_000).stamp_ns == 20_000_000
    assert book.for_state(30_000_000).stamp_ns == 30_000_000
    assert book.add(Plan(plan_message(5_000_000))) == 'plan older than the current one'


def test_lockstep_waits_for_the_plan_of_the_period():
    plan = Plan(plan_message(10_000_000))
    assert plan_ready_for(plan, 15_000_000, 'lockstep', waiting_since=math.inf, wait=1.0)
    assert not plan_ready_for(plan, 20_000_000, 'lockstep', waiting_since=math.inf, wait=1.0)
    assert plan_ready_for(plan, 20_000_000, 'realtime', waiting_since=math.inf, wait=1.0)
    assert not plan_ready_for(None, 0, 'realtime', waiting_since=0.0, wait=1.0)


def test_lockstep_stops_waiting_once_the_plans_stopped_coming():
    plan = Plan(plan_message(10_000_000))
    plan.received -= 2.0          # the newest plan came 2 s of wall time ago: the MPC is gone
    assert plan_ready_for(plan, 20_000_000, 'lockstep', waiting_since=math.inf, wait=1.0)


@pytest.mark.parametrize('change', ['nan', 'length', 'times'])
def test_malformed_plans_are_refused(change):
    msg = plan_message(0)
    if change == 'nan':
        msg.lip_x = [math.nan] * len(msg.lip_x)
    elif change == 'length':
        msg.u_lip = [0.0]
    else:
        msg.t = [0.0, 0.0, 0.0, 0.0]
    with pytest.raises(MalformedMessage):
        Plan(msg)
