"""The certificate of approximate simulation checked on a recorded run, independently of the
interface's own `holds`: error <= V at every step, and, over each stretch between two restarts
of the bound, V <= V(t0) exp(-lambda (t - t0)) recomputed from the recorded V and t0, with the
interface's slack (certificate_tolerance, certificate_floor). With the contact-consistent anchor
(/asim/anchor) also the share of steps it answered exactly.

The theory holds for the fixed-foot model, so each decay violation is classified by the ground
truth (/asim/robot_state): whether the foot stayed flat on the ground over the FLAT_WINDOW_S
before it, or lost contact or had its centre of pressure on the sole's edge (rocking) in it,
and, stricter, whether it also stayed still (neither sliding nor turning: the fixed-foot model
assumes both; a sole that bounced slides for a few tens of ms while flat).
Stretches that restart at every step of a push are not decay checks (one certificate each).

    scripts/check_certificate.py BAG [--json FILE]
    scripts/check_certificate.py --record DIR [--set NODE.PARAM=VALUE | --preset NAME] [--json FILE]

--record first records a lockstep run of the proposed graph with the pushes of PUSHES, one
after the other, into DIR/bags (record_pushed_run), then checks its bag.
"""
from __future__ import annotations

import bisect
import json
import math
import sys
from collections import Counter
from pathlib import Path

# A CoP closer than this to heel or toe (m) is on the edge: the sole is rocking, not held flat.
EDGE = 1.0e-3
# How long before a decay violation the foot must have stayed flat for the violation to count
# against the anchor (s): an impact or a rock of the sole throws V up within a few steps and it
# decays back within ~10 ms (recorded lockstep runs with pushes).
FLAT_WINDOW_S = 0.02
# A flat foot moving faster than this (m/s, rad/s) slides or turns: the fixed-foot model does
# not hold. Standing, the sole moves by less than 1e-8 m/s in the recorded runs; in the 3 s after
# a push (friction 0.2) it slides faster than 1 mm/s on 18-54% of the steps.
SLIP_SPEED = 1.0e-3
TURN_RATE = 1.0e-2
# The recorded run of --record: (body, force x N, point z m in the body frame, start s), 0.1 s
# each, below the graph's limits from rest (results/contact_consistent_graph/push_sweep.md).
PUSHES = (('link3', 35.0, 1.0, 2.0), ('link3', -40.0, 1.0, 6.0),
          ('link4', 25.0, 1.05, 10.0), ('link4', -30.0, 1.05, 13.0))
PUSH_DURATION = 0.1
RECORD_DURATION = 16.0


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _ns(t) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def foot_flat(state) -> bool:
    """The foot of a RobotState on the ground with its CoP off the sole's edges."""
    return bool(state.in_contact and math.isfinite(state.cop_margin) and state.cop_margin > EDGE)


def foot_still(state) -> bool:
    """The foot flat (foot_flat) and neither sliding nor turning."""
    return (foot_flat(state) and math.hypot(state.foot_vx, state.foot_vz) <= SLIP_SPEED
            and abs(state.foot_pitch_rate) <= TURN_RATE)


