"""Contact-consistent anchor layer: exact feedback linearization when the contact and the torque
limits allow it, the CWC and the limits always met, the template input moved only when needed
and then as little as possible, and an honest report of what was realised; with the decay
realisation, the simulation function decays at the design's rate on every answer it certifies."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from asim_interface import cwc
from asim_interface.design import design_from_parameters
from asim_interface.robot_models import template_and_contact
from asim_ros.config import yaml_parameters
from asim_interface.template import IX, IZ, capture_point
from asim_description import robot
from asim_wbc.contact_consistent import STAGES, AnchorResult, ContactConsistentAnchor
from asim_wbc.feedback_linearization import FeedbackLinearization

NOMINAL = np.array(robot.NOMINAL_POSTURE)
WBC = yaml_parameters('wbc')
TORQUE_LIMIT = WBC['torque_limit']    # the robot's (config/robot.yaml)
RNG_SEED = 20261216
# The template CoP may move anywhere on the sole in one answer: the template stage is tested.
ANY_CHANGE = 1.0


@pytest.fixture(scope='module')
def setup():
    template, contact = template_and_contact(WBC['friction'])
    design = design_from_parameters(template, yaml_parameters('interface'))
    anchor = ContactConsistentAnchor.from_parameters(WBC, design, contact, realisation='interface',
                                                     max_template_change=ANY_CHANGE)
    return template, contact, design, anchor


def _states(template, anchor, n, seed, spread=1.0):
    """Random joint states around the nominal posture with a template near the measured CoM."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = NOMINAL + rng.normal(0.0, 0.3 * spread, 4)
        v = rng.normal(0.0, 2.0 * spread, 4)
        x_task = anchor.fl.centroidal.task_state(q, v)
        x_lip = np.array([x_task[IX] + rng.normal(0.0, 0.05 * spread), template.com_height, 0.0,
                          x_task[3] + rng.normal(0.0, 0.5 * spread), 0.0])
        yield q, v, x_lip, float(rng.uniform(-0.4, 0.4))


def _realised(anchor, q, v, tau):
    """u_task of the fixed-foot model under tau (forward dynamics, the compensated damping)."""
    model = anchor.model
    data = model.createData()
    qdd = pin.aba(model, data, q, v, tau - anchor.fl.joint_damping * v)
    anchor.fl.centroidal.task_state(q, v)
    x_task, A, a = anchor.fl.centroidal.maps(q, v)
    return A @ qdd + a, x_task


def _feasible(anchor, q, v, u):
    """Independent check: is there a torque within the limits that realises u exactly, with u
    inside the anchor's (margined) CWC? The exact torques form a line tau0 + M n s."""
    model = anchor.model
    data = model.createData()
    anchor.fl.centroidal.task_state(q, v)
    x_task, A, a = anchor.fl.centroidal.maps(q, v)
    a_u, b_u = cwc.momentum_rate_rows(x_task[[IX, IZ]], anchor.limits)
    if np.any(a_u @ u > b_u + 1e-9):
        return False
    qdd0 = np.linalg.lstsq(A, u - a, rcond=None)[0]
    null = np.linalg.svd(A)[2][-1]
    tau0 = pin.rnea(model, data, q, v, qdd0) + anchor.fl.joint_damping * v
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    direction = mass @ null
    lo, hi = -np.inf, np.inf
    for t0, d in zip(tau0, direction):
        if abs(d) < 1e-12:
            if abs(t0) > TORQUE_LIMIT + 1e-9:
                return False
            continue
        ends = sorted(((-TORQUE_LIMIT - t0) / d, (TORQUE_LIMIT - t0) / d))
        lo, hi = max(lo, ends[0]), min(hi, ends[1])
    return lo <= hi + 1e-9


def test_exact_stage_is_the_feedback_linearization(setup):
    template, contact, design, anchor = setup
    fl = FeedbackLinearization.from_parameters(WBC)
    exact = 0
    for q, v, x_lip, u_lip in _states(template, anchor, 200, RNG_SEED, spread=0.3):
        res = anchor.compute(q, v, x_lip, u_lip)
        if res.stage != 'exact':
            continue
        exact += 1
        u_plan = design.u_task(anchor.fl.centroidal.task_state(q, v), x_lip, [u_lip])
        reference = fl.compute(q, v, u_plan)
        np.testing.assert_allclose(res.tau, reference.tau, atol=1e-9, rtol=0)
        realised, _ = _realised(anchor, q, v, res.tau)
        np.testing.assert_allclose(realised, u_plan, atol=1e-7, rtol=0)
        np.testing.assert_allclose(res.u_task, u_plan, atol=1e-7, rtol=0)
        assert res.u_lip_used == res.u_lip_plan == u_lip
        assert not res.template_changed and res.exact and res.restart_reason == ''
    assert exact > 100          # the calm states are mostly realisable as they are


