"""A whole-body MPC of the anchor that sees only the state: how far do the witnesses' motions
get without knowing the push?

The witnesses of recovery_bound.py know the push's force and end 20 ms after it starts. This
controller knows nothing of it. Every `replan_period` it plans the fixed-foot model's motion over
`horizon` from the measured joint state, with the witnesses' transcription, torque limit and
contact cone (recovery_bound.transcribe) and no push in the model, and plays it as the witnesses'
replay does (the plan's torque plus a joint PD towards its path). Each plan ends softly at rest:
the joint velocities and the CoM's offset from the sole centre at the horizon are priced, not
imposed, so a state that no plan brings to rest within the horizon still gets the best one.
After `handover` s the standing controller takes over, as after a witness's plan.

The robot waits for each solve (a median of 0.2-0.5 s of IPOPT here, against a 20 ms
replanning period), so this measures what such a controller does with unlimited computing, not
a controller that runs at 1 kHz here. Like a missing witness, a push it does not recover proves
nothing about every whole-body MPC: IPOPT is local and its costs are one choice
(results/push_recovery.md lists the ones tried).
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass

import numpy as np

from .recovery_bound import AnchorModel, Push, RecoveryPlan, planning_contact, start_trial, transcribe

# Prices of the soft rest at the horizon, against the running cost (recovery_bound.transcribe:
# squared torque per limit squared, per s): per (rad/s)^2 of joint velocity and per m^2 of CoM
# offset from the sole centre.
TERMINAL_VELOCITY_WEIGHT = 10.0
TERMINAL_COM_WEIGHT = 1.0e5


@dataclass(frozen=True)
class MpcSettings:
    """horizon, dt, replan_period, handover in s; the contact cone's margins (m of sole at heel
    and toe, the share of mu kept; recovery_bound.planning_contact); IPOPT's iteration budget per
    solve. The defaults are the ones measured in results/push_recovery.md: smaller margins than
    the witnesses' (0.05 m, 0.9), which lost on the trunk there."""
    horizon: float = 1.0
    dt: float = 0.02
    replan_period: float = 0.02
    handover: float = 2.5
    cop_margin: float = 0.03
    friction_scale: float = 0.95
    max_iter: int = 300

    def __post_init__(self):
        if not 0.0 < self.dt <= self.replan_period < self.horizon:
            raise ValueError(f'need 0 < dt <= replan_period < horizon, got dt {self.dt}, '
                             f'replan_period {self.replan_period}, horizon {self.horizon}')
        if not (self.handover >= 0.0 and self.max_iter > 0 and 0.0 <= self.cop_margin < 0.1
                and 0.0 < self.friction_scale <= 1.0):
            raise ValueError(f'need handover >= 0, max_iter > 0, cop_margin in [0, 0.1) and friction_scale '
                             f'in (0, 1], got {self.handover}, {self.max_iter}, {self.cop_margin}, '
                             f'{self.friction_scale}')


