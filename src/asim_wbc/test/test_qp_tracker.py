"""Whole-body QP tracker (standard framework): realises the desired momentum rate when the contact
allows it, never leaves the exact CWC or the torque limits, falls back safely, and holds the
free-foot MuJoCo robot through pushes."""
from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import linprog

from asim_interface import cwc
from asim_interface.centroidal import CentroidalModel
from asim_interface.robot_models import template_and_contact
from asim_ros.config import yaml_parameters
from asim_description import robot
from asim_wbc.feedback_linearization import FeedbackLinearization
from asim_wbc.qp_tracker import QpTracker, QpTrackerResult

NOMINAL = np.array(robot.NOMINAL_POSTURE)
RNG_SEED = 20240611
# Accuracy of the realised momentum rate (N, N*m) when no constraint binds: the regularisation
# and the solver tolerance shift it by a few 1e-4 at most.
U_TOL = 2e-3
CWC_TOL = 1e-6

WBC = yaml_parameters('wbc')
# The robot's (config/robot.yaml).
FRICTION = WBC['friction']
TORQUE_LIMIT = WBC['torque_limit']


@pytest.fixture(scope='module')
def model():
    return robot.load_pinocchio_fixed_foot()


@pytest.fixture(scope='module')
def contact(model):
    return template_and_contact(FRICTION, pin_fixed=model)[1]


@pytest.fixture(scope='module')
def tracker(model, contact):
    return QpTracker.from_parameters(WBC, contact, model)


def _realised(ctrl, q, v, tau):
    """(u_task, q_ddot) of the fixed-foot model under tau, independently of the tracker:
    forward dynamics with the joint damping it compensates, then h_G_dot = A q_ddot + a."""
    data = ctrl.model.createData()
    qdd = pin.aba(ctrl.model, data, q, v, tau - ctrl.joint_damping * v)
    # Its own CentroidalModel, momentum first so that maps() works from this state's.
    other = CentroidalModel(ctrl.model)
    other.task_state(q, v)
    _, A, a = other.maps(q, v)
    return A @ qdd + a, qdd


def _desired(ctrl, q, v, lip_x, lip_l_x, lip_ddx):
    """The specification of the tracker's target, written out from the task state."""
    x, z, k, l_x, l_z = CentroidalModel(ctrl.model).task_state(q, v)
    m = ctrl.mass
    (kp_x, kp_z), (kd_x, kd_z) = ctrl.kp_com, ctrl.kd_com
    return np.array([
        -ctrl.kd_angular * k,
        m * (lip_ddx + kp_x * (lip_x - x) + kd_x * (lip_l_x / m - l_x / m)),
        m * (kp_z * (ctrl.com_height - z) - kd_z * l_z / m),
    ])


def _check_answer(ctrl, contact, q, v, res, limit):
    """The answer respects the torque limit and the exact CWC, and reports what the model does."""
    assert np.all(np.abs(res.tau) <= limit + 1e-12)
    realised, qdd = _realised(ctrl, q, v, res.tau)
    np.testing.assert_allclose(res.u_task, realised, atol=1e-8)
    np.testing.assert_allclose(res.q_ddot, qdd, atol=1e-8)
    p = CentroidalModel(ctrl.model).task_state(q, v)[:2]
    np.testing.assert_allclose(res.x_task[:2], p, atol=1e-12)
    assert cwc.satisfies_exact_cwc(p, realised[1:], realised[0], contact, tol=CWC_TOL), \
        cwc.exact_cwc_margin(p, realised[1:], realised[0], contact)
    np.testing.assert_allclose(res.cwc_margin,
                               cwc.exact_cwc_margin(p, realised[1:], realised[0], contact),
                               atol=1e-9)