def test_cwc_and_torque_limits_always_met(setup):
    template, contact, design, anchor = setup
    seen = set()
    for q, v, x_lip, u_lip in _states(template, anchor, 400, RNG_SEED + 1):
        res = anchor.compute(q, v, x_lip, u_lip)
        assert isinstance(res, AnchorResult) and res.stage in STAGES
        # Plain Python flags: the report's bool fields refuse numpy's.
        assert {type(res.exact), type(res.certified), type(res.template_changed), type(res.saturated)} == {bool}
        seen.add(res.stage)
        assert np.all(np.abs(res.tau) <= TORQUE_LIMIT)
        if res.stage == 'fallback':
            continue          # no torque within the limits keeps this state's rate in the cone
        realised, x_task = _realised(anchor, q, v, res.tau)
        np.testing.assert_allclose(realised, res.u_task, atol=1e-6, rtol=0)
        margin = cwc.exact_cwc_margin(x_task[[IX, IZ]], realised[1:], realised[0], anchor.limits)
        assert margin.min() > -1e-5, (res.stage, margin)
        # The reported margin (taken when asked for) is the whole sole's, at the answer's rate.
        np.testing.assert_allclose(res.cwc_margin, cwc.exact_cwc_margin(
            x_task[[IX, IZ]], res.u_task[1:], res.u_task[0], contact), atol=1e-12, rtol=0)
        if res.exact:
            np.testing.assert_allclose(realised, res.u_task_interface, atol=1e-5, rtol=0)
        # The interface output reported is the interface's for the template input used, so the
        # template driven by u_lip_used keeps the error dynamics e_dot = (A1 + B1 K) e.
        np.testing.assert_allclose(res.u_task_interface,
                                   design.u_task(x_task, x_lip, [res.u_lip_used]), atol=1e-9)
        assert contact.x_heel - 1e-9 <= res.u_lip_used <= contact.x_toe + 1e-9
    assert {'exact', 'template', 'relaxed'} <= seen


def test_template_changed_only_when_needed_and_minimal(setup):
    template, contact, design, anchor = setup
    changed = 0
    for q, v, x_lip, u_lip in _states(template, anchor, 300, RNG_SEED + 2, spread=0.6):
        res = anchor.compute(q, v, x_lip, u_lip)
        x_task = anchor.fl.centroidal.task_state(q, v)
        needed = not _feasible(anchor, q, v, design.u_task(x_task, x_lip, [u_lip]))
        damped = np.linalg.svd(anchor.fl.centroidal.maps(q, v)[1], compute_uv=False)[-1] < 0.15
        if not needed and not damped:
            assert res.stage == 'exact' and not res.template_changed
        if res.stage != 'template':
            continue
        assert needed
        changed += res.template_changed
        delta = res.u_lip_used - u_lip
        assert _feasible(anchor, q, v, res.u_task_interface)
        if abs(delta) > 1e-4:
            # A slightly smaller change would not do: the change is the least one.
            smaller = u_lip + delta * (1.0 - 1e-3)
            assert not _feasible(anchor, q, v, design.u_task(x_task, x_lip, [smaller]))
    assert changed > 10


def test_friction_bound_moves_the_template_cop(setup):
    # At rest, a template CoP far behind the CoM asks l_x_dot = m w^2 (x - u_lip) beyond
    # friction (mu * weight = 8.6 N): the template CoP moves just far enough forwards that the
    # friction row is met with equality, and the rest is realised exactly.
    template, contact, design, anchor = setup
    q, v = NOMINAL.copy(), np.zeros(4)
    x_lip = template.rest_state()
    u_lip = -0.48
    res = anchor.compute(q, v, x_lip, u_lip)
    asked = design.u_task(res.x_task, x_lip, [u_lip])[1]
    assert asked > anchor.limits.mu * anchor.limits.total_weight
    assert res.stage == 'template' and res.template_changed and res.exact
    assert res.u_lip_used > u_lip
    friction = res.cwc_margin[cwc.WRENCH_ROW_NAMES.index('friction_fwd')]
    assert abs(friction) < 1e-5
    np.testing.assert_allclose(res.u_task, res.u_task_interface, atol=1e-6)


