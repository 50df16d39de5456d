"""The sim node started through scripts/run.sh: time, topics, pushes, bad input, reset, lockstep."""
from __future__ import annotations

import math
import os
import signal
import subprocess

import numpy as np
import pytest
from asim_msgs.msg import JointTorque, LateTorque, PushEvent, RobotState
from asim_msgs.srv import Push
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from asim_description import robot
from asim_experiments.harness import ROOT, Probe, unique_domain_id
from asim_ros.messages import ns_from_stamp, stamp_from_ns, stamp_ns

PERIOD_NS = 1_000_000
MOVING_JOINTS = list(robot.ACTUATED_JOINTS)


def push_request(body='link3', fx=0.0, fy=0.0, fz=0.0, px=0.0, py=0.0, pz=0.0, duration=0.1,
                 start_time=0.0):
    req = Push.Request()
    req.body = body
    req.force.x, req.force.y, req.force.z = fx, fy, fz
    req.point.x, req.point.y, req.point.z = px, py, pz
    req.duration = duration
    req.start_time = start_time
    return req


# The 1 kHz topics a test reads, each subscribed when the test first names it and dropped at its
# end. A Python reader of 1 kHz topics falls behind the sim on a busy machine, and one more than
# its depth behind loses the oldest messages: readers shared by the whole module had built up
# such a backlog by the later tests.
STREAMS = {'clock': (Clock, '/clock'), 'joints': (JointState, '/joint_states'),
           'state': (RobotState, '/asim/robot_state')}


class Readers(dict):
    """A test's view of the sim: 'push' is the module's reader of /asim/push_event (every event,
    earlier ones included); the STREAMS from the moment the test first names them."""

    def __init__(self, probe, pushes: list):
        super().__init__(push=pushes)
        self.probe = probe

    def __missing__(self, key):
        msg_type, topic = STREAMS[key]
        got = self[key] = self.probe.record(msg_type, topic, depth=5000, history=False)
        self.probe.spin_until(lambda: got, 10, f'a first message on {topic}')
        return got

    def close(self):
        for key in self.keys() & STREAMS.keys():
            self.probe.stop_recording(STREAMS[key][1])


@pytest.fixture(scope='module')
def standing_graph(module_graphs):
    """A realtime sim with no controller, from the exact nominal posture (an unstable
    equilibrium that holds until something disturbs it)."""
    graph, probe = module_graphs.start('--only', 'sim', '--set', 'all.friction=1.0')
    pushes = probe.record(PushEvent, '/asim/push_event', depth=10)
    probe.spin_until(lambda: probe.node.count_publishers('/asim/push_event') > 0, 60, 'the sim')
    return graph, probe, pushes


@pytest.fixture
def standing(standing_graph):
    graph, probe, pushes = standing_graph
    topics = Readers(probe, pushes)
    yield graph, probe, topics
    topics.close()


def test_clock_advances_and_joint_states_every_control_period(standing):
    graph, probe, topics = standing
    clock = topics['clock']
    probe.spin_until(lambda: len(topics['joints']) > 500, 30, '500 joint states')
    clocks = [ns_from_stamp(c.clock) for c in clock]
    assert clocks[-1] > clocks[0]
    stamps = np.array([stamp_ns(m) for m in topics['joints']])
    # Reliable transport: every control period appears exactly once, in order.
    assert np.all(np.diff(stamps) == PERIOD_NS), np.unique(np.diff(stamps))
    js = topics['joints'][-1]
    assert list(js.name) == MOVING_JOINTS
    assert len(js.position) == len(js.velocity) == len(js.effort) == 4


