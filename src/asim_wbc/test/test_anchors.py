"""The anchor layer chosen by the wbc parameters, built one way for the node and the loop."""
import numpy as np
import pytest

from asim_description import robot
from asim_interface.design import design_from_parameters
from asim_interface.robot_models import template_and_contact
from asim_ros.config import yaml_parameters
from asim_wbc.anchors import (ANCHORS, STAGES, check_anchor, contact_consistent_anchor, count,
                              stage_counts)
from asim_wbc.contact_consistent import ContactConsistentAnchor


@pytest.fixture(scope='module')
def design():
    template, _ = template_and_contact(yaml_parameters('wbc')['friction'])
    return design_from_parameters(template, yaml_parameters('wbc'))


def test_the_wbc_reads_the_interface_design(design):
    # The wbc gets the interface's design file: the anchor realises the same u_task.
    template, _ = template_and_contact(yaml_parameters('interface')['friction'])
    np.testing.assert_array_equal(design.K, design_from_parameters(template, yaml_parameters('interface')).K)


def test_the_contact_has_the_wbc_friction_and_the_yaml_margins(design):
    params = yaml_parameters('wbc', ['all.friction=0.35', 'wbc.anchor_cop_margin=0.03'])
    anchor = contact_consistent_anchor(params, design)
    assert isinstance(anchor, ContactConsistentAnchor)
    _, robot_contact = template_and_contact(mu=0.35)
    assert anchor.contact == robot_contact
    assert anchor.limits.x_heel == pytest.approx(robot_contact.x_heel + 0.03)
    assert anchor.max_template_change == params['anchor_max_template_change'] == 0.0
    assert anchor.solver == params['anchor_solver']


def test_a_margin_the_sole_cannot_take_is_refused(design):
    with pytest.raises(ValueError, match='cop_margin'):
        contact_consistent_anchor(yaml_parameters('wbc', ['wbc.anchor_cop_margin=5.0']), design)


def test_the_anchor_names_are_checked():
    assert yaml_parameters('wbc')['anchor'] in ANCHORS
    for name in ANCHORS:
        assert check_anchor(name) == name
    with pytest.raises(ValueError, match='unconstrained, contact_consistent'):
        check_anchor('contact-consistent')


def test_every_stage_is_counted(design):
    anchor = contact_consistent_anchor(yaml_parameters('wbc'), design)
    counts = stage_counts()
    assert set(counts) == {f'anchor_{s}' for s in STAGES} and not any(counts.values())
    q, v = np.array(robot.NOMINAL_POSTURE), np.zeros(4)
    x_task = anchor.fl.centroidal.task_state(q, v)
    x_lip = np.array([x_task[0], x_task[1], 0.0, 0.0, 0.0])
    result = anchor.compute(q, v, x_lip, float(x_task[0]))      # standing still: realised exactly
    first = 'decay' if yaml_parameters('wbc')['anchor_realisation'] == 'decay' else 'exact'
    assert result.stage == first and result.exact and result.certified
    count(counts, result)
    assert counts[f'anchor_{result.stage}'] == 1 and sum(counts.values()) == 1
