"""The interface node: the approximate-simulation interface between the template and the robot.

Every control step it takes the measured task state x_task (from /joint_states through the
fixed-foot model) and the template state x_lip, u_lip at the same time (from the latest
/asim/lip_trajectory, exact between knots), publishes u_task = R u_lip + Q x_lip + K (x_task - P x_lip)
on /asim/momentum_rate, and the certificate (error, V, bound) on /asim/certificate.

In lockstep mode a state waits for the plan of its replanning period, so runs are deterministic.
A plan older than `plan_timeout` is stale: the template is then held at rest where it was.

The bound restarts where the theory does not apply; certificate.CertificateMonitor holds the
rules. The node feeds it the pushes (/asim/push_event), the contact-consistent anchor's reports
(/asim/anchor) and the sim's announcements of steps taken without the controller's answer
(/asim/late_torque), and each command it sends.
"""
from __future__ import annotations

import time
from collections import deque

import numpy as np
from asim_msgs.msg import AnchorReport, Certificate, LateTorque, LipTrajectory, MomentumRate, PushEvent
from sensor_msgs.msg import JointState

from asim_ros.diagnostics import OK, WARN, Diagnostics, StepTimer, timer_values
from asim_ros.messages import (control_qos, history_qos, plan_qos, PUBLISH_QOS, STATE_QOS, DropCounter,
                               MalformedMessage, finite, joint_vectors, set_stamp, stamp_ns, take_waiting)
from asim_ros.node_main import run_node
from asim_ros.intra_process import Composable
from asim_ros.params import ParameterError, declare

from .centroidal import CentroidalModel
from .certificate import CertificateMonitor
from .parameters import declare_design
from .plan import Plan, PlanBook, plan_ready_for
from .robot_models import template_and_contact
from .template import IX, lip_state
from asim_ros.topics import (ANCHOR, CERTIFICATE, JOINT_STATES, LATE_TORQUE, LIP_TRAJECTORY, MOMENTUM_RATE,
                             PUSH_EVENT)


