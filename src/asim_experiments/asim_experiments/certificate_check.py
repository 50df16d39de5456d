"""The certificate of approximate simulation checked on a recorded run, independently of the
interface's own `holds`: error <= V at every step, and, over each stretch between two restarts
of the bound, V <= V(t0) exp(-lambda (t - t0)) recomputed from the recorded V and t0, with the
interface's slack (certificate_tolerance, certificate_floor). With the contact-consistent anchor
(/asim/anchor) also the share of steps it answered exactly.

The theory holds for the fixed-foot model, so each decay violation is classified by the ground
truth (/asim/robot_state): whether the foot stayed flat on the ground over its stretch so far,
or lost contact or had its centre of pressure on the sole's edge (rocking) in it. Stretches that
restart at every step of a push are not decay checks (one certificate each).

    python -m asim_experiments.certificate_check BAG [--json FILE]     (scripts/check_certificate.py)
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path

# A CoP closer than this to heel or toe (m) is on the edge: the sole is rocking, not held flat.
EDGE = 1.0e-3


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _ns(t) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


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
    result = {'bag': str(path), 'certificates': len(certs), 'tolerance': tolerance, 'floor': floor}
    above = [c for c in certs if not c.error <= c.v * (1 + 1e-9) + 1e-12]
    result['error_above_v'] = len(above)
    result['error_le_v_everywhere'] = not above and bool(certs)

    def foot_flat(state) -> bool:
        return bool(state.in_contact and math.isfinite(state.cop_margin) and state.cop_margin > EDGE)

    stretches: dict[int, list] = {}
    for c in certs:
        stretches.setdefault(_ns(c.bound_start), []).append(c)
    checked, violations, flat_violations, worst = 0, 0, 0, 0.0
    lengths = []
    violation_times = []
    for t0_ns, stretch in stretches.items():
        first = stretch[0]
        if _stamp(first) != t0_ns:
            continue            # the recording began inside the stretch: no V(t0)
        if len(stretch) < 2:
            continue            # a restart at every step (a push, a run of unrealised steps)
        checked += 1
        lengths.append((_stamp(stretch[-1]) - t0_ns) / 1e9)
        v0, lam = first.v, first.lambda_rate
        flat = True
        for c in stretch:
            t = _stamp(c)
            state = states.get(t)
            flat = flat and (state is None or foot_flat(state))
            bound = v0 * math.exp(-lam * (t - t0_ns) / 1e9)
            if bound > 0:
                worst = max(worst, c.v / bound)
            if c.v > bound * (1 + tolerance) + floor:
                violations += 1
                violation_times.append(t / 1e9)
                flat_violations += flat
    result.update(
        restarts_by_reason=dict(Counter(s[0].restart_reason for s in stretches.values())),
        stretches=len(stretches), stretches_checked=checked,
        longest_stretch_s=max(lengths, default=0.0),
        median_stretch_s=sorted(lengths)[len(lengths) // 2] if lengths else 0.0,
        decay_violations=violations, decay_violations_with_foot_flat=flat_violations,
        decay_violations_at_s=violation_times[:20], worst_v_over_bound=worst)
    if reports:
        stages = Counter(r.stage for r in reports)
        result['anchor'] = {
            'reports': len(reports),
            'answered_states': len({_stamp(r) for r in reports}),
            'stages': dict(stages),
            'exact_share': sum(r.exact for r in reports) / len(reports),
        }
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='check_certificate.py', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', type=Path, help='a bag written by the recorder')
    parser.add_argument('--json', type=Path, help='also write the figures to this file')
    args = parser.parse_args(argv)
    from asim_bag.bag import BagReadError

    try:
        result = check_bag(args.bag)
    except BagReadError as exc:
        print(f'check_certificate.py: not a readable bag: {exc}', file=sys.stderr)
        return 2
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + '\n')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
