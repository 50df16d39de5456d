"""Feedback linearization: exactness on the fixed-foot model, null-space posture task, torque
clipping, and the anchor check on the free-foot MuJoCo robot."""
from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from asim_description import robot
from asim_ros.config import yaml_parameters
from asim_wbc.feedback_linearization import (
    FeedbackLinearization,
    FeedbackLinearizationResult,
    damping_torque,
    posture_error,
    svd,
)

NOMINAL = np.array(robot.NOMINAL_POSTURE)
RNG_SEED = 20240607
WBC = yaml_parameters('wbc')


@pytest.fixture(scope='module')
def fl():
    """The wbc's controller without a torque limit: exactness is checked on it."""
    return FeedbackLinearization.from_parameters(WBC, torque_limit=None)


def _random_states(n, seed=RNG_SEED):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = NOMINAL + rng.uniform(-0.3, 0.3, 4)
        v = rng.uniform(-1.0, 1.0, 4)
        u = rng.uniform(-5.0, 5.0, 3)
        yield q, v, u


def _realised_u(ctrl, q, v, tau):
    """u_task the fixed-foot model realises under tau: forward dynamics with the same joint
    damping the controller compensates, then h_G_dot = A q_ddot + a."""
    model = ctrl.model
    data = model.createData()
    qdd = pin.aba(model, data, q, v, tau - ctrl.joint_damping * v)
    _, A, a = ctrl.centroidal.maps(q, v)
    return A @ qdd + a, qdd


def test_forward_dynamics_reproduces_u_task(fl):
    for q, v, u in _random_states(50):
        res = fl.compute(q, v, u)
        assert isinstance(res, FeedbackLinearizationResult)
        assert not res.saturated
        realised, qdd = _realised_u(fl, q, v, res.tau)
        np.testing.assert_allclose(realised, u, atol=1e-8, rtol=0)
        np.testing.assert_allclose(qdd, res.q_ddot, atol=1e-8, rtol=0)
        np.testing.assert_array_equal(res.u_task_error, np.zeros(3))


def test_posture_task_acts_only_in_null_space(fl):
    no_posture = FeedbackLinearization.from_parameters(WBC, fl.model, torque_limit=None,
                                                       kp_posture=0.0, kd_posture=0.0)
    for q, v, u in _random_states(20, seed=RNG_SEED + 1):
        with_posture = fl.compute(q, v, u)
        least_norm = no_posture.compute(q, v, u)
        _, A, _ = fl.centroidal.maps(q, v)
        dq = with_posture.q_ddot - least_norm.q_ddot
        # The posture task changes the motion (away from nominal) ...
        assert np.linalg.norm(dq) > 1e-3
        # ... but only along the null space of the centroidal map.
        np.testing.assert_allclose(A @ dq, np.zeros(3), atol=1e-9)
        np.testing.assert_allclose(_realised_u(fl, q, v, with_posture.tau)[0], u, atol=1e-8)
        np.testing.assert_allclose(_realised_u(fl, q, v, least_norm.tau)[0], u, atol=1e-8)
        # The null-space component is exactly the one the posture PD asks for.
        null = np.linalg.svd(A)[2][-1]
        p = fl.posture_acceleration(q, v)
        assert null @ with_posture.q_ddot == pytest.approx(null @ p, abs=1e-9)
        assert null @ least_norm.q_ddot == pytest.approx(0.0, abs=1e-9)


def test_posture_target_changes_only_null_space(fl):
    target = NOMINAL + np.array([0.0, 0.0, 0.2, 0.1])
    shifted = FeedbackLinearization.from_parameters(WBC, fl.model, torque_limit=None,
                                                    nominal_posture=target)
    q, v = NOMINAL + 0.05, np.full(4, 0.1)
    u = np.array([0.3, -1.0, 2.0])
    a_res, b_res = fl.compute(q, v, u), shifted.compute(q, v, u)
    assert np.linalg.norm(a_res.tau - b_res.tau) > 1e-3
    np.testing.assert_allclose(_realised_u(fl, q, v, b_res.tau)[0], u, atol=1e-8)


