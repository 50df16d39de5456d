"""The certificate's restart bookkeeping: the anchor's reports of uncertified steps and the sim's of
steps taken without their answer."""
import numpy as np
import pytest

from asim_interface.certificate import CertifiedBound, UncertifiedSteps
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