def test_realises_desired_momentum_rate_when_contact_allows(tracker, contact):
    fl = FeedbackLinearization.from_parameters(WBC, tracker.model)
    rng = np.random.default_rng(RNG_SEED)
    checked = 0
    for _ in range(60):
        q = NOMINAL + rng.uniform(-0.2, 0.2, 4)
        v = rng.uniform(-0.3, 0.3, 4)
        # The template near the measured CoM, so that most requests fit in the contact.
        x = tracker.centroidal.task_state(q, v)[0]
        lip = (x + rng.uniform(-0.02, 0.02), rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3))
        res = tracker.compute(q, v, *lip)
        assert isinstance(res, QpTrackerResult)
        assert res.converged and res.status == 'daqp optimal'
        np.testing.assert_allclose(res.u_desired, _desired(tracker, q, v, *lip), atol=1e-9)
        if res.cwc_active or res.saturated:
            continue
        checked += 1
        realised, _ = _realised(tracker, q, v, res.tau)
        np.testing.assert_allclose(realised, res.u_desired, atol=U_TOL, rtol=0)
        # Unconstrained, the QP is the feedback-linearization answer: same null-space posture.
        np.testing.assert_allclose(res.tau, fl.compute(q, v, res.u_desired).tau, atol=1e-2)
    assert checked >= 30


def test_never_leaves_cwc_or_torque_limits(tracker, contact):
    """Aggressive template accelerations from random states ask for momentum rates far beyond
    friction and the sole; the answer stays inside the exact CWC and the torque limits."""
    rng = np.random.default_rng(RNG_SEED + 1)
    binding = set()
    for _ in range(150):
        q = NOMINAL + rng.uniform(-0.3, 0.3, 4)
        v = rng.uniform(-1.0, 1.0, 4)
        lip = (rng.uniform(-0.3, 0.3), rng.uniform(-3.0, 3.0), rng.uniform(-10.0, 10.0))
        res = tracker.compute(q, v, *lip)
        assert res.converged and not res.cwc_relaxed, res.status
        _check_answer(tracker, contact, q, v, res, TORQUE_LIMIT)
        binding.update(res.cwc_active)
        # What was asked would have broken the contact in most of these.
        u = res.u_desired
        if not cwc.satisfies_exact_cwc(res.x_task[:2], u[1:], u[0], contact):
            assert res.cwc_active or res.saturated
    assert {'friction_fwd', 'friction_back', 'cop_toe', 'cop_heel'} <= binding


def test_torque_limits_are_respected(model, contact):
    # At the nominal posture the arms alone need ~3.5 N*m against gravity.
    limit = 4.0
    tight = QpTracker.from_parameters(WBC, contact, model, torque_limit=limit)
    rng = np.random.default_rng(RNG_SEED + 2)
    saturated = 0
    for _ in range(60):
        q = NOMINAL + rng.uniform(-0.2, 0.2, 4)
        v = rng.uniform(-0.5, 0.5, 4)
        res = tight.compute(q, v, rng.uniform(-0.1, 0.1), rng.uniform(-1.0, 1.0),
                            rng.uniform(-2.0, 2.0))
        assert res.converged and not res.cwc_relaxed, res.status
        _check_answer(tight, contact, q, v, res, limit)
        saturated += res.saturated
        assert res.saturated == bool(np.any(np.abs(res.tau) > limit - 1e-2))
    assert saturated > 10

    # Per-joint limits and no limit at all.
    per_joint = QpTracker.from_parameters(WBC, contact, model, torque_limit=[10.0, 10.0, 4.0, 4.0])
    res = per_joint.compute(NOMINAL, np.zeros(4), 0.0, 0.0, 1.0)
    assert np.all(np.abs(res.tau) <= [10.0, 10.0, 4.0, 4.0])
    unlimited = QpTracker.from_parameters(WBC, contact, model, torque_limit=None)
    res = unlimited.compute(NOMINAL, np.zeros(4), 0.0, 0.0, 0.0)
    assert res.converged and not res.saturated
    with pytest.raises(ValueError):
        QpTracker.from_parameters(WBC, contact, model, torque_limit=0.0)


