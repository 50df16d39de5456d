"""scripts/whole_body_mpc.py: the whole-body MPC's plans keep the torque limit and the contact
cone from any measured state, its closed loop recovers a push it does not know on the MuJoCo
robot, bad options are refused."""
from __future__ import annotations

import json
import subprocess
import sys
import numpy as np
import pytest

from asim_experiments.harness import ROOT
from asim_experiments.recovery_bound import AnchorModel, Push
from asim_experiments.whole_body_mpc import MpcSettings, WholeBodyMPC, planned_forces, run_trial
from asim_experiments.witness import finishing_controller
from asim_interface import cwc
from asim_interface.robot_models import template_and_contact
from asim_ros.config import yaml_parameters
from asim_sim.balance import RecoveryCriteria
from asim_sim.simulation import BalancerSim, SimConfig

SIM_CONFIG = SimConfig.from_parameters(yaml_parameters('sim'))
SCRIPT = ROOT / 'scripts' / 'whole_body_mpc.py'
TRUNK = ('link3', (0.0, 0.0, 1.0))
# Short plans keep the tests quick; the measured settings are MpcSettings' defaults.
QUICK = MpcSettings(horizon=0.4, dt=0.02, replan_period=0.02, handover=0.5)
QUICK_KNOTS = int(round(QUICK.horizon / QUICK.dt))


@pytest.fixture(scope='module')
def contact():
    return template_and_contact(SIM_CONFIG.friction)[1]


@pytest.fixture(scope='module')
def mpc(contact):
    sim = BalancerSim(SIM_CONFIG)
    anchor = AnchorModel(Push(*TRUNK, 0.0, 0.1), contact)
    return WholeBodyMPC(anchor, contact, torque_limit=SIM_CONFIG.torque_limit,
                        min_com_height=0.75 * sim.nominal_com_z, settings=QUICK)


def test_settings_out_of_order_are_refused():
    with pytest.raises(ValueError, match='replan_period'):
        MpcSettings(horizon=0.1, replan_period=0.2)
    with pytest.raises(ValueError, match='max_iter'):
        MpcSettings(max_iter=0)
    with pytest.raises(ValueError, match='friction_scale'):
        MpcSettings(friction_scale=1.5)


def com_x(anchor, plan, k) -> float:
    return float(np.array(anchor.inverse_dynamics(plan.q[:, k], plan.v[:, k], np.zeros(4), 0.0)[2]).ravel()[0])


def test_at_rest_the_plan_stays_near_rest(mpc, contact):
    mpc.reset()
    q = np.array(SIM_CONFIG.initial_posture)
    converged, plan = mpc.solve(q, np.zeros(4), 0.0)
    assert converged
    assert plan.q.shape == (4, QUICK_KNOTS + 1)
    # The least torque holds the CoM over the sole centre; the arms may drift slowly towards a
    # posture that needs less torque (the posture is not priced).
    assert np.abs(plan.v).max() < 0.2
    assert all(abs(com_x(mpc.anchor, plan, k) - contact.sole_centre) < 1e-3 for k in range(QUICK_KNOTS + 1))
    assert np.all(np.abs(plan.tau) <= SIM_CONFIG.torque_limit + 1e-6)


def test_from_a_pushed_state_the_plan_keeps_the_limits_and_the_cone(mpc, contact):
    mpc.reset()
    q = np.array(SIM_CONFIG.initial_posture)
    v = np.array([0.0, 1.5, -1.0, 0.5])          # what a forward trunk push leaves
    converged, plan = mpc.solve(q, v, 0.0)
    assert converged
    assert plan.q[:, 0] == pytest.approx(q) and plan.v[:, 0] == pytest.approx(v)
    assert np.all(np.abs(plan.tau) <= SIM_CONFIG.torque_limit + 1e-6)
    a_w, b_w = cwc.wrench_rows(mpc.cone(contact))
    for k in range(plan.tau.shape[1]):
        tau, wrench, _ = (np.array(x).ravel()
                          for x in mpc.anchor.inverse_dynamics(plan.q[:, k], plan.v[:, k], plan.a[:, k], 0.0))
        assert tau == pytest.approx(plan.tau[:, k], abs=1e-6)
        assert np.all(a_w @ wrench <= b_w + 1e-5), (k, wrench)
    # Braking: the CoM moves forwards more slowly at the horizon than at the start.
    dt = QUICK.dt
    start = (com_x(mpc.anchor, plan, 1) - com_x(mpc.anchor, plan, 0)) / dt
    end = (com_x(mpc.anchor, plan, QUICK_KNOTS) - com_x(mpc.anchor, plan, QUICK_KNOTS - 1)) / dt
    assert start > 0.5 and end < 0.7 * start


def test_an_unknown_push_is_recovered_on_the_robot(mpc, contact):
    sim = BalancerSim(SIM_CONFIG)
    push = Push(*TRUNK, 20.0, 0.1)                # 2 N*s, well inside what both controllers recover
    result = run_trial(mpc, push, sim, RecoveryCriteria(max_foot_tilt_deg=0.5), 100.0, 20.0,
                       contact.sole_centre, finishing_controller('standard', sim))
    assert result.recovered, result.why
    assert result.max_tilt_deg < 0.5
    assert result.solves == int(round(QUICK.handover / QUICK.replan_period))


