"""scripts/bench.py --mpc as a user runs it: the controllers alone, figures printed and written
(no timing is asserted: speed lives in the benchmark's numbers, not in tests)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(os.environ.get('ASIM_ROOT', Path(__file__).resolve().parents[1]))


def test_bench_of_the_controllers_alone_writes_its_figures(tmp_path):
    out = tmp_path / 'bench.json'
    run = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'bench.py'), '--mpc', '--framework', 'standard',
                          '--json', str(out)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    figures = json.loads(out.read_text())
    assert figures['alone_mpc_solves'] == 1200           # 12 s re-planned every 10 ms
    assert figures['alone_fallen'] == 'False'            # the pushes are below the limits
    assert 0 < figures['alone_mpc_solve_ms_p50'] <= figures['alone_mpc_solve_ms_p99'] <= figures['alone_mpc_solve_ms_max']
    assert 'alone_mpc_solve_ms_p99' in run.stdout


def test_bench_needs_something_to_measure():
    run = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'bench.py')], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 2 and '--mpc' in run.stderr


def test_a_misspelt_override_is_refused():
    run = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'bench.py'), '--mpc', '--set', 'mpc.max_iters=10'],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "no parameter 'max_iters'" in run.stderr, run.stdout + run.stderr
