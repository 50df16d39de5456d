"""The graph's controllers and the simulator stepped in one process, in lockstep order, without ROS.

The same modules as the nodes (template MPC, interface design, feedback linearization or QP
tracker, MuJoCo), built from the packages' YAML parameters (asim_ros.config.yaml_parameters, the
files scripts/run.sh passes) plus NODE.PARAM=VALUE overrides. Each control period: measure the
task state from the joints, re-plan on the replanning instants (from the template on the last
plan, as the mpc node does), compute the torque, step the physics. Used by
`push_sweep.py --single-process` and `bench.py --mpc`; the results are not the graph's.
"""
from __future__ import annotations

import time


class ClosedLoop:
    def __init__(self, framework: str, sets=()):
        from asim_interface.centroidal import CentroidalModel
        from asim_interface.design import design_from_parameters
        from asim_interface.robot_models import template_and_contact
        from asim_mpc.template_mpc import MpcConfig, TemplateMpc
        from asim_ros.config import yaml_parameters
        from asim_sim.simulation import BalancerSim, SimConfig
        from asim_wbc.anchors import check_anchor, contact_consistent_anchor
        from asim_wbc.feedback_linearization import FeedbackLinearization
        from asim_wbc.qp_tracker import QpTracker

        params = {node: yaml_parameters(node, sets) for node in ('sim', 'mpc', 'interface', 'wbc')}
        mpc_p, wbc_p = params['mpc'], params['wbc']
        self.framework = framework
        self.sim = BalancerSim(SimConfig.from_parameters(params['sim']))
        self.template, self.contact = template_and_contact(mu=mpc_p['friction'])
        proposed = framework == 'proposed'
        self.design = design_from_parameters(self.template, params['interface']) if proposed else None
        self.mpc = TemplateMpc(self.template, self.design, self.contact,
                               MpcConfig.from_parameters({**mpc_p, 'framework': framework}, realtime=False))
        self.controller = (FeedbackLinearization.from_parameters(wbc_p) if proposed
                           else QpTracker.from_parameters(wbc_p, self.contact))
        # --- wbc.anchor: contact_consistent (the proposed framework's anchor layer within the
        # contact and torque limits; the template state then runs on the input actually used).
        self.anchor, self.x_lip_used = None, None
        self.template_changed = 0            # control periods whose template input was moved
        self.not_exact = 0                   # control periods whose interface was not realised
        self.not_certified = 0               # ... and that did not keep V's decay either
        anchor = check_anchor(wbc_p['anchor'])
        if proposed and anchor == 'contact_consistent':
            self.anchor = contact_consistent_anchor(wbc_p, self.design)
        # --- end wbc.anchor
        self.centroidal = CentroidalModel()
        self.period = self.sim.config.control_period
        self.replan_steps = max(1, int(round(mpc_p['replan_period'] / self.period)))
        self.offset = mpc_p['template_offset_x']
        self.steps = 0
        self.plan, self.plan_step = None, 0
        self.solve_ms: list[float] = []      # wall time of each MPC solve
        self.unconverged = 0                 # solves whose plan was not used (the fallback was)
        self.slack_active = 0                # solves whose plan needed contact slack
        self.control_ms: list[float] = []    # wall time of each torque (interface + wbc)
        # Control periods whose commanded u_task leaves the exact CWC by more than the interface
        # node's tolerance (proposed only: the standard QP imposes the CWC on what it realises).
        self.outside_cwc = 0
        self.contact_tolerance = params['interface']['contact_tolerance']

    def push(self, body: str, force, point, duration: float):
        """A push starting with the next step."""
        self.sim.start_push(body, force, point, duration)

    def step(self):
        """One control period; the ground truth after it."""
        from asim_interface.cwc import satisfies_exact_cwc
        from asim_interface.template import ILX, IX, IZ
        from asim_mpc.template_mpc import template_start

        q, v = self.sim.joint_positions(), self.sim.joint_velocities()
        x_task = self.centroidal.task_state(q, v)
        elapsed = (self.steps - self.plan_step) * self.period
        if self.steps % self.replan_steps == 0:
            x_lip0 = template_start(self.framework, self.template, x_task, self.plan, elapsed, self.offset)
            if self.x_lip_used is not None:             # wbc.anchor: contact_consistent
                x_lip0 = self.x_lip_used
            start = time.perf_counter()
            self.plan = self.mpc.solve(x_lip0, x_task, self.contact.sole_centre)
            self.solve_ms.append(1e3 * (time.perf_counter() - start))
            self.unconverged += not self.plan.converged
            self.slack_active += self.plan.slack_active
            self.plan_step, elapsed = self.steps, 0.0
        x_lip, u_lip = self.plan.template_at(self.template, elapsed)
        start = time.perf_counter()
        if self.anchor is not None:                     # wbc.anchor: contact_consistent
            if self.x_lip_used is not None:
                x_lip = self.x_lip_used
            answer = self.anchor.compute(q, v, x_lip, u_lip)
            tau, u_task = answer.tau, answer.u_task_interface
            self.x_lip_used = self.template.propagate_template(x_lip, answer.u_lip_used, self.period,
                                                               answer.flywheel_used)
            self.template_changed += answer.template_changed
            self.not_exact += not answer.exact
            self.not_certified += not answer.certified
        elif self.framework == 'proposed':
            u_task = self.design.u_task(x_task, x_lip, u_lip)
            tau = self.controller.compute(q, v, u_task).tau
        else:
            tau = self.controller.compute(q, v, float(x_lip[IX]), float(x_lip[ILX]),
                                          self.template.omega ** 2 * (float(x_lip[IX]) - u_lip)).tau
        self.control_ms.append(1e3 * (time.perf_counter() - start))
        if self.framework == 'proposed':
            self.outside_cwc += not satisfies_exact_cwc(x_task[[IX, IZ]], u_task[[1, 2]], u_task[0],
                                                        self.contact, self.contact_tolerance)
        self.sim.step(tau)
        self.steps += 1
        return self.sim.ground_truth()

    def run(self, steps: int, pushes=None) -> list:
        """`steps` control periods, or fewer: it stops after the step on which the robot fell.
        pushes: {step index: (body, force, point, duration)}, each started before that step.
        Returns the ground truth after every step taken."""
        pushes = pushes or {}
        truths = []
        for i in range(steps):
            if i in pushes:
                self.push(*pushes[i])
            truths.append(self.step())
            if truths[-1].fallen:
                break
        return truths
