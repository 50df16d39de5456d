"""Template MPC of the LIP, with or without the task model and its contact constraints.

Both frameworks share the LIP part: the template's moving state s_i = [x_i, l_x_i] at knots
0..N and its CoP u_i held over intervals 0..N-1, exact ZOH dynamics, the CoP inside the sole
(hard: the template is a virtual system, so this is always feasible), a cost on CoM-x over the
support centre, on momentum and on the CoP, and a terminal cost from the discrete Riccati
solution of the LIP.

framework "standard" is that LIP MPC alone.

framework "proposed" adds the task model, the interface and the contact constraints. Between
knots the task model runs in closed loop with the interface
    u_task = R u_lip + Q x_lip + K (x_task - P x_lip),
as the interface node does at its own rate. With the matched design (P = I, P A2 = A1 P + B1 Q,
B1 R = P B2) the error e = x_task - x_lip then obeys e_dot = (A1 + B1 K) e whatever the template
does, so exactly (this is the ZOH discretisation of the pair, with no approximation)
    x_task_i = x_lip_i + Phi_i e_0,   Phi_i = exp((A1 + B1 K) t_i),   e_0 = x_task0 - x_lip0,
    u_task_i = R u_i + Q x_lip_i + K Phi_i e_0.
The predicted task states and inputs are therefore affine in the template's variables, with an
offset given by the measured state, and are substituted rather than carried as decision
variables: the QP keeps only [s, u, slack], which is what makes it small and well conditioned.
At each knot the linear CWC of asim_interface.cwc is imposed on (x_task_i, u_task_i); rows that
become identical after the substitution are merged (keeping the tightest bound), and rows that
do not depend on any decision variable (e.g. k_dot and l_z_dot, fixed by K alone) only bound the
slack from below. Every contact row is softened by one nonnegative slack per knot, in units of
the total weight, with a large penalty: x_task0 is measured and may be beyond what contact allows.

The QP is built once (sparse, CSC); each solve only updates vectors and warm starts.
Variables are scaled (momentum as velocity, slack as a weighted fraction of the weight).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.linalg import expm, solve_discrete_are

from asim_interface import cwc
from asim_interface.design import InterfaceDesign
from asim_interface.template import ILX, IX, IZ, STATE_DIM, TASK_INPUT_DIM, LipTemplate, \
    discretize, lip_state, template_on_plan

FRAMEWORKS = ('proposed', 'standard')
LIP_DIM = 2          # moving template state [x, l_x]
# Relative size under which a design's matching residual counts as exact.
MATCHING_TOL = 1e-9
# The contact slack variable is the violation, as a fraction of the total weight, times this
# (see _task_model). A "solved" plan whose CoP leaves the sole by more than SOLE_TOLERANCE (m)
# is not used (the fallback plan is).
SLACK_VARIABLE_SCALE = 200.0
SOLE_TOLERANCE = 1.0e-3
# MpcConfig fields that are mpc node parameters of the same name (plus knot_dt -> dt and time_limit).
MPC_PARAMETER_FIELDS = ('framework', 'horizon_steps', 'cwc_method', 'cwc_sole_margin', 'weight_com_x', 'weight_l_x',
                        'weight_u_lip', 'slack_weight_linear', 'slack_weight_quadratic', 'eps_abs',
                        'eps_rel', 'max_iter')


@dataclass(frozen=True)
class MpcConfig:
    """Horizon, weights and solver settings of the template MPC (SI units). The fields without a
    value are the mpc node's parameters (config/mpc.yaml, see from_parameters); the others are
    the solver's fixed settings."""

    horizon_steps: int
    dt: float
    framework: str
    cwc_method: str
    # m kept free at the heel and the toe by the CoP rows of the task's CWC (the template's CoP
    # keeps the whole sole). A smaller cone is still an inner approximation; a large margin
    # lifts the trunk's push limits, but after a push the QP then buys room at the later knots
    # with slack at the first one (a commanded u_task further outside the exact cone) and
    # thousands of iterations (results/push_recovery.md).
    cwc_sole_margin: float
    # Stage cost q_x (x - c)^2 + q_l l_x^2 + r_u (u_lip - c)^2, c the support centre; in
    # 1/m^2, 1/(N s)^2 and 1/m^2. The YAML's put the unconstrained LIP loop at about -2.5/s and
    # -6.7/s: back over the centre within ~2 s without CoP jumps; near capture limits the
    # CoP still saturates (that is decided by the constraints, not the weights).
    weight_com_x: float
    weight_l_x: float
    weight_u_lip: float
    # Penalty on the contact slack (per knot, as a fraction of the total weight): a linear,
    # exact penalty (it must exceed the contact multipliers, which stay below 1 in ordinary
    # pushes and reach ~1e3 right at the edge of feasibility) plus a quadratic part that
    # keeps the QP strictly convex.
    slack_weight_linear: float
    slack_weight_quadratic: float
    # OSQP tolerances. Variables are scaled to order one, so eps_abs = 1e-4 means 0.1 mm,
    # 0.1 mm/s and 1e-4 of the weight; eps_rel = 1e-3 halves the iterations after pushes.
    eps_abs: float
    eps_rel: float
    max_iter: int
    # s; past it the plan falls back to the previous one. 0 disables it (deterministic runs).
    time_limit: float
    # A slack above this (N) counts as an active (violated) contact constraint; it sits above
    # the solver's accuracy (eps_abs is about 4 mN on contact rows).
    slack_tolerance: float = 5.0e-2
    rho: float = 0.1
    adaptive_rho: bool = True
    check_termination: int = 5
    # OSQP 1.x also waits for a small duality gap by default; the residual tests suffice here
    # and skipping the gap test cuts the iterations after pushes by about four.
    check_dualgap: bool = False

    def __post_init__(self):
        if self.framework not in FRAMEWORKS:
            raise ValueError(f'framework must be one of {FRAMEWORKS}, got {self.framework!r}')
        if self.cwc_method not in cwc.CWC_METHODS:
            raise ValueError(f'cwc_method must be one of {cwc.CWC_METHODS}, '
                             f'got {self.cwc_method!r}')
        if not 0.0 <= self.cwc_sole_margin < 0.5:
            raise ValueError(f'cwc_sole_margin must be in [0, 0.5) m, got {self.cwc_sole_margin}')
        if self.horizon_steps < 1 or self.dt <= 0.0:
            raise ValueError('horizon_steps >= 1 and dt > 0 are required')

    @property
    def horizon(self) -> float:
        return self.horizon_steps * self.dt

    @classmethod
    def from_parameters(cls, params, realtime: bool) -> 'MpcConfig':
        """The config from the mpc node's parameters (names as in config/mpc.yaml). A wall-clock
        limit would make results depend on load: it only applies in realtime."""
        fields = {name: params[name] for name in MPC_PARAMETER_FIELDS}
        return cls(dt=params['knot_dt'], time_limit=params['time_limit'] if realtime else 0.0, **fields)


