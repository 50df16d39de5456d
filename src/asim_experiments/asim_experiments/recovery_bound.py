"""What any controller could recover: a push-recovery trajectory of the anchor itself.

The push sweeps measure two controllers. This asks the robot: is there *any* motion of the
fixed-foot rigid-body model (the anchor) that takes the push and comes back to
rest, within the robot's torque limit and the exact contact wrench cone of the flat sole? It is
found by direct transcription and IPOPT (CasADi), then replayed on the free-foot MuJoCo robot
with feedforward torque plus a joint PD, and judged there by the same recovery criteria as the
sweeps. A replayed recovery is a witness: the robot can do it. A push for which no trajectory is
found is not a proof of the opposite (IPOPT is local), only the absence of a witness.

The trajectory may know the push: it is an idealisation of what a controller could do. How much
it may know is set by a reaction delay: for that long after the push starts the torque stays the
standing one (played without feedback); from then on the plan knows the push's force and end.
With no delay the plan resists the push from its first millisecond, which no controller that
only sees the state can (at the arm tip, 4 N*s: the same plan played without its push
compensation tips the sole within 0.07 s).

Transcription, step dt over the horizon: semi-implicit Euler (v' = v + dt a, q' = q + dt v'),
at every step the inverse dynamics tau = M a + b - J_push^T F within the torque limit, the ground
wrench (Newton-Euler on the whole robot, push included) in the CWC rows of asim_interface.cwc,
the moving CoM above the fall threshold; rest at the end (v = 0, the CoM within the recovery
criteria's offset of the sole centre). Cost: squared torque, a little squared acceleration.

The symbolic model is built from the pinocchio fixed-foot model's joint placements and
inertias (the robot description is the one source) and checked against pinocchio's inverse
dynamics and centroidal momentum before use (`AnchorModel.check`).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

# The plan keeps inside the sole and the friction cone by these margins, so that the replay on
# the compliant, free-foot MuJoCo robot (which tracks the plan only approximately) keeps its
# sole flat. Margins only shrink what is witnessed.
COP_MARGIN = 0.05          # m from heel and toe
FRICTION_SCALE = 0.9       # of the friction coefficient
REST_OFFSET_SCALE = 0.4    # of the criteria's CoM offset, at the end of the plan
# Cost weights: torque (per limit^2) dominates; the acceleration term only regularises.
ACCELERATION_WEIGHT = 1e-4
IPOPT_MAX_ITER = 3000


@dataclass(frozen=True)
class Push:
    """A horizontal push at a point of a body, lasting `duration` from the trajectory's start."""
    body: str
    point: tuple          # body frame, m
    force_x: float        # N, world x
    duration: float       # s