class WholeBodyMPC:
    """One NLP over the horizon, built once; solve(q, v, t) plans from a state measured t s after
    the push started, warm-started from the last plan shifted by the time since it was made.

    push_delay: None (the push is not known: the measured state is all the MPC has), or the s
    after its start from which the push of the trial (reset(push); its point must be the
    anchor's) is known, as the witnesses know it: from then on the plans hold its force on the
    knots before its end. push_hold (with push_delay): the plans do not know the end; see
    planned_forces."""

    def __init__(self, anchor: AnchorModel, contact, *, torque_limit: float, min_com_height: float,
                 settings: MpcSettings = MpcSettings(), push_delay: float | None = None,
                 push_hold: float | None = None):
        import casadi as ca

        if push_hold is not None and (push_delay is None or not push_hold > 0.0):
            raise ValueError(f'push_hold needs a push_delay and must be positive, got {push_hold}')
        self.anchor, self.settings = anchor, settings
        self.push_delay, self.push_hold, self._push = push_delay, push_hold, None
        self.n = n = int(round(settings.horizon / settings.dt))
        opti = ca.Opti()
        self._q0, self._v0 = opti.parameter(anchor.nv), opti.parameter(anchor.nv)
        # Without a known push the force is the number 0, not a parameter: the NLP then holds no
        # push terms at all.
        self._force = opti.parameter(n) if push_delay is not None else None
        forces = [self._force[k] for k in range(n)] if push_delay is not None else [0.0] * n
        Q, V, A, taus, cost = transcribe(opti, anchor, self.cone(contact), self._q0, self._v0, n=n,
                                         dt=settings.dt, forces=forces, torque_limit=torque_limit,
                                         min_com_height=min_com_height)
        _, _, com_end = anchor.inverse_dynamics(Q[:, n], V[:, n], ca.DM.zeros(anchor.nv), 0.0)
        cost += (TERMINAL_VELOCITY_WEIGHT * ca.sumsqr(V[:, n])
                 + TERMINAL_COM_WEIGHT * (com_end[0] - contact.sole_centre) ** 2)
        opti.minimize(cost)
        opti.solver('ipopt', {'print_time': False, 'expand': True},
                    {'print_level': 0, 'max_iter': settings.max_iter, 'tol': 1e-5, 'acceptable_tol': 1e-3,
                     'sb': 'yes'})
        self._opti, self._vars, self._tau = opti, (Q, V, A), ca.horzcat(*taus)
        self._last: tuple[RecoveryPlan, float] | None = None

    def cone(self, contact):
        """The contact cone the plans keep to."""
        return planning_contact(contact, self.settings.cop_margin, self.settings.friction_scale)

    def reset(self, push: Push | None = None) -> None:
        """A new trial: forget the last plan (the next solve starts from the measured state held
        still); `push` is the trial's, known from push_delay on (ignored when it is None)."""
        self._last, self._push = None, push

    def solve(self, q, v, t: float) -> tuple[bool, RecoveryPlan]:
        """(converged, plan) from joint positions q and velocities v measured at time t (s). When
        IPOPT does not converge the plan is its last iterate: the caller keeps the previous plan
        if it has one."""
        opti, (Q, V, A) = self._opti, self._vars
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        opti.set_value(self._q0, q)
        opti.set_value(self._v0, v)
        if self._force is not None:
            opti.set_value(self._force, planned_forces(self._push, t, self.n, self.settings.dt,
                                                       self.push_delay, self.push_hold))
        if self._last is None:
            opti.set_initial(Q, np.tile(q[:, None], (1, self.n + 1)))
            opti.set_initial(V, 0.0)
            opti.set_initial(A, 0.0)
        else:
            plan, made = self._last
            s = min(int(round((t - made) / plan.dt)), self.n - 1)
            hold = np.zeros((self.anchor.nv, s))
            opti.set_initial(Q, np.hstack([plan.q[:, s:], np.repeat(plan.q[:, -1:], s, axis=1)]))
            opti.set_initial(V, np.hstack([plan.v[:, s:], hold]))
            opti.set_initial(A, np.hstack([plan.a[:, s:], hold]))
        try:
            value, converged = opti.solve().value, True
        except RuntimeError:
            value, converged = opti.debug.value, False
        nv, n = self.anchor.nv, self.n
        plan = RecoveryPlan(self.settings.dt, np.array(value(Q)).reshape(nv, n + 1),
                            np.array(value(V)).reshape(nv, n + 1), np.array(value(A)).reshape(nv, n),
                            np.array(value(self._tau)).reshape(nv, n))
        if converged or self._last is None:
            self._last = (plan, t)
        return converged, plan


def planned_forces(push: Push | None, t: float, n: int, dt: float, delay: float,
                   hold: float | None = None) -> list[float]:
    """The push force (N, along x) on the n knots of a plan made at t s after the push started.

    hold None: the witnesses' knowledge, the push's force and end from `delay` on. hold S: what a
    push observer gives, the force as it was `delay` s ago, held on the knots of the next S s
    because its end is not known; once the push is over the observer sees it `delay` late."""
    if push is None or t < delay:
        return [0.0] * n
    if hold is None:
        return [push.force_x if t + k * dt < push.duration else 0.0 for k in range(n)]
    # 1e-9: t - delay is off by a rounding error on the knots where the push is seen to end.
    seen = push.force_x if t - delay < push.duration - 1e-9 else 0.0
    return [seen if k * dt < hold else 0.0 for k in range(n)]


@dataclass(frozen=True)
class TrialResult:
    """One trial: recovered and why (the criteria's words), the sole's largest tilt (deg), the
    number of solves, how many did not converge, and their median wall time (s)."""
    recovered: bool
    why: str
    max_tilt_deg: float
    solves: int
    unconverged: int
    solve_s_median: float


def run_trial(mpc: WholeBodyMPC, push: Push, sim, criteria, kp, kd, centre: float, finish) -> TrialResult:
    """The push on the MuJoCo robot from its reset state, the MPC replanning every replan_period
    until handover, then `finish()` (a standing controller stepping sim and returning its ground
    truth); judged by `criteria` as the sweeps' trials are."""
    settings = mpc.settings
    mpc.reset(push)
    steps, period = start_trial(sim, push, criteria), sim.config.control_period
    every = max(1, int(round(settings.replan_period / period)))
    limit = sim.config.torque_limit
    truths, walls, unconverged, plan, made = [], [], 0, None, 0.0
    for step in range(steps):
        t = step * period
        if t < settings.handover:
            q, v = sim.joint_positions(), sim.joint_velocities()
            if step % every == 0:
                began = time.perf_counter()
                converged, new = mpc.solve(q, v, t)
                walls.append(time.perf_counter() - began)
                unconverged += not converged
                if converged or plan is None:
                    plan, made = new, t
            q_ref, v_ref, tau = plan.reference(t - made)
            if tau is None:          # past the plan's horizon: hold its last posture
                tau = plan.tau[:, -1]
            sim.step(np.clip(tau + kp * (q_ref - q) + kd * (v_ref - v), -limit, limit))
            truth = sim.ground_truth()
        else:
            truth = finish()
        truths.append(truth)
        if truth.fallen:
            break
    ok, why = criteria.assess_ground_truth(truths, push.duration, centre, mpc.anchor.mass)
    return TrialResult(ok, why, float(np.degrees(max(abs(g.foot[2]) for g in truths))), len(walls),
                       unconverged, float(np.median(walls)) if walls else 0.0)


