"""Intra-process delivery of the composed deployment (asim_ros.intra_process), on real rclpy
nodes and real DDS, in a process of its own (it changes the process's DDS participant)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent('''
    import json, os, sys, time
    from asim_ros import intra_process
    note = intra_process.enable()
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState
    from asim_ros.intra_process import Composable

    rclpy.init()
    outside = rclpy.Context()                    # another DDS participant: another process, as DDS sees it
    rclpy.init(context=outside, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    sender, receiver = Composable('sender'), Composable('receiver')
    got, outside_got, nested = [], [], []
    pub = sender.create_publisher(JointState, '/bus_test', 10)
    sub = receiver.create_subscription(JointState, '/bus_test', lambda m: got.append(m.header.stamp.nanosec), 10)
    raw = []
    receiver.create_subscription(JointState, '/bus_test', raw.append, 10, raw=True)
    listener = rclpy.create_node('listener', context=outside)
    listener.create_subscription(JointState, '/bus_test', lambda m: outside_got.append(m.header.stamp.nanosec), 10)
    executor = EventsExecutor()
    executor.add_node(sender); executor.add_node(receiver)
    outside_executor = EventsExecutor(context=outside)
    outside_executor.add_node(listener)
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() < 3 and time.monotonic() < deadline:   # 2 local, 1 remote
        executor.spin_once(timeout_sec=0.05); outside_executor.spin_once(timeout_sec=0.05)
    msg = JointState()
    for i in range(1, 6):
        msg.header.stamp.nanosec = i
        pub.publish(msg)
        nested.append(len(got))                  # delivered before publish() returned
    deadline = time.monotonic() + 20
    while len(outside_got) < 5 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05); outside_executor.spin_once(timeout_sec=0.05)
    for _ in range(20):                          # anything DDS would deliver twice arrives now
        executor.spin_once(timeout_sec=0.01)
    print(json.dumps({'note': note, 'got': got, 'nested': nested, 'outside': outside_got,
                      'raw': [type(r).__name__ for r in raw],
                      'publishers': receiver.publisher_count(sub)}))
''')


@pytest.fixture(params=['no profile', 'participant.xml'])
def result(request, tmp_path):
    # As a container started by hand, and as run.sh starts one (scripts/network.sh sets the profile).
    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 50), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    if request.param == 'participant.xml':
        from asim_ros.intra_process import PARTICIPANT_PROFILE
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(PARTICIPANT_PROFILE)
    run = subprocess.run([sys.executable, '-c', SCRIPT], capture_output=True, text=True, env=env, timeout=120)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_a_local_subscriber_gets_each_message_once_inside_publish(result):
    assert 'on' in result['note']
    assert result['got'] == [1, 2, 3, 4, 5]          # once each: DDS did not deliver it again
    assert result['nested'] == [1, 2, 3, 4, 5]       # within the publish call
    assert result['raw'] == ['bytes'] * 5            # a raw subscription gets it serialized
    assert result['publishers'] == 1                 # the local publisher counts


def test_another_process_still_gets_every_message_through_dds(result):
    assert sorted(result['outside']) == [1, 2, 3, 4, 5]


def test_the_composed_profile_is_the_participant_profile_with_its_own_endpoints_ignored():
    # Fast DDS takes one profile file, so the writers' settings stand in both files: the same.
    import xml.etree.ElementTree as ET
    from asim_ros.intra_process import PARTICIPANT_PROFILE, PROFILE

    ns = {'dds': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    every, composed = (ET.parse(path).getroot().find('dds:profiles', ns) for path in (PARTICIPANT_PROFILE, PROFILE))
    writers = [[ET.tostring(w) for w in root.findall('dds:data_writer', ns)] for root in (every, composed)]
    assert writers[0] and writers[0] == writers[1]
    assert every.find('dds:participant', ns) is None
    names = [(p.findtext('dds:name', namespaces=ns), p.findtext('dds:value', namespaces=ns))
             for p in composed.iter('{%s}property' % ns['dds'])]
    assert names == [('fastdds.ignore_local_endpoints', 'true')]


def test_a_profile_file_of_the_users_own_is_left_in_place():
    from asim_ros import intra_process
    environ = {'FASTRTPS_DEFAULT_PROFILES_FILE': '/somewhere/profiles.xml'}
    note = intra_process.enable(environ)
    assert 'off' in note and environ['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/somewhere/profiles.xml'
    assert not intra_process.enabled()
