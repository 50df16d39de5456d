#!/usr/bin/env python3
"""Two frameworks on the same random pushes, push by push: the exact McNemar test.

  scripts/compare_random_pushes.py A.json B.json [--frameworks FW_A FW_B] [--json FILE]

A.json and B.json are random_pushes.json files of `scripts/push_sweep.py --random N --seed S`
with the same seed, count and ranges (the same file twice compares two frameworks of one run).
FW_A is taken from A.json and FW_B from B.json (default: proposed and standard). For each
criterion (fall threshold, sole flat) it prints the recovered counts, the pushes recovered by one
framework only, and the two-sided exact McNemar p-value of those (asim_experiments.random_pushes
.paired_comparison). Exit code 2 when a file is not such a result, a framework is not in it, or
the two hold different pushes.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import _bootstrap


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='compare_random_pushes.py', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('a', type=Path, metavar='A.json')
    p.add_argument('b', type=Path, metavar='B.json')
    p.add_argument('--frameworks', nargs=2, metavar=('FW_A', 'FW_B'), default=['proposed', 'standard'])
    p.add_argument('--json', type=Path, help='also write the comparison to this file')
    args = p.parse_args(argv)
    _bootstrap.ensure_environment(__file__)
    from asim_experiments.random_pushes import paired_comparison

    try:
        a, b = (json.loads(path.read_text()) for path in (args.a, args.b))
        comparison = paired_comparison(a, args.frameworks[0], b, args.frameworks[1])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        detail = f'missing {exc}' if isinstance(exc, KeyError) else str(exc)
        print(f'compare_random_pushes.py: not two comparable random-push results: {detail}', file=sys.stderr)
        return 2
    fw_a, fw_b = args.frameworks
    print(f'| criterion | {fw_a} ({args.a}) | {fw_b} ({args.b}) | {fw_a} only | {fw_b} only | exact McNemar p |')
    print('|---|---|---|---|---|---|')
    for criterion, c in comparison.items():
        print(f'| {criterion} | {c["recovered_a"]} | {c["recovered_b"]} | {c["only_a"]} | {c["only_b"]} '
              f'| {c["p"]:.2g} |')
    if args.json:
        args.json.write_text(json.dumps(dict(a=str(args.a), b=str(args.b), frameworks=args.frameworks,
                                             criteria=comparison), indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
