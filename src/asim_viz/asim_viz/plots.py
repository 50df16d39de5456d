"""Figures and a summary of one recorded run (scripts/plot.py is the command line and lists
what each figure shows). After a fall the figures end AFTER_FALL_S past it, with the axes of the
standing part; pushes are shaded on every figure, and so are the stretches the recorder marked
as recorded late or lost (asim_bag.gaps); time is simulation time (header stamps).
"""
from __future__ import annotations

import json
import math
import sys
from collections import Counter
from pathlib import Path

from asim_bag import gaps as recording_gaps, series
from asim_ros import topics
from asim_ros.messages import seconds

PROG = 'plot.py'

T_ROBOT_STATE, T_CERTIFICATE, T_MOMENTUM_RATE = topics.ROBOT_STATE, topics.CERTIFICATE, topics.MOMENTUM_RATE
T_JOINT_TORQUE, T_PUSH_EVENT, T_ANCHOR = topics.JOINT_TORQUE, topics.PUSH_EVENT, topics.ANCHOR
FIGURES = {   # name -> file
    'certificate': 'certificate.png',
    'com_cop': 'com_cop.png',
    'momentum': 'momentum.png',
    'torques': 'torques.png',
    'anchor': 'anchor.png',
}
EXIT_NOT_A_BAG = 2
MAX_SPANS_LISTED = 20


def say(text: str) -> None:
    print(f'{PROG}: {text}', file=sys.stderr, flush=True)


def default_output_dir(bag_path: Path) -> Path:
    bag_path = bag_path.resolve()
    return bag_path.parent / f'{bag_path.stem}_plots'


# -- reading --------------------------------------------------------------------------------------

def _finite_or_none(x):
    return float(x) if x is not None and math.isfinite(x) else None


class Run:
    """What the figures and the summary need, extracted from the bag's messages."""

    def __init__(self):
        self.counts: Counter = Counter()
        self.log_start = None
        self.log_end = None
        self.undecodable: Counter = Counter()
        self.wrong_type: dict = {}
        self.truncated = False
        # /asim/robot_state
        self.rs_t, self.foot_x, self.com_x, self.cop_x = [], [], [], []
        self.cop_margin, self.in_contact, self.k = [], [], []
        self.fallen_at = None
        self.fallen_reason = ''
        self.fallen_any = False
        self.episodes = set()
        # /asim/certificate
        self.c_t, self.c_error, self.c_v, self.c_bound, self.c_holds = [], [], [], [], []
        self.restarts = []          # (t0 s, reason), each distinct bound_start once
        # /asim/momentum_rate
        self.mr_t, self.lip_x = [], []
        # /asim/joint_torque
        self.jt_t = []
        self.torque = {}            # joint name -> (times, efforts)
        # /asim/push_event
        self.pushes = []
        # /asim/recording_gaps: what the recorder marked as recorded late or lost
        self.gaps = []
        # /asim/anchor (the contact-consistent anchor layer only), per report: its stage, whether
        # it was exact and certified, its CWC margin and the part of the interface's u_task it did
        # not realise (N, the norm of the difference)
        self.a_t, self.a_stage, self.a_exact, self.a_certified = [], [], [], []
        self.a_margin, self.a_unrealised = [], []

    # one method per topic, given the deserialized message
    def robot_state(self, m):
        t = seconds(m.header.stamp)
        self.rs_t.append(t)
        self.foot_x.append(m.foot_x)
        self.com_x.append(m.com_x)
        self.cop_x.append(m.cop_x if m.in_contact else math.nan)
        self.cop_margin.append(m.cop_margin)
        self.in_contact.append(bool(m.in_contact))
        self.k.append(m.k)
        self.episodes.add(int(m.episode))
        if m.fallen:
            self.fallen_any = True
            if self.fallen_at is None:
                self.fallen_at = t
                self.fallen_reason = m.fallen_reason

    def certificate(self, m):
        self.c_t.append(seconds(m.header.stamp))
        self.c_error.append(m.error)
        self.c_v.append(m.v)
        self.c_bound.append(m.bound)
        self.c_holds.append(bool(m.holds))
        t0 = seconds(m.bound_start)
        if not self.restarts or self.restarts[-1][0] != t0:
            self.restarts.append((t0, m.restart_reason))

    def momentum_rate(self, m):
        self.mr_t.append(seconds(m.header.stamp))
        self.lip_x.append(float(m.x_lip[0]))

    def joint_torque(self, m):
        t = seconds(m.header.stamp)
        self.jt_t.append(t)
        for name, effort in zip(m.name, m.effort):
            times, values = self.torque.setdefault(name, ([], []))
            times.append(t)
            values.append(effort)

    def push_event(self, m):
        self.pushes.append({
            'body': m.body,
            'start': seconds(m.start),
            'duration': float(m.duration),
            'impulse': {'x': m.impulse.x, 'y': m.impulse.y, 'z': m.impulse.z},
            'force': {'x': m.force.x, 'y': m.force.y, 'z': m.force.z},
            'point': {'x': m.point.x, 'y': m.point.y, 'z': m.point.z},
        })

    def anchor(self, m):
        self.a_t.append(seconds(m.header.stamp))
        self.a_stage.append(m.stage)
        self.a_exact.append(bool(m.exact))
        self.a_certified.append(bool(m.certified))
        self.a_margin.append(m.cwc_margin)
        self.a_unrealised.append(math.dist(m.u_task, m.u_task_interface))

    def recording_gaps(self, m):
        self.gaps.extend(recording_gaps.from_message(m))


