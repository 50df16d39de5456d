"""Both frameworks in the same harness (lockstep, through scripts/run.sh): the standard LIP MPC +
QP tracker balances and both recover a small push with /asim/reset between trials; a push on the
top of the trunk between the two frameworks' measured limits is recovered by the proposed
framework only."""
from __future__ import annotations

import pytest
from asim_msgs.msg import LipTrajectory

from asim_experiments.push_sweep import Trials
from asim_interface.robot_models import template_and_contact
from asim_ros.config import yaml_parameters
from asim_ros.topics import LIP_TRAJECTORY
from asim_sim.balance import RecoveryCriteria

TEMPLATE, _ = template_and_contact(yaml_parameters('sim')['friction'])


def push_after_a_reset(tmp_path, framework: str, body: str, point_z: float, impulse_x: float):
    """One trial of the push sweep (asim_experiments.push_sweep.Trials) on a fresh lockstep graph
    of `framework`: reset, then pushed for 0.1 s at (0, 0, point_z) of `body` with `impulse_x`
    N*s, PUSH_DELAY s into the new episode. Returns (recovered, why, what the trial saw, the
    plans of the run, the trial's episode)."""
    trials = Trials(framework, tmp_path, RecoveryCriteria(), [])
    try:
        plans = trials.probe.record(LipTrajectory, LIP_TRAJECTORY, depth=3000)
        trials.spin(lambda: plans, 60, 'a template plan')
        assert plans[-1].framework == framework
        case = dict(body=body, point=[0.0, 0.0, point_z], direction='+x' if impulse_x > 0 else '-x', duration=0.1)
        seen = trials.observe(case, abs(impulse_x))
        recovered, why = seen.assess(trials.criteria)
        return recovered, why, seen.samples, plans, trials.states[-1].episode
    finally:
        trials.close()


def peak_momentum(samples) -> float:
    return max(abs(v) for v in samples.com_speed) * TEMPLATE.mass


@pytest.mark.parametrize('framework', ['proposed', 'standard'])
def test_small_push_is_recovered_after_a_reset(tmp_path, framework):
    # 1 N*s, a fifth of the LIP's capture impulse
    recovered, why, samples, plans, episode = push_after_a_reset(tmp_path, framework, 'link3', 1.0, 1.0)
    assert recovered, why
    assert peak_momentum(samples) > 0.3   # the push did move the robot
    assert any(p.episode == episode and p.template_reset for p in plans)


@pytest.mark.parametrize('framework', ['proposed', 'standard'])
def test_push_between_the_limits_is_recovered_by_the_proposed_framework_only(tmp_path, framework):
    # The top of the trunk pushed backwards with 5.1 N*s: results/push_sweep.json has the
    # standard framework's limit at 4.75 (fell at 5.0) and the proposed one's at 5.75 (5.25
    # forwards); single-process loops over the same modules give 4.88 and 5.43.
    recovered, why, samples, _, _ = push_after_a_reset(tmp_path, framework, 'link3', 1.0, -5.1)
    assert peak_momentum(samples) > 1.0
    if framework == 'proposed':
        assert recovered, why
    else:
        assert not recovered, 'the standard framework recovered a push above its measured limit'
