"""Both frameworks in the same harness (lockstep, through scripts/run.sh): the standard LIP MPC +
QP tracker balances and both recover a small push with /asim/reset between trials; a push on the
top of the trunk between the two frameworks' measured limits is recovered by the proposed
framework only."""
from __future__ import annotations

import os

import pytest
from asim_msgs.msg import LipTrajectory, RobotState
from asim_msgs.srv import Push
from std_srvs.srv import Trigger

from asim_interface.robot_models import template_and_contact
from asim_ros.config import yaml_parameters
from asim_sim.balance import RecoveryCriteria
from asim_ros.messages import stamp_ns

PROBE = f'test_probe_{os.getpid()}'
# Seconds from the reset to the push, one per attempt: later ones leave a probe that lags behind a
# fast lockstep more time (each a whole number of replanning periods, so the push meets the
# same phase of the plan, with the robot at rest).
PUSH_DELAYS = (0.5, 1.5, 3.0)
TEMPLATE, CONTACT = template_and_contact(yaml_parameters('sim')['friction'])


def push_after_a_reset(graph_factory, framework: str, body: str, point_z: float, impulse_x: float):
    """A fresh lockstep graph of `framework`, reset once (as between the trials of a sweep), then
    pushed for 0.1 s at (0, 0, point_z) of `body` with `impulse_x` N*s, 0.5 s into the new
    episode (or later, see PUSH_DELAYS). Returns (recovered, why, the states from the push on, the plans)."""
    graph, probe = graph_factory('--framework', framework, '--mode', 'lockstep', '--no-record',
                                 '--wait-for', PROBE)
    # Deep enough for the whole run: a probe lagging behind a fast lockstep must lose neither the
    # push nor the plan that reset the template.
    plans = probe.record(LipTrajectory, '/asim/lip_trajectory', depth=3000)
    states = probe.record(RobotState, '/asim/robot_state', depth=30000)   # last: lockstep waits for it
    probe.spin_until(lambda: states and stamp_ns(states[-1]) > 0.5e9, 120, 'the graph to run')
    probe.spin_until(lambda: plans, 60, 'a template plan')
    assert plans[-1].framework == framework
    request = Push.Request()
    request.body, request.point.z, request.duration = body, point_z, 0.1
    request.force.x = impulse_x / request.duration
    for delay in PUSH_DELAYS:
        episode = states[-1].episode
        assert probe.call(Trigger, '/asim/reset', Trigger.Request()).success
        probe.spin_until(lambda: states[-1].episode > episode, 30, 'the reset')
        episode = states[-1].episode
        reset_at = stamp_ns(next(s for s in states if s.episode == episode))
        # Scheduled on sim time, so that the push meets the same state however fast the call is.
        request.start_time = reset_at / 1e9 + delay
        answer = probe.call(Push, '/asim/push', request)
        if answer.accepted:
            break
        # Lockstep can run ahead of this probe: a call served after the push instant is refused
        # with the reason, and the trial starts again from another reset, as the sweep's do.
        assert 'has passed' in answer.message, answer.message
    else:
        pytest.fail(f'push refused {len(PUSH_DELAYS)} times: {answer.message}')
    push_at = int(round(request.start_time * 1e9))
    criteria = RecoveryCriteria()
    end = push_at + int((0.1 + criteria.settle_time + 0.05) * 1e9)
    probe.spin_until(lambda: stamp_ns(states[-1]) > end or states[-1].fallen, 300, 'the push to settle')
    window = [s for s in states if stamp_ns(s) >= push_at and s.episode == episode]
    steps = [stamp_ns(s) for s in window]
    assert steps == list(range(push_at, push_at + len(steps) * 1_000_000, 1_000_000)), 'states missing after the push'
    recovered, why = criteria.assess_states(window, push_at / 1e9 + 0.1, CONTACT.sole_centre, TEMPLATE.mass)
    return recovered, why, window, plans


@pytest.mark.parametrize('framework', ['proposed', 'standard'])
def test_small_push_is_recovered_after_a_reset(graph_factory, framework):
    # 1 N*s, a fifth of the LIP's capture impulse
    recovered, why, window, plans = push_after_a_reset(graph_factory, framework, 'link3', 1.0, 1.0)
    assert recovered, why
    assert max(abs(s.l_x) for s in window) > 0.3   # the push did move the robot
    assert any(p.episode == window[0].episode and p.template_reset for p in plans)


@pytest.mark.parametrize('framework', ['proposed', 'standard'])
def test_push_between_the_limits_is_recovered_by_the_proposed_framework_only(graph_factory, framework):
    # The top of the trunk pushed backwards with 5.1 N*s: results/push_sweep.json has the
    # standard framework's limit at 4.75 (fell at 5.0) and the proposed one's at 5.75 (5.25
    # forwards); single-process loops over the same modules give 4.88 and 5.43.
    recovered, why, window, _ = push_after_a_reset(graph_factory, framework, 'link3', 1.0, -5.1)
    assert max(abs(s.l_x) for s in window) > 1.0
    if framework == 'proposed':
        assert recovered, why
    else:
        assert not recovered, 'the standard framework recovered a push above its measured limit'