def _saturation_cost(ctrl, q, v, u, tau):
    realised, qdd = _realised_u(ctrl, q, v, tau)
    return float(np.sum((realised - u) ** 2)
                 + ctrl.saturation_posture_weight * np.sum((qdd - ctrl.posture_acceleration(q, v)) ** 2))


def test_saturated_torque_realises_the_closest_momentum_rate(fl):
    q, v = NOMINAL.copy(), np.zeros(4)
    u = np.zeros(3)
    free = fl.compute(q, v, u)
    # At the nominal posture the arms need about 3.5 N*m against gravity.
    assert np.max(np.abs(free.tau)) > 3.0

    limit = 2.0
    limited = FeedbackLinearization.from_parameters(WBC, fl.model, torque_limit=limit)
    res = limited.compute(q, v, u)
    assert res.saturated
    assert np.all(np.abs(res.tau) <= limit + 1e-12)
    realised, qdd = _realised_u(fl, q, v, res.tau)
    np.testing.assert_allclose(res.q_ddot, qdd, atol=1e-9)
    np.testing.assert_allclose(res.u_task_error, realised - u, atol=1e-9)
    assert np.linalg.norm(res.u_task_error) > 1e-3
    # No torque within the limits does better: not clipping, not any other in the box.
    best = _saturation_cost(limited, q, v, u, res.tau)
    assert best <= _saturation_cost(limited, q, v, u, np.clip(free.tau, -limit, limit)) + 1e-9
    rng = np.random.default_rng(RNG_SEED)
    for tau in rng.uniform(-limit, limit, (200, 4)):
        assert best <= _saturation_cost(limited, q, v, u, tau) + 1e-9

    # Per-joint limits; a limit that is not reached leaves the answer exact.
    loose = FeedbackLinearization.from_parameters(WBC, fl.model, torque_limit=[50.0, 50.0, 50.0, 50.0])
    res = loose.compute(q, v, u)
    assert not res.saturated
    np.testing.assert_allclose(res.tau, free.tau)
    np.testing.assert_array_equal(res.u_task_error, np.zeros(3))

    with pytest.raises(ValueError):
        FeedbackLinearization.from_parameters(WBC, fl.model, torque_limit=0.0)


def test_a_limit_the_null_space_can_meet_keeps_u_task_exact_and_the_torque_continuous(fl):
    """Just past a limit, the torques that realise u_task exactly still include some within the
    limits: the answer is the nearest of them, so it realises u_task and moves from the
    unlimited torque by an amount that vanishes with the excess (no jump as a limit is reached)."""
    tried = 0
    for q, v, u in _random_states(40):
        free = fl.compute(q, v, u)
        if np.argmax(np.abs(free.tau)) == 0:
            continue    # the ankle's torque is the moment of the whole momentum rate: fixed by u_task
        tried += 1
        peak = float(np.max(np.abs(free.tau)))
        shifts = []
        for excess in (1e-2, 1e-3):
            limited = FeedbackLinearization.from_parameters(WBC, fl.model, torque_limit=peak - excess)
            res = limited.compute(q, v, u)
            assert res.saturated and np.all(np.abs(res.tau) <= peak - excess + 1e-12)
            np.testing.assert_array_equal(res.u_task_error, np.zeros(3))
            realised, qdd = _realised_u(fl, q, v, res.tau)
            np.testing.assert_allclose(res.q_ddot, qdd, atol=1e-8)
            np.testing.assert_allclose(realised, u, atol=1e-8)
            shifts.append(float(np.linalg.norm(res.tau - free.tau)))
        assert shifts[1] < 0.2 * shifts[0] and shifts[1] < 0.05
    assert tried >= 5


