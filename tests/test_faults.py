"""Faults across the graph, started as a user would (scripts/run.sh, one node per script where a
node must be killed or started on its own): start order, a killed and restarted MPC, the
watchdogs, malformed messages on every subscribed topic, parameters out of range."""
from __future__ import annotations

import math
import os
import random
import signal
import time

import numpy as np
import pytest
from asim_msgs.msg import (AnchorReport, Certificate, JointTorque, LateTorque, LipTrajectory, MomentumRate, PushEvent,
                           RobotState)
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from asim_experiments.harness import PROBE_NODE, ROOT, unique_domain_id
from asim_ros.config import yaml_parameters
from asim_ros.diagnostics import latest_statuses
from asim_ros.messages import history_qos, ns_from_stamp, stamp_from_ns, stamp_ns
from asim_description.robot import ACTUATED_JOINTS


PROBE = PROBE_NODE
NODES = ('sim', 'mpc', 'interface', 'wbc')


def pause(probe, seconds: float):
    """Let `seconds` of wall time pass while the probe keeps receiving (part of a scenario:
    a staggered start, an outage), never to wait for a condition."""
    deadline = time.monotonic() + seconds
    probe.spin_until(lambda: time.monotonic() >= deadline, seconds + 5, 'the pause')


def start_graph(graph_factory, order, domain, mode, sim_args=()):
    """Each node of `order` through its own scripts/run.sh, in that order, in one domain; the sim
    waits for the other nodes and the probe before its first step. The probe (of the first
    graph) records the robot state and /diagnostics from the start."""
    graphs, probe, states, diagnostics = {}, None, None, None
    for node in order:
        args = ['--only', node, '--mode', mode]
        if node == 'sim':
            args += [a for n in NODES if n != 'sim' for a in ('--wait-for', n)]
            args += ['--wait-for', PROBE, *sim_args]
        graph, p = graph_factory(*args, domain_id=domain)
        graphs[node] = graph
        if probe is None:
            probe = p
            diagnostics = probe.record(DiagnosticArray, '/diagnostics', depth=1000)
            states = probe.record(RobotState, '/asim/robot_state', depth=20000)   # last: the sim waits for it
    return graphs, probe, states, diagnostics


def kill_node(graph, node: str):
    """kill -9 the node process (its run.sh then exits too)."""
    os.kill(graph.node_pids()[node], signal.SIGKILL)
    graph.wait(30)


# The sim's control period (ns): one state a period.
PERIOD_NS = int(round(yaml_parameters('sim')['control_period'] * 1e9))


def start_watchdog_graph(graph_factory):
    """The chain and the mpc, a process each, in lockstep with a short wait for a missing answer
    (`lockstep_timeout` 50 ms), so that steps without a node's answer come quickly; as
    start_graph."""
    return start_graph(graph_factory, list(NODES), unique_domain_id(), 'lockstep',
                       ('--set', 'sim.lockstep_timeout=0.05'))


def never_fell(states):
    fallen = [m for m in states if m.fallen]
    assert not fallen, f'fell at {stamp_ns(fallen[0]) / 1e9:.3f} s: {fallen[0].fallen_reason}'


def test_nodes_started_in_any_order_balance(graph_factory):
    order = list(NODES)
    seed = random.randrange(1 << 16)
    rng = random.Random(seed)
    rng.shuffle(order)
    print(f'start order {order} (seed {seed})')
    domain = unique_domain_id()
    graphs, probe, states = {}, None, None
    for node in order:
        part, p, s, _ = start_graph(graph_factory, [node], domain, 'realtime', ('--duration', '6'))
        graphs.update(part)
        if probe is None:
            probe, states = p, s
        pause(probe, rng.uniform(0.2, 1.5))     # the next node joins a graph already up
    sim = graphs['sim']
    probe.spin_until(lambda: sim.proc.poll() is not None, 120, 'the 6 s run to end')
    assert sim.proc.returncode == 0, sim.log()[-3000:]
    # The last states may still be on their way to the probe when the sim has exited.
    probe.spin_until(lambda: states and stamp_ns(states[-1]) >= 5.9e9, 30, 'the last states')
    never_fell(states)
    assert max(abs(m.com_x - states[0].com_x) for m in states) < 0.05
    for node, graph in graphs.items():
        if node != 'sim':
            assert graph.proc.poll() is None, f'{node} exited: {graph.log()[-2000:]}'


