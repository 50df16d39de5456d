"""Contact constraints of the flat foot: the contact wrench cone (CWC) and its linear versions.

This module is the single definition of the contact constraints; the template MPC and the
whole-body QP both take their rows from here.

Frames and mass bookkeeping (planar, x forward, z up, moments about +y):
- O is the foot frame origin on the ground; the sole spans [x_heel, x_toe] along x from O.
- p = (p_x, p_z) is the CoM of the MOVING bodies (link2..link5, mass `moving_mass`) relative
  to O; l, k are their linear momentum and centroidal angular momentum. In the fixed-foot model
  O is the world origin, so the task state's [x, z] is p.
- The foot and the knob (mass `fixed_mass`, CoM at `fixed_com_x` from O) are welded to the
  ground while the foot is flat: they carry no momentum but their weight loads the ground.
Newton-Euler for the whole robot then gives the contact wrench at O exactly:
    f   = l_dot - (moving_mass + fixed_mass) g_vec            (g_vec = (0, -g))
    n_O = k_dot + p_z l_x_dot - p_x (l_z_dot + moving_mass g) - fixed_mass g fixed_com_x
and the centre of pressure is x_cop = -n_O / f_z.
The CWC asks f_z >= f_min, |f_x| <= mu f_z and x_heel <= x_cop <= x_toe.

The CoP rows are bilinear in (p, l_dot). On z = [x_task (5); u_task (3)] two linear inner
approximations are offered, both valid inside the box |l_x_dot| <= ldot_max,
|l_z_dot| <= lzdot_max (the box rows are part of G z <= h):
- "vertex" (as on the poster): the l_dot inside p x l_dot is replaced by each of the 4 box
  vertices, and the row is required at all of them;
- "tight": p_z = h + delta, the dominant term h l_x_dot is kept exactly (it is linear) and
  only delta * l_x_dot and p_x * l_z_dot are replaced by the box vertices.
Why both are inner approximations: take the row as an affine function of a *copy* c of l_dot in
the robustified terms (the other occurrences of l_dot stay as they are). If the row holds at the
4 vertices of the box it holds at every convex combination of them, hence at c = l_dot, which
is in the box. This needs no bound on delta or p_x: the argument holds for any value of them, so
none is added. (Bounds would be needed for McCormick envelopes, which are not used.)
"tight" is much larger than "vertex" but not a superset of it: with p_z < h and l_x_dot at
the edge of the box, vertex can admit a point that tight does not (the tests measure both).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from itertools import product

import numpy as np

from .template import IX, IZ, STATE_DIM, TASK_INPUT_DIM

# Column of each quantity in z = [x_task (5); u_task (3)].
Z_DIM = STATE_DIM + TASK_INPUT_DIM
ZX, ZZ = IX, IZ
ZKDOT, ZLXDOT, ZLZDOT = STATE_DIM + np.arange(TASK_INPUT_DIM)
CWC_METHODS = ('tight', 'vertex')
# Row names of wrench_rows, in order.
WRENCH_ROW_NAMES = ('f_min', 'friction_fwd', 'friction_back', 'cop_toe', 'cop_heel')


@dataclass(frozen=True)
class ContactParams:
    """Contact model of the flat foot. Masses in kg, lengths in m relative to O, forces in N."""

    mu: float
    x_heel: float
    x_toe: float
    f_min: float
    ldot_max: float
    moving_mass: float
    fixed_mass: float
    fixed_com_x: float = 0.0
    g: float = 9.81
    # Box on l_z_dot used by the linear versions; None means the same as ldot_max.
    lzdot_max: float | None = None

    def __post_init__(self):
        if not self.x_heel < self.x_toe:
            raise ValueError(f'sole needs x_heel < x_toe, got {self.x_heel}, {self.x_toe}')
        if self.mu <= 0.0 or self.ldot_max <= 0.0 or self.moving_mass <= 0.0:
            raise ValueError(f'mu, ldot_max and moving_mass must be positive: {self}')
        if self.fixed_mass < 0.0 or self.f_min < 0.0:
            raise ValueError(f'fixed_mass and f_min must be nonnegative: {self}')

    @property
    def total_mass(self) -> float:
        return self.moving_mass + self.fixed_mass

    @property
    def total_weight(self) -> float:
        return self.total_mass * self.g

    @property
    def lz_box(self) -> float:
        return self.ldot_max if self.lzdot_max is None else self.lzdot_max

    @property
    def sole_centre(self) -> float:
        return 0.5 * (self.x_heel + self.x_toe)

    @property
    def half_length(self) -> float:
        return 0.5 * (self.x_toe - self.x_heel)

    @cached_property
    def _wrench_rows(self) -> tuple[np.ndarray, np.ndarray]:
        # Built once per contact (the control steps ask for them every period), read-only
        # since every caller shares them.
        rows = _build_wrench_rows(self)
        for array in rows:
            array.setflags(write=False)
        return rows


def default_contact_params(moving_mass: float, fixed_mass: float, x_heel: float, x_toe: float,
                           mu: float, fixed_com_x: float = 0.0,
                           g: float = 9.81) -> ContactParams:
    """Contact parameters with the project's choice of f_min and momentum-rate box.

    f_min: a tenth of the weight keeps the foot clearly loaded. ldot_max: the friction limit
    mu * weight (a larger l_x_dot can never be used, and a larger box only loosens nothing but
    makes the robustified terms of the linear versions bigger).
    """
    weight = (moving_mass + fixed_mass) * g
    return ContactParams(mu=mu, x_heel=x_heel, x_toe=x_toe, f_min=0.1 * weight,
                         ldot_max=mu * weight, moving_mass=moving_mass, fixed_mass=fixed_mass,
                         fixed_com_x=fixed_com_x, g=g)


def contact_wrench(p, ldot, kdot, params: ContactParams) -> tuple:
    """(f_x, f_z, n_O): the ground's wrench on the foot at O, exact Newton-Euler (see module).
    Plain arithmetic, so that symbolic arguments work too (asim_experiments.recovery_bound)."""
    px, pz = p[0], p[1]
    lxd, lzd = ldot[0], ldot[1]
    f_x = lxd
    f_z = lzd + params.total_weight
    n_o = (kdot + pz * lxd - px * (lzd + params.moving_mass * params.g)
           - params.fixed_mass * params.g * params.fixed_com_x)
    return f_x, f_z, n_o


def centre_of_pressure(wrench) -> float:
    """x_cop = -n_O / f_z (relative to O); nan without vertical load."""
    f_z, n_o = float(wrench[1]), float(wrench[2])
    return -n_o / f_z if f_z > 0.0 else float('nan')


def wrench_rows(params: ContactParams) -> tuple[np.ndarray, np.ndarray]:
    """(A_w, b_w) with A_w @ [f_x, f_z, n_O] <= b_w: the CWC of the flat foot (read-only arrays).

    Rows (WRENCH_ROW_NAMES): f_z >= f_min; f_x <= mu f_z; -f_x <= mu f_z;
    CoP <= x_toe as -n_O - x_toe f_z <= 0; CoP >= x_heel as n_O + x_heel f_z <= 0
    (the last two are the CoP bounds multiplied by f_z > 0).
    """
    return params._wrench_rows


def _build_wrench_rows(params: ContactParams) -> tuple[np.ndarray, np.ndarray]:
    mu = params.mu
    a_w = np.array([
        [0.0, -1.0, 0.0],
        [1.0, -mu, 0.0],
        [-1.0, -mu, 0.0],
        [0.0, -params.x_toe, -1.0],
        [0.0, params.x_heel, 1.0],
    ])
    b_w = np.array([-params.f_min, 0.0, 0.0, 0.0, 0.0])
    return a_w, b_w


def exact_cwc_margin(p, ldot, kdot: float, params: ContactParams) -> np.ndarray:
    """b_w - A_w w for the exact wrench: every entry >= 0 iff the CWC holds (N and N*m)."""
    a_w, b_w = wrench_rows(params)
    return b_w - a_w @ np.array(contact_wrench(p, ldot, kdot, params))


def satisfies_exact_cwc(p, ldot, kdot: float, params: ContactParams, tol: float = 1e-9) -> bool:
    """True when the exact (bilinear) contact wrench lies in the CWC."""
    return bool(np.all(exact_cwc_margin(p, ldot, kdot, params) >= -tol))


def momentum_rate_rows(p, params: ContactParams) -> tuple[np.ndarray, np.ndarray]:
    """(A_u, b_u) with A_u @ u_task <= b_u the EXACT CWC for a known CoM p (relative to O).

    With p fixed the wrench is affine in u_task = [k_dot, l_x_dot, l_z_dot], so the bilinear
    terms disappear: this is the form a whole-body QP uses on the measured state.
    """
    px, pz = float(p[0]), float(p[1])
    # w = J u + w0, from contact_wrench.
    jac = np.array([[0.0, 1.0, 0.0],
                    [0.0, 0.0, 1.0],
                    [1.0, pz, -px]])
    w0 = np.array([0.0, params.total_weight,
                   -px * params.moving_mass * params.g
                   - params.fixed_mass * params.g * params.fixed_com_x])
    a_w, b_w = wrench_rows(params)
    return a_w @ jac, b_w - a_w @ w0


def _box_vertices(params: ContactParams) -> list[tuple[float, float]]:
    signs = product((1.0, -1.0), repeat=2)
    return [(sx * params.ldot_max, sz * params.lz_box) for sx, sz in signs]


def _linear_force_rows(params: ContactParams) -> tuple[np.ndarray, np.ndarray]:
    # f_x = l_x_dot and f_z = l_z_dot + weight are linear in u_task: the first three CWC rows
    # and the box are exact linear constraints on z.
    mu, weight = params.mu, params.total_weight
    rows, rhs = [], []

    def row(coeffs: dict, bound: float):
        r = np.zeros(Z_DIM)
        for col, val in coeffs.items():
            r[col] = val
        rows.append(r)
        rhs.append(bound)

    row({ZLZDOT: -1.0}, weight - params.f_min)                     # f_z >= f_min
    row({ZLXDOT: 1.0, ZLZDOT: -mu}, mu * weight)                   # f_x <= mu f_z
    row({ZLXDOT: -1.0, ZLZDOT: -mu}, mu * weight)                  # -f_x <= mu f_z
    row({ZLXDOT: 1.0}, params.ldot_max)                            # box on l_x_dot
    row({ZLXDOT: -1.0}, params.ldot_max)
    row({ZLZDOT: 1.0}, params.lz_box)                              # box on l_z_dot
    row({ZLZDOT: -1.0}, params.lz_box)
    return np.array(rows), np.array(rhs)


def _cop_rows(params: ContactParams, vertex: tuple[float, float], method: str,
              com_height: float) -> tuple[np.ndarray, np.ndarray]:
    """Toe and heel rows, linear in z, for one vertex c = (c_x, c_z) of the l_dot box.

    With s = -1 for the toe row and +1 for the heel row, the exact row reads
        s * (k_dot + p_z l_x_dot - p_x l_z_dot - p_x m g - m_f g x_f) + s_bound * f_z <= 0,
    where s_bound f_z = -x_toe f_z (toe) or x_heel f_z (heel), f_z = l_z_dot + weight.
    """
    m_g = params.moving_mass * params.g
    fixed_moment = params.fixed_mass * params.g * params.fixed_com_x
    weight = params.total_weight
    c_x, c_z = vertex
    rows, rhs = [], []
    for sign, sole_coef in ((-1.0, -params.x_toe), (1.0, params.x_heel)):
        r = np.zeros(Z_DIM)
        const = 0.0
        r[ZKDOT] += sign
        if method == 'vertex':
            # p_z c_x - p_x c_z: the whole bilinear term uses the vertex.
            r[ZZ] += sign * c_x
            r[ZX] += -sign * c_z
        else:
            # h l_x_dot exact, (p_z - h) c_x and p_x c_z robustified.
            r[ZLXDOT] += sign * com_height
            r[ZZ] += sign * c_x
            const += -sign * com_height * c_x
            r[ZX] += -sign * c_z
        r[ZX] += -sign * m_g
        const += -sign * fixed_moment
        r[ZLZDOT] += sole_coef
        const += sole_coef * weight
        rows.append(r)
        rhs.append(-const)
    return np.array(rows), np.array(rhs)


def linear_cwc(params: ContactParams, method: str,
               com_height: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(G, h) with G z <= h an inner approximation of the CWC, z = [x_task; u_task].

    Includes the momentum-rate box. `com_height` (the template's h) is needed by "tight".
    Rows: 7 linear force/box rows, then (toe, heel) for each of the 4 box vertices.
    """
    if method not in CWC_METHODS:
        raise ValueError(f'unknown CWC method {method!r}, expected one of {CWC_METHODS}')
    if method == 'tight' and com_height is None:
        raise ValueError('the "tight" CWC needs com_height (the template height h)')
    g_force, h_force = _linear_force_rows(params)
    g_rows, h_rows = [g_force], [h_force]
    height = 0.0 if com_height is None else float(com_height)
    for vertex in _box_vertices(params):
        g_v, h_v = _cop_rows(params, vertex, method, height)
        g_rows.append(g_v)
        h_rows.append(h_v)
    return np.vstack(g_rows), np.concatenate(h_rows)


def linear_cwc_margin(z, params: ContactParams, method: str,
                      com_height: float | None = None) -> np.ndarray:
    """h - G z of the linear version (>= 0 where it admits z)."""
    g_mat, h_vec = linear_cwc(params, method, com_height)
    return h_vec - g_mat @ np.asarray(z, dtype=float)


def stack_z(x_task, u_task) -> np.ndarray:
    """z = [x_task; u_task] as used by linear_cwc."""
    return np.concatenate([np.asarray(x_task, float).reshape(STATE_DIM),
                           np.asarray(u_task, float).reshape(TASK_INPUT_DIM)])


def row_scales(params: ContactParams, g_mat: np.ndarray) -> np.ndarray:
    """Divisor per row that turns N*m rows (CoP) into N, so one slack unit means the same
    force everywhere: CoP rows are divided by the sole half length, force rows are kept."""
    moment_rows = np.abs(g_mat[:, ZKDOT]) > 0.0
    return np.where(moment_rows, params.half_length, 1.0)
