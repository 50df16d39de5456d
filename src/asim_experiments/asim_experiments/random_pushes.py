"""Seeded random pushes as a benchmark: how many of N pushes each framework recovers.

The pushes (sample_pushes) come from numpy's Generator seeded with the seed (PCG64: the same
seed gives the same pushes on any machine):

- body: uniformly among link2..link5 (DEFAULT_BODIES);
- point: uniformly along the body's local z axis, from its joint (0) to its tip (the link's
  length, asim_description.robot.link_length);
- direction: +x or -x with equal probability;
- duration: uniform in DEFAULT_DURATION_RANGE, 0.05-0.2 s, rounded to the simulator's physics
  step (the simulator applies a push for a whole number of steps, so the impulse is exact);
- impulse: uniform in DEFAULT_IMPULSE_RANGE, 1.0-6.0 N*s: from pushes that both frameworks
  recover to pushes that neither does (their largest recovered pushes, 0.1 s long, lie between
  3 and 5.25 N*s at the top of the trunk and the arm tip; lower on the body the limits are higher).

Each push is one trial of asim_experiments.push_sweep (Trials in the lockstep graph, one graph
per framework in parallel; InProcessTrials with single_process): from rest at the nominal
posture, after /asim/reset, push_sweep.PUSH_DELAY s of simulation time into its episode. Every
trial is run once and judged twice by asim_sim.balance.RecoveryCriteria: by the fall threshold
alone (the sim's fall_max_foot_tilt_deg, 5 deg) and with the sole kept flat (its tilt never
above max_tilt, DEFAULT_MAX_TILT = 0.5 deg). The counts carry 95% Wilson score intervals.

scripts/push_sweep.py --random N is the command line; its --help describes the outputs.
"""
from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DEFAULT_BODIES = ('link2', 'link3', 'link4', 'link5')
DEFAULT_IMPULSE_RANGE = (1.0, 6.0)      # N*s
DEFAULT_DURATION_RANGE = (0.05, 0.2)    # s
DEFAULT_MAX_TILT = 0.5                  # deg, the flat-sole criterion
CRITERIA = ('fall_threshold', 'flat_sole')
Z_95 = 1.959963984540054                # the standard normal's 97.5% quantile


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% with the default z)."""
    if trials <= 0:
        raise ValueError(f'trials must be > 0, got {trials}')
    if not 0 <= successes <= trials:
        raise ValueError(f'successes must be in [0, {trials}], got {successes}')
    p = successes / trials
    z2 = z * z
    centre = (p + z2 / (2 * trials)) / (1 + z2 / trials)
    half = z / (1 + z2 / trials) * math.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials))
    # At 0 and n successes one end is exactly 0 or 1; rounding must not move it.
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == trials else min(1.0, centre + half)
    return lo, hi


def mcnemar_p(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value of paired verdicts: `only_a` pushes recovered by A alone,
    `only_b` by B alone (the binomial test of the discordant pairs at one half)."""
    if only_a < 0 or only_b < 0:
        raise ValueError(f'counts must be >= 0, got {only_a} {only_b}')
    n = only_a + only_b
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(only_a, only_b) + 1)) / 2 ** n
    return min(1.0, 2.0 * tail)


PUSH_KEYS = ('body', 'point', 'direction', 'duration', 'impulse')


