#!/usr/bin/env python3
"""The contact-consistent anchor's QPs solved by DAQP, ProxQP and OSQP: time and agreement.

Runs the single-process closed loop of `bench.py --mpc` (its 12 s with three pushes) with
wbc.anchor=contact_consistent, records every QP the anchor solves (stages 2 and 3 of
asim_wbc/contact_consistent.py), then solves each recorded problem again with every solver,
timing the solver call alone (wall time of the Python call, setup included: each problem is
new), on up to --max-problems of them. Reports per solver: p50, p99 and max in microseconds, how many problems it did not solve
although DAQP did, and the largest distance of its answer from DAQP's.

  scripts/anchor_qp_bench.py
  scripts/anchor_qp_bench.py --set wbc.anchor_cop_margin=0.05 --json /tmp/qp.json
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from _bootstrap import ensure_environment

ensure_environment(__file__)


def main():
    import numpy as np

    from asim_experiments.closed_loop import ClosedLoop
    from asim_wbc import contact_consistent as cc
    from asim_experiments.bench import MPC_BENCH_PUSHES, MPC_BENCH_SECONDS

    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE')
    parser.add_argument('--repeat', type=int, default=1, help='solves per problem and solver (the fastest counts)')
    parser.add_argument('--max-problems', type=int, default=60,
                        help='time this many of the recorded problems, evenly spaced (default 60)')
    parser.add_argument('--json', type=Path)
    args = parser.parse_args()

    loop = ClosedLoop('proposed', ['wbc.anchor=contact_consistent', *args.set])
    problems = []
    solve = loop.anchor._solve

    def recording(*qp):
        problems.append(tuple(np.array(m, copy=True) for m in qp))
        return solve(*qp)

    loop.anchor._solve = recording
    pushes = {int(round(t / loop.period)): (body, [j / 0.1, 0.0, 0.0], point, 0.1)
              for t, body, point, j in MPC_BENCH_PUSHES}
    loop.run(int(round(MPC_BENCH_SECONDS / loop.period)), pushes)
    recorded = len(problems)
    if recorded > args.max_problems:
        problems = [problems[i] for i in np.linspace(0, recorded - 1, args.max_problems).astype(int)]
    reference = [cc._solve_daqp(*qp)[0] for qp in problems]
    results = {'recorded': recorded, 'problems': len(problems),
               'infeasible_for_daqp': sum(x is None for x in reference)}
    for name, fn in cc._SOLVE.items():
        times, failed, worst = [], 0, 0.0
        for qp, ref in zip(problems, reference):
            best = np.inf
            for _ in range(args.repeat):
                start = time.perf_counter()
                x, _ = fn(*qp)
                best = min(best, time.perf_counter() - start)
            times.append(1e6 * best)
            if ref is not None:
                if x is None:
                    failed += 1
                else:
                    worst = max(worst, float(np.max(np.abs(x - ref))))
        times = np.array(times)
        results[name] = {'us_p50': round(float(np.percentile(times, 50)), 1),
                         'us_p99': round(float(np.percentile(times, 99)), 1),
                         'us_max': round(float(times.max()), 1),
                         'unsolved': failed, 'max_abs_difference_from_daqp': worst}
    print(json.dumps(results, indent=2))
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + '\n')


if __name__ == '__main__':
    main()