def read_run(bag_path: Path) -> tuple[Run, series.BagReport]:
    """One pass over the bag; raises bag.BagReadError when it is not a bag."""
    run = Run()
    report = series.read(bag_path, {T_ROBOT_STATE: run.robot_state, T_CERTIFICATE: run.certificate,
                                    T_MOMENTUM_RATE: run.momentum_rate, T_JOINT_TORQUE: run.joint_torque,
                                    T_PUSH_EVENT: run.push_event, recording_gaps.TOPIC: run.recording_gaps,
                                    T_ANCHOR: run.anchor})
    run.counts = report.counts
    run.log_start, run.log_end = report.log_start, report.log_end
    run.undecodable, run.wrong_type, run.truncated = report.undecodable, report.wrong_type, report.truncated
    return run, report


# -- figures --------------------------------------------------------------------------------------

def _impulse_text(push) -> str:
    j = push['impulse']
    text = f'push {push["body"]} at {push["start"]:.2f} s: J_x = {j["x"]:+.2f}'
    if j['z']:
        text += f', J_z = {j["z"]:+.2f}'
    return text + f' N·s over {push["duration"]:.3g} s'


def _mark_events(ax, run: Run) -> None:
    for i, push in enumerate(run.pushes):
        start = push['start']
        ax.axvspan(start, start + max(push['duration'], 1e-4), color=f'C{(i + 5) % 10}',
                   alpha=0.25, label=_impulse_text(push), zorder=0)
    labelled = set()
    for gap in run.gaps:
        if gap.from_stamp_ns is None or gap.to_stamp_ns is None:
            continue
        label = f'recorded {gap.kind}' if gap.kind not in labelled else None
        labelled.add(gap.kind)
        ax.axvspan(gap.from_stamp_ns / 1e9, max(gap.to_stamp_ns, gap.from_stamp_ns + 1_000_000) / 1e9,
                   color='grey' if gap.kind == 'late' else 'black', alpha=0.15, hatch='//', label=label, zorder=0)
    if run.fallen_at is not None:
        ax.axvline(run.fallen_at, color='red', lw=1.5, ls='-.',
                   label=f'fallen: {run.fallen_reason or "(no reason given)"}')


def _figure(title: str, run: Run):
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(11, 5.5), dpi=110)
    ax.set_title(title + (' (bag truncated: as far as readable)' if run.truncated else ''))
    ax.set_xlabel('simulation time [s]')
    ax.grid(True, alpha=0.3)
    return fig, ax


def _save(fig, ax, path: Path) -> None:
    import matplotlib.pyplot as plt
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize='small',
                  borderaxespad=0.0)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# s of simulation time shown after a fall: what follows is a body lying on the ground (and a
