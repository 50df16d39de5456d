"""Template MPC: constraints of its solutions, closed-loop behaviour and robustness."""
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from asim_interface import cwc
from asim_interface.template import lip_state
from asim_mpc.template_mpc import MpcConfig, MpcPlan, TemplateMpc
from asim_ros.config import yaml_parameters

# Solver accuracy in the test's units (OSQP eps_abs = 1e-4 on order-one variables).
TOL = 2e-3


# The mpc node's configuration from config/mpc.yaml; a test changes what it is about. No
# wall-clock limit on a solve: what is tested is the solution, whatever the machine's load.
CONFIG = MpcConfig.from_parameters(yaml_parameters('mpc'), realtime=False)


def make(template, design, contact, **config):
    return TemplateMpc(template, design, contact, replace(CONFIG, **config))


def pushed_task(template, j=2.0, dk=-1.6, dx=0.0):
    """Template at rest and a task state after an impulse j (N s) and angular impulse dk."""
    x_lip = template.rest_state()
    x_task = x_lip.copy()
    x_task[0] += dx
    x_task[3] += j
    x_task[2] += dk
    return x_lip, x_task


def test_default_horizon_is_at_least_a_second():
    assert CONFIG.horizon >= 1.0 - 1e-12


def test_proposed_plan_satisfies_its_constraints(template, design, contact):
    mpc = make(template, design, contact)
    x_lip0, x_task0 = pushed_task(template, j=2.0, dk=-1.6, dx=0.02)
    plan = mpc.solve(x_lip0, x_task0, 0.0)
    n = mpc.n
    assert plan.converged and plan.status == 'solved'
    assert plan.lip_x.shape == (n + 1,) and plan.u_lip.shape == (n,)
    assert plan.task_states.shape == (n + 1, 5) and plan.task_inputs.shape == (n, 3)
    # Initial conditions.
    assert plan.lip_x[0] == pytest.approx(x_lip0[0], abs=TOL)
    assert plan.lip_l_x[0] == pytest.approx(x_lip0[3], abs=TOL)
    assert np.allclose(plan.task_states[0], x_task0, atol=TOL)
    # Template dynamics: exact propagation between knots.
    lips = plan.lip_states()
    for i in range(n):
        nxt = template.propagate_template(lips[i], plan.u_lip[i], plan.dt)
        assert np.allclose(nxt[[0, 3]], lips[i + 1][[0, 3]], atol=TOL)
    # Interface equality at every knot.
    for i in range(n):
        expected = design.u_task(plan.task_states[i], lips[i], plan.u_lip[i])
        assert np.allclose(plan.task_inputs[i], expected, atol=1e-9)
    # Contact rows hold with zero slack, and the template CoP stays on the sole.
    g_mat, h_vec = cwc.linear_cwc(contact, 'tight', template.com_height)
    for i in range(n):
        z = cwc.stack_z(plan.task_states[i], plan.task_inputs[i])
        assert np.all(g_mat @ z <= h_vec + TOL * contact.total_weight)
    assert not plan.slack_active and plan.max_slack < 0.05
    assert np.all(plan.u_lip >= contact.x_heel - TOL) and np.all(plan.u_lip <= contact.x_toe + TOL)


def test_task_prediction_matches_the_continuous_interface(template, design, contact):
    """Integrate the task model with the interface running continuously along the plan."""
    mpc = make(template, design, contact)
    x_lip0, x_task0 = pushed_task(template, j=2.5, dk=-2.0)
    plan = mpc.solve(x_lip0, x_task0, 0.0)
    a1, b1 = template.task_matrices()

    def rhs(t, x_task):
        x_lip, u_lip = plan.template_at(template, t)
        return a1 @ x_task + b1 @ design.u_task(x_task, x_lip, u_lip)

    sol = solve_ivp(rhs, (0.0, plan.t[-1]), x_task0, t_eval=plan.t, rtol=1e-9, atol=1e-11,
                    max_step=plan.dt / 4)
    assert np.allclose(sol.y.T, plan.task_states, atol=TOL)


def test_template_at_is_exact_between_knots(template, design, contact):
    start = lip_state(0.05, 0.1, template.com_height)
    plan = make(template, design, contact).solve(start, start, 0.0)
    lips = plan.lip_states()
    for i in (0, 3, 10):
        x, u = plan.template_at(template, plan.t[i])
        assert np.allclose(x, lips[i]) and u == plan.u_lip[i]
    half, _ = plan.template_at(template, 0.5 * plan.dt)
    assert np.allclose(half, template.propagate_template(lips[0], plan.u_lip[0], 0.5 * plan.dt))


