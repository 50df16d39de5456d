"""scripts/setup.sh runs one at a time: every run.sh calls it, and push_sweep.py starts one graph
per framework at once; two colcon builds in one workspace break each other."""
from __future__ import annotations

import fcntl
import os
import subprocess
import time
from pathlib import Path

ROOT = Path(os.environ.get('ASIM_ROOT', Path(__file__).resolve().parents[1]))


def test_a_second_setup_waits_for_the_first():
    lock = ROOT / 'log' / '.asim-setup.lock'
    lock.parent.mkdir(exist_ok=True)
    with open(lock, 'w') as held:
        fcntl.flock(held, fcntl.LOCK_EX)          # as a setup in progress holds it
        waiting = subprocess.Popen(['bash', str(ROOT / 'scripts' / 'setup.sh')],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            # Up to date, it would be done in well under a second; it must wait instead.
            time.sleep(3.0)
            assert waiting.poll() is None, waiting.communicate()[0]
        finally:
            fcntl.flock(held, fcntl.LOCK_UN)
    output, _ = waiting.communicate(timeout=600)
    assert waiting.returncode == 0, output