# template that may have diverged), which would set the axes.
AFTER_FALL_S = 0.5
# Restarts less than this far apart (s) belong to one span.
RESTART_SPAN_GAP_S = 0.05


def restart_spans(restarts, gap: float = RESTART_SPAN_GAP_S) -> list[dict]:
    """The bound's restarts merged into spans: consecutive restarts of one reason less than
    `gap` apart, each span ending at its last restart. [{start, end, reason, restarts}]"""
    spans = []
    for t0, reason in restarts:
        reason = reason or '?'
        last = spans[-1] if spans else None
        if last is not None and last['reason'] == reason and t0 - last['end'] <= gap:
            last['end'] = t0
            last['restarts'] += 1
        else:
            spans.append({'start': t0, 'end': t0, 'reason': reason, 'restarts': 1})
    return spans


def longest_certified(spans, t_start, t_end) -> dict | None:
    """The longest stretch between restart spans (the bound decaying uninterrupted)."""
    if t_start is None:
        return None
    edges = [t_start] + [x for span in spans for x in (span['start'], span['end'])] + [t_end]
    gaps = [(edges[i + 1] - edges[i], edges[i]) for i in range(0, len(edges) - 1, 2)]
    length, start = max(gaps)
    return {'from_s': start, 'duration_s': max(length, 0.0)}


def _limit_to_standing(ax, run: Run, values=()) -> None:
    """After a fall, show the run up to AFTER_FALL_S past it, with the y range of the standing
    part (`values`: (times, data) pairs); the fall itself is marked by _mark_events."""
    import numpy as np
    if run.fallen_at is None:
        return
    end = run.fallen_at + AFTER_FALL_S
    ax.set_xlim(right=end)
    lows, highs = [], []
    for times, data in values:
        t, y = np.asarray(times, dtype=float), np.asarray(data, dtype=float)
        if t.size == 0 or t.size != y.size:
            continue
        keep = (t <= end) & np.isfinite(y)
        if keep.any():
            lows.append(y[keep].min())
            highs.append(y[keep].max())
    if lows:
        low, high = min(lows), max(highs)
        pad = 0.05 * (high - low) or 0.05 * max(abs(high), 1.0)
        ax.set_ylim(low - pad, high + pad)


def plot_certificate(run: Run, path: Path) -> None:
    import numpy as np
    fig, ax = _figure('Approximate-simulation certificate: error <= V <= bound', run)

    def positive(values):
        a = np.asarray(values, dtype=float)
        return np.where(a > 0, a, np.nan)   # log scale: zeros and negatives are not drawn

    t = np.asarray(run.c_t)
    ax.plot(t, positive(run.c_error), lw=1.2, label='error ||y1 - y2||')
    ax.plot(t, positive(run.c_v), lw=1.2, label='V (simulation function)')
    ax.plot(t, positive(run.c_bound), lw=1.2, ls='--', color='k', label='bound V(t0) exp(-λ(t-t0))')
    fails = ~np.asarray(run.c_holds, dtype=bool)
    if fails.any():
        ax.plot(t[fails], positive(run.c_error)[fails], 'rx', ms=4,
                label=f'holds = false ({int(fails.sum())} of {len(t)})')
    ax.set_yscale('log')
    ax.set_ylabel('mixed units (as the outputs)')
    # Restarts come in runs (a push, a stretch outside the contact wrench cone restarts the
    # bound every step): one shaded span per run, one legend entry per reason.
    spans = restart_spans(run.restarts)
    colours = {}
    for span in spans:
        reason = span['reason']
        if reason not in colours:
            colours[reason] = f'C{4 + len(colours) % 6}'
            n = sum(1 for x in spans if x['reason'] == reason)
            label = f'bound restarting: {reason} ({n} span{"s" if n > 1 else ""})'
        else:
            label = None
        ax.axvspan(span['start'], max(span['end'], span['start'] + 1e-3), color=colours[reason],
                   alpha=0.25, lw=0, label=label)
    _mark_events(ax, run)
    _limit_to_standing(ax, run)
    _save(fig, ax, path)