@pytest.mark.parametrize('framework', ['proposed', 'standard'])
def test_offset_template_returns_to_support_centre(framework, template, design, contact):
    mpc = make(template, design, contact, framework=framework)
    centre = 0.05
    x_lip = lip_state(-0.08, 0.0, template.com_height)
    x_task = x_lip.copy()
    for _ in range(100):                      # 4 s of receding horizon
        plan = mpc.solve(x_lip, x_task, centre)
        assert plan.converged
        nxt = template.propagate_template(x_lip, plan.u_lip[0], plan.dt)
        # Task model in closed loop with the interface: x_task = x_lip + e, e decays by K.
        x_task = nxt + design.predicted_error(x_task - x_lip, plan.dt)
        x_lip = nxt
    assert x_lip[0] == pytest.approx(centre, abs=5e-3)
    assert abs(x_lip[3]) < 0.02


def test_warm_start_reduces_iterations(template, design, contact):
    x_lip0, x_task0 = pushed_task(template, j=3.0, dk=-2.5)
    warm = make(template, design, contact)
    first = warm.solve(x_lip0, x_task0, 0.0)
    x_task1 = x_task0 + np.array([0.002, 0.0, 0.01, 0.02, 0.0])
    again = warm.solve(x_lip0, x_task1, 0.0)
    cold = make(template, design, contact).solve(x_lip0, x_task1, 0.0)
    assert first.converged and again.converged and cold.converged
    assert again.iterations < cold.iterations


def test_large_offset_returns_a_softened_plan(template, design, contact):
    mpc = make(template, design, contact)
    x_lip0, x_task0 = pushed_task(template, j=15.0, dk=-12.0, dx=0.3)
    plan = mpc.solve(x_lip0, x_task0, 0.0)
    assert isinstance(plan, MpcPlan)
    assert plan.slack_active and plan.max_slack > 1.0
    assert np.all(np.isfinite(plan.lip_x)) and np.all(np.isfinite(plan.task_states))
    assert np.all(plan.u_lip >= contact.x_heel - TOL) and np.all(plan.u_lip <= contact.x_toe + TOL)
    # The template still starts where it was told to.
    assert plan.lip_x[0] == pytest.approx(x_lip0[0], abs=TOL)


def test_unsolved_qp_falls_back_to_the_shifted_plan(template, design, contact):
    mpc = make(template, design, contact)
    x_lip0 = lip_state(0.06, 0.0, template.com_height)
    good = mpc.solve(x_lip0, x_lip0, 0.0)
    assert good.converged
    mpc._solver.update_settings(max_iter=1)
    x_next = template.propagate_template(x_lip0, good.u_lip[0], good.dt)
    bad = mpc.solve(x_next, x_next, 0.0)
    assert not bad.converged and bad.status != 'solved'
    assert np.allclose(bad.u_lip[:-1], good.u_lip[1:])
    assert bad.lip_x[0] == pytest.approx(x_next[0])
    assert bad.task_states.shape == (mpc.n + 1, 5)


def test_fallback_without_history_is_safe(template, design, contact):
    mpc = make(template, design, contact, max_iter=1)
    plan = mpc.solve(lip_state(0.1, 0.2, template.com_height),
                     lip_state(0.1, 0.2, template.com_height), 0.0)
    assert not plan.converged
    assert np.all(plan.u_lip >= contact.x_heel) and np.all(plan.u_lip <= contact.x_toe)
    assert np.all(np.isfinite(plan.lip_x))


def test_standard_and_proposed_share_the_lip_part(template, design, contact):
    proposed = make(template, design, contact)
    standard = make(template, design, contact, framework='standard')
    n_lip = 2 * (proposed.n + 1) + proposed.n
    p_prop, q_prop, a_prop, _, _ = proposed.qp_data()
    p_std, q_std, a_std, l_std, u_std = standard.qp_data()
    assert np.allclose(p_prop[:n_lip, :n_lip].toarray(), p_std.toarray())
    assert np.allclose(q_prop[:n_lip], q_std)
    n_rows = a_std.shape[0]
    assert np.allclose(a_prop[:n_rows, :n_lip].toarray(), a_std.toarray())
    # Calm start, contact far from binding: the two plans coincide.
    x_lip0 = lip_state(0.03, 0.05, template.com_height)
    plan_p = proposed.solve(x_lip0, x_lip0, 0.0)
    plan_s = standard.solve(x_lip0, None, 0.0)
    assert plan_s.task_states.shape == (0, 5) and not plan_s.slack_active
    assert np.allclose(plan_p.u_lip, plan_s.u_lip, atol=TOL)
    assert np.allclose(plan_p.lip_x, plan_s.lip_x, atol=TOL)


def test_vertex_method_builds_and_solves(template, design, contact):
    mpc = make(template, design, contact, cwc_method='vertex')
    plan = mpc.solve(template.rest_state(), template.rest_state(), 0.0)
    assert plan.converged and not plan.slack_active


def test_tight_keeps_contact_where_vertex_cannot(template, design, contact):
    """After a 4 N s push the poster's vertex version must violate contact; the tight one not."""
    x_lip0, x_task0 = pushed_task(template, j=4.0, dk=-3.3)
    # The two approximations of the same cone: on the whole sole (no margin).
    tight = make(template, design, contact, cwc_sole_margin=0.0).solve(x_lip0, x_task0, 0.0)
    vertex = make(template, design, contact, cwc_method='vertex', cwc_sole_margin=0.0).solve(x_lip0, x_task0, 0.0)
    assert not tight.slack_active
    assert vertex.slack_active