def test_saturated_answer_brakes_arms_that_clipping_would_speed_up(fl):
    """Arms flung by a push (arm joints at 12 and -8 rad/s): the command needs far more than the
    limit on the arm joints. Clipped joint by joint, the torque accelerates the fast arm further
    in the direction it already spins; the saturated answer brakes it, within the limits."""
    limit = 50.0
    limited = FeedbackLinearization.from_parameters(WBC, fl.model, torque_limit=limit)
    q, v = NOMINAL + np.array([0.0, 0.1, 0.6, -0.3]), np.array([-0.5, 1.5, 12.0, -8.0])
    u = np.array([-1.0, -8.0, 3.0])
    free = fl.compute(q, v, u)
    assert np.max(np.abs(free.tau)) > limit
    res = limited.compute(q, v, u)
    assert res.saturated and np.all(np.abs(res.tau) <= limit + 1e-12)
    clipped = np.clip(free.tau, -limit, limit)
    _, clipped_qdd = _realised_u(fl, q, v, clipped)
    assert clipped_qdd[2] * v[2] > 0.0          # clipping: the arm spins up
    assert res.q_ddot[2] * v[2] < 0.0           # the answer: it slows down
    assert _saturation_cost(limited, q, v, u, res.tau) < _saturation_cost(limited, q, v, u, clipped)


def test_input_shapes_are_checked(fl):
    with pytest.raises(ValueError):
        fl.compute(NOMINAL, np.zeros(4), np.zeros(5))
    with pytest.raises(ValueError):
        fl.compute(NOMINAL[:3], np.zeros(4), np.zeros(3))


def test_mass_matrix_is_the_whole_symmetric_inertia(fl):
    # crba fills the upper triangle only; the mirrored matrix is the one aba inverts.
    data = fl.model.createData()
    for q, v, _ in _random_states(20):
        mass_matrix = fl.mass_matrix(q)
        assert np.array_equal(mass_matrix, mass_matrix.T)
        assert np.array_equal(np.triu(mass_matrix), np.triu(pin.crba(fl.model, data, q)))
        tau = np.arange(1.0, 5.0)
        np.testing.assert_allclose(mass_matrix @ pin.aba(fl.model, data, q, np.zeros(4), tau),
                                   tau - pin.rnea(fl.model, data, q, np.zeros(4), np.zeros(4)),
                                   atol=1e-9)


def test_svd_is_numpys_bit_for_bit(fl):
    # The committed results were computed with numpy.linalg.svd: the direct LAPACK call must give
    # the same factors, and products with them must round the same way (memory order).
    for q, v, u in _random_states(200):
        _, A, a = fl.centroidal.maps(q, v)
        for matrix in (A, A @ fl.inverse_inertia(q)):
            for full in (True, False):
                ours, numpys = svd(matrix, full), np.linalg.svd(matrix, full_matrices=full)
                for mine, theirs in zip(ours, numpys):
                    assert np.array_equal(mine, theirs)
                w = np.resize(u, ours[2].shape[0])
                assert np.array_equal(ours[0].T @ (u - a), numpys[0].T @ (u - a))
                assert np.array_equal(ours[2].T @ w, numpys[2].T @ w)
    broken = np.ones((3, 4))
    broken[0, 0] = np.nan
    with pytest.raises(np.linalg.LinAlgError):
        svd(broken)


