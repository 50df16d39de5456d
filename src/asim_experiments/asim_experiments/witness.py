"""The witness protocol of scripts/recovery_bound.py: for each case and impulse, a recovery
trajectory of the fixed-foot model (asim_experiments.recovery_bound), replayed on the MuJoCo
robot and judged by the sweeps' recovery criteria; the reports. scripts/whole_body_mpc.py shares
its trials' setting, its run over the cases and its finishing controller."""
from __future__ import annotations

import json
import math
import time

ARM_JOINTS = (2, 3)     # joint3, joint4


def arm_turns(plan) -> float:
    q = plan.q[list(ARM_JOINTS)]
    return float(abs(q - q[:, :1]).max() / (2.0 * math.pi))


def finishing_controller(framework: str, sim):
    """A callable stepping `sim` with that framework's controllers (asim_experiments.closed_loop, fresh,
    started on the first call) and returning the ground truth; None for 'hold'."""
    if framework == 'hold':
        return None
    from asim_experiments.closed_loop import ClosedLoop

    loop = ClosedLoop(framework)
    loop.sim = sim
    return loop.step


def trial_setting(max_tilt):
    """What a series of trials on the MuJoCo robot shares: (the sim node's SimConfig, the robot's
    contact parameters, the sweeps' RecoveryCriteria with max_tilt (deg, or None), a
    BalancerSim, the wbc's parameters)."""
    from asim_interface.robot_models import template_and_contact
    from asim_sim.balance import RecoveryCriteria
    from asim_ros.config import yaml_parameters
    from asim_sim.simulation import BalancerSim, SimConfig

    sim_p, wbc_p = yaml_parameters('sim'), yaml_parameters('wbc')
    config = SimConfig.from_parameters(sim_p)
    _, contact = template_and_contact(mu=config.friction)
    criteria = RecoveryCriteria(max_foot_tilt_deg=max_tilt)
    return config, contact, criteria, BalancerSim(config), wbc_p


def run_over_cases(args, run_case, write_outputs, name: str) -> int:
    """A script's run over its cases (push_sweep.cases_from): 2 when the simulation refuses one of
    them (its reason on stderr), else run_case(case, args, log) for each with a timed log, then
    write_outputs(rows, args) writes OUT/name.md and OUT/name.json; the table is printed. The
    exit code."""
    import sys

    from asim_experiments.push_sweep import case_error, cases_from
    from asim_ros.config import yaml_parameters
    from asim_sim.simulation import BalancerSim, SimConfig

    cases = cases_from(args)
    reason = case_error(BalancerSim(SimConfig.from_parameters(yaml_parameters('sim'))), cases)
    if reason:
        print(f'{name}.py: error: {reason}', file=sys.stderr)
        return 2
    started = time.monotonic()

    def log(msg):
        print(f'[{time.monotonic() - started:6.0f} s] {msg}', flush=True)

    rows = [run_case(c, args, log) for c in cases]
    write_outputs(rows, args)
    print((args.out / f'{name}.md').read_text())
    print(f'wrote {args.out / f"{name}.json"}, {args.out / f"{name}.md"} in {time.monotonic() - started:.0f} s')
    return 0


