"""scripts/recovery_bound.py: the symbolic anchor agrees with pinocchio and the contact model, a
planned recovery keeps its constraints and recovers on the MuJoCo robot, bad options are refused."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest


from asim_experiments.recovery_bound import (COP_MARGIN, FRICTION_SCALE, AnchorModel, Push, RecoveryPlan,  # noqa: E402
                                             plan_recovery, planning_contact, replay, standing_torque)
from asim_interface import cwc  # noqa: E402
from asim_interface.robot_models import template_and_contact  # noqa: E402
from asim_description import robot  # noqa: E402
from asim_sim.balance import RecoveryCriteria  # noqa: E402
from asim_sim.simulation import BalancerSim, SimConfig  # noqa: E402
from asim_ros.config import yaml_parameters  # noqa: E402
from asim_experiments.harness import ROOT

# The sim node's settings from config/sim.yaml; a test changes what it is about.
SIM_CONFIG = SimConfig.from_parameters(yaml_parameters('sim'))

SCRIPT = ROOT / 'scripts' / 'recovery_bound.py'
TRUNK = ('link3', (0.0, 0.0, 1.0))


@pytest.fixture(scope='module')
def contact():
    return template_and_contact(SIM_CONFIG.friction)[1]


def test_symbolic_anchor_matches_pinocchio(contact):
    AnchorModel(Push(*TRUNK, 10.0, 0.1), contact).check(samples=10)


def test_ground_wrench_at_rest_carries_the_weight_and_the_push(contact):
    anchor = AnchorModel(Push(*TRUNK, 10.0, 0.1), contact)
    q = np.array(robot.NOMINAL_POSTURE)
    zero = np.zeros(4)
    _, still, com = (np.array(x).ravel() for x in anchor.inverse_dynamics(q, zero, zero, 0.0))
    assert still == pytest.approx(cwc.contact_wrench(com, (0.0, 0.0), 0.0, contact))
    assert still[1] == pytest.approx(contact.total_weight)
    # Held still against a 10 N push at the top of link3 (2.25 m): the ground supplies -10 N
    # and the moment of the push about O.
    _, pushed, _ = (np.array(x).ravel() for x in anchor.inverse_dynamics(q, zero, zero, 10.0))
    assert pushed[0] == pytest.approx(-10.0)
    assert pushed[1] == pytest.approx(still[1])
    assert pushed[2] - still[2] == pytest.approx(-10.0 * 2.25, rel=1e-6)


def test_an_unknown_body_is_refused(contact):
    with pytest.raises(ValueError, match='tail'):
        AnchorModel(Push('tail', (0.0, 0.0, 0.0), 1.0, 0.1), contact)


def test_the_mirror_image_of_a_pushed_motion_is_the_mirror_push_s(contact):
    # What --mirror relies on: a push on link5 at (x, y, z) and its image, on link4 at (-x, y, z)
    # with the force reversed, need mirrored torques and a mirrored ground wrench.
    arm5 = AnchorModel(Push('link5', (0.02, 0.0, 0.9), 0.0, 0.1), contact)
    arm4 = AnchorModel(Push('link4', (-0.02, 0.0, 0.9), 0.0, 0.1), contact)
    rng = np.random.default_rng(5)
    for _ in range(10):
        q, v, a = rng.uniform(-2.0, 2.0, (3, 4))
        force = rng.uniform(-30.0, 30.0)
        tau, wrench, com = (np.array(x).ravel() for x in arm5.inverse_dynamics(q, v, a, force))
        image = RecoveryPlan(0.01, q[:, None], v[:, None], a[:, None], tau[:, None]).mirrored()
        tau_i, wrench_i, com_i = (np.array(x).ravel() for x in
                                  arm4.inverse_dynamics(image.q[:, 0], image.v[:, 0], image.a[:, 0], -force))
        assert tau_i == pytest.approx(image.tau[:, 0], abs=1e-9)
        assert wrench_i == pytest.approx(wrench * [-1.0, 1.0, -1.0], abs=1e-9)
        assert com_i == pytest.approx(com * [-1.0, 1.0], abs=1e-12)


def test_reference_interpolates_and_holds_after_the_horizon():
    q = np.array([[0.0, 1.0, 2.0]])
    plan = RecoveryPlan(0.1, q, q * 10, np.ones((1, 2)), np.array([[3.0, 4.0]]))
    q_ref, v_ref, tau = plan.reference(0.15)
    assert q_ref == pytest.approx([1.5]) and v_ref == pytest.approx([15.0]) and tau == pytest.approx([4.0])
    q_ref, v_ref, tau = plan.reference(0.25)
    assert q_ref == pytest.approx([2.0]) and v_ref == pytest.approx([0.0]) and tau is None


def test_a_planned_recovery_keeps_its_constraints_and_recovers_on_the_robot(contact):
    config = SIM_CONFIG
    sim = BalancerSim(config)
    push = Push(*TRUNK, 20.0, 0.1)          # 2 N*s, well inside what both controllers recover
    anchor = AnchorModel(push, contact)
    plan = plan_recovery(anchor, push, contact, config.initial_posture, torque_limit=config.torque_limit,
                         min_com_height=0.75 * sim.nominal_com_z, rest_offset=0.05, dt=0.02, horizon=2.0,
                         reaction_delay=0.04, cop_margin=0.08, friction_scale=0.3)
    assert plan is not None
    # Not known for the first 40 ms: the standing torque, then the plan's own.
    standing = standing_torque(anchor, config.initial_posture)
    assert plan.tau[:, :2] == pytest.approx(np.tile(standing[:, None], (1, 2)), abs=1e-6)
    assert not plan.tau[:, 2] == pytest.approx(standing, abs=1e-3)
    assert plan.blind == pytest.approx(0.04)
    assert np.all(np.abs(plan.tau) <= config.torque_limit + 1e-6)
    assert plan.v[:, -1] == pytest.approx(np.zeros(4), abs=1e-6)
    # It keeps to the cone of the margins it was given (with the default ones its braking
    # would exceed this share of friction).
    a_w, b_w = cwc.wrench_rows(planning_contact(contact, 0.08, 0.3))
    for k in range(plan.tau.shape[1]):
        force = push.force_x if k < 5 else 0.0
        tau, wrench, _ = (np.array(x).ravel()
                          for x in anchor.inverse_dynamics(plan.q[:, k], plan.v[:, k], plan.a[:, k], force))
        assert tau == pytest.approx(plan.tau[:, k], abs=1e-6)
        assert np.all(a_w @ wrench <= b_w + 1e-5), (k, wrench)
    ok, why, tilt = replay(plan, push, sim, RecoveryCriteria(), 100.0, 20.0, anchor, contact.sole_centre)
    assert ok, why
    assert tilt < 0.5
    # A replay answers the same whatever the simulation did before it in the process.
    for _ in range(333):
        sim.step(standing)
    again = replay(plan, push, sim, RecoveryCriteria(), 100.0, 20.0, anchor, contact.sole_centre)
    assert again == (ok, why, tilt)


@pytest.mark.parametrize('option', [['--impulses', '-1'], ['--impulses', 'nan'], ['--dt', '0'],
                                    ['--horizon', '0.3'], ['--reaction-delay', '0.2'], ['--body', 'link3'],
                                    ['--cop-margin', '0.2'], ['--friction-scale', '0']])
def test_bad_options_are_refused(tmp_path, option):
    run = subprocess.run([sys.executable, str(SCRIPT), *option, '--out', str(tmp_path / 'out')],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stdout + run.stderr
    assert option[0] in run.stderr
    assert not (tmp_path / 'out').exists()


def test_one_case_writes_its_table_and_json(tmp_path):
    out = tmp_path / 'out'
    run = subprocess.run([sys.executable, str(SCRIPT), '--body', 'link3', '--point', '0', '0', '1.0',
                          '--directions', '+x', '--impulses', '1.5', '--dt', '0.02', '--horizon', '2',
                          '--out', str(out)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    result = json.loads((out / 'recovery_bound.json').read_text())
    (case,) = result['cases']
    assert case['max_witnessed_impulse'] == 1.5
    assert case['trials'][0]['planned'] and case['trials'][0]['recovered']
    # The script's defaults are the module's margins.
    assert (result['cop_margin'], result['friction_scale']) == (COP_MARGIN, FRICTION_SCALE)
    assert (out / 'recovery_bound.md').read_text().startswith('| body |')


def test_a_mirrored_search_replays_the_image_of_the_opposite_push_plan(tmp_path):
    out = tmp_path / 'out'
    run = subprocess.run([sys.executable, str(SCRIPT), '--body', 'link4', '--point', '0', '0', '1.05',
                          '--directions', '+x', '--impulses', '1.0', '--dt', '0.02', '--horizon', '2',
                          '--mirror', '--out', str(out)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    result = json.loads((out / 'recovery_bound.json').read_text())
    assert result['mirror'] is True
    (case,) = result['cases']
    # The plan of a -x push on the other arm (link5), mirrored, recovers the +x push on link4.
    assert case['body'] == 'link4' and case['max_witnessed_impulse'] == 1.0
    assert 'mirror image' in (out / 'recovery_bound.md').read_text()


def test_an_unknown_body_is_refused_by_the_script(tmp_path):
    run = subprocess.run([sys.executable, str(SCRIPT), '--body', 'tail', '--point', '0', '0', '0',
                          '--out', str(tmp_path / 'out')], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "unknown body 'tail'" in run.stderr, run.stdout + run.stderr
    assert not (tmp_path / 'out').exists()
