"""The certificate's restart bookkeeping: the anchor's reports of uncertified steps and the sim's of
steps taken without their answer, and the rules of the graph's certificate (CertificateMonitor)."""
import numpy as np
import pytest

from asim_interface.certificate import CertificateMonitor, CertifiedBound, UncertifiedSteps
from asim_interface.design import design_from_parameters
from asim_ros.config import yaml_parameters

MS = 1_000_000


def test_an_unrealised_step_restarts_at_the_first_later_certificate():
    steps = UncertifiedSteps()
    steps.report(5 * MS)
    assert not steps.restart_due(5 * MS)     # the report came before its own state's certificate
    assert steps.restart_due(6 * MS)         # the state the uncertified step led to
    assert not steps.restart_due(7 * MS)     # once per report


def test_a_late_report_restarts_the_next_certificate():
    steps = UncertifiedSteps()
    assert not steps.restart_due(6 * MS)
    steps.report(5 * MS)                     # arrived after the certificate of 6 ms
    assert steps.restart_due(7 * MS)
    assert not steps.restart_due(8 * MS)


def test_reports_of_later_states_stay_pending():
    steps = UncertifiedSteps()
    for t in (5, 6, 9):
        steps.report(t * MS)
    assert steps.restart_due(7 * MS)         # 5 and 6 consumed together
    assert not steps.restart_due(9 * MS)
    assert steps.restart_due(10 * MS)
    assert steps.pending == []


def test_each_report_restarts_with_its_reason():
    steps = UncertifiedSteps()
    steps.report(5 * MS)
    assert steps.restart_due(6 * MS) == 'contact'
    steps.report(6 * MS, 'late torque')
    assert steps.restart_due(7 * MS) == 'late torque'
    # Two causes for one restart: the latest state's names it.
    steps.report(7 * MS, 'late torque')
    steps.report(8 * MS)
    assert steps.restart_due(9 * MS) == 'contact'
    assert steps.restart_due(10 * MS) == ''
    with pytest.raises(ValueError, match='unknown restart reason'):
        steps.report(11 * MS, 'late')
    assert steps.pending == []


def test_a_run_restarts_every_certificate_until_it_is_over():
    steps = UncertifiedSteps()
    assert steps.begin_run(5 * MS, 'late torque')
    assert not steps.restart_due(5 * MS)
    assert all(steps.restart_due(t * MS) == 'late torque' for t in (6, 7, 8))
    assert not steps.begin_run(7 * MS, 'late torque')      # zeros, then a held answer: the same run
    steps.end_run(10 * MS, 'late torque')                  # the step from 10 ms had its answer
    assert steps.restart_due(10 * MS) == 'late torque'     # that of the step from 9 ms
    assert not steps.restart_due(11 * MS)
    assert steps.pending == []


def test_a_run_over_before_its_certificates_restarts_once():
    steps = UncertifiedSteps()
    steps.begin_run(5 * MS, 'late torque')
    steps.end_run(8 * MS, 'late torque')
    steps.report(12 * MS)
    assert steps.restart_due(9 * MS) == 'late torque'      # the steps from 5, 6 and 7 ms
    assert not steps.restart_due(10 * MS)
    assert steps.restart_due(13 * MS) == 'contact'
    # A run that ends at once (the next step had its answer) is that one step.
    steps.begin_run(20 * MS, 'late torque')
    steps.end_run(21 * MS, 'late torque')
    assert not steps.restart_due(20 * MS)
    assert steps.restart_due(21 * MS) == 'late torque'
    assert steps.pending == []


def test_the_end_of_a_run_not_seen_beginning_restarts_the_next_certificate():
    steps = UncertifiedSteps()
    steps.end_run(8 * MS, 'late torque')
    assert steps.restart_due(8 * MS) == 'late torque'
    assert steps.pending == []


def test_a_flood_of_reports_keeps_a_restart_pending():
    steps = UncertifiedSteps()
    for t in range(1000, 1000 + 2 * UncertifiedSteps.MAX_PENDING):
        steps.report(t * MS)
    assert len(steps.pending) <= UncertifiedSteps.MAX_PENDING
    assert steps.restart_due(10_000 * MS)
    assert not steps.restart_due(10_001 * MS)
    # ... and an open run stays open.
    steps.begin_run(20_000 * MS, 'late torque')
    for t in range(1000, 1000 + 2 * UncertifiedSteps.MAX_PENDING):
        steps.report(t * MS)
    assert steps.run_open and steps.restart_due(30_000 * MS) and steps.restart_due(30_001 * MS)


def test_a_contact_restart_starts_the_bound_at_the_current_v(template):
    params = yaml_parameters('interface')
    bound = CertifiedBound(design_from_parameters(template, params), params['certificate_tolerance'],
                           params['certificate_floor'])
    x_lip = np.array([0.0, template.com_height, 0.0, 0.0, 0.0])
    first = bound.update(0.0, x_lip + [0.05, 0, 0, 0, 0], x_lip)
    later = bound.update(0.5, x_lip + [0.10, 0, 0, 0, 0], x_lip, 'contact')
    assert first.reason == 'start' and later.reason == 'contact'
    assert later.start_time == 0.5 and later.bound == pytest.approx(later.v)
    with pytest.raises(ValueError, match='unknown restart reason'):
        bound.update(0.6, x_lip, x_lip, 'anchor')