@dataclass
class RecoveryPlan:
    """A trajectory of the anchor: positions q, velocities v at the knots (nv x N+1),
    accelerations a and motor torques tau over the steps (nv x N), knot spacing dt; for the
    first `blind` s the torque is the standing one, played without feedback."""
    dt: float
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    blind: float = 0.0

    def mirrored(self) -> 'RecoveryPlan':
        """The plan's mirror image (asim_description.robot.mirrored): a trajectory of the robot
        for the mirror image of its push, from the nominal posture, which is its own image."""
        from asim_description.robot import mirrored
        return RecoveryPlan(self.dt, mirrored(self.q), mirrored(self.v), mirrored(self.a), mirrored(self.tau),
                            self.blind)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(q, v, tau) at time t from the push start: q, v linear between knots, tau held;
        tau None after the horizon (hold the last posture)."""
        n = self.tau.shape[1]
        if t >= n * self.dt:
            return self.q[:, -1], np.zeros(self.q.shape[0]), None
        k = int(t / self.dt)
        s = t / self.dt - k
        return ((1 - s) * self.q[:, k] + s * self.q[:, k + 1],
                (1 - s) * self.v[:, k] + s * self.v[:, k + 1], self.tau[:, k])


class AnchorModel:
    """Planar rigid-body dynamics of the fixed-foot model in CasADi symbols.

    inverse_dynamics(q, v, a, F) -> (tau, wrench [f_x, f_z, n_O], com [x, z]) for a horizontal
    push force F at the push point; the wrench is the ground's on the sole at O.
    """

    def __init__(self, push: Push, contact, pin_fixed=None):
        import casadi as ca
        import pinocchio as pin
        from asim_interface.cwc import contact_wrench
        from asim_description import robot

        self.model = pin_fixed if pin_fixed is not None else robot.load_pinocchio_fixed_foot()
        model = self.model
        self.nv = model.nv
        for i in range(1, model.njoints):
            if model.joints[i].shortname() != 'JointModelRY' or not np.allclose(
                    model.jointPlacements[i].rotation, np.eye(3)):
                raise ValueError('the planar model needs unrotated revolute-y joints')
        if not model.existFrame(push.body):
            raise ValueError(f'unknown body {push.body!r}')
        damping = np.array(model.damping)
        g0 = robot.GRAVITY

        q, v, a, force = ca.SX.sym('q', self.nv), ca.SX.sym('v', self.nv), ca.SX.sym('a', self.nv), ca.SX.sym('F')

        def rot(angle):         # body (x, z) -> world, rotation about +y
            c, s = ca.cos(angle), ca.sin(angle)
            return ca.vertcat(ca.horzcat(c, s), ca.horzcat(-s, c))

        origin, angle = {0: ca.DM.zeros(2)}, {0: 0}
        for i in range(1, model.njoints):
            parent, t = model.parents[i], model.jointPlacements[i].translation
            origin[i] = origin[parent] + rot(angle[parent]) @ ca.DM([t[0], t[2]])
            angle[i] = angle[parent] + q[model.joints[i].idx_q]

        kinetic, potential = 0, 0
        mass, p_sum, l_dot, ang_rate_o = 0.0, 0, 0, 0    # moving bodies (link2..link5)
        for i in range(1, model.njoints):
            inertia = model.inertias[i]
            lever = inertia.lever
            c = origin[i] + rot(angle[i]) @ ca.DM([lever[0], lever[2]])
            jac = ca.jacobian(c, q)
            vel = jac @ v
            acc = jac @ a + ca.jacobian(vel, q) @ v
            omega_row = ca.jacobian(angle[i], q)
            m_i, i_yy = float(inertia.mass), float(inertia.inertia[1, 1])
            kinetic += 0.5 * m_i * ca.dot(vel, vel) + 0.5 * i_yy * (omega_row @ v) ** 2
            potential += m_i * g0 * c[1]
            mass += m_i
            p_sum += m_i * c
            l_dot += m_i * acc
            # d/dt of the angular momentum about the fixed point O (x, z cross product about y)
            ang_rate_o += m_i * (c[1] * acc[0] - c[0] * acc[1]) + i_yy * (omega_row @ a)
        inertia_matrix = ca.hessian(kinetic, v)[0]
        bias = (ca.jacobian(inertia_matrix @ v, q) @ v - ca.gradient(kinetic, q)
                + ca.gradient(potential, q) + damping * v)
        com = p_sum / mass
        k_dot = ang_rate_o - (com[1] * l_dot[0] - com[0] * l_dot[1])

        frame = model.frames[model.getFrameId(push.body)]
        local = frame.placement.translation + frame.placement.rotation @ np.asarray(push.point, dtype=float)
        p_push = origin[frame.parentJoint] + rot(angle[frame.parentJoint]) @ ca.DM([local[0], local[2]])
        push_torque = ca.jacobian(p_push, q).T @ ca.vertcat(force, 0)
        # The ground wrench without the push (asim_interface.cwc), then the push taken out of it:
        # it supplies F of the momentum rate and the moment p_push x F about O.
        f_x, f_z, n_o = contact_wrench(com, l_dot, k_dot, contact)
        wrench = ca.vertcat(f_x - force, f_z, n_o - p_push[1] * force)
        tau = inertia_matrix @ a + bias - push_torque
        self.inverse_dynamics = ca.Function('anchor', [q, v, a, force], [tau, wrench, com])
        self.momentum_rate = ca.Function('h_dot', [q, v, a], [ca.vertcat(k_dot, l_dot)])
        self.mass = mass
        self._pin = pin

    def check(self, samples: int = 5, tol: float = 1e-8) -> None:
        """Raise unless torque and momentum rate equal pinocchio's at random states."""
        from asim_interface.centroidal import CentroidalModel

        pin = self._pin
        data = self.model.createData()
        centroidal = CentroidalModel(self.model)
        rng = np.random.default_rng(0)
        for _ in range(samples):
            q, v, a = (rng.normal(size=self.nv) for _ in range(3))
            tau = np.array(self.inverse_dynamics(q, v, a, 0.0)[0]).ravel()
            ref = pin.rnea(self.model, data, q, v, a) + np.array(self.model.damping) * v
            _, cmm, drift = centroidal.maps(q, v)
            h_dot = np.array(self.momentum_rate(q, v, a)).ravel()
            if not (np.allclose(tau, ref, atol=tol) and np.allclose(h_dot, cmm @ a + drift, atol=1e-6)):
                raise RuntimeError(f'symbolic anchor differs from pinocchio: tau {tau} vs {ref}, '
                                   f'h_dot {h_dot} vs {cmm @ a + drift}')