def run_case(case: dict, args, log) -> dict:
    from asim_description.robot import mirrored_point
    from asim_experiments.recovery_bound import AnchorModel, Push, plan_recovery, replay

    config, contact, criteria, sim, wbc_p = trial_setting(args.max_tilt)
    sign = 1.0 if case['direction'] == '+x' else -1.0
    trials, guess, best = [], None, None
    # With --mirror the plans are those of the mirror-image push (the other direction, on the
    # image of the point: the other arm for an arm), replayed as their mirror images: IPOPT's
    # local optima differ between the two, the robot's motions do not (robot.MIRROR_JOINTS).
    body, point, planned_sign = case['body'], tuple(case['point']), sign
    if args.mirror:
        (body, point), planned_sign = mirrored_point(body, point), -sign
    # The symbols depend on the push point only (the force is an argument): built once per case.
    anchor = AnchorModel(Push(body, point, 0.0, case['duration']), contact)
    anchor.check()
    limits = dict(torque_limit=config.torque_limit, rest_offset=criteria.max_com_offset,
                  min_com_height=config.thresholds.min_com_height_ratio * sim.nominal_com_z,
                  dt=args.dt, horizon=args.horizon, reaction_delay=args.reaction_delay,
                  cop_margin=args.cop_margin, friction_scale=args.friction_scale)
    for impulse in sorted(args.impulses):
        push = Push(case['body'], tuple(case['point']), sign * impulse / case['duration'], case['duration'])
        planned_push = Push(body, point, planned_sign * impulse / case['duration'], case['duration'])
        started = time.monotonic()
        plan = plan_recovery(anchor, planned_push, contact, config.initial_posture, guess=guess, **limits)
        if plan is None and guess is not None:
            plan = plan_recovery(anchor, planned_push, contact, config.initial_posture, **limits)
        trial = dict(impulse=impulse, planned=plan is not None, recovered=False, why='no trajectory found',
                     max_tilt_deg=None, arm_turns=None)
        if plan is not None:
            guess = plan
            if args.mirror:
                plan = plan.mirrored()
            ok, why, tilt = replay(plan, push, sim, criteria, wbc_p['posture_kp'], wbc_p['posture_kd'],
                                   anchor, contact.sole_centre, finishing_controller(args.finish, sim))
            trial.update(recovered=ok, why=why, max_tilt_deg=round(tilt, 3), arm_turns=round(arm_turns(plan), 2))
            if ok:
                best = impulse
        if plan is None:
            outcome = trial['why']
        else:
            outcome = (f'replayed: {trial["why"]} (tilt {trial["max_tilt_deg"]:.2f} deg, '
                       f'arms {trial["arm_turns"]:.2f} turns)')
        log(f'{case["body"]} {case["direction"]} {impulse:5.2f} N*s: {outcome} [{time.monotonic() - started:.0f} s]')
        trials.append(trial)
    return dict(case, trials=trials, max_witnessed_impulse=best)


def write_outputs(rows, args) -> None:
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'recovery_bound.json').write_text(json.dumps(
        dict(cases=rows, dt=args.dt, horizon=args.horizon, reaction_delay=args.reaction_delay,
             finish=args.finish, max_foot_tilt_deg=args.max_tilt,
             cop_margin=args.cop_margin, friction_scale=args.friction_scale, mirror=args.mirror), indent=1) + '\n')
    lines = ['| body | point | direction | duration (s) | ' + ' | '.join(f'{j:g} N·s' for j in sorted(args.impulses))
             + ' | largest witnessed (N·s) |',
             '|---|---|---|---|' + '---|' * len(args.impulses) + '---|']
    for r in rows:
        cells = []
        for t in r['trials']:
            if not t['planned']:
                cells.append('no trajectory')
            else:
                cells.append(f'{"recovered" if t["recovered"] else "failed"} ({t["max_tilt_deg"]:.2f}°, '
                             f'{t["arm_turns"]:.1f} turns)')
        best = r['max_witnessed_impulse']
        lines.append(f'| {r["body"]} | {tuple(r["point"])} | {r["direction"]} | {r["duration"]} | '
                     + ' | '.join(cells) + f' | {"none" if best is None else f"{best:g}"} |')
    flat = '' if args.max_tilt is None else f', the sole never tilted more than {args.max_tilt}°'
    finish = ('the last posture held' if args.finish == 'hold'
              else f'then the {args.finish} framework\'s controllers')
    if args.mirror:
        finish = 'as the mirror image of the plan for the opposite push, ' + finish
    lines += ['', f'Trajectory of the fixed-foot model (knots {args.dt} s, standing torque for the first '
              f'{args.reaction_delay} s of the push, rest {args.horizon} s after its start, the sole shortened by '
              f'{args.cop_margin:g} m at heel and toe and {args.friction_scale:g} of the friction coefficient) replayed on the '
              f'MuJoCo robot, {finish}; recovered = not fallen{flat} and back at rest '
              f'4 s after the push, as in push_sweep.py. In brackets: the largest sole tilt in the replay '
              f'and the largest arm-joint excursion of the trajectory in turns.']
    (args.out / 'recovery_bound.md').write_text('\n'.join(lines) + '\n')