def test_posture_error_of_an_arm_that_swung_a_full_turn_is_small(fl):
    turned = NOMINAL + np.array([0.0, 0.0, 2 * np.pi + 0.1, -2 * np.pi])
    np.testing.assert_allclose(posture_error(NOMINAL, turned), [0.0, 0.0, -0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(posture_error(NOMINAL, NOMINAL + [0.3, -0.2, 3.0, -3.0]), [-0.3, 0.2, -3.0, 3.0])
    # The posture task pulls the arm the short way back, not a turn backwards.
    np.testing.assert_allclose(fl.posture_acceleration(turned, np.zeros(4)), fl.kp_posture * [0.0, 0.0, -0.1, 0.0],
                               atol=1e-9)


def test_damping_torque():
    v = np.array([1.0, -2.0, 0.5, 0.0])
    np.testing.assert_allclose(damping_torque(v, 2.0), -2.0 * v)
    np.testing.assert_allclose(damping_torque(v, [1.0, 2.0, 3.0, 4.0]), [-1.0, 4.0, -1.5, 0.0])


# --- Anchor checks on the free-foot MuJoCo robot -------------------------------------------

# Plain PD on the task state, critically damped: CoM x at 5 rad/s, CoM z at 10 rad/s,
# angular momentum damped at 10 1/s. Gains are per unit moving mass for the CoM terms.
KP_X, KD_X = 25.0, 10.0
KP_Z, KD_Z = 100.0, 20.0
KD_K = 10.0
MAX_PITCH = np.radians(2.0)
MAX_COM_ERROR = 0.02


def _pd_u_task(x_task, mass, height, x_ref):
    x, z, k, l_x, l_z = x_task
    return np.array([
        -KD_K * k,
        -KP_X * mass * (x - x_ref) - KD_X * l_x,
        -KP_Z * mass * (z - height) - KD_Z * l_z,
    ])


def _simulate(ctrl, duration, x_ref=lambda t: 0.0, push=None, on_step=None,
              max_com_error=MAX_COM_ERROR):
    """Run the loop at 1 kHz with 1 ms physics. The model has no actuators, so the torques
    go to qfrc_applied on the actuated dofs (qpos layout: foot_x, foot_z, foot_pitch,
    joint1..joint4). Returns max foot pitch and max distance of the moving CoM (MuJoCo's,
    the subtree of link2) from its initial value; stops early once fallen."""
    model = robot.load_mujoco(timestep=0.001)
    data = mujoco.MjData(model)
    data.qpos[3:7] = NOMINAL
    mujoco.mj_forward(model, data)
    moving_root = model.body(robot.MOVING_ROOT).id
    com0 = data.subtree_com[moving_root][[0, 2]].copy()
    height = robot.nominal_com_height(ctrl.model)
    push_body = model.body('link3').id
    max_pitch = max_com = 0.0
    for i in range(int(round(duration / model.opt.timestep))):
        t = i * model.opt.timestep
        q, v = data.qpos[3:7].copy(), data.qvel[3:7].copy()
        x_task = ctrl.centroidal.task_state(q, v)
        u = _pd_u_task(x_task, ctrl.mass, height, x_ref(t))
        res = ctrl.compute(q, v, u)
        data.qfrc_applied[3:7] = res.tau
        data.xfrc_applied[push_body, 0] = push(t) if push is not None else 0.0
        mujoco.mj_step(model, data)
        if on_step is not None:
            on_step(t, model, data, q, v, u)
        max_pitch = max(max_pitch, abs(data.qpos[2]))
        max_com = max(max_com, np.linalg.norm(data.subtree_com[moving_root][[0, 2]] - com0))
        if not np.isfinite(max_pitch) or max_pitch > MAX_PITCH or max_com > max_com_error:
            break
    return max_pitch, max_com


def _small_push(t):
    # 0.5 N*s on link3 (at its CoM), 1 s in: enough to expose a wrong momentum row order.
    return 5.0 if 1.0 <= t < 1.1 else 0.0


def test_anchor_holds_free_foot_robot(fl):
    max_pitch, max_com = _simulate(fl, 3.0, push=_small_push)
    assert max_pitch < MAX_PITCH
    assert max_com < MAX_COM_ERROR


def test_anchor_check_catches_wrong_momentum_rows(fl):
    # pinocchio's native [linear; angular] order taken as [k_dot, l_x_dot, l_z_dot].
    wrong = FeedbackLinearization.from_parameters(WBC, fl.model, torque_limit=None)
    wrong.centroidal._rows = [0, 2, 4]
    max_pitch, max_com = _simulate(wrong, 3.0, push=_small_push)
    assert max_pitch > MAX_PITCH or max_com > MAX_COM_ERROR


def _sole_wrench(model, data):
    """Total contact force on the foot sole (world x, z) and its moment about the foot origin O
    (y, sign convention (r x f)_y = r_z f_x - r_x f_z)."""
    sole = model.geom(robot.FOOT_GEOM).id
    origin = data.xpos[model.body('foot').id]
    force = np.zeros(3)
    moment = 0.0
    local = np.zeros(6)
    for i in range(data.ncon):
        contact = data.contact[i]
        if sole not in (contact.geom1, contact.geom2):
            continue
        mujoco.mj_contactForce(model, data, i, local)
        # Contact frame rows are its axes; the force is the one geom1 exerts on geom2.
        f = contact.frame.reshape(3, 3).T @ local[:3]
        if contact.geom1 == sole:
            f = -f
        r = contact.pos - origin
        force += f
        moment += r[2] * f[0] - r[0] * f[2]
    return force[[0, 2]], moment


@pytest.mark.parametrize('x_offset', [0.0, 0.05])
def test_contact_wrench_matches_momentum_rate(fl, x_offset):
    """Newton-Euler with the mass bookkeeping of the robot description: the momentum rate is
    that of the moving bodies (4 kg), but the contact also carries the weight of the welded
    foot and knob, so f = (l_x_dot, l_z_dot + m_total g0) with m_total = 4.4 kg. The moment about
    O adds the weights at their own CoMs: n_O = k_dot + (p_G x (l_dot - m_moving g))_y
    - (p_fixed x m_fixed g)_y, p_G the moving CoM."""
    m_moving = robot.moving_mass(fl.model)
    m_fixed, p_fixed = robot.fixed_mass_and_com(fl.model)
    m_total = m_moving + m_fixed
    assert m_total == pytest.approx(4.4)
    g0 = robot.GRAVITY
    samples = []

    def record(t, model, data, q, v, u):
        if t >= 2.5:
            x_task = fl.centroidal.task_state(q, v)
            samples.append((x_task, u, *_sole_wrench(model, data)))

    # Hold nominal first so the contact settles, then shift the CoM and let it come to rest.
    max_pitch, _ = _simulate(fl, 3.0, x_ref=lambda t: x_offset if t >= 0.3 else 0.0,
                             on_step=record, max_com_error=abs(x_offset) + MAX_COM_ERROR)
    assert max_pitch < MAX_PITCH
    assert samples
    scale = m_total * g0
    for x_task, u, force, moment in samples:
        k_dot, l_x_dot, l_z_dot = u
        expected_force = np.array([l_x_dot, l_z_dot + m_total * g0])
        assert np.linalg.norm(force - expected_force) < 0.02 * scale
        # Not the moving mass alone: that would be 9 % short.
        assert abs(force[1] - (l_z_dot + m_moving * g0)) > 0.05 * scale
        px, pz = x_task[0], x_task[1]
        expected_moment = (k_dot + (pz * l_x_dot - px * (l_z_dot + m_moving * g0))
                           - p_fixed[0] * m_fixed * g0)
        arm = max(abs(x_offset), 0.01)
        assert moment == pytest.approx(expected_moment, abs=0.02 * scale * arm)


def test_aligned_arms_get_bounded_accelerations_instead_of_a_blow_up():
    """With both arms aligned the centroidal map is nearly singular: the damped inverse keeps
    the joint accelerations bounded where the exact one would ask for thousands of rad/s^2."""
    controller = FeedbackLinearization.from_parameters(WBC, torque_limit=None)
    q = np.array([-0.2, 0.42, 0.4, 0.401])
    result = controller.compute(q, np.zeros(4), np.array([0.5, 2.0, 0.5]))
    assert np.all(np.isfinite(result.tau))
    assert np.abs(result.q_ddot).max() < 200.0
    # Away from the singularity the answer stays exact.
    nominal = controller.compute(np.array([0.0, 0.0, -0.785, 0.785]), np.zeros(4), np.array([0.5, 2.0, 0.5]))
    _, a_map, drift = controller.centroidal.maps(np.array([0.0, 0.0, -0.785, 0.785]), np.zeros(4))
    assert np.allclose(a_map @ nominal.q_ddot + drift, [0.5, 2.0, 0.5], atol=1e-9)