def test_a_killed_mpc_restarted_rejoins_and_the_robot_keeps_balancing(graph_factory):
    domain = unique_domain_id()
    graphs, probe, states, diagnostics = start_graph(
        graph_factory, ['sim', 'interface', 'wbc', 'mpc'], domain, 'lockstep')
    commands = probe.record(MomentumRate, '/asim/momentum_rate', depth=20000)
    plans = probe.record(LipTrajectory, '/asim/lip_trajectory', depth=2000)
    # The probe's plan reader is matched some time after the graph is up, and lockstep may run
    # 1.5 s of simulation before that: wait for plans too.
    probe.spin_until(lambda: plans and states and stamp_ns(states[-1]) > 1.5e9, 120,
                     '1.5 s of simulation and plans at the probe')
    kill_node(graphs['mpc'], 'mpc')
    pause(probe, 0.5)                                       # the outage
    # The probe sees the graph a little late: what the killed mpc sent has arrived by now, and
    # its last plan says when it went.
    old_plans = len(plans)
    killed_at = stamp_ns(plans[-1])
    restarted, _ = graph_factory('--only', 'mpc', '--mode', 'lockstep', domain_id=domain)
    probe.spin_until(lambda: len(plans) > old_plans, 60, 'a plan from the restarted mpc')
    back_at = stamp_ns(plans[old_plans])
    # The interface follows the new plans once it has discovered the new mpc (which can take a
    # few seconds of wall time here; meanwhile it keeps answering on the held template).
    probe.spin_until(lambda: commands and ns_from_stamp(commands[-1].plan_stamp) > killed_at, 60,
                     'the interface to use a plan of the restarted mpc')
    followed_at = stamp_ns(commands[-1])
    probe.spin_until(lambda: stamp_ns(states[-1]) > followed_at + 1e9, 120, '1 s on the new plans')

    outage = [m for m in commands if killed_at < stamp_ns(m) < back_at]
    stale = [m for m in outage if m.plan_stale]
    first_new = plans[old_plans]
    print(f'mpc gone from {killed_at / 1e9:.3f} s to {back_at / 1e9:.3f} s of sim time, followed again '
          f'from {followed_at / 1e9:.3f} s; '
          f'{len(stale)} of {len(outage)} commands on the held template; '
          f'CoM moved at most {1e3 * max(abs(m.com_x - states[0].com_x) for m in states):.1f} mm')
    never_fell(states)
    if back_at - killed_at > 0.15e9:        # longer than the interface's plan_timeout (0.1 s)
        assert stale, 'the interface did not hold the template while the plan was stale'
    assert first_new.template_reset                        # the new mpc starts from the measurement
    # and the interface keeps following it (a freshly started mpc on a loaded machine may miss
    # the interface's lockstep wait once or twice: a few stale commands, never a lasting hold)
    late = [m for m in commands if stamp_ns(m) > followed_at]
    assert late and not late[-1].plan_stale
    assert sum(m.plan_stale for m in late) <= 0.05 * len(late), sum(m.plan_stale for m in late)
    assert graphs['sim'].proc.poll() is None and graphs['interface'].proc.poll() is None


