"""The proposed framework's whole-body controller in the wbc node: the torque realises the
momentum rate u_task that the interface published for the same state (/asim/momentum_rate).

The anchor layer is `anchor` (asim_wbc.anchors): `unconstrained`, the feedback linearization of
u_task (asim_wbc.feedback_linearization); `contact_consistent`, u_task realised within the exact
CWC and the torque limits (asim_wbc.contact_consistent), from the template state and input that
the same message carries. The contact-consistent anchor publishes what it did for each state on
/asim/anchor (asim_msgs/AnchorReport), which the interface reads to restart its certified bound
where the interface was not realised, and the wbc's diagnostics count its stages.

In the graph the template state is the MPC's plan, which knows nothing of the input the anchor
used: a template change (`anchor_max_template_change` > 0, or a template flywheel,
`anchor_flywheel_torque_limit` > 0) would break the certificate's relation, so it is refused here
(the single-process loop, which runs the template on the input used, supports it).
"""
from __future__ import annotations

from asim_msgs.msg import AnchorReport, MomentumRate
import numpy as np

from asim_ros import topics
from asim_ros.messages import PUBLISH_QOS, control_qos, finite, set_stamp, stamp_ns
from asim_ros.params import ParameterError, declare

from .anchors import ANCHORS, count, stage_counts
from .contact_consistent import REALISATIONS, RELEASES, SOLVERS
from .feedback_linearization import FeedbackLinearization


class ProposedController:
    def __init__(self, node, params: dict):
        self.node = node
        self.command_timeout = declare(node, 'command_timeout', float, 's', lambda v: v > 0)
        params = dict(params, saturation_posture_weight=declare(
            node, 'saturation_posture_weight', float, '(N*s^2/rad)^2', lambda v: v > 0))
        self.anchor_layer = declare(node, 'anchor', str, 'anchor layer: ' + ' or '.join(ANCHORS),
                                    lambda v: v in ANCHORS, 'expected ' + ' or '.join(ANCHORS))
        self.anchor = None
        if self.anchor_layer == 'contact_consistent':
            self.anchor = self._contact_consistent(node, params)
            self._report = AnchorReport()
            self._report.header.frame_id = 'foot'
            self.report_pub = node.create_publisher(AnchorReport, topics.ANCHOR, PUBLISH_QOS)
            node.counts.update(stage_counts())
        else:
            self.controller = FeedbackLinearization.from_parameters(params)

    @staticmethod
    def _contact_consistent(node, params: dict):
        from asim_interface.parameters import declare_design
        from asim_interface.robot_models import template_and_contact

        from .anchors import contact_consistent_anchor

        # Their ranges are the anchor's to check (its constructor says which value is wrong):
        # declared here as finite numbers only, so that each range has one definition.
        numbers = ('anchor_cop_margin', 'anchor_friction_margin', 'anchor_max_template_change',
                   'anchor_flywheel_torque_limit', 'anchor_flywheel_momentum_limit',
                   'anchor_flywheel_return_rate', 'anchor_momentum_cap', 'anchor_momentum_cap_rate')
        params = dict(params, friction=declare(node, 'friction', float, '', lambda v: 0 < v <= 5),
                      anchor_solver=declare(node, 'anchor_solver', str, 'QP solver: ' + ', '.join(SOLVERS)),
                      anchor_realisation=declare(node, 'anchor_realisation', str,
                                                 'realisation of the interface: ' + ', '.join(REALISATIONS)),
                      anchor_release=declare(node, 'anchor_release', str,
                                             'contact constraints released: ' + ', '.join(RELEASES)),
                      anchor_compromise_weights=declare(node, 'anchor_compromise_weights', 'floats',
                                                        'price of sigma per entry [k_dot, l_x_dot, l_z_dot]'),
                      **{name: declare(node, name, float) for name in numbers})
        for name in ('anchor_max_template_change', 'anchor_flywheel_torque_limit'):
            if params[name] > 0:
                raise ParameterError(
                    f'parameter wbc.{name}={params[name]} is out of range: a template change needs '
                    'the template state to follow the input used, which only the single-process '
                    'loop does (push_sweep.py --single-process); the graph takes 0')
        design = declare_design(node, template_and_contact(mu=params['friction'])[0])
        try:
            return contact_consistent_anchor(params, design)
        except ValueError as exc:   # a value out of its range, named by the anchor
            raise ParameterError(f'parameter wbc.anchor_*: {exc}') from exc

    def subscribe(self):
        self.node.create_subscription(MomentumRate, topics.MOMENTUM_RATE, self.on_command,
                                      control_qos(self.node.mode))

    def on_command(self, msg: MomentumRate):
        u = (msg.k_dot, msg.l_x_dot, msg.l_z_dot)
        if not finite(*u):
            self.node.drops.drop(topics.MOMENTUM_RATE, 'non-finite momentum rate')
            return
        command = np.array(u)
        if self.anchor is not None:
            # The anchor takes the template state and input the interface used for u_task.
            command = np.array([*u, *msg.x_lip, msg.u_lip])
            if not finite(*command):
                self.node.drops.drop(topics.MOMENTUM_RATE, 'non-finite template state or input')
                return
        self.node.act(self.node.pairing.on_command(stamp_ns(msg), command), topics.MOMENTUM_RATE)

    def compute(self, q, v, command):
        if self.anchor is None:
            return self.controller.compute(q, v, command)
        result = self.anchor.compute(q, v, command[3:8], command[8])
        count(self.node.counts, result)     # with the answer, as the node counts it
        return result

    def answered(self, t: int, result):
        """After the torque for the state at `t` is out: report the anchor's answer."""
        if self.anchor is None:
            return
        msg = self._report      # kept and refilled: a publish serializes it at once
        set_stamp(msg.header.stamp, t)
        msg.stage = result.stage
        msg.exact = result.exact
        msg.certified = result.certified
        msg.template_changed = result.template_changed
        msg.saturated = result.saturated
        msg.u_task = result.u_task.tolist()
        msg.u_task_interface = result.u_task_interface.tolist()
        msg.u_lip_plan = result.u_lip_plan
        msg.u_lip_used = result.u_lip_used
        msg.cwc_margin = float(np.min(result.cwc_margin))
        msg.iterations = result.iterations
        self.report_pub.publish(msg)

    def before_state(self):
        pass    # its command, the momentum rate, is paired with the state as it comes

    def after_state(self):
        pass    # a state is answered when its momentum rate arrives