def test_qp_is_built_once(template, design, contact):
    mpc = make(template, design, contact)

    def no_setup(*args, **kwargs):
        raise AssertionError('the QP must not be set up again')

    mpc._solver.setup = no_setup
    a_before = mpc.qp_data()[2]
    for j in (0.0, 1.0, 2.0):
        x_lip0, x_task0 = pushed_task(template, j=j, dk=0.0)
        assert mpc.solve(x_lip0, x_task0, 0.01 * j).converged
    assert mpc.qp_data()[2] is a_before


def test_inputs_checked(template, design, contact):
    mpc = make(template, design, contact)
    with pytest.raises(ValueError):
        mpc.solve(template.rest_state(), None, 0.0)
    with pytest.raises(ValueError):
        mpc.solve(np.zeros(3), template.rest_state(), 0.0)
    with pytest.raises(ValueError):
        replace(CONFIG, framework='other')
    with pytest.raises(ValueError):
        TemplateMpc(template, None, contact, CONFIG)


def test_plan_after_a_hard_push_keeps_the_template_cop_on_the_sole(template, design, contact):
    # Measured state 0.1 s after a 5 N*s push on the top of the trunk (foot already rocking),
    # template still at rest: the contact rows need slack. With the slack variable scaled by
    # the linear penalty, OSQP called "solved" a plan with the template CoP at 3.8 m.
    # No wall-clock limit (load-proof) and no sole margin (with 0.1 m this state needs more
    # than max_iter iterations and the plan is the fallback one).
    mpc = make(template, design, contact, time_limit=0.0, cwc_sole_margin=0.0)
    x_lip0 = lip_state(0.0, -0.0015, template.com_height)
    x_task0 = np.array([0.0517, 1.9248, 1.9283, 4.916, -0.297])
    plan = mpc.solve(x_lip0, x_task0, contact.sole_centre)
    assert np.all(plan.u_lip >= contact.x_heel - 1e-3) and np.all(plan.u_lip <= contact.x_toe + 1e-3)
    assert plan.converged


def test_config_from_the_yaml_parameters():
    params = yaml_parameters('mpc')
    lockstep = MpcConfig.from_parameters(params, realtime=False)
    assert lockstep.dt == params['knot_dt'] and lockstep.horizon_steps == params['horizon_steps']
    assert lockstep.weight_com_x == params['weight_com_x'] and lockstep.cwc_method == params['cwc_method']
    assert lockstep.time_limit == 0.0                      # deterministic: no wall-clock limit
    assert MpcConfig.from_parameters(params, realtime=True).time_limit == params['time_limit'] > 0
    with pytest.raises(ValueError, match='framework'):
        MpcConfig.from_parameters({**params, 'framework': 'other'}, realtime=False)


def test_reset_leaves_no_solver_state_behind(template, design, contact):
    """After a reset the MPC plans exactly as a freshly built one: OSQP's adapted step size
    and iterates from a hard episode must not carry into the next (graph trials depended on
    the trials before them)."""
    h = template.com_height
    used = make(template, design, contact)
    for l_x in (6.0, 5.0, 3.0):          # after a large push: contact rows active, rho adapts
        used.solve(lip_state(0.0, 0.0, h), lip_state(0.1, l_x, h), 0.0)
    used.reset()
    start = (lip_state(0.0, 0.0, h), lip_state(0.02, 1.5, h), 0.0)
    after_reset = used.solve(*start)
    fresh = make(template, design, contact).solve(*start)
    assert after_reset.iterations == fresh.iterations
    np.testing.assert_array_equal(after_reset.u_lip, fresh.u_lip)
    np.testing.assert_array_equal(after_reset.lip_x, fresh.lip_x)


@pytest.mark.parametrize('margin', [0.0, 0.1, 0.2])
def test_the_task_cop_keeps_the_sole_margin_and_the_template_the_whole_sole(template, design, contact, margin):
    x_lip0, x_task0 = pushed_task(template, j=2.5, dk=-1.0)
    plan = make(template, design, contact, cwc_sole_margin=margin).solve(x_lip0, x_task0, 0.0)
    assert plan.converged and not plan.slack_active
    for x, u in zip(plan.task_states[:-1], plan.task_inputs):
        f_x, f_z, n_o = cwc.contact_wrench(x[[0, 1]], u[[1, 2]], u[0], contact)
        assert contact.x_heel + margin - 1e-3 <= -n_o / f_z <= contact.x_toe - margin + 1e-3
    assert make(template, design, contact, cwc_sole_margin=margin).sole_bounds == (contact.x_heel, contact.x_toe)


def test_sole_margin_is_checked():
    with pytest.raises(ValueError, match='cwc_sole_margin'):
        replace(CONFIG, cwc_sole_margin=0.5)
