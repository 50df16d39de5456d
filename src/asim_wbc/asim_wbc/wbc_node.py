"""The wbc node: answers each /joint_states with /asim/joint_torque stamped with the same time.

Proposed framework: the torque realises the momentum rate u_task that the interface published
for that same state (/asim/momentum_rate), by feedback linearization.
Standard framework: a whole-body QP tracks the template plan (/asim/lip_trajectory) directly,
under the rigid-body dynamics, the contact wrench cone and the torque limits.
When the latest command (momentum rate or plan) is older than `command_timeout` of sim time, the
watchdog answers with joint damping instead.

Which state each torque answers (and when the watchdog does) is decided by asim_wbc.pairing.
"""
from __future__ import annotations

import time

from asim_msgs.msg import JointTorque, LipTrajectory, MomentumRate
import numpy as np
from sensor_msgs.msg import JointState

from asim_description import robot
from asim_ros.diagnostics import OK, WARN, Diagnostics, StepTimer, timer_values
from asim_ros.messages import control_qos, PLAN_QOS, PUBLISH_QOS, DropCounter, MalformedMessage, finite, joint_vectors, stamp_ns
from asim_ros.node_main import run_node
from asim_ros.intra_process import Composable
from asim_ros.params import declare

from asim_interface.plan import Plan, PlanBook, plan_ready_for
from asim_interface.robot_models import template_and_contact

from .feedback_linearization import FeedbackLinearization, damping_torque
from .pairing import ANSWER, DROP, REPEAT, WATCHDOG, Decision, Pairing
from .qp_tracker import QpTracker