def test_a_known_push_enters_the_plans_from_its_delay(mpc, contact):
    sim = BalancerSim(SIM_CONFIG)
    knowing = WholeBodyMPC(mpc.anchor, contact, torque_limit=SIM_CONFIG.torque_limit,
                           min_com_height=0.75 * sim.nominal_com_z, settings=QUICK, push_delay=0.02)
    push = Push(*TRUNK, 20.0, 0.1)
    q, rest = np.array(SIM_CONFIG.initial_posture), np.zeros(4)
    mpc.reset()
    _, blind = mpc.solve(q, rest, 0.0)
    knowing.reset(push)
    converged, before = knowing.solve(q, rest, 0.0)      # not known yet: the blind plan
    assert converged and before.tau == pytest.approx(blind.tau, abs=1e-4)
    knowing.reset(push)
    converged, plan = knowing.solve(q, rest, 0.02)        # known: 20 N on the 4 knots before its end
    assert converged
    assert np.abs(plan.tau[:, 0] - blind.tau[:, 0]).max() > 1.0
    a_w, b_w = cwc.wrench_rows(knowing.cone(contact))
    for k in range(6):
        force = 20.0 if 0.02 + k * QUICK.dt < 0.1 else 0.0
        tau, wrench, _ = (np.array(x).ravel()
                          for x in mpc.anchor.inverse_dynamics(plan.q[:, k], plan.v[:, k], plan.a[:, k], force))
        assert tau == pytest.approx(plan.tau[:, k], abs=1e-6)
        assert np.all(a_w @ wrench <= b_w + 1e-5), (k, wrench)


def test_a_push_observer_sees_the_force_late_and_does_not_foresee_its_end():
    push = Push(*TRUNK, 20.0, 0.1)
    # The witnesses' knowledge: the force on the knots before the push's end.
    assert planned_forces(push, 0.04, 5, 0.02, 0.02) == [20.0, 20.0, 20.0, 0.0, 0.0]
    # The observer's: the force held 0.03 s ahead (the knots at 0 and 0.02 s), whatever the end.
    assert planned_forces(push, 0.04, 5, 0.02, 0.02, hold=0.03) == [20.0, 20.0, 0.0, 0.0, 0.0]
    assert planned_forces(push, 0.1, 5, 0.02, 0.02, hold=0.03) == [20.0, 20.0, 0.0, 0.0, 0.0]
    # It sees the end `delay` late, and nothing before `delay` or without a push.
    assert planned_forces(push, 0.12, 5, 0.02, 0.02, hold=0.03) == [0.0] * 5
    assert planned_forces(push, 0.01, 5, 0.02, 0.02, hold=0.03) == [0.0] * 5
    assert planned_forces(None, 0.05, 5, 0.02, 0.02) == [0.0] * 5


def test_a_hold_without_a_delay_is_refused(mpc, contact):
    with pytest.raises(ValueError, match='push_hold'):
        WholeBodyMPC(mpc.anchor, contact, torque_limit=SIM_CONFIG.torque_limit, min_com_height=0.5,
                     settings=QUICK, push_hold=0.02)


@pytest.mark.parametrize('option', [['--impulses', '-1'], ['--impulses', 'inf'], ['--dt', '0'],
                                    ['--replan-period', '0.001'], ['--horizon', '0.01'], ['--handover', '9'],
                                    ['--known-push-after', '0.5'], ['--push-hold', '0.02'],
                                    ['--known-push-after', '0.02', '--push-hold', '0'],
                                    ['--body', 'link3']])
def test_bad_options_are_refused(tmp_path, option):
    run = subprocess.run([sys.executable, str(SCRIPT), *option, '--out', str(tmp_path / 'out')],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stdout + run.stderr
    assert option[-2] in run.stderr.splitlines()[-1]     # the error line names the bad option
    assert not (tmp_path / 'out').exists()


def test_an_unknown_body_is_refused_by_the_script(tmp_path):
    run = subprocess.run([sys.executable, str(SCRIPT), '--body', 'tail', '--point', '0', '0', '0',
                          '--out', str(tmp_path / 'out')], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "unknown body 'tail'" in run.stderr, run.stdout + run.stderr
    assert not (tmp_path / 'out').exists()


def test_one_case_writes_its_table_and_json(tmp_path):
    out = tmp_path / 'out'
    run = subprocess.run([sys.executable, str(SCRIPT), '--body', 'link3', '--point', '0', '0', '1.0',
                          '--directions', '+x', '--impulses', '1.5', '--horizon', '0.4', '--handover', '0.3',
                          '--max-tilt', '0.5', '--out', str(out)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    result = json.loads((out / 'whole_body_mpc.json').read_text())
    (case,) = result['cases']
    assert case['max_recovered_impulse'] == 1.5
    assert case['trials'][0]['recovered'] and case['trials'][0]['solves'] == 15
    assert result['settings']['horizon'] == 0.4 and result['max_foot_tilt_deg'] == 0.5
    assert (out / 'whole_body_mpc.md').read_text().startswith('| body |')