def plot_com_cop(run: Run, path: Path, sole) -> None:
    import numpy as np
    fig, ax = _figure('CoM, template LIP and CoP against the sole', run)
    t = np.asarray(run.rs_t)
    foot = np.asarray(run.foot_x)
    heel, toe = foot + sole.x_heel, foot + sole.x_toe
    ax.fill_between(t, heel, toe, color='0.9', zorder=0,
                    label=f'sole (foot_x {sole.x_heel:+.2f} .. {sole.x_toe:+.2f} m)')
    ax.plot(t, heel, color='0.4', lw=1.0, ls='--', label='heel / toe')
    ax.plot(t, toe, color='0.4', lw=1.0, ls='--')
    ax.plot(t, run.cop_x, lw=0.9, color='C2', label='CoP x (in contact)')
    ax.plot(t, run.com_x, lw=1.6, color='C0', label='CoM x')
    if run.mr_t:
        ax.plot(run.mr_t, run.lip_x, lw=1.4, color='C1', ls='-', alpha=0.85,
                label='template LIP x (x_lip[0])')
    ax.set_ylabel('x [m]')
    _mark_events(ax, run)
    _limit_to_standing(ax, run, values=[(t, run.com_x), (t, run.cop_x), (run.mr_t, run.lip_x), (t, heel), (t, toe)])
    _save(fig, ax, path)


def plot_momentum(run: Run, path: Path) -> None:
    fig, ax = _figure('Centroidal angular momentum of the moving bodies', run)
    ax.plot(run.rs_t, run.k, lw=1.2, color='C0', label='k (about +y)')
    ax.axhline(0.0, color='0.5', lw=0.8)
    ax.set_ylabel('k [N·m·s]')
    _mark_events(ax, run)
    _limit_to_standing(ax, run, values=[(run.rs_t, run.k)])
    _save(fig, ax, path)


def plot_torques(run: Run, path: Path) -> None:
    fig, ax = _figure('Joint torques from the whole-body controller', run)
    for name in sorted(run.torque):
        times, values = run.torque[name]
        ax.plot(times, values, lw=1.0, label=name)
    ax.set_ylabel('torque [N·m]')
    _mark_events(ax, run)
    _limit_to_standing(ax, run, values=list(run.torque.values()))
    _save(fig, ax, path)


def _spans(times, flags) -> list[tuple[float, float]]:
    """(first, last) time of each run of consecutive true flags."""
    spans, start, last = [], None, None
    for t, flag in zip(times, flags):
        if flag and start is None:
            start = t
        elif not flag and start is not None:
            spans.append((start, last))
            start = None
        last = t
    if start is not None:
        spans.append((start, last))
    return spans


def plot_anchor(run: Run, path: Path) -> None:
    import numpy as np
    fig, ax = _figure('Contact-consistent anchor: CWC margin and the interface output it did not realise', run)
    t = np.asarray(run.a_t)
    ax.plot(t, run.a_margin, lw=1.0, color='C0', label='smallest CWC margin of the realised rate (N or N·m)')
    ax.plot(t, run.a_unrealised, lw=1.0, color='C3', label='|u_task - interface u_task| (N)')
    ax.axhline(0.0, color='0.5', lw=0.8)
    stages = ', '.join(f'{name} {n}' for name, n in sorted(Counter(run.a_stage).items()))
    for flags, colour, what in ((~np.asarray(run.a_certified, dtype=bool), 'C1', 'not certified'),
                                (np.asarray(run.a_stage) == 'released', 'C6', 'released')):
        for i, (start, end) in enumerate(_spans(run.a_t, flags)):
            ax.axvspan(start, max(end, start + 1e-3), color=colour, alpha=0.3, lw=0,
                       label=f'{what} ({int(flags.sum())} steps)' if i == 0 else None)
    ax.plot([], [], ' ', label=f'stages: {stages}')
    ax.set_ylabel('N (CoP rows: N·m)')
    _mark_events(ax, run)
    _limit_to_standing(ax, run, values=[(t, run.a_margin), (t, run.a_unrealised)])
    _save(fig, ax, path)


# -- summary --------------------------------------------------------------------------------------