class InterfaceNode(Composable):
    def __init__(self, **options):
        super().__init__('interface', **options)
        framework = declare(self, 'framework', str, '', lambda v: v in ('proposed', 'standard'))
        if framework != 'proposed':
            raise ParameterError(f'parameter interface.framework={framework!r}: the interface belongs '
                                 'to the proposed framework only')
        self.mode = declare(self, 'mode', str, '', lambda v: v in ('realtime', 'lockstep'))
        self.plan_timeout_ns = int(declare(self, 'plan_timeout', float, 's', lambda v: v > 0) * 1e9)
        self.lockstep_plan_wait = declare(self, 'lockstep_plan_wait', float, 's', lambda v: v > 0)
        tolerance = declare(self, 'certificate_tolerance', float, '', lambda v: 0 <= v < 0.5)
        floor = declare(self, 'certificate_floor', float, '', lambda v: v >= 0)
        contact_tolerance = declare(self, 'contact_tolerance', float, 'N', lambda v: v >= 0)
        mu = declare(self, 'friction', float, '', lambda v: 0 < v <= 5)
        self.template, contact = template_and_contact(mu=mu)
        self.design = declare_design(self, self.template)
        self.monitor = CertificateMonitor(self.design, contact, tolerance=tolerance, floor=floor,
                                          contact_tolerance=contact_tolerance)
        self.centroidal = CentroidalModel()
        self.drops = DropCounter(self.get_logger())
        self.plans = PlanBook()
        self.plan: Plan | None = None      # the plan the current state uses
        self.held: tuple[np.ndarray, float] | None = None
        self.pending: dict[int, tuple[np.ndarray, float]] = {}    # states waiting for their plan
        self._command = MomentumRate()     # the last command sent once counts['commands'] > 0
        self._command.header.frame_id = 'foot'
        self._certificate = Certificate(lambda_rate=self.design.lam)
        self.latest_ns = -1
        self.counts = {'commands': 0, 'stale_plan': 0, 'certificate_violations': 0, 'uncertified_steps': 0,
                       'late_torque_runs': 0}
        self.step_timer = StepTimer()
        self.diagnostics = Diagnostics(self, self.report)
        self.to_certify: deque = deque()
        self.command_pub = self.create_publisher(MomentumRate, MOMENTUM_RATE, PUBLISH_QOS)
        self.certificate_pub = self.create_publisher(Certificate, CERTIFICATE, PUBLISH_QOS)
        self.create_subscription(JointState, JOINT_STATES, self.on_joint_state, control_qos(self.mode))
        self.plan_sub = self.create_subscription(LipTrajectory, LIP_TRAJECTORY, self.on_plan, plan_qos(self.mode))
        self.create_subscription(PushEvent, PUSH_EVENT, self.on_push, STATE_QOS)
        # Every report counts: one lost would leave a bound standing over an uncertified step.
        self.create_subscription(AnchorReport, ANCHOR, self.on_anchor_report, STATE_QOS)
        # So does every announcement of steps the sim took without the controller's answer.
        # Transient local: an interface started during a run of late steps still hears that it
        # began (the sim announces runs, not steps). What the history holds from before the
        # first certificate is dropped there, since the bound starts at it anyway.
        self.create_subscription(LateTorque, LATE_TORQUE, self.on_late_torque, history_qos(1000))
        self.get_logger().info(
            f'interface ready: lambda={self.design.lam:.3f} 1/s, gamma gain {self.design.gamma_gain:.1e}, '
            f'K row l_x_dot = {np.array2string(self.design.K[1], precision=2)}')

    # --- inputs ----------------------------------------------------------------------------
    def on_plan(self, msg: LipTrajectory):
        try:
            plan = Plan(msg)
        except MalformedMessage as exc:
            self.drops.drop(LIP_TRAJECTORY, str(exc))
            return
        reason = self.plans.add(plan)
        if reason:
            self.drops.drop(LIP_TRAJECTORY, reason)
            return
        self.process_pending()

    def on_joint_state(self, msg: JointState):
        for plan in take_waiting(self.plan_sub, LipTrajectory):
            self.on_plan(plan)
        try:
            q, v = joint_vectors(msg)
        except MalformedMessage as exc:
            self.drops.drop(JOINT_STATES, str(exc))
            return
        t = stamp_ns(msg)
        if t == self.latest_ns and self.counts['commands'] and stamp_ns(self._command) == t:
            # The sim repeats its first state until it is answered: answer it again.
            self.command_pub.publish(self._command)
            return
        if t <= self.latest_ns:
            self.drops.drop(JOINT_STATES, 'stamp not newer than the last state')
            return
        self.latest_ns = t
        self.pending[t] = (self.centroidal.task_state(q, v), time.monotonic())
        self.process_pending()

    def on_push(self, msg: PushEvent):
        try:
            self.monitor.push(stamp_ns(msg), msg.duration, self.latest_ns)
        except ValueError as exc:
            self.drops.drop(PUSH_EVENT, str(exc))

    def on_anchor_report(self, msg: AnchorReport):
        if not (finite(*msg.u_task, *msg.u_task_interface) and msg.stage):
            self.drops.drop(ANCHOR, 'anchor report without a stage or with a non-finite momentum rate')
            return
        self.counts['uncertified_steps'] += int(self.monitor.anchor_report(stamp_ns(msg), msg.certified))

    def on_late_torque(self, msg: LateTorque):
        try:
            self.counts['late_torque_runs'] += int(self.monitor.late_torque(stamp_ns(msg), msg.late))
        except ValueError as exc:
            self.drops.drop(LATE_TORQUE, str(exc))

    # --- the interface ---------------------------------------------------------------------
    def process_pending(self):
        for t in sorted(self.pending):
            x_task, since = self.pending[t]
            if not plan_ready_for(self.plans.latest, t, self.mode, since, self.lockstep_plan_wait):
                break
            del self.pending[t]
            self.plan = self.plans.for_state(t)
            self.command(t, x_task)

    def template_now(self, t: int) -> tuple[np.ndarray, float, bool]:
        """(x_lip, u_lip, stale) at t: on the plan, or held at rest once the plan is stale."""
        if t - self.plan.stamp_ns <= self.plan_timeout_ns:
            self.held = None
            x_lip, u_lip = self.plan.template_at(self.template, t)
            return x_lip, u_lip, False
        if self.held is None:
            x_lip, _ = self.plan.template_at(self.template, t)
            self.held = (lip_state(x_lip[IX], 0.0, self.template.com_height), float(x_lip[IX]))
            self.get_logger().warn('template plan is stale: holding the template at rest')
        return self.held[0], self.held[1], True

    def command(self, t: int, x_task: np.ndarray):
        self.step_timer.start()
        x_lip, u_lip, stale = self.template_now(t)
        u_task = self.design.u_task(x_task, x_lip, u_lip)
        msg = self._command      # kept and refilled, as the sim's and the wbc's messages
        set_stamp(msg.header.stamp, t)
        msg.k_dot, msg.l_x_dot, msg.l_z_dot = u_task.tolist()
        msg.x_task = x_task.tolist()
        msg.x_lip = x_lip.tolist()
        msg.u_lip = float(u_lip)
        set_stamp(msg.plan_stamp, self.plan.stamp_ns)
        msg.plan_stale = stale
        self.command_pub.publish(msg)
        self.step_timer.stop()
        self.counts['commands'] += 1
        self.counts['stale_plan'] += int(stale)
        # The certificate waits until the process is idle (idle_work): composed with the wbc, the
        # torque of this step is computed first.
        self.to_certify.append((t, x_task, x_lip, u_task, stale, self.plan))

    def idle_work(self):
        """Certify the commands sent since the last call (the process loop calls this when the
        step's answer is in, or when it has nothing else to do)."""
        if not self.to_certify:
            return
        while self.to_certify:
            self.certify(*self.to_certify.popleft())
        self.diagnostics.maybe_publish(stamp_ns(self._command))     # to_certify implies a command

    # --- the certificate -------------------------------------------------------------------
    def certify(self, t: int, x_task: np.ndarray, x_lip: np.ndarray, u_task: np.ndarray, stale: bool,
                plan: Plan):
        value = self.monitor.certify(t, x_task, x_lip, u_task, stale, plan.stamp_ns, plan.template_reset)
        self.counts['certificate_violations'] += int(not value.holds)
        msg = self._certificate
        set_stamp(msg.header.stamp, t)
        msg.error, msg.v, msg.bound = value.error, value.v, value.bound
        msg.holds = value.holds
        set_stamp(msg.bound_start, int(round(value.start_time * 1e9)))
        msg.restart_reason = value.reason
        self.certificate_pub.publish(msg)

    def report(self):
        values = dict(self.counts, dropped=self.drops.total, **timer_values('step', self.step_timer))
        if self.plan is None:
            return WARN, 'waiting for the first template plan', values
        if self.held is not None:
            return WARN, 'template plan is stale: template held at rest', values
        return OK, 'running', values

    def summary(self) -> str:
        return f'{self.counts}, dropped: {self.drops.counts or 0}'


def main(args=None):
    run_node(InterfaceNode, 'interface', args=args)


if __name__ == '__main__':
    main()