def planning_contact(contact, cop_margin: float = COP_MARGIN, friction_scale: float = FRICTION_SCALE):
    """The contact cone a plan keeps to: the sole shortened by cop_margin (m) at heel and toe and
    friction scaled (by default the witnesses' margins, above)."""
    from dataclasses import replace

    return replace(contact, x_heel=contact.x_heel + cop_margin, x_toe=contact.x_toe - cop_margin,
                   mu=friction_scale * contact.mu)


def transcribe(opti, anchor: AnchorModel, contact, q_start, v_start, *, n: int, dt: float, forces,
               torque_limit: float, min_com_height: float, fixed_steps: int = 0, fixed_torque=None):
    """The transcription of the module docstring on a CasADi Opti, from (q_start, v_start) (numbers
    or Opti parameters) over n steps: the variables Q, V (nv x n+1) and A (nv x n), the torque
    expressions of the steps, and the running cost. forces: the push force of each step (N);
    contact: the cone the trajectory keeps to (planning_contact); for the first fixed_steps steps
    the torque equals fixed_torque."""
    import casadi as ca
    from asim_interface.cwc import wrench_rows

    a_w, b_w = wrench_rows(contact)
    Q, V, A = opti.variable(anchor.nv, n + 1), opti.variable(anchor.nv, n + 1), opti.variable(anchor.nv, n)
    opti.subject_to(Q[:, 0] == q_start)
    opti.subject_to(V[:, 0] == v_start)
    cost = 0
    taus = []
    for k in range(n):
        opti.subject_to(V[:, k + 1] == V[:, k] + dt * A[:, k])
        opti.subject_to(Q[:, k + 1] == Q[:, k] + dt * V[:, k + 1])
        tau, wrench, com = anchor.inverse_dynamics(Q[:, k], V[:, k], A[:, k], forces[k])
        opti.subject_to(opti.bounded(-torque_limit, tau, torque_limit))
        if k < fixed_steps:
            opti.subject_to(tau == fixed_torque)
        opti.subject_to(ca.mtimes(ca.DM(a_w), wrench) <= ca.DM(b_w))
        opti.subject_to(com[1] >= min_com_height)
        cost += dt * (ca.sumsqr(tau) / torque_limit ** 2 + ACCELERATION_WEIGHT * ca.sumsqr(A[:, k]))
        taus.append(tau)
    return Q, V, A, taus, cost