def summarize(run: Run, bag_path: Path, out_dir: Path, truncated: bool, problem, channels,
              framework) -> dict:
    import numpy as np

    counts = {topic: 0 for topic in channels}
    counts.update(run.counts)
    summary = {
        'bag': str(bag_path),
        'output_dir': str(out_dir),
        'framework': framework,
        'truncated': bool(truncated),
        'truncation': problem if truncated else None,
        'duration_s': ((run.log_end - run.log_start) * 1e-9
                       if run.log_start is not None else 0.0),
        'sim_time_start_s': run.rs_t[0] if run.rs_t else None,
        'sim_time_end_s': run.rs_t[-1] if run.rs_t else None,
        'sim_duration_s': (run.rs_t[-1] - run.rs_t[0]) if run.rs_t else None,
        'message_counts': dict(sorted(counts.items())),
        'message_count': sum(counts.values()),
    }
    # certificate
    if run.c_t:
        err = np.asarray(run.c_error, dtype=float)
        finite = np.isfinite(err)
        i = int(np.nanargmax(np.where(finite, err, np.nan))) if finite.any() else None
        summary['max_error'] = float(err[i]) if i is not None else None
        summary['max_error_at_s'] = run.c_t[i] if i is not None else None
        summary['certificate_messages'] = len(run.c_t)
        summary['certificate_compliance_percent'] = 100.0 * sum(run.c_holds) / len(run.c_holds)
        spans = restart_spans(run.restarts)
        summary['bound_restarts'] = {
            'count': len(run.restarts),
            'by_reason': dict(Counter(r or '?' for _, r in run.restarts)),
            'spans': len(spans),
            # The first spans in full; a run with thousands of them says how many in 'spans'.
            'first_spans': spans[:MAX_SPANS_LISTED],
            'longest_certified': longest_certified(spans, run.c_t[0], run.c_t[-1]),
        }
    else:
        summary.update(max_error=None, max_error_at_s=None, certificate_messages=0,
                       certificate_compliance_percent=None,
                       bound_restarts={'count': 0, 'by_reason': {}, 'spans': 0, 'first_spans': [],
                                       'longest_certified': None})
    # CoP margin while in contact
    margins = [(m, t) for m, c, t in zip(run.cop_margin, run.in_contact, run.rs_t)
               if c and math.isfinite(m)]
    if margins:
        m, t = min(margins)
        summary['min_cop_margin'], summary['min_cop_margin_at_s'] = float(m), t
    else:
        summary['min_cop_margin'] = summary['min_cop_margin_at_s'] = None
    summary['pushes'] = run.pushes
    answers = len(run.a_t)
    summary['anchor'] = {
        'reports': answers, 'stages': dict(sorted(Counter(run.a_stage).items())),
        'exact_percent': 100.0 * sum(run.a_exact) / answers,
        'certified_percent': 100.0 * sum(run.a_certified) / answers,
        **_extreme('min_cwc_margin', run.a_t, run.a_margin, min),
        **_extreme('max_unrealised', run.a_t, run.a_unrealised, max),
    } if answers else None
    summary['recording_gaps'] = [dict(vars(g), text=g.describe()) for g in run.gaps]
    if run.rs_t:
        summary['fallen'] = run.fallen_any
        summary['fallen_reason'] = run.fallen_reason if run.fallen_any else ''
        summary['fallen_at_s'] = run.fallen_at
        summary['episodes'] = sorted(run.episodes)
        # Where the figures' time axes end: what follows a fall is not drawn.
        summary['figures_end_s'] = run.fallen_at + AFTER_FALL_S if run.fallen_at is not None else None
    else:
        summary.update(fallen=None, fallen_reason=None, fallen_at_s=None, episodes=[], figures_end_s=None)
    return summary


def _extreme(name: str, times, values, pick) -> dict:
    """{name: the finite value `pick` chooses, name_at_s: its time} (None, None without one)."""
    finite = [(v, t) for v, t in zip(values, times) if math.isfinite(v)]
    if not finite:
        return {name: None, f'{name}_at_s': None}
    value, t = pick(finite, key=lambda pair: pair[0])
    return {name: float(value), f'{name}_at_s': t}