# --- CertificateMonitor: the rules the interface node certifies its commands by -------------
@pytest.fixture
def monitor(template, contact):
    params = yaml_parameters('interface')
    return CertificateMonitor(design_from_parameters(template, params), contact,
                              tolerance=params['certificate_tolerance'], floor=params['certificate_floor'],
                              contact_tolerance=params['contact_tolerance'])


@pytest.fixture
def at_rest(template):
    """(x_task, x_lip, u_task) of the robot standing on the template: nothing to restart for."""
    x = np.array([0.0, template.com_height, 0.0, 0.0, 0.0])
    return x, x.copy(), np.zeros(3)


BRAKING_BEYOND_FRICTION = np.array([0.0, -50.0, 0.0])   # l_x_dot far past mu * weight


def certify(monitor, t_ms, state, *, stale=False, plan_ms=0, reset=False, u_task=None):
    x_task, x_lip, u = state
    return monitor.certify(t_ms * MS, x_task, x_lip, u if u_task is None else u_task, stale, plan_ms * MS, reset)


def test_the_first_certificate_starts_the_bound_whatever_came_before(monitor, at_rest):
    monitor.anchor_report(1 * MS, certified=False)
    assert monitor.late_torque(2 * MS, late=True)
    monitor.late_torque(5 * MS, late=False)       # the steps from 2, 3 and 4 ms were late
    assert certify(monitor, 5, at_rest).reason == 'start'
    # What was reported before the bound started does not restart it later ...
    assert certify(monitor, 6, at_rest).start_time == 0.005
    # ... but a step reported since does, at the next state.
    monitor.anchor_report(6 * MS, certified=False)
    value = certify(monitor, 7, at_rest)
    assert (value.reason, value.start_time) == ('contact', 0.007)


def test_a_push_restarts_every_certificate_of_the_steps_it_acts_over(monitor, at_rest):
    certify(monitor, 1, at_rest)
    monitor.push(10 * MS, 0.005, now_ns=1 * MS)
    reasons = [certify(monitor, t, at_rest).reason for t in range(10, 17)]
    assert reasons == ['start'] + ['push'] * 5 + ['push']   # 11..15 restart; 16 keeps the bound of 15
    assert certify(monitor, 16, at_rest).start_time == 0.015
    for bad in (float('nan'), float('inf'), 0.0, -0.1):
        with pytest.raises(ValueError, match='positive'):
            monitor.push(20 * MS, bad, now_ns=16 * MS)
    assert monitor.pushes == [(10 * MS, 15 * MS)]          # a rejected push changes nothing


def test_a_reset_plan_restarts_once_and_a_stale_plan_every_step(monitor, at_rest):
    certify(monitor, 1, at_rest, plan_ms=0)
    assert certify(monitor, 2, at_rest, plan_ms=2, reset=True).reason == 'reset'
    assert certify(monitor, 3, at_rest, plan_ms=2, reset=True).start_time == 0.002
    for t in (4, 5):
        value = certify(monitor, t, at_rest, plan_ms=2, stale=True)
        assert (value.reason, value.start_time) == ('stale plan', t / 1000)


def test_without_anchor_reports_a_command_outside_the_cwc_restarts_and_with_them_the_reports_decide(
        monitor, at_rest):
    certify(monitor, 1, at_rest)
    assert certify(monitor, 2, at_rest).start_time == 0.001
    assert certify(monitor, 3, at_rest, u_task=BRAKING_BEYOND_FRICTION).reason == 'contact'
    # The contact-consistent anchor certifies by its decay stage what lies outside the cone.
    assert not monitor.anchor_report(3 * MS, certified=True)
    assert certify(monitor, 4, at_rest, u_task=BRAKING_BEYOND_FRICTION).start_time == 0.003
    assert monitor.anchor_report(4 * MS, certified=False)
    assert certify(monitor, 5, at_rest).start_time == 0.005


def test_a_run_of_late_torque_restarts_until_the_sim_answers_again(monitor, at_rest):
    certify(monitor, 1, at_rest)
    assert monitor.late_torque(2 * MS, late=True)
    assert not monitor.late_torque(3 * MS, late=True)         # the same run goes on
    reasons = [certify(monitor, t, at_rest).reason for t in (2, 3, 4)]
    assert reasons == ['start', 'late torque', 'late torque']
    monitor.late_torque(5 * MS, late=False)
    assert certify(monitor, 5, at_rest).start_time == 0.005   # the step from 4 ms was late
    assert certify(monitor, 6, at_rest).start_time == 0.005
    with pytest.raises(ValueError, match='negative'):
        monitor.late_torque(-1, late=True)