def test_unrealisable_interface_is_flagged(setup):
    # Wherever no template CoP makes the interface's output realisable, the answer says so and
    # names the reason for the bound to restart.
    template, contact, design, anchor = setup
    for q, v, x_lip, u_lip in _states(template, anchor, 400, RNG_SEED + 3):
        res = anchor.compute(q, v, x_lip, u_lip)
        assert res.exact == (res.stage in ('exact', 'template'))
        assert res.restart_reason == ('' if res.exact else 'contact')


@pytest.mark.parametrize('solver', ['proxsuite', 'osqp'])
def test_solvers_agree(setup, solver):
    template, contact, design, anchor = setup
    other = ContactConsistentAnchor.from_parameters(WBC, design, contact, realisation='interface',
                                                    max_template_change=ANY_CHANGE, solver=solver)
    for q, v, x_lip, u_lip in _states(template, anchor, 60, RNG_SEED + 4):
        res, ref = other.compute(q, v, x_lip, u_lip), anchor.compute(q, v, x_lip, u_lip)
        assert res.stage == ref.stage
        assert abs(res.u_lip_used - ref.u_lip_used) < 1e-4
        np.testing.assert_allclose(res.u_task, ref.u_task, atol=1e-3)


def test_no_template_change_allowed(setup):
    # With no template change allowed the template input is the plan's, whatever the state.
    template, contact, design, anchor = setup
    fixed = ContactConsistentAnchor.from_parameters(WBC, design, contact, realisation='interface', max_template_change=0.0)
    for q, v, x_lip, u_lip in _states(template, anchor, 100, RNG_SEED + 5, spread=0.6):
        res = fixed.compute(q, v, x_lip, u_lip)
        assert res.u_lip_used == u_lip and not res.template_changed
        assert np.all(np.abs(res.tau) <= TORQUE_LIMIT)


def test_parameters_are_checked(setup):
    template, contact, design, _ = setup
    with pytest.raises(ValueError):
        ContactConsistentAnchor.from_parameters(WBC, design, contact, max_template_change=-0.1)
    with pytest.raises(ValueError):
        ContactConsistentAnchor.from_parameters(WBC, design, contact, cop_margin=contact.half_length)
    with pytest.raises(ValueError):
        ContactConsistentAnchor.from_parameters(WBC, design, contact, friction_margin=1.0)
    with pytest.raises(ValueError):
        ContactConsistentAnchor.from_parameters(WBC, design, contact, solver='none')
    with pytest.raises(ValueError):
        ContactConsistentAnchor.from_parameters(WBC, design, contact, realisation='none')
    with pytest.raises(ValueError):
        ContactConsistentAnchor.from_parameters(WBC, design, contact, release='always')


def test_flywheel_template_realises_more_and_stays_honest(setup):
    # A template flywheel adds a second template input: the interface's output for the torque
    # used is realised exactly, the torque keeps its limits, and more states are answered
    # exactly than with the template CoP alone.
    template, contact, design, anchor = setup
    limit, k_max = 10.0, 2.0
    plain = ContactConsistentAnchor.from_parameters(WBC, design, contact, realisation='interface', template=template,
                                                    max_template_change=0.0, flywheel_torque_limit=0.0)
    flywheel = ContactConsistentAnchor.from_parameters(WBC, design, contact, realisation='interface', template=template,
                                                       max_template_change=0.0,
                                                       flywheel_torque_limit=limit,
                                                       flywheel_momentum_limit=k_max,
                                                       flywheel_return_rate=2.0)
    from asim_interface.design import flywheel_column
    r_fw = flywheel_column(template)
    exact = {'plain': 0, 'flywheel': 0}
    for q, v, x_lip, u_lip in _states(template, anchor, 300, RNG_SEED + 6, spread=0.8):
        x_lip = x_lip.copy()
        x_lip[2] = np.random.default_rng(abs(hash(u_lip)) % 2**32).uniform(-3.0, 3.0)
        res = flywheel.compute(q, v, x_lip, u_lip)
        exact['plain'] += plain.compute(q, v, x_lip, u_lip).exact
        exact['flywheel'] += res.exact
        assert res.flywheel_plan == pytest.approx(np.clip(-2.0 * x_lip[2], -limit, limit))
        assert abs(res.flywheel_used) <= limit + 1e-9
        if abs(x_lip[2]) >= k_max:          # beyond the momentum limit only returning
            assert res.flywheel_used * np.sign(x_lip[2]) <= 1e-9
        assert res.u_lip_used == u_lip      # no CoP change allowed here
        x_task = flywheel.fl.centroidal.task_state(q, v)
        np.testing.assert_allclose(res.u_task_interface,
                                   design.u_task(x_task, x_lip, [u_lip]) + r_fw * res.flywheel_used,
                                   atol=1e-9)
        if res.exact and res.stage != 'fallback':
            realised, _ = _realised(flywheel, q, v, res.tau)
            np.testing.assert_allclose(realised, res.u_task_interface, atol=1e-5, rtol=0)
        assert res.template_changed == (res.flywheel_used != res.flywheel_plan)
    assert exact['flywheel'] > exact['plain']


