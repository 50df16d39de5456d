"""Marker descriptions of a state: the robot posed from recorded values by the one description,
the CoM, CoP, support polygon, the template and pushes (ROS-free)."""
import math
from types import SimpleNamespace

from dataclasses import replace

import numpy as np
import pytest

from asim_viz import markers as mk
from asim_description import robot
from asim_sim.simulation import BalancerSim, SimConfig
from asim_ros.config import yaml_parameters

# The sim node's settings from config/sim.yaml; a test changes what it is about.
SIM_CONFIG = SimConfig.from_parameters(yaml_parameters('sim'))
STYLE = mk.MarkerStyle.from_parameters(yaml_parameters('markers'))

NS = mk.NS


def stamp(ns):
    return SimpleNamespace(sec=ns // NS, nanosec=ns % NS)


def state_msg(sim: BalancerSim, t_ns: int, **changes):
    gt = sim.ground_truth()
    fields = dict(header=SimpleNamespace(stamp=stamp(t_ns)), joint_position=list(sim.joint_positions()),
                  foot_x=gt.foot[0], foot_z=gt.foot[1], foot_pitch=gt.foot[2], com_x=gt.com[0],
                  com_z=gt.com[1], cop_x=gt.cop_x, in_contact=gt.in_contact, fallen=gt.fallen, episode=0)
    fields.update(changes)
    return SimpleNamespace(**fields)


def plan_msg(t_ns=0, n=25, dt=0.04, x0=0.05, v0=-0.1, u=0.02, mass=4.0, h=1.9, episode=0, **changes):
    """A consistent LIP plan: knots propagated exactly with a constant CoP u."""
    w = math.sqrt(robot.GRAVITY / h)
    t = np.arange(n + 1) * dt
    x = u + (x0 - u) * np.cosh(w * t) + v0 / w * np.sinh(w * t)
    v = (x0 - u) * w * np.sinh(w * t) + v0 * np.cosh(w * t)
    fields = dict(header=SimpleNamespace(stamp=stamp(t_ns)), t=list(t), lip_x=list(x),
                  lip_l_x=list(mass * v), u_lip=[u] * n, mass=mass, com_height=h, omega=w,
                  episode=episode, framework='proposed')
    fields.update(changes)
    return SimpleNamespace(**fields)


def push_msg(t_ns, body='link3', fx=40.0, pz=1.0, duration=0.1):
    return SimpleNamespace(body=body, force=SimpleNamespace(x=fx, y=0.0, z=0.0),
                           point=SimpleNamespace(x=0.0, y=0.0, z=pz), start=stamp(t_ns),
                           duration=duration)


@pytest.fixture(scope='module')
def kin():
    return mk.RobotKinematics()


@pytest.fixture(scope='module')
def pushed_sim():
    """A sim some time into a push, with the trunk bent and the foot tilted a little."""
    sim = BalancerSim(replace(SIM_CONFIG, initial_posture=(0.1, -0.2, -0.6, 0.9)))
    sim.start_push('link3', [30.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.2)
    for _ in range(150):
        sim.step(np.zeros(4))
    return sim


def by_ns(specs, ns):
    return [s for s in specs if s.ns == ns]


def test_robot_posed_from_a_recorded_state_matches_the_simulation(kin, pushed_sim):
    sim = pushed_sim
    state = mk.StateView.from_msg(state_msg(sim, 150_000_000))
    assert abs(state.foot[0]) + abs(state.foot[2]) > 1e-4    # the foot really moved
    kin.set_state(state.foot, state.joints)
    for g in kin.geom_poses():
        gid = sim.model.geom(g.name).id
        assert np.allclose(g.position, sim.data.geom_xpos[gid], atol=1e-9), g.name
        mat = np.zeros(9)
        import mujoco
        mujoco.mju_quat2Mat(mat, g.orientation)
        assert np.allclose(mat, sim.data.geom_xmat[gid], atol=1e-9), g.name
    for body in robot.BODIES:
        point = [0.01, 0.0, 0.3]
        b = sim.model.body(body).id
        expected = sim.data.xpos[b] + sim.data.xmat[b].reshape(3, 3) @ point
        assert np.allclose(kin.body_point(body, point), expected, atol=1e-9)


def test_standing_robot_markers(kin):
    sim = BalancerSim(SIM_CONFIG)
    specs = mk.build_markers(kin, mk.StateView.from_msg(state_msg(sim, 0)), style=STYLE)
    links = by_ns(specs, 'links')
    assert len(links) == len(robot.BODIES)            # one box per body (foot sole, knob, 4 links)
    assert {s.kind for s in links} == {mk.CUBE}
    sole = next(s for s in links if s.text == 'foot')
    assert np.allclose(sole.scale, [1.0, 0.2, 0.05])   # full extents of the 1 m sole
    com = next(s for s in specs if s.ns == 'com' and s.kind == mk.SPHERE)
    gt = sim.ground_truth()
    assert np.allclose(com.position, [gt.com[0], 0.0, gt.com[1]])
    polygon = by_ns(specs, 'support_polygon')[0]
    assert polygon.kind == mk.LINE_STRIP and len(polygon.points) == 5
    assert polygon.points[0] == polygon.points[-1]
    xs = [p[0] for p in polygon.points]
    assert min(xs) == pytest.approx(gt.foot[0] + sim.sole.x_heel, abs=1e-6)
    assert max(xs) == pytest.approx(gt.foot[0] + sim.sole.x_toe, abs=1e-6)
    assert all(abs(p[2]) < 1e-3 for p in polygon.points)   # on the ground
    assert polygon.colour == mk.SUPPORT_COLOUR
    cop = by_ns(specs, 'cop')[0]
    assert cop.position[0] == pytest.approx(gt.cop_x)
    assert not by_ns(specs, 'lip') and not by_ns(specs, 'push') and not by_ns(specs, 'caption')


def test_no_cop_without_contact_and_tinted_links_when_fallen(kin):
    sim = BalancerSim(SIM_CONFIG)
    state = mk.StateView.from_msg(state_msg(sim, 0, cop_x=float('nan'), in_contact=False, fallen=True))
    specs = mk.build_markers(kin, state, style=STYLE)
    assert not by_ns(specs, 'cop')
    assert by_ns(specs, 'support_polygon')[0].colour == mk.NO_CONTACT_COLOUR
    upright = mk.build_markers(kin, mk.StateView.from_msg(state_msg(sim, 0)), style=STYLE)
    assert by_ns(specs, 'links')[2].colour != by_ns(upright, 'links')[2].colour


def test_state_that_cannot_be_drawn_is_rejected():
    sim = BalancerSim(SIM_CONFIG)
    with pytest.raises(ValueError):
        mk.StateView.from_msg(state_msg(sim, 0, joint_position=[0.0, 0.0]))
    with pytest.raises(ValueError):
        mk.StateView.from_msg(state_msg(sim, 0, foot_pitch=float('nan')))


def test_template_follows_the_lip_between_knots():
    msg = plan_msg(t_ns=2 * NS)
    plan = mk.PlanView.from_msg(msg)
    for i in (0, 3, 25):
        x, u = plan.at(2 * NS + int(round(msg.t[i] * NS)))
        assert x == pytest.approx(msg.lip_x[i], abs=1e-12)
        assert u == pytest.approx(0.02)
    # Between knots: the same exact solution (the knots were made with one constant CoP).
    w, u, x0, v0 = plan.omega, 0.02, 0.05, -0.1
    tau = 0.123
    expected = u + (x0 - u) * math.cosh(w * tau) + v0 / w * math.sinh(w * tau)
    assert plan.at(2 * NS + int(tau * NS))[0] == pytest.approx(expected, abs=1e-9)
    # Before the plan and beyond its horizon: clamped to the ends.
    assert plan.at(NS)[0] == pytest.approx(msg.lip_x[0])
    assert plan.at(10 * NS)[0] == pytest.approx(msg.lip_x[-1])


@pytest.mark.parametrize('changes', [dict(u_lip=[0.0] * 3), dict(t=[0.0] * 26), dict(mass=0.0),
                                     dict(lip_x=[float('nan')] * 26), dict(u_lip=[])])
def test_inconsistent_plans_are_rejected(changes):
    with pytest.raises(ValueError):
        mk.PlanView.from_msg(plan_msg(**changes))


def test_template_markers_and_plan_ahead(kin):
    sim = BalancerSim(SIM_CONFIG)
    plan = mk.PlanView.from_msg(plan_msg(t_ns=0))
    state = mk.StateView.from_msg(state_msg(sim, 100_000_000))    # 2.5 knots into the plan
    specs = mk.build_markers(kin, state, plan, style=STYLE)
    mass, leg = by_ns(specs, 'lip')
    x_lip, u_lip = plan.at(state.stamp_ns)
    assert mass.kind == mk.SPHERE and np.allclose(mass.position, [x_lip, 0.0, plan.com_height])
    assert leg.points == [(u_lip, 0.0, 0.0), (x_lip, 0.0, plan.com_height)]
    com_plan, cop_plan = by_ns(specs, 'lip_plan')
    # The present, then the knots still ahead (3..25).
    assert len(com_plan.points) == 1 + 23
    assert com_plan.points[1][0] == pytest.approx(plan.lip_x[3])
    assert all(p[2] == pytest.approx(plan.com_height) for p in com_plan.points)
    assert len(cop_plan.points) == len(com_plan.points)


def test_latest_plan_by_time_and_episode():
    plans = [mk.PlanView.from_msg(plan_msg(t_ns=t, episode=e)) for t, e in
             [(0, 0), (10, 0), (20, 1), (30, 1)]]
    assert mk.latest_plan(plans, 15).stamp_ns == 10
    assert mk.latest_plan(plans, 15, episode=0).stamp_ns == 10
    assert mk.latest_plan(plans, 25, episode=0).stamp_ns == 10
    assert mk.latest_plan(plans, 25, episode=1).stamp_ns == 20
    assert mk.latest_plan(plans, 15, episode=1) is None       # no plan of episode 1 yet
    assert mk.latest_plan(plans, -1) is None


def test_push_arrow_ends_at_the_point_of_application(kin):
    sim = BalancerSim(SIM_CONFIG)
    t0 = NS
    push = mk.PushView.from_msg(push_msg(t0, fx=40.0))
    assert push.impulse == pytest.approx(4.0)
    style = STYLE
    for t, shown, solid in [(t0 - 1, False, False), (t0, True, True), (t0 + 50_000_000, True, True),
                            (t0 + 300_000_000, True, False), (t0 + 700_000_000, False, False)]:
        specs = mk.build_markers(kin, mk.StateView.from_msg(state_msg(sim, t)), pushes=[push], style=style)
        arrows = [s for s in by_ns(specs, 'push') if s.kind == mk.ARROW]
        assert bool(arrows) == shown, t
        if not shown:
            continue
        tail, head = (np.array(p) for p in arrows[0].points)
        assert np.allclose(head, kin.body_point('link3', [0.0, 0.0, 1.0]))
        assert np.allclose(head - tail, [40.0 * style.push_scale, 0.0, 0.0])   # along the force
        assert (arrows[0].colour[3] == 1.0) == solid
        label = next(s for s in by_ns(specs, 'push') if s.kind == mk.TEXT)
        assert '4.00 N*s' in label.text
    tiny = mk.PushView.from_msg(push_msg(t0, fx=1.0))
    tail, head = mk.push_arrow(kin, tiny, style)
    assert np.linalg.norm(head - tail) == pytest.approx(style.push_min_length)


def test_bad_push_events_are_rejected():
    with pytest.raises(ValueError):
        mk.PushView.from_msg(push_msg(0, body='nose'))
    with pytest.raises(ValueError):
        mk.PushView.from_msg(push_msg(0, fx=float('inf')))


def test_caption_names_framework_time_and_push():
    push = mk.PushView.from_msg(push_msg(2 * NS))
    text = mk.caption_text('standard', 2_050_000_000, [push], 0.5)
    assert 'standard' in text and '2.05 s' in text and '4.00 N*s on link3' in text
    assert 'push' not in mk.caption_text('standard', 5 * NS, [push], 0.5)
    assert 'FALLEN' in mk.caption_text('standard', 5 * NS, [], 0.5, fallen=True)


def test_ros_markers_from_descriptions(kin):
    """The node's conversion: DELETEALL first, frame world, ROS quaternion order."""
    visualization_msgs = pytest.importorskip('visualization_msgs.msg')
    from asim_viz.markers_node import marker_array
    from builtin_interfaces.msg import Time

    sim = BalancerSim(replace(SIM_CONFIG, initial_posture=(0.3, 0.0, -0.78, 0.78)))
    specs = mk.build_markers(kin, mk.StateView.from_msg(state_msg(sim, 0)),
                             mk.PlanView.from_msg(plan_msg()), [mk.PushView.from_msg(push_msg(0))],
                             style=STYLE, caption='proposed')
    array = marker_array(specs, Time(sec=1, nanosec=5))
    Marker = visualization_msgs.Marker
    assert array.markers[0].action == Marker.DELETEALL
    rest = array.markers[1:]
    assert len(rest) == len(specs)
    assert all(m.header.frame_id == 'world' and m.header.stamp.nanosec == 5 for m in array.markers)
    assert len({(m.ns, m.id) for m in rest}) == len(rest)        # unique keys
    link2 = next(m for m, s in zip(rest, specs) if s.ns == 'links' and s.text == 'link2')
    spec = next(s for s in specs if s.ns == 'links' and s.text == 'link2')
    q = link2.pose.orientation
    assert (q.w, q.x, q.y, q.z) == pytest.approx(spec.orientation)
    assert abs(q.y) > 0.1                                          # tilted about y by joint1
    types = {m.type for m in rest}
    assert {Marker.CUBE, Marker.SPHERE, Marker.LINE_STRIP, Marker.ARROW, Marker.TEXT_VIEW_FACING} <= types


def test_index_at_or_before():
    assert mk.index_at_or_before([10, 20, 30], 25) == 1
    assert mk.index_at_or_before([10, 20, 30], 20) == 1
    assert mk.index_at_or_before([10, 20, 30], 40) == 2
    assert mk.index_at_or_before([10, 20, 30], 5) == -1
    assert mk.index_at_or_before([], 5) == -1
