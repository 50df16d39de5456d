"""The recorder node and scripts/replay.sh, each in its own processes and its own ROS domain.

A publisher process (this file run as a script) sends messages of several contract types at 1 kHz;
the recorder process writes them; the bag is then checked message by message with rosbags.
Every wait is on a condition (a line from a process, a message in the bag) with a timeout.
"""
from __future__ import annotations

import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from asim_experiments.harness import ROOT

RECORDER = ROOT / 'install' / 'asim_bag' / 'lib' / 'asim_bag' / 'recorder'
RECORDER_YAML = ROOT / 'src' / 'asim_bag' / 'config' / 'recorder.yaml'
REPLAY = ROOT / 'scripts' / 'replay.sh'
WARMUP_SEC = 2_000_000_000          # header stamp seconds that mark a warm-up message

# topic -> type of what the test publisher sends, all at 1 kHz
PUBLISHED = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/asim/robot_state': 'asim_msgs/msg/RobotState',
    '/asim/momentum_rate': 'asim_msgs/msg/MomentumRate',
    '/asim/joint_torque': 'asim_msgs/msg/JointTorque',
}


# -- messages -------------------------------------------------------------------------------------

def _msg_class(type_name):
    import importlib
    pkg, ns, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{ns}'), name)


def make_message(type_name: str, k: int):
    """Message number k of a topic (k < 0: a warm-up message)."""
    m = _msg_class(type_name)()
    stamp = m.clock if type_name == 'rosgraph_msgs/msg/Clock' else m.header.stamp
    if k < 0:
        stamp.sec, stamp.nanosec = WARMUP_SEC, -k
    else:
        stamp.sec, stamp.nanosec = k // 1000, (k % 1000) * 1_000_000
    x = 0.001 * k
    if type_name == 'sensor_msgs/msg/JointState':
        m.header.frame_id = 'world'
        m.name = ['joint2', 'joint3', 'joint4', 'joint5']
        m.position = [x, -x, 0.5, 1.5]
        m.velocity = [0.1 * x] * 4
        m.effort = [] if k % 2 else [1.0, 2.0, 3.0, 4.0]
    elif type_name == 'asim_msgs/msg/RobotState':
        m.header.frame_id = 'world'
        m.com_x, m.com_z, m.l_x = x, 0.9, -x
        m.cop_x = float('nan') if k % 4 == 0 else x
        m.in_contact = k % 4 != 0
        m.fallen_reason = '' if k % 9 else 'com too low'
    elif type_name == 'asim_msgs/msg/MomentumRate':
        m.k_dot, m.l_x_dot, m.l_z_dot = 0.5, -x, 39.2
        m.x_task = [x, 0.9, 0.0, 0.1, 0.0]
        m.x_lip = [x, 0.9, 0.0, 0.2, 0.0]
        m.plan_stale = k % 3 == 0
    elif type_name == 'asim_msgs/msg/JointTorque':
        m.name = ['joint2', 'joint3', 'joint4', 'joint5']
        m.effort = [x, 2 * x, -x, 10.0]
    return m


def index_of(decoded, type_name) -> int:
    """k of a decoded message, -1 for a warm-up one."""
    stamp = decoded.clock if type_name == 'rosgraph_msgs/msg/Clock' else decoded.header.stamp
    if stamp.sec == WARMUP_SEC:
        return -1
    return stamp.sec * 1000 + stamp.nanosec // 1_000_000


def assert_same(ros_msg, decoded, where='msg'):
    for name in ros_msg.get_fields_and_field_types():
        a, b = getattr(ros_msg, name), getattr(decoded, name)
        if hasattr(a, 'get_fields_and_field_types'):
            assert_same(a, b, f'{where}.{name}')
        elif isinstance(a, float):
            assert a == b or (math.isnan(a) and math.isnan(b)), f'{where}.{name}'
        elif isinstance(a, (str, bool, int)):
            assert a == b, f'{where}.{name}'
        else:
            assert list(a) == list(b), f'{where}.{name}'


