"""Shared fixtures of the interface tests: the balancer's numbers, read from its model."""
import pytest

from asim_interface.robot_models import template_and_contact
from asim_ros.config import yaml_parameters

# Figures that tests show in the terminal summary even when they pass (name -> text).
FIGURES = pytest.StashKey[dict]()


@pytest.fixture
def report_figure(request):
    """report_figure(name, text): print a figure in this package's section of the summary."""
    return request.config.stash.setdefault(FIGURES, {}).__setitem__


@pytest.fixture(scope='module')
def models():
    return template_and_contact(yaml_parameters('interface')['friction'])


@pytest.fixture(scope='module')
def template(models):
    return models[0]


@pytest.fixture(scope='module')
def contact(models):
    return models[1]


def pytest_terminal_summary(terminalreporter, config):
    figures = config.stash.get(FIGURES, {})
    if figures:
        terminalreporter.section('asim_interface figures')
        for name, text in figures.items():
            terminalreporter.write_line(f'{name}: {text}')
