"""The console scripts of the graph's nodes and the container, interrupted while they load."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from importlib.metadata import entry_points

import pytest

from asim_ros import entry
from asim_ros.graph import NODES


def interrupt_while_loading(tmp_path, code: str) -> tuple[int, str]:
    """Run `code` in a Python process that can import `slow_node`, a module whose import takes
    as long as the test needs (as scipy, pinocchio and MuJoCo take seconds), and send SIGINT once
    that import has begun: (exit status, stderr)."""
    loading = tmp_path / 'loading'
    (tmp_path / 'slow_node.py').write_text(
        f'import pathlib, time\npathlib.Path({str(loading)!r}).touch()\ntime.sleep(60)\n'
        f'class Node: pass\ndef main(args=None): pass\n')
    env = dict(os.environ, PYTHONPATH=f'{tmp_path}{os.pathsep}{os.environ.get("PYTHONPATH", "")}')
    # preexec_fn: a test run started in the background ignores SIGINT, and its children with it
    # (under the launcher, which handles SIGINT itself, the nodes start with its default).
    proc = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 60
        while not loading.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert loading.exists(), proc.communicate(timeout=10)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
        proc.wait()
    return proc.returncode, err


def test_a_container_interrupted_while_loading_its_nodes_says_so_in_one_line(tmp_path):
    status, err = interrupt_while_loading(
        tmp_path, 'import sys; from asim_ros import container; container.main(["--node", "slow_node:Node"])')
    assert 'Traceback' not in err, err
    assert status == entry.INTERRUPTED and 'interrupted while loading its nodes' in err, (status, err)


def test_a_node_interrupted_while_loading_its_module_says_so_in_one_line(tmp_path):
    status, err = interrupt_while_loading(tmp_path, 'from asim_ros import entry; entry.run_main("slow_node", "slow")')
    assert 'Traceback' not in err, err
    assert status == entry.INTERRUPTED and err.strip() == 'slow: interrupted while loading slow_node', (status, err)


@pytest.mark.parametrize('name', sorted(NODES))
def test_each_nodes_console_script_runs_its_module_through_the_entry(name, monkeypatch):
    node = NODES[name]
    scripts = [ep for ep in entry_points(group='console_scripts')
               if ep.name == node.executable and ep.dist.name.replace('-', '_') == node.package]
    assert len(scripts) == 1, scripts
    assert scripts[0].value == f'asim_ros.entry:{node.executable}'
    ran = []
    monkeypatch.setattr(entry, 'run_main', lambda module_name, who, args=None: ran.append((module_name, who)))
    scripts[0].load()()
    assert ran == [(node.module, name)]


def test_each_node_started_without_its_parameter_files_exits_2_naming_a_parameter():
    # as `ros2 run asim_mpc mpc` would start it; all at once, each importing its module meanwhile
    env = dict(os.environ, ROS_DOMAIN_ID=str(200 + os.getpid() % 30), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    procs = {name: subprocess.Popen([sys.executable, '-c', f'import sys; from asim_ros import entry; '
                                     f'sys.exit(entry.{node.executable}())'],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
             for name, node in NODES.items()}
    try:
        outputs = {name: proc.communicate(timeout=120)[0] for name, proc in procs.items()}
    finally:
        for proc in procs.values():
            proc.kill()
            proc.wait()
    for name, proc in procs.items():
        assert proc.returncode == 2, (name, outputs[name])
        assert f'parameter {name}.' in outputs[name] and 'is not set' in outputs[name], outputs[name]
        assert 'Traceback' not in outputs[name], outputs[name]
