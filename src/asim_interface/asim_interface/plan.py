"""A template plan as the nodes that follow it see it: validated from its LipTrajectory message,
evaluated exactly between knots, and the rule that decides when a state may use it."""
from __future__ import annotations

import time

import numpy as np
from asim_msgs.msg import LipTrajectory

from asim_ros.messages import MalformedMessage, stamp_ns

from .template import LipTemplate, template_on_plan


class Plan:
    """A validated template plan from a LipTrajectory message."""

    def __init__(self, msg: LipTrajectory):
        n = len(msg.u_lip)
        if n < 1 or len(msg.t) != n + 1 or len(msg.lip_x) != n + 1 or len(msg.lip_l_x) != n + 1:
            raise MalformedMessage('plan arrays have inconsistent lengths')
        self.t = np.asarray(msg.t, dtype=float)
        self.lip_x = np.asarray(msg.lip_x, dtype=float)
        self.lip_l_x = np.asarray(msg.lip_l_x, dtype=float)
        self.u_lip = np.asarray(msg.u_lip, dtype=float)
        if not all(np.all(np.isfinite(a)) for a in (self.t, self.lip_x, self.lip_l_x, self.u_lip)):
            raise MalformedMessage('plan has non-finite values')
        if np.any(np.diff(self.t) <= 0) or not msg.replan_period > 0:
            raise MalformedMessage('plan knot times or replan period are not increasing/positive')
        self.stamp_ns = stamp_ns(msg)
        self.replan_ns = int(round(msg.replan_period * 1e9))
        self.template_reset = msg.template_reset
        self.received = time.monotonic()      # wall time, to tell a slow MPC from a gone one

    def template_at(self, template, t_ns: int):
        return template_on_plan(template, self.t, self.lip_x, self.lip_l_x, self.u_lip,
                                (t_ns - self.stamp_ns) / 1e9)

    def lip_acceleration_at(self, template: LipTemplate, t_ns: int) -> tuple[np.ndarray, float, float]:
        """(x_lip, u_lip, x_ddot) at t: the template state, its CoP and its CoM acceleration."""
        x_lip, u_lip = self.template_at(template, t_ns)
        return x_lip, u_lip, template.omega ** 2 * (float(x_lip[0]) - u_lip)


def plan_ready_for(plan: Plan | None, t: int, mode: str, waiting_since: float, wait: float) -> bool:
    """Whether the state at t may use `plan`, the newest one. In realtime any plan will do; in
    lockstep the state waits for the plan of its replanning period, so that runs are
    deterministic, unless it has waited `wait` s of wall time or no plan has come for that long
    (the MPC is gone: states are answered at once, on the stale plan, until it is back)."""
    if plan is None:
        return False
    if mode == 'realtime':
        return True
    needed = t - t % plan.replan_ns
    now = time.monotonic()
    return plan.stamp_ns >= needed or now - waiting_since > wait or now - plan.received > wait


class PlanBook:
    """The last few plans, so that a state at t uses the newest plan made at or before t (a
    plan from after t would describe the template from a later start)."""

    def __init__(self, keep: int = 8):
        self.keep = keep
        self.plans: list[Plan] = []

    @property
    def latest(self) -> Plan | None:
        return self.plans[-1] if self.plans else None

    def add(self, plan: Plan) -> str:
        """Empty string when kept, otherwise why the plan was dropped."""
        if self.plans and plan.stamp_ns < self.plans[-1].stamp_ns:
            return 'plan older than the current one'
        if self.plans and plan.stamp_ns == self.plans[-1].stamp_ns:
            self.plans[-1] = plan
        else:
            self.plans = (self.plans + [plan])[-self.keep:]
        return ''

    def for_state(self, t: int) -> Plan | None:
        """The newest plan made at or before t (the oldest one kept if all are newer)."""
        for plan in reversed(self.plans):
            if plan.stamp_ns <= t:
                return plan
        return self.plans[0] if self.plans else None
