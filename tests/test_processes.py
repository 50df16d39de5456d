"""The graph's processes as a user (and a harness) sees them: which nodes share a process in
each deployment, and that no node outlives its starter, however the starter dies."""
from __future__ import annotations

import os
import signal
import time

import pytest
from asim_msgs.msg import RobotState

from asim_experiments.procfs import alive
from asim_ros.messages import stamp_ns


def wait_until_gone(pids, timeout: float) -> float:
    """Seconds until none of `pids` runs; raises after `timeout`."""
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        if not any(alive(p) for p in pids):
            return time.monotonic() - start
        time.sleep(0.05)
    left = [p for p in pids if alive(p)]
    raise AssertionError(f'processes {left} still run {timeout} s after their starter was killed')


@pytest.mark.parametrize('compose', ['control', 'none'])
def test_composed_nodes_keep_their_names_and_share_one_process(graph_factory, compose):
    graph, probe = graph_factory('--mode', 'realtime', '--duration', '10', '--no-record', '--no-markers',
                                 '--compose', compose)
    states = probe.record(RobotState, '/asim/robot_state', depth=5000)
    probe.spin_until(lambda: states and stamp_ns(states[-1]) >= 1e9, 120, '1 s of simulation')
    # Node names travel with discovery, which may take a few seconds here.
    probe.spin_until(lambda: {'sim', 'mpc', 'interface', 'wbc'} <= set(probe.node.get_node_names()), 30,
                     'every node of the graph to be discovered')
    pids = graph.node_pids()
    chain = {pids['sim'], pids['interface'], pids['wbc']}
    if compose == 'control':
        assert len(chain) == 1 and pids['mpc'] not in chain, pids
    else:
        assert len(set(pids.values())) == len(pids), pids
    assert graph.wait(120) == 0, graph.log()[-3000:]
    assert 'simulation finished' in graph.log()


@pytest.mark.parametrize('compose', ['control', 'none'])
def test_no_node_outlives_a_killed_run_sh(graph_factory, compose, tmp_path):
    """SIGKILL to run.sh's process group in the middle of a realtime run (what a CI timeout or
    an OOM kill does): run.sh cannot stop anything, yet every node stops by itself."""
    # The whole graph, recorder included, its bag in the test's own folder.
    graph, probe = graph_factory('--mode', 'realtime', '--duration', '120', '--compose', compose,
                                 '--bag-dir', str(tmp_path / 'bags'))
    states = probe.record(RobotState, '/asim/robot_state', depth=5000)
    probe.spin_until(lambda: states and stamp_ns(states[-1]) >= 2e9, 120, '2 s of simulation')
    pids = set(graph.node_pids().values())
    assert len(pids) >= (4 if compose == 'control' else 6), graph.node_pids()
    assert all(alive(p) for p in pids)
    os.killpg(graph.proc.pid, signal.SIGKILL)
    graph.proc.wait(10)
    took = wait_until_gone(pids, 30)
    print(f'every node gone {took:.2f} s after run.sh was killed')
