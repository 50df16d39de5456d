"""The mpc node: plans the LIP template every `replan_period` of sim time and publishes the plan.

It owns the template, a virtual system: each plan starts from the template state on the previous
plan at the current time, and only at start-up and after /asim/reset from the measured
centroidal state (plus `template_offset_x`). The measured task state x_task(0) enters the
proposed framework's constraints; the standard framework re-plans from the measured CoM state.
A solve is triggered by the /asim/robot_state of each replanning instant (it carries the joint
state of its stamp, so the task state is measured exactly as the interface measures it from
/joint_states), so lockstep runs are deterministic. The other states are skipped unparsed. In
realtime the state of the instant itself may have been pushed out of the one-deep queue: the
first state of each replanning period triggers the solve instead.
"""
from __future__ import annotations

import time
from collections import deque

import numpy as np
from asim_msgs.msg import LipTrajectory, RobotState
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from asim_interface.centroidal import CentroidalModel
from asim_interface.parameters import declare_design
from asim_interface.robot_models import template_and_contact
from asim_ros.diagnostics import OK, WARN, Diagnostics
from asim_ros.messages import control_qos, PLAN_PUBLISH_QOS, DropCounter, Throttle, peek_stamp_ns, stamp_from_ns
from asim_ros.node_main import run_node
from asim_ros.intra_process import Composable
from asim_description.robot import ACTUATED_JOINTS
from asim_ros.params import ParameterError, declare

from .template_mpc import FRAMEWORKS, MpcConfig, MpcPlan, TemplateMpc, template_start
from asim_ros.topics import LIP_TRAJECTORY, ROBOT_STATE


# s of wall time without a robot state after which the mpc reports the sim as missing.
SILENCE_S = 1.0
# A state this many replanning periods older than the last plan means the sim was restarted.
RESTART_PERIODS = 10

# States kept for the mpc in lockstep: two replanning periods of a 1 kHz sim and a margin.
LOCKSTEP_STATE_DEPTH = 32


