"""Whole-body controller of the proposed framework: feedback linearization of centroidal momentum.

The anchor is the fixed-foot rigid-body model (4 actuated joints, foot welded flat to the ground):

    M(q) q_ddot + C(q, v) v + tau_g(q) + D v = tau

where D is the joint viscous damping of the robot description (the simulated robot has it too,
so it is compensated rather than left as a disturbance). The momentum of the moving bodies
(link2..link5, mass 4 kg; foot and knob carry none while the foot is flat) obeys

    h_G_dot = A(q) q_ddot + a(q, v),   h_G_dot = [k_dot, l_x_dot, l_z_dot]   (u_task order)

with A the planar rows of the centroidal momentum matrix and a = A_dot v (see
asim_interface.centroidal). A is 3 x 4, so the joint acceleration that realises a commanded u_task
is fixed up to a 1-D null space; that direction is spent on a PD posture task towards a nominal
posture, projected so that it cannot change the realised momentum rate:

    q_ddot = p + A^+ (u_task - a - A p),   p = Kp (q_nom - q) - Kd v.

The torque is then tau = rnea(q, v, q_ddot) + D v. Friction and centre of pressure are not
checked here: the upstream MPC keeps u_task inside the contact constraints.

When that torque exceeds a limit, the null space is spent on the limits first: the torques
that realise u_task exactly form the line tau + n s (n spanning the null space of A M^-1), and
the posture cost grows with s^2 along it, so the s nearest 0 that brings every joint within
its limit keeps u_task exact and changes the answer continuously as a limit starts to bind.
(Switching straight to the compromise below would make the torque jump by up to 50 N*m in one
period when a limit is first reached after an arm-tip push, enough to lift the light foot's heel.)
Only when no point of the line is within the limits is u_task given up. Clipping each joint on
its own solves neither task: after a push on an arm tip the clipped torque spins the fast arm
up further, both arm joints stay at their limit and the sole unloads within 0.1 s. Instead the
torque within the limits that best meets both tasks is used (bounded least squares):

    min |A M^-1 (tau - b) + a - u_task|^2 + w |M^-1 (tau - b) - p|^2,  |tau| <= limit,

with b = rnea(q, v, 0) + D v, so that q_ddot = M^-1 (tau - b).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesdd
from scipy.optimize import lsq_linear

from asim_interface.centroidal import CentroidalModel
from asim_description import robot

# The posture gains and the saturation weight are parameters (config/wbc.yaml: posture_kp,
# posture_kd, saturation_posture_weight). The YAML's gains are critically damped at 10 rad/s;
# only their null-space component acts, so they shape internal motion (arm counter-rotation),
# never the momentum. The saturation weight w of the posture task against the momentum rate,
# (N / (rad/s^2))^2, decides how much of u_task is given up when the torques saturate: with
# fast arms the posture task (a brake) dominates. Push sweeps (in-process, 0.1 N*s): 1e-4
# behaves like clipping, 1 gives up too much of u_task; 0.1 recovered the most.

# Below this smallest singular value of A the inverse is damped, up to SINGULAR_DAMPING_MAX^2.
# At the nominal posture it is 0.50; it falls towards zero as the two arms align.
SINGULAR_THRESHOLD = 0.15
SINGULAR_DAMPING_MAX = 0.1


def singular_damping(sigma_min: float) -> float:
    """Damping (squared) of the least-squares inverse: zero away from singular postures, rising
    smoothly to SINGULAR_DAMPING_MAX^2 at a singular one."""
    if sigma_min >= SINGULAR_THRESHOLD:
        return 0.0
    return SINGULAR_DAMPING_MAX ** 2 * (1.0 - (sigma_min / SINGULAR_THRESHOLD) ** 2)


# Relative size under which a singular value or a null-space component counts as zero.
NULL_SPACE_RANK_TOL = 1e-9


def svd(a, full_matrices: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, s, vt) of numpy.linalg.svd, from LAPACK's gesdd called directly: numpy's own checks
    and dispatch took two thirds of its time on the 3 x 4 maps of the control step, which takes
    two of them. numpy calls the same routine; with the pinned wheels (scripts/setup.sh) the
    factors agree bit for bit (test_feedback_linearization.py checks it). They are returned in
    numpy's C order: the products that follow round differently on Fortran-ordered operands."""
    u, s, vt, info = dgesdd(a, compute_uv=1, full_matrices=int(full_matrices))
    if info != 0:
        raise np.linalg.LinAlgError(f'SVD did not converge (gesdd info {info})')
    return np.ascontiguousarray(u), s, np.ascontiguousarray(vt)


