"""Contact wrench, the CWC and its two linear inner approximations."""
from dataclasses import replace

import numpy as np
import pytest

from asim_interface import cwc
from asim_interface.template import STATE_DIM

GRAVITY = np.array([0.0, -9.81])


def cross(r, f):
    """Planar cross product (r x f)_y = r_z f_x - r_x f_z."""
    return r[1] * f[0] - r[0] * f[1]


def test_contact_wrench_is_newton_euler_of_point_masses(contact):
    """Moving point masses plus the fixed foot: the ground wrench at O from first principles."""
    rng = np.random.default_rng(3)
    n = 4
    masses = np.full(n, contact.moving_mass / n)
    for _ in range(20):
        pos = rng.uniform([-0.4, 0.2], [0.4, 3.0], size=(n, 2))
        vel = rng.normal(size=(n, 2))
        acc = rng.normal(size=(n, 2))
        com = masses @ pos / masses.sum()
        com_vel = masses @ vel / masses.sum()
        ldot = masses @ acc
        # k about the CoM: sum (r_i - p) x m_i v_i; its rate (the p_dot x m v terms cancel).
        kdot = sum(cross(pos[i] - com, masses[i] * acc[i]) +
                   cross(vel[i] - com_vel, masses[i] * vel[i]) for i in range(n))
        # Ground force: total momentum rate minus gravity on every body (fixed ones included).
        force = ldot - contact.total_mass * GRAVITY
        # Moment at O: rate of angular momentum about O minus moments of gravity about O.
        moment = sum(cross(pos[i], masses[i] * (acc[i] - GRAVITY)) +
                     cross(vel[i], masses[i] * vel[i]) for i in range(n))
        moment -= cross([contact.fixed_com_x, 0.05], contact.fixed_mass * GRAVITY)
        f_x, f_z, n_o = cwc.contact_wrench(com, ldot, kdot, contact)
        assert np.allclose([f_x, f_z, n_o], [force[0], force[1], moment], atol=1e-9)


def test_static_cop_is_under_the_total_com():
    params = cwc.ContactParams(mu=0.2, x_heel=-0.5, x_toe=0.5, f_min=1.0, ldot_max=8.0,
                               moving_mass=4.0, fixed_mass=1.0, fixed_com_x=0.2)
    w = cwc.contact_wrench((0.1, 1.9), (0.0, 0.0), 0.0, params)
    assert cwc.centre_of_pressure(w) == pytest.approx((4.0 * 0.1 + 1.0 * 0.2) / 5.0)
    assert w[1] == pytest.approx(5.0 * 9.81)


def test_wrench_rows_match_their_definition(contact):
    a_w, b_w = cwc.wrench_rows(contact)
    assert a_w.shape == (5, 3) and len(cwc.WRENCH_ROW_NAMES) == 5
    rng = np.random.default_rng(4)
    for _ in range(500):
        w = np.array([rng.uniform(-15, 15), rng.uniform(-5, 60), rng.uniform(-30, 30)])
        inside = (w[1] >= contact.f_min and abs(w[0]) <= contact.mu * w[1]
                  and contact.x_heel <= cwc.centre_of_pressure(w) <= contact.x_toe)
        assert bool(np.all(a_w @ w <= b_w)) == inside
    # Built once per contact and shared by every caller, so nobody may change them; a contact
    # with other numbers gets rows of its own.
    assert cwc.wrench_rows(contact)[0] is a_w
    with pytest.raises(ValueError):
        a_w[0, 0] = 1.0
    steeper = replace(contact, mu=2.0 * contact.mu)
    assert cwc.wrench_rows(steeper)[0][1, 1] == -2.0 * contact.mu


def test_momentum_rate_rows_are_exact(contact):
    rng = np.random.default_rng(5)
    for _ in range(200):
        p = rng.uniform([-0.5, 1.7], [0.5, 2.1])
        u = rng.uniform([-10, -10, -10], [10, 10, 10])
        a_u, b_u = cwc.momentum_rate_rows(p, contact)
        assert np.allclose(b_u - a_u @ u, cwc.exact_cwc_margin(p, u[1:], u[0], contact))


