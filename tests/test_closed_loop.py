"""The proposed framework in closed loop, started through scripts/run.sh: balance in both
modes, the certificate on recorded data, and push recovery."""
from __future__ import annotations

import math

import numpy as np
import pytest
from asim_msgs.msg import Certificate, LipTrajectory, MomentumRate, RobotState
from asim_msgs.srv import Push

from asim_interface.robot_models import template_and_contact
from asim_ros.config import yaml_parameters
from asim_interface.template import capture_impulse_limit
from asim_sim.balance import RecoveryCriteria
from asim_ros import topics
from asim_ros.messages import PUBLISH_QOS, ns_from_stamp, stamp_ns
from asim_experiments.harness import PROBE_NODE

PROBE = PROBE_NODE
TEMPLATE, CONTACT = template_and_contact(yaml_parameters('sim')['friction'])


def start(graph_factory, mode: str, seconds: float, *extra: str, record=()):
    """The proposed graph for `seconds` of sim time, recording the `(type, topic)` pairs; it
    waits for this probe, which subscribes the robot state last, so that it sees every topic
    from the first step. Returns the graph, the probe and the recorded lists."""
    graph, probe = graph_factory('--mode', mode, '--duration', str(seconds), '--no-record',
                                 '--wait-for', PROBE, *extra)
    # The sim waits for this probe, but the other nodes' writers may match it a little later (in
    # lockstep at 2x, seconds of simulation later): they then send what they kept (their 5000 deep
    # history) at once, and a reader shallower than that would keep only the end of the burst.
    depth = 2 * PUBLISH_QOS.depth
    lists = {}
    for msg_type, topic in sorted(record, key=lambda r: r[1] == topics.ROBOT_STATE):
        lists[topic] = probe.record(msg_type, topic, depth=depth)
    if topics.ROBOT_STATE not in lists:
        probe.announce(RobotState, topics.ROBOT_STATE)
    return graph, probe, [lists[topic] for _, topic in record]


def assert_standing_at_the_centre(state: RobotState):
    assert not state.fallen, state.fallen_reason
    assert abs(state.com_x - (state.foot_x + CONTACT.sole_centre)) < 0.02, state.com_x
    assert abs(state.foot_pitch) < math.radians(0.5)
    assert state.in_contact


@pytest.mark.parametrize('mode, compose', [('lockstep', 'control'), ('realtime', 'control'),
                                           ('realtime', 'none')])
def test_balances_for_30_s(graph_factory, mode, compose):
    graph, probe, (states,) = start(graph_factory, mode, 30.0, '--compose', compose,
                                    record=[(RobotState, '/asim/robot_state')])
    probe.spin_until(lambda: graph.proc.poll() is not None, 400, 'the 30 s run to end')
    assert graph.proc.returncode == 0, graph.log()
    # The last states may still be on their way to the probe when the graph has exited.
    probe.spin_until(lambda: states and stamp_ns(states[-1]) >= 29.9e9, 30, 'the last states')
    assert not any(s.fallen for s in states)
    assert_standing_at_the_centre(states[-1])


def test_certificate_holds_on_recorded_data(graph_factory):
    """The template starts 5 cm from the robot: error <= V at every step, and V decays at least
    at the certified rate wherever no push or contact violation restarted the bound."""
    graph, probe, (certs, commands) = start(
        graph_factory, 'lockstep', 6.0, '--set', 'mpc.template_offset_x=0.05',
        record=[(Certificate, '/asim/certificate'), (MomentumRate, '/asim/momentum_rate')])
    probe.spin_until(lambda: graph.proc.poll() is not None, 300, 'the run to end')
    # DDS discovery between this probe and the interface can take a second: the check runs on
    # whatever part of the run was received, which must be most of it.
    assert len(certs) >= 4000
    error = np.array([c.error for c in certs])
    v = np.array([c.v for c in certs])
    assert np.all(error <= v * (1 + 1e-9) + 1e-12)
    # The offset is really there at the start, and the robot converges to the template.
    if stamp_ns(certs[0]) == 0:
        assert error[0] == pytest.approx(0.05, abs=1e-3)
    assert v[0] > 0.02
    assert v[-1] < 0.1 * v[0]
    lam = certs[0].lambda_rate
    segments: dict[int, list] = {}
    for c in certs:
        segments.setdefault(ns_from_stamp(c.bound_start), []).append(c)
    longest = max(segments.values(), key=len)
    assert len(longest) > 4000, [len(s) for s in segments.values()]
    for segment in segments.values():
        t0 = stamp_ns(segment[0]) / 1e9
        v0 = segment[0].v
        for c in segment:
            t = stamp_ns(c) / 1e9
            assert c.v <= v0 * math.exp(-lam * (t - t0)) * 1.05 + 1e-3, (t, c.v, v0)
    # The interface used the template the MPC planned (same stamps, no stale plans).
    assert not any(m.plan_stale for m in commands)


@pytest.mark.parametrize('compose', ['control', 'none'])
def test_push_of_half_the_lip_capture_impulse_is_recovered(graph_factory, compose):
    j_lip = capture_impulse_limit(TEMPLATE, CONTACT.half_length)
    assert 4.0 < j_lip < 5.5
    graph, probe, (states, plans) = start(graph_factory, 'lockstep', 7.0, '--compose', compose, record=[
        (RobotState, '/asim/robot_state'), (LipTrajectory, '/asim/lip_trajectory')])
    request = Push.Request()
    request.body = 'link3'
    request.point.z = 1.0          # the top of the trunk, at the arms' joint
    request.duration = 0.1
    request.force.x = 0.5 * j_lip / request.duration
    # Scheduled in simulation time: at 2x lockstep the probe may see the states seconds late,
    # and a push sent "now" would then land too late to settle before the run ends.
    request.start_time = 2.0
    response = probe.call(Push, '/asim/push', request)
    assert response.accepted, response.message
    probe.spin_until(lambda: graph.proc.poll() is not None, 300, 'the run to end')
    probe.spin_until(lambda: stamp_ns(states[-1]) >= 6.99e9, 30, 'the last states')
    pushed = [s for s in states if s.push_active]
    assert pushed, 'the push was never applied'
    assert abs(stamp_ns(pushed[0]) - 2.0e9) <= 1e6, stamp_ns(pushed[0])
    assert not any(s.fallen for s in states if stamp_ns(s) < 2.0e9), 'fell before the push'
    push_end = stamp_ns(pushed[-1]) / 1e9 + 0.001
    recovered, why = RecoveryCriteria().assess_states(states, push_end, CONTACT.sole_centre, TEMPLATE.mass)
    assert recovered, why
    speed = np.array([s.l_x for s in states]) / TEMPLATE.mass
    # The push really moved the robot.
    assert np.max(np.abs(speed)) > 0.1
    assert all(p.converged for p in plans)
