"""The wbc node: answers each /joint_states with /asim/joint_torque stamped with the same time.

The node pairs each state with its command, publishes the answer, runs the watchdog and reports;
what the command is and how it becomes a torque is the framework's controller, each in a module
of its own: asim_wbc.proposed_wbc (the interface's momentum rate realised by the anchor layer
`anchor`: feedback linearization, or within the contact, reported on /asim/anchor) and
asim_wbc.standard_wbc (the whole-body QP tracking the template plan). When the latest command
is older than its timeout of sim time, the watchdog answers with joint damping instead.

Which state each torque answers (and when the watchdog does) is decided by asim_wbc.pairing.
"""
from __future__ import annotations

import time

from asim_msgs.msg import JointTorque
import numpy as np
from sensor_msgs.msg import JointState

from asim_description import robot
from asim_ros import topics
from asim_ros.diagnostics import OK, WARN, Diagnostics, StepTimer, timer_values
from asim_ros.intra_process import Composable
from asim_ros.messages import (PUBLISH_QOS, DropCounter, MalformedMessage, control_qos, joint_vectors, set_stamp,
                               stamp_ns)
from asim_ros.node_main import run_node
from asim_ros.params import declare

from .feedback_linearization import damping_torque
from .pairing import ANSWER, DROP, REPEAT, WATCHDOG, Decision, Pairing

FRAMEWORKS = ('proposed', 'standard')


class WbcNode(Composable):
    def __init__(self, **options):
        super().__init__('wbc', **options)
        self.framework = declare(self, 'framework', str, 'proposed or standard',
                                 lambda v: v in FRAMEWORKS, 'expected proposed or standard')
        self.mode = declare(self, 'mode', str, '', lambda v: v in ('realtime', 'lockstep'))
        torque_limit = declare(self, 'torque_limit', float, 'N*m', lambda v: v > 0)
        self.watchdog_damping = declare(self, 'watchdog_damping', float, 'N*m*s/rad', lambda v: v >= 0)
        params = {
            'torque_limit': torque_limit,
            'posture_kp': declare(self, 'posture_kp', float, '1/s^2', lambda v: v >= 0),
            'posture_kd': declare(self, 'posture_kd', float, '1/s', lambda v: v >= 0),
        }
        if self.framework == 'proposed':
            from .proposed_wbc import ProposedController as Controller
        else:
            from .standard_wbc import StandardController as Controller
        self.drops = DropCounter(self.get_logger())
        self.counts = {'answered': 0, 'watchdog': 0, 'saturated': 0, 'qp_not_converged': 0}
        self.controller = Controller(self, params)
        self.pairing = Pairing(self.mode == 'realtime', int(self.controller.command_timeout * 1e9))
        self.watchdog_active = False
        self.last_answer: JointTorque | None = None
        self._torque = JointTorque(name=list(robot.ACTUATED_JOINTS))
        self.step_timer = StepTimer()
        self.diagnostics = Diagnostics(self, self.report)
        self.torque_pub = self.create_publisher(JointTorque, topics.JOINT_TORQUE, PUBLISH_QOS)
        self.create_subscription(JointState, topics.JOINT_STATES, self.on_joint_state, control_qos(self.mode))
        self.controller.subscribe()
        self.get_logger().info(f'wbc ready: framework={self.framework}, torque limit {torque_limit} N*m')

    def on_joint_state(self, msg: JointState):
        self.controller.before_state()
        try:
            q, v = joint_vectors(msg)
        except MalformedMessage as exc:
            self.drops.drop(topics.JOINT_STATES, str(exc))
            return
        self.act(self.pairing.on_state(stamp_ns(msg), q, v, time.monotonic()), topics.JOINT_STATES)
        self.controller.after_state()

    def act(self, decision: Decision, topic: str):
        if decision.kind == REPEAT and self.last_answer is not None:
            self.torque_pub.publish(self.last_answer)
        elif decision.kind == DROP:
            self.drops.drop(topic, decision.reason)
        elif decision.kind == ANSWER:
            self.answer(decision.stamp, lambda: self.controller.compute(decision.q, decision.v, decision.command))
        elif decision.kind == WATCHDOG:
            # No fresh command: hold still with damping rather than guess.
            self.publish(decision.stamp, damping_torque(decision.v, self.watchdog_damping))
            self.counts['watchdog'] += 1
            self.watchdog_active = True

    def answer(self, t: int, compute):
        """Publish the controller's torque for the state at `t`; `compute()` gives its result."""
        self.step_timer.start()
        result = compute()
        self.watchdog_active = False
        self.counts['answered'] += 1
        self.counts['saturated'] += int(result.saturated)
        self.counts['qp_not_converged'] += int(not getattr(result, 'converged', True))
        self.publish(t, result.tau)
        self.step_timer.stop()
        self.controller.answered(t, result)

    def publish(self, t: int, tau: np.ndarray):
        msg = self._torque      # kept and refilled: a publish serializes it at once
        set_stamp(msg.header.stamp, t)
        msg.effort = tau.tolist()
        self.torque_pub.publish(msg)
        self.last_answer = msg
        self.diagnostics.maybe_publish(t)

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