def paired_comparison(a: dict, framework_a: str, b: dict, framework_b: str) -> dict:
    """Verdicts of `framework_a` in the random-push result `a` (a random_pushes.json) against
    those of `framework_b` in `b`, push by push: {criterion: {recovered_a, recovered_b, only_a,
    only_b, p}} with the exact McNemar p. The two must hold the same pushes, in order."""
    for result, fw in ((a, framework_a), (b, framework_b)):
        if fw not in result['summary']:
            raise ValueError(f'no framework {fw!r} in a result of {sorted(result["summary"])}')
    pushes_a, pushes_b = a['pushes'], b['pushes']
    if len(pushes_a) != len(pushes_b) or any(
            [p[k] for k in PUSH_KEYS] != [q[k] for k in PUSH_KEYS] for p, q in zip(pushes_a, pushes_b)):
        raise ValueError('the two results do not hold the same pushes (seed, ranges or count differ)')
    out = {}
    for c in CRITERIA:
        va = [p['frameworks'][framework_a]['recovered'][c] for p in pushes_a]
        vb = [q['frameworks'][framework_b]['recovered'][c] for q in pushes_b]
        only_a = sum(x and not y for x, y in zip(va, vb))
        only_b = sum(y and not x for x, y in zip(va, vb))
        out[c] = dict(recovered_a=sum(va), recovered_b=sum(vb), only_a=only_a, only_b=only_b,
                      p=mcnemar_p(only_a, only_b))
    return out


def check_range(name: str, lo: float, hi: float) -> None:
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
        raise ValueError(f'{name} must be finite with 0 < LO <= HI, got {lo} {hi}')


def sample_pushes(n: int, seed: int, lengths: dict, physics_dt: float,
                  impulse_range=DEFAULT_IMPULSE_RANGE, duration_range=DEFAULT_DURATION_RANGE) -> list[dict]:
    """`n` random pushes from `seed`: body among the keys of `lengths` (body -> length along its
    z axis, m), point along it, direction, duration (a whole number of `physics_dt` steps, at
    least one) and impulse; each a dict(body, point, direction, duration, impulse)."""
    if n < 1:
        raise ValueError(f'the number of pushes must be >= 1, got {n}')
    check_range('impulse range', *impulse_range)
    check_range('duration range', *duration_range)
    if not physics_dt > 0.0:
        raise ValueError(f'physics_dt must be > 0, got {physics_dt}')
    bodies = sorted(lengths)
    # Durations on the physics-step grid, within the range.
    fewest = math.ceil(duration_range[0] / physics_dt - 1e-9)
    most = math.floor(duration_range[1] / physics_dt + 1e-9)
    if max(fewest, 1) > most:
        raise ValueError(f'the duration range {duration_range[0]}-{duration_range[1]} s holds no whole '
                         f'number of physics steps ({physics_dt} s)')
    rng = np.random.default_rng(seed)
    pushes = []
    # Push by push, each quantity in a fixed order: the first k of n pushes are the k pushes of
    # the same seed, so a short run previews a long one.
    for _ in range(n):
        b = bodies[int(rng.integers(len(bodies)))]
        along = float(rng.random())
        sign = int(rng.integers(2))
        duration = float(rng.uniform(*duration_range))
        impulse = float(rng.uniform(*impulse_range))
        steps = min(max(int(round(duration / physics_dt)), fewest, 1), most)
        pushes.append(dict(body=b, point=[0.0, 0.0, along * lengths[b]], direction='+x' if sign else '-x',
                           duration=round(steps * physics_dt, 9), impulse=impulse))
    return pushes


def summarise(pushes: list[dict], results: dict) -> dict:
    """{framework: {criterion: {recovered, pushes, rate, ci95}}} of the trials in `results`
    ({framework: [one outcome per push]})."""
    out = {}
    for fw, outcomes in results.items():
        out[fw] = {}
        for c in CRITERIA:
            k = sum(o['recovered'][c] for o in outcomes)
            lo, hi = wilson_interval(k, len(outcomes))
            out[fw][c] = dict(recovered=k, pushes=len(outcomes), rate=k / len(outcomes), ci95=[lo, hi])
    return out