def test_momentum_cap_returns_stored_angular_momentum(setup):
    # Beyond the cap the realised k_dot returns k (sign(k) k_dot <= rate (cap - |k|)); with a
    # template flywheel that is done by the template's input, so the interface stays realised.
    template, contact, design, anchor = setup
    cap, rate = 0.5, 4.0
    capped = ContactConsistentAnchor.from_parameters(
        WBC, design, contact, realisation='interface', template=template, max_template_change=0.0,
        flywheel_torque_limit=20.0, flywheel_momentum_limit=5.0, flywheel_return_rate=0.0,
        momentum_cap=cap, momentum_cap_rate=rate)
    beyond = 0
    for q, v, x_lip, u_lip in _states(template, anchor, 300, RNG_SEED + 7, spread=0.8):
        res = capped.compute(q, v, x_lip, u_lip)
        k = res.x_task[2]
        if res.stage in ('exact', 'template') and abs(k) > cap:
            beyond += 1
            assert np.sign(k) * res.u_task[0] <= rate * (cap - abs(k)) + 1e-6
            realised, _ = _realised(capped, q, v, res.tau)
            np.testing.assert_allclose(realised, res.u_task_interface, atol=1e-5, rtol=0)
    assert beyond > 20


@pytest.fixture(scope='module')
def decay_anchor(setup):
    template, contact, design, _ = setup
    return ContactConsistentAnchor.from_parameters(WBC, design, contact, realisation='decay')


def _error_rate(design, x_task, x_lip, u_lip, u_task):
    """(V^2, d(V^2)/dt) of the task model driven by u_task and the template by u_lip."""
    x_task, x_lip = np.asarray(x_task, float), np.asarray(x_lip, float)
    e = design.error(x_task, x_lip)
    e_dot = (design.A1 @ x_task + design.B1 @ u_task
             - design.P @ (design.A2 @ x_lip + design.B2 @ np.atleast_1d(u_lip)))
    return e @ design.M @ e, 2.0 * e @ design.M @ e_dot


def test_decay_stage_keeps_the_simulation_function_decaying(setup, decay_anchor):
    # Whatever the decay stage trades away of u_task, the rate the model realises under its torque
    # makes V^2 = e^T M e decay at least at 2 lam: the certificate holds without the interface
    # realised exactly. Computed here from the task and template models, not from the anchor's
    # own row.
    template, contact, design, _ = setup
    stages, departed = set(), 0
    for q, v, x_lip, u_lip in _states(template, decay_anchor, 300, RNG_SEED + 8):
        res = decay_anchor.compute(q, v, x_lip, u_lip)
        stages.add(res.stage)
        assert res.stage in ('decay', 'relaxed', 'fallback')
        assert res.certified == (res.stage == 'decay')
        assert res.restart_reason == ('' if res.certified else 'contact')
        assert np.all(np.abs(res.tau) <= TORQUE_LIMIT)
        if res.stage == 'fallback':
            continue
        realised, x_task = _realised(decay_anchor, q, v, res.tau)
        margin = cwc.exact_cwc_margin(x_task[[IX, IZ]], realised[1:], realised[0], decay_anchor.limits)
        assert margin.min() > -1e-5, (res.stage, margin)
        if not res.certified:
            continue
        v2, rate = _error_rate(design, x_task, x_lip, u_lip, realised)
        assert rate <= -2.0 * design.lam * v2 + 1e-6 * max(1.0, v2), (rate, v2)
        departed += np.linalg.norm(realised - res.u_task_interface) > 1e-3
    assert {'decay', 'relaxed'} <= stages
    assert departed > 100       # it does leave the interface's u_task, and keeps the decay


