"""scripts/bench.py --mpc as a user runs it: the controllers alone, figures printed and written
(no timing is asserted: speed lives in the benchmark's numbers, not in tests)."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from asim_experiments.harness import ROOT


def test_bench_of_the_controllers_alone_writes_its_figures(tmp_path):
    out = tmp_path / 'bench.json'
    run = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'bench.py'), '--mpc', '--framework', 'standard',
                          '--runs', '2', '--json', str(out)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    figures = json.loads(out.read_text())
    assert figures['alone_mpc_solves'] == 1200           # 12 s re-planned every 10 ms
    assert figures['alone_fallen'] == 'False'            # the pushes are below the limits
    assert 0 < figures['alone_mpc_solve_ms_p50'] <= figures['alone_mpc_solve_ms_p99'] <= figures['alone_mpc_solve_ms_max']
    assert 'alone_mpc_solve_ms_p99' in run.stdout
    # Two runs: each figure is the median of the two runs' own, which are listed.
    assert figures['alone_runs'] == 2
    for key in ('control_ms_p50', 'control_ms_p99', 'mpc_solve_ms_p99'):
        each = figures[f'alone_runs_{key}']
        assert len(each) == 2 and figures[f'alone_{key}'] == round(sum(each) / 2, 3)


def test_runs_are_refused_without_the_controllers_alone():
    run = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'bench.py'), '--sim', '--runs', '3'],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and '--runs' in run.stderr


@pytest.mark.parametrize('override', [['--set', 'wbc.anchor=contact_consistent'], ['--preset', 'contact_consistent_soft_hip']])
def test_overrides_are_refused_where_no_controller_runs(override):
    run = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'bench.py'), '--sim', *override],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and '--set and --preset apply to --mpc, --graph and --step only' in run.stderr


def test_bench_needs_something_to_measure():
    run = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'bench.py')], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 2 and '--mpc' in run.stderr


def test_a_misspelt_override_is_refused():
    run = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'bench.py'), '--mpc', '--set', 'mpc.max_iters=10'],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "no parameter 'max_iters'" in run.stderr, run.stdout + run.stderr


def test_the_closed_loop_counts_commanded_momentum_rates_outside_the_contact_cone():
    """At rest the proposed framework commands momentum rates inside the exact CWC; right after
    a 4 N*s push on the trunk the softened first knot lets the command leave it (bench --mpc's
    alone_control_outside_cwc)."""
    from asim_experiments.closed_loop import ClosedLoop

    loop = ClosedLoop('proposed')
    calm = int(round(0.5 / loop.period))
    loop.run(calm)
    assert loop.outside_cwc == 0
    push = ('link3', [40.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.1)
    truths = loop.run(int(round(1.0 / loop.period)), {0: push})
    assert not truths[-1].fallen
    assert 0 < loop.outside_cwc < len(truths)
