"""The sim node: owns physics and time, publishes ground truth, applies torques and pushes.

Time: the node publishes /clock from the simulation. In `realtime` mode a control step is taken
at each wall-clock deadline with whatever torque has arrived (zero-order hold, late answers
counted). In `lockstep` mode the next step waits until the torque answering the current state has
arrived (up to `lockstep_timeout` of wall time; a missing answer is counted and the last torque is
held), so a run is deterministic and as fast as the graph can go. Steps taken without the
answer to their state, late or missing, are announced on /asim/late_torque, a run of them at a
time: the interface's certified bound does not cover them.
"""
from __future__ import annotations

import time
from collections import deque

import numpy as np
import rclpy
from asim_msgs.msg import JointTorque, LateTorque, PushEvent, RobotState
from asim_msgs.srv import Push
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from asim_description import robot
from asim_ros.diagnostics import ERROR, OK, WARN, Diagnostics
from asim_ros.node_main import run_node
from asim_ros.intra_process import Composable
from asim_ros.messages import (control_qos, PUBLISH_QOS, MalformedMessage, Throttle, joint_order, ns_from_stamp,
                               set_stamp, stamp_from_ns)
from asim_ros.params import ParameterError, declare
from .simulation import BalancerSim, SimConfig
from .viewer import open_viewer
from asim_ros.topics import (CLOCK, JOINT_STATES, JOINT_TORQUE, LATE_TORQUE, PUSH_EVENT, PUSH_PROBE_BODY,
                             PUSH_SERVICE, RESET_SERVICE, ROBOT_STATE)

# s of wall time the realtime loop may fall behind before it gives the time up.
MAX_LAG = 0.005
# Real-time factor below which the realtime loop reports itself behind (diagnostics WARN, and
# the end-of-run summary says it): the chain of one step needs more than its period, on a slow
# machine or in a slow spell of one, or with a costlier controller (docs/speed.md).
BEHIND_RTF = 0.95
# Lockstep: the composed nodes' deferred work is done at least every this many steps.
LOCKSTEP_IDLE_EVERY = 10


class TorqueInbox:
    """Validates incoming torque commands and keeps the latest good one (by stamp)."""

    def __init__(self, joint_names):
        self.joint_names = tuple(joint_names)
        self.latest: np.ndarray | None = None
        self.latest_stamp_ns = -1
        self.rejected: dict[str, int] = {}
        self.accepted = 0

    def _reject(self, reason: str) -> str:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        return reason

    def offer(self, msg: JointTorque, current_stamp_ns: int) -> str:
        """Empty string when accepted, otherwise the reason it was dropped (and counted)."""
        if len(msg.name) != len(msg.effort):
            return self._reject('length mismatch')
        try:
            index = joint_order(msg.name, self.joint_names)
        except MalformedMessage:
            return self._reject('unknown or missing joint names')
        tau = np.array(msg.effort, dtype=float)
        if index is not None:
            tau = tau[index]
        if not np.isfinite(tau).all():
            return self._reject('non-finite effort')
        stamp = ns_from_stamp(msg.header.stamp)
        if stamp > current_stamp_ns:
            return self._reject('stamp from the future')
        if stamp < self.latest_stamp_ns:
            return self._reject('stamp older than the last command')
        self.latest, self.latest_stamp_ns = tau, stamp
        self.accepted += 1
        return ''

    def clear(self):
        self.latest, self.latest_stamp_ns = None, -1


def loop_status(fallen_reason: str | None, late_fraction: float, pace: tuple[float, float] | None):
    """(level, message) of the sim's diagnostics, the gravest first: the robot fell (its reason),
    more than 1% of the steps were answered late, or the realtime loop is behind real time
    (`pace`: its real-time factor over the last `seconds`, None in lockstep or before a step)."""
    if fallen_reason is not None:
        return ERROR, f'balance lost: {fallen_reason}'
    if late_fraction > 0.01:
        return WARN, f'{100 * late_fraction:.1f}% of steps answered late'
    if pace is not None and pace[0] < BEHIND_RTF:
        return WARN, f'behind real time: {pace[0]:.2f} of it over the last {pace[1]:.1f} s'
    return OK, 'running'


