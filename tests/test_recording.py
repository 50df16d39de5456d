"""Recording the real graph: a complete bag of a 30 s realtime run, read by an independent
reader, and a replay of its states and plans that makes fresh controllers give the recorded
answers again."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from asim_msgs.msg import JointTorque, LipTrajectory, MomentumRate, RobotState
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from asim_bag.bag import BagReader
from asim_ros.messages import peek_stamp_ns, stamp_ns
from rosbags_reader import decode_with_rosbags
from asim_experiments.harness import PROBE_NODE

PROBE = PROBE_NODE
PERIOD_NS = 1_000_000


def only_bag(folder: Path) -> Path:
    bags = sorted(folder.glob('*.mcap'))
    assert len(bags) == 1, bags
    return bags[0]


@pytest.mark.parametrize('compose', ['control', 'none'])
def test_a_30_s_realtime_run_is_recorded_completely(graph_factory, tmp_path, compose):
    bags = tmp_path / 'bags'
    graph, probe = graph_factory('--mode', 'realtime', '--duration', '30', '--bag-dir', str(bags),
                                 '--wait-for', PROBE, '--compose', compose)
    live = probe.record(RobotState, '/asim/robot_state', depth=5000)
    probe.spin_until(lambda: graph.proc.poll() is not None, 180, 'the 30 s run to end')
    assert graph.proc.returncode == 0, graph.log()[-3000:]
    path = only_bag(bags)

    reader = BagReader(path)
    assert not reader.truncated, reader.problem
    sequences: dict[str, list[int]] = {}
    for m in reader.messages():
        sequences.setdefault(m.topic, []).append(m.sequence)
    # Every topic of the contract that the proposed graph publishes is there, each one gap-free:
    # the publishers' sequence numbers run 1, 2, 3, ... up to the last message sent.
    # (/diagnostics has a publisher per node, so its sequence numbers interleave: not checked.)
    # From the first message on: the sim does not step before the recorder is subscribed, and
    # the publishers are transient local, so a recorder that matches a controller late still
    # receives what that controller sent before.
    for topic in ('/clock', '/joint_states', '/asim/robot_state', '/asim/lip_trajectory',
                  '/asim/momentum_rate', '/asim/certificate', '/asim/joint_torque'):
        seq = sorted(sequences.get(topic, []))
        assert seq, f'{topic} missing from the bag'
        assert seq == list(range(1, len(seq) + 1)), f'{topic}: gaps or a late start in {seq[:5]}...'

    decoded = decode_with_rosbags(path, {'/joint_states', '/asim/robot_state', '/diagnostics'})
    # Every node of the graph reported its status, the recorder and the markers node included.
    statuses = {s.name: s for m in decoded['/diagnostics'] for s in m.status}
    assert {'sim', 'mpc', 'interface', 'wbc', 'markers', 'recorder'} <= statuses.keys(), statuses.keys()
    recorder = {kv.key: kv.value for kv in statuses['recorder'].values}
    assert int(recorder['messages']) > 10_000 and int(recorder['missing']) == 0
    assert path.name in statuses['recorder'].message
    assert int({kv.key: kv.value for kv in statuses['markers'].values}['published']) > 100
    stamps = [stamp_ns(m) for m in decoded['/joint_states']]
    # One state per control period from the first to the last step, the last one included.
    assert stamps == list(range(0, 30_000 * PERIOD_NS + 1, PERIOD_NS))
    recorded = {stamp_ns(m): m for m in decoded['/asim/robot_state']}
    assert len(recorded) == 30_001
    compared = 0
    for msg in live:
        other = recorded[stamp_ns(msg)]
        for field in ('com_x', 'com_z', 'k', 'l_x', 'contact_fz', 'foot_pitch'):
            assert getattr(other, field) == getattr(msg, field), field
        assert list(other.joint_position) == list(msg.joint_position)
        compared += 1
    # The probe, a Python subscriber in this test's process, does not take every one of 30 000
    # states in 30 s on a busy machine (it keeps the newest 5000 when it falls behind); what it
    # took must equal what was recorded.
    assert compared > 10_000


def test_replayed_states_and_plans_reproduce_the_recorded_commands(graph_factory, tmp_path):
    bags = tmp_path / 'bags'
    graph, probe = graph_factory('--mode', 'lockstep', '--duration', '3', '--bag-dir', str(bags),
                                 '--set', 'mpc.template_offset_x=0.03')
    probe.spin_until(lambda: graph.proc.poll() is not None, 180, 'the recorded run to end')
    assert graph.proc.returncode == 0, graph.log()[-3000:]
    path = only_bag(bags)
    original = decode_with_rosbags(path, {'/asim/momentum_rate', '/asim/joint_torque'})

    # A fresh interface and wbc, fed only with the recorded states and plans, paced like
    # lockstep: the next state goes out once the previous one is answered. The order is causal,
    # by header stamp (a plan answers the state of its stamp), not the bag's order of reception.
    states, plans = {}, {}
    for m in BagReader(path).messages(topics=['/joint_states', '/asim/lip_trajectory']):
        (states if m.topic == '/joint_states' else plans)[peek_stamp_ns(m.data)] = m.data
    controllers, watcher = graph_factory('--only', 'interface,wbc', '--mode', 'lockstep')
    commands = watcher.record(MomentumRate, '/asim/momentum_rate', depth=10000)
    torques = watcher.record(JointTorque, '/asim/joint_torque', depth=10000)
    watcher.spin_until(lambda: watcher.node.count_publishers('/asim/joint_torque') > 0
                       and watcher.node.count_subscribers('/asim/lip_trajectory') > 0
                       and watcher.node.count_subscribers('/joint_states') >= 2,
                       60, 'the controllers to start')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    state_pub = watcher.node.create_publisher(JointState, '/joint_states', qos)
    plan_pub = watcher.node.create_publisher(LipTrajectory, '/asim/lip_trajectory', qos)
    watcher.spin_until(lambda: state_pub.get_subscription_count() >= 2 and plan_pub.get_subscription_count() >= 1,
                       60, 'the controllers to subscribe')

    def answered(t):
        return bool(torques) and stamp_ns(torques[-1]) >= t

    def send(t):
        state_pub.publish(states[t])             # the recorded bytes, unchanged
        if t in plans:
            plan_pub.publish(plans[t])

    stamps = sorted(states)
    # Like the sim, repeat the first state (and its plan) until it is answered: the fresh
    # controllers may still be discovering the publishers (and one another).
    for _ in range(30):
        send(stamps[0])
        try:
            watcher.spin_until(lambda: answered(stamps[0]), 1.0, 'the first answer')
            break
        except AssertionError:
            pass
    for t in stamps:
        if t != stamps[0]:
            send(t)
        try:
            watcher.spin_until(lambda: answered(t), 20.0, f'the answer to the state at {t} ns')
        except AssertionError as exc:
            # Once, a fresh interface took the first state but never a plan of this writer:
            # what each side had matched, and the controllers' counts (printed as they stop),
            # say where it stuck.
            matched = (f'readers matched by the state writer {state_pub.get_subscription_count()}, '
                       f'by the plan writer {plan_pub.get_subscription_count()}')
            controllers.stop()
            raise AssertionError(f'{exc}; {matched}; {len(commands)} commands and {len(torques)} torques '
                                 f'received; the controllers log:\n{controllers.log_path.read_text()[-3000:]}') from None

    recorded_u = {stamp_ns(m): (m.k_dot, m.l_x_dot, m.l_z_dot) for m in original['/asim/momentum_rate']}
    recorded_tau = {stamp_ns(m): list(m.effort) for m in original['/asim/joint_torque']}
    replayed_u = {stamp_ns(m): (m.k_dot, m.l_x_dot, m.l_z_dot) for m in commands}
    replayed_tau = {stamp_ns(m): list(m.effort) for m in torques}
    common = sorted(set(recorded_u) & set(replayed_u))
    assert len(common) > 0.99 * len(recorded_u), (len(common), len(recorded_u))
    for t in common:
        assert np.allclose(replayed_u[t], recorded_u[t], rtol=1e-9, atol=1e-9), t
    common_tau = sorted(set(recorded_tau) & set(replayed_tau))
    assert len(common_tau) > 0.99 * len(recorded_tau)
    # Torques agree to 1e-3 relative, not bit for bit: pinocchio's data object carries part of
    # its history from one computation to the next (measured up to ~6e-4 relative).
    for t in common_tau:
        assert np.allclose(replayed_tau[t], recorded_tau[t], rtol=1e-3, atol=1e-3), t
    # The run did something worth reproducing: the template offset pulls the robot.
    assert max(abs(u[1]) for u in recorded_u.values()) > 0.01
