"""The one robot description, as MuJoCo and pinocchio read it."""
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from asim_description import robot


@pytest.fixture(scope='module')
def models():
    mj = robot.load_mujoco()
    return mj, mujoco.MjData(mj), robot.load_pinocchio_full(), robot.load_pinocchio_fixed_foot()


def nominal_mujoco(mj, data):
    data.qpos[:] = 0.0
    for name, angle in zip(robot.ACTUATED_JOINTS, robot.NOMINAL_POSTURE):
        data.qpos[mj.joint(name).qposadr[0]] = angle
    mujoco.mj_forward(mj, data)


def test_bodies_and_joint_order_agree(models):
    mj, _, full, fixed = models
    assert [mj.body(i).name for i in range(1, mj.nbody)] == list(robot.BODIES)
    mj_joints = [mj.joint(i).name for i in range(mj.njnt)]
    assert mj_joints == list(robot.FOOT_JOINTS) + list(robot.ACTUATED_JOINTS)
    assert list(full.names)[2:] == list(robot.ACTUATED_JOINTS)
    assert list(fixed.names)[1:] == list(robot.ACTUATED_JOINTS)
    assert [mj.actuator(i).name for i in range(mj.nu)] == list(robot.ACTUATED_JOINTS)


def test_total_mass_and_com_agree_at_nominal(models):
    mj, data, full, fixed = models
    nominal_mujoco(mj, data)
    foot = mj.body('foot').id
    mj_mass = float(mj.body_subtreemass[foot])
    q_full = pin.neutral(full)
    q_full[-4:] = robot.NOMINAL_POSTURE
    pin_data = full.createData()
    pin_com = pin.centerOfMass(full, pin_data, q_full)
    assert mj_mass == pytest.approx(pin.computeTotalMass(full), abs=1e-9)
    assert mj_mass == pytest.approx(4.4)
    assert np.allclose(data.subtree_com[foot], pin_com, atol=1e-9)


def test_fixed_foot_model_gives_the_moving_bodies(models):
    mj, data, _, fixed = models
    nominal_mujoco(mj, data)
    moving = mj.body(robot.MOVING_ROOT).id
    assert robot.moving_mass(fixed) == pytest.approx(float(mj.body_subtreemass[moving]))
    assert robot.moving_mass(fixed) == pytest.approx(4.0)
    com = pin.centerOfMass(fixed, fixed.createData(), np.array(robot.NOMINAL_POSTURE))
    assert np.allclose(com, data.subtree_com[moving], atol=1e-9)
    assert robot.nominal_com_height(fixed) == pytest.approx(float(data.subtree_com[moving][2]))
    fixed_mass, fixed_com = robot.fixed_mass_and_com(fixed)
    assert fixed_mass == pytest.approx(0.4)
    assert fixed_com[0] == pytest.approx(0.0)   # welded parts centred over O: no moment at O


def test_sole_geometry_is_read_from_the_description():
    sole = robot.sole_geometry()
    assert (sole.x_heel, sole.x_toe) == pytest.approx((-0.5, 0.5))
    assert sole.half_length == pytest.approx(0.5) and sole.centre == pytest.approx(0.0)


def test_link_lengths_reach_from_the_joint_to_the_tip_of_the_box(models):
    mj, data, _, _ = models
    nominal_mujoco(mj, data)
    for body in ('link2', 'link3', 'link4', 'link5'):
        length = robot.link_length(body, mj)
        assert length == pytest.approx(1.05)
        # The tip of the box, seen from the world: its top corner lies `length` up the link.
        geom = mj.geom(f'{body}_geom')
        tip = data.geom_xpos[geom.id] + data.geom_xmat[geom.id].reshape(3, 3) @ [0.0, 0.0, geom.size[2]]
        b = mj.body(body).id
        assert np.allclose(tip, data.xpos[b] + data.xmat[b].reshape(3, 3) @ [0.0, 0.0, length], atol=1e-12)
    with pytest.raises(ValueError, match='unknown body'):
        robot.link_length('tail', mj)


def test_the_mirror_image_of_a_motion_is_a_motion_of_the_robot(models):
    # Inverse dynamics of the fixed-foot model and the CoM of the moving bodies: the image of a
    # state needs the image of its torques, and its CoM is the image of the CoM (x -> -x).
    _, _, _, fixed = models
    data = fixed.createData()
    rng = np.random.default_rng(3)
    assert np.allclose(robot.mirrored(robot.NOMINAL_POSTURE), robot.NOMINAL_POSTURE)
    sole = robot.sole_geometry()
    assert sole.x_heel == -sole.x_toe
    for _ in range(20):
        q, v, a = rng.uniform(-3.0, 3.0, (3, 4))
        tau = pin.rnea(fixed, data, q, v, a).copy()
        com = pin.centerOfMass(fixed, data, q).copy()
        image = pin.rnea(fixed, data, robot.mirrored(q), robot.mirrored(v), robot.mirrored(a))
        assert image == pytest.approx(robot.mirrored(tau), abs=1e-9)
        assert pin.centerOfMass(fixed, data, robot.mirrored(q)) == pytest.approx(com * [-1.0, 1.0, 1.0], abs=1e-12)
    # A trajectory: one column per knot.
    path = rng.uniform(-1.0, 1.0, (4, 5))
    assert robot.mirrored(robot.mirrored(path)) == pytest.approx(path)
    assert robot.mirrored(path)[3] == pytest.approx(-path[2])
    # A point on an arm has its image on the other arm; one on the trunk stays on it.
    assert robot.mirrored_point('link4', (0.02, 0.0, 0.9)) == ('link5', (-0.02, 0.0, 0.9))
    assert robot.mirrored_point('link3', [0.0, 0.0, 1.0]) == ('link3', (-0.0, 0.0, 1.0))