def test_decay_stage_certifies_the_calm_states(setup, decay_anchor):
    # Near the nominal posture every answer keeps the certificate.
    template, contact, design, _ = setup
    for q, v, x_lip, u_lip in _states(template, decay_anchor, 200, RNG_SEED + 10, spread=0.3):
        res = decay_anchor.compute(q, v, x_lip, u_lip)
        assert res.stage == 'decay' and res.certified, res.stage


def test_compromise_weights_price_what_the_torque_leaves(setup, decay_anchor):
    # With l_z_dot priced lower, the compromise leaves more of l_z_dot and less of k_dot and l_x_dot.
    # On a state where both anchors answer from the same stage the feasible sets are the same, so
    # each answer costs no more than the other's under its own prices (posture term included).
    template, contact, design, _ = setup
    weights = np.array([1.0, 1.0, 0.01])
    cheap = ContactConsistentAnchor.from_parameters(WBC, design, contact, realisation='decay',
                                                    compromise_weights=weights)
    np.testing.assert_array_equal(decay_anchor.compromise_weights, WBC['anchor_compromise_weights'])
    w = WBC['saturation_posture_weight']

    def cost(res, prices, p):
        sigma = res.u_task - res.u_task_interface
        return sigma @ (prices * sigma) + w * np.sum((res.q_ddot - p) ** 2)

    compared = moved = 0
    for q, v, x_lip, u_lip in _states(template, cheap, 300, RNG_SEED + 12):
        res, other = cheap.compute(q, v, x_lip, u_lip), decay_anchor.compute(q, v, x_lip, u_lip)
        assert np.all(np.abs(res.tau) <= TORQUE_LIMIT)
        if res.stage != other.stage or res.stage not in ('decay', 'relaxed'):
            continue
        compared += 1
        p = cheap.fl.posture_acceleration(q, v)
        ones = np.ones(3)
        assert cost(res, weights, p) <= cost(other, weights, p) * (1 + 1e-6) + 1e-9
        assert cost(other, ones, p) <= cost(res, ones, p) * (1 + 1e-6) + 1e-9
        left, left_other = res.u_task - res.u_task_interface, other.u_task - other.u_task_interface
        if np.linalg.norm(left - left_other) > 1e-3:
            moved += 1
            assert abs(left[2]) >= abs(left_other[2]) - 1e-6
    assert compared > 200 and moved > 100, (compared, moved)
    for bad in ([1.0, 1.0], [1.0, 0.0, 1.0], [1.0, np.nan, 1.0]):
        with pytest.raises(ValueError):
            ContactConsistentAnchor.from_parameters(WBC, design, contact, compromise_weights=bad)


def test_release_beyond_the_capture_point_is_the_plain_feedback_linearization(setup):
    # While the capture point is beyond the sole the step is the unconstrained anchor's (and not
    # certified); over the sole it is the same answer as without the release.
    template, contact, design, _ = setup
    released = ContactConsistentAnchor.from_parameters(WBC, design, contact, realisation='decay',
                                                       release='capture_point')
    kept = ContactConsistentAnchor.from_parameters(WBC, design, contact, realisation='decay',
                                                   release='none')
    fl = FeedbackLinearization.from_parameters(WBC)
    beyond = over = 0
    for q, v, x_lip, u_lip in _states(template, released, 200, RNG_SEED + 11):
        res = released.compute(q, v, x_lip, u_lip)
        x_task = released.fl.centroidal.task_state(q, v)
        if contact.x_heel <= capture_point(template, x_task) <= contact.x_toe:
            over += 1
            other = kept.compute(q, v, x_lip, u_lip)
            assert res.stage == other.stage != 'released'
            np.testing.assert_allclose(res.tau, other.tau, atol=1e-12, rtol=0)
            continue
        beyond += 1
        assert res.stage == 'released' and not res.certified and res.restart_reason == 'contact'
        u_plan = design.u_task(x_task, x_lip, [u_lip])
        plain = fl.compute(q, v, u_plan)
        np.testing.assert_allclose(res.tau, plain.tau, atol=1e-9, rtol=0)
        assert np.all(np.abs(res.tau) <= TORQUE_LIMIT)
        assert res.exact == (not np.any(plain.u_task_error))
        np.testing.assert_allclose(res.u_task_interface, u_plan, atol=1e-12, rtol=0)
        if res.exact:
            realised, _ = _realised(released, q, v, res.tau)
            np.testing.assert_allclose(realised, u_plan, atol=1e-6, rtol=0)
    assert beyond > 20 and over > 20
