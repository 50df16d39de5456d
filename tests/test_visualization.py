"""Seeing a run: /asim/markers recorded in the bag and decoded by an independent reader, and a
10 s recorded run rendered headless into an MP4 of the right length, frame rate and size."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from asim_msgs.srv import Push
from geometry_msgs.msg import Point, Vector3
from rosgraph_msgs.msg import Clock

from asim_ros.messages import ns_from_stamp, stamp_ns
from rosbags_reader import decode_with_rosbags

ROOT = Path(__file__).resolve().parents[1]
DURATION = 10.0
PUSH_AT = 2.0           # s of sim time
FPS = 30


@pytest.fixture(scope='module')
def pushed_run(module_graphs):
    """A 10 s lockstep run of the proposed graph, pushed at 2 s, recorded."""
    bags = module_graphs.tmp_path / 'bags'
    graph, probe = module_graphs.start('--mode', 'lockstep', '--duration', str(DURATION),
                                       '--bag-dir', str(bags))
    clock = probe.record(Clock, '/clock', depth=2000)
    probe.spin_until(lambda: clock and ns_from_stamp(clock[-1].clock) >= PUSH_AT * 1e9, 120,
                     'the run to reach the push time')
    request = Push.Request(body='link3', force=Vector3(x=30.0), point=Point(z=1.0), duration=0.1)
    answer = probe.call(Push, '/asim/push', request)
    assert answer.accepted, answer.message
    probe.spin_until(lambda: graph.proc.poll() is not None, 180, 'the run to end')
    assert graph.proc.returncode == 0, graph.log()[-3000:]
    found = sorted(bags.glob('*.mcap'))
    assert len(found) == 1, found
    return found[0]


def test_markers_are_recorded_and_decode_with_rosbags(pushed_run):
    data = decode_with_rosbags(pushed_run, {'/asim/markers', '/asim/robot_state', '/asim/push_event'})
    arrays = data['/asim/markers']
    # 30 Hz of simulation time over the 10 s run (polling may skip the odd one).
    assert 0.9 * DURATION * FPS <= len(arrays) <= DURATION * FPS + 2, len(arrays)
    states = {stamp_ns(m): m for m in data['/asim/robot_state']}
    push = data['/asim/push_event'][0]
    push_start = ns_from_stamp(push.start)
    with_arrow = 0
    drew_plan = []
    for array in arrays:
        first, *rest = array.markers
        assert first.action == 3                                  # DELETEALL
        assert all(m.header.frame_id == 'world' for m in array.markers)
        t = stamp_ns(first)
        state = states[t]                                         # stamped with the state it shows
        by_ns = {}
        for m in rest:
            by_ns.setdefault(m.ns, []).append(m)
        assert len(by_ns['links']) == 6 and all(m.type == 1 for m in by_ns['links'])
        com = next(m for m in by_ns['com'] if m.type == 2)
        assert (com.pose.position.x, com.pose.position.z) == (state.com_x, state.com_z)
        assert len(by_ns['support_polygon'][0].points) == 5
        drew_plan.append('lip' in by_ns and 'lip_plan' in by_ns)   # the template and its plan
        arrows = [m for m in by_ns.get('push', []) if m.type == 0]
        # Every state the push acts on shows its arrow. (The state stamped at the push's start
        # went out before the push began, and before its event: it may or may not have one.)
        if state.push_active:
            assert push_start < t <= push_start + 100_000_000, t
            assert arrows, t
        if arrows:
            with_arrow += 1
            head = arrows[0].points[1]
            assert arrows[0].points[0].x < head.x                # pushed along +x
    assert with_arrow >= 3
    # Every array from the first plan on draws the template: only arrays drawn before the markers
    # node had discovered the mpc (which can take a second or two here) lack it.
    first = drew_plan.index(True)
    assert all(drew_plan[first:]), drew_plan[first:].count(False)
    assert first < 3 * FPS, first


def test_a_10_s_bag_renders_into_an_mp4_of_the_right_length(pushed_run, tmp_path):
    av = pytest.importorskip('av')
    video, frames = tmp_path / 'run.mp4', tmp_path / 'frames'
    done = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'render.py'), str(pushed_run),
                           '-o', str(video), '--fps', str(FPS), '--width', '320', '--height', '240',
                           '--frames', str(frames)], capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    with av.open(str(video)) as container:
        stream = container.streams.video[0]
        decoded = [f for f in container.decode(stream)]
        assert float(stream.average_rate) == pytest.approx(FPS)
    assert abs(len(decoded) - DURATION * FPS) <= 1, len(decoded)
    assert {(f.width, f.height) for f in decoded} == {(320, 240)}
    pngs = sorted(frames.glob('frame_*.png'))
    assert len(pngs) == len(decoded)
    # Consecutive frames differ while the robot recovers from the push (it is not a still).
    images = [f.to_ndarray(format='rgb24') for f in decoded[int(PUSH_AT * FPS):int(PUSH_AT * FPS) + 20]]
    assert max(np.abs(a.astype(int) - b).max() for a, b in zip(images, images[1:])) > 30


def test_render_refuses_what_is_not_a_bag(tmp_path):
    not_a_bag = tmp_path / 'x.mcap'
    not_a_bag.write_text('hello')
    done = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'render.py'), str(not_a_bag),
                           '-o', str(tmp_path / 'x.mp4')], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert 'not a readable bag' in done.stderr
    done = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'render.py'), str(not_a_bag)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and 'nothing to write' in done.stderr


def test_markers_node_survives_malformed_input(graph_factory):
    """Bad states, plans and push events are dropped and counted; good ones are still drawn."""
    from asim_msgs.msg import LipTrajectory, PushEvent, RobotState
    from builtin_interfaces.msg import Time
    from asim_ros.messages import history_qos
    from visualization_msgs.msg import MarkerArray

    graph, probe = graph_factory('--only', 'markers')
    arrays = probe.record(MarkerArray, '/asim/markers')
    # Transient local like the graph's publishers (the markers node asks it of plans).
    qos = history_qos(100)
    pubs = {t: probe.node.create_publisher(m, t, qos) for t, m in
            [('/asim/robot_state', RobotState), ('/asim/lip_trajectory', LipTrajectory),
             ('/asim/push_event', PushEvent)]}
    probe.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 60,
                     'the markers node to subscribe')

    def state(t_ns, **changes):
        s = RobotState()
        s.header.stamp = Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)
        s.joint_position = [0.0, 0.0, -0.785, 0.785]
        s.com_z, s.cop_x, s.in_contact = 1.9, 0.0, True
        for k, v in changes.items():
            setattr(s, k, v)
        return s

    bad_plan = LipTrajectory(t=[0.0, 0.04], lip_x=[0.0], lip_l_x=[0.0, 0.0], u_lip=[0.0], mass=4.0,
                             com_height=1.9, omega=2.27)
    pubs['/asim/lip_trajectory'].publish(bad_plan)
    bad_push = PushEvent(body='nose', duration=0.1)
    pubs['/asim/push_event'].publish(bad_push)
    t = 0
    for bad in (dict(foot_pitch=float('nan')), dict(com_x=float('inf'))):
        pubs['/asim/robot_state'].publish(state(t, **bad))
        t += 40_000_000
        probe.executor.spin_once(timeout_sec=0.3)
    for _ in range(20):
        pubs['/asim/robot_state'].publish(state(t))
        t += 40_000_000
        probe.executor.spin_once(timeout_sec=0.05)
    probe.spin_until(lambda: len(arrays) >= 5, 30, 'marker arrays from good states')
    assert graph.proc.poll() is None, graph.log()[-2000:]          # still running
    good = {stamp_ns(a.markers[0]) for a in arrays}
    assert not good & {0, 40_000_000}                               # the bad states were not drawn
    for array in arrays:
        assert not [m for m in array.markers if m.ns in ('lip', 'push')]
    graph.stop()
    summary = [line for line in graph.log_path.read_text().splitlines() if line.startswith('[markers]')]
    assert summary, graph.log_path.read_text()[-2000:]
    for topic in ('/asim/robot_state', '/asim/lip_trajectory', '/asim/push_event'):
        assert topic in summary[-1], summary[-1]
