"""The proposed framework's whole-body controller in the wbc node: the torque realises the
momentum rate u_task that the interface published for the same state (/asim/momentum_rate), by
feedback linearization (asim_wbc.feedback_linearization)."""
from __future__ import annotations

from asim_msgs.msg import MomentumRate
import numpy as np

from asim_ros import topics
from asim_ros.messages import control_qos, finite, stamp_ns
from asim_ros.params import declare

from .feedback_linearization import FeedbackLinearization


class ProposedController:
    def __init__(self, node, params: dict):
        self.node = node
        self.command_timeout = declare(node, 'command_timeout', float, 's', lambda v: v > 0)
        params = dict(params, saturation_posture_weight=declare(
            node, 'saturation_posture_weight', float, '(N*s^2/rad)^2', lambda v: v > 0))
        self.controller = FeedbackLinearization.from_parameters(params)

    def subscribe(self):
        self.node.create_subscription(MomentumRate, topics.MOMENTUM_RATE, self.on_command,
                                      control_qos(self.node.mode))

    def on_command(self, msg: MomentumRate):
        u = (msg.k_dot, msg.l_x_dot, msg.l_z_dot)
        if not finite(*u):
            self.node.drops.drop(topics.MOMENTUM_RATE, 'non-finite momentum rate')
            return
        self.node.act(self.node.pairing.on_command(stamp_ns(msg), np.array(u)), topics.MOMENTUM_RATE)

    def compute(self, q, v, u_task):
        return self.controller.compute(q, v, u_task)

    def after_state(self):
        pass    # a state is answered when its momentum rate arrives
