"""The YAML parameters each node gets (as scripts/run.sh passes them) and the check of overrides."""
from asim_ros.config import main, override_error, yaml_parameters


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
