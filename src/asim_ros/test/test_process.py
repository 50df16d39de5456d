"""What a node's process asks of the OS (asim_ros.process), checked on real processes."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from asim_ros import process
from asim_ros.process import Role, split_cores


def test_the_chain_gets_the_last_core_and_the_others_the_rest():
    assert split_cores([0, 1]) == ({1}, {0})
    assert split_cores([3, 0, 2, 1]) == ({3}, {0, 1, 2})
    assert split_cores([0]) == ({0}, {0})          # one core: everything shares it


def test_an_unknown_role_is_refused():
    with pytest.raises(ValueError, match='unknown process role'):
        Role('realtime')


def run_python(code: str, **env) -> str:
    out = subprocess.run([sys.executable, '-c', textwrap.dedent(code)], capture_output=True, text=True,
                         env=dict(os.environ, **env), timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_a_background_process_yields_its_priority_and_leaves_the_chain_its_core():
    cores = len(os.sched_getaffinity(0))
    out = run_python('''
        import os
        from asim_ros.process import prepare
        before = os.nice(0)
        notes = prepare()
        print(os.nice(0) - before, sorted(os.sched_getaffinity(0)), notes)
    ''', ASIM_ROLE='background')
    step, affinity = out.split(' ', 1)
    assert int(step) == 10
    if cores >= 2:
        assert str(max(os.sched_getaffinity(0))) not in affinity.split(']')[0]


def test_the_control_loop_thread_alone_takes_the_chain_core():
    allowed = sorted(os.sched_getaffinity(0))
    out = json.loads(run_python('''
        import json, os, threading
        from asim_ros.process import Role
        role = Role('control')
        role.prepare()
        seen = []
        # A thread started before the loop, as DDS's are, and one the loop thread starts after.
        t = threading.Thread(target=lambda: seen.append(sorted(os.sched_getaffinity(0))))
        t.start(); t.join()
        notes = role.enter_loop()
        print(json.dumps({'loop': sorted(os.sched_getaffinity(0)), 'dds': seen[0], 'notes': notes}))
    ''', ASIM_ROLE='control'))
    notes = ' '.join(out['notes'])
    if len(allowed) >= 2:
        assert out['loop'] == [allowed[-1]] and allowed[-1] not in out['dds']
        assert 'SCHED_FIFO' in notes or 'not permitted' in notes   # granted, or said why not
    else:
        assert 'one core only' in notes


def test_the_planner_loop_thread_gets_real_time_priority_below_the_chain():
    allowed = sorted(os.sched_getaffinity(0))
    out = json.loads(run_python('''
        import json, os
        from asim_ros.process import CONTROL_FIFO_PRIORITY, DDS_FIFO_PRIORITY, Role
        role = Role('planner')
        notes = role.prepare() + role.enter_loop()
        fifo = os.sched_getscheduler(0) == os.SCHED_FIFO
        print(json.dumps({'cores': sorted(os.sched_getaffinity(0)), 'fifo': fifo, 'notes': notes,
                          'below': os.sched_getparam(0).sched_priority < min(CONTROL_FIFO_PRIORITY, DDS_FIFO_PRIORITY)}))
    ''', ASIM_ROLE='planner'))
    notes = ' '.join(out['notes'])
    if len(allowed) >= 2:
        assert allowed[-1] not in out['cores']          # the chain's core stays the chain's
        assert (out['fifo'] and out['below']) or 'not permitted' in notes
    else:
        assert not out['fifo'] and 'one core only' in notes


def running(pid: int) -> bool:
    """Runs (a zombie has exited and only waits to be reaped)."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(') ', 1)[1][0] != 'Z'
    except FileNotFoundError:
        return False


CHILD = """
import os, time
from asim_ros.process import prepare
prepare()
print(os.getpid(), flush=True)
time.sleep(120)
"""
STARTER = """
import os, subprocess, sys, time
subprocess.Popen([sys.executable, sys.argv[1]], env=dict(os.environ, ASIM_LAUNCHER_PID=str(os.getpid())))
time.sleep(120)
"""


def test_a_node_stops_when_its_starter_is_killed(tmp_path):
    """The starter (standing in for run.sh) starts a child that asks to stop with it, then is
    killed with SIGKILL: the child gets SIGTERM from the kernel and exits."""
    (tmp_path / 'child.py').write_text(CHILD)
    (tmp_path / 'starter.py').write_text(STARTER)
    starter = subprocess.Popen([sys.executable, str(tmp_path / 'starter.py'), str(tmp_path / 'child.py')],
                               stdout=subprocess.PIPE, text=True)
    child_pid = int(starter.stdout.readline())
    os.kill(starter.pid, signal.SIGKILL)
    starter.wait(10)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        if not running(child_pid):
            break
        time.sleep(0.05)
    else:
        os.kill(child_pid, signal.SIGKILL)
        pytest.fail('the child outlived its killed starter by 10 s')


def test_a_node_whose_starter_is_already_gone_exits_at_once():
    out = subprocess.run([sys.executable, '-c', 'from asim_ros.process import prepare; prepare()'],
                         capture_output=True, text=True, env=dict(os.environ, ASIM_LAUNCHER_PID='1'),
                         timeout=60)
    assert out.returncode != 0 and 'is gone' in out.stderr


@pytest.mark.parametrize('role_name', ['control', 'planner'])
def test_on_one_core_the_chain_shares_it_at_normal_priority(role_name):
    if not os.path.exists('/usr/bin/taskset'):
        pytest.skip('taskset (util-linux) is not installed')
    first = min(os.sched_getaffinity(0))
    out = subprocess.run(['taskset', '-c', str(first), sys.executable, '-c', textwrap.dedent('''
        import json, os, sys
        from asim_ros.process import Role
        role = Role(sys.argv[1])
        notes = role.prepare() + role.enter_loop()
        print(json.dumps({'cores': sorted(os.sched_getaffinity(0)),
                          'policy': os.sched_getscheduler(0) == os.SCHED_OTHER, 'notes': notes}))
    '''), role_name], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result['cores'] == [first] and result['policy']
    assert any('one core only' in note for note in result['notes'])


def test_running_tells_a_live_process_from_an_exited_one():
    gone = subprocess.Popen([sys.executable, '-c', 'pass'])
    gone.wait()
    assert process.running(os.getpid())
    assert not process.running(gone.pid)