@pytest.mark.parametrize('request_kwargs, expected', [
    (dict(fx=math.nan), 'finite'),
    (dict(fx=math.inf), 'finite'),
    (dict(px=math.nan), 'finite'),
    (dict(pz=-math.inf), 'finite'),
    (dict(duration=0.0), '> 0'),
    (dict(duration=-1.0), '> 0'),
    (dict(duration=6.0), 'exceeds the maximum'),
    (dict(duration=math.nan), 'finite'),
    (dict(fx=5000.0), 'exceeds the maximum'),
    (dict(body='link9'), 'valid bodies: foot, link1, link2, link3, link4, link5'),
    (dict(body=''), 'nothing pushed'),
    (dict(fy=10.0), 'planar'),
    (dict(start_time=math.nan), 'finite'),
    (dict(start_time=-1.0), '>= 0'),
    (dict(start_time=0.001), 'has passed'),
    (dict(start_time=1e6), 'ahead'),
])
def test_bad_push_is_rejected_and_changes_nothing(standing, request_kwargs, expected):
    graph, probe, topics = standing
    before = len(topics['push'])
    kwargs = dict(fx=10.0)
    kwargs.update(request_kwargs)
    response = probe.call(Push, '/asim/push', push_request(**kwargs))
    assert not response.accepted
    assert expected in response.message
    # Still serving, and nothing was applied.
    n = len(topics['state'])
    probe.spin_until(lambda: len(topics['state']) > n + 20, 10, 'states after the rejected push')
    assert not any(s.push_active for s in topics['state'][n:])
    assert len(topics['push']) == before


def test_malformed_torque_is_dropped_never_applied(standing):
    graph, probe, topics = standing
    pub = probe.node.create_publisher(JointTorque, '/asim/joint_torque', 10)
    last = topics['joints'][-1].header.stamp
    bad = [
        (MOVING_JOINTS, [1.0, 2.0, 3.0]),                   # wrong length
        (MOVING_JOINTS, [math.nan, 0.0, 0.0, 0.0]),         # NaN
        (['a', 'b', 'c', 'd'], [1.0, 1.0, 1.0, 1.0]),       # unknown names
        (MOVING_JOINTS[:3], [1.0, 1.0, 1.0]),               # a joint missing
    ]
    for names, effort in bad:
        msg = JointTorque()
        msg.header.stamp = last
        msg.name, msg.effort = names, effort
        pub.publish(msg)
    n = len(topics['joints'])
    probe.spin_until(lambda: len(topics['joints']) > n + 100, 10, 'joint states after the bad torques')
    assert all(e == 0.0 for m in topics['joints'][n:] for e in m.effort)
    probe.node.destroy_publisher(pub)


def test_runs_of_steps_without_their_answer_are_announced_with_the_torque_applied(standing):
    graph, probe, topics = standing
    # The sim keeps its announcements for late readers: this one gets them from the start.
    late = probe.record(LateTorque, '/asim/late_torque', depth=5000)
    probe.spin_until(lambda: late, 10, 'the first late-torque announcement')
    # No controller, and no valid torque so far (the tests above sent only bad ones): one run,
    # from the first step on, taken with zeros.
    assert len(late) == 1, late
    assert late[0].late and late[0].missing and ns_from_stamp(late[0].held_from) == 0
    assert stamp_ns(late[0]) % PERIOD_NS == 0 and stamp_ns(late[0]) < stamp_ns(topics['joints'][0])
    # An answer to a past state (zeros, so that the tests below still push an unactuated robot)
    # is held from then on: the run goes on, now with it.
    past = stamp_ns(topics['joints'][-1])
    pub = probe.node.create_publisher(JointTorque, '/asim/joint_torque', 10)
    msg = JointTorque(name=MOVING_JOINTS, effort=[0.0] * 4)
    msg.header.stamp = stamp_from_ns(past)
    pub.publish(msg)
    probe.spin_until(lambda: len(late) >= 2, 10, 'the run to go on with the held answer')
    assert late[1].late and not late[1].missing and ns_from_stamp(late[1].held_from) == past < stamp_ns(late[1])
    # Nothing more while the run lasts: not a message per step. (A run's end, at the first step
    # that has its answer again, is tested with a paused wbc in test_faults.py.)
    held_at = stamp_ns(topics['joints'][-1])
    probe.spin_until(lambda: stamp_ns(topics['joints'][-1]) > held_at + 100 * PERIOD_NS, 10, '100 more steps')
    assert len(late) == 2, late
    probe.node.destroy_publisher(pub)
    probe.stop_recording('/asim/late_torque')