def test_watchdogs_hold_the_template_damp_the_joints_and_count_missing_answers(graph_factory):
    graphs, probe, states, diagnostics = start_watchdog_graph(graph_factory)
    torques = probe.record(JointTorque, '/asim/joint_torque', depth=20000)
    joints = probe.record(JointState, '/joint_states', depth=20000)
    commands = probe.record(MomentumRate, '/asim/momentum_rate', depth=20000)
    probe.spin_until(lambda: states and stamp_ns(states[-1]) > 1.0e9, 120, '1 s of simulation')

    # Without plans the interface holds the template at rest and says so.
    kill_node(graphs['mpc'], 'mpc')
    probe.spin_until(lambda: commands and commands[-1].plan_stale, 60, 'commands on a held template')
    probe.spin_until(lambda: 'stale' in latest_statuses(diagnostics).get('interface', {}).get('message', '')
                     and int(latest_statuses(diagnostics)['interface']['stale_plan']) > 0,
                     30, 'the interface to report the stale plan')

    kill_node(graphs['interface'], 'interface')

    # The probe sees the graph a little late: count from the interface's last command (none
    # comes after it is gone), plus the wbc's command_timeout (0.05 s).
    def after_last_command():
        last_command = max(stamp_ns(m) for m in commands)
        return [m for m in torques if stamp_ns(m) > last_command + 0.06e9]
    probe.spin_until(lambda: len(after_last_command()) > 200, 60, 'steps without the interface')
    # The wbc answers with pure joint damping, tau = -d qdot, once the commands are stale.
    damping = 5.0                                           # wbc.yaml watchdog_damping
    velocity = {stamp_ns(m): np.array(m.velocity) for m in joints}
    damped = [m for m in after_last_command() if stamp_ns(m) in velocity]
    assert len(damped) > 100
    for m in damped:
        assert np.allclose(m.effort, -damping * velocity[stamp_ns(m)], atol=1e-9), stamp_ns(m)
    probe.spin_until(lambda: 'stale' in latest_statuses(diagnostics).get('wbc', {}).get('message', '')
                     and int(latest_statuses(diagnostics)['wbc']['watchdog']) > 100,
                     30, 'the wbc to report stale commands and count its damping answers')

    # Without the wbc no answer comes: the sim counts every step as missing and goes on.
    kill_node(graphs['wbc'], 'wbc')
    gone_at = stamp_ns(states[-1])
    probe.spin_until(lambda: stamp_ns(states[-1]) > gone_at + 0.02e9, 60, 'steps without answers')
    probe.spin_until(lambda: int(latest_statuses(diagnostics).get('sim', {}).get('missing', 0)) > 10,
                     30, 'the sim to count missing answers')
    assert graphs['sim'].proc.poll() is None


def test_steps_taken_without_the_wbc_answer_restart_the_certified_bound(graph_factory):
    graphs, probe, states, diagnostics = start_watchdog_graph(graph_factory)
    late = probe.record(LateTorque, '/asim/late_torque', depth=20000)
    certificates = probe.record(Certificate, '/asim/certificate', depth=20000)
    probe.spin_until(lambda: states and stamp_ns(states[-1]) > 0.5e9, 120, '0.5 s of simulation')
    # The wbc paused (SIGSTOP) until the sim has taken 20 steps of 50 ms without its answer, then
    # resumed. The probe's view of the sim lags it, by several steps on a loaded machine, so the
    # pause is judged by the run it opens, not by the state the probe had when it began. While
    # the wbc is stopped no run can end.
    paused_at = stamp_ns(states[-1])
    wbc = graphs['wbc'].node_pids()['wbc']

    def open_run():
        begun, ended = announced_runs(late)[-1]
        return begun if begun is not None and ended is None and stamp_ns(begun) >= paused_at else None
    os.kill(wbc, signal.SIGSTOP)
    try:
        probe.spin_until(lambda: open_run() is not None and stamp_ns(states[-1]) > stamp_ns(open_run()) + 20e6,
                         60, 'steps taken without the wbc')
        begun = open_run()
    finally:
        os.kill(wbc, signal.SIGCONT)
    # That run starts at the first state the wbc did not answer, held on its answer to the state
    # before: in lockstep the sim steps on from a state only with its answer or after the
    # timeout. (On a loaded machine an answer may miss its 50 ms at other times too: such runs
    # are announced as well, and judged by the last check.)

    def end_of_run():
        return next(e for b, e in announced_runs(late) if b is begun)
    probe.spin_until(lambda: end_of_run() is not None, 60, 'the end of the run')
    ended = end_of_run()
    first, end = stamp_ns(begun), stamp_ns(ended)
    assert end >= first + 20 * PERIOD_NS
    probe.spin_until(lambda: certificates and stamp_ns(certificates[-1]) > end + 20e6, 60, 'certificates after it')
    assert begun.late and not begun.missing and ns_from_stamp(begun.held_from) == first - PERIOD_NS
    # Each certificate of a later state restarts the bound there, up to the run's end; the
    # announcement may reach the interface one certificate late (another process), so the first
    # two are not judged.
    during = [c for c in certificates if first + 2e6 < stamp_ns(c) <= end]
    assert len(during) >= 10
    for c in during:
        assert c.restart_reason == 'late torque' and ns_from_stamp(c.bound_start) == stamp_ns(c), stamp_ns(c)
        assert c.holds
    # And no other certificate restarts for that reason: each one lies in an announced run, or
    # just after its end (the end too may arrive a certificate late).
    runs = [(stamp_ns(b), stamp_ns(e) if e is not None else 1 << 62) for b, e in announced_runs(late)]
    restarted = [stamp_ns(c) for c in certificates
                 if c.restart_reason == 'late torque' and ns_from_stamp(c.bound_start) == stamp_ns(c)]
    for t in restarted:
        assert any(b < t <= e + 5_000_000 for b, e in runs), (t, runs)
    probe.spin_until(lambda: int(latest_statuses(diagnostics).get('interface', {}).get('late_torque_runs', 0)) >= 1,
                     30, 'the interface to count the run')
    never_fell(states)