def _samples(rng, n, contact, height):
    """z = [x_task; u_task] with l_dot in the box, CoM and k_dot over a generous range."""
    z = np.zeros((n, STATE_DIM + 3))
    z[:, cwc.ZX] = rng.uniform(-0.6, 0.6, n)
    z[:, cwc.ZZ] = height + rng.uniform(-0.25, 0.25, n)
    z[:, 2:5] = rng.normal(size=(n, 3))              # k, l: not used by the CWC
    z[:, cwc.ZKDOT] = rng.uniform(-20.0, 20.0, n)
    z[:, cwc.ZLXDOT] = rng.uniform(-1.0, 1.0, n) * contact.ldot_max
    z[:, cwc.ZLZDOT] = rng.uniform(-1.0, 1.0, n) * contact.lz_box
    return z


def _exact_ok(z, contact, tol=1e-9):
    return np.array([cwc.satisfies_exact_cwc(r[[cwc.ZX, cwc.ZZ]], r[[cwc.ZLXDOT, cwc.ZLZDOT]],
                                             r[cwc.ZKDOT], contact, tol) for r in z])


def _push_to_boundary(z, g_mat, h_vec, rng):
    """Move each admitted sample along a random direction onto the boundary of G z <= h."""
    out = []
    for row in z:
        d = rng.normal(size=row.size)
        d[2:5] = 0.0
        slope = g_mat @ d
        room = h_vec - g_mat @ row
        t = np.min(room[slope > 0] / slope[slope > 0]) if np.any(slope > 0) else 0.0
        out.append(row + t * d)
    return np.array(out)


@pytest.mark.parametrize('method', cwc.CWC_METHODS)
def test_linear_cwc_is_an_inner_approximation(method, contact, template):
    rng = np.random.default_rng(6)
    g_mat, h_vec = cwc.linear_cwc(contact, method, template.com_height)
    z = _samples(rng, 4000, contact, template.com_height)
    admitted = z[np.all(z @ g_mat.T <= h_vec, axis=1)]
    assert len(admitted) > 100
    assert np.all(_exact_ok(admitted, contact))
    # The hardest points: exactly on the boundary of the linear set.
    boundary = _push_to_boundary(admitted[:1500], g_mat, h_vec, rng)
    assert np.all(np.max(boundary @ g_mat.T - h_vec, axis=1) <= 1e-9)
    assert np.all(_exact_ok(boundary, contact, tol=1e-7))


def test_tight_admits_more_than_vertex(contact, template, report_figure):
    rng = np.random.default_rng(7)
    z = _samples(rng, 6000, contact, template.com_height)
    feasible = z[_exact_ok(z, contact)]
    fractions = {}
    for method in cwc.CWC_METHODS:
        g_mat, h_vec = cwc.linear_cwc(contact, method, template.com_height)
        fractions[method] = float(np.mean(np.all(feasible @ g_mat.T <= h_vec, axis=1)))
    text = (f"tight {fractions['tight']:.3f}, vertex {fractions['vertex']:.3f} "
            f"(of {len(feasible)} samples, |l_dot| <= {contact.ldot_max:.2f} N)")
    report_figure('CWC admitted fraction of exactly feasible samples', text)
    print(text)
    assert fractions['tight'] > fractions['vertex'] + 0.2


def test_linear_cwc_rows_at_rest(contact, template):
    # Standing still over the sole centre is admitted by both versions.
    z = np.zeros(STATE_DIM + 3)
    z[cwc.ZZ] = template.com_height
    for method in cwc.CWC_METHODS:
        assert np.all(cwc.linear_cwc_margin(z, contact, method, template.com_height) > 0.0)


def test_linear_cwc_arguments_checked(contact):
    with pytest.raises(ValueError):
        cwc.linear_cwc(contact, 'nope', 1.9)
    with pytest.raises(ValueError):
        cwc.linear_cwc(contact, 'tight')
    with pytest.raises(ValueError):
        cwc.ContactParams(mu=0.2, x_heel=0.5, x_toe=-0.5, f_min=1.0, ldot_max=8.0,
                          moving_mass=4.0, fixed_mass=0.4)


def test_default_contact_params(contact):
    assert contact.ldot_max == pytest.approx(contact.mu * contact.total_weight)
    assert contact.total_mass == pytest.approx(4.4)
    assert contact.lz_box == contact.ldot_max
