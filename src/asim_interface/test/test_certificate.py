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


def test_a_flood_of_reports_keeps_a_restart_pending():
    steps = UncertifiedSteps()
    for t in range(1000, 1000 + 2 * UncertifiedSteps.MAX_PENDING):
        steps.report(t * MS)
    assert len(steps.pending) <= UncertifiedSteps.MAX_PENDING
    assert steps.restart_due(10_000 * MS)
    assert not steps.restart_due(10_001 * MS)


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
