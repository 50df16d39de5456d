"""Whole-body controller of the standard framework: a QP that tracks the LIP (the baseline).

This is the usual QP-based whole-body control the proposed framework is compared with. The
template MPC plans the LIP alone (CoP bounds only); this tracker turns the template into torques
and is the only place where the contact constraints of the standard framework are enforced.

Model: the fixed-foot rigid body (4 actuated joints, foot welded flat at O = world origin), as in
the feedback-linearization controller,

    tau = M(q) q_ddot + h(q, v) + D v          (M: crba, h = C v + tau_g: nle, D: damping)
    h_G_dot = A(q) q_ddot + a(q, v)            ([k_dot, l_x_dot, l_z_dot], moving bodies)

Decision variable: q_ddot (4); tau is substituted, so the dynamics hold exactly. The QP is

    min  |W^1/2 (A q_ddot + a - u_des)|^2 + w_p |N (q_ddot - p)|^2 + w_r |q_ddot|^2
    s.t. CWC rows on A q_ddot + a at the measured CoM (cwc.momentum_rate_rows: exact, since the
         CoM is known the bilinear terms are constants), |M q_ddot + h + D v| <= torque limit,

with p the posture PD of the feedback-linearization controller and N = I - A^+ A the projector on
the null space of A. The momentum fixes 3 of the 4 joint-acceleration directions; the posture
term decides the fourth. With no constraint active this is the feedback-linearization answer for
u_des up to w_r (exactly it as w_r -> 0); a binding CWC row changes only the momentum part.

Desired momentum rate (mass and CoM of the moving bodies, link2..link5, the ones h_G refers to;
the foot and knob weights enter only through the CWC rows):

    l_x_dot_des = m (x_ddot_lip + kp_x (x_lip - x) + kd_x (x_dot_lip - x_dot))
    l_z_dot_des = m (kp_z (h - z) - kd_z z_dot)                   (hold the nominal height)
    k_dot_des   = -kd_angular k                                   (angular momentum to zero)

The last line is what makes it the standard framework: angular momentum is regulated to zero
instead of being allowed to help, except where the CWC forces otherwise.

Every call returns usable torques. The QP is tiny and dense (4 variables, 13 rows) and is solved
exactly by DAQP, a dual active-set solver (D. Arnström, A. Bemporad, D. Axehill, "A dual
active-set solver for embedded quadratic programming using recursive LDL^T updates", IEEE TAC
2022): a few microseconds where OSQP's ADMM took a median of ~0.2 ms and a p99 of ~4 ms on the
same states (bench.py --mpc --framework standard). Its exit flag is checked on each solve; when
the QP has no answer (with tight torque limits some states leave no acceleration inside the CWC)
a relaxed QP with the CWC rows softened by an exact penalty answers (OSQP; least violation
within the torque limits, flagged cwc_relaxed); should that fail as well, a damped posture hold
through the model does (converged False).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import daqp
import numpy as np
import osqp
import pinocchio as pin
import scipy.sparse as sp

from asim_interface import cwc
from asim_interface.cwc import ContactParams
from asim_interface.template import IK, ILX, ILZ, IX, IZ
from asim_description import robot

from .feedback_linearization import FixedFootBase, shared_parameters, svd

# The CoM PD per axis (x, z; 1/s^2 and 1/s, per unit moving mass) and the angular momentum
# decay rate (1/s) are parameters (config/wbc.yaml: qp_kp_com, qp_kd_com, qp_kd_angular). The
# YAML's x gains are critically damped at 3 rad/s, its z gains at 10 rad/s (the height should
# barely move). In the standard framework the template does not react to pushes, so this PD
# alone brings the robot back.
# Why not stiffer along x: the state comes from the joints with the foot assumed flat, but the
# light foot rocks and creeps on its soft contact once braking reaches the friction limit, and
# that motion shows up in the measured momentum. With (16, 8) in MuJoCo a 1.2 N*s push left the
# friction rows switching sign every few ms for seconds (velocity feedback against a bang-bang
# friction bound); with (9, 6) no push from 0.8 to 3 N*s did. (Pushes of 0.1 s on link3:
# it tips at about 6.5 N*s, having slid on the way.) The same foot motion shows up in k: an
# angular momentum decay rate of 10 1/s kept the foot rocking after pushes that saturate
# friction, at 2 1/s the rocking dies out.
# Momentum-rate weights for [k_dot (1/(N*m)^2), l_x_dot, l_z_dot (1/N^2)]: the usual equal
# weighting in SI units. When a CoP row binds, the moment that is missing about O is shared
# between k_dot and h * l_x_dot in the ratio 1 : h^2 (about 1 : 3.7 here), so angular momentum
# helps only a little, as befits the framework that regulates it to zero.
DEFAULT_WEIGHT_MOMENTUM = (1.0, 1.0, 1.0)
# Posture weight (s^4/rad^2) on the null-space part of |q_ddot - p|^2. It never competes with
# the momentum task except through the torque limits; there 1 N of momentum-rate error costs as
# much as ~3 rad/s^2 of posture error, so balance comes first.
DEFAULT_WEIGHT_POSTURE = 0.1
# Keeps the Hessian positive definite whatever the weights; shifts the realised momentum rate by
# ~1e-6 / sigma_min(A)^2 ~ 4e-6 of the joint accelerations (sigma_min ~ 0.5 kg*m).
DEFAULT_WEIGHT_REGULARIZATION = 1.0e-6
# A CWC row whose margin (N; CoP rows scaled to N by the sole half length), or a torque whose
# distance to its limit (N*m), is below this is reported as active: above the solver's accuracy
# (~1e-4), physically negligible (10 mN of friction, 0.1 mm of CoP).
ACTIVE_TOLERANCE = 1.0e-2
# The CWC and torque bounds given to OSQP are tightened by this (N, N*m): more than its primal
# tolerance (eps_abs + eps_rel * |row| <~ 1e-4 here), so a "solved" answer meets the exact ones.
BOUND_BACKOFF = 2.0e-4
# Relaxed QP: cost per N of CWC violation, linear and quadratic (1/N^2). The linear one exceeds
# the rows' multipliers (about the momentum-rate error in N, tens at most), so the relaxation
# leaves a feasible problem's answer unchanged and otherwise finds the least total violation
# (within ~1e-3 of it on random infeasible states).
SLACK_WEIGHT_LINEAR = 1.0e3
SLACK_WEIGHT_QUADRATIC = 1.0
# Accepted violation of the CWC rows by an answer that is not "solved" (N or N*m).
INACCURATE_TOLERANCE = 1.0e-4
# DAQP: the exit flags of an optimal answer, and what stands for an absent bound.
DAQP_OPTIMAL = (1, 2)          # optimal; optimal with soft constraints
DAQP_INFINITY = 1.0e30


@dataclass(frozen=True)
class QpTrackerResult:
    """One tracker answer.

    tau: joint torques (N*m), joint1..joint4, within the torque limit.
    q_ddot: joint accelerations of the fixed-foot model under tau.
    u_task: momentum rate [k_dot, l_x_dot, l_z_dot] the fixed-foot model realises under tau.
    u_desired: the momentum rate the tracker asked for (before the constraints).
    x_task: measured [x, z, k, l_x, l_z] of the moving bodies.
    status: status of the solve whose answer is used (the last one tried): 'daqp optimal' or
        the relaxed QP's OSQP status string.
    iterations: solver iterations, both solves together.
    converged: True when tau is a QP answer; False when it is the posture-hold fallback.
    cwc_relaxed: True when no acceleration met both the CWC and the torque limits and tau
        comes from the relaxed QP (least CWC violation within the torque limits).
    saturated: True when a torque sits at its limit.
    cwc_margin: exact CWC margins (cwc.WRENCH_ROW_NAMES order; >= 0 holds), N and N*m.
    cwc_active: names of the CWC rows at their bound.
    solve_time_ms: wall time of compute().
    """

    tau: np.ndarray
    q_ddot: np.ndarray
    u_task: np.ndarray
    u_desired: np.ndarray
    x_task: np.ndarray
    status: str
    iterations: int
    converged: bool
    cwc_relaxed: bool
    saturated: bool
    cwc_margin: np.ndarray
    cwc_active: tuple[str, ...]
    solve_time_ms: float


class QpTracker:
    """Whole-body QP that tracks a LIP under the exact CWC and torque limits.

    Parameters
    ----------
    model: fixed-foot pinocchio model; loaded from the robot description when omitted.
    contact: contact parameters (friction, sole, masses; robot_models.template_and_contact).
    torque_limit: |tau_i| <= limit (scalar or per joint, N*m); None or inf: unlimited.
    kp_com, kd_com: CoM PD gains (1/s^2, 1/s), a scalar for both axes or (x, z).
    kd_angular: angular momentum damping (1/s).
    kp_posture, kd_posture, nominal_posture: posture PD (as the feedback-linearization one).
    com_height: CoM height to hold (m); the nominal one of the model when omitted.
    weight_momentum: weights of [k_dot, l_x_dot, l_z_dot] errors.
    weight_posture, weight_regularization: weights of |N (q_ddot - p)|^2 and |q_ddot|^2.
    joint_damping: viscous damping to compensate; None takes the description's.
    max_iter: iteration budget of DAQP (active-set changes) and of the relaxed QP's OSQP.
    eps_abs, eps_rel, time_limit: settings of the relaxed QP's OSQP (time_limit in s, 0
        disables it).
    """

    def __init__(
        self,
        model: pin.Model | None = None,
        *,
        contact: ContactParams,
        torque_limit,
        kp_com,
        kd_com,
        kd_angular: float,
        kp_posture,
        kd_posture,
        nominal_posture=robot.NOMINAL_POSTURE,
        com_height: float | None = None,
        weight_momentum=DEFAULT_WEIGHT_MOMENTUM,
        weight_posture: float = DEFAULT_WEIGHT_POSTURE,
        weight_regularization: float = DEFAULT_WEIGHT_REGULARIZATION,
        joint_damping=None,
        eps_abs: float = 1.0e-6,
        eps_rel: float = 1.0e-6,
        max_iter: int = 500,
        time_limit: float = 0.0,
        check_termination: int = 5,
    ):
        # The base it shares with the feedback-linearization controller supplies the model
        # bookkeeping, the posture task, the damping and the torque limit; the QP only
        # replaces how q_ddot is chosen.
        self.base = FixedFootBase(model, nominal_posture=nominal_posture,
                                  kp_posture=kp_posture, kd_posture=kd_posture,
                                  torque_limit=torque_limit, joint_damping=joint_damping)
        self.centroidal = self.base.centroidal
        self.model = self.base.model
        self.data = self.base.data
        self.nv = self.base.nv
        self.mass = self.base.mass
        self.joint_damping = self.base.joint_damping
        self.torque_limit = self.base.torque_limit
        if abs(contact.moving_mass - self.mass) > 1e-9 * self.mass:
            raise ValueError(f'contact.moving_mass {contact.moving_mass} differs from the '
                             f'model moving mass {self.mass}')
        self.contact = contact
        self.com_height = (robot.nominal_com_height(self.model) if com_height is None
                           else float(com_height))
        self.kp_com = self._pair(kp_com, 'kp_com')
        self.kd_com = self._pair(kd_com, 'kd_com')
        if not np.isfinite(kd_angular) or kd_angular < 0.0:
            raise ValueError('kd_angular must be finite and nonnegative')
        self.kd_angular = float(kd_angular)
        self.weight_momentum = np.broadcast_to(np.asarray(weight_momentum, float), (3,)).copy()
        if np.any(~np.isfinite(self.weight_momentum)) or np.any(self.weight_momentum <= 0.0):
            raise ValueError('weight_momentum must be positive')
        if weight_posture < 0.0 or weight_regularization <= 0.0:
            raise ValueError('weight_posture >= 0 and weight_regularization > 0 are required')
        self.weight_posture = float(weight_posture)
        self.weight_regularization = float(weight_regularization)

        # CoP rows (N*m) are divided by the sole half length so that every CWC row reads in N.
        a_u, b_u = cwc.momentum_rate_rows(np.zeros(2), contact)
        self._row_scale = np.where(np.abs(a_u[:, 0]) > 0.0, contact.half_length, 1.0)
        self._n_cwc = a_u.shape[0]
        self._torque_bound = np.maximum(self.torque_limit - BOUND_BACKOFF, 0.5 * self.torque_limit)
        self._solver_settings = (eps_abs, eps_rel, max_iter, time_limit, check_termination)
        self._build(*self._solver_settings)

    @classmethod
    def from_parameters(cls, params, contact: ContactParams, model: pin.Model | None = None,
                        **keywords) -> 'QpTracker':
        """The tracker from the wbc node's parameters (names as in config/wbc.yaml);
        `keywords`, constructor arguments, add to them or replace them (tools and tests)."""
        arguments = dict(shared_parameters(params), kp_com=params['qp_kp_com'],
                         kd_com=params['qp_kd_com'], kd_angular=params['qp_kd_angular'])
        return cls(model, contact=contact, **{**arguments, **keywords})

    def _pair(self, value, name: str) -> np.ndarray:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (2,)).copy()
        if np.any(~np.isfinite(arr)) or np.any(arr < 0.0):
            raise ValueError(f'{name} must be finite and nonnegative')
        return arr

    # ---- QP structure ------------------------------------------------------------------

    def _build(self, eps_abs, eps_rel, max_iter, time_limit, check_termination):
        n, nc = self.nv, self._n_cwc
        m = nc + n
        settings = dict(verbose=False, warm_starting=True, polishing=False, eps_abs=eps_abs,
                        eps_rel=eps_rel, max_iter=max_iter,
                        time_limit=time_limit if time_limit > 0.0 else 1e10,
                        check_termination=check_termination, check_dualgap=False)
        # The QP is solved in whitened variables y = L^T q_ddot (H = L L^T the cost Hessian):
        # the Hessian becomes I whatever the spread of its eigenvalues (0.1 to ~70 here, less
        # near singular postures), which keeps both solvers well conditioned; only the dense
        # 13 x 4 constraint matrix changes. For the relaxed QP (OSQP) its pattern is fixed
        # with explicit entries so that values that happen to be zero keep their slot.
        # Placeholder values: compute() replaces them all before solving. OSQP's polishing
        # stays off: it prints even when not verbose, and the bounds are backed off by more
        # than the solver tolerance instead (BOUND_BACKOFF).
        dense = sp.csc_matrix((np.ones(m * n), np.tile(np.arange(m), n),
                               np.arange(0, m * n + 1, m)), shape=(m, n))
        self._hessian_y = np.eye(n)
        self._iter_limit = max_iter
        self._sense = np.zeros(m, dtype=np.int32)

        # Relaxed QP, used only when the one above has no answer: with the torque limits some
        # states leave no acceleration inside the CWC (the CWC alone is always feasible, the
        # torque box alone too). Variables [y; s], s >= 0 the violation of each CWC row (N),
        # paid linearly (exact penalty: the answer is the hard one whenever that exists) plus a
        # small quadratic part that keeps the problem strictly convex.
        slack_cols = sp.csc_matrix(
            (np.tile([-1.0, 1.0], nc), np.ravel(np.column_stack([np.arange(nc), m + np.arange(nc)])),
             np.arange(0, 2 * nc + 1, 2)), shape=(m + nc, nc))
        relaxed_a = sp.hstack([sp.vstack([dense, sp.csc_matrix((nc, n))]), slack_cols],
                              format='csc')
        relaxed_p = sp.diags(np.r_[np.ones(n), np.full(nc, SLACK_WEIGHT_QUADRATIC)],
                             format='csc')
        self._relaxed_q = np.r_[np.zeros(n), np.full(nc, SLACK_WEIGHT_LINEAR)]
        self._relaxed_slack_x = np.tile([-1.0, 1.0], nc)
        # Its CWC multipliers sit at the linear weight when a row is violated, which takes
        # ADMM a few hundred iterations to reach: it gets twice the iteration budget.
        self._relaxed = osqp.OSQP()
        self._relaxed.setup(relaxed_p, self._relaxed_q, relaxed_a, -np.ones(m + nc),
                            np.ones(m + nc), **{**settings, 'max_iter': 2 * max_iter})
        self._a = np.zeros((m, n))
        self._l = np.empty(m + nc)
        self._u = np.empty(m + nc)
        self._l[:nc] = -np.inf
        self._l[m:] = 0.0
        self._u[m:] = np.inf

    # ---- control -----------------------------------------------------------------------

    def desired_momentum_rate(self, x_task, lip_x: float, lip_l_x: float,
                              lip_ddx: float) -> np.ndarray:
        """u_des = [k_dot, l_x_dot, l_z_dot] from the LIP and the measured task state."""
        m = self.mass
        x, z, k, l_x, l_z = (x_task[i] for i in (IX, IZ, IK, ILX, ILZ))
        return np.array([
            -self.kd_angular * k,
            m * (lip_ddx + self.kp_com[0] * (lip_x - x))
            + self.kd_com[0] * (lip_l_x - l_x),
            m * self.kp_com[1] * (self.com_height - z) - self.kd_com[1] * l_z,
        ])

    def compute(self, q, v, lip_x: float, lip_l_x: float, lip_ddx: float) -> QpTrackerResult:
        """Torques for joint state (q, v) tracking the template at (lip_x, lip_l_x) with
        acceleration lip_ddx = omega^2 (lip_x - u_lip) (m, N*s, m/s^2). lip_x is relative to O,
        like the measured CoM; lip_l_x is the template's momentum (moving mass)."""
        start = time.perf_counter()
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        if q.shape != (self.nv,) or v.shape != (self.nv,):
            raise ValueError(f'expected q and v of shape ({self.nv},)')
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))
                and np.isfinite([lip_x, lip_l_x, lip_ddx]).all()):
            raise ValueError('non-finite input')

        # task_state first: pinocchio (4.1) neither refreshes data.hg in
        # computeCentroidalMapTimeVariation nor ignores it, so maps() alone returns the momentum
        # of an earlier call and a k_dot drift built from it. Computed at this state, both agree.
        x_task = self.centroidal.task_state(q, v)
        _, A, a = self.centroidal.maps(q, v)
        u_des = self.desired_momentum_rate(x_task, lip_x, lip_l_x, lip_ddx)
        p = self.base.posture_acceleration(q, v)
        mass_matrix = self.base.mass_matrix(q)
        bias = pin.nle(self.model, self.data, q, v) + self.joint_damping * v

        # Cost 1/2 q_ddot' H q_ddot + g' q_ddot (half the one in the module docstring).
        # The posture term is measured in the null space of A (projector N = I - A^+ A, from
        # the right singular vectors): it decides only the direction the momentum leaves free,
        # as in feedback linearization, and meets the momentum task only through the torque
        # limits.
        wa = self.weight_momentum[:, None] * A
        _, sv, vt = svd(A)
        basis = vt[np.count_nonzero(sv > 1e-6 * sv[0]):]
        null = basis.T @ basis
        hess = A.T @ wa + self.weight_posture * null
        hess[np.diag_indices(self.nv)] += self.weight_regularization
        grad = wa.T @ (a - u_des) - self.weight_posture * (null @ p)
        chol = np.linalg.cholesky(hess)
        # q_ddot = L^-T y, so that the cost is 1/2 y'y + (L^-1 g)' y.
        # (inv of a 4 x 4 triangle: a few microseconds, where scipy's wrappers take ~0.2 ms.)
        l_inv_t = np.linalg.inv(chol).T

        # CWC rows at the measured CoM, on u_task = A q_ddot + a, then torque rows.
        a_u, b_u = cwc.momentum_rate_rows(x_task[[IX, IZ]], self.contact)
        a_u = a_u / self._row_scale[:, None]
        b_u = b_u / self._row_scale
        nc = self._n_cwc
        self._a[:nc] = a_u @ A
        self._u[:nc] = b_u - a_u @ a - BOUND_BACKOFF
        self._a[nc:] = mass_matrix
        self._l[nc:nc + self.nv] = -self._torque_bound - bias
        self._u[nc:nc + self.nv] = self._torque_bound - bias
        m = nc + self.nv
        q_y = l_inv_t.T @ grad
        a_dense = self._a @ l_inv_t
        y, _, flag, info = daqp.solve(self._hessian_y, q_y, a_dense,
                                      np.minimum(self._u[:m], DAQP_INFINITY),
                                      np.maximum(self._l[:m], -DAQP_INFINITY), self._sense,
                                      iter_limit=self._iter_limit)
        iterations = int(info['iterations'])
        status = 'daqp optimal' if flag in DAQP_OPTIMAL else f'daqp exit flag {flag}'
        answer = self._usable(y, flag in DAQP_OPTIMAL, False, q, v, l_inv_t, A, a, x_task)
        relaxed = answer is None
        if relaxed:
            self._relaxed_q[:self.nv] = q_y
            self._relaxed.update(q=self._relaxed_q,
                                 Ax=np.r_[a_dense.ravel(order='F'), self._relaxed_slack_x],
                                 l=self._l, u=self._u)
            res = self._relaxed.solve(raise_error=False)
            iterations += int(res.info.iter)
            status = str(res.info.status)
            # Its answer breaks the CWC by construction when the hard QP was infeasible.
            answer = self._usable(res.x, res.info.status_val == osqp.SolverStatus.OSQP_SOLVED,
                                  res.info.status_val == osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
                                  q, v, l_inv_t, A, a, x_task, check_cwc=False)
        converged = answer is not None
        if converged:
            tau, q_ddot, u_task, margin = answer
        else:
            # Damped posture hold through the model; it ignores balance but is always defined.
            tau, q_ddot, u_task = self._realise(q, v, p, A, a)
            margin = cwc.exact_cwc_margin(x_task[[IX, IZ]], u_task[1:], u_task[0],
                                          self.contact)
        saturated = bool(np.any(np.abs(tau) >= self.torque_limit - ACTIVE_TOLERANCE))
        active = tuple(name for name, mg, s in zip(cwc.WRENCH_ROW_NAMES, margin,
                                                   self._row_scale)
                       if mg / s < ACTIVE_TOLERANCE)
        return QpTrackerResult(tau, q_ddot, u_task, u_des, x_task, status, iterations,
                               converged, relaxed and converged, saturated, margin, active,
                               1e3 * (time.perf_counter() - start))

    def _usable(self, x, solved: bool, inaccurate: bool, q, v, l_inv_t, A, a, x_task,
                check_cwc: bool = True):
        """(tau, q_ddot, u_task, CWC margin) from a solver's answer x (whitened accelerations
        first), or None when it has none: solved, or solved inaccurately (OSQP) while still
        respecting the contact."""
        if not (solved or inaccurate) or x is None:
            return None
        y = np.array(x[:self.nv])
        if not np.all(np.isfinite(y)):
            return None
        tau, q_ddot, u_task = self._realise(q, v, l_inv_t @ y, A, a)
        margin = cwc.exact_cwc_margin(x_task[[IX, IZ]], u_task[1:], u_task[0], self.contact)
        if check_cwc and not solved and np.min(margin) < -INACCURATE_TOLERANCE:
            return None
        return tau, q_ddot, u_task, margin

    def _realise(self, q, v, q_ddot, A, a):
        """(tau, q_ddot, u_task) for a joint acceleration: inverse dynamics plus damping, the
        torque clipped to the limit, and what the model then does (forward dynamics)."""
        damping = self.joint_damping * v
        tau = pin.rnea(self.model, self.data, q, v, q_ddot) + damping
        clipped = np.minimum(np.maximum(tau, -self.torque_limit), self.torque_limit)
        if np.any(clipped != tau):
            q_ddot = pin.aba(self.model, self.data, q, v, clipped - damping).copy()
        return clipped, q_ddot, A @ q_ddot + a

    def reset(self):
        """A new relaxed-QP workspace (e.g. after a simulation reset): OSQP's warm start and
        adapted step sizes are state, and the next episode answers as a freshly built tracker
        (DAQP keeps none between solves)."""
        self._build(*self._solver_settings)
