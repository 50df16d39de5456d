"""Approximate-simulation design between the task model (Sigma_1) and the LIP template (Sigma_2).

Everything the certificate rests on is computed here and nowhere else:
- P, Q, R from the matching conditions P A2 = A1 P + B1 Q, C2 = C1 P and B1 R = P B2, which
  make the interface reproduce the template exactly (gamma = 0);
- K, the feedback of the interface, by continuous LQR on the task model, with an optional
  penalty on the foot moment of the correction that couples CoM errors into k_dot;
- M and lam of the simulation function V = sqrt(e^T M e), e = x_task - P x_lip.
With them the interface u_task = R u_lip + Q x_lip + K (x_task - P x_lip) gives
||y1 - y2|| <= V(t) <= V(0) exp(-lam t), and `verify_design` checks every condition numerically.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_continuous_lyapunov, sqrtm

from .template import IKDOT, ILX, ILXDOT, IX, STATE_DIM, TASK_INPUT_DIM, LipTemplate

# The design's weights are parameters (config/interface.yaml, design_*): the LQR weights of the
# interface feedback K, in SI units of e = [x, z, k, l_x, l_z] and of u_task = [k_dot, l_x_dot,
# l_z_dot], and the weight (1/(N*m)^2) of the foot moment that the error feedback adds,
# n_e = k_dot + h l_x_dot - m g e_x (see ankle_moment_row). A zero moment weight gives the
# plain LQR, whose K leaves angular momentum decoupled (k_dot = -k): the angular momentum a push
# leaves is unloaded at the toe, and braking the CoM moves the centre of pressure by
# h l_x_dot / weight on top. A positive weight makes the LQR spend k_dot against h l_x_dot, so
# that the feedback brakes the CoM harder while the centre of pressure moves less (the hip
# strategy; angular momentum is stored for a while and returned later). Input weights of one
# keep the momentum rates that K asks for inside friction after pushes: K's l_x gain times the
# impulse is the l_x_dot asked for at once, and friction (mu * weight) caps it.
# Certify this fraction of the slowest closed-loop decay rate: strictly below it, so that the
# shifted closed loop stays Hurwitz and M is well conditioned.
DEFAULT_RATE_FRACTION = 0.9


class DesignCheckError(RuntimeError):
    """A condition of the approximate-simulation design does not hold numerically."""


@dataclass
class InterfaceDesign:
    """Matrices of one approximate-simulation design (outputs C1 = C2 = I)."""

    P: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    M: np.ndarray
    lam: float
    gamma_gain: float
    A1: np.ndarray
    B1: np.ndarray
    A2: np.ndarray
    B2: np.ndarray

    @property
    def closed_loop(self) -> np.ndarray:
        """A1 + B1 K: the error dynamics e_dot = (A1 + B1 K) e when gamma = 0."""
        return self.A1 + self.B1 @ self.K

    @property
    def decay_matrix(self) -> np.ndarray:
        """D = -((A1 + B1 K)^T M + M (A1 + B1 K) + 2 lam M), positive semidefinite for a valid
        design: with u_task = interface + sigma, d(V^2)/dt = -2 lam V^2 - e^T D e + 2 e^T M B1 sigma,
        so V decays at lam while 2 e^T M B1 sigma <= e^T D e."""
        a_cl = self.closed_loop
        return -(a_cl.T @ self.M + self.M @ a_cl + 2.0 * self.lam * self.M)

    def error(self, x_task, x_lip) -> np.ndarray:
        """e = x_task - P x_lip."""
        return np.asarray(x_task, dtype=float) - self.P @ np.asarray(x_lip, dtype=float)

    def u_task(self, x_task, x_lip, u_lip) -> np.ndarray:
        """Interface: momentum rate [k_dot, l_x_dot, l_z_dot] for the task model."""
        u2 = np.asarray(u_lip, dtype=float).reshape(-1)
        x2 = np.asarray(x_lip, dtype=float)
        return self.R @ u2 + self.Q @ x2 + self.K @ self.error(x_task, x_lip)

    def simulation_function(self, x_task, x_lip) -> float:
        """V(x1, x2) = sqrt(e^T M e), an upper bound of the output error."""
        e = self.error(x_task, x_lip)
        return float(np.sqrt(max(e @ self.M @ e, 0.0)))

    def output_error(self, x_task, x_lip) -> float:
        """||C1 x1 - C2 x2|| with C1 = C2 = I (mixed units, as the outputs)."""
        y1 = _C1 @ np.asarray(x_task, dtype=float)
        y2 = _C2 @ np.asarray(x_lip, dtype=float)
        return float(np.linalg.norm(y1 - y2))

    def error_bound(self, v0: float, elapsed: float, u_lip_sup: float = 0.0) -> float:
        """Certified bound max(V(0) exp(-lam t), gamma(sup |u_lip|)) after `elapsed` seconds."""
        return max(v0 * np.exp(-self.lam * max(elapsed, 0.0)), self.gamma_gain * abs(u_lip_sup))

    def predicted_error(self, e0, t: float) -> np.ndarray:
        """e(t) = exp((A1 + B1 K) t) e0: exact when gamma = 0, whatever the template does."""
        return expm(self.closed_loop * t) @ np.asarray(e0, dtype=float)


def output_matrices() -> tuple[np.ndarray, np.ndarray]:
    """C1 and C2 of the reference design: the full state is the output."""
    return np.eye(STATE_DIM), np.eye(STATE_DIM)


# The certificate evaluates the output error every control step: build C1 and C2 once, read-only,
# rather than two identity matrices per call.
_C1, _C2 = output_matrices()
_C1.flags.writeable = False
_C2.flags.writeable = False


def matching_maps(template: LipTemplate) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """P, Q, R for the LIP/centroidal pair.

    P = I shares the state. Q adds the pendulum's m w^2 x to l_x_dot (P A2 - A1 P = B1 Q) and
    R = [0, -m w^2, 0]^T maps the CoP to l_x_dot, so B1 R = P B2. Units: N/m and N/m.
    """
    p = np.eye(STATE_DIM)
    q = np.zeros((TASK_INPUT_DIM, STATE_DIM))
    q[ILXDOT, IX] = template.stiffness
    r = np.zeros((TASK_INPUT_DIM, 1))
    r[ILXDOT, 0] = -template.stiffness
    return p, q, r


def flywheel_column(template: LipTemplate) -> np.ndarray:
    """R's column for the template's flywheel torque (LipTemplate.flywheel_input): u_task moves
    by [1, -1/h, 0] per N*m, so that B1 R = P B2 holds for it as for the CoP and gamma stays 0.
    The certificate then holds for a template driven by any CoP and flywheel torque."""
    b1 = template.task_matrices()[1]
    column, *_ = np.linalg.lstsq(b1, template.flywheel_input(), rcond=None)
    return column


def ankle_moment_row(template: LipTemplate) -> tuple[np.ndarray, np.ndarray]:
    """(c_e, c_u) with n_e = c_e @ e + c_u @ u: the moment about the foot origin O (N*m) that
    an error e and a momentum-rate correction u add to the template's, linearised at the
    nominal CoM height h with the moving mass m (the one the task state refers to):
        n_e = k_dot + h l_x_dot - m g e_x.
    -n_e / (weight) is the shift of the centre of pressure it causes (cwc.contact_wrench).
    """
    c_e = np.zeros(STATE_DIM)
    c_e[IX] = -template.mass * template.g
    c_u = np.zeros(TASK_INPUT_DIM)
    c_u[IKDOT] = 1.0
    c_u[ILXDOT] = template.com_height
    return c_e, c_u


def lqr_gain(a: np.ndarray, b: np.ndarray, state_weights, input_weights,
             cross_rows=None) -> np.ndarray:
    """Continuous LQR gain K with u = K e (note the sign: A + B K is the closed loop).

    cross_rows: optional (weight, c_e, c_u) adding weight * (c_e @ e + c_u @ u)^2 to the
    running cost, a penalty on a combination of state and input (cross term N = w c_e c_u^T).
    """
    qw = _weight_matrix(state_weights, a.shape[0], 'state_weights')
    rw = _weight_matrix(input_weights, b.shape[1], 'input_weights')
    nw = np.zeros((a.shape[0], b.shape[1]))
    if cross_rows is not None:
        w, c_e, c_u = cross_rows
        if w < 0.0 or not np.isfinite(w):
            raise ValueError(f'the cross-term weight must be finite and >= 0, got {w}')
        c_e, c_u = np.asarray(c_e, float), np.asarray(c_u, float)
        qw = qw + w * np.outer(c_e, c_e)
        rw = rw + w * np.outer(c_u, c_u)
        nw = w * np.outer(c_e, c_u)
    s = solve_continuous_are(a, b, qw, rw, s=nw)
    return -np.linalg.solve(rw, b.T @ s + nw.T)


def _weight_matrix(w, n: int, name: str) -> np.ndarray:
    # Accept a diagonal (sequence) or a full symmetric matrix.
    arr = np.asarray(w, dtype=float)
    mat = np.diag(arr) if arr.ndim == 1 else arr
    if mat.shape != (n, n):
        raise ValueError(f'{name} must have {n} entries (or be {n}x{n}), got shape {arr.shape}')
    return mat


def decay_rate(a_cl: np.ndarray) -> float:
    """Slowest exponential decay rate -max Re(eig) of a closed loop (negative if unstable)."""
    return float(-np.max(np.linalg.eigvals(a_cl).real))


def max_certifiable_rate(design: InterfaceDesign) -> float:
    """Supremum of the lam that this K can certify: the slowest decay rate of A1 + B1 K."""
    return decay_rate(design.closed_loop)


def lyapunov_metric(a_cl: np.ndarray, lam: float) -> np.ndarray:
    """M with (A + lam I)^T M + M (A + lam I) = -I, scaled so that M >= C1^T C1 = I.

    If lam is at or above the decay rate the equation still has a solution, but not a positive
    definite one; it is returned unscaled so that verify_design reports it.
    """
    shifted = a_cl + lam * np.eye(a_cl.shape[0])
    m = solve_continuous_lyapunov(shifted.T, -np.eye(a_cl.shape[0]))
    m = 0.5 * (m + m.T)
    smallest = float(np.min(np.linalg.eigvalsh(m)))
    return m / smallest if smallest > 0.0 else m


def gamma_gain(m: np.ndarray, b1: np.ndarray, r: np.ndarray, p: np.ndarray, b2: np.ndarray,
               lam: float) -> float:
    """||sqrt(M) (B1 R - P B2)|| / lam: the input-to-error gain (zero with exact matching)."""
    if np.all(np.linalg.eigvalsh(m) > 0.0):
        root = np.real(sqrtm(m))
    else:
        # No square root: verify_design rejects such an M anyway; report the plain norm.
        root = np.eye(m.shape[0])
    return float(np.linalg.norm(root @ (b1 @ r - p @ b2), 2) / lam)


def design_interface(template: LipTemplate, lam: float | None, state_weights, input_weights,
                     moment_weight: float) -> InterfaceDesign:
    """Build the full design. lam=None certifies DEFAULT_RATE_FRACTION of the decay rate.

    K is the LQR gain of the task model for the state and input weights plus moment_weight
    times the squared foot moment of the correction (ankle_moment_row).

    No check is made here (a too large lam still yields a design): call verify_design.
    """
    a1, b1 = template.task_matrices()
    a2, b2 = template.template_matrices()
    p, q, r = matching_maps(template)
    mw = float(moment_weight)
    cross = (mw, *ankle_moment_row(template)) if mw != 0.0 else None
    k = lqr_gain(a1, b1, state_weights, input_weights, cross)
    a_cl = a1 + b1 @ k
    if lam is None:
        lam = DEFAULT_RATE_FRACTION * decay_rate(a_cl)
    if lam <= 0.0:
        raise ValueError(f'lam must be positive, got {lam}')
    m = lyapunov_metric(a_cl, lam)
    return InterfaceDesign(P=p, Q=q, R=r, K=k, M=m, lam=float(lam),
                           gamma_gain=gamma_gain(m, b1, r, p, b2, lam),
                           A1=a1, B1=b1, A2=a2, B2=b2)


def design_arguments(params) -> dict:
    """design_interface's keyword arguments from the `design_*` parameters (names as in
    config/interface.yaml)."""
    return dict(lam=params['design_decay_rate'], state_weights=params['design_state_weights'],
                input_weights=params['design_input_weights'], moment_weight=params['design_moment_weight'])


def design_from_parameters(template: LipTemplate, params) -> InterfaceDesign:
    """The verified design from the `design_*` parameters; DesignCheckError if a condition fails."""
    design = design_interface(template, **design_arguments(params))
    verify_design(design)
    return design


def verify_design(d: InterfaceDesign, tol: float = 1e-8) -> None:
    """Check every condition of the design; raise DesignCheckError naming the first failure.

    `tol` is relative to the size of the matrices involved.
    """
    c1, c2 = output_matrices()
    _check_small('matching P A2 = A1 P + B1 Q', d.P @ d.A2 - d.A1 @ d.P - d.B1 @ d.Q, d.A2, tol)
    _check_small('output matching C2 = C1 P', c2 - c1 @ d.P, c2, tol)
    rate = decay_rate(d.closed_loop)
    if rate <= 0.0:
        raise DesignCheckError(f'closed loop A1 + B1 K Hurwitz: slowest eigenvalue real part '
                               f'{-rate:.6g} >= 0')
    if d.lam >= rate:
        raise DesignCheckError(f'certified rate lam < decay rate of A1 + B1 K: lam = {d.lam:.6g} '
                               f'but the slowest closed-loop decay rate is {rate:.6g}')
    eig_m = np.linalg.eigvalsh(0.5 * (d.M + d.M.T))
    scale = max(1.0, float(np.max(np.abs(eig_m))))
    if eig_m[0] <= tol * scale:
        raise DesignCheckError(f'M positive definite: smallest eigenvalue {eig_m[0]:.6g}')
    eig_gap = np.linalg.eigvalsh(d.M - c1.T @ c1)
    if eig_gap[0] < -tol * scale:
        raise DesignCheckError(f'M - C1^T C1 positive semidefinite: smallest eigenvalue '
                               f'{eig_gap[0]:.6g}')
    decay = -d.decay_matrix
    eig_decay = np.linalg.eigvalsh(0.5 * (decay + decay.T))
    if eig_decay[-1] > tol * scale:
        raise DesignCheckError(f'(A1+B1K)^T M + M (A1+B1K) + 2 lam M negative semidefinite: '
                               f'largest eigenvalue {eig_decay[-1]:.6g} (lam = {d.lam:.6g})')
    expected_gamma = gamma_gain(d.M, d.B1, d.R, d.P, d.B2, d.lam)
    if abs(expected_gamma - d.gamma_gain) > tol * max(1.0, expected_gamma) or expected_gamma > tol:
        raise DesignCheckError(f'gamma = ||sqrt(M)(B1 R - P B2)|| / lam = 0: computed '
                               f'{expected_gamma:.6g}, stored {d.gamma_gain:.6g}')


def _check_small(name: str, residual: np.ndarray, reference: np.ndarray, tol: float) -> None:
    size = max(1.0, float(np.max(np.abs(reference))))
    worst = float(np.max(np.abs(residual)))
    if worst > tol * size:
        raise DesignCheckError(f'{name}: largest residual {worst:.6g} '
                               f'(tolerance {tol * size:.3g})')


def describe(d: InterfaceDesign) -> str:
    """One-line summary for logs."""
    return (f'lam={d.lam:.4g}/s (max {max_certifiable_rate(d):.4g}), gamma={d.gamma_gain:.3g}, '
            f'cond(M)={np.linalg.cond(d.M):.3g}, K_x=[{d.K[ILXDOT, IX]:.3g}, '
            f'{d.K[ILXDOT, ILX]:.3g}]')