def test_an_interface_started_during_a_run_of_late_steps_restarts_every_certificate(graph_factory):
    # The sim alone, no wbc ever: from its first step on one run of steps taken with zeros. The
    # robot stands at its nominal posture, an equilibrium without torque (friction 1 so that the
    # sole does not creep meanwhile), when the interface joins.
    domain = unique_domain_id()
    _, probe = graph_factory('--only', 'sim', '--mode', 'realtime', '--set', 'all.friction=1.0', domain_id=domain)
    late = probe.record(LateTorque, '/asim/late_torque', depth=100)
    clock = probe.record(Clock, '/clock', depth=100)
    probe.spin_until(lambda: late and clock and ns_from_stamp(clock[-1].clock) > 0.3e9, 60, 'the sim running alone')
    assert len(late) == 1 and late[0].late and late[0].missing
    # The planner and the interface join later; the interface has to learn of the run from the
    # sim's history.
    certificates = probe.record(Certificate, '/asim/certificate', depth=5000)
    graph_factory('--only', 'mpc,interface', '--mode', 'realtime', '--set', 'all.friction=1.0', domain_id=domain)
    probe.spin_until(lambda: len(certificates) > 100, 60, 'certificates')
    later = certificates[1:]      # the first starts the bound (reason reset: the mpc's first plan)
    assert all(ns_from_stamp(c.bound_start) == stamp_ns(c) for c in later)
    assert sum(c.restart_reason == 'late torque' for c in later) >= 0.9 * len(later), \
        {r: sum(c.restart_reason == r for c in later) for r in {c.restart_reason for c in later}}


def announced_runs(late: list) -> list:
    """[(the announcement that began a run, the one that ended it or None)] from /asim/late_torque;
    [(None, None)] before the first."""
    runs = []
    for m in late:
        if m.late and (not runs or runs[-1][1] is not None):
            runs.append((m, None))
        elif not m.late and runs and runs[-1][1] is None:
            runs[-1] = (runs[-1][0], m)
    return runs or [(None, None)]


# -- malformed messages on every subscribed topic ---------------------------------------------------