def _least_cwc_violation(ctrl, contact, q, v, limit):
    """Smallest total violation of the (scaled) CWC rows any torque within the limit allows:
    an LP on q_ddot and the violations, independent of the tracker."""
    other = CentroidalModel(ctrl.model)
    x_task = other.task_state(q, v)
    _, A, a = other.maps(q, v)
    data = ctrl.model.createData()
    M = pin.crba(ctrl.model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    bias = pin.nle(ctrl.model, data, q, v) + ctrl.joint_damping * v
    a_u, b_u = cwc.momentum_rate_rows(x_task[:2], contact)
    scale = np.where(np.abs(a_u[:, 0]) > 0.0, contact.half_length, 1.0)[:, None]
    nc = len(b_u)
    a_ub = np.block([[a_u @ A / scale, -np.eye(nc)], [M, np.zeros((4, nc))],
                     [-M, np.zeros((4, nc))]])
    b_ub = np.r_[(b_u - a_u @ a) / scale[:, 0], limit - bias, limit + bias]
    lp = linprog(np.r_[np.zeros(4), np.ones(nc)], A_ub=a_ub, b_ub=b_ub,
                 bounds=[(None, None)] * 4 + [(0.0, None)] * nc)
    assert lp.status == 0
    return lp.fun, scale[:, 0]


def test_cwc_out_of_reach_under_torque_limits_is_relaxed(model, contact):
    # Far too little torque to keep the arms up and the CoP on the sole from this state: no
    # acceleration meets both, so the relaxed QP answers with the least CWC violation.
    limit = 0.5
    weak = QpTracker.from_parameters(WBC, contact, model, torque_limit=limit)
    q = NOMINAL + np.array([0.3, 0.3, 0.4, -0.4])
    v = np.array([2.0, 1.0, 3.0, -3.0])
    res = weak.compute(q, v, 0.0, 0.0, 0.0)
    assert res.converged and res.cwc_relaxed
    assert np.all(np.abs(res.tau) <= limit + 1e-12)
    least, scale = _least_cwc_violation(weak, contact, q, v, limit)
    assert least > 1.0
    violation = np.sum(np.maximum(-res.cwc_margin / scale, 0.0))
    assert least - 1e-6 <= violation <= least + 0.05
    realised, _ = _realised(weak, q, v, res.tau)
    np.testing.assert_allclose(res.u_task, realised, atol=1e-8)
    # A feasible state afterwards is solved exactly again.
    res = weak.compute(NOMINAL, np.zeros(4), 0.0, 0.0, 0.0)
    assert res.converged and not res.cwc_relaxed
    _check_answer(weak, contact, NOMINAL, np.zeros(4), res, limit)


def test_solver_failure_falls_back_to_posture_hold(model, contact):
    # One iteration is never enough: both QPs fail and the posture PD answers, clipped.
    starved = QpTracker.from_parameters(WBC, contact, model, max_iter=1)
    q = NOMINAL + np.array([0.1, -0.1, 0.2, -0.2])
    v = np.array([0.5, -0.5, 1.0, -1.0])
    res = starved.compute(q, v, 0.0, 0.0, 0.0)
    assert not res.converged and not res.cwc_relaxed
    assert res.status not in ('daqp optimal', 'solved')
    fl = FeedbackLinearization.from_parameters(WBC, model)
    hold = pin.rnea(model, model.createData(), q, v, fl.posture_acceleration(q, v))
    np.testing.assert_allclose(
        res.tau, np.clip(hold + fl.joint_damping * v, -TORQUE_LIMIT, TORQUE_LIMIT))
    realised, _ = _realised(starved, q, v, res.tau)
    np.testing.assert_allclose(res.u_task, realised, atol=1e-8)


def test_inputs_are_checked(tracker, model):
    with pytest.raises(ValueError):
        tracker.compute(NOMINAL[:3], np.zeros(4), 0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        tracker.compute(NOMINAL, np.zeros(4), np.nan, 0.0, 0.0)
    # Contact parameters of another robot: the mass bookkeeping would not match.
    other_mass = dataclasses.replace(template_and_contact(FRICTION, pin_fixed=model)[1], moving_mass=5.0)
    with pytest.raises(ValueError):
        QpTracker.from_parameters(WBC, other_mass, model)


# --- Closed loop on the free-foot MuJoCo robot ---------------------------------------------

MAX_PITCH = np.radians(2.0)
MAX_FINAL_COM_ERROR = 0.02


def _simulate(ctrl, duration, force, start=1.0, length=0.1):
    """1 kHz loop, 1 ms physics, torques through the joint motors (data.ctrl, gear 1). The
    template is at rest over the sole centre. A horizontal force on link3 (at its CoM) for
    `length` s. Returns max foot pitch, max and final distance of the moving CoM (MuJoCo's
    subtree of link2) from its initial position, the CWC rows that became active in order, and
    the smallest margin of each row over the run."""
    model = robot.load_mujoco(timestep=0.001)
    data = mujoco.MjData(model)
    data.qpos[3:7] = NOMINAL
    mujoco.mj_forward(model, data)
    moving_root = model.body(robot.MOVING_ROOT).id
    push_body = model.body('link3').id
    com0 = data.subtree_com[moving_root][[0, 2]].copy()
    centre = ctrl.contact.sole_centre
    max_pitch = max_com = 0.0
    first_active: dict[str, float] = {}
    min_margin = np.full(len(cwc.WRENCH_ROW_NAMES), np.inf)
    for i in range(int(round(duration / model.opt.timestep))):
        t = i * model.opt.timestep
        q, v = data.qpos[3:7].copy(), data.qvel[3:7].copy()
        res = ctrl.compute(q, v, centre, 0.0, 0.0)
        assert res.converged, (t, res.status)
        for name in res.cwc_active:
            first_active.setdefault(name, t)
        min_margin = np.minimum(min_margin, res.cwc_margin)
        data.ctrl[:] = res.tau
        data.xfrc_applied[push_body, 0] = force if start <= t < start + length else 0.0
        mujoco.mj_step(model, data)
        max_pitch = max(max_pitch, abs(data.qpos[2]))
        max_com = max(max_com, np.linalg.norm(data.subtree_com[moving_root][[0, 2]] - com0))
        if not np.isfinite(max_pitch) or max_pitch > MAX_PITCH:
            break
    final = np.linalg.norm(data.subtree_com[moving_root][[0, 2]] - com0)
    order = tuple(sorted(first_active, key=first_active.get))
    return max_pitch, max_com, final, order, min_margin


def test_holds_free_foot_robot_through_small_push(tracker):
    # 0.5 N*s: well inside the contact limits, nothing binds.
    max_pitch, max_com, final, active, _ = _simulate(tracker, 3.0, 5.0)
    assert max_pitch < MAX_PITCH
    assert max_com < 0.03
    assert final < MAX_FINAL_COM_ERROR
    assert active == ()


def test_friction_binds_first_in_a_larger_push(tracker):
    """2 N*s forward: braking asks for more than mu * f_z, so the backward friction row binds
    first (mu = 0.2 is below half foot length / CoM height ~ 0.26, so friction runs out before
    the CoP reaches the toe); the robot still comes back to rest."""
    max_pitch, max_com, final, active, margin = _simulate(tracker, 3.0, 20.0)
    assert max_pitch < MAX_PITCH
    assert final < MAX_FINAL_COM_ERROR
    assert active and active[0] == 'friction_back'
    assert np.all(margin >= -CWC_TOL)


def test_controllers_from_the_yaml_parameters():
    params = WBC
    fl = FeedbackLinearization.from_parameters(params)
    np.testing.assert_array_equal(fl.torque_limit, params['torque_limit'])
    np.testing.assert_array_equal(fl.kd_posture, params['posture_kd'])
    contact = template_and_contact(mu=params['friction'])[1]
    qp = QpTracker.from_parameters(params, contact)
    np.testing.assert_array_equal(qp.kp_com, params['qp_kp_com'])
    assert qp.kd_angular == params['qp_kd_angular'] and qp.contact.mu == params['friction']


def test_reset_answers_as_a_fresh_tracker(model, contact):
    used = QpTracker.from_parameters(WBC, contact, model)
    rng = np.random.default_rng(RNG_SEED + 2)
    for _ in range(30):                  # hard states: constraints bind, OSQP adapts its rho
        used.compute(NOMINAL + rng.uniform(-0.3, 0.3, 4), rng.uniform(-1.0, 1.0, 4),
                     rng.uniform(-0.3, 0.3), rng.uniform(-3.0, 3.0), rng.uniform(-10.0, 10.0))
    used.reset()
    state = (NOMINAL + 0.05, np.full(4, 0.2), 0.05, 0.5, 1.0)
    fresh = QpTracker.from_parameters(WBC, contact, model).compute(*state)
    after = used.compute(*state)
    assert after.iterations == fresh.iterations
    np.testing.assert_array_equal(after.tau, fresh.tau)
