"""The launcher's options and the parameter file it writes (asim_ros.launch), without starting
anything; tests/ starts the graph through scripts/run.sh."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from asim_ros.launch import Options, UsageError, overrides_yaml, parse, run_parameters, with_yaml_defaults


def test_the_defaults_are_the_documented_ones_from_the_yaml():
    o = with_yaml_defaults(parse([]))
    assert (o.framework, o.mode, o.duration, o.compose, o.record, o.markers) == \
        ('proposed', 'realtime', '0', 'control', True, True)


@pytest.mark.parametrize('argv, says', [
    (['--framework', 'hybrid'], "--framework must be proposed or standard, got 'hybrid'"),
    (['--mode', 'fast'], "--mode must be realtime or lockstep, got 'fast'"),
    (['--compose', 'all'], "--compose must be control or none, got 'all'"),
    (['--duration', '-1'], "--duration must be a non-negative number of seconds, got '-1'"),
    (['--duration', '1.'], "--duration must be a non-negative number of seconds, got '1.'"),
    (['--duration', 'nan'], "--duration must be a non-negative number of seconds, got 'nan'"),
    (['--duration'], '--duration needs a value'),
    (['--colour'], "unknown option '--colour'"),
])
def test_a_bad_option_is_refused_saying_why(argv, says):
    with pytest.raises(UsageError, match=says.replace('(', r'\(').replace(')', r'\)')):
        parse(argv)


def test_the_parameter_file_gives_each_node_the_run_and_the_overrides_win():
    o = parse(['--mode', 'lockstep', '--duration', '2.5', '--wait-for', 'probe',
               '--set', 'all.friction=0.3', '--set', 'mpc.horizon=40', '--set', 'sim.initial_posture=[0.1,0,-0.78,0.78]'])
    nodes = ['sim', 'mpc', 'interface', 'wbc', 'recorder', 'markers']
    written = yaml.safe_load(overrides_yaml(o, nodes, Path('/bags')))
    assert written['/**']['ros__parameters'] == {'friction': 0.3}
    sim = written['sim']['ros__parameters']
    assert sim['mode'] == 'lockstep' and sim['duration'] == 2.5
    assert sim['lockstep_nodes'] == ['mpc', 'interface', 'wbc', 'recorder', 'markers', 'probe']
    assert sim['initial_posture'] == [0.1, 0, -0.78, 0.78]
    assert written['mpc']['ros__parameters']['horizon'] == 40
    assert written['recorder']['ros__parameters']['bag_dir'] == '/bags'
    assert written['interface']['ros__parameters']['use_sim_time'] is True
    assert 'use_sim_time' not in written['markers']['ros__parameters']


def test_a_lone_sim_waits_for_no_node():
    assert run_parameters(Options(), ['sim'], Path('x'))['sim']['lockstep_nodes'] == '[""]'
