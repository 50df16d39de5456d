"""The LIP template and the centroidal task model as linear systems on one 5-dim state.

Both models live on s = [x, z, k, l_x, l_z] (CoM position, centroidal angular momentum about
+y, linear momentum of the moving bodies), so that the approximate-simulation maps between
them are plain matrices (P = I).

Task model (Sigma_1): p_dot = l / m, h_G_dot = u_task with u_task = [k_dot, l_x_dot, l_z_dot].
Template (Sigma_2): linear inverted pendulum at height h with the CoP x as input u_lip:
    x_dot = l_x / m,   l_x_dot = m w^2 (x - u_lip),   w^2 = g / h.
The template's z, k and l_z stay at h, 0 and 0. Its z row keeps z_dot = l_z / m (which is zero on
those states) so that it shares the kinematic rows of the task model; this is what makes the
matching condition P A2 = A1 P + B1 Q hold with P = I.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

STATE_DIM = 5
TASK_INPUT_DIM = 3
# Index of each component in the shared state [x, z, k, l_x, l_z].
IX, IZ, IK, ILX, ILZ = range(STATE_DIM)
# Index of each component in u_task = [k_dot, l_x_dot, l_z_dot].
IKDOT, ILXDOT, ILZDOT = range(TASK_INPUT_DIM)


@dataclass(frozen=True)
class LipTemplate:
    """Linear inverted pendulum of the moving mass at the nominal CoM height."""

    mass: float
    com_height: float
    g: float = 9.81

    def __post_init__(self):
        if self.mass <= 0.0 or self.com_height <= 0.0 or self.g <= 0.0:
            raise ValueError(f'LipTemplate needs positive mass, height and g, got {self}')

    @property
    def omega(self) -> float:
        """Natural frequency sqrt(g / h) of the pendulum (1/s)."""
        return float(np.sqrt(self.g / self.com_height))

    @property
    def stiffness(self) -> float:
        """m w^2 (N/m): the momentum rate per metre of CoM-to-CoP offset."""
        return self.mass * self.omega ** 2

    def template_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(A2, B2) of the template on [x, z, k, l_x, l_z], input u_lip (B2 is 5 x 1)."""
        a2 = self._kinematic_rows()
        a2[ILX, IX] = self.stiffness
        b2 = np.zeros((STATE_DIM, 1))
        b2[ILX, 0] = -self.stiffness
        return a2, b2

    def task_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(A1, B1) of the centroidal task model: the momentum rate is the input."""
        a1 = self._kinematic_rows()
        b1 = np.zeros((STATE_DIM, TASK_INPUT_DIM))
        b1[IK:, :] = np.eye(TASK_INPUT_DIM)
        return a1, b1

    def _kinematic_rows(self) -> np.ndarray:
        # CoM velocity is momentum over mass, in both models.
        a = np.zeros((STATE_DIM, STATE_DIM))
        a[IX, ILX] = 1.0 / self.mass
        a[IZ, ILZ] = 1.0 / self.mass
        return a

    def rest_state(self, x: float = 0.0) -> np.ndarray:
        """Template state at rest with the CoM over x."""
        return lip_state(x, 0.0, self.com_height)

    def flywheel_input(self) -> np.ndarray:
        """B2's column of a flywheel torque tau on the template (the LIP with a flywheel of
        Pratt et al., "Capture Point", 2006): k_dot = tau and l_x_dot = m w^2 (x - CoP) - tau / h.
        The ground moment about the foot, k_dot + h l_x_dot, does not change with tau: the
        flywheel trades linear for angular momentum rate at the same CoP."""
        b = np.zeros(STATE_DIM)
        b[IK] = 1.0
        b[ILX] = -1.0 / self.com_height
        return b

    def propagate_template(self, x_lip, u_lip, dt: float, flywheel_torque: float = 0.0) -> np.ndarray:
        """Exact template state after holding the CoP at u_lip (and the flywheel torque) for dt
        seconds.

        Closed form of the pendulum, so there is no step-size error for any dt. A flywheel
        torque tau acts on l_x as the CoP moved by tau / (m g) does, and k grows by tau dt.
        """
        s = np.asarray(x_lip, dtype=float).reshape(STATE_DIM)
        u = float(np.asarray(u_lip, dtype=float).reshape(-1)[0])
        if flywheel_torque:
            u += flywheel_torque / (self.mass * self.g)
        w = self.omega
        ch, sh = np.cosh(w * dt), np.sinh(w * dt)
        dx = s[IX] - u
        vel = s[ILX] / self.mass
        out = s.copy()
        out[IX] = u + dx * ch + vel * sh / w
        out[ILX] = self.mass * (dx * w * sh + vel * ch)
        # z and l_z keep their values (z moves with l_z / m, zero for the template).
        out[IZ] = s[IZ] + s[ILZ] / self.mass * dt
        out[IK] = s[IK] + flywheel_torque * dt
        return out


def lip_state(x: float, l_x: float, com_height: float) -> np.ndarray:
    """Full template state from its two moving components."""
    return np.array([x, com_height, 0.0, l_x, 0.0], dtype=float)


def discretize(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (Ad, Bd) of x_dot = A x + B u.

    exp([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]: one matrix exponential gives both.
    """
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b = np.asarray(b, dtype=float).reshape(a.shape[0], -1)
    n, p = a.shape[0], b.shape[1]
    block = np.zeros((n + p, n + p))
    block[:n, :n] = a
    block[:n, n:] = b
    phi = expm(block * dt)
    return phi[:n, :n], phi[:n, n:]


