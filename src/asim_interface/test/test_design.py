"""Approximate-simulation design: matching, certificate and its checks."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are

from asim_interface.design import (DEFAULT_RATE_FRACTION, DesignCheckError, InterfaceDesign,
                                   ankle_moment_row, design_arguments, design_interface, lqr_gain,
                                   max_certifiable_rate, verify_design)
from asim_interface.template import lip_state
from asim_ros.config import yaml_parameters


# The design's parameters from config/interface.yaml; a test changes the one it is about.
DESIGN_ARGS = design_arguments(yaml_parameters('interface'))


def make_design(template, **changes):
    return design_interface(template, **{**DESIGN_ARGS, **changes})


@pytest.fixture(scope='module')
def design(template):
    return make_design(template)


def test_default_design_passes_all_checks(design, template):
    verify_design(design)
    assert design.gamma_gain == 0.0
    assert design.lam == DESIGN_ARGS['lam'] < max_certifiable_rate(design)
    assert np.allclose(design.P, np.eye(5))
    # Without a rate, the design certifies a fixed fraction of the closed loop's decay rate.
    unset = make_design(template, lam=None)
    assert unset.lam == pytest.approx(DEFAULT_RATE_FRACTION * max_certifiable_rate(unset))


def test_q_and_r_carry_the_mass(design, template):
    stiffness = template.mass * template.omega ** 2
    assert design.Q[1, 0] == pytest.approx(stiffness)
    assert np.count_nonzero(design.Q) == 1
    assert np.allclose(design.R[:, 0], [0.0, -stiffness, 0.0])


def test_interface_reproduces_the_template(design, template):
    # With x_task = x_lip the interface gives the template's own momentum rate.
    x = lip_state(0.07, -0.2, template.com_height)
    u_lip = 0.01
    a2, b2 = template.template_matrices()
    u_task = design.u_task(x, x, u_lip)
    a1, b1 = template.task_matrices()
    assert np.allclose(a1 @ x + b1 @ u_task, a2 @ x + b2[:, 0] * u_lip)


def test_simulation_function_bounds_error_and_decays(design, template):
    """Integrate task + template under the interface: ||y1 - y2|| <= V(t) <= V(0) e^{-lam t}."""
    rng = np.random.default_rng(1)
    x_lip0 = lip_state(0.02, 0.1, template.com_height)
    x_task0 = x_lip0 + rng.normal(scale=[0.05, 0.02, 0.5, 1.0, 0.3])
    a1, b1 = template.task_matrices()
    a2, b2 = template.template_matrices()

    def u_lip(t):
        return 0.05 * np.sin(3.0 * t)   # any template input: gamma = 0

    def rhs(t, s):
        x1, x2 = s[:5], s[5:]
        u2 = u_lip(t)
        return np.concatenate([a1 @ x1 + b1 @ design.u_task(x1, x2, u2), a2 @ x2 + b2[:, 0] * u2])

    times = np.linspace(0.0, 3.0, 61)
    sol = solve_ivp(rhs, (0.0, 3.0), np.concatenate([x_task0, x_lip0]), t_eval=times,
                    rtol=1e-10, atol=1e-12)
    v0 = design.simulation_function(x_task0, x_lip0)
    for t, s in zip(sol.t, sol.y.T):
        v = design.simulation_function(s[:5], s[5:])
        assert design.output_error(s[:5], s[5:]) <= v + 1e-9
        assert v <= design.error_bound(v0, t) * (1 + 1e-6) + 1e-9
        assert np.allclose(s[:5] - s[5:], design.predicted_error(x_task0 - x_lip0, t), atol=1e-7)


def test_too_large_lambda_fails_a_named_check(template, design):
    too_fast = make_design(template, lam=1.5 * max_certifiable_rate(design))
    with pytest.raises(DesignCheckError, match='lam'):
        verify_design(too_fast)


def test_broken_matching_is_reported(design):
    broken = InterfaceDesign(**{**design.__dict__, 'Q': 0.5 * design.Q})
    with pytest.raises(DesignCheckError, match='matching'):
        verify_design(broken)


def test_non_hurwitz_gain_is_reported(design):
    broken = InterfaceDesign(**{**design.__dict__, 'K': np.zeros_like(design.K)})
    with pytest.raises(DesignCheckError, match='Hurwitz'):
        verify_design(broken)


def test_lyapunov_inequality_violation_is_reported(design):
    # A metric that is positive definite and >= I but not a Lyapunov function of the loop.
    m = np.eye(5)
    m[0, 3] = m[3, 0] = -0.9
    m = 10.0 * m
    broken = InterfaceDesign(**{**design.__dict__, 'M': m})
    with pytest.raises(DesignCheckError, match='negative semidefinite'):
        verify_design(broken)


def test_weights_shape_checked(template):
    with pytest.raises(ValueError):
        make_design(template, state_weights=[1.0, 2.0])


def test_full_weight_matrix_accepted(template):
    d = make_design(template, state_weights=np.diag([25.0, 25.0, 1.0, 1.0, 1.0]))
    verify_design(d)


def test_zero_moment_weight_gives_the_decoupled_lqr(template):
    d = make_design(template, moment_weight=0.0)
    verify_design(d)
    # Three independent channels: k_dot regulates k alone.
    assert np.allclose(d.K[0], [0.0, 0.0, -1.0, 0.0, 0.0], atol=1e-9)
    assert d.K[1, 2] == pytest.approx(0.0, abs=1e-9)


def test_moment_weight_couples_com_errors_into_k_dot(template):
    d = make_design(template, moment_weight=0.3)
    verify_design(d)
    c_e, c_u = ankle_moment_row(template)
    # A push forward leaves l_x > 0: the correction brakes it (l_x_dot < 0) and k_dot > 0
    # takes up part of the moment h l_x_dot, so per newton of braking the CoP moves less
    # than without the weight (where the moment is h l_x_dot exactly).
    e = np.array([0.0, 0.0, 0.0, 4.0, 0.0])
    plain = make_design(template, moment_weight=0.0)
    u, u_plain = d.K @ e, plain.K @ e
    assert u[1] < 0.0 and u[0] > 0.0
    per_newton = abs(c_e @ e + c_u @ u) / abs(u[1])
    per_newton_plain = abs(c_e @ e + c_u @ u_plain) / abs(u_plain[1])
    assert per_newton_plain == pytest.approx(template.com_height)
    assert per_newton < 0.9 * per_newton_plain
    # ... and stays in the (z, l_z) channel what it was: that channel has no moment.
    assert np.allclose(d.K[2], plain.K[2])


def test_cross_term_lqr_matches_the_completed_square(template):
    """LQR with a penalty w (c_e e + c_u u)^2 equals, after completing the square, the plain
    LQR of A - B R^-1 N^T with state weight Q - N R^-1 N^T (a check independent of the
    Riccati solver's own cross-term option)."""
    a, b = template.task_matrices()
    w = 0.3
    c_e, c_u = ankle_moment_row(template)
    q = np.diag([25.0, 25.0, 1.0, 1.0, 1.0]) + w * np.outer(c_e, c_e)
    r = np.eye(3) + w * np.outer(c_u, c_u)
    n = w * np.outer(c_e, c_u)
    r_inv = np.linalg.inv(r)
    s = solve_continuous_are(a - b @ r_inv @ n.T, b, q - n @ r_inv @ n.T, r)
    expected = -r_inv @ (b.T @ s + n.T)
    k = lqr_gain(a, b, [25.0, 25.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0], (w, c_e, c_u))
    assert np.allclose(k, expected, atol=1e-8)


def test_negative_moment_weight_rejected(template):
    with pytest.raises(ValueError):
        make_design(template, moment_weight=-1.0)


def test_design_from_the_yaml_parameters(template):
    from asim_interface.design import design_from_parameters
    params = yaml_parameters('interface')
    d = design_from_parameters(template, params)
    same = design_interface(template, params['design_decay_rate'], params['design_state_weights'],
                            params['design_input_weights'], params['design_moment_weight'])
    assert d.lam == params['design_decay_rate']
    np.testing.assert_array_equal(d.K, same.K)
    np.testing.assert_array_equal(d.M, same.M)
    with pytest.raises(DesignCheckError):   # beyond the closed loop's decay rate: not certifiable
        design_from_parameters(template, {**params, 'design_decay_rate': 10.0})


def test_flywheel_column_keeps_gamma_zero(design, template):
    # B1 r = P b for the flywheel's column: the interface driven by any CoP and flywheel torque
    # reproduces the template, so the error dynamics stay e_dot = (A1 + B1 K) e.
    from asim_interface.design import flywheel_column
    r = flywheel_column(template)
    assert np.allclose(design.B1 @ r, design.P @ template.flywheel_input(), atol=1e-12)
    assert np.allclose(r, [1.0, -1.0 / template.com_height, 0.0])
    rng = np.random.default_rng(7)
    x_lip = np.array([0.02, template.com_height, 0.4, 0.1, 0.0])
    x_task = x_lip + rng.normal(0.0, 0.05, 5)
    cop, torque = 0.03, 2.0
    u = design.u_task(x_task, x_lip, [cop]) + r * torque
    e_dot = design.A1 @ x_task + design.B1 @ u - (design.A2 @ x_lip + design.B2[:, 0] * cop
                                                  + template.flywheel_input() * torque)
    assert np.allclose(e_dot, design.closed_loop @ design.error(x_task, x_lip), atol=1e-9)