# -- the publisher process (this file run as a script) -----------------------------------------

def publisher_main(argv):
    """``publish N RATE [best_effort_topic]``: warm-up messages until "go" on stdin, then N
    messages of each topic at RATE Hz, then "done" once every subscriber acknowledged them."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    n, rate = int(argv[0]), float(argv[1])
    best_effort = set(argv[2:])
    rclpy.init()
    node = rclpy.create_node('test_publisher')
    pubs = []
    for topic, type_name in PUBLISHED.items():
        rel = ReliabilityPolicy.BEST_EFFORT if topic in best_effort else \
            ReliabilityPolicy.RELIABLE
        qos = QoSProfile(depth=100, reliability=rel)
        pubs.append((node.create_publisher(_msg_class(type_name), topic, qos), type_name))
    go = threading.Event()
    quit_ = threading.Event()

    def read_stdin():
        for line in sys.stdin:
            if line.strip() == 'go':
                go.set()
            elif line.strip() == 'exit':
                break
        quit_.set()
        go.set()
    threading.Thread(target=read_stdin, daemon=True).start()
    print('ready', flush=True)
    i = 1
    while not go.wait(0.01):          # warm-up at 100 Hz until the recorder sees every topic
        for pub, type_name in pubs:
            pub.publish(make_message(type_name, -i))
        i += 1
    if quit_.is_set():
        return
    start = time.perf_counter()
    for k in range(n):
        for pub, type_name in pubs:
            pub.publish(make_message(type_name, k))
        if k % 500 == 499:
            print(f'published {k + 1}', flush=True)
        delay = start + (k + 1) / rate - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    acked = all([pub.wait_for_all_acked(Duration(seconds=10)) for pub, _ in pubs])
    print(f'done {n} in {time.perf_counter() - start:.2f} s acked={acked}', flush=True)
    quit_.wait(60)
    node.destroy_node()
    rclpy.shutdown()


# -- process helpers ------------------------------------------------------------------------------

_domain_counter = iter(range(1000))


def unique_domain() -> int:
    # Not the graph tests' range (101..200), not 0: 1..99.
    return 1 + (os.getpid() * 7 + next(_domain_counter)) % 99


class Proc:
    """A child process in its own session, its output collected line by line."""

    def __init__(self, cmd, domain, log_path, stdin=False):
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
        self.log_path = log_path
        self.lines: queue.Queue = queue.Queue()
        self.output: list[str] = []
        self.proc = subprocess.Popen(
            [str(c) for c in cmd], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL, text=True,
            start_new_session=True)
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self):
        with open(self.log_path, 'w') as log:
            for line in self.proc.stdout:
                log.write(line)
                log.flush()
                self.output.append(line)
                self.lines.put(line)

    def wait_line(self, prefix, timeout):
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(f'no line starting {prefix!r} within {timeout} s; output:\n'
                                     + self.text())
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                continue
            if line.startswith(prefix):
                return line

    def send(self, text):
        self.proc.stdin.write(text + '\n')
        self.proc.stdin.flush()

    def text(self):
        return ''.join(self.output)

    def wait(self, timeout):
        return self.proc.wait(timeout=timeout)

    def stop(self):
        """Ends the process whatever state it is in (for finally blocks)."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait(timeout=10)
        if self.proc.stdin:
            try:
                self.proc.stdin.close()
            except OSError:
                pass


def start_recorder(tmp_path, domain, bag_path, *params):
    cmd = [RECORDER, '--ros-args', '--params-file', RECORDER_YAML, '-p', f'bag_path:={bag_path}',
           '-p', 'framework:=test']
    for p in params:
        cmd += ['-p', p]
    return Proc(cmd, domain, tmp_path / 'recorder.log')


def start_publisher(tmp_path, domain, n, rate=1000.0, *best_effort):
    cmd = [sys.executable, __file__, 'publish', n, rate, *best_effort]
    return Proc(cmd, domain, tmp_path / 'publisher.log', stdin=True)


