"""The CPU and memory accounting of bench.py and the soak (asim_experiments.procfs), on this
test's own process."""
import math
import os
import subprocess
import sys
import threading
import time

from asim_experiments.bench import CpuWindow
from asim_experiments.procfs import (cpu_seconds, graph_processes, processes_in_domains, status_mb,
                                     thread_cpu_seconds)


def _spin(seconds: float, clock=time.process_time):
    end = clock() + seconds
    while clock() < end:
        pass


def test_cpu_seconds_grow_with_work():
    before = cpu_seconds(os.getpid())
    _spin(0.2)
    assert cpu_seconds(os.getpid()) - before >= 0.15


def test_the_busiest_thread_is_the_one_that_worked():
    worked, release = threading.Event(), threading.Event()

    def work():
        _spin(0.4, time.thread_time)
        worked.set()
        release.wait(10)     # alive at the second mark, as the graph's loop thread is

    busy = threading.Thread(target=work)
    window = CpuWindow({'control': os.getpid()}, 'control')
    window.mark(0.0)
    busy.start()
    try:
        assert worked.wait(10)
        assert thread_cpu_seconds(os.getpid())[busy.native_id] >= 0.35
        window.mark(2.0)         # "2 s of simulation" went by
    finally:
        release.set()
        busy.join(10)
    figures = window.ms_per_sim_second()
    # 0.4 s of CPU in 2 s of simulation: 200 ms per simulated second, most of it that thread's.
    # The kernel scales a process's and each thread's CPU time into clock ticks separately, so the
    # thread may read up to a tick more than its process at each of the two marks: two ticks over
    # the 2 s of simulation, one tick per simulated second.
    tick_ms = 1e3 / os.sysconf('SC_CLK_TCK')
    assert 150 <= figures['loop_thread'] <= figures['control'] + tick_ms
    assert figures['total'] == figures['control']


def test_composed_nodes_are_one_process():
    assert graph_processes({'sim': 10, 'interface': 10, 'wbc': 10, 'mpc': 11, 'recorder': 12}) == \
        {'control': 10, 'mpc': 11, 'recorder': 12}
    assert graph_processes({'sim': 10, 'wbc': 13}) == {'sim': 10, 'wbc': 13}


def test_processes_are_found_by_their_domain():
    # A domain id no graph of the tests uses, so that only this test's child carries it.
    env = dict(os.environ, ROS_DOMAIN_ID='232')
    child = subprocess.Popen([sys.executable, '-c', 'import sys; sys.stdin.read()'], stdin=subprocess.PIPE, env=env)
    try:
        assert processes_in_domains(range(232, 233)) == [child.pid]
        assert child.pid not in processes_in_domains([231, 233])
    finally:
        child.communicate(timeout=10)     # closing its stdin ends it
    assert processes_in_domains([232]) == []


def test_memory_of_a_process_and_of_none():
    resident, peak = status_mb(os.getpid(), 'VmRSS'), status_mb(os.getpid(), 'VmHWM')
    assert 0 < resident <= peak
    assert math.isnan(status_mb(os.getpid(), 'NoSuchField'))
    gone = subprocess.Popen([sys.executable, '-c', 'pass'])
    gone.wait()
    assert math.isnan(status_mb(gone.pid, 'VmRSS'))       # reaped: no /proc entry any more