def random_framework(framework: str, pushes: list[dict], settings: dict, domain_id, queue) -> dict:
    """Run in a child process: every push for one framework, on one graph (or without ROS)."""
    from asim_experiments.push_sweep import InProcessTrials, Trials
    from asim_sim.balance import RecoveryCriteria

    criteria = {'fall_threshold': RecoveryCriteria(settle_time=settings['settle']),
                'flat_sole': RecoveryCriteria(settle_time=settings['settle'],
                                              max_foot_tilt_deg=settings['max_tilt'])}
    with tempfile.TemporaryDirectory(prefix=f'asim-random-{framework}-') as tmp:
        make = InProcessTrials if settings['single_process'] else Trials
        # The trial protocol takes the settle time from its criteria; both share it.
        trials = make(framework, Path(tmp), criteria['fall_threshold'], settings['sets'], domain_id)
        try:
            outcomes = []
            for i, push in enumerate(pushes):
                seen = trials.observe(push, push['impulse'])
                verdicts = {c: seen.assess(criteria[c]) for c in CRITERIA}
                outcomes.append(dict(fell=seen.samples.fell, max_tilt_deg=round(seen.samples.max_foot_tilt_deg, 4),
                                     recovered={c: verdicts[c][0] for c in CRITERIA},
                                     why={c: verdicts[c][1] for c in CRITERIA}))
                mark = {True: 'recovered', False: 'FAILED'}
                queue.put(f'{framework:8s} {i + 1:3d}/{len(pushes)} {push["body"]} z {push["point"][2]:.2f} m '
                          f'{push["direction"]} {push["duration"]:.3f} s {push["impulse"]:5.2f} N*s: '
                          f'threshold {mark[verdicts["fall_threshold"][0]]}, flat sole '
                          f'{mark[verdicts["flat_sole"][0]]}, tilt {outcomes[-1]["max_tilt_deg"]:.2f} deg')
            return {framework: outcomes}
        finally:
            trials.close()


def criterion_labels(settings: dict) -> dict:
    return {'fall_threshold': f'fall threshold (sole tilt < {settings["fall_threshold_deg"]:g}°)',
            'flat_sole': f'sole flat (tilt ≤ {settings["max_tilt_deg"]:g}°)'}


def markdown(pushes: list[dict], results: dict, summary: dict, settings: dict) -> str:
    labels = criterion_labels(settings)
    frameworks = list(results)
    lo_i, hi_i = settings['impulse_range']
    lo_d, hi_d = settings['duration_range']
    lines = [f'{settings["pushes"]} random pushes, seed {settings["seed"]}: body uniformly among '
             f'{", ".join(settings["bodies"])}, the point uniformly along its length, +x or −x, duration '
             f'{lo_d:g}–{hi_d:g} s, impulse {lo_i:g}–{hi_i:g} N·s (uniform); each from rest at the nominal '
             f'posture, {settings["push_delay"]:g} s into its episode; '
             + ('single-process trials (`--single-process`: the same controllers without ROS).'
                if settings['single_process'] else 'the lockstep graph.'),
             '',
             '| framework | criterion | recovered | rate | 95% CI (Wilson) |',
             '|---|---|---|---|---|']
    for fw in frameworks:
        for c in CRITERIA:
            s = summary[fw][c]
            lines.append(f'| {fw} | {labels[c]} | {s["recovered"]}/{s["pushes"]} | {s["rate"]:.2f} | '
                         f'{s["ci95"][0]:.2f}–{s["ci95"][1]:.2f} |')
    lines.append('')
    header = ' | '.join(f'{fw}, {short}' for fw in frameworks for short in ('threshold', 'flat sole'))
    lines += [f'| body | pushes | {header} |', '|---|---|' + '---|' * (2 * len(frameworks))]
    for body in settings['bodies']:
        idx = [i for i, p in enumerate(pushes) if p['body'] == body]
        cells = ' | '.join(str(sum(results[fw][i]['recovered'][c] for i in idx))
                           for fw in frameworks for c in CRITERIA)
        lines.append(f'| {body} | {len(idx)} | {cells} |')
    if len(frameworks) == 2:
        a, b = frameworks
        lines.append('')
        for c in CRITERIA:
            only_a = sum(results[a][i]['recovered'][c] and not results[b][i]['recovered'][c] for i in range(len(pushes)))
            only_b = sum(results[b][i]['recovered'][c] and not results[a][i]['recovered'][c] for i in range(len(pushes)))
            lines.append(f'- {labels[c]}: recovered by {a} only {only_a}, by {b} only {only_b}.')
    lines.append('')
    lines.append(f'Recovered = not fallen, back at rest {settings["settle"]:g} s after the push (CoM speed and '
                 f'offset criteria of asim_sim.balance.RecoveryCriteria) and, for the flat sole, the sole never '
                 f'tilted more than {settings["max_tilt_deg"]:g}°; both verdicts from the same trial.')
    if settings['overrides']:
        lines.append('')
        lines.append('Parameters changed from the packages\' YAML: '
                     + ', '.join(f'`{item}`' for item in settings['overrides']) + '.')
    return '\n'.join(lines) + '\n'


