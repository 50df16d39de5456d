"""The ROS-free simulation core: pushes, torque clamping, ground truth and fall detection."""
import math

from dataclasses import replace

import numpy as np
import pytest

from asim_description import robot
from asim_sim.balance import RecoveryCriteria, RecoverySamples
from asim_sim.simulation import BalancerSim, SimConfig
from asim_ros.config import yaml_parameters

# The sim node's settings from config/sim.yaml; a test changes what it is about.
SIM_CONFIG = SimConfig.from_parameters(yaml_parameters('sim'))


@pytest.fixture
def sim():
    return BalancerSim(replace(SIM_CONFIG, friction=1.0))


def test_initial_state_rests_on_a_loaded_sole(sim):
    gt = sim.ground_truth()
    assert gt.in_contact and not gt.fallen
    assert np.allclose(sim.joint_positions(), robot.NOMINAL_POSTURE)
    assert abs(gt.foot[2]) < 1e-6
    assert gt.contact_force[1] > 0.5 * sim.total_mass * robot.GRAVITY


def test_torque_is_clamped_to_the_limit(sim):
    sim.step(np.array([1e3, -1e3, 10.0, 0.0]))
    assert np.allclose(sim.applied_torque, [50.0, -50.0, 10.0, 0.0])


@pytest.mark.parametrize('body, force, point, duration, reason', [
    ('link9', [1, 0, 0], [0, 0, 0], 0.1, 'unknown body'),
    ('link3', [math.nan, 0, 0], [0, 0, 0], 0.1, 'finite'),
    ('link3', [1, 0, 0], [0, math.inf, 0], 0.1, 'finite'),
    ('link3', [1, 0, 0], [0, 0, 0], 0.0, '> 0'),
    ('link3', [1, 0, 0], [0, 0, 0], 10.0, 'exceeds'),
    ('link3', [1e4, 0, 0], [0, 0, 0], 0.1, 'exceeds'),
    ('link3', [1, 1, 0], [0, 0, 0], 0.1, 'planar'),
])
def test_invalid_pushes_are_refused_with_a_reason(sim, body, force, point, duration, reason):
    assert reason in sim.validate_push(body, force, point, duration)
    with pytest.raises(ValueError):
        sim.start_push(body, force, point, duration)
    assert sim.push is None