class FixedFootBase:
    """What both whole-body controllers share: the fixed-foot model and its centroidal maps, the
    null-space posture task, the joint damping they compensate and the torque limit.

    Parameters
    ----------
    model: fixed-foot pinocchio model; loaded from the robot description when omitted.
    kp_posture, kd_posture: posture PD gains (scalars or one per joint).
    torque_limit: symmetric bound |tau_i| <= limit (scalar or one per joint, N*m); None or inf
        disables it.
    nominal_posture: target of the null-space posture task (rad), joint1..joint4; the robot
        description's when omitted.
    joint_damping: viscous damping to compensate (N*m*s/rad); None takes the description's.
    """

    def __init__(self, model: pin.Model | None = None, *, kp_posture, kd_posture, torque_limit,
                 nominal_posture=robot.NOMINAL_POSTURE, joint_damping=None):
        self.centroidal = CentroidalModel(model)
        self.model = self.centroidal.model
        # One data object for every call: the centroidal maps are copied out before rnea/aba
        # overwrite the shared buffers.
        self.data = self.centroidal.data
        self.nv = self.model.nv
        self.mass = self.centroidal.mass  # moving mass: the one h_G refers to
        self.nominal_posture = self._vector(nominal_posture, 'nominal_posture')
        self.kp_posture = self._vector(kp_posture, 'kp_posture')
        self.kd_posture = self._vector(kd_posture, 'kd_posture')
        if joint_damping is None:
            joint_damping = np.array(self.model.damping)
        self.joint_damping = self._vector(joint_damping, 'joint_damping')
        if torque_limit is None:
            torque_limit = np.inf
        self.torque_limit = self._vector(torque_limit, 'torque_limit', allow_inf=True)
        if np.any(self.torque_limit <= 0.0):
            raise ValueError('torque_limit must be positive')
        # crba fills the upper triangle of M only: flat indices of each entry above the diagonal
        # and of its mirror image below it.
        upper = np.triu_indices(self.nv, 1)
        self._above = np.ravel_multi_index(upper, (self.nv, self.nv))
        self._below = np.ravel_multi_index(upper[::-1], (self.nv, self.nv))

    def _vector(self, value, name: str, allow_inf: bool = False) -> np.ndarray:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (self.nv,)).copy()
        ok = ~np.isnan(arr) if allow_inf else np.isfinite(arr)
        if not np.all(ok):
            raise ValueError(f'{name} must be {"a number" if allow_inf else "finite"}')
        return arr

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """The joint-space inertia M(q), both triangles (a new array)."""
        mass_matrix = pin.crba(self.model, self.data, q).copy()
        flat = mass_matrix.reshape(-1)          # a view: the copy is C-ordered
        flat[self._below] = flat[self._above]
        return mass_matrix

    def posture_acceleration(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Joint acceleration the posture PD asks for, before null-space projection."""
        return self.kp_posture * posture_error(self.nominal_posture, q) - self.kd_posture * v


def shared_parameters(params) -> dict:
    """FixedFootBase's keyword arguments from the wbc parameters both whole-body controllers
    take (names as in config/wbc.yaml): the posture task and the robot's torque limit."""
    return dict(kp_posture=params['posture_kp'], kd_posture=params['posture_kd'],
                torque_limit=params['torque_limit'])


@dataclass(frozen=True)
class FeedbackLinearizationResult:
    """One controller answer.

    tau: joint torques (N*m), joint1..joint4, within the torque limit.
    q_ddot: joint accelerations the fixed-foot model has under `tau` (equal to the designed ones
        unless saturated).
    x_task: [x, z, k, l_x, l_z] of the moving bodies at the given state.
    saturated: True when a torque limit binds (the null space was moved to meet it, or, if that
        was not enough, the answer is the bounded least-squares one).
    u_task_error: realised minus commanded u_task on the model under the bounded least-squares
        torque; zeros otherwise (the command is then realised exactly).
    """

    tau: np.ndarray
    q_ddot: np.ndarray
    x_task: np.ndarray
    saturated: bool
    u_task_error: np.ndarray


class FeedbackLinearization(FixedFootBase):
    """Torques that make the fixed-foot model realise h_G_dot = u_task exactly.

    Parameters
    ----------
    model, kp_posture, kd_posture, torque_limit, nominal_posture, joint_damping: as
        FixedFootBase.
    saturation_posture_weight: w of the saturated answer (module docstring).
    """

    def __init__(self, model: pin.Model | None = None, *, kp_posture, kd_posture, torque_limit,
                 saturation_posture_weight, nominal_posture=robot.NOMINAL_POSTURE,
                 joint_damping=None):
        super().__init__(model, kp_posture=kp_posture, kd_posture=kd_posture,
                         torque_limit=torque_limit, nominal_posture=nominal_posture,
                         joint_damping=joint_damping)
        self._limited = bool(np.any(np.isfinite(self.torque_limit)))
        if not (np.isfinite(saturation_posture_weight) and saturation_posture_weight > 0.0):
            raise ValueError('saturation_posture_weight must be positive')
        self.saturation_posture_weight = float(saturation_posture_weight)
        self._posture_pull = float(np.sqrt(saturation_posture_weight))
        self._no_acceleration = np.zeros(self.nv)
        self._zero_error = np.zeros(3)
        self._zero_error.setflags(write=False)

    @classmethod
    def from_parameters(cls, params, model: pin.Model | None = None,
                        **keywords) -> 'FeedbackLinearization':
        """The controller from the wbc node's parameters (names as in config/wbc.yaml);
        `keywords`, constructor arguments, add to them or replace them (tools and tests)."""
        return cls(model, **{**fl_arguments(params), **keywords})

    def compute(self, q, v, u_task) -> FeedbackLinearizationResult:
        """Torques for joint positions q, velocities v (4 each) and u_task = [k_dot, l_x_dot,
        l_z_dot] (N*m, N, N)."""
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        u_task = np.asarray(u_task, dtype=float)
        if q.shape != (self.nv,) or v.shape != (self.nv,) or u_task.shape != (3,):
            raise ValueError(f'expected q, v of shape ({self.nv},) and u_task of shape (3,)')

        return self.answer(q, v, u_task, *self.centroidal.maps(q, v))

    def answer(self, q, v, u_task, x_task, A, a) -> FeedbackLinearizationResult:
        """compute() on the task state and the maps (u = A q_ddot + a) already taken at q, v
        (CentroidalModel.maps): for callers that have them."""
        p = self.posture_acceleration(q, v)
        q_ddot, _ = self.posture_projection(A, a, p, u_task)

        damping = self.joint_damping * v
        exact, m_inv = self.exact_answer(q, v, q_ddot, A, x_task, damping)
        if exact is not None:
            return exact
        return self.saturated_answer(q, v, u_task, x_task, A, a, p, damping, m_inv)

    def exact_answer(self, q, v, q_ddot, A, x_task, damping):
        """(answer, m_inv): the torque that realises q_ddot (inverse dynamics plus the compensated
        joint damping) when it is within the torque limits, else the one nearest it along the
        null space that is (null_space_answer); answer None when neither is. m_inv is M^-1 at q
        when it was needed (the caller's compromise takes it), else None."""
        tau = pin.rnea(self.model, self.data, q, v, q_ddot) + damping
        if not (self._limited and (np.abs(tau) > self.torque_limit).any()):
            return FeedbackLinearizationResult(tau, q_ddot, x_task, False, self._zero_error), None
        m_inv = self.inverse_inertia(q)
        return self.null_space_answer(tau, q_ddot, A, m_inv, x_task), m_inv

    @staticmethod
    def posture_projection(A, a, p, u_task) -> tuple[np.ndarray, bool]:
        """(q_ddot, damped): the least-norm correction of the posture acceleration p, so that
        A q_ddot = u_task - a holds exactly and only p's null-space part survives. Near a singular
        posture (the arms aligned: their columns of A coincide) the exact inverse asks for
        unbounded accelerations, so the inverse is damped there (damped True) and u_task is
        realised only approximately."""
        u_sv, sigma, vt = svd(A, full_matrices=False)
        damping2 = singular_damping(float(sigma[-1]))
        correction = vt.T @ ((sigma / (sigma ** 2 + damping2)) * (u_sv.T @ (u_task - a - A @ p)))
        return p + correction, damping2 > 0.0

    def inverse_inertia(self, q) -> np.ndarray:
        m_inv = pin.computeMinverse(self.model, self.data, q)
        return np.triu(m_inv) + np.triu(m_inv, 1).T    # pinocchio fills the upper triangle

    def null_space_answer(self, tau, q_ddot, A, m_inv, x_task):
        """The torque tau + n s with the smallest |s| within the limits (n: the null space of
        A M^-1, along which the realised u_task does not change), or None if there is none."""
        _, sigma, vt = svd(A @ m_inv)
        n = vt[-1]
        if sigma[-1] < NULL_SPACE_RANK_TOL * sigma[0]:
            return None                  # singular: the line is not the only freedom left
        limit = self.torque_limit
        with np.errstate(divide='ignore', invalid='ignore'):
            ends = np.stack([(-limit - tau) / n, (limit - tau) / n])
        moving = np.abs(n) > NULL_SPACE_RANK_TOL
        if np.any(~moving & (np.abs(tau) > limit)):
            return None
        lo = float(np.max(np.min(ends[:, moving], axis=0), initial=-np.inf))
        hi = float(np.min(np.max(ends[:, moving], axis=0), initial=np.inf))
        if lo > hi:
            return None
        s = min(max(0.0, lo), hi)
        tau = np.clip(tau + n * s, -limit, limit)
        q_ddot = q_ddot + m_inv @ (n * s)
        return FeedbackLinearizationResult(tau, q_ddot, x_task, True, self._zero_error)

    def saturated_answer(self, q, v, u_task, x_task, A, a, p, damping, m_inv) -> FeedbackLinearizationResult:
        """The torque within the limits that best meets the momentum-rate task u_task and the
        posture task p together (bounded least squares, module docstring)."""
        bias = pin.rnea(self.model, self.data, q, v, self._no_acceleration) + damping
        gain = A @ m_inv
        w = self._posture_pull
        lhs = np.vstack([gain, w * m_inv])
        rhs = np.concatenate([u_task - a + gain @ bias, w * (p + m_inv @ bias)])
        tau = lsq_linear(lhs, rhs, bounds=(-self.torque_limit, self.torque_limit), method='bvls').x
        tau = np.minimum(np.maximum(tau, -self.torque_limit), self.torque_limit)
        q_ddot = m_inv @ (tau - bias)
        return FeedbackLinearizationResult(tau, q_ddot, x_task, True, A @ q_ddot + a - u_task)


def fl_arguments(params) -> dict:
    """FeedbackLinearization's keyword arguments from the wbc parameters (names as in
    config/wbc.yaml)."""
    return dict(shared_parameters(params), saturation_posture_weight=params['saturation_posture_weight'])


def posture_error(nominal, q) -> np.ndarray:
    """nominal - q wrapped to [-pi, pi): the joints are continuous (no range in the robot
    description), so an arm that swung a full turn is back at its nominal angle."""
    return np.remainder(np.asarray(nominal) - q + np.pi, 2.0 * np.pi) - np.pi


def damping_torque(v, damping) -> np.ndarray:
    """Watchdog torque tau = -d v: pure joint damping, used when no fresh controller answer is
    available (stale state, solver failure). It only removes energy, so it is safe whatever
    the robot's state, but it does not balance: it slows the fall instead of preventing it."""
    v = np.asarray(v, dtype=float)
    return -np.asarray(damping, dtype=float) * v
