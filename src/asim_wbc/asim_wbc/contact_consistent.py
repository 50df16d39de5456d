"""Anchor layer of the proposed framework that respects contact: contact-consistent feedback
linearization.

The interface commands u_task = R u_lip + Q x_lip + K (x_task - P x_lip). The plain feedback
linearization (feedback_linearization.py) realises it whatever the contact can bear; this layer
keeps the torque limits and the exact contact wrench cone (CWC) at the measured CoM, and keeps the
certificate in one of two ways (`realisation`):
- 'interface': u_task exactly where that is feasible, else the least change of the *template*
  side, as in Kurtz, Wensing and Lin, "Approximate Simulation for Template-Based Whole-Body
  Control" (RA-L 2021): there the template input is a decision variable near its nominal value
  and the interface is an equality on the realised dynamics. The approximate-simulation relation
  holds for any template input, so the certificate is kept whenever the interface is realised
  exactly, provided the template state follows the input that was used (AnchorResult.u_lip_used).
- 'decay': any momentum rate under which the simulation function V still decays at the design's
  rate keeps the certificate, not only the interface's; the anchor takes the one nearest u_task,
  traded against the posture task (below). Measured better on pushes with the sole kept flat
  (results/push_recovery.md).

Model: the fixed-foot rigid body of the feedback linearization (foot flat, 4 joints),
u = A q_ddot + a, tau = M q_ddot + b (b: Coriolis, gravity and the compensated joint damping).
The template input enters u_task through the column r = R[:, 0] only (the CoP moves l_x_dot by
-m w^2 per metre), so with a change delta of u_lip and q_ddot on the exact solutions,

    q_ddot = q_p + G (r delta + sigma) + n s,          u = u_task + r delta + sigma,

q_p the posture projection of the feedback linearization for u_task, G = A^+ and n the unit
null vector of A (s is the posture task's freedom: q_p is its optimum, so its cost is s^2). sigma
is a change of u_task that no template input explains: the interface is then not realised.

Each step, with `realisation` 'interface', in order of priority (lexicographic):
1. exact: delta = 0, sigma = 0, when u_task is inside the CWC (with the margins below) and the
   torques that realise it exactly (a line, along n) meet the torque limits. This is the plain
   feedback linearization's own answer (its null-space step included).
2. template: the smallest |delta| (and then the smallest |s|) for which the interface's output is
   realisable: sigma = 0, the certificate holds for the template driven by u_lip + delta, with
   the template CoP kept on the sole.
3. relaxed: the plain feedback linearization's compromise, |sigma|_W^2 + |r delta|_W^2 +
   w |q_ddot - p|^2 (w = saturation_posture_weight, p the posture acceleration, W the diagonal of
   `compromise_weights`), within the CWC and the torque limits: the interface is not realised
   and the bound must restart (AnchorResult.restart_reason). A lower price on l_z_dot gives up
   height before braking: while friction binds, f_z is what lets the foot brake. With the release
   below it gained a little on pushes with the sole flat (results/push_recovery.md).
4. fallback: no torque within the limits keeps the realised rate in the CWC; the plain feedback
   linearization's bounded least-squares compromise.

With `release` 'capture_point', a step whose measured capture point (the LIP's, x + l_x / (m w);
asim_interface.template.capture_point) lies beyond the sole is 'released': no CoP on the sole
brings the template to rest from there, so by the template's own measure the flat sole cannot be
kept, and holding the anchor to the flat-foot CWC only gives up the momentum rate it would need.
The plain feedback linearization of u_task answers (within the torque limits); the sole may rock,
which the fixed-foot model does not describe, so such a step is not certified. Each step decides
anew, from the measured state alone (no memory, so nothing to reset between episodes): once the
capture point is back over the sole the other stages answer again. With the decay realisation and
the softer design it recovered more random pushes of 3-6 N*s under both criteria than without it
(results/push_recovery.md); the default stays 'none' so that the plain anchor's committed figures
keep their commands.

With `realisation` 'decay' every step is first the compromise of stage 3 with one more row, the
decay condition of the simulation function (a control-Lyapunov-function constraint, as in the
CLF-QPs of Ames, Galloway, Sreenath and Grizzle, IEEE TAC 2014): with u = u_task + sigma the
error e = x_task - P x_lip obeys e_dot = (A1 + B1 K) e + B1 sigma, so V^2 = e^T M e decays at the
design's rate lam, d(V^2)/dt <= -2 lam V^2, exactly when 2 e^T M B1 sigma <= e^T D e with
D = -((A1 + B1 K)^T M + M (A1 + B1 K) + 2 lam M) >= 0: one half-space of sigma. Its answer (stage
'decay') keeps the certificate without realising the interface; the posture task may take what
the half-space leaves. When no torque within the limits keeps both the CWC and the decay, stages
3 and 4 answer as above.

Stages 2, 3 and decay are one small dense QP each (2 to 5 variables, 10 or 11 rows), solved by
DAQP (a dual active-set solver: exact active sets, a few microseconds here;
scripts/anchor_qp_bench.py measures it against ProxQP and OSQP).

The CWC rows are asim_interface.cwc.momentum_rate_rows (exact for the measured CoM), on a sole
shortened by `cop_margin` at both ends and with mu scaled by (1 - friction_margin).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import pinocchio as pin

from asim_interface import cwc
from asim_interface.cwc import ContactParams
from asim_interface.design import InterfaceDesign, flywheel_column
from asim_interface.template import IK, IX, IZ, capture_point
from asim_description import robot

from .feedback_linearization import FeedbackLinearization, fl_arguments, svd
from .qp_tracker import BOUND_BACKOFF

ANCHORS = ('unconstrained', 'contact_consistent')
STAGES = ('exact', 'template', 'decay', 'relaxed', 'fallback', 'released')
SOLVERS = ('daqp', 'proxsuite', 'osqp')
REALISATIONS = ('interface', 'decay')
RELEASES = ('none', 'capture_point')

# The margins of the contact the anchor keeps (m of sole at heel and toe; fraction of mu), the
# largest change of the template CoP in one control period (m; the template CoP also keeps the
# sole), the template flywheel's limits and the QP solver are parameters (config/wbc.yaml,
# anchor_*). Push sweeps (single-process, sole flat) measured best without any template CoP
# change (0): moving it by up to 0.1 m or up to the whole sole lost on the arm tip
# (results/push_recovery.md).
# Cost weights of the QPs, per unit squared: the template's force change (m w^2 delta, N), the
# flywheel's (|R column| tau, N), the unexplained change sigma (N) and the posture freedom s (rad/s^2). Their ratios make the
# priorities: sigma before delta before s. With these a minimal delta sits on its constraint
# (exactly minimal) unless it is below ~1e-3 N (0.02 mm of CoP).
WEIGHT_TEMPLATE_FORCE = 1.0
WEIGHT_FLYWHEEL_FORCE = 1.0
WEIGHT_UNEXPLAINED = 1.0e4
WEIGHT_POSTURE_FREEDOM = 1.0e-6
# Tolerance of the feasibility checks on the exact answer (N, N*m).
EXACT_TOLERANCE = 1.0e-9
# A |sigma| below this (N) counts as zero: the solver's accuracy, far below contact_tolerance.
SIGMA_TOLERANCE = 1.0e-7
# A template change below this (m; N*m) is the solver's rounding of zero.
DELTA_TOLERANCE = 1.0e-10
FLYWHEEL_TOLERANCE = 1.0e-8
_INF = 1.0e30
# Share of the decay condition's room the decay stage may use (sampling: the torque is held
# for a control period).
DECAY_FRACTION = 0.9


@dataclass(frozen=True)
class AnchorResult:
    """One answer of the contact-consistent anchor (plain numbers and arrays: publishable).

    tau: joint torques (N*m), joint1..joint4, within the torque limit.
    q_ddot: joint accelerations of the fixed-foot model under tau.
    x_task: measured [x, z, k, l_x, l_z] of the moving bodies.
    u_task: [k_dot, l_x_dot, l_z_dot] the model realises under tau (N*m, N, N).
    u_task_interface: the interface's output for the template input used, u_lip_used.
    u_task_planned: the interface's output for the plan's template input u_lip_plan.
    u_lip_plan, u_lip_used: template CoP (m from the foot origin) of the plan and the one used.
    flywheel_plan, flywheel_used: the template's flywheel torque (N*m) before and after the
        anchor's change (both 0 without a flywheel).
    template_changed: u_lip_used or flywheel_used differs from the plan's; the template state
        must follow both (LipTemplate.propagate_template) for the certificate to hold.
    exact: u_task equals u_task_interface (the interface is realised).
    certified: the step keeps the certificate: exact on the flat foot (not released), or the
        decay stage's answer, under which V still decays at the design's rate lam.
    stage: which of STAGES answered (module docstring).
    saturated: a torque is at its limit.
    iterations: QP solver iterations (0 for the exact stage).
    contact: the robot's contact (the whole sole, no margins), on which cwc_margin is measured.
    """

    tau: np.ndarray
    q_ddot: np.ndarray
    x_task: np.ndarray
    u_task: np.ndarray
    u_task_interface: np.ndarray
    u_task_planned: np.ndarray
    u_lip_plan: float
    u_lip_used: float
    flywheel_plan: float
    flywheel_used: float
    template_changed: bool
    exact: bool
    certified: bool
    stage: str
    saturated: bool
    iterations: int
    contact: ContactParams = field(repr=False)

    @cached_property
    def cwc_margin(self) -> np.ndarray:
        """Exact CWC margins of u_task on the whole sole (cwc.WRENCH_ROW_NAMES; >= 0 holds).
        Taken when first asked for: the wbc node reports them after the torque is out, so they
        are not part of the control step's time."""
        return cwc.exact_cwc_margin(self.x_task[[IX, IZ]], self.u_task[1:], self.u_task[0], self.contact)

    @property
    def restart_reason(self) -> str:
        """'' while the certificate holds (the template follows u_lip_used), else the reason
        for certificate.CertifiedBound to restart its bound: the contact did not let the
        anchor realise the interface, nor keep V's decay, or the anchor released the flat-foot
        contact (capture point beyond the sole)."""
        return '' if self.certified else 'contact'