def plot(pushes: list[dict], results: dict, summary: dict, settings: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    labels = criterion_labels(settings)
    frameworks = list(results)
    fig, axes = plt.subplots(1, len(frameworks) + 1, figsize=(5.2 * (len(frameworks) + 1), 5.2), squeeze=False)
    impulse = np.array([p['impulse'] for p in pushes])
    height = np.array([p['height'] for p in pushes])
    for ax, fw in zip(axes[0], frameworks):
        flat = np.array([o['recovered']['flat_sole'] for o in results[fw]])
        thresh = np.array([o['recovered']['fall_threshold'] for o in results[fw]])
        for mask, marker, colour, text in ((flat & thresh, 'o', 'tab:green', 'recovered, sole flat'),
                                           (thresh & ~flat, '^', 'tab:orange', 'recovered, sole tilted'),
                                           (~thresh, 'x', 'tab:red', 'failed')):
            ax.scatter(impulse[mask], height[mask], marker=marker, color=colour, s=28, label=f'{text} ({mask.sum()})')
        ax.set_title(fw)
        ax.set_xlim(settings['impulse_range'][0] - 0.1, settings['impulse_range'][1] + 0.1)
        ax.set_ylim(0.0, 1.05 * max(height.max(), 1e-3))
        ax.set_xlabel('impulse (N·s)')
        ax.set_ylabel('push height at the nominal posture (m)')
        ax.grid(alpha=0.3)
        # Below the axes: the failures gather at the top right, where a legend would hide them.
        ax.legend(fontsize=8, loc='upper center', bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    ax = axes[0, -1]
    width = 0.8 / len(frameworks)
    colours = ('tab:blue', 'tab:purple')
    for k, fw in enumerate(frameworks):
        x = np.arange(len(CRITERIA)) + (k - (len(frameworks) - 1) / 2) * width
        rates = [summary[fw][c]['rate'] for c in CRITERIA]
        err = [[r - summary[fw][c]['ci95'][0] for r, c in zip(rates, CRITERIA)],
               [summary[fw][c]['ci95'][1] - r for r, c in zip(rates, CRITERIA)]]
        ax.bar(x, rates, width, yerr=err, capsize=5, color=colours[k % 2], label=fw)
        for xi, c in zip(x, CRITERIA):
            ax.text(xi, 0.02, f'{summary[fw][c]["recovered"]}/{summary[fw][c]["pushes"]}', ha='center', fontsize=8)
    ax.set_xticks(np.arange(len(CRITERIA)), [labels[c] for c in CRITERIA], fontsize=8)
    ax.set_ylim(0, 1)
    ax.set_ylabel('recovered fraction, 95% Wilson interval')
    ax.grid(alpha=0.3, axis='y')
    ax.legend(fontsize=8)
    fig.suptitle(f'{settings["pushes"]} random pushes, seed {settings["seed"]}'
                 + (' (single process)' if settings['single_process'] else ' (lockstep graph)'), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(pushes: list[dict], results: dict, settings: dict, out: Path, json_path: Path | None = None):
    """random_pushes.md, .png and .json (or `json_path`) in `out`; the summary."""
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(pushes, results)
    rows = [dict(push, index=i, frameworks={fw: results[fw][i] for fw in results}) for i, push in enumerate(pushes)]
    json_path = json_path or out / 'random_pushes.json'
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps({'settings': settings, 'summary': summary, 'pushes': rows}, indent=1) + '\n')
    (out / 'random_pushes.md').write_text(markdown(pushes, results, summary, settings))
    plot(pushes, results, summary, settings, out / 'random_pushes.png')
    return summary, json_path


def run(args) -> int:
    """The benchmark of the command line `args` (scripts/push_sweep.py --random N): every push for
    every framework, one worker process per framework, then the reports; the exit status."""
    from asim_description.robot import link_length, load_mujoco
    from asim_experiments.harness import ROOT
    from asim_experiments.push_sweep import PUSH_DELAY, domain_ids, in_parallel, unwind_on_signals
    from asim_ros.config import override_errors, yaml_parameters
    from asim_sim.balance import RecoveryCriteria
    from asim_sim.simulation import BalancerSim, SimConfig

    unwind_on_signals()
    errors = override_errors(args.set, ROOT)
    if errors:
        print('\n'.join(f'push_sweep.py: error: {e}' for e in errors), file=sys.stderr)
        return 2
    settle = RecoveryCriteria().settle_time if args.settle is None else args.settle
    max_tilt = DEFAULT_MAX_TILT if args.max_tilt is None else args.max_tilt
    sim_params = yaml_parameters('sim', args.set)
    model = load_mujoco()
    lengths = {b: link_length(b, model) for b in DEFAULT_BODIES}
    try:
        pushes = sample_pushes(args.random, args.seed, lengths, sim_params['physics_dt'],
                               tuple(args.impulse_range), tuple(args.duration_range))
    except ValueError as exc:
        print(f'push_sweep.py: error: {exc}', file=sys.stderr)
        return 2
    nominal = BalancerSim(SimConfig.from_parameters(sim_params))
    for p in pushes:
        p['force'] = (1.0 if p['direction'] == '+x' else -1.0) * p['impulse'] / p['duration']
        reason = nominal.validate_push(p['body'], [p['force'], 0.0, 0.0], p['point'], p['duration'])
        if reason:
            print(f'push_sweep.py: error: {reason}', file=sys.stderr)
            return 2
        p['height'] = float(nominal.point_position(p['body'], p['point'])[2])
    settings = dict(seed=args.seed, pushes=args.random, bodies=list(DEFAULT_BODIES), link_lengths=lengths,
                    impulse_range=list(args.impulse_range), duration_range=list(args.duration_range),
                    push_delay=PUSH_DELAY, settle=settle, max_tilt_deg=max_tilt,
                    fall_threshold_deg=sim_params['fall_max_foot_tilt_deg'], frameworks=list(args.frameworks),
                    single_process=bool(args.single_process), overrides=list(args.set))
    print(f'{len(pushes)} random push(es), seed {args.seed} x {len(args.frameworks)} framework(s)', flush=True)
    started = time.monotonic()
    worker_settings = dict(settle=settle, max_tilt=max_tilt, sets=args.set, single_process=args.single_process)
    domains = domain_ids(len(args.frameworks))
    try:
        results = in_parallel(random_framework,
                              [(fw, pushes, worker_settings, d) for fw, d in zip(args.frameworks, domains)], started)
    except RuntimeError as exc:         # a graph that died or went silent, with its log
        print(f'push_sweep.py: error: {exc}', file=sys.stderr)
        return 1
    results = {fw: results[fw] for fw in args.frameworks}
    elapsed = time.monotonic() - started
    settings['wall_time_s'] = round(elapsed, 1)
    _, json_path = write_outputs(pushes, results, settings, args.out, args.json)
    print((args.out / 'random_pushes.md').read_text())
    print(f'wrote {json_path}, {args.out / "random_pushes.md"}, {args.out / "random_pushes.png"} in {elapsed:.0f} s')
    return 0