# ---- the protocol of scripts/whole_body_mpc.py (its options in `args`) ----

def run_case(case: dict, args, log) -> dict:
    """One case's impulses in ascending order (until the first failure, unless args.all): the
    case with its trials and the largest impulse recovered below the first failure."""
    from .witness import finishing_controller, trial_setting

    config, contact, criteria, sim, wbc_p = trial_setting(args.max_tilt)
    settings = MpcSettings(horizon=args.horizon, dt=args.dt, replan_period=args.replan_period,
                           handover=args.handover, cop_margin=args.cop_margin, friction_scale=args.friction_scale)
    # The model holds no push force (the force argument stays 0): only the body is named.
    anchor = AnchorModel(Push(case['body'], tuple(case['point']), 0.0, case['duration']), contact)
    anchor.check()
    mpc = WholeBodyMPC(anchor, contact, torque_limit=config.torque_limit,
                       min_com_height=config.thresholds.min_com_height_ratio * sim.nominal_com_z,
                       settings=settings, push_delay=args.known_push_after, push_hold=args.push_hold)
    sign = 1.0 if case['direction'] == '+x' else -1.0
    trials, best, failed = [], None, False
    for impulse in sorted(args.impulses):
        if failed and not args.all:
            break
        push = Push(case['body'], tuple(case['point']), sign * impulse / case['duration'], case['duration'])
        started = time.monotonic()
        r = run_trial(mpc, push, sim, criteria, wbc_p['posture_kp'], wbc_p['posture_kd'], contact.sole_centre,
                      finishing_controller('standard', sim))
        trials.append(dict(impulse=impulse, recovered=r.recovered, why=r.why, max_tilt_deg=round(r.max_tilt_deg, 3),
                           solves=r.solves, unconverged=r.unconverged, solve_s_median=round(r.solve_s_median, 3)))
        if r.recovered and not failed:
            best = impulse
        failed = failed or not r.recovered
        log(f'{case["body"]} {case["direction"]} {impulse:5.2f} N*s: {r.why} (tilt {r.max_tilt_deg:.2f} deg, '
            f'{r.unconverged}/{r.solves} solves unconverged, median {r.solve_s_median:.2f} s) '
            f'[{time.monotonic() - started:.0f} s]')
    return dict(case, trials=trials, max_recovered_impulse=best)


def write_outputs(rows, args) -> None:
    """OUT/whole_body_mpc.json and OUT/whole_body_mpc.md."""
    args.out.mkdir(parents=True, exist_ok=True)
    settings = dict(horizon=args.horizon, dt=args.dt, replan_period=args.replan_period, handover=args.handover,
                    cop_margin=args.cop_margin, friction_scale=args.friction_scale,
                    known_push_after=args.known_push_after, push_hold=args.push_hold)
    (args.out / 'whole_body_mpc.json').write_text(json.dumps(
        dict(cases=rows, settings=settings, max_foot_tilt_deg=args.max_tilt), indent=1) + '\n')
    lines = ['| body | point | direction | trials (N·s: outcome, largest sole tilt) | largest recovered (N·s) |',
             '|---|---|---|---|---|']
    for r in rows:
        cells = '; '.join(f'{t["impulse"]:g}: {"recovered" if t["recovered"] else "failed"} '
                          f'({t["max_tilt_deg"]:.2f}°)' for t in r['trials'])
        best = r['max_recovered_impulse']
        lines.append(f'| {r["body"]} | {tuple(r["point"])} | {r["direction"]} | {cells} | '
                     f'{"none" if best is None else f"{best:g}"} |')
    flat = '' if args.max_tilt is None else f', the sole never tilted more than {args.max_tilt}°'
    if args.known_push_after is None:
        known = 'without the push'
    elif args.push_hold is None:
        known = f'that knows the push from {args.known_push_after:g} s after its start'
    else:
        known = (f'that sees the push\'s force {args.known_push_after:g} s late and holds it '
                 f'{args.push_hold:g} s ahead, not knowing its end')
    lines += ['', f'Whole-body MPC of the fixed-foot model {known} (horizon {args.horizon} s, knots '
              f'{args.dt} s, a plan every {args.replan_period} s from the measured joint state, the sole shortened '
              f'by {args.cop_margin} m at heel and toe and {args.friction_scale} of mu, the robot waiting '
              f'for each solve), the standard framework from {args.handover} s after the push start; recovered = '
              f'not fallen{flat} and back at rest 4 s after the push, as in push_sweep.py.']
    (args.out / 'whole_body_mpc.md').write_text('\n'.join(lines) + '\n')