class SimNode(Composable):
    def __init__(self, **options):
        super().__init__('sim', **options)
        self.mode = declare(self, 'mode', str, 'realtime or lockstep',
                            lambda v: v in ('realtime', 'lockstep'), 'expected realtime or lockstep')
        self.duration = declare(self, 'duration', float, 's of sim time, 0 = forever', lambda v: v >= 0)
        self.lockstep_timeout = declare(self, 'lockstep_timeout', float, 's', lambda v: v > 0)
        self.lockstep_nodes = declare(self, 'lockstep_nodes', 'strings',
                                      'nodes that must subscribe /joint_states before the first step')
        params = {
            'fall_max_foot_tilt_deg': declare(self, 'fall_max_foot_tilt_deg', float, 'deg', lambda v: 0 < v < 90),
            'fall_min_com_height_ratio': declare(self, 'fall_min_com_height_ratio', float, '', lambda v: 0 < v < 1),
            'physics_dt': declare(self, 'physics_dt', float, 's', lambda v: 0 < v <= 0.01),
            'control_period': declare(self, 'control_period', float, 's', lambda v: 0 < v <= 0.1),
            'friction': declare(self, 'friction', float, '', lambda v: 0 < v <= 5),
            'torque_limit': declare(self, 'torque_limit', float, 'N*m', lambda v: v > 0),
            'initial_posture': declare(self, 'initial_posture', 'floats', 'rad',
                                       lambda v: len(v) == len(robot.ACTUATED_JOINTS)),
            'max_push_force': declare(self, 'max_push_force', float, 'N', lambda v: v > 0),
            'max_push_duration': declare(self, 'max_push_duration', float, 's', lambda v: v > 0),
        }
        try:
            config = SimConfig.from_parameters(params)
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        self.sim = BalancerSim(config)
        self.period_ns = int(round(config.control_period * 1e9))
        clock_period = declare(self, 'clock_period', float, 's between /clock messages',
                               lambda v: v >= config.control_period, 'at least one control period')
        self.clock_every = max(1, int(round(clock_period * 1e9 / self.period_ns)))
        # A requested reset is applied at the first step whose stamp is a multiple of this:
        # a replanning instant of the MPC, so that the first state of the new episode is the
        # one the plan of the new episode is made from. (Applied at any other step, the states
        # up to the next replanning instant were answered from the last plan of the previous
        # episode, e.g. a falling robot's, and the proposed framework could fall right after
        # the reset.)
        self.reset_align_ns = int(round(declare(
            self, 'reset_alignment', float, 's', lambda v: v >= config.control_period,
            'at least one control period') * 1e9))
        self.step_index = 0
        self.episode = 0
        self.pending_reset = False
        self.scheduled_push: tuple[Push.Request, int] | None = None    # (request, start stamp)
        self.torque = TorqueInbox(robot.ACTUATED_JOINTS)
        self.warn_throttle = Throttle(2.0)
        self.hold = np.zeros(len(robot.ACTUATED_JOINTS))
        self.counters = {'steps': 0, 'answered': 0, 'late': 0, 'missing': 0, 'overruns': 0}
        # Wall time each state was published, to time the answer that comes back for it.
        self.published_at: dict[int, float] = {}
        # The last 10 s at 1 kHz: the diagnostics give the latency of now, and the percentiles
        # computed each second stay cheap (a 120 000-sample window cost a 1 MB array a second).
        self.latency_ms: deque[float] = deque(maxlen=10_000)
        self.rtf_mark = (time.monotonic(), 0)       # (wall s, step) where the report's window starts
        self.loop_span = None                       # ((wall s, step) at the loop's start, ... at its end)
        self.diagnostics = Diagnostics(self, self.report)
        self.viewer = None
        if declare(self, 'viewer', bool, "open MuJoCo's interactive viewer (needs a display)"):
            self.viewer, why = open_viewer(self.sim.model, self.sim.data)
            if self.viewer is None:
                self.get_logger().warn(f'viewer: {why}')
            else:
                self.get_logger().info('viewer: MuJoCo viewer opened (closing its window leaves the sim running)')

        self._clock = Clock()
        self._joint_state = JointState(name=list(robot.ACTUATED_JOINTS))
        self._robot_state = RobotState()
        self._robot_state.header.frame_id = 'world'
        self._q = self._v = [0.0] * len(robot.ACTUATED_JOINTS)
        self.robot_state_due = False
        self._fall_logged = False
        self.clock_pub = self.create_publisher(Clock, CLOCK, PUBLISH_QOS)
        self.joint_pub = self.create_publisher(JointState, JOINT_STATES, PUBLISH_QOS)
        self.state_pub = self.create_publisher(RobotState, ROBOT_STATE, PUBLISH_QOS)
        self.push_pub = self.create_publisher(PushEvent, PUSH_EVENT, PUBLISH_QOS)
        self._late_torque = LateTorque()
        self._late_torque.header.frame_id = 'world'
        # The run of steps without their answer that the last /asim/late_torque announced:
        # 'missing' (zeros applied), 'held' (an older answer), '' (none, or it is over).
        self.late_run = ''
        self.late_pub = self.create_publisher(LateTorque, LATE_TORQUE, PUBLISH_QOS)
        self.torque_sub = self.create_subscription(JointTorque, JOINT_TORQUE, self.on_torque, control_qos(self.mode))
        self.create_service(Push, PUSH_SERVICE, self.on_push)
        self.create_service(Trigger, RESET_SERVICE, self.on_reset)
        self.get_logger().info(
            f'sim ready: mode={self.mode}, physics {config.physics_dt * 1e3:.1f} ms, control '
            f'{config.control_period * 1e3:.1f} ms, friction {config.friction}, torque limit '
            f'{config.torque_limit} N*m, total mass {self.sim.total_mass:.2f} kg')

    # --- time ------------------------------------------------------------------------------
    @property
    def stamp_ns(self) -> int:
        return self.step_index * self.period_ns

    @property
    def reset_due(self) -> bool:
        """A reset is pending and the next step's stamp is a reset instant."""
        return self.pending_reset and ((self.step_index + 1) * self.period_ns) % self.reset_align_ns == 0

    @property
    def answered(self) -> bool:
        return self.torque.latest_stamp_ns == self.stamp_ns

    @property
    def finished(self) -> bool:
        return self.duration > 0 and self.stamp_ns >= int(round(self.duration * 1e9))

    # --- callbacks -------------------------------------------------------------------------
    def on_torque(self, msg: JointTorque):
        sent = self.published_at.pop(ns_from_stamp(msg.header.stamp), None)
        if sent is not None:
            self.latency_ms.append(1e3 * (time.monotonic() - sent))
        reason = self.torque.offer(msg, self.stamp_ns)
        if reason and self.warn_throttle():
            self.get_logger().warn(f'torque command dropped: {reason} (dropped so far: {self.torque.rejected})')

    def on_push(self, request: Push.Request, response: Push.Response):
        if request.body == PUSH_PROBE_BODY:
            response.accepted = False
            response.message = 'no body given: nothing pushed (a request with an empty body only checks that /asim/push answers)'
            self.get_logger().debug(response.message)
            return response
        force = [request.force.x, request.force.y, request.force.z]
        point = [request.point.x, request.point.y, request.point.z]
        reason = (self.sim.validate_push(request.body, force, point, request.duration)
                  or self.sim.validate_start_time(request.start_time, self.stamp_ns / 1e9))
        if not reason and self.scheduled_push is not None:
            reason = (f'another push is scheduled for t={self.scheduled_push[1] / 1e9:.3f} s; wait '
                      f'until it has ended (pushes are not queued)')
        if reason:
            response.accepted, response.message = False, f'push rejected: {reason}'
            self.get_logger().warn(response.message)
            return response
        start_ns = -(-int(round(request.start_time * 1e9)) // self.period_ns) * self.period_ns
        response.accepted = True
        if start_ns <= self.stamp_ns:
            response.message = self.begin_push(request)
        else:
            self.scheduled_push = (request, start_ns)
            response.message = (f'push on {request.body} scheduled for t={start_ns / 1e9:.3f} s '
                                f'(simulation time is {self.stamp_ns / 1e9:.3f} s)')
        self.get_logger().info(response.message)
        return response

    def begin_push(self, request: Push.Request) -> str:
        """Start a validated push with the next physics step and announce it."""
        force = [request.force.x, request.force.y, request.force.z]
        point = [request.point.x, request.point.y, request.point.z]
        push = self.sim.start_push(request.body, force, point, request.duration)
        event = PushEvent()
        event.header.stamp = stamp_from_ns(self.stamp_ns)
        event.header.frame_id = 'world'
        event.body = push.body
        event.force = request.force
        event.point = request.point
        event.start = event.header.stamp
        event.duration = push.duration
        event.impulse.x, event.impulse.y, event.impulse.z = (push.force * push.duration).tolist()
        self.push_pub.publish(event)
        return (f'push on {push.body}: force {push.force.tolist()} N for {push.duration:.3f} s '
                f'from t={self.stamp_ns / 1e9:.3f} s, impulse {np.linalg.norm(push.force) * push.duration:.3f} N*s')

    def on_reset(self, request: Trigger.Request, response: Trigger.Response):
        self.pending_reset = True
        response.success = True
        response.message = (f'reset to the initial state at the next reset instant (every '
                            f'{self.reset_align_ns / 1e6:g} ms; episode {self.episode + 1})')
        self.get_logger().info(response.message)
        return response

    # --- stepping --------------------------------------------------------------------------
    def advance(self):
        """Take one control step (or the pending reset) and publish the new state."""
        # lockstep: an unanswered step waited `lockstep_timeout` in vain (missing); realtime: the
        # answer missed its deadline and the last torque is held (late), or there never was one.
        if self.answered:
            self.counters['answered'] += 1
            if self.late_run:
                self.publish_late_torque('')
        elif self.reset_due:
            pass                  # a reset step answers nothing
        else:
            if self.mode == 'lockstep' or self.torque.latest is None:
                self.counters['missing'] += 1
            else:
                self.counters['late'] += 1
            run = 'missing' if self.torque.latest is None else 'held'
            if run != self.late_run:
                self.publish_late_torque(run)
        if self.torque.latest is not None:
            self.hold = self.torque.latest
        if self.reset_due:
            self.pending_reset = False
            if self.scheduled_push is not None:
                self.scheduled_push = None
                self.get_logger().info('the reset cancelled the scheduled push')
            self.episode += 1
            self.sim.reset()
            self.torque.clear()
            self.hold = np.zeros_like(self.hold)
            self.step_index += 1
            self.sim.data.time = self.stamp_ns / 1e9
        else:
            if self.scheduled_push is not None and self.stamp_ns >= self.scheduled_push[1]:
                request, _ = self.scheduled_push
                self.scheduled_push = None
                self.get_logger().info(self.begin_push(request))
            self.sim.step(self.hold)
            self.step_index += 1
        self.counters['steps'] += 1
        if self.mode == 'lockstep' and self.stamp_ns % self.reset_align_ns == 0:
            # The mpc plans from the robot state of a replanning instant, and in lockstep the
            # chain waits for that plan: the state goes out first.
            self.publish_state()
        else:
            # Otherwise the ground truth goes out once the answer is in (drive), off the chain's
            # path: the torque of this step does not wait for it.
            self.publish_joint_state()
        self.diagnostics.maybe_publish(self.stamp_ns)

    def publish_late_torque(self, run: str):
        """/asim/late_torque for the step about to be taken from the current state: `run` 'missing'
        or 'held' when a run of steps without their answer begins or goes from zeros to a held
        answer there (the certified bound does not cover them: the interface restarts it), ''
        when this step applies its answer again after such a run."""
        msg = self._late_torque
        set_stamp(msg.header.stamp, self.stamp_ns)
        msg.late = bool(run)
        msg.missing = run == 'missing'
        set_stamp(msg.held_from, self.torque.latest_stamp_ns if run == 'held' else 0)
        self.late_pub.publish(msg)
        self.late_run = run

    def publish_state(self):
        """The state after the last step: /joint_states (and /clock when due), then the ground
        truth on /asim/robot_state."""
        self.publish_joint_state()
        self.publish_robot_state()

    def publish_joint_state(self):
        """What the chain answers: /joint_states, first, so that the controllers start at once.
        The message objects are kept and refilled: building them was a fifth of a step."""
        ns = self.stamp_ns
        if self.step_index % self.clock_every == 0:
            set_stamp(self._clock.clock, ns)
            self.clock_pub.publish(self._clock)
        js = self._joint_state
        set_stamp(js.header.stamp, ns)
        js.position = self._q = self.sim.joint_positions().tolist()
        js.velocity = self._v = self.sim.joint_velocities().tolist()
        js.effort = self.sim.applied_torque.tolist()
        if len(self.published_at) > 200:
            for old in sorted(self.published_at)[:100]:
                del self.published_at[old]
        self.robot_state_due = True
        # Composed, the chain answers within this publish (asim_ros.intra_process).
        self.published_at[ns] = time.monotonic()
        self.joint_pub.publish(js)

    def publish_robot_state(self):
        """The ground truth of the state last published on /joint_states (once)."""
        if not self.robot_state_due:
            return
        self.robot_state_due = False
        gt = self.sim.ground_truth()
        s = self._robot_state
        set_stamp(s.header.stamp, self.stamp_ns)
        s.joint_position, s.joint_velocity = self._q, self._v
        s.foot_x, s.foot_z, s.foot_pitch = gt.foot.tolist()
        s.foot_vx, s.foot_vz, s.foot_pitch_rate = gt.foot_vel.tolist()
        s.com_x, s.com_z = gt.com.tolist()
        s.com_total_x, s.com_total_z = gt.com_total.tolist()
        s.k = gt.k
        s.l_x, s.l_z = gt.l.tolist()
        s.l_total_x, s.l_total_z = gt.l_total.tolist()
        s.contact_fx, s.contact_fz = gt.contact_force.tolist()
        s.contact_n = float(gt.contact_moment)
        s.cop_x, s.cop_margin = float(gt.cop_x), float(gt.cop_margin)
        s.in_contact = gt.in_contact
        s.push_active = gt.push_active
        s.fallen = gt.fallen
        s.fallen_reason = gt.fallen_reason
        s.episode = self.episode
        self.state_pub.publish(s)
        if gt.fallen and not self._fall_logged:
            self._fall_logged = True
            self.get_logger().warn(f'balance lost at t={self.stamp_ns / 1e9:.3f} s: {gt.fallen_reason}')
        elif not gt.fallen:
            self._fall_logged = False
        if self.viewer is not None:
            self.viewer.maybe_sync(gt, self.sim.push)

    def report(self):
        c = self.counters
        now = time.monotonic()
        wall0, step0 = self.rtf_mark
        self.rtf_mark = (now, self.step_index)
        rtf = self.real_time_factor(self.rtf_mark, (wall0, step0))
        late_fraction = (c['late'] + c['missing']) / max(c['steps'], 1)
        values = dict(c, mode=self.mode, sim_time=self.stamp_ns / 1e9, rtf=rtf,
                      late_fraction=late_fraction, dropped_torques=sum(self.torque.rejected.values()),
                      episode=self.episode, fallen=self.sim.fallen)
        values.update(self.latency_percentiles())
        pace = (rtf, now - wall0) if self.mode == 'realtime' and self.step_index > step0 else None
        return (*loop_status(self.sim.fallen_reason if self.sim.fallen else None, late_fraction, pace), values)

    def latency_percentiles(self) -> dict[str, float]:
        """Median and p99 of the state -> torque latency over the last 10 s (empty before any)."""
        if not self.latency_ms:
            return {}
        lat = np.fromiter(self.latency_ms, dtype=float)
        return {'latency_ms_p50': float(np.percentile(lat, 50)), 'latency_ms_p99': float(np.percentile(lat, 99))}

    def summary(self) -> str:
        c = self.counters
        lat = self.latency_percentiles()
        latency = (f'; state -> torque latency p50 {lat["latency_ms_p50"]:.2f} ms, '
                   f'p99 {lat["latency_ms_p99"]:.2f} ms (last {len(self.latency_ms)})' if lat else '')
        return (f'{c["steps"]} steps: {c["answered"]} answered in time, {c["late"]} late (held), '
                f'{c["missing"]} without any torque; dropped torque messages: {self.torque.rejected or 0}'
                + latency + self.pace())

    def real_time_factor(self, now: tuple[float, int], since: tuple[float, int]) -> float:
        """Simulated over wall time between two (wall s, step) marks."""
        return (now[1] - since[1]) * self.period_ns / 1e9 / max(now[0] - since[0], 1e-9)

    def pace(self) -> str:
        """'' unless realtime: then the real-time factor of the whole loop and its stalls, and
        whether it kept up."""
        if self.mode != 'realtime' or self.loop_span is None:
            return ''
        start, end = self.loop_span
        rtf = self.real_time_factor(end or (time.monotonic(), self.step_index), start)
        verdict = 'BEHIND real time' if rtf < BEHIND_RTF else 'kept real time'
        return (f'; {verdict}: {rtf:.2f} of it over the run, {self.counters["overruns"]} stalls over '
                f'{MAX_LAG * 1e3:.0f} ms')

    # --- the process's loop ----------------------------------------------------------------
    def drive(self, executor, idle=lambda: None):
        """The loop of the process the sim is in: steps at the pace of its mode and spins the
        executor (and with it every node composed with the sim) in between; `idle()` runs the
        composed nodes' deferred work once the step is answered."""
        self.wait_for_graph(executor)
        if self.mode == 'lockstep':
            self.first_answer(executor)
        else:
            self.publish_state()
        period = self.period_ns / 1e9
        wall_start = time.monotonic()
        self.rtf_mark = (wall_start, self.step_index)
        self.loop_span = ((wall_start, self.step_index), None)
        while rclpy.ok() and not self.finished:
            if self.mode == 'lockstep':
                if not self.answered and not self.reset_due or self.step_index % LOCKSTEP_IDLE_EVERY == 0:
                    # Composed, the chain answers within the step, except at a replanning
                    # instant, where it waits for the mpc's plan: the deferred work of the steps
                    # since (certificates) is done meanwhile, not on the chain's time.
                    idle()
                give_up = time.monotonic() + self.lockstep_timeout
                while not self.answered and not self.reset_due:
                    remaining = give_up - time.monotonic()
                    if remaining <= 0:
                        break
                    executor.spin_once(timeout_sec=min(remaining, 0.05))
                self.publish_robot_state()
            else:
                deadline = wall_start + (self.step_index + 1) * period
                if time.monotonic() - deadline > MAX_LAG:
                    # Far behind (the machine stalled): drop the backlog instead of bursting steps
                    # at a graph that could not answer them; the real-time factor shows the loss.
                    self.counters['overruns'] += 1
                    wall_start = time.monotonic() - (self.step_index + 1) * period
                    deadline = wall_start + (self.step_index + 1) * period
                spun = False
                while True:
                    if self.robot_state_due and self.answered:
                        self.publish_robot_state()
                        idle()
                    remaining = deadline - time.monotonic()
                    if remaining <= 0 and spun:
                        break
                    # Even a step that is late takes one pending event (a plan, a request to
                    # /asim/push): composed on a machine short of CPU, a loop late on every step
                    # had left them waiting for seconds.
                    executor.spin_once(timeout_sec=max(remaining, 0.0))
                    spun = True
                if self.robot_state_due:   # unanswered: the rest goes out all the same
                    self.publish_robot_state()
                    idle()
            self.advance()
        self.loop_span = (self.loop_span[0], (time.monotonic(), self.step_index))
        if rclpy.ok():
            self.publish_robot_state()
            idle()
            # The process's main then waits for the readers' acknowledgements (asim_ros.node_main).

    def wait_for_graph(self, executor):
        """Start once the `lockstep_nodes` subscribe /joint_states or /asim/robot_state (the
        recorder among them, so that it keeps the first step); lockstep also needs a torque
        publisher (or, with no nodes listed, any one subscriber), so that the first state is not
        lost to discovery."""
        last_note = time.monotonic()
        wanted = {name for name in self.lockstep_nodes if name}

        def ready() -> bool:
            subscribers = {info.node_name for topic in (JOINT_STATES, ROBOT_STATE)
                           for info in self.get_subscriptions_info_by_topic(topic)}
            if self.mode == 'realtime':
                return wanted <= subscribers
            return (self.publisher_count(self.torque_sub) > 0
                    and self.joint_pub.get_subscription_count() > 0 and wanted <= subscribers)

        while rclpy.ok() and not ready():
            executor.spin_once(timeout_sec=0.01)
            if time.monotonic() - last_note > 5.0:
                last_note = time.monotonic()
                self.get_logger().info(
                    f'{self.mode}: waiting for {self.lockstep_nodes or "a controller"} to subscribe the '
                    'robot state' + (' and a publisher on /asim/joint_torque' if self.mode == 'lockstep' else ''))

    def first_answer(self, executor):
        """Publish the initial state until its first answer arrives: the controllers may still be
        discovering one another (the controllers drop the repeated stamps)."""
        while rclpy.ok() and not self.answered:
            self.publish_state()
            give_up = time.monotonic() + self.lockstep_timeout
            while rclpy.ok() and not self.answered and time.monotonic() < give_up:
                executor.spin_once(timeout_sec=0.05)
            if not self.answered:
                self.counters['initial_repeats'] = self.counters.get('initial_repeats', 0) + 1
                self.get_logger().info('lockstep: no answer to the initial state yet, publishing it again')

    def close(self):
        if self.viewer is not None:
            self.viewer.close()


def main(args=None):
    run_node(SimNode, 'sim', args=args)


if __name__ == '__main__':
    main()
