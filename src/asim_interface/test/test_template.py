"""LIP template and task model as linear systems."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from asim_interface.template import (ILX, IX, IZ, LipTemplate, discretize, lip_state,
                                     propagate_template)


def test_robot_template_numbers(template):
    # The template uses the moving mass and the moving CoM height of the model.
    assert template.mass == pytest.approx(4.0)
    assert template.com_height == pytest.approx(1.9268, abs=1e-3)
    assert template.omega == pytest.approx(np.sqrt(9.81 / template.com_height))


def test_template_matrices_are_the_pendulum(template):
    a2, b2 = template.template_matrices()
    assert a2.shape == (5, 5) and b2.shape == (5, 1)
    x = np.array([0.1, template.com_height, 0.0, 0.4, 0.0])
    u = np.array([0.03])
    rate = a2 @ x + b2 @ u
    m, w2 = template.mass, template.omega ** 2
    assert rate[IX] == pytest.approx(0.4 / m)
    assert rate[ILX] == pytest.approx(m * w2 * (0.1 - 0.03))
    # z, k, l_z do not move on template states.
    assert np.allclose(rate[[1, 2, 4]], 0.0)


def test_task_matrices(template):
    a1, b1 = template.task_matrices()
    x = np.array([0.1, 1.9, 0.3, 0.4, -0.2])
    u = np.array([1.0, 2.0, 3.0])
    rate = a1 @ x + b1 @ u
    m = template.mass
    assert np.allclose(rate, [0.4 / m, -0.2 / m, 1.0, 2.0, 3.0])


def test_discretize_matches_integration(template):
    a2, b2 = template.template_matrices()
    ad, bd = discretize(a2, b2, 0.04)
    x0 = np.array([0.05, template.com_height, 0.0, -0.3, 0.0])
    u = 0.02
    sol = solve_ivp(lambda t, x: a2 @ x + b2[:, 0] * u, (0.0, 0.04), x0, rtol=1e-11, atol=1e-12)
    assert np.allclose(ad @ x0 + bd[:, 0] * u, sol.y[:, -1], atol=1e-9)


def test_propagate_template_is_exact(template):
    a2, b2 = template.template_matrices()
    x0 = lip_state(0.1, 0.5, template.com_height)
    for dt in (1e-3, 0.04, 0.7):
        ad, bd = discretize(a2, b2, dt)
        assert np.allclose(template.propagate_template(x0, 0.2, dt), ad @ x0 + bd[:, 0] * 0.2,
                           atol=1e-10)
        assert np.allclose(propagate_template(template, x0, [0.2], dt),
                           template.propagate_template(x0, 0.2, dt))


def test_propagation_composes():
    t = LipTemplate(4.0, 1.9)
    x0 = lip_state(0.0, 1.0, 1.9)
    once = t.propagate_template(x0, 0.1, 0.3)
    twice = t.propagate_template(t.propagate_template(x0, 0.1, 0.1), 0.1, 0.2)
    assert np.allclose(once, twice)
    assert once[IZ] == pytest.approx(1.9)


def test_rest_is_an_equilibrium(template):
    x = template.rest_state(0.12)
    assert np.allclose(template.propagate_template(x, 0.12, 1.0), x)


def test_bad_template_rejected():
    with pytest.raises(ValueError):
        LipTemplate(0.0, 1.0)


def test_capture_impulse_at_height_keeps_the_angular_momentum_about_the_ground(template):
    from asim_interface.template import capture_impulse_at_height, capture_impulse_limit
    j_lip = capture_impulse_limit(template, 0.5)
    h = template.com_height
    assert capture_impulse_at_height(template, 0.5, h) == pytest.approx(j_lip)
    above = capture_impulse_at_height(template, 0.5, 1.5 * h)
    assert above == pytest.approx(j_lip / 1.5) and above * 1.5 * h == pytest.approx(j_lip * h)
    with pytest.raises(ValueError):
        capture_impulse_at_height(template, 0.5, 0.0)


def test_capture_point_is_where_the_cop_brings_the_pendulum_to_rest(template):
    from asim_interface.template import capture_point
    start = lip_state(0.05, 0.6, template.com_height)
    xi = capture_point(template, start)
    assert xi == pytest.approx(0.05 + 0.6 / (template.mass * template.omega))
    rest = template.propagate_template(start, xi, 6.0)
    assert rest[IX] == pytest.approx(xi, abs=1e-4) and abs(rest[ILX]) < 1e-3
    # A CoP short of it leaves the pendulum moving on, faster and faster.
    short = template.propagate_template(start, xi - 0.05, 6.0)
    assert short[IX] > xi + 1.0 and short[ILX] > start[ILX]


def test_flywheel_torque_propagates_exactly(template):
    # The LIP with a flywheel: B2 gains the flywheel's column, and propagation with a torque
    # held over dt is the exact zero-order hold of both inputs.
    a2, b2 = template.template_matrices()
    b = np.column_stack([b2[:, 0], template.flywheel_input()])
    x0 = np.array([0.05, template.com_height, 0.3, -0.2, 0.0])
    for dt in (1e-3, 0.05, 0.4):
        ad, bd = discretize(a2, b, dt)
        expected = ad @ x0 + bd @ np.array([0.02, 1.5])
        assert np.allclose(template.propagate_template(x0, 0.02, dt, flywheel_torque=1.5), expected,
                           atol=1e-10)
    # The flywheel leaves the ground moment about the foot unchanged: k_dot + h l_x_dot.
    fw = template.flywheel_input()
    assert fw[2] + template.com_height * fw[3] == pytest.approx(0.0)
