"""scripts/setup.sh runs one at a time: every run.sh calls it, and push_sweep.py starts one graph
per framework at once; two colcon builds in one workspace break each other."""
from __future__ import annotations

import fcntl
import select
import subprocess

from asim_experiments.harness import ROOT

WAITING = 'another setup is running'


def test_a_second_setup_waits_for_the_first():
    lock = ROOT / 'log' / '.asim-setup.lock'
    lock.parent.mkdir(exist_ok=True)
    with open(lock, 'w') as held:
        fcntl.flock(held, fcntl.LOCK_EX)          # as a setup in progress holds it
        waiting = subprocess.Popen(['bash', str(ROOT / 'scripts' / 'setup.sh')],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            # The script says it waits just before it blocks on the lock; an up-to-date setup
            # that ignored the lock would run to its end without that line.
            ready, _, _ = select.select([waiting.stdout], [], [], 60)
            first = waiting.stdout.readline() if ready else ''
            assert WAITING in first, f'no waiting message, first line: {first!r}'
            assert waiting.poll() is None
        finally:
            fcntl.flock(held, fcntl.LOCK_UN)
    rest, _ = waiting.communicate(timeout=600)
    assert waiting.returncode == 0, first + rest