def test_push_changes_momentum_by_impulse_plus_contact_and_gravity(standing):
    graph, probe, topics = standing
    states = topics['state']
    pushes = len(topics['push'])
    response = probe.call(Push, '/asim/push', push_request(fx=40.0, pz=1.0, duration=0.1))
    assert response.accepted, response.message
    probe.spin_until(lambda: len(topics['push']) > pushes, 10, 'the push event')
    event = topics['push'][-1]
    start = ns_from_stamp(event.start)
    end = start + int(round(event.duration * 1e9))
    probe.spin_until(lambda: stamp_ns(states[-1]) > end + 10 * PERIOD_NS, 10, 'the end of the push')
    states = {stamp_ns(s): s for s in states}
    window = [states[t] for t in range(start, end + PERIOD_NS, PERIOD_NS)]
    # The state at the start was published before the push was accepted.
    assert all(s.push_active for s in window[1:-1]) and not window[-1].push_active
    total_mass = 4.4
    dt = PERIOD_NS / 1e9
    contact = sum(np.array([s.contact_fx, s.contact_fz - total_mass * robot.GRAVITY]) * dt for s in window[:-1])
    impulse = np.array([event.impulse.x, event.impulse.z])
    change = np.array([window[-1].l_total_x - window[0].l_total_x, window[-1].l_total_z - window[0].l_total_z])
    assert np.allclose(impulse, [4.0, 0.0])
    assert np.linalg.norm(change - (impulse + contact)) <= 0.03 * np.linalg.norm(impulse), (change, impulse, contact)
    # The push must have moved the robot: momentum changed by a good part of the impulse.
    assert change[0] > 0.3 * impulse[0]


