"""The sim's realtime loop (SimNode.drive) on real rclpy and real DDS, in a process of its own.

A composed control process on a machine short of CPU finishes each step after its deadline. The
loop must still take the events that come from outside (plans, requests to /asim/push): here an
`idle` that costs more than a control period makes every step late, and a client in another
DDS participant asks /asim/push for an answer. Such a loop cannot keep real time, and its
end-of-run summary says so; the status its diagnostics give (loop_status) is checked on its own.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

from asim_ros.diagnostics import ERROR, OK, WARN
from asim_sim.sim_node import loop_status

SCRIPT = textwrap.dedent('''
    import json, os, threading, time
    import rclpy
    from rclpy.parameter import Parameter
    from asim_msgs.srv import Push
    from asim_ros.config import yaml_parameters
    from asim_ros.node_main import make_executor
    from asim_sim.sim_node import SimNode

    rclpy.init()
    params = dict(yaml_parameters('sim'), mode='realtime', duration=4.0, lockstep_nodes=[''])
    sim = SimNode(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    executor = make_executor()
    executor.add_node(sim)

    def late_step():                         # the deferred work of a busy composed process
        end = time.monotonic() + 1.5e-3
        while time.monotonic() < end:
            pass

    outside = rclpy.Context()
    rclpy.init(context=outside, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    client_node = rclpy.create_node('client', context=outside)
    client = client_node.create_client(Push, '/asim/push')
    answers = []

    def ask():
        from rclpy.executors import SingleThreadedExecutor
        spinner = SingleThreadedExecutor(context=outside)
        spinner.add_node(client_node)
        if not client.wait_for_service(timeout_sec=20):
            return
        for _ in range(3):
            sent = time.monotonic()
            future = client.call_async(Push.Request())      # an empty body pushes nothing
            spinner.spin_until_future_complete(future, timeout_sec=20)
            answers.append(time.monotonic() - sent if future.done() else None)

    asker = threading.Thread(target=ask, daemon=True)
    asker.start()
    sim.drive(executor, late_step)
    asker.join(timeout=30)
    print(json.dumps({'answers': answers, 'steps': sim.step_index, 'overruns': sim.counters['overruns'],
                      'summary': sim.summary()}))
''')


def test_a_realtime_loop_late_on_every_step_still_answers_push():
    env = dict(os.environ, ROS_DOMAIN_ID=str(100 + os.getpid() % 50), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    run = subprocess.run([sys.executable, '-c', SCRIPT], capture_output=True, text=True, env=env, timeout=120)
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result['overruns'] > 0, result            # the loop was really late
    # Every request was answered while the loop ran (before, none was: a late step never spun).
    assert len(result['answers']) == 3 and None not in result['answers'], result
    # Each step costs at least 1.5 ms of a 1 ms period: the loop is behind, and says by how much.
    rtf = float(result['summary'].split('BEHIND real time: ')[1].split(' ')[0])
    assert 0.0 < rtf < 0.7, result['summary']
    assert f"{result['overruns']} stalls over 5 ms" in result['summary'], result['summary']


def test_loop_status_names_the_gravest_problem_first():
    assert loop_status(None, 0.0, None) == (OK, 'running')
    assert loop_status(None, 0.0, (0.99, 1.0)) == (OK, 'running')
    assert loop_status(None, 0.0, (0.71, 1.0)) == (WARN, 'behind real time: 0.71 of it over the last 1.0 s')
    assert loop_status(None, 0.02, (0.71, 1.0)) == (WARN, '2.0% of steps answered late')
    assert loop_status('foot tilted', 0.02, (0.71, 1.0)) == (ERROR, 'balance lost: foot tilted')
