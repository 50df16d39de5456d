"""The mpc node: plans the LIP template every `replan_period` of sim time and publishes the plan.

It owns the template, a virtual system: each plan starts from the template state on the previous
plan at the current time, and only at start-up and after /asim/reset from the measured
centroidal state (plus `template_offset_x`). The measured task state x_task(0) enters the
proposed framework's constraints; the standard framework re-plans from the measured CoM state.
A solve is triggered by the /joint_states and /asim/robot_state of the same stamp, so lockstep
runs are deterministic.
"""
from __future__ import annotations

import numpy as np
import rclpy
from asim_msgs.msg import LipTrajectory, RobotState
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from asim_interface.centroidal import CentroidalModel
from asim_interface.parameters import declare_design
from asim_interface.robot_models import template_and_contact
from asim_interface.template import ILX, IX, lip_state
from asim_sim.messages import DropCounter, MalformedMessage, joint_vectors, peek_stamp_ns, stamp_from_ns
from asim_sim.node_main import run_node
from asim_sim.params import ParameterError, declare

from .template_mpc import FRAMEWORKS, MpcPlan, make_mpc

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
PAIRING_WINDOW_NS = 100_000_000


class MpcNode(Node):
    def __init__(self):
        super().__init__('mpc')
        self.framework = declare(self, 'framework', str, '', lambda v: v in FRAMEWORKS,
                                 f'expected one of {FRAMEWORKS}')
        self.mode = declare(self, 'mode', str, '', lambda v: v in ('realtime', 'lockstep'))
        mu = declare(self, 'friction', float, '', lambda v: 0 < v <= 5)
        self.replan_ns = int(round(declare(self, 'replan_period', float, 's', lambda v: 0 < v <= 1) * 1e9))
        self.offset = declare(self, 'template_offset_x', float, 'm', lambda v: abs(v) < 0.5)
        self.template, contact = template_and_contact(mu=mu)
        self.design = declare_design(self, self.template) if self.framework == 'proposed' else None
        config = dict(
            framework=self.framework,
            horizon_steps=declare(self, 'horizon_steps', int, '', lambda v: 1 <= v <= 500, '1..500 knots'),
            dt=declare(self, 'knot_dt', float, 's', lambda v: 0 < v <= 1),
            cwc_method=declare(self, 'cwc_method', str, '', lambda v: v in ('tight', 'vertex')),
            weight_com_x=declare(self, 'weight_com_x', float, '', lambda v: v > 0),
            weight_l_x=declare(self, 'weight_l_x', float, '', lambda v: v >= 0),
            weight_u_lip=declare(self, 'weight_u_lip', float, '', lambda v: v > 0),
            slack_weight_linear=declare(self, 'slack_weight_linear', float, '', lambda v: v > 0),
            slack_weight_quadratic=declare(self, 'slack_weight_quadratic', float, '', lambda v: v > 0),
            eps_abs=declare(self, 'eps_abs', float, '', lambda v: v > 0),
            eps_rel=declare(self, 'eps_rel', float, '', lambda v: v >= 0),
            max_iter=declare(self, 'max_iter', int, '', lambda v: v > 0),
            # A wall-clock limit makes results depend on load: off in lockstep.
            time_limit=declare(self, 'time_limit', float, 's', lambda v: v >= 0) if self.mode == 'realtime' else 0.0,
        )
        if config['horizon_steps'] * config['dt'] < 0.2:
            raise ParameterError('parameters mpc.horizon_steps * mpc.knot_dt must give a horizon of at least 0.2 s')
        self.mpc = make_mpc(self.template, self.design, contact, **config)
        self.support_centre = contact.sole_centre
        self.centroidal = CentroidalModel()
        self.drops = DropCounter(self.get_logger())
        self.joint_states: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.robot_states: dict[int, RobotState] = {}
        self.plan: MpcPlan | None = None
        self.plan_stamp_ns = 0
        self.episode: int | None = None
        self.counts = {'solves': 0, 'not_converged': 0, 'slack_active': 0, 'skipped_stale': 0}
        self.solve_ms: list[float] = []
        self.plan_pub = self.create_publisher(LipTrajectory, '/asim/lip_trajectory', QOS)
        # Raw: only one state in `replan_period` is needed, the others are skipped unparsed.
        self.create_subscription(JointState, '/joint_states', self.on_joint_state, QOS, raw=True)
        self.create_subscription(RobotState, '/asim/robot_state', self.on_robot_state, QOS, raw=True)
        self.get_logger().info(
            f'mpc ready: framework={self.framework}, horizon {self.mpc.config.horizon:.2f} s '
            f'({config["horizon_steps"]} knots), replan every {self.replan_ns / 1e6:.0f} ms, '
            f'CWC {config["cwc_method"]}, m={self.template.mass:.2f} kg, h={self.template.com_height:.4f} m')

    # --- inputs: a solve needs both messages of a trigger stamp ------------------------------
    def trigger(self, raw: bytes, topic: str, msg_type):
        """(stamp, message) when this message starts a replanning period, else None."""
        try:
            t = peek_stamp_ns(raw)
            if t % self.replan_ns:
                return None
            return t, deserialize_message(raw, msg_type)
        except Exception as exc:  # noqa: BLE001 - a malformed message is dropped, never fatal
            self.drops.drop(topic, f'cannot read: {exc}')
            return None

    def on_joint_state(self, raw: bytes):
        got = self.trigger(raw, '/joint_states', JointState)
        if got is None:
            return
        t, msg = got
        try:
            self.joint_states[t] = joint_vectors(msg)
        except MalformedMessage as exc:
            self.drops.drop('/joint_states', str(exc))
            return
        self.try_solve(t)

    def on_robot_state(self, raw: bytes):
        got = self.trigger(raw, '/asim/robot_state', RobotState)
        if got is None:
            return
        t, msg = got
        self.robot_states[t] = msg
        self.try_solve(t)

    def try_solve(self, t: int):
        if t not in self.joint_states or t not in self.robot_states:
            return
        q, v = self.joint_states.pop(t)
        state = self.robot_states.pop(t)
        for buffer in (self.joint_states, self.robot_states):
            for old in [s for s in buffer if s < t - PAIRING_WINDOW_NS]:
                del buffer[old]
        if self.mode == 'realtime' and self.get_clock().now().nanoseconds - t > self.replan_ns:
            self.counts['skipped_stale'] += 1   # a newer trigger is already waiting
            return
        self.solve(t, self.centroidal.task_state(q, v), state)

    # --- planning --------------------------------------------------------------------------
    def template_start(self, t: int, x_task: np.ndarray, episode: int) -> tuple[np.ndarray, bool]:
        """Template state at t, and whether the template was (re)started from the measurement."""
        if self.plan is None or episode != self.episode:
            self.mpc.reset()
            self.episode = episode
            return lip_state(x_task[IX] + self.offset, x_task[ILX], self.template.com_height), True
        if self.framework == 'standard':
            # The traditional MPC closes its loop by re-planning from the measured CoM state.
            return lip_state(x_task[IX], x_task[ILX], self.template.com_height), False
        x_lip, _ = self.plan.template_at(self.template, (t - self.plan_stamp_ns) / 1e9)
        return x_lip, False

    def solve(self, t: int, x_task: np.ndarray, state: RobotState):
        x_lip0, restarted = self.template_start(t, x_task, state.episode)
        plan = self.mpc.solve(x_lip0, x_task, self.support_centre)
        self.counts['solves'] += 1
        self.solve_ms.append(plan.solve_time_ms)
        if not plan.converged:
            self.counts['not_converged'] += 1
            self.get_logger().warn(f'MPC did not converge ({plan.status}); using the fallback plan',
                                   throttle_duration_sec=1.0)
        if plan.slack_active:
            self.counts['slack_active'] += 1
            self.get_logger().warn(f'contact constraints softened: max slack {plan.max_slack:.3f}',
                                   throttle_duration_sec=1.0)
        self.plan, self.plan_stamp_ns = plan, t
        self.plan_pub.publish(self.to_message(plan, t, restarted, state.episode))

    def to_message(self, plan: MpcPlan, t: int, restarted: bool, episode: int) -> LipTrajectory:
        msg = LipTrajectory()
        msg.header.stamp = stamp_from_ns(t)
        msg.header.frame_id = 'foot'
        msg.framework = self.framework
        msg.replan_period = self.replan_ns / 1e9
        msg.template_reset = restarted
        msg.episode = episode
        msg.mass = self.template.mass
        msg.com_height = self.template.com_height
        msg.omega = self.template.omega
        msg.t = plan.t.tolist()
        msg.lip_x = plan.lip_x.tolist()
        msg.lip_l_x = plan.lip_l_x.tolist()
        msg.u_lip = plan.u_lip.tolist()
        if len(plan.task_states):
            ts, ti = plan.task_states, plan.task_inputs
            msg.task_x, msg.task_z, msg.task_k, msg.task_l_x, msg.task_l_z = (ts[:, i].tolist() for i in range(5))
            msg.task_k_dot, msg.task_l_x_dot, msg.task_l_z_dot = (ti[:, i].tolist() for i in range(3))
        msg.solver_status = plan.status
        msg.iterations = int(plan.iterations)
        msg.solve_time_ms = float(plan.solve_time_ms)
        msg.converged = bool(plan.converged)
        msg.slack_active = bool(plan.slack_active)
        msg.max_slack = float(plan.max_slack)
        return msg

    def summary(self) -> str:
        ms = np.array(self.solve_ms) if self.solve_ms else np.zeros(1)
        return (f'{self.counts}, solve ms p50 {np.median(ms):.2f} p99 {np.percentile(ms, 99):.2f}, '
                f'dropped: {self.drops.counts or 0}')


def main(args=None):
    run_node(MpcNode, 'mpc', args=args)


if __name__ == '__main__':
    main()