def propagate_template(template: LipTemplate, x_lip, u_lip, dt: float) -> np.ndarray:
    """Module-level spelling of LipTemplate.propagate_template."""
    return template.propagate_template(x_lip, u_lip, dt)


def template_on_plan(template: LipTemplate, knot_t, lip_x, lip_l_x, u_lip, t: float
                     ) -> tuple[np.ndarray, float]:
    """(x_lip, u_lip) at time t after a plan's start, exact between knots.

    The plan is given by its knot times (N+1), template x and l_x at the knots (N+1) and the CoP
    held over each interval (N). Beyond the horizon the last CoP is held.
    """
    n = len(u_lip)
    dt = float(knot_t[1] - knot_t[0])
    i = int(np.clip(np.floor(t / dt), 0, n - 1))
    start = lip_state(lip_x[i], lip_l_x[i], template.com_height)
    u = float(u_lip[i])
    return template.propagate_template(start, u, max(t - float(knot_t[i]), 0.0)), u


def capture_point(template: LipTemplate, x_task) -> float:
    """The pendulum's capture point x + l_x / (m omega) (m from the foot origin) at the state
    x_task = [x, z, k, l_x, l_z] (Pratt et al., "Capture Point", 2006): the CoP held there brings
    the LIP to rest over it; while it lies beyond the sole, no CoP on the sole can."""
    s = np.asarray(x_task, dtype=float).reshape(STATE_DIM)
    return float(s[IX] + s[ILX] / (template.mass * template.omega))


def capture_impulse_limit(template: LipTemplate, half_length: float, com_offset: float = 0.0) -> float:
    """J_LIP = m * omega * (half sole length - |CoM offset from the support centre|), N*s: the
    largest impulse after which the LIP alone can still bring its capture point inside the sole."""
    return template.mass * template.omega * max(half_length - abs(com_offset), 0.0)


def capture_impulse_at_height(template: LipTemplate, half_length: float, push_height: float,
                              com_offset: float = 0.0) -> float:
    """J_LIP moved to a push at `push_height` (m above the ground): J_LIP * h / push_height, N*s.

    A horizontal impulse J at height H gives the robot J*H of angular momentum about every point
    of the ground, whatever the robot's posture, and only gravity takes it out again (with the
    CoP at the sole's edge, friction and the ground force have no moment about that edge). The
    LIP, pushed at its CoM height h, captures at most h*J_LIP of it; the impulse at H that
    brings as much is J_LIP * h / H (above the CoM, less than J_LIP). A robot that stores
    angular momentum in its limbs for a while can do better than either: neither is a bound
    for the anchor, both say what the template alone could do."""
    if push_height <= 0.0:
        raise ValueError(f'push_height must be above the ground, got {push_height}')
    return capture_impulse_limit(template, half_length, com_offset) * template.com_height / push_height