def malformed_messages(t_ns: int):
    """(topic, message, what is wrong) for every topic a node subscribes; t_ns is the newest sim
    time seen, so that out-of-order stamps are in the past (a future stamp is not malformed)."""
    old = stamp_from_ns(max(t_ns - 500_000_000, 0) // 10_000_000 * 10_000_000)
    now = stamp_from_ns(t_ns)
    names = list(ACTUATED_JOINTS)
    out = []

    def joint_state(stamp, name, position, velocity):
        m = JointState(name=name, position=position, velocity=velocity, effort=[0.0] * len(name))
        m.header.stamp = stamp
        return m
    out += [('/joint_states', joint_state(now, names, [0.1] * 3, [0.0] * 4), 'wrong length'),
            ('/joint_states', joint_state(now, names, [math.nan] * 4, [0.0] * 4), 'NaN'),
            ('/joint_states', joint_state(now, ['hip', 'knee', 'a', 'b'], [0.0] * 4, [0.0] * 4), 'unknown names'),
            ('/joint_states', joint_state(old, names, [0.3, -0.3, 0.0, 0.0], [0.0] * 4), 'old stamp')]

    def robot_state(stamp, q, v):
        m = RobotState(joint_position=q, joint_velocity=v)
        m.header.stamp = stamp
        return m
    # Its arrays have a fixed length (float64[4]): rclpy serializes a shorter one by reading past
    # its end, so a wrong length cannot be sent as such; non-finite values can.
    out += [('/asim/robot_state', robot_state(old, [math.nan] * 4, [0.0] * 4), 'NaN'),
            ('/asim/robot_state', robot_state(old, [0.0] * 4, [math.inf] * 4), 'infinite'),
            ('/asim/robot_state', robot_state(old, [0.3, -0.3, 0.0, 0.0], [0.0] * 4), 'old stamp')]

    def plan(stamp, n, t=None, x=0.0):
        m = LipTrajectory(replan_period=0.01)
        m.header.stamp = stamp
        m.t = t if t is not None else [0.04 * i for i in range(n + 1)]
        m.lip_x, m.lip_l_x, m.u_lip = [x] * (n + 1), [0.0] * (n + 1), [x] * n
        return m
    bad_length = plan(now, 5)
    bad_length.u_lip = [0.0]
    out += [('/asim/lip_trajectory', bad_length, 'wrong length'),
            ('/asim/lip_trajectory', plan(now, 5, x=math.nan), 'NaN'),
            ('/asim/lip_trajectory', plan(now, 5, t=[0.0] * 6), 'knot times not increasing'),
            ('/asim/lip_trajectory', plan(old, 5, x=0.3), 'old stamp')]

    def rate(stamp, k):
        m = MomentumRate(k_dot=k, l_x_dot=5.0, l_z_dot=0.0)
        m.header.stamp = stamp
        return m
    out += [('/asim/momentum_rate', rate(now, math.nan), 'NaN'),
            ('/asim/momentum_rate', rate(old, 3.0), 'old stamp')]

    def torque(stamp, name, effort):
        m = JointTorque(name=name, effort=effort)
        m.header.stamp = stamp
        return m
    out += [('/asim/joint_torque', torque(now, names, [1.0] * 3), 'wrong length'),
            ('/asim/joint_torque', torque(now, ['hip', 'knee', 'a', 'b'], [1.0] * 4), 'unknown names'),
            ('/asim/joint_torque', torque(now, names, [math.nan] * 4), 'NaN'),
            ('/asim/joint_torque', torque(old, names, [20.0] * 4), 'old stamp')]

    push = PushEvent(body='link3', duration=math.nan)
    push.header.stamp = now
    negative = PushEvent(body='link3', duration=-1.0)
    negative.header.stamp = now
    out += [('/asim/push_event', push, 'NaN'), ('/asim/push_event', negative, 'negative duration')]

    def anchor_report(stage, u):
        m = AnchorReport(stage=stage, exact=False, u_task=u, u_task_interface=[0.0] * 3)
        m.header.stamp = now
        return m
    out += [('/asim/anchor', anchor_report('relaxed', [math.nan, 0.0, 0.0]), 'NaN'),
            ('/asim/anchor', anchor_report('', [0.0] * 3), 'no stage')]
    before_time = LateTorque()
    before_time.header.stamp.sec = -1
    out += [('/asim/late_torque', before_time, 'negative stamp')]
    return out


def test_malformed_messages_on_every_topic_are_dropped_and_counted(graph_factory, tmp_path):
    graph, probe = graph_factory('--mode', 'lockstep', '--duration', '4', '--no-record', '--wait-for', PROBE)
    diagnostics = probe.record(DiagnosticArray, '/diagnostics', depth=1000)
    states = probe.record(RobotState, '/asim/robot_state', depth=20000)   # last: the sim waits for it
    probe.spin_until(lambda: states and stamp_ns(states[-1]) > 1.0e9, 120, '1 s of simulation')
    # Transient local, as the graph's own publishers are: a writer that is not would not match the
    # interface's transient-local reader of /asim/late_torque.
    qos = history_qos(100)
    kinds = malformed_messages(0)
    publishers = {topic: probe.node.create_publisher(type(msg), topic, qos) for topic, msg, _ in kinds}
    probe.spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers.values()), 30,
                     'every fuzzed topic to have its subscribers')
    sent, newest, rounds = 0, 0, 0
    while graph.proc.poll() is None and newest < 3.5e9:
        newest = max(stamp_ns(m) for m in states[-50:] if m.header.frame_id == 'world')
        by_topic: dict[str, list] = {}
        for topic, msg, _ in malformed_messages(newest):
            by_topic.setdefault(topic, []).append(msg)
        for topic, msgs in by_topic.items():       # one of each topic per round, kinds in turn
            publishers[topic].publish(msgs[rounds % len(msgs)])
            sent += 1
        rounds += 1
        pause(probe, 0.01)
    print(f'{sent} malformed messages sent in {rounds} rounds')
    assert rounds >= 20, 'too few rounds to judge the counters'
    probe.spin_until(lambda: graph.proc.poll() is not None, 120, 'the run to end')
    assert graph.proc.returncode == 0, graph.log()[-3000:]
    probe.spin_until(lambda: stamp_ns(states[-1]) >= 3.99e9, 30, 'the last states')
    states = [m for m in states if m.header.frame_id == 'world']   # the sim's, not the fuzzed ones
    never_fell(states)
    assert max(abs(m.com_x - states[0].com_x) for m in states) < 0.02
    diag = latest_statuses(diagnostics)
    # Every node of the control chain counted what it dropped. How many of the fuzzed messages
    # each one read is not fixed: they share keep-last queues with the 1 kHz stream of the sim at
    # 2x real time (the composed sim reads torques from other processes only while it waits for a
    # plan), so a burst may push some out before they are read. The mpc, which parses only the
    # states of its replanning instants and runs in a process of its own, lost every fuzzed state
    # that way in some runs of a busy machine: its count is checked alone, below.
    assert int(diag['sim']['dropped_torques']) > 0
    assert int(diag['sim']['missing']) == 0, graph.log()[-6000:]       # and no real answer was pushed out by them
    for node in ('interface', 'wbc'):
        assert int(diag[node]['dropped']) > 0, (node, diag[node])