def plan_recovery(anchor: AnchorModel, push: Push, contact, q0, *, torque_limit: float,
                  min_com_height: float, rest_offset: float, dt: float = 0.01,
                  horizon: float = 3.0, reaction_delay: float = 0.0,
                  guess: RecoveryPlan | None = None, cop_margin: float = COP_MARGIN,
                  friction_scale: float = FRICTION_SCALE) -> RecoveryPlan | None:
    """The recovery trajectory from rest at q0 (module docstring), or None if IPOPT finds none.
    For the first `reaction_delay` s of the push the torque stays the standing one (the push is
    not yet known); from then on the plan knows the push. It keeps to the cone of
    planning_contact(contact, cop_margin, friction_scale)."""
    import casadi as ca

    n = int(round(horizon / dt))
    n_push = max(1, int(round(push.duration / dt)))
    if n <= n_push:
        raise ValueError(f'horizon {horizon} s must be longer than the push ({push.duration} s)')
    q0 = np.asarray(q0, dtype=float)
    n_blind = int(round(reaction_delay / dt))
    opti = ca.Opti()
    forces = [push.force_x if k < n_push else 0.0 for k in range(n)]
    Q, V, A, taus, cost = transcribe(opti, anchor, planning_contact(contact, cop_margin, friction_scale), q0, 0, n=n, dt=dt,
                                     forces=forces, torque_limit=torque_limit,
                                     min_com_height=min_com_height, fixed_steps=n_blind,
                                     fixed_torque=standing_torque(anchor, q0))
    _, _, com_end = anchor.inverse_dynamics(Q[:, n], V[:, n], ca.DM.zeros(anchor.nv), 0.0)
    opti.subject_to(V[:, n] == 0)
    rest = REST_OFFSET_SCALE * rest_offset
    opti.subject_to(opti.bounded(contact.sole_centre - rest, com_end[0], contact.sole_centre + rest))
    opti.minimize(cost)
    if guess is not None and guess.q.shape == (anchor.nv, n + 1):
        opti.set_initial(Q, guess.q)
        opti.set_initial(V, guess.v)
        opti.set_initial(A, guess.a)
    else:
        opti.set_initial(Q, np.tile(q0[:, None], (1, n + 1)))
    opti.solver('ipopt', {'print_time': False}, {'print_level': 0, 'max_iter': IPOPT_MAX_ITER, 'tol': 1e-6,
                                                 'sb': 'yes'})
    try:
        sol = opti.solve()
    except RuntimeError:
        return None
    tau_value = np.array(sol.value(ca.horzcat(*taus))).reshape(anchor.nv, n)
    return RecoveryPlan(dt, np.array(sol.value(Q)), np.array(sol.value(V)), np.array(sol.value(A)), tau_value,
                        n_blind * dt)


def standing_torque(anchor: AnchorModel, q) -> np.ndarray:
    """The torque that holds posture q at rest (gravity)."""
    zero = np.zeros(anchor.nv)
    return np.array(anchor.inverse_dynamics(np.asarray(q, dtype=float), zero, zero, 0.0)[0]).ravel()


def start_trial(sim, push: Push, criteria) -> int:
    """Reset the robot with its clock at 0 and start the push; returns the trial's length in
    control steps (the push, the criteria's settle time and 0.1 s more). Trials count their time
    from 0 in steps: with the simulation's running clock the same trial rounded its instants
    differently after each earlier one in the process, and so answered differently."""
    sim.reset(time=0.0)
    sim.start_push(push.body, (push.force_x, 0.0, 0.0), push.point, push.duration)
    return int(math.ceil((push.duration + criteria.settle_time + 0.1) / sim.config.control_period - 1e-9))


def replay(plan: RecoveryPlan, push: Push, sim, criteria, kp, kd, anchor: AnchorModel, centre: float,
           finish=None):
    """Play the plan on the MuJoCo robot from its reset state: tau_plan + kp (q_ref - q) +
    kd (v_ref - v). After the plan (the robot near rest), `finish()` steps the robot on and
    returns its ground truth (a standing controller: the replay only approximates the plan, and
    the small drift it leaves must be taken back); without it the last posture is held
    (gravity torque + PD). Returns (recovered, why, max sole tilt in deg)."""
    steps, period = start_trial(sim, push, criteria), sim.config.control_period
    truths = []
    hold = None
    for step in range(steps):
        t = step * period
        q_ref, v_ref, tau = plan.reference(t)
        if tau is None and finish is not None:
            truth = finish()
        else:
            if tau is None:
                if hold is None:
                    hold = standing_torque(anchor, q_ref)
                tau = hold
            if t >= plan.blind - 1e-9:
                tau = tau + kp * (q_ref - sim.joint_positions()) + kd * (v_ref - sim.joint_velocities())
            sim.step(tau)
            truth = sim.ground_truth()
        truths.append(truth)
        if truth.fallen:
            break
    # Judged as push_sweep's trials are.
    ok, why = criteria.assess_ground_truth(truths, push.duration, centre, anchor.mass)
    return ok, why, float(np.degrees(max(abs(g.foot[2]) for g in truths)))
