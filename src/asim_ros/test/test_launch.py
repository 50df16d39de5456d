"""The launcher's options and the parameter file it writes (asim_ros.launch), without starting
anything; tests/ starts the graph through scripts/run.sh."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from asim_ros.launch import (OVERRIDES_PREFIX, Options, UsageError, exit_line, log_excerpt, overrides_yaml, parse,
                             run_parameters, with_yaml_defaults, write_overrides)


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
    (['--preset', 'soft'], "--preset: unknown preset 'soft'"),
    (['--preset'], '--preset needs a value'),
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


def test_the_log_excerpt_of_a_graph_keeps_why_it_stopped():
    # The mpc's refusal, then the launcher's line, then a long traceback of a node interrupted
    # while importing: the excerpt keeps the refusal, which a plain tail would have lost.
    before = [f'[sim] starting {i}' for i in range(50)] + ['[mpc] horizon_steps must be at least 1, got 0']
    after = [f'  File "x.py", line {i}, in <module>' for i in range(60)] + ['KeyboardInterrupt', '[run.sh] all nodes stopped']
    log = '\n'.join([*before, '[run.sh] ' + exit_line('mpc', 2), *after])
    excerpt = log_excerpt(log, 40).splitlines()
    assert 'horizon_steps must be at least 1' in excerpt[-8]
    assert excerpt[-7] == "[run.sh] process 'mpc' exited (status 2); stopping the graph"
    assert excerpt[-1] == '[run.sh] all nodes stopped' and len(excerpt) == 40 + 1 + 5
    # A log without such a line (the simulation ended, or a signal stopped it) keeps its tail.
    assert log_excerpt('\n'.join(after), 10).splitlines() == after[-10:]
    short = '\n'.join([*before[-3:], '[run.sh] ' + exit_line('mpc', 2), 'KeyboardInterrupt'])
    assert log_excerpt(short, 40) == short


def test_a_preset_stands_for_its_sets_where_it_is_given():
    from asim_ros.config import preset_overrides

    root = Path(__file__).resolve().parents[3]
    preset = 'contact_consistent_release_lz_price'
    o = parse(['--set', 'wbc.anchor_release=none', '--preset', preset, '--set', 'wbc.posture_kp=50'], root)
    assert o.sets == ['wbc.anchor_release=none', *preset_overrides(preset, root), 'wbc.posture_kp=50']
    written = yaml.safe_load(overrides_yaml(o, ['wbc'], Path('/bags')))
    assert written['wbc']['ros__parameters']['anchor_release'] == 'capture_point'     # the later one wins


@pytest.mark.parametrize('sets, value', [
    (['wbc.posture_kp=7', 'all.posture_kp=9'], 9),
    (['all.posture_kp=9', 'wbc.posture_kp=7'], 7),
])
def test_the_later_override_wins_for_the_node_as_without_ros(sets, value):
    from asim_ros.config import yaml_parameters

    o = parse([a for s in sets for a in ('--set', s)])
    written = yaml.safe_load(overrides_yaml(o, ['wbc', 'mpc'], Path('/bags')))
    assert written['wbc']['ros__parameters']['posture_kp'] == value == yaml_parameters('wbc', sets)['posture_kp']


def test_the_overrides_file_of_a_killed_launcher_is_removed_by_the_next_one(tmp_path):
    dead = subprocess.Popen([sys.executable, '-c', 'pass'])
    dead.wait()
    left = tmp_path / f'{OVERRIDES_PREFIX}{dead.pid}-abcd.yaml'        # as a SIGKILLed launcher leaves it
    alive = tmp_path / f'{OVERRIDES_PREFIX}{os.getppid()}-efgh.yaml'   # a launcher still running
    other = tmp_path / 'unrelated.yaml'
    for f in (left, alive, other):
        f.write_text('x: 1\n')
    path = write_overrides('sim: {}\n', str(tmp_path))
    assert not left.exists()
    assert alive.exists() and other.exists()
    assert Path(path).read_text() == 'sim: {}\n'
    assert Path(path).name.startswith(f'{OVERRIDES_PREFIX}{os.getpid()}-')