def test_malformed_states_are_dropped_and_counted_by_the_mpc(graph_factory):
    # The mpc alone, with nothing but malformed states on its topic (stamped on replanning
    # instants, so that it parses them): it drops and counts every one, plans nothing, and stays up.
    graph, probe = graph_factory('--only', 'mpc', '--mode', 'lockstep')
    diagnostics = probe.record(DiagnosticArray, '/diagnostics', depth=1000)
    plans = probe.record(LipTrajectory, '/asim/lip_trajectory', depth=100)
    publisher = probe.node.create_publisher(RobotState, '/asim/robot_state',
                                            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    probe.spin_until(lambda: publisher.get_subscription_count() > 0, 30, 'the mpc to subscribe')
    kinds = [RobotState(joint_position=[math.nan] * 4, joint_velocity=[0.0] * 4),
             RobotState(joint_position=[0.0] * 4, joint_velocity=[math.inf] * 4)]
    rounds = 5
    for i in range(rounds):
        for m in kinds:
            m.header.stamp = stamp_from_ns((i + 1) * 10_000_000)
            publisher.publish(m)
        pause(probe, 0.02)
    # With no state to plan on, the mpc reports once a second of silence.
    probe.spin_until(lambda: int(latest_statuses(diagnostics).get('mpc', {}).get('dropped', 0)) >= rounds * len(kinds),
                     30, 'the mpc to count the malformed states')
    assert int(latest_statuses(diagnostics)['mpc']['dropped']) == rounds * len(kinds)
    assert int(latest_statuses(diagnostics)['mpc']['solves']) == 0 and not plans
    assert graph.proc.poll() is None, graph.log()[-3000:]


# -- parameters out of range ------------------------------------------------------------------------

@pytest.mark.parametrize('node, setting, parameter', [
    ('interface', 'interface.design_decay_rate=0.0', 'design_decay_rate'),
    ('interface', 'interface.design_decay_rate=-0.5', 'design_decay_rate'),
    ('mpc', 'mpc.horizon_steps=0', 'horizon_steps'),
    ('wbc', 'all.torque_limit=-10.0', 'torque_limit'),
    ('sim', 'all.friction=-0.2', 'friction'),
    ('mpc', 'mpc.framework=hybrid', 'framework'),
    ('wbc', 'wbc.framework=hybrid', 'framework'),
])
def test_a_parameter_out_of_range_stops_the_node_naming_it(graph_factory, node, setting, parameter):
    graph, _ = graph_factory('--only', node, '--set', setting)
    assert graph.wait(60) != 0
    log = graph.log()
    assert parameter in log and 'Traceback' not in log, log[-2000:]


def test_the_parameters_run_sh_writes_pass_its_own_check():
    # The launcher writes some parameters itself (framework, mode, the bag path...); a --set of
    # one of them must not be refused, so the check has to know each.
    from asim_ros.config import known_parameters
    from asim_ros.graph import NODES
    from asim_ros.launch import Options, run_parameters
    nodes = list(NODES)
    written = set().union(*(p.keys() for p in run_parameters(Options(viewer=True), nodes, ROOT / 'bags').values()))
    assert {'framework', 'mode', 'duration', 'bag_dir', 'lockstep_nodes', 'viewer'} <= written
    known = set().union(*(known_parameters(n, ROOT)[0] for n in nodes))
    assert written <= known, written - known


def test_a_misspelt_parameter_is_refused_before_any_node_starts(graph_factory):
    # A node takes a parameter-file entry it does not declare without a word.
    graph, _ = graph_factory('--duration', '2', '--set', 'mpc.horizon_step=10')
    assert graph.wait(60) == 2
    log = graph.log()
    assert "mpc has no parameter 'horizon_step'" in log and 'framework=' not in log, log[-2000:]


def test_a_killed_control_process_is_reported_and_a_restarted_one_rejoins(graph_factory):
    """Composed, sim, interface and wbc are one process: killing it stops all three at once (the
    robot is gone with its simulator). The mpc, in its own process, says so on /diagnostics; a
    restarted control process starts a new simulation from the initial state, and the mpc plans
    for it from its measured state."""
    domain = unique_domain_id()
    control, probe = graph_factory('--only', 'sim,interface,wbc', '--mode', 'realtime',
                                   '--wait-for', 'mpc', '--wait-for', PROBE, domain_id=domain)
    states = probe.record(RobotState, '/asim/robot_state', depth=20000)
    diagnostics = probe.record(DiagnosticArray, '/diagnostics', depth=1000)
    plans = probe.record(LipTrajectory, '/asim/lip_trajectory', depth=2000)
    planner, _ = graph_factory('--only', 'mpc', '--mode', 'realtime', domain_id=domain)
    probe.spin_until(lambda: states and stamp_ns(states[-1]) >= 2e9, 120, '2 s of simulation')
    pids = control.node_pids()
    assert pids['sim'] == pids['interface'] == pids['wbc'], pids
    kill_node(control, 'sim')
    probe.spin_until(lambda: 'no robot state' in latest_statuses(diagnostics).get('mpc', {}).get('message', ''),
                     30, 'the mpc to report that the control process is gone')
    assert latest_statuses(diagnostics)['mpc']['level'] == 1     # WARN

    before, plans_before = len(states), len(plans)
    restarted, _ = graph_factory('--only', 'sim,interface,wbc', '--mode', 'realtime',
                                 '--wait-for', 'mpc', domain_id=domain)
    probe.spin_until(lambda: len(states) > before and stamp_ns(states[-1]) >= 3e9, 120,
                     '3 s of the restarted simulation')
    new = states[before:]
    assert stamp_ns(new[0]) < 1e9, f'first state at {stamp_ns(new[0]) / 1e9:.3f} s: not a new simulation'
    never_fell(new)
    drift = max(abs(m.com_x - new[0].com_x) for m in new)
    assert drift < 0.05, f'the CoM moved {drift:.3f} m'
    new_plans = plans[plans_before:]
    assert new_plans and new_plans[0].template_reset, (
        f'the mpc did not plan anew from the new sim: {len(new_plans)} plans since, the first at '
        f'{stamp_ns(new_plans[0]) / 1e9 if new_plans else math.nan:.3f} s')
    probe.spin_until(lambda: int(latest_statuses(diagnostics).get('mpc', {}).get('sim_restarts', 0)) >= 1,
                     30, 'the mpc to count the restart')
    assert planner.proc.poll() is None and restarted.proc.poll() is None
