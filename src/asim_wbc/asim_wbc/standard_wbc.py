"""The standard framework's whole-body controller in the wbc node: a whole-body QP tracks the
template plan (/asim/lip_trajectory) directly, under the rigid-body dynamics, the contact wrench
cone and the torque limits (asim_wbc.qp_tracker). Its command is the plan, so its watchdog
timeout is the plan's."""
from __future__ import annotations

from asim_msgs.msg import LipTrajectory

from asim_interface.plan import Plan, PlanBook, plan_ready_for
from asim_interface.robot_models import template_and_contact
from asim_ros import topics
from asim_ros.messages import MalformedMessage, plan_qos, take_waiting
from asim_ros.params import declare

from .qp_tracker import QpTracker


class StandardController:
    def __init__(self, node, params: dict):
        self.node = node
        self.template, contact = template_and_contact(
            mu=declare(node, 'friction', float, '', lambda v: 0 < v <= 5))
        params = dict(
            params,
            qp_kp_com=declare(node, 'qp_kp_com', 'floats', '1/s^2 (x, z)', lambda v: len(v) == 2 and min(v) >= 0),
            qp_kd_com=declare(node, 'qp_kd_com', 'floats', '1/s (x, z)', lambda v: len(v) == 2 and min(v) >= 0),
            qp_kd_angular=declare(node, 'qp_kd_angular', float, '1/s', lambda v: v >= 0))
        self.tracker = QpTracker.from_parameters(params, contact)
        self.plans = PlanBook()
        self.tracker_reset_for = -1
        self.lockstep_plan_wait = declare(node, 'lockstep_plan_wait', float, 's', lambda v: v > 0)
        self.command_timeout = declare(node, 'plan_timeout', float, 's', lambda v: v > 0)

    def subscribe(self):
        self.plan_sub = self.node.create_subscription(LipTrajectory, topics.LIP_TRAJECTORY, self.on_plan,
                                                      plan_qos(self.node.mode))

    def before_state(self):
        for msg in take_waiting(self.plan_sub, LipTrajectory):
            self.on_plan(msg)

    def on_plan(self, msg: LipTrajectory):
        try:
            plan = Plan(msg)
        except MalformedMessage as exc:
            self.node.drops.drop(topics.LIP_TRAJECTORY, str(exc))
            return
        reason = self.plans.add(plan)
        if reason:
            self.node.drops.drop(topics.LIP_TRAJECTORY, reason)
            return
        self.node.pairing.command_seen(plan.stamp_ns)
        self.after_state()

    def after_state(self):
        """Answer the states whose plan is there, oldest first."""
        node = self.node
        for t, since in node.pairing.waiting():
            if not plan_ready_for(self.plans.latest, t, node.mode, since, self.lockstep_plan_wait):
                break
            plan = self.plans.for_state(t)
            if t - plan.stamp_ns > node.pairing.command_timeout_ns:
                break   # a stale plan: the watchdog answers the next state
            q, v, _ = node.pairing.take(t)
            node.answer(t, lambda: self.track(plan, t, q, v))

    def answered(self, t: int, result):
        pass    # nothing to report beyond the torque

    def track(self, plan: Plan, t: int, q, v):
        if plan.template_reset and plan.stamp_ns != self.tracker_reset_for:
            # A new episode (start-up, /asim/reset): no solver state from the last one.
            self.tracker.reset()
            self.tracker_reset_for = plan.stamp_ns
        x_lip, _, x_ddot = plan.lip_acceleration_at(self.template, t)
        return self.tracker.compute(q, v, float(x_lip[0]), float(x_lip[3]), x_ddot)