def wait_for_bag(path, condition, timeout, what):
    """Polls the bag being written (the recorder flushes it every 0.5 s) until condition(info)."""
    from asim_bag import bag
    end = time.monotonic() + timeout
    info = None
    while time.monotonic() < end:
        if path.exists():
            try:
                info = bag.BagReader(path).info()
                if condition(info):
                    return info
            except bag.BagReadError:
                pass
        time.sleep(0.1)
    raise AssertionError(f'{what}: not seen in {path} within {timeout} s (last: '
                         f'{info and {t: c.message_count for t, c in info.channels.items()}})')


def all_topics_seen(info):
    return all(info.channels.get(t) and info.channels[t].message_count > 0 for t in PUBLISHED)


def decode_bag(path):
    """{topic: [(k, decoded), ...]} in bag order, read by rosbags from the embedded schemas."""
    from rosbags.highlevel import AnyReader
    out = {t: [] for t in PUBLISHED}
    with AnyReader([Path(path)]) as reader:
        for conn, _, raw in reader.messages():
            if conn.topic in out:
                d = reader.deserialize(raw, conn.msgtype)
                out[conn.topic].append((index_of(d, conn.msgtype), d))
    return out


# -- recorder -------------------------------------------------------------------------------------

pytestmark = pytest.mark.skipif(not RECORDER.exists(), reason='workspace not built')


def _stop_after_run(recorder, publisher, sig):
    """Signal the recorder right after the publisher's last message; both must exit cleanly."""
    recorder.proc.send_signal(sig)
    assert recorder.wait(60) == 0, recorder.text()
    publisher.send('exit')
    assert publisher.wait(30) == 0, publisher.text()


def _record_then_stop(tmp_path, sig, n):
    domain = unique_domain()
    bag_path = tmp_path / 'run.mcap'
    recorder = start_recorder(tmp_path, domain, bag_path)
    publisher = start_publisher(tmp_path, domain, n)
    try:
        recorder.wait_line('recorder: writing', 30)
        publisher.wait_line('ready', 30)
        wait_for_bag(bag_path, all_topics_seen, 60, 'warm-up messages on every topic')
        publisher.send('go')
        done = publisher.wait_line('done', 120)
        assert 'acked=True' in done, done
        _stop_after_run(recorder, publisher, sig)
    finally:
        recorder.stop()
        publisher.stop()
    assert 'Traceback' not in recorder.text()
    return bag_path, recorder


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_recorder_keeps_every_message_until_stopped(tmp_path, sig):
    from asim_bag import bag
    n = 2000
    bag_path, recorder = _record_then_stop(tmp_path, sig, n)
    info = bag.BagReader(bag_path).info()
    assert not info.truncated and info.profile == 'ros2'
    assert info.rosbag2_metadata['custom_data']['framework'] == 'test'
    decoded = decode_bag(bag_path)
    for topic, type_name in PUBLISHED.items():
        real = [(k, d) for k, d in decoded[topic] if k >= 0]
        assert [k for k, _ in real] == list(range(n)), f'{topic}: missing or reordered'
        for k, d in real[::97] + real[-3:]:
            assert_same(make_message(type_name, k), d, f'{topic}[{k}]')
        ch = info.channels[topic]
        assert ch.type_name == type_name and ch.offered_qos[0]['reliability'] == 'reliable'
    # file order is reception order
    times = [m.log_time for m in bag.BagReader(bag_path).messages()]
    assert times == sorted(times)
    assert 'closed' in recorder.text()