def test_push_script_reports_the_answer(standing):
    graph, probe, topics = standing
    env = dict(os.environ, ROS_DOMAIN_ID=str(graph.domain_id))
    script = str(ROOT / 'scripts' / 'push.sh')
    ok = subprocess.run([script, '--body', 'link3', '--fx', '2', '--duration', '0.05'], env=env,
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0 and ok.stdout.startswith('accepted'), ok.stdout + ok.stderr
    bad = subprocess.run([script, '--body', 'nose', '--fx', '2'], env=env, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1 and 'unknown body' in bad.stdout, bad.stdout + bad.stderr
    probe.spin_until(lambda: not topics['state'][-1].push_active, 10, 'the scripted push to end')


def test_push_script_interrupted_while_waiting_says_so(tmp_path):
    # No graph on this domain: the script waits for /asim/push until it is interrupted.
    domain = unique_domain_id()
    probe = Probe(domain)
    proc = subprocess.Popen([str(ROOT / 'scripts' / 'push.sh'), '--timeout', '60'],
                            env=dict(os.environ, ROS_DOMAIN_ID=str(domain)), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            # a test run in the background ignores SIGINT, and so would its children
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        probe.spin_until(lambda: 'asim_push_client' in probe.node.get_node_names(), 60,
                         'the push client to wait for the service')
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
        proc.wait()
        probe.close()
    assert proc.returncode == 130, out + err
    assert 'interrupted' in err and 'Traceback' not in err, err


def test_another_push_while_active_is_rejected(standing):
    graph, probe, topics = standing
    first = probe.call(Push, '/asim/push', push_request(fx=1.0, duration=2.0))
    assert first.accepted, first.message
    second = probe.call(Push, '/asim/push', push_request(fx=1.0, duration=0.1))
    assert not second.accepted and 'another push' in second.message


def test_a_push_scheduled_ahead_starts_at_its_time(standing):
    graph, probe, topics = standing
    # The state reader starts after every earlier test's push was accepted: an inactive state
    # in it comes after they ended.
    probe.spin_until(lambda: not topics['state'][-1].push_active, 10, 'an earlier push to end')
    before = len(topics['push'])
    for lead in (0.5, 2.0, 8.0):
        # The newest state the probe has may lag the sim (by over a second on a busy machine,
        # its queue of 1 kHz states behind), and the sim may pass `at` before the call is
        # served: the push is then rejected (changing nothing) and asked for again, further ahead.
        seen = len(topics['state'])
        probe.spin_until(lambda: len(topics['state']) > seen, 10, 'a newer state')
        at = stamp_ns(topics['state'][-1]) / 1e9 + lead + 0.0004      # rounded up to the next step
        first = probe.call(Push, '/asim/push', push_request(fx=1.0, duration=0.05, start_time=at))
        if first.accepted or 'has passed' not in first.message:
            break
    assert first.accepted and 'scheduled' in first.message, first.message
    second = probe.call(Push, '/asim/push', push_request(fx=1.0, duration=0.05))
    assert not second.accepted and 'scheduled' in second.message, second.message
    probe.spin_until(lambda: len(topics['push']) > before, lead + 10, 'the scheduled push')
    event = topics['push'][-1]
    assert stamp_ns(event) == -(-round(at * 1e9) // PERIOD_NS) * PERIOD_NS
    start = stamp_ns(event)
    probe.spin_until(lambda: stamp_ns(topics['state'][-1]) > start + 60_000_000, 10, 'the scheduled push to end')
    waiting = [s for s in topics['state'] if start - 200_000_000 < stamp_ns(s) <= start]
    during = [s for s in topics['state'] if start < stamp_ns(s) < start + 50_000_000]
    assert waiting and not any(s.push_active for s in waiting)     # nothing before its time
    assert during and all(s.push_active for s in during)


def test_zero_torque_falls_then_reset_restores_initial_state(standing):
    graph, probe, topics = standing
    # The pushes above tipped the uncontrolled robot over.
    probe.spin_until(lambda: topics['state'][-1].fallen, 15, 'the robot to fall with zero torque')
    assert topics['state'][-1].fallen_reason
    episode = topics['state'][-1].episode
    env = dict(os.environ, ROS_DOMAIN_ID=str(graph.domain_id))
    reset = subprocess.run([str(ROOT / 'scripts' / 'push.sh'), '--reset'], env=env, capture_output=True,
                           text=True, timeout=60)
    assert reset.returncode == 0 and reset.stdout.startswith('reset:'), reset.stdout + reset.stderr
    assert f'episode {episode + 1}' in reset.stdout
    probe.spin_until(lambda: topics['state'][-1].episode == episode + 1, 10, 'the reset')
    reset_state = next(s for s in topics['state'] if s.episode == episode + 1)
    assert np.allclose(reset_state.joint_position, robot.NOMINAL_POSTURE)
    assert np.allclose(reset_state.joint_velocity, 0.0)
    assert not reset_state.fallen
    assert abs(reset_state.foot_x) < 1e-4 and abs(reset_state.foot_pitch) < 1e-4
    # A new push is accepted after the reset: the node kept serving throughout.
    assert probe.call(Push, '/asim/push', push_request(fx=5.0, duration=0.05)).accepted


def test_zero_torque_from_a_perturbed_posture_falls_within_seconds(graph_factory):
    graph, probe = graph_factory('--only', 'sim', '--set', 'sim.initial_posture=[0.02,0.0,-0.785398,0.785398]')
    states = probe.record(RobotState, '/asim/robot_state', depth=10000)
    probe.spin_until(lambda: states and states[-1].fallen, 60, 'fallen')
    fall_time = stamp_ns(states[-1]) / 1e9
    assert fall_time < 5.0, fall_time


def run_lockstep_with_torque_sequence(graph_factory, steps: int) -> np.ndarray:
    graph, probe = graph_factory('--only', 'sim', '--mode', 'lockstep')
    pub = probe.node.create_publisher(JointTorque, '/asim/joint_torque', 100)
    positions: dict[int, list] = {}

    def answer(js: JointState):
        t = stamp_ns(js)
        positions[t] = list(js.position) + list(js.velocity)
        k = t // PERIOD_NS
        msg = JointTorque()
        msg.header.stamp = js.header.stamp
        msg.name = MOVING_JOINTS
        # A fixed torque sequence: a PD hold plus a slow excitation.
        q = np.array(js.position) - np.array(robot.NOMINAL_POSTURE)
        tau = -60.0 * q - 6.0 * np.array(js.velocity) + 2.0 * math.sin(0.01 * k)
        msg.effort = tau.tolist()
        pub.publish(msg)

    probe.node.create_subscription(JointState, '/joint_states', answer, 100)
    probe.spin_until(lambda: len(positions) >= steps, 120, f'{steps} lockstep steps')
    graph.stop()
    return np.array([positions[t] for t in sorted(positions)[:steps]])


def test_lockstep_runs_with_the_same_torques_are_identical(graph_factory):
    first = run_lockstep_with_torque_sequence(graph_factory, 1500)
    second = run_lockstep_with_torque_sequence(graph_factory, 1500)
    assert np.abs(first).max() > 0
    assert np.array_equal(first, second)