@dataclass
class MpcPlan:
    """One solution of the template MPC. Knot i is at time t[i] after the plan's start."""

    framework: str
    t: np.ndarray                   # (N+1,) s
    lip_x: np.ndarray               # (N+1,) m
    lip_l_x: np.ndarray             # (N+1,) N*s
    u_lip: np.ndarray               # (N,) m, CoP held over each interval
    task_states: np.ndarray         # (N+1, 5) proposed only, else shape (0, 5)
    task_inputs: np.ndarray         # (N, 3) proposed only, else shape (0, 3)
    contact_slack: np.ndarray       # (N,) N, violation of the linear CWC at each knot (>= 0)
    status: str
    iterations: int
    solve_time_ms: float
    converged: bool
    slack_active: bool
    max_slack: float
    com_height: float

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    def lip_states(self) -> np.ndarray:
        """Full template states [x, z, k, l_x, l_z] at the knots, (N+1, 5)."""
        return np.array([lip_state(x, l_x, self.com_height)
                         for x, l_x in zip(self.lip_x, self.lip_l_x)])

    def template_at(self, template: LipTemplate, t: float) -> tuple[np.ndarray, float]:
        """(x_lip, u_lip) at time t after the plan's start, exact between knots.

        Beyond the horizon the last CoP is held.
        """
        return template_on_plan(template, self.t, self.lip_x, self.lip_l_x, self.u_lip, t)


