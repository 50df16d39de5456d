"""The worker processes of the push sweep (asim_experiments.push_sweep.in_parallel) and what
stopping a sweep leaves behind: every worker's result or its failure, never a wait without end,
and no graph left running after Ctrl-C or SIGTERM."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from asim_experiments.procfs import alive, command_line, processes_in_domains
from asim_experiments.push_sweep import in_parallel
from asim_experiments.harness import ROOT

SWEEP = ROOT / 'scripts' / 'push_sweep.py'


# Workers run in spawned processes, which import them from this module by name.
def answers(name: str, value: int, queue) -> dict:
    queue.put(f'{name} working')
    return {name: value}


def fails(name: str, queue) -> dict:
    raise RuntimeError(f'{name}: the graph went away')


def dies(name: str, queue) -> dict:
    os._exit(3)


def sleeps(name: str, pid_file: str, queue) -> dict:
    Path(pid_file).write_text(str(os.getpid()))
    time.sleep(600)
    return {name: 0}


def one_sleeps_the_other_fails(name: str, pid_file: str, queue) -> dict:
    if name == 'a':
        return sleeps(name, pid_file, queue)
    deadline = time.monotonic() + 60
    while not Path(pid_file).exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    return fails(name, queue)


def test_every_worker_answers_with_its_lines_printed(capsys):
    results = in_parallel(answers, [('a', 1), ('b', 2)], time.monotonic())
    assert results == {'a': 1, 'b': 2}
    out = capsys.readouterr().out
    assert 'a working' in out and 'b working' in out


def test_a_failing_worker_stops_the_others(tmp_path):
    pid_file = tmp_path / 'pid'
    with pytest.raises(RuntimeError, match='b: the graph went away'):
        # The failure waits for the sleeper to have started, so that there is one to stop.
        in_parallel(one_sleeps_the_other_fails, [('a', str(pid_file)), ('b', str(pid_file))], time.monotonic())
    assert not alive(int(pid_file.read_text()))


def test_a_worker_that_dies_without_a_word_is_an_error():
    with pytest.raises(RuntimeError, match='the x worker exited with status 3 without a result'):
        in_parallel(dies, [('x',)], time.monotonic())


@pytest.mark.parametrize('how', ['ctrl-c', 'sigterm'])
def test_a_stopped_sweep_leaves_no_graph_running(tmp_path, how):
    # Domains of their own (ASIM_DOMAIN_RANGE), so that what is left running can be found by them.
    lo = 201 + 2 * (os.getpid() % 15)
    domains = range(lo, lo + 2)
    env = dict(os.environ, ASIM_DOMAIN_RANGE=f'{lo}-{lo + 1}', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    out = tmp_path / 'out'
    proc = subprocess.Popen([sys.executable, str(SWEEP), '--random', '20', '--seed', '5', '--out', str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            start_new_session=True)
    try:
        seen = []
        for line in proc.stdout:      # the first trial's line: both graphs are up and pushing
            seen.append(line)
            if '1/20' in line:
                break
        assert processes_in_domains(domains), ''.join(seen)
        if how == 'ctrl-c':           # a terminal's Ctrl-C goes to the whole foreground group
            os.killpg(proc.pid, signal.SIGINT)
        else:                         # a job runner's stop: the sweep's own process only
            proc.send_signal(signal.SIGTERM)
        rest, _ = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode != 0, ''.join(seen) + rest
    assert not (out / 'random_pushes.json').exists()
    # A node killed in the teardown may still be exiting as the sweep returns (a loaded machine
    # once showed three); none may outlive it by more than a few seconds.
    deadline = time.monotonic() + 5.0
    while processes_in_domains(domains) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = {pid: command_line(pid) for pid in processes_in_domains(domains)}
    assert not left, ''.join(seen) + rest + f'\nleft running: {left}'