class ContactConsistentAnchor:
    """Torques that realise the interface exactly within the CWC and the torque limits, moving
    the template input when needed (module docstring).

    Parameters
    ----------
    design: the approximate-simulation design (its u_task and R).
    contact: contact parameters of the robot (exact CWC rows; the template CoP keeps its sole).
    model, nominal_posture, kp_posture, kd_posture, torque_limit, joint_damping,
    saturation_posture_weight: as FeedbackLinearization, which supplies the dynamics terms, the
        posture task and the exact stage.
    cop_margin: m the CoP keeps from heel and toe; friction_margin: mu is scaled by (1 - it).
    max_template_change: m the template CoP may move in one answer.
    flywheel_torque_limit: N*m, |template flywheel torque| (0: the plain LIP, no flywheel).
    flywheel_momentum_limit: N*m*s, |template k| beyond which the flywheel only returns.
    flywheel_return_rate: 1/s, the flywheel's own torque -rate * k returns the template's k.
    momentum_cap: N*m*s, the angular momentum the limbs may store (0: no cap); beyond it
        sign(k) k_dot <= momentum_cap_rate (cap - |k|) (1/s) returns it.
    template: the LipTemplate of the design (the robot description's when omitted).
    realisation: 'interface' (stages exact, template, relaxed, fallback) or 'decay' (stages
        decay, relaxed, fallback; module docstring).
    release: 'capture_point' releases the contact constraints while the measured capture point
        is beyond the sole (module docstring); 'none' never does (RELEASES).
    compromise_weights: the price of each entry of sigma, [k_dot, l_x_dot, l_z_dot], in the
        compromise of the decay and relaxed stages (three positive numbers; the template's
        change r delta is priced the same way).
    solver: QP solver of stages 2 and 3 (SOLVERS; daqp unless measuring).
    """

    def __init__(self, design: InterfaceDesign, contact: ContactParams,
                 model: pin.Model | None = None, *,
                 kp_posture, kd_posture, torque_limit, saturation_posture_weight,
                 cop_margin: float, friction_margin: float, max_template_change: float,
                 flywheel_torque_limit: float, flywheel_momentum_limit: float,
                 flywheel_return_rate: float, momentum_cap: float,
                 momentum_cap_rate: float, compromise_weights, solver: str,
                 realisation: str = 'interface', release: str = 'none',
                 nominal_posture=robot.NOMINAL_POSTURE, joint_damping=None, template=None):
        self.fl = FeedbackLinearization(model, nominal_posture=nominal_posture,
                                        kp_posture=kp_posture, kd_posture=kd_posture,
                                        torque_limit=torque_limit, joint_damping=joint_damping,
                                        saturation_posture_weight=saturation_posture_weight)
        self.model, self.data, self.nv = self.fl.model, self.fl.data, self.fl.nv
        if abs(contact.moving_mass - self.fl.mass) > 1e-9 * self.fl.mass:
            raise ValueError(f'contact.moving_mass {contact.moving_mass} differs from the '
                             f'model moving mass {self.fl.mass}')
        if not 0.0 <= cop_margin < contact.half_length:
            raise ValueError(f'cop_margin must be in [0, {contact.half_length}), got {cop_margin}')
        if not 0.0 <= friction_margin < 1.0:
            raise ValueError(f'friction_margin must be in [0, 1), got {friction_margin}')
        if solver not in SOLVERS:
            raise ValueError(f'unknown solver {solver!r}, expected one of {SOLVERS}')
        self.design = design
        self.contact = contact
        self.limits = replace(contact, x_heel=contact.x_heel + cop_margin,
                              x_toe=contact.x_toe - cop_margin,
                              mu=contact.mu * (1.0 - friction_margin))
        self.r = np.asarray(design.R, dtype=float)[:, 0].copy()
        if not np.any(self.r):
            raise ValueError('the design has no template input column in R')
        self.solver = solver
        self.posture_weight = float(saturation_posture_weight)
        if not max_template_change >= 0.0:
            raise ValueError(f'max_template_change must be >= 0, got {max_template_change}')
        self.max_template_change = float(max_template_change)
        for name, value in (('flywheel_torque_limit', flywheel_torque_limit),
                            ('flywheel_momentum_limit', flywheel_momentum_limit),
                            ('flywheel_return_rate', flywheel_return_rate),
                            ('momentum_cap', momentum_cap), ('momentum_cap_rate', momentum_cap_rate)):
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {value}')
        self.flywheel_torque_limit = float(flywheel_torque_limit)
        self.flywheel_momentum_limit = float(flywheel_momentum_limit)
        self.flywheel_return_rate = float(flywheel_return_rate)
        self.momentum_cap, self.momentum_cap_rate = float(momentum_cap), float(momentum_cap_rate)
        weights = np.asarray(compromise_weights, dtype=float).reshape(-1)
        if weights.shape != (3,) or not np.all(np.isfinite(weights) & (weights > 0.0)):
            raise ValueError(f'compromise_weights must be 3 finite positive numbers, got {compromise_weights}')
        self.compromise_weights = weights
        if template is None:
            from asim_interface.robot_models import template_and_contact
            template = template_and_contact(contact.mu, self.model)[0]
        self.template = template
        self.r_fw = flywheel_column(template)
        finite = np.isfinite(self.fl.torque_limit)
        self._torque_bound = np.where(
            finite, np.maximum(self.fl.torque_limit - BOUND_BACKOFF, 0.5 * self.fl.torque_limit),
            _INF)
        # Scale of each variable, so that the QP's cost is |y|^2 with y = scale * x:
        # x = [s, delta, tau (the flywheel's change), sigma (3)].
        template_force = float(np.linalg.norm(self.r))
        flywheel_force = float(np.linalg.norm(self.r_fw))
        self._scale = np.sqrt(np.r_[WEIGHT_POSTURE_FREEDOM,
                                    WEIGHT_TEMPLATE_FORCE * template_force ** 2,
                                    WEIGHT_FLYWHEEL_FORCE * flywheel_force ** 2,
                                    np.full(3, WEIGHT_UNEXPLAINED)])
        self._solve = _SOLVE[solver]
        if realisation not in REALISATIONS:
            raise ValueError(f'unknown realisation {realisation!r}, expected one of {REALISATIONS}')
        self.realisation = realisation
        if release not in RELEASES:
            raise ValueError(f'unknown release {release!r}, expected one of {RELEASES}')
        self.release = release
        # The decay stage's row on sigma: 2 e^T M B1 sigma <= e^T D e (InterfaceDesign.decay_matrix).
        self._decay_b = 2.0 * design.M @ design.B1
        self._decay_d = design.decay_matrix
        self._solve(np.eye(1), np.zeros(1), np.eye(1), -np.ones(1), np.ones(1))  # imports it
        # Without a flywheel its torque change tau is no variable of the QPs (nor its bound row).
        self._flywheel = flywheel = self.flywheel_torque_limit > 0.0
        self._vars = np.arange(6) if flywheel else np.array([0, 1, 3, 4, 5])
        self._template_vars = self._vars[:3] if flywheel else self._vars[:2]
        self._identity_t, self._zero_t = np.eye(len(self._template_vars)), np.zeros(len(self._template_vars))
        # The compromise prices sigma's entries by compromise_weights and the template's changes
        # (r delta, r_fw tau) as the sigma that would stand in for them.
        self._relaxed_weights = np.diag(np.r_[0.0, self.r @ (weights * self.r),
                                              self.r_fw @ (weights * self.r_fw), weights])
        self._hess_vars = np.ix_(self._vars, self._vars)
        # The QPs' rows on [s, delta, tau, sigma]: the torque limits (nv), the rate rows (the
        # CWC rows and the storage row), the bounds of delta (and of tau), and last the decay
        # stage's row.
        self._n_rate = len(cwc.WRENCH_ROW_NAMES) + 1
        self._n_rows = self.nv + self._n_rate + len(self._template_vars) - 1
        self._template_rows = np.eye(6)[1:len(self._template_vars)]
        # The rate rows' storage, refilled per call.
        self._rows = np.zeros((self._n_rate, 3))
        self._bounds = np.zeros(self._n_rate)

    @classmethod
    def from_parameters(cls, params, design: InterfaceDesign, contact: ContactParams,
                        model: pin.Model | None = None, **keywords) -> 'ContactConsistentAnchor':
        """The anchor from the wbc parameters (names as in config/wbc.yaml); `keywords`,
        constructor arguments, add to them or replace them (tools and tests)."""
        arguments = dict(fl_arguments(params), cop_margin=params['anchor_cop_margin'],
                         friction_margin=params['anchor_friction_margin'],
                         max_template_change=params['anchor_max_template_change'],
                         flywheel_torque_limit=params['anchor_flywheel_torque_limit'],
                         flywheel_momentum_limit=params['anchor_flywheel_momentum_limit'],
                         flywheel_return_rate=params['anchor_flywheel_return_rate'],
                         momentum_cap=params['anchor_momentum_cap'],
                         momentum_cap_rate=params['anchor_momentum_cap_rate'],
                         compromise_weights=params['anchor_compromise_weights'],
                         solver=params['anchor_solver'],
                         realisation=params['anchor_realisation'],
                         release=params['anchor_release'])
        return cls(design, contact, model, **{**arguments, **keywords})

    def compute(self, q, v, x_lip, u_lip: float) -> AnchorResult:
        """Torques for joint positions q, velocities v (4 each), the template state x_lip (5)
        and the plan's template input u_lip (CoP, m from the foot origin). The stages of the
        module docstring, in its order."""
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        if q.shape != (self.nv,) or v.shape != (self.nv,):
            raise ValueError(f'expected q and v of shape ({self.nv},)')
        u_lip = float(np.asarray(u_lip, dtype=float).reshape(-1)[0])
        fl = self.fl
        x_task, A, a = fl.centroidal.maps(q, v)
        k_lip = float(np.asarray(x_lip, dtype=float)[IK])
        fw_plan, fw_lo, fw_hi = self._flywheel_bounds(k_lip)
        u_plan = self.design.u_task(x_task, x_lip, [u_lip])
        if fw_plan:
            u_plan = u_plan + self.r_fw * fw_plan
        if self.release == 'capture_point' and not (
                self.contact.x_heel <= capture_point(self.template, x_task) <= self.contact.x_toe):
            # released: the plain feedback linearization (module docstring).
            plain = fl.answer(q, v, u_plan, x_task, A, a)
            return self._result(plain.tau, plain.q_ddot, x_task, A, a, u_plan, u_plan, u_lip,
                                fw_plan, 0.0, 0.0, 'released', not plain.u_task_error.any(), 0)
        p = fl.posture_acceleration(q, v)
        q_p, damped = fl.posture_projection(A, a, p, u_plan)
        a_u, b_u = self._rate_rows(x_task)
        damping = fl.joint_damping * v

        if (self.realisation == 'interface' and not damped
                and (a_u @ u_plan <= b_u + EXACT_TOLERANCE).all()):
            # 1. exact: the plain feedback linearization's exact answer within the torque limits
            # (its null-space step included), u_task being inside the cone.
            exact, _ = fl.exact_answer(q, v, q_p, A, x_task, damping)
            if exact is not None:
                return self._result(exact.tau, exact.q_ddot, x_task, A, a, u_plan, u_plan, u_lip,
                                    fw_plan, 0.0, 0.0, 'exact', True, 0)

        mass_matrix = fl.mass_matrix(q)
        bias = pin.nle(self.model, self.data, q, v) + damping
        problem = self._qp_problem(A, a, p, q_p, damped, u_plan, a_u, b_u, mass_matrix, bias,
                                   u_lip, fw_lo, fw_hi)
        if problem is not None:
            q_exact, tau_p, cols, t_cols, rows, lower, upper = problem
            answer = self._qp_stages(x_task, x_lip, p, q_exact, cols, rows, lower, upper)
            if answer is not None:
                x, found, iterations = answer
                explained = bool(max(abs(x[3]), abs(x[4]), abs(x[5])) < SIGMA_TOLERANCE)
                if explained:
                    x[3:] = 0.0
                    found = 'template' if found == 'relaxed' else found
                q_ddot = q_exact + cols @ x
                tau = tau_p + t_cols @ x
                delta = float(x[1]) if abs(x[1]) > DELTA_TOLERANCE else 0.0
                d_fw = float(x[2]) if abs(x[2]) > FLYWHEEL_TOLERANCE else 0.0
                u_used = u_plan + self.r * delta + self.r_fw * d_fw if delta or d_fw else u_plan
                return self._result(tau, q_ddot, x_task, A, a, u_used, u_plan,
                                    u_lip, fw_plan, delta, d_fw, found, explained, iterations,
                                    mass_matrix, bias)
        # 4. fallback: the plain feedback linearization's compromise within the torque limits.
        answer = fl.saturated_answer(q, v, u_plan, x_task, A, a, p, damping, fl.inverse_inertia(q))
        return self._result(answer.tau, answer.q_ddot, x_task, A, a, u_plan, u_plan, u_lip, fw_plan,
                            0.0, 0.0, 'fallback', False, 0)

    def _qp_problem(self, A, a, p, q_p, damped, u_plan, a_u, b_u, mass_matrix, bias, u_lip,
                    fw_lo, fw_hi):
        """The QPs' terms on x = [s, delta, tau, sigma] (module docstring): (q_exact, tau_p,
        cols, t_cols, rows, lower, upper), with q_ddot = q_exact + cols x, tau = tau_p + t_cols x
        and the rows of __init__ (the last, the decay stage's, filled by _qp_stages); None when A
        has lost rank (no exact solutions to move along)."""
        u_sv, sigma_a, vt = svd(A)
        if not sigma_a[-1] > 1e-6 * sigma_a[0]:
            return None
        gain = vt[:3].T @ (u_sv.T / sigma_a[:, None])          # A^+ (A has full row rank)
        null = vt[-1]
        q_exact = q_p if not damped else p + gain @ (u_plan - a - A @ p)
        tau_p = mass_matrix @ q_exact + bias
        # q_ddot per [s, delta, tau, sigma]
        cols = np.empty((self.nv, 6))
        # (Without a flywheel, its column is no variable's: zeros.)
        cols[:, 0], cols[:, 1], cols[:, 3:] = null, gain @ self.r, gain
        cols[:, 2] = gain @ self.r_fw if self._flywheel else 0.0
        t_cols = mass_matrix @ cols
        # The rows in place (the QPs' rows in __init__): numpy's stacking functions took a tenth
        # of the step.
        n, rate, m = self.nv, self.nv + self._n_rate, self._n_rows
        rows, lower, upper = np.empty((m + 1, 6)), np.empty(m + 1), np.empty(m + 1)
        rows[:n], lower[:n], upper[:n] = t_cols, -self._torque_bound - tau_p, self._torque_bound - tau_p
        rows[n:rate, 0], rows[n:rate, 1], rows[n:rate, 3:] = 0.0, a_u @ self.r, a_u
        rows[n:rate, 2] = a_u @ self.r_fw if self._flywheel else 0.0
        lower[n:rate], upper[n:rate] = -_INF, b_u - a_u @ u_plan
        rows[rate:m] = self._template_rows
        lower[rate] = min(max(self.contact.x_heel - u_lip, -self.max_template_change), 0.0)
        upper[rate] = max(min(self.contact.x_toe - u_lip, self.max_template_change), 0.0)
        lower[rate + 1:m], upper[rate + 1:m] = fw_lo, fw_hi
        return q_exact, tau_p, cols, t_cols, rows, lower, upper

    def _qp_stages(self, x_task, x_lip, p, q_exact, cols, rows, lower, upper):
        """2./3. the least template change (realisation 'interface'), or the answer within V's
        decay ('decay'), then the least unexplained change: (x, stage, iterations), or None when
        no QP is feasible."""
        x, iterations = np.zeros(6), 0
        v_, m = self._vars, self._n_rows
        if self.realisation == 'interface':
            # template: min w_s s^2 + w_d (r delta)^2 + w_f (r_fw tau)^2 with sigma = 0,
            # on scaled variables.
            tv = self._template_vars
            scaled = rows[:m, tv] / self._scale[tv]
            y, iterations = self._solve(self._identity_t, self._zero_t, scaled, lower[:m], upper[:m])
            if y is not None:
                x[tv] = y / self._scale[tv]
                return x, 'template', iterations
        # The compromise of the plain feedback linearization's saturated answer,
        # |u - u_interface|^2 + w |q_ddot - p|^2, with the template's share of the change
        # (r delta) paid as the rest (sigma): the cost of the decay and relaxed stages.
        w = self.posture_weight
        hess = (w * cols.T @ cols + self._relaxed_weights)[self._hess_vars]
        grad = w * cols[:, v_].T @ (q_exact - p)
        if self.realisation == 'decay':
            # decay: that compromise with sigma kept where V still decays at lam.
            e = self.design.error(x_task, x_lip)
            rows[m, :3], rows[m, 3:] = 0.0, e @ self._decay_b
            lower[m], upper[m] = -_INF, DECAY_FRACTION * (e @ self._decay_d @ e)
            y, iterations = self._solve(hess, grad, rows[:, v_], lower, upper)
            if y is not None:
                x[v_] = y
                return x, 'decay', iterations
        # relaxed: the same compromise within the CWC and the torque limits only.
        y, its = self._solve(hess, grad, rows[:m, v_], lower[:m], upper[:m])
        if y is None:
            return None
        x[v_] = y
        return x, 'relaxed', iterations + its

    def _rate_rows(self, x_task) -> tuple[np.ndarray, np.ndarray]:
        """(rows, bounds) on u = [k_dot, l_x_dot, l_z_dot]: the exact CWC at the measured CoM and
        the storage row sign(k) k_dot <= rate (cap - |k|), which lets the limbs store angular
        momentum up to the cap and returns what is beyond it (a row that always holds when
        there is no cap)."""
        rows, bounds = self._rows, self._bounds
        rows[:-1], bounds[:-1] = cwc.momentum_rate_rows(x_task[[IX, IZ]], self.limits)
        k = float(x_task[IK])
        rows[-1, 0] = -1.0 if k < 0.0 else 1.0
        bounds[-1] = (self.momentum_cap_rate * (self.momentum_cap - abs(k)) if self.momentum_cap > 0.0
                      else _INF)
        return rows, bounds

    def _flywheel_bounds(self, k_lip: float) -> tuple[float, float, float]:
        """(the flywheel's own torque, the least and the largest change of it) for the template's
        k: its own torque returns k at flywheel_return_rate; changes keep |torque| within the
        limit, and beyond the momentum limit only towards k = 0."""
        limit = self.flywheel_torque_limit
        if limit == 0.0:
            return 0.0, 0.0, 0.0
        own = float(np.clip(-self.flywheel_return_rate * k_lip, -limit, limit))
        # own is -rate * k, so it lies within these bounds.
        hi = 0.0 if k_lip >= self.flywheel_momentum_limit else limit
        lo = 0.0 if k_lip <= -self.flywheel_momentum_limit else -limit
        return own, lo - own, hi - own

    def _result(self, tau, q_ddot, x_task, A, a, u_interface, u_plan, u_lip, fw_plan, delta, d_fw,
                stage, exact, iterations, mass_matrix=None, bias=None) -> AnchorResult:
        """`exact`: the torque realises u_interface (no unexplained change sigma)."""
        limit = self.fl.torque_limit
        clipped = np.minimum(np.maximum(tau, -limit), limit)
        if (clipped != tau).any() and mass_matrix is not None:
            q_ddot = np.linalg.solve(mass_matrix, clipped - bias)
        u_task = A @ q_ddot + a
        return AnchorResult(
            tau=clipped, q_ddot=q_ddot, x_task=x_task, u_task=u_task,
            u_task_interface=np.asarray(u_interface, dtype=float),
            u_task_planned=np.asarray(u_plan, dtype=float), u_lip_plan=u_lip,
            u_lip_used=u_lip + delta, flywheel_plan=fw_plan, flywheel_used=fw_plan + d_fw,
            template_changed=delta != 0.0 or d_fw != 0.0, exact=exact,
            certified=(exact and stage != 'released') or stage == 'decay', stage=stage,
            saturated=bool((np.abs(clipped) >= limit - 1e-2).any()),
            iterations=int(iterations), contact=self.contact)