class MpcNode(Composable):
    def __init__(self, **options):
        super().__init__('mpc', **options)
        self.framework = declare(self, 'framework', str, '', lambda v: v in FRAMEWORKS,
                                 f'expected one of {FRAMEWORKS}')
        self.mode = declare(self, 'mode', str, '', lambda v: v in ('realtime', 'lockstep'))
        mu = declare(self, 'friction', float, '', lambda v: 0 < v <= 5)
        self.replan_ns = int(round(declare(self, 'replan_period', float, 's', lambda v: 0 < v <= 1) * 1e9))
        self.offset = declare(self, 'template_offset_x', float, 'm', lambda v: abs(v) < 0.5)
        self.template, contact = template_and_contact(mu=mu)
        self.design = declare_design(self, self.template) if self.framework == 'proposed' else None
        params = dict(
            framework=self.framework,
            horizon_steps=declare(self, 'horizon_steps', int, '', lambda v: 1 <= v <= 500, '1..500 knots'),
            knot_dt=declare(self, 'knot_dt', float, 's', lambda v: 0 < v <= 1),
            cwc_method=declare(self, 'cwc_method', str, '', lambda v: v in ('tight', 'vertex')),
            cwc_sole_margin=declare(self, 'cwc_sole_margin', float, 'm', lambda v: 0 <= v < 0.5, '0 to 0.5 m'),
            weight_com_x=declare(self, 'weight_com_x', float, '', lambda v: v > 0),
            weight_l_x=declare(self, 'weight_l_x', float, '', lambda v: v >= 0),
            weight_u_lip=declare(self, 'weight_u_lip', float, '', lambda v: v > 0),
            slack_weight_linear=declare(self, 'slack_weight_linear', float, '', lambda v: v > 0),
            slack_weight_quadratic=declare(self, 'slack_weight_quadratic', float, '', lambda v: v > 0),
            eps_abs=declare(self, 'eps_abs', float, '', lambda v: v > 0),
            eps_rel=declare(self, 'eps_rel', float, '', lambda v: v >= 0),
            max_iter=declare(self, 'max_iter', int, '', lambda v: v > 0),
            time_limit=declare(self, 'time_limit', float, 's', lambda v: v >= 0),
        )
        config = MpcConfig.from_parameters(params, realtime=self.mode == 'realtime')
        if config.horizon < 0.2:
            raise ParameterError('parameters mpc.horizon_steps * mpc.knot_dt must give a horizon of at least 0.2 s')
        self.mpc = TemplateMpc(self.template, self.design, contact, config)
        self.support_centre = contact.sole_centre
        self.centroidal = CentroidalModel()
        self.drops = DropCounter(self.get_logger())
        self.warn_throttle = Throttle(1.0)
        self.plan: MpcPlan | None = None
        self.plan_stamp_ns = -1
        self.joint_count = len(ACTUATED_JOINTS)
        self.last_message: LipTrajectory | None = None
        self.episode: int | None = None
        self.counts = {'solves': 0, 'not_converged': 0, 'slack_active': 0, 'skipped_stale': 0, 'sim_restarts': 0}
        self.last_state_wall = time.monotonic()
        self.solve_ms: deque[float] = deque(maxlen=20000)
        self.diagnostics = Diagnostics(self, self.report)
        self.plan_pub = self.create_publisher(LipTrajectory, LIP_TRAJECTORY, PLAN_PUBLISH_QOS)
        # Raw: only one state in `replan_period` is needed, the others are skipped unparsed.
        # In lockstep the sim waits for the plan of its replanning-instant state, and the nine
        # states after it and any foreign ones come on the same topic: a queue of one period and
        # more keeps a burst from pushing that state out before it is read.
        state_qos = (control_qos(self.mode) if self.mode == 'realtime' else
                     QoSProfile(depth=LOCKSTEP_STATE_DEPTH, reliability=ReliabilityPolicy.RELIABLE))
        self.create_subscription(RobotState, ROBOT_STATE, self.on_robot_state, state_qos, raw=True)
        self.get_logger().info(
            f'mpc ready: framework={self.framework}, horizon {self.mpc.config.horizon:.2f} s '
            f'({config.horizon_steps} knots), replan every {self.replan_ns / 1e6:.0f} ms, '
            f'CWC {config.cwc_method}, m={self.template.mass:.2f} kg, h={self.template.com_height:.4f} m')

    # --- input: one robot state per replanning period ----------------------------------
    def on_robot_state(self, raw: bytes):
        self.last_state_wall = time.monotonic()
        try:
            t = peek_stamp_ns(raw)
            if self.time_went_back(t):
                self.sim_restarted(t)
            if not self.is_trigger(t):
                return
            if self.last_message is not None and t == self.plan_stamp_ns:
                # The sim repeats its first state until it is answered: send the same plan.
                self.plan_pub.publish(self.last_message)
                return
            state = deserialize_message(raw, RobotState)
        except Exception as exc:  # noqa: BLE001 - a malformed message is dropped, never fatal
            self.drops.drop('/asim/robot_state', f'cannot read: {exc}')
            return
        q, v = np.asarray(state.joint_position), np.asarray(state.joint_velocity)
        if q.shape != (self.joint_count,) or v.shape != (self.joint_count,):
            self.drops.drop('/asim/robot_state', f'joint state is not {self.joint_count} positions and velocities')
            return
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            self.drops.drop(ROBOT_STATE, 'non-finite joint state')
            return
        if t <= self.plan_stamp_ns:
            self.drops.drop(ROBOT_STATE, 'stamp not newer than the last plan')
            return
        if self.mode == 'realtime' and self.get_clock().now().nanoseconds - t > self.replan_ns:
            self.counts['skipped_stale'] += 1   # a newer trigger is already waiting
            return
        self.solve(t, self.centroidal.task_state(q, v), state)

    def time_went_back(self, t: int) -> bool:
        """A state, and the simulation clock with it, well before the last plan: a restarted sim
        (one stale message alone, with /clock going on, is only dropped)."""
        back = self.plan_stamp_ns - self.replan_ns * RESTART_PERIODS
        return t < back and self.get_clock().now().nanoseconds < back

    def sim_restarted(self, t: int):
        """Time went back: the sim (composed: the whole control process) was restarted."""
        self.get_logger().warn(f'simulation time went back from {self.plan_stamp_ns / 1e9:.3f} s to '
                               f'{t / 1e9:.3f} s: the sim restarted; planning from its state anew')
        self.counts['sim_restarts'] += 1
        self.plan, self.plan_stamp_ns, self.last_message, self.episode = None, -1, None, None

    def is_trigger(self, t: int) -> bool:
        if self.mode == 'lockstep' or t == self.plan_stamp_ns:
            return t % self.replan_ns == 0
        return t // self.replan_ns > self.plan_stamp_ns // self.replan_ns

    # --- planning --------------------------------------------------------------------------
    def template_start(self, t: int, x_task: np.ndarray, episode: int) -> tuple[np.ndarray, bool]:
        """Template state at t, and whether the template was (re)started from the measurement."""
        restart = self.plan is None or episode != self.episode
        if restart:
            if self.plan is not None:   # the MPC built at start-up has not solved anything yet
                self.mpc.reset()
            self.episode = episode
        previous = None if restart else self.plan
        return template_start(self.framework, self.template, x_task, previous,
                              (t - self.plan_stamp_ns) / 1e9, self.offset), restart

    def solve(self, t: int, x_task: np.ndarray, state: RobotState):
        x_lip0, restarted = self.template_start(t, x_task, state.episode)
        plan = self.mpc.solve(x_lip0, x_task, self.support_centre)
        self.counts['solves'] += 1
        self.solve_ms.append(plan.solve_time_ms)
        if not plan.converged:
            self.counts['not_converged'] += 1
            if self.warn_throttle():
                self.get_logger().warn(f'MPC did not converge ({plan.status}); using the fallback plan '
                                       f'({self.counts["not_converged"]} so far)')
        if plan.slack_active:
            self.counts['slack_active'] += 1
            if self.warn_throttle():
                self.get_logger().warn(f'contact constraints softened: max slack {plan.max_slack:.3f} '
                                       f'({self.counts["slack_active"]} plans so far)')
        self.plan, self.plan_stamp_ns = plan, t
        self.last_message = self.to_message(plan, t, restarted, state.episode)
        self.plan_pub.publish(self.last_message)
        self.diagnostics.maybe_publish(t)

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

    def idle_work(self):
        """While no robot state comes (the sim, or the composed control process, is gone), say
        so on /diagnostics once a second: the solves that normally publish them have stopped."""
        if time.monotonic() - self.last_state_wall > SILENCE_S:
            self.diagnostics.maybe_publish()

    def report(self):
        values = dict(self.counts, dropped=self.drops.total)
        silent = time.monotonic() - self.last_state_wall
        if silent > SILENCE_S:
            return WARN, f'no robot state for {silent:.1f} s: is the sim (the control process) running?', values
        if self.solve_ms:
            ms = np.fromiter(self.solve_ms, dtype=float)
            values.update(solve_ms_p50=float(np.percentile(ms, 50)), solve_ms_p99=float(np.percentile(ms, 99)))
        if self.plan is not None and not self.plan.converged:
            return WARN, f'last solve did not converge ({self.plan.status}): fallback plan', values
        if self.plan is not None and self.plan.slack_active:
            return WARN, 'contact constraints softened in the last plan', values
        return OK, 'running', values

    def summary(self) -> str:
        ms = np.array(self.solve_ms) if self.solve_ms else np.zeros(1)
        return (f'{self.counts}, solve ms p50 {np.median(ms):.2f} p99 {np.percentile(ms, 99):.2f}, '
                f'dropped: {self.drops.counts or 0}')


def main(args=None):
    run_node(MpcNode, 'mpc', args=args)


if __name__ == '__main__':
    main()
