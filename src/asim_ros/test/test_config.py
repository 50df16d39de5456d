"""The YAML parameters each node gets (as scripts/run.sh passes them) and the check of overrides."""
from pathlib import Path

import pytest

from asim_ros.config import (checked_overrides, expand_presets, main, override_error, override_errors, preset_overrides,
                             presets, yaml_parameters)

CHECKOUT = Path(__file__).resolve().parents[3]


def test_each_node_gets_the_shared_files_then_its_own():
    mpc = yaml_parameters('mpc')
    assert {'friction', 'torque_limit'} <= mpc.keys()           # shared robot limits (robot.yaml)
    assert {'design_decay_rate', 'design_moment_weight'} <= mpc.keys()   # shared design
    assert {'horizon_steps', 'knot_dt'} <= mpc.keys()           # its own
    assert 'certificate_tolerance' not in mpc                    # the interface node's own section
    assert 'physics_dt' not in mpc                               # the sim node's own section
    wbc = yaml_parameters('wbc')
    assert 'torque_limit' in wbc and wbc['torque_limit'] == mpc['torque_limit']
    # the contact-consistent anchor realises the interface's design: the same file, the same K
    assert wbc['design_moment_weight'] == mpc['design_moment_weight']
    assert 'certificate_tolerance' not in wbc and 'horizon_steps' not in wbc


def test_overrides_apply_to_their_node_or_to_all():
    wbc = yaml_parameters('wbc', ['wbc.posture_kp=7', 'mpc.weight_l_x=3', 'all.torque_limit=80'])
    assert wbc['posture_kp'] == 7 and wbc['torque_limit'] == 80 and 'weight_l_x' not in wbc
    assert 'posture_kp' not in yaml_parameters('mpc', ['wbc.posture_kp=7'])


def test_an_override_must_name_a_parameter_of_the_yaml():
    for good in ('mpc.max_iter=3000', 'all.torque_limit=80', 'all.friction=0.3', 'sim.duration=2',
                 'sim.initial_posture=[0.1,0,-0.78,0.78]', 'recorder.bag_path=x.mcap', 'recorder.linger_max=5.0',
                 'wbc.framework=standard'):
        assert override_error(good) == '', good
    for bad, why in (('mpc.max_iters=3000', "mpc has no parameter 'max_iters'"),
                     ('wbc.horizon_steps=10', "wbc has no parameter 'horizon_steps'"),   # the mpc's
                     ('all.nothing=1', "all has no parameter 'nothing'"),
                     ('planner.max_iter=1', "unknown node 'planner'"),
                     ('mpc.max_iter', 'is not NODE.PARAM=VALUE'),
                     ('max_iter=3', 'is not NODE.PARAM=VALUE'),
                     ('mpc.weight_l_x=[1', 'the value is not YAML'),
                     ('mpc.eps_rel=1e-4', 'decimal point'),          # YAML: a string
                     ('all.torque_limit=high', 'torque_limit is a number')):
        assert why in override_error(bad), bad


def test_the_override_check_exits_2_naming_each_bad_one(capsys):
    assert main(['mpc.max_iter=10']) == 0
    assert main(['mpc.max_iter=10', 'mpc.bogus=1', 'wbc.kp=2']) == 2
    err = capsys.readouterr().err
    assert "'bogus'" in err and "'kp'" in err and 'max_iter' not in err


def test_every_preset_sets_parameters_of_the_yaml():
    # A preset that named a parameter no node takes would run the defaults under its name.
    named = presets(CHECKOUT)
    assert {'contact_consistent', 'contact_consistent_soft_hip', 'contact_consistent_release',
            'contact_consistent_release_lz_price'} <= named.keys()
    for name, preset in named.items():
        assert preset['about'] and preset['set'], name
        assert override_errors(preset['set'], CHECKOUT) == [], name
        assert preset_overrides(name, CHECKOUT) == preset['set']
    # Each variant on top of the one before (presets.yaml, results/push_recovery.md).
    chain = [named[name]['set'] for name in ('contact_consistent', 'contact_consistent_soft_hip',
                                             'contact_consistent_release', 'contact_consistent_release_lz_price')]
    for before, after in zip(chain, chain[1:]):
        assert after[:len(before)] == before and len(after) > len(before)
    release = yaml_parameters('wbc', preset_overrides('contact_consistent_release', CHECKOUT), CHECKOUT)
    assert (release['anchor'], release['anchor_release'], release['design_moment_weight']) == \
        ('contact_consistent', 'capture_point', 0.1)


def test_an_unknown_preset_is_refused_naming_the_presets():
    with pytest.raises(ValueError, match="unknown preset 'soft' .*contact_consistent_release_lz_price"):
        preset_overrides('soft', CHECKOUT)


def test_presets_and_sets_apply_in_the_order_given():
    items = ['wbc.anchor=unconstrained', ('preset', 'contact_consistent_soft_hip'), 'all.design_moment_weight=0.5']
    overrides = expand_presets(items, CHECKOUT)
    assert overrides == ['wbc.anchor=unconstrained', *preset_overrides('contact_consistent_soft_hip', CHECKOUT),
                         'all.design_moment_weight=0.5']
    wbc = yaml_parameters('wbc', overrides, CHECKOUT)
    assert wbc['anchor'] == 'contact_consistent' and wbc['design_moment_weight'] == 0.5
    assert expand_presets([], CHECKOUT) == []
    with pytest.raises(ValueError, match='unknown preset'):
        expand_presets([('preset', 'soft')], CHECKOUT)


def test_checked_overrides_say_what_is_wrong():
    assert checked_overrides([('preset', 'contact_consistent'), 'wbc.posture_kp=50'], CHECKOUT) == \
        ['wbc.anchor=contact_consistent', 'wbc.posture_kp=50']
    with pytest.raises(ValueError, match="--preset: unknown preset 'soft'"):
        checked_overrides([('preset', 'soft')], CHECKOUT)
    with pytest.raises(ValueError, match="wbc has no parameter 'anchr'"):
        checked_overrides([('preset', 'contact_consistent'), 'wbc.anchr=x'], CHECKOUT)