class WbcNode(Composable):
    def __init__(self, **options):
        super().__init__('wbc', **options)
        self.framework = declare(self, 'framework', str, 'proposed or standard',
                                 lambda v: v in ('proposed', 'standard'), 'expected proposed or standard')
        self.mode = declare(self, 'mode', str, '', lambda v: v in ('realtime', 'lockstep'))
        torque_limit = declare(self, 'torque_limit', float, 'N*m', lambda v: v > 0)
        command_timeout = declare(self, 'command_timeout', float, 's', lambda v: v > 0)
        self.watchdog_damping = declare(self, 'watchdog_damping', float, 'N*m*s/rad', lambda v: v >= 0)
        params = {
            'torque_limit': torque_limit,
            'posture_kp': declare(self, 'posture_kp', float, '1/s^2', lambda v: v >= 0),
            'posture_kd': declare(self, 'posture_kd', float, '1/s', lambda v: v >= 0),
        }
        if self.framework == 'proposed':
            params['saturation_posture_weight'] = declare(
                self, 'saturation_posture_weight', float, '(N*s^2/rad)^2', lambda v: v > 0)
            self.controller = FeedbackLinearization.from_parameters(params)
        else:
            self.template, contact = template_and_contact(
                mu=declare(self, 'friction', float, '', lambda v: 0 < v <= 5))
            params.update(
                qp_kp_com=declare(self, 'qp_kp_com', 'floats', '1/s^2 (x, z)', lambda v: len(v) == 2 and min(v) >= 0),
                qp_kd_com=declare(self, 'qp_kd_com', 'floats', '1/s (x, z)', lambda v: len(v) == 2 and min(v) >= 0),
                qp_kd_angular=declare(self, 'qp_kd_angular', float, '1/s', lambda v: v >= 0))
            self.tracker = QpTracker.from_parameters(params, contact)
            self.plans = PlanBook()
            self.tracker_reset_for = -1
            self.lockstep_plan_wait = declare(self, 'lockstep_plan_wait', float, 's', lambda v: v > 0)
            # The standard framework's command is the plan.
            command_timeout = declare(self, 'plan_timeout', float, 's', lambda v: v > 0)
        self.drops = DropCounter(self.get_logger())
        self.pairing = Pairing(self.mode == 'realtime', int(command_timeout * 1e9))
        self.counts = {'answered': 0, 'watchdog': 0, 'saturated': 0, 'qp_not_converged': 0}
        self.watchdog_active = False
        self.last_answer: JointTorque | None = None
        self._torque = JointTorque(name=list(robot.ACTUATED_JOINTS))
        self.step_timer = StepTimer()
        self.diagnostics = Diagnostics(self, self.report)
        self.torque_pub = self.create_publisher(JointTorque, '/asim/joint_torque', PUBLISH_QOS)
        self.create_subscription(JointState, '/joint_states', self.on_joint_state, control_qos(self.mode))
        if self.framework == 'proposed':
            self.create_subscription(MomentumRate, '/asim/momentum_rate', self.on_command, control_qos(self.mode))
        else:
            self.create_subscription(LipTrajectory, '/asim/lip_trajectory', self.on_plan, PLAN_QOS)
        self.get_logger().info(f'wbc ready: framework={self.framework}, torque limit {torque_limit} N*m')

    def on_joint_state(self, msg: JointState):
        try:
            q, v = joint_vectors(msg)
        except MalformedMessage as exc:
            self.drops.drop('/joint_states', str(exc))
            return
        self.act(self.pairing.on_state(stamp_ns(msg), q, v, time.monotonic()), '/joint_states')
        if self.framework == 'standard':
            self.track_pending()

    def on_command(self, msg: MomentumRate):
        u = (msg.k_dot, msg.l_x_dot, msg.l_z_dot)
        if not finite(*u):
            self.drops.drop('/asim/momentum_rate', 'non-finite momentum rate')
            return
        self.act(self.pairing.on_command(stamp_ns(msg), np.array(u)), '/asim/momentum_rate')

    def act(self, decision: Decision, topic: str):
        if decision.kind == REPEAT and self.last_answer is not None:
            self.torque_pub.publish(self.last_answer)
        elif decision.kind == DROP:
            self.drops.drop(topic, decision.reason)
        elif decision.kind == ANSWER:
            self.answer(decision.stamp, decision.q, decision.v, decision.command)
        elif decision.kind == WATCHDOG:
            # No fresh command: hold still with damping rather than guess.
            self.publish(decision.stamp, damping_torque(decision.v, self.watchdog_damping))
            self.counts['watchdog'] += 1
            self.watchdog_active = True

    def on_plan(self, msg: LipTrajectory):
        try:
            plan = Plan(msg)
        except MalformedMessage as exc:
            self.drops.drop('/asim/lip_trajectory', str(exc))
            return
        reason = self.plans.add(plan)
        if reason:
            self.drops.drop('/asim/lip_trajectory', reason)
            return
        self.pairing.command_seen(plan.stamp_ns)
        self.track_pending()

    def track_pending(self):
        """Standard framework: answer the states whose plan is there, oldest first."""
        for t, since in self.pairing.waiting():
            if not plan_ready_for(self.plans.latest, t, self.mode, since, self.lockstep_plan_wait):
                break
            plan = self.plans.for_state(t)
            if t - plan.stamp_ns > self.pairing.command_timeout_ns:
                break   # a stale plan: the watchdog answers the next state
            q, v, _ = self.pairing.take(t)
            self.step_timer.start()
            if plan.template_reset and plan.stamp_ns != self.tracker_reset_for:
                # A new episode (start-up, /asim/reset): no solver state from the last one.
                self.tracker.reset()
                self.tracker_reset_for = plan.stamp_ns
            x_lip, _, x_ddot = plan.lip_acceleration_at(self.template, t)
            result = self.tracker.compute(q, v, float(x_lip[0]), float(x_lip[3]), x_ddot)
            self.counts['answered'] += 1
            self.counts['saturated'] += int(result.saturated)
            self.counts['qp_not_converged'] += int(not result.converged)
            self.watchdog_active = False
            self.publish(t, result.tau)
            self.step_timer.stop()

    def answer(self, t: int, q: np.ndarray, v: np.ndarray, u_task: np.ndarray):
        self.step_timer.start()
        result = self.controller.compute(q, v, u_task)
        self.watchdog_active = False
        self.counts['answered'] += 1
        self.counts['saturated'] += int(result.saturated)
        self.publish(t, result.tau)
        self.step_timer.stop()

    def publish(self, t: int, tau: np.ndarray):
        msg = self._torque      # kept and refilled: a publish serializes it at once
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
        msg.effort = tau.tolist()
        self.torque_pub.publish(msg)
        self.last_answer = msg
        self.diagnostics.maybe_publish(msg.header.stamp)

    def report(self):
        values = dict(self.counts, dropped=self.drops.total, **timer_values('step', self.step_timer))
        if self.watchdog_active:
            return WARN, 'momentum-rate commands are stale: applying joint damping', values
        return OK, 'running', values

    def summary(self) -> str:
        return f'{self.counts}, dropped: {self.drops.counts or 0}'


def main(args=None):
    run_node(WbcNode, 'wbc', args=args)


if __name__ == '__main__':
    main()