def _json_safe(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


# -- main -----------------------------------------------------------------------------------------

def plot(args) -> int:
    """Figures and summary.json of the bag `args.bag` into `args.output` (None: next to the bag);
    the exit status (2: not a bag)."""
    try:
        import matplotlib
    except ImportError:
        say('matplotlib is not installed in the project environment; run scripts/setup.sh')
        return 1
    matplotlib.use('Agg')
    from asim_bag import bag

    bag_path = args.bag
    try:
        run, report = read_run(bag_path)
        truncated, problem = report.truncated, report.problem
        channels, framework = report.channels, report.framework or None
    except bag.BagReadError as exc:
        say(f'error: not a readable bag: {exc}')
        return EXIT_NOT_A_BAG
    if truncated:
        say(f'warning: bag truncated: {problem}; plotting what is readable')
    if not run.counts:
        say(f'warning: {bag_path} holds no readable messages')

    out_dir = args.output if args.output is not None else default_output_dir(bag_path)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        say(f'error: cannot create {out_dir}: {exc.strerror}')
        return 1

    notes, skipped, figures = [], {}, {}
    for topic, type_name in run.wrong_type.items():
        notes.append(f'{topic} has type {type_name}, expected {topics.TYPES[topic]}: ignored')
    for topic, n in run.undecodable.items():
        notes.append(f'{n} message(s) of {topic} could not be decoded with the installed '
                     f'{topics.TYPES[topic]} (recorded with another definition of it?): '
                     'ignored')

    def missing(topic):
        n = run.counts.get(topic, 0)
        if topic in run.wrong_type:
            return f'{topic} has an unexpected type ({run.wrong_type[topic]})'
        if n == 0:
            why = f'no {topic} messages in the bag'
            return why + {T_CERTIFICATE: ' (a standard-framework run has none)',
                          T_ANCHOR: ' (only the contact-consistent anchor publishes it)'}.get(topic, '')
        return f'none of the {n} {topic} messages could be decoded'

    from asim_description.robot import sole_geometry
    plans = [
        ('certificate', [T_CERTIFICATE], lambda p: plot_certificate(run, p), lambda: run.c_t),
        ('com_cop', [T_ROBOT_STATE], lambda p: plot_com_cop(run, p, sole_geometry()),
         lambda: run.rs_t),
        ('momentum', [T_ROBOT_STATE], lambda p: plot_momentum(run, p), lambda: run.rs_t),
        ('torques', [T_JOINT_TORQUE], lambda p: plot_torques(run, p), lambda: run.torque),
        ('anchor', [T_ANCHOR], lambda p: plot_anchor(run, p), lambda: run.a_t),
    ]
    for name, needed, draw, data in plans:
        if not data():
            skipped[name] = missing(needed[0]) + '; figure skipped'
            continue
        path = out_dir / FIGURES[name]
        draw(path)
        figures[name] = FIGURES[name]
    if run.rs_t and not run.mr_t:
        notes.append(f'{missing(T_MOMENTUM_RATE)}: com_cop has no template LIP x')
    if not run.pushes:
        notes.append('no pushes in the bag' if T_PUSH_EVENT in run.counts or T_PUSH_EVENT in channels
                     else f'no {T_PUSH_EVENT} topic in the bag: no pushes shown')
    if not run.rs_t:
        notes.append(f'{missing(T_ROBOT_STATE)}: no CoM, CoP margin, fall state')

    summary = summarize(run, bag_path, out_dir, truncated, problem, channels, framework)
    summary['figures'] = figures
    summary['skipped'] = skipped
    summary['notes'] = notes
    (out_dir / 'summary.json').write_text(json.dumps(_json_safe(summary), indent=2) + '\n')

    for topic, n in run.undecodable.items():
        say(f'warning: {n} message(s) of {topic} could not be decoded (see summary.json)')
    for name, why in skipped.items():
        say(f'note: {name}: {why}')
    shown = ', '.join(figures.values()) or 'no figures'
    print(f'{PROG}: wrote {shown} and summary.json to {out_dir}')
    return 0