def check_bag(path: Path, tolerance: float | None = None, floor: float | None = None) -> dict:
    """The figures of the module docstring for the bag at `path`; tolerance and floor default
    to the interface's parameters (asim_interface/config/interface.yaml)."""
    from asim_bag import series
    from asim_ros import topics
    from asim_ros.config import yaml_parameters

    if tolerance is None or floor is None:
        interface = yaml_parameters('interface')
        tolerance = interface['certificate_tolerance'] if tolerance is None else tolerance
        floor = interface['certificate_floor'] if floor is None else floor
    certs, states, reports = [], {}, []
    series.read(Path(path), {
        topics.CERTIFICATE: certs.append,
        topics.ROBOT_STATE: lambda m: states.__setitem__(_stamp(m), m),
        topics.ANCHOR: reports.append,
    })
    certs.sort(key=_stamp)
    result = {'bag': Path(path).name, 'certificates': len(certs), 'tolerance': tolerance, 'floor': floor}
    above = [c for c in certs if not c.error <= c.v * (1 + 1e-9) + 1e-12]
    result['error_above_v'] = len(above)
    result['error_le_v_everywhere'] = not above and bool(certs)

    stretches: dict[int, list] = {}
    for c in certs:
        stretches.setdefault(_ns(c.bound_start), []).append(c)
    checked, violations, flat_violations, still_violations, worst = 0, 0, 0, 0, 0.0
    lengths, violation_times, broken, steps_checked = [], [], 0, 0
    window = round(FLAT_WINDOW_S * 1e9)

    stamps = sorted(states)
    flat = [foot_flat(states[u]) for u in stamps]
    still = [foot_still(states[u]) for u in stamps]

    def held_before(held: list, t: int) -> bool:
        return all(held[bisect.bisect_left(stamps, t - window):bisect.bisect_right(stamps, t)])

    for t0_ns, stretch in stretches.items():
        first = stretch[0]
        if _stamp(first) != t0_ns:
            continue            # the recording began inside the stretch: no V(t0)
        if len(stretch) < 2:
            continue            # a restart at every step (a push, a run of unrealised steps)
        checked += 1
        lengths.append((_stamp(stretch[-1]) - t0_ns) / 1e9)
        steps_checked += len(stretch)
        v0, lam = first.v, first.lambda_rate
        before = violations
        for c in stretch:
            t = _stamp(c)
            bound = v0 * math.exp(-lam * (t - t0_ns) / 1e9)
            if bound > 0:
                worst = max(worst, c.v / bound)
            if c.v > bound * (1 + tolerance) + floor:
                violations += 1
                violation_times.append(t / 1e9)
                flat_violations += held_before(flat, t)
                still_violations += held_before(still, t)
        broken += violations > before
    result.update(
        restarts_by_reason=dict(Counter(s[0].restart_reason for s in stretches.values())),
        stretches=len(stretches), stretches_checked=checked, stretches_with_violation=broken,
        steps_in_checked_stretches=steps_checked,
        longest_stretch_s=max(lengths, default=0.0),
        median_stretch_s=sorted(lengths)[len(lengths) // 2] if lengths else 0.0,
        decay_violations=violations, decay_violations_with_foot_flat=flat_violations,
        decay_violations_with_foot_still=still_violations,
        decay_violations_at_s=violation_times[:20], worst_v_over_bound=worst)
    if reports:
        stages = Counter(r.stage for r in reports)
        result['anchor'] = {
            'reports': len(reports),
            'answered_states': len({_stamp(r) for r in reports}),
            'stages': dict(stages),
            'exact_share': sum(r.exact for r in reports) / len(reports),
            'certified_share': sum(r.certified for r in reports) / len(reports),
        }
    return result


def record_pushed_run(out: Path, sets=(), pushes=PUSHES, duration: float = RECORD_DURATION) -> Path:
    """A lockstep run of the proposed graph (scripts/run.sh with `--set` of `sets`) recorded
    into out/bags, with `pushes` applied one after the other; the bag's path."""
    from asim_msgs.srv import Push
    from geometry_msgs.msg import Point, Vector3
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from asim_ros.messages import ns_from_stamp
    from .harness import Graph, Probe, set_arguments, unique_domain_id

    out.mkdir(parents=True, exist_ok=True)
    domain = unique_domain_id()
    probe = Probe(domain)
    args = ['--mode', 'lockstep', '--duration', f'{duration:g}', '--bag-dir', str(out / 'bags'),
            '--wait-for', probe.node.get_name()]
    graph = Graph(out, *args, *set_arguments(sets), domain_id=domain)
    try:
        clock = probe.record(Clock, '/clock', depth=100)
        probe.announce(JointState, '/joint_states')     # last: the sim waits for it
        for body, force, height, start in pushes:
            # The sim takes one push at a time: ask for the next once the last has ended.
            probe.spin_until(lambda: clock and ns_from_stamp(clock[-1].clock) >= (start - 1.0) * 1e9,
                             600, f'sim time {start - 1.0:g} s')
            request = Push.Request(body=body, force=Vector3(x=force), point=Point(z=height),
                                   duration=PUSH_DURATION, start_time=start)
            answer = probe.call(Push, '/asim/push', request, timeout=60)
            if not answer.accepted:
                raise RuntimeError(f'push on {body} at {start} s refused: {answer.message}')
        probe.spin_until(lambda: graph.proc.poll() is not None, 900, 'the run to end')
        if graph.proc.returncode != 0:
            raise RuntimeError(f'the run failed ({graph.proc.returncode}); log: {graph.log_path}')
    finally:
        probe.close()
        graph.stop()
    bags = sorted((out / 'bags').glob('*.mcap'))
    if len(bags) != 1:
        raise RuntimeError(f'expected one bag in {out / "bags"}, found {len(bags)}')
    return bags[0]


def run(bag: Path | None, record: Path | None, sets, json_path: Path | None) -> int:
    """scripts/check_certificate.py once its arguments are checked: the figures of `bag`, or of a
    run recorded into `record` with the overrides `sets` first, printed as JSON (and written to
    `json_path`); 2 if the bag is not readable."""
    from asim_bag.bag import BagReadError

    bag_path = bag if record is None else record_pushed_run(record, sets)
    try:
        result = check_bag(bag_path)
    except BagReadError as exc:
        print(f'check_certificate.py: not a readable bag: {exc}', file=sys.stderr)
        return 2
    text = json.dumps(result, indent=2)
    print(text)
    if json_path:
        json_path.write_text(text + '\n')
    return 0