def test_recorder_killed_hard_leaves_a_readable_truncated_bag(tmp_path):
    from asim_bag import bag
    domain = unique_domain()
    bag_path = tmp_path / 'killed.mcap'
    recorder = start_recorder(tmp_path, domain, bag_path)
    publisher = start_publisher(tmp_path, domain, 20000)
    try:
        recorder.wait_line('recorder: writing', 30)
        publisher.wait_line('ready', 30)
        wait_for_bag(bag_path, all_topics_seen, 60, 'warm-up messages on every topic')
        publisher.send('go')
        wait_for_bag(bag_path, lambda i: i.channels['/joint_states'].message_count > 1500, 60,
                     'recording under way')
        os.killpg(recorder.proc.pid, signal.SIGKILL)
        assert recorder.wait(10) == -signal.SIGKILL
    finally:
        recorder.stop()
        publisher.stop()

    reader = bag.BagReader(bag_path)
    messages = list(reader.messages())
    assert reader.truncated
    assert 'without the MCAP footer' in reader.problem or 'cut' in reader.problem
    assert len(messages) > 1500
    info = bag.BagReader(bag_path).info()
    assert info.truncated and info.message_count == len(messages)

    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.EMPTY)
    for ch in info.channels.values():
        store.register(get_types_from_msg(ch.definition, ch.type_name))
    by_topic = {t: [] for t in PUBLISHED}
    for m in messages:
        if m.topic in by_topic:
            d = store.deserialize_cdr(m.data, m.type_name)
            by_topic[m.topic].append((index_of(d, m.type_name), d))
    for topic, type_name in PUBLISHED.items():
        real = [(k, d) for k, d in by_topic[topic] if k >= 0]
        assert real, topic
        # what is there is a gap-free beginning of what was sent
        assert [k for k, _ in real] == list(range(len(real))), topic
        k, d = real[-1]
        assert_same(make_message(type_name, k), d, f'{topic}[{k}]')

    # replay says that the bag is truncated, without a traceback
    out = subprocess.run([str(REPLAY), str(bag_path), '--rate', '1000', '--delay', '0',
                          '--topics', '/joint_states'], capture_output=True, text=True,
                         timeout=120, env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))
    assert out.returncode == 0, out.stderr
    assert 'TRUNCATED' in out.stderr and 'Traceback' not in out.stderr + out.stdout


def test_recorder_follows_a_best_effort_publisher(tmp_path):
    from asim_bag import bag
    domain = unique_domain()
    bag_path = tmp_path / 'be.mcap'
    recorder = start_recorder(tmp_path, domain, bag_path)
    publisher = start_publisher(tmp_path, domain, 300, 200.0, '/asim/momentum_rate')
    try:
        recorder.wait_line('recorder: writing', 30)
        publisher.wait_line('ready', 30)
        recorder.wait_line('[WARN]', 30)   # the reader is re-created best effort
        wait_for_bag(bag_path, all_topics_seen, 60, 'warm-up messages on every topic')
        publisher.send('go')
        publisher.wait_line('done', 60)
        _stop_after_run(recorder, publisher, signal.SIGINT)
    finally:
        recorder.stop()
        publisher.stop()
    assert 'best effort' in recorder.text()
    decoded = decode_bag(bag_path)
    got = [k for k, _ in decoded['/asim/momentum_rate'] if k >= 0]
    assert len(got) >= 270 and got == sorted(got)    # best effort: a loss is allowed, not order
    info = bag.BagReader(bag_path).info()
    assert info.channels['/asim/momentum_rate'].offered_qos[0]['reliability'] == 'best_effort'


def test_recorder_refuses_to_overwrite_a_bag(tmp_path):
    bag_path = tmp_path / 'exists.mcap'
    bag_path.write_bytes(b'precious')
    recorder = start_recorder(tmp_path, unique_domain(), bag_path)
    try:
        assert recorder.wait(60) == 1
    finally:
        recorder.stop()
    assert 'exists' in recorder.text() and 'Traceback' not in recorder.text()
    assert bag_path.read_bytes() == b'precious'


# -- replay ---------------------------------------------------------------------------------------