def test_push_lasts_its_duration_and_moves_the_robot(sim):
    push = sim.start_push('link3', [20.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.05)
    assert push.steps == 50
    active = 0
    while sim.push is not None:
        active += sim.push_active
        sim.step(np.zeros(4))
    assert active == 50
    assert sim.ground_truth().l_total[0] > 0.2   # part of the 1 N*s impulse remains as momentum


def test_contact_wrench_of_a_robot_held_still_carries_its_weight_under_its_com(sim):
    # Posture held by a stiff PD until the robot is still: the sole then carries the whole
    # weight, without friction, with its centre of pressure under the whole robot's CoM.
    posture = np.asarray(robot.NOMINAL_POSTURE)
    for _ in range(1500):
        sim.step(400.0 * (posture - sim.joint_positions()) - 40.0 * sim.joint_velocities())
    gt = sim.ground_truth()
    weight = sim.total_mass * robot.GRAVITY
    assert gt.in_contact and not gt.fallen
    assert gt.contact_force[1] == pytest.approx(weight, rel=1e-3)
    assert abs(gt.contact_force[0]) < 1e-3 * weight
    assert gt.cop_x == pytest.approx(gt.com_total[0], abs=1e-4)
    assert gt.cop_x == pytest.approx(gt.foot[0] - gt.contact_moment / gt.contact_force[1])
    assert 0.0 < gt.cop_margin <= sim.sole.x_toe - sim.sole.x_heel


def test_a_body_other_than_the_sole_on_the_ground_is_a_fall():
    # With the tilt and height rules out of the way, an uncontrolled robot falls until a link
    # touches the ground, which the sim names.
    sim = BalancerSim(replace(SIM_CONFIG, thresholds=replace(SIM_CONFIG.thresholds,
                                                             max_foot_tilt=1.55,
                                                             min_com_height_ratio=1e-3)))
    sim.start_push('link3', [100.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.1)
    for _ in range(5000):
        sim.step(np.zeros(4))
        if sim.fallen:
            break
    assert sim.fallen_reason.endswith('touched the ground')
    assert sim.fallen_reason.split()[0] in robot.BODIES


def test_fall_thresholds():
    th = SIM_CONFIG.thresholds
    assert th.fall_reason(0.0, 1.9, 1.9, None) == ''
    assert 'tilted' in th.fall_reason(math.radians(6), 1.9, 1.9, None)
    assert 'touched' in th.fall_reason(0.0, 1.9, 1.9, 'link4')
    assert 'dropped' in th.fall_reason(0.0, 1.0, 1.9, None)
    with pytest.raises(ValueError):
        replace(th, max_foot_tilt=-1.0)


def test_recovery_criteria_with_and_without_a_flat_sole():
    t = np.arange(0.0, 5.0, 0.01)
    com_x, speed, fallen = np.zeros_like(t), np.zeros_like(t), np.zeros(t.size, bool)
    rocked = np.where((t > 0.5) & (t < 1.5), np.radians(2.0), 0.0)    # 2 deg on the toe, then flat
    assert RecoveryCriteria().assess(t, com_x, speed, fallen, 0.6)[0]
    assert RecoveryCriteria().assess(t, com_x, speed, fallen, 0.6, foot_tilt=rocked)[0]
    flat = RecoveryCriteria(max_foot_tilt_deg=0.5)
    ok, why = flat.assess(t, com_x, speed, fallen, 0.6, foot_tilt=rocked)
    assert not ok and 'sole tilted 2.00 deg' in why
    assert flat.assess(t, com_x, speed, fallen, 0.6, foot_tilt=rocked * 0.2)[0]
    with pytest.raises(ValueError, match='foot tilt'):
        flat.assess(t, com_x, speed, fallen, 0.6)
    ok, why = RecoveryCriteria().assess(t, com_x + 0.2, speed, fallen, 0.6)
    assert not ok and 'not back at rest' in why


def test_recovery_criteria_read_the_simulators_ground_truth():
    sim = BalancerSim(SIM_CONFIG)
    truths = []
    for _ in range(50):
        sim.step(np.zeros(4))        # no torque: the robot starts to fall, not yet fallen
        truths.append(sim.ground_truth())
    mass = 4.0
    strict = RecoveryCriteria(settle_time=0.0, max_com_speed=1e-6, max_foot_tilt_deg=0.5)
    expected = strict.assess([g.time for g in truths], [g.com[0] - g.foot[0] for g in truths],
                             [g.l[0] / mass for g in truths], [g.fallen for g in truths], truths[0].time,
                             0.0, [g.foot[2] for g in truths])
    assert strict.assess_ground_truth(truths, truths[0].time, 0.0, mass) == expected
    lenient = RecoveryCriteria(settle_time=0.0, max_com_speed=10.0, max_com_offset=1.0)
    assert lenient.assess_ground_truth(truths, truths[0].time, 0.0, mass)[0]


def test_one_run_read_once_is_judged_by_several_criteria():
    sim = BalancerSim(SIM_CONFIG)
    truths = []
    for _ in range(50):
        sim.step(np.zeros(4))
        truths.append(sim.ground_truth())
    samples = RecoverySamples.from_ground_truth(truths, 4.0)
    assert not samples.fell
    assert samples.max_foot_tilt_deg == pytest.approx(max(abs(math.degrees(g.foot[2])) for g in truths))
    for criteria in (RecoveryCriteria(settle_time=0.0, max_com_speed=1e-6, max_foot_tilt_deg=0.5),
                     RecoveryCriteria(settle_time=0.0, max_com_speed=10.0, max_com_offset=1.0),
                     RecoveryCriteria(settle_time=0.0, max_com_speed=10.0, max_com_offset=1.0,
                                      max_foot_tilt_deg=samples.max_foot_tilt_deg / 2)):
        assert (criteria.assess_samples(samples, truths[0].time, 0.0)
                == criteria.assess_ground_truth(truths, truths[0].time, 0.0, 4.0))
    # The tilt criterion alone separates a run whose sole tilted a little from a flat one.
    assert samples.max_foot_tilt_deg > 0.0
    assert not RecoveryCriteria(settle_time=0.0, max_com_speed=10.0, max_com_offset=1.0,
                                max_foot_tilt_deg=samples.max_foot_tilt_deg / 2).assess_samples(
        samples, truths[0].time, 0.0)[0]


def test_uncontrolled_robot_falls_and_reset_restores(sim):
    sim.config.initial_posture = (0.02, 0.0, -math.pi / 4, math.pi / 4)
    sim.reset()
    for _ in range(3000):
        sim.step(np.zeros(4))
        if sim.fallen:
            break
    assert sim.fallen
    t = sim.time
    sim.reset()
    assert not sim.fallen and sim.time == t
    assert np.allclose(sim.joint_positions(), sim.config.initial_posture)


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError, match='control_period'):
        replace(SIM_CONFIG, physics_dt=0.001, control_period=0.0015)
    with pytest.raises(ValueError, match='friction'):
        replace(SIM_CONFIG, friction=-0.1)


def test_sim_config_from_the_yaml():
    params = yaml_parameters('sim')
    config = SimConfig.from_parameters(params)
    assert config.torque_limit == params['torque_limit'] and config.friction == params['friction']
    assert config.thresholds.max_foot_tilt == pytest.approx(math.radians(params['fall_max_foot_tilt_deg']))
    assert config.initial_posture == tuple(params['initial_posture'])
    with pytest.raises(ValueError, match='physics_dt'):
        SimConfig.from_parameters({**params, 'physics_dt': -1.0})