class _RowBuilder:
    """Collects sparse constraint rows lower <= A z <= upper block by block."""

    def __init__(self, n_cols: int):
        self.n_cols = n_cols
        self.rows, self.cols, self.vals = [], [], []
        self.lower, self.upper = [], []
        self.count = 0

    def add(self, blocks: dict[int, np.ndarray], lower, upper) -> slice:
        """Rows sum over (col, mat) of mat @ z[col : col + mat.shape[1]]; returns their slice."""
        n_rows = np.atleast_1d(lower).size
        for col, mat in blocks.items():
            mat = np.atleast_2d(np.asarray(mat, dtype=float))
            r, c = np.nonzero(mat)
            self.rows.extend(self.count + r)
            self.cols.extend(col + c)
            self.vals.extend(mat[r, c])
        self.lower.extend(np.broadcast_to(np.asarray(lower, float), n_rows))
        self.upper.extend(np.broadcast_to(np.asarray(upper, float), n_rows))
        out = slice(self.count, self.count + n_rows)
        self.count += n_rows
        return out

    def matrix(self) -> sp.csc_matrix:
        return sp.csc_matrix((self.vals, (self.rows, self.cols)), shape=(self.count, self.n_cols))


@dataclass(frozen=True)
class _ContactRows:
    """Contact rows of every knot after substituting the task prediction.

    In units of the total weight, raw row r at knot i reads
        coef[r] @ [s_i, u_i] - slack_i <= bound_const[i, r] - bound_gain[i, r] @ e_0
    with slack_i the violation allowed at knot i.
    Rows with equal coef are merged group by group (the tightest bound wins); rows with zero
    coef only give slack_i >= -bound.
    """

    coef: np.ndarray            # (G, 3): the distinct nonzero coefficient rows
    groups: tuple               # G index arrays into the raw rows
    constant: np.ndarray        # index array of raw rows without decision variables
    bound_const: np.ndarray     # (N, R)
    bound_gain: np.ndarray      # (N, R, 5)

    def bounds(self, e0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(upper bounds (N, G), slack lower bounds (N,)) for the initial error e0."""
        raw = self.bound_const - self.bound_gain @ e0
        upper = np.stack([raw[:, g].min(axis=1) for g in self.groups], axis=1)
        if self.constant.size:
            floor = np.maximum(-raw[:, self.constant].min(axis=1), 0.0)
        else:
            floor = np.zeros(raw.shape[0])
        return upper, floor


class TemplateMpc:
    """Receding-horizon planner of the LIP template (see the module docstring)."""

    def __init__(self, template: LipTemplate, design: InterfaceDesign | None,
                 contact: cwc.ContactParams, config: MpcConfig):
        if contact is None:
            raise ValueError('the MPC needs the contact params: the sole bounds the template CoP')
        self.template = template
        self.design = design
        self.contact = contact
        self.config = config
        self.proposed = config.framework == 'proposed'
        self.n = config.horizon_steps
        self.knot_times = config.dt * np.arange(self.n + 1)
        self.sole_bounds = (contact.x_heel, contact.x_toe)
        self._lip_model()
        if self.proposed:
            self._task_model()
        self._previous: MpcPlan | None = None
        self._build_qp()            # also sets _centre, the support centre q was built for

    # ---- layout of z = [s_0..s_N, u_0..u_{N-1}, slack_0..slack_{N-1}] -------------------

    def _s_col(self, i: int) -> int:
        return LIP_DIM * i

    def _u_col(self, i: int) -> int:
        return LIP_DIM * (self.n + 1) + i

    def _slack_col(self, i: int) -> int:
        return LIP_DIM * (self.n + 1) + self.n + i

    @property
    def n_variables(self) -> int:
        return LIP_DIM * (self.n + 1) + self.n * (2 if self.proposed else 1)

    # ---- model pieces -------------------------------------------------------------------

    def _lip_basis(self) -> np.ndarray:
        """Physical [x, l_x] = basis @ s: momentum is carried as velocity (m/s), so that both
        components are of order one. (Length or capture-point coordinates gave the same
        OSQP iteration counts: its own equilibration absorbs the rest.)"""
        return np.diag([1.0, self.template.mass])

    def _lip_model(self):
        """Exact ZOH of the template's moving part in scaled variables, and its Riccati cost."""
        cfg = self.config
        # physical [x, l_x] = lip_basis @ s (see _lip_basis).
        self.lip_basis = self._lip_basis()
        self.lip_basis_inv = np.linalg.inv(self.lip_basis)
        a2, b2 = self.template.template_matrices()
        moving = [IX, ILX]
        ad, bd = discretize(a2[np.ix_(moving, moving)], b2[moving], cfg.dt)
        b, b_inv = self.lip_basis, self.lip_basis_inv
        self.lip_ad = b_inv @ ad @ b
        self.lip_bd = b_inv @ bd
        self.lip_q = b.T @ np.diag([cfg.weight_com_x, cfg.weight_l_x]) @ b
        self.lip_r = float(cfg.weight_u_lip)
        r = np.array([[self.lip_r]])
        self.lip_terminal = solve_discrete_are(self.lip_ad, self.lip_bd, self.lip_q, r)
        # Unconstrained LQR of the LIP: the safe CoP when no previous plan exists.
        self.lip_lqr = np.linalg.solve(r + self.lip_bd.T @ self.lip_terminal @ self.lip_bd,
                                       self.lip_bd.T @ self.lip_terminal @ self.lip_ad)

    def _task_model(self):
        """Task prediction and contact rows as functions of (s_i, u_i) and e_0."""
        d = self.design
        if d is None:
            raise ValueError('the proposed framework needs the interface design')
        _require_exact_matching(d)
        n = self.n
        # x_lip = embed @ s + offset: only x and l_x move, z = h, k = l_z = 0.
        embed = np.zeros((STATE_DIM, LIP_DIM))
        embed[IX, 0], embed[ILX, 1] = 1.0, 1.0
        embed = embed @ self.lip_basis
        offset = np.zeros(STATE_DIM)
        offset[IZ] = self.template.com_height
        self.lip_embed, self.lip_offset = embed, offset
        step = expm(d.closed_loop * self.config.dt)
        self.error_step = step
        self.error_maps = np.array([np.linalg.matrix_power(step, i) for i in range(n + 1)])
        # z_i = [x_task_i; u_task_i] = z_s s_i + z_u u_i + z_0 + z_e e_i.
        z_s = np.vstack([embed, d.Q @ embed])
        z_u = np.vstack([np.zeros((STATE_DIM, 1)), d.R])
        z_0 = np.concatenate([offset, d.Q @ offset])
        z_e = np.vstack([np.eye(STATE_DIM), d.K])
        margin = self.config.cwc_sole_margin
        planned = replace(self.contact, x_heel=self.contact.x_heel + margin,
                          x_toe=self.contact.x_toe - margin)
        g_mat, h_vec = cwc.linear_cwc(planned, self.config.cwc_method, self.template.com_height)
        # Scale rows to a fraction of the weight (CoP rows first per half sole length).
        row_div = cwc.row_scales(self.contact, g_mat) * self.contact.total_weight
        g_mat, h_vec = g_mat / row_div[:, None], h_vec / row_div
        self.cwc_g, self.cwc_h = g_mat, h_vec
        # The slack variable is the violation (fraction of the weight) times
        # SLACK_VARIABLE_SCALE. OSQP's primal tolerance is relative to the largest entry of
        # A z (an infinity norm over all rows), so the slack must stay of the order of the
        # other rows: scaled by the linear penalty (1e4) instead, a violation of a fraction of
        # the weight after a push makes that tolerance tens of units wide and OSQP reports
        # "solved" for plans with the template CoP metres outside the sole. The
        # cost gradient (linear penalty / scale = 50) loosens the dual tolerance less; 200
        # keeps calm plans within 0.5 mm of the exact ones and pushed ones within the sole.
        self.slack_unit = SLACK_VARIABLE_SCALE
        coef = np.hstack([g_mat @ z_s, g_mat @ z_u])
        gain = np.einsum('rj,jk,ikl->irl', g_mat, z_e, self.error_maps[:n])
        self.contact_rows = _group_rows(coef, np.tile(h_vec - g_mat @ z_0, (n, 1)), gain)

    # ---- QP -----------------------------------------------------------------------------

    def _build_qp(self):
        n = self.n
        rows = _RowBuilder(self.n_variables)
        eye2 = np.eye(LIP_DIM)
        self._rows_s0 = rows.add({self._s_col(0): eye2}, np.zeros(2), np.zeros(2))
        for i in range(n):
            rows.add({self._s_col(i + 1): eye2, self._s_col(i): -self.lip_ad,
                      self._u_col(i): -self.lip_bd}, np.zeros(2), np.zeros(2))
        heel, toe = self.sole_bounds
        rows.add({self._u_col(0): np.eye(n)}, np.full(n, heel), np.full(n, toe))
        if self.proposed:
            self._add_contact_rows(rows)
        self._a = rows.matrix()
        self._p = self._hessian()
        self._initial_bounds = (np.array(rows.lower, dtype=float), np.array(rows.upper, dtype=float))
        self._setup_solver()

    def _setup_solver(self):
        """A new OSQP workspace on the QP as built. Its adapted step size rho and its iterates
        are state: kept across a reset, they made one episode depend on the one before."""
        cfg = self.config
        self._l, self._u = (b.copy() for b in self._initial_bounds)
        self._centre = 0.0
        self._q = self._gradient(self._centre)
        self._solver = osqp.OSQP()
        self._solver.setup(self._p, self._q, self._a, self._l, self._u, verbose=False,
                           warm_starting=True, polishing=False, eps_abs=cfg.eps_abs,
                           eps_rel=cfg.eps_rel, max_iter=cfg.max_iter,
                           time_limit=cfg.time_limit if cfg.time_limit > 0.0 else 1e10,
                           rho=cfg.rho, adaptive_rho=cfg.adaptive_rho,
                           check_termination=cfg.check_termination,
                           check_dualgap=cfg.check_dualgap)

    def _add_contact_rows(self, rows: _RowBuilder):
        cr = self.contact_rows
        n_groups = cr.coef.shape[0]
        self._rows_contact = []
        for i in range(self.n):
            self._rows_contact.append(rows.add(
                {self._s_col(i): cr.coef[:, :LIP_DIM], self._u_col(i): cr.coef[:, LIP_DIM:],
                 self._slack_col(i): -np.full((n_groups, 1), 1.0 / self.slack_unit)},
                np.full(n_groups, -np.inf), np.zeros(n_groups)))
        self._rows_slack = rows.add({self._slack_col(0): np.eye(self.n)}, np.zeros(self.n),
                                    np.full(self.n, np.inf))

    def _hessian(self) -> sp.csc_matrix:
        n = self.n
        blocks = [self.lip_q] * n + [self.lip_terminal, self.lip_r * np.eye(n)]
        if self.proposed:
            blocks.append(self.config.slack_weight_quadratic / self.slack_unit ** 2 * np.eye(n))
        # OSQP minimises 1/2 z^T P z + q^T z: P is twice the cost Hessian (upper triangle).
        return sp.triu(2.0 * sp.block_diag(blocks, format='csc'), format='csc')

    def _gradient(self, centre: float) -> np.ndarray:
        """Linear cost term: CoM x and CoP track the support centre c."""
        n = self.n
        q = np.zeros(self.n_variables)
        ref = self.lip_basis_inv @ np.array([centre, 0.0])
        for i in range(n + 1):
            weight = self.lip_terminal if i == n else self.lip_q
            q[self._s_col(i):self._s_col(i) + LIP_DIM] = -2.0 * weight @ ref
        q[self._u_col(0):self._u_col(0) + n] = -2.0 * self.lip_r * centre
        if self.proposed:
            # One unit of the slack variable is 1 / slack_unit of the weight (see _task_model).
            q[self._slack_col(0):self._slack_col(0) + n] = self.config.slack_weight_linear / self.slack_unit
        return q

    # ---- solve --------------------------------------------------------------------------

    def solve(self, x_lip0, x_task0=None, support_centre_x: float = 0.0) -> MpcPlan:
        """Plan from the template state x_lip0 and the measured task state x_task0.

        x_lip0: full template state [x, z, k, l_x, l_z] (or just [x, l_x]). x_task0: the
        measured [x, z, k, l_x, l_z], required by "proposed", ignored by "standard".
        Always returns a plan: unless OSQP reports "solved" the plan is the previous one
        shifted by a knot (or the LIP LQR) re-propagated from the given states, converged=False.
        """
        start = time.perf_counter()
        s0 = self._lip_start(x_lip0)
        e0 = self._initial_error(s0, x_task0)
        update = {}
        if self._centre != support_centre_x:
            self._centre = float(support_centre_x)
            self._q = self._gradient(self._centre)
            update['q'] = self._q
        self._l[self._rows_s0] = s0
        self._u[self._rows_s0] = s0
        if self.proposed:
            upper, floor = self.contact_rows.bounds(e0)
            for i, rows in enumerate(self._rows_contact):
                self._u[rows] = upper[i]
            self._l[self._rows_slack] = floor * self.slack_unit
        self._solver.update(l=self._l, u=self._u, **update)
        result = self._solver.solve(raise_error=False)
        status = str(result.info.status)
        usable = result.info.status_val == osqp.SolverStatus.OSQP_SOLVED
        if usable:
            z = np.array(result.x)
            s = z[:LIP_DIM * (self.n + 1)].reshape(self.n + 1, LIP_DIM)
            u = z[self._u_col(0):self._u_col(0) + self.n].copy()
            heel, toe = self.sole_bounds
            # The template CoP bounds are hard: a "solved" answer outside them is not one.
            if np.all(np.isfinite(z)) and np.all((u >= heel - SOLE_TOLERANCE)
                                                 & (u <= toe + SOLE_TOLERANCE)):
                plan = self._make_plan(s, u, e0, status, result.info.iter, True)
            else:
                usable = False
                status = f'{status} (CoP outside the sole)'
        if not usable:
            plan = self._fallback_plan(s0, e0, status, result.info.iter)
        plan.solve_time_ms = 1e3 * (time.perf_counter() - start)
        self._previous = plan
        return plan

    def reset(self):
        """Forget the previous plan and every solver state (e.g. after a simulation reset): the
        next solve is that of a freshly built MPC."""
        self._previous = None
        self._setup_solver()

    def _lip_start(self, x_lip0) -> np.ndarray:
        x = np.asarray(x_lip0, dtype=float).reshape(-1)
        if x.size == STATE_DIM:
            x = x[[IX, ILX]]
        elif x.size != LIP_DIM:
            raise ValueError(f'x_lip0 must have 5 (or 2) entries, got {x.size}')
        return self.lip_basis_inv @ x

    def _initial_error(self, s0: np.ndarray, x_task0) -> np.ndarray | None:
        if not self.proposed:
            return None
        if x_task0 is None:
            raise ValueError('the proposed framework needs the measured task state x_task0')
        x_task = np.asarray(x_task0, dtype=float).reshape(STATE_DIM)
        return x_task - (self.lip_embed @ s0 + self.lip_offset)

    # ---- plans --------------------------------------------------------------------------

    def task_prediction(self, s: np.ndarray, u: np.ndarray, e0: np.ndarray):
        """(x_task (N+1, 5), u_task (N, 3)) predicted for template variables s, u (scaled)."""
        d = self.design
        x_lip = s @ self.lip_embed.T + self.lip_offset
        errors = self.error_maps @ e0
        x_task = x_lip + errors
        u_task = (u[:, None] @ d.R.T + x_lip[:-1] @ d.Q.T + errors[:-1] @ d.K.T)
        return x_task, u_task

    def _make_plan(self, s, u, e0, status, iters, ok) -> MpcPlan:
        lip = s @ self.lip_basis.T
        if self.proposed:
            task, inputs = self.task_prediction(s, u, e0)
            slack = self.contact_violation(task[:-1], inputs)
        else:
            task = np.zeros((0, STATE_DIM))
            inputs = np.zeros((0, TASK_INPUT_DIM))
            slack = np.zeros(self.n)
        max_slack = float(np.max(slack))
        return MpcPlan(framework=self.config.framework, t=self.knot_times.copy(),
                       lip_x=lip[:, 0].copy(), lip_l_x=lip[:, 1].copy(), u_lip=u,
                       task_states=task, task_inputs=inputs, contact_slack=slack,
                       status=status, iterations=int(iters), solve_time_ms=0.0, converged=ok,
                       slack_active=max_slack > self.config.slack_tolerance,
                       max_slack=max_slack, com_height=self.template.com_height)

    def contact_violation(self, x_task: np.ndarray, u_task: np.ndarray) -> np.ndarray:
        """Largest violation (N) of the linear CWC rows at each knot, >= 0."""
        z = np.hstack([np.atleast_2d(x_task), np.atleast_2d(u_task)])
        excess = (z @ self.cwc_g.T - self.cwc_h[None, :]) * self.contact.total_weight
        return np.maximum(np.max(excess, axis=1), 0.0)

    def _fallback_plan(self, s0, e0, status: str, iters: int) -> MpcPlan:
        """Previous CoP sequence shifted by one knot (or the LIP LQR), re-propagated exactly."""
        n = self.n
        heel, toe = self.sole_bounds
        centre = self._centre or 0.0
        ref = self.lip_basis_inv @ np.array([centre, 0.0])
        shifted = None
        if self._previous is not None:
            shifted = np.concatenate([self._previous.u_lip[1:], self._previous.u_lip[-1:]])
        s = np.zeros((n + 1, LIP_DIM))
        s[0] = s0
        u = np.zeros(n)
        for i in range(n):
            if shifted is not None:
                ui = shifted[i]
            else:
                ui = centre - float((self.lip_lqr @ (s[i] - ref))[0])
            u[i] = float(np.clip(ui, heel, toe))
            s[i + 1] = self.lip_ad @ s[i] + self.lip_bd[:, 0] * u[i]
        return self._make_plan(s, u, e0, status, iters, False)

    # ---- introspection (tests, tools) ---------------------------------------------------

    def qp_data(self):
        """(P, q, A, l, u) of the QP as last sent to OSQP, in scaled variables."""
        return self._p, self._q.copy(), self._a, self._l.copy(), self._u.copy()

    def lip_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(Ad, Bd) of the template's [x, l_x] in physical units (exact ZOH over dt)."""
        b, b_inv = self.lip_basis, self.lip_basis_inv
        return b @ self.lip_ad @ b_inv, b @ self.lip_bd


def _require_exact_matching(d: InterfaceDesign):
    """The substitution x_task = x_lip + e needs P = I and gamma = 0 (exact matching)."""
    size = max(1.0, float(np.max(np.abs(d.A2))), float(np.max(np.abs(d.B2))))
    residuals = {
        'P = I': np.max(np.abs(d.P - np.eye(STATE_DIM))),
        'P A2 = A1 P + B1 Q': np.max(np.abs(d.P @ d.A2 - d.A1 @ d.P - d.B1 @ d.Q)),
        'B1 R = P B2': np.max(np.abs(d.B1 @ d.R - d.P @ d.B2)),
    }
    bad = {k: v for k, v in residuals.items() if v > MATCHING_TOL * size}
    if bad:
        raise ValueError(f'the proposed MPC needs an exactly matched design; residuals: {bad}')


def _group_rows(coef: np.ndarray, bound_const: np.ndarray, bound_gain: np.ndarray) -> _ContactRows:
    """Merge rows with identical coefficients; set apart rows without decision variables."""
    scale = max(1.0, float(np.max(np.abs(coef))))
    keys = np.round(coef / scale, 12)
    constant = np.flatnonzero(np.all(keys == 0.0, axis=1))
    groups, patterns = [], []
    for r in np.flatnonzero(~np.all(keys == 0.0, axis=1)):
        for g, pattern in enumerate(patterns):
            if np.array_equal(pattern, keys[r]):
                groups[g].append(r)
                break
        else:
            patterns.append(keys[r])
            groups.append([r])
    return _ContactRows(coef=np.array([coef[g[0]] for g in groups]),
                        groups=tuple(np.array(g) for g in groups), constant=constant,
                        bound_const=bound_const, bound_gain=bound_gain)


def template_start(framework: str, template: LipTemplate, x_task: np.ndarray,
                   previous: MpcPlan | None, elapsed: float, offset_x: float) -> np.ndarray:
    """x_lip(0) of the next solve. Without a previous plan (start-up, reset) the template starts
    at the measured CoM state, `offset_x` away. Then the proposed framework's template, a
    virtual system, runs on from the previous plan (`elapsed` s after its start); the standard
    MPC closes its loop by re-planning from the measured CoM state every time."""
    if previous is None:
        return lip_state(x_task[IX] + offset_x, x_task[ILX], template.com_height)
    if framework == 'standard':
        return lip_state(x_task[IX], x_task[ILX], template.com_height)
    return previous.template_at(template, elapsed)[0]
