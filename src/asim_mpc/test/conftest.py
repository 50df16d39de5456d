"""Shared fixtures of the MPC tests: the balancer's template, design and contact model."""
import pytest

from asim_interface.design import design_interface, verify_design
from asim_interface.robot_models import template_and_contact


@pytest.fixture(scope='module')
def models():
    return template_and_contact()


@pytest.fixture(scope='module')
def template(models):
    return models[0]


@pytest.fixture(scope='module')
def contact(models):
    return models[1]


@pytest.fixture(scope='module')
def design(template):
    d = design_interface(template)
    verify_design(d)
    return d
