"""Shared fixtures of the MPC tests: the balancer's template, design and contact model."""
import pytest

from asim_interface.design import design_from_parameters
from asim_interface.robot_models import template_and_contact
from asim_ros.config import yaml_parameters


@pytest.fixture(scope='module')
def models():
    return template_and_contact(yaml_parameters('mpc')['friction'])


@pytest.fixture(scope='module')
def template(models):
    return models[0]


@pytest.fixture(scope='module')
def contact(models):
    return models[1]


@pytest.fixture(scope='module')
def design(template):
    return design_from_parameters(template, yaml_parameters('mpc'))