# ---- dense QP: min 1/2 x'Hx + f'x s.t. lower <= C x <= upper; (x, iterations) or (None, its) ----

def _solve_daqp(hess, grad, c_mat, lower, upper):
    import daqp
    x, _, exitflag, info = daqp.solve(np.ascontiguousarray(hess), np.ascontiguousarray(grad),
                                      np.ascontiguousarray(c_mat),
                                      np.ascontiguousarray(upper), np.ascontiguousarray(lower),
                                      np.zeros(c_mat.shape[0], dtype=np.int32))
    its = int(info['iterations'])
    return (np.asarray(x, dtype=float), its) if exitflag == 1 else (None, its)


def _solve_proxsuite(hess, grad, c_mat, lower, upper):
    from proxsuite import proxqp
    n, m = c_mat.shape[1], c_mat.shape[0]
    qp = proxqp.dense.QP(n, 0, m)
    qp.settings.eps_abs = 1e-9
    # ProxQP has no quick exit on the infeasible problems of the template stage: with its default
    # budgets one ran for a minute, and with 2000 outer iterations 15 s (1.4 million inner ones).
    # These budgets stop such a problem within about 10 ms here; the feasible ones of this size
    # are solved in tens of iterations.
    qp.settings.max_iter = 200
    qp.settings.max_iter_in = 200
    qp.settings.verbose = False
    qp.init(hess, grad, None, None, c_mat, np.maximum(lower, -1e20),
            np.minimum(upper, 1e20))
    qp.solve()
    its = int(qp.results.info.iter)
    if qp.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
        return None, its
    return np.array(qp.results.x), its


def _solve_osqp(hess, grad, c_mat, lower, upper):
    import osqp
    import scipy.sparse as sp
    solver = osqp.OSQP()
    solver.setup(sp.csc_matrix(np.triu(hess)), grad, sp.csc_matrix(c_mat),
                 np.maximum(lower, -1e20), np.minimum(upper, 1e20), verbose=False,
                 eps_abs=1e-9, eps_rel=1e-9, max_iter=20000, polishing=False)
    res = solver.solve(raise_error=False)
    its = int(res.info.iter)
    if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
        return None, its
    return np.array(res.x), its


_SOLVE = {'daqp': _solve_daqp, 'proxsuite': _solve_proxsuite, 'osqp': _solve_osqp}