def _write_replay_bag(path, n=100, period_ns=10_000_000):
    """/clock, /joint_states and /asim/robot_state every period_ns; returns {topic: [bytes]}."""
    from rclpy.serialization import serialize_message

    from asim_bag import bag
    from asim_ros.config import yaml_parameters
    sent = {'/clock': [], '/joint_states': [], '/asim/robot_state': []}
    t0 = 1_800_000_000_000_000_000
    with bag.BagWriter(path, **bag.writer_arguments(yaml_parameters('recorder'))) as w:
        cids = {t: w.add_topic(t, PUBLISHED[t], [bag.qos_profile(depth=100)]) for t in sent}
        for k in range(n):
            for j, topic in enumerate(sent):
                data = serialize_message(make_message(PUBLISHED[topic], k))
                w.write(cids[topic], data, t0 + k * period_ns + j * 1000)
                sent[topic].append(data)
    return sent


def test_replay_republishes_recorded_bytes_with_scaled_timing(tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    bag_path = tmp_path / 'replay.mcap'
    sent = _write_replay_bag(bag_path)      # 1 s of data
    domain = unique_domain()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    received = {t: [] for t in sent}
    replay = None
    try:
        node = rclpy.create_node('replay_probe', context=context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        for topic in received:
            node.create_subscription(
                _msg_class(PUBLISHED[topic]), topic,
                lambda data, t=topic: received[t].append((time.monotonic(), data)), qos,
                raw=True)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        replay = Proc([REPLAY, bag_path, '--rate', '2', '--topics', '/joint_states',
                       '--delay', '20'], domain, tmp_path / 'replay.log')
        end = time.monotonic() + 60
        while replay.proc.poll() is None and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        assert replay.proc.poll() == 0, replay.text()
        settle = time.monotonic() + 5      # what is still in flight after the replay ended
        while len(received['/joint_states']) < 100 and time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.01)
    finally:
        if replay is not None:
            replay.stop()
        rclpy.shutdown(context=context)
    js = received['/joint_states']
    assert [data for _, data in js] == sent['/joint_states']    # byte for byte, in order
    assert len(received['/clock']) == 100          # /clock comes along with --topics
    assert received['/asim/robot_state'] == []    # not selected
    span = js[-1][0] - js[0][0]                    # 0.99 s of bag at rate 2
    assert 0.3 < span < 1.2, span
    assert 'Traceback' not in replay.text()


def test_replay_command_line_and_bad_input_without_traceback(tmp_path):
    bag_path = tmp_path / 'small.mcap'
    _write_replay_bag(bag_path, n=5)
    env = dict(os.environ, ROS_DOMAIN_ID=str(unique_domain()))
    empty = tmp_path / 'empty'
    empty.mkdir()

    def run(*args):
        return subprocess.run([str(REPLAY), *map(str, args)], capture_output=True, text=True,
                              timeout=60, env=env)

    out = run('--help')
    assert out.returncode == 0
    for option in ('--rate', '--topics', '--start', '--loop', '--network', '--peer', '--transport'):
        assert option in out.stdout
    # The network options are run.sh's, refused the same way before anything is replayed.
    for args, expected in [((bag_path, '--network', 'moon'), '--network must be localhost or subnet'),
                           ((bag_path, '--transport', 'udp'), '--transport udp needs'),
                           ((bag_path, '--peer', 'no_such/host'), '--peer takes')]:
        out = run(*args)
        assert out.returncode == 2 and expected in out.stderr, (args, out.stderr)
    for args, expected in [((tmp_path / 'missing.mcap',), 'no such file'),
                           ((bag_path, '--topics', '/nope'), 'not in the bag'),
                           ((bag_path, '--start', '100', '--delay', '0'), 'no messages after'),
                           ((empty,), 'neither metadata.yaml nor .mcap')]:
        out = run(*args)
        assert out.returncode == 1, (args, out.stderr)
        assert expected in out.stderr, (args, out.stderr)
        assert 'Traceback' not in out.stderr + out.stdout
    out = run(bag_path, '--rate', '0')
    assert out.returncode == 2 and 'positive' in out.stderr
    out = run('--topics', '/joint_states', bag_path, '--rate', '1000', '--delay', '0')
    assert out.returncode == 0 and 'published 10 messages' in out.stderr, out.stderr


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == 'publish':
        publisher_main(sys.argv[2:])
