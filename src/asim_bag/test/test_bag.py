"""asim_bag.bag: bags written in rosbag2's MCAP layout and read back by an independent reader
(the ``rosbags`` library, with its own CDR decoder), and bags cut short read as far as they go."""
from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from asim_msgs.msg import (Certificate, JointTorque, LipTrajectory, MomentumRate, PushEvent,
                           RobotState)
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from asim_bag import bag
from asim_ros.config import yaml_parameters

SEP = '=' * 80
T0 = 1_700_000_000_000_000_000      # ns, log time of the first message
STEP = 1_000_000                    # 1 kHz
RECORDER = yaml_parameters('recorder')   # the recorder's bag settings (config/recorder.yaml)


# -- messages of every asim message type with values that exercise the encoding ------------------------

def _stamp(msg, k):
    msg.header.stamp.sec = k // 1000
    msg.header.stamp.nanosec = (k % 1000) * 1_000_000
    msg.header.frame_id = 'world'


def make_message(type_name: str, k: int):
    x = 0.001 * k
    if type_name == 'rosgraph_msgs/msg/Clock':
        m = Clock()
        m.clock.sec, m.clock.nanosec = k // 1000, (k % 1000) * 1_000_000
    elif type_name == 'sensor_msgs/msg/JointState':
        m = JointState()
        _stamp(m, k)
        m.name = ['joint2', 'joint3', 'joint4', 'joint5']
        m.position = [x, -x, 2 * x, math.pi]
        m.velocity = [] if k % 2 else [1.0, 2.0, 3.0, 4.0]   # empty and full sequences
        m.effort = [float(k)] * 4
    elif type_name == 'asim_msgs/msg/RobotState':
        m = RobotState()
        _stamp(m, k)
        m.com_x, m.com_z, m.k, m.l_x = x, 0.9 + x, -x, 1e-12 * k
        m.cop_x = float('nan') if k % 3 == 0 else x    # NaN without contact
        m.cop_margin = -0.25
        m.in_contact = k % 3 != 0
        m.fallen = k % 5 == 0
        m.fallen_reason = 'foot tilt' if m.fallen else ''
    elif type_name == 'asim_msgs/msg/PushEvent':
        m = PushEvent()
        _stamp(m, k)
        m.body = 'link3'
        m.force.x, m.force.z = 40.0 + k, -1.5
        m.point.x = 0.05
        m.start.sec, m.start.nanosec = 2, 500_000_000
        m.duration = 0.1
        m.impulse.x = m.force.x * m.duration
    elif type_name == 'asim_msgs/msg/LipTrajectory':
        m = LipTrajectory()
        _stamp(m, k)
        m.framework = 'proposed'
        m.mass, m.com_height, m.omega = 4.0, 0.9, math.sqrt(9.81 / 0.9)
        m.t = [0.04 * i for i in range(26)]
        m.lip_x = [x + 0.001 * i for i in range(26)]
        m.lip_l_x = [0.1 * i for i in range(26)]
        m.u_lip = [0.002 * i for i in range(25)]
        if k % 2:
            m.task_x = [x] * 26
            m.task_k_dot = [0.5] * 25
        m.solver_status = 'solved'
        m.iterations = 40 + k
        m.solve_time_ms = 0.35
        m.converged = True
    elif type_name == 'asim_msgs/msg/MomentumRate':
        m = MomentumRate()
        _stamp(m, k)
        m.k_dot, m.l_x_dot, m.l_z_dot = 0.1, -2.0 * x, 39.2
        m.x_task = [x, 0.9, 0.0, 0.1, 0.0]
        m.x_lip = [x, 0.9, 0.0, 0.2, 0.0]
        m.u_lip = 0.01
        m.plan_stamp.sec = 1
        m.plan_stale = k % 7 == 0
    elif type_name == 'asim_msgs/msg/Certificate':
        m = Certificate()
        _stamp(m, k)
        m.error, m.v, m.bound, m.lambda_rate = 0.002, 0.003, 0.01, 2.5
        m.holds = True
        m.bound_start.sec = 3
        m.restart_reason = 'push'
    elif type_name == 'asim_msgs/msg/JointTorque':
        m = JointTorque()
        _stamp(m, k)
        m.name = ['joint2', 'joint3', 'joint4', 'joint5']
        m.effort = [x, -x, 10.0, -10.0]
    else:
        raise ValueError(type_name)
    return m


TOPICS = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/asim/robot_state': 'asim_msgs/msg/RobotState',
    '/asim/push_event': 'asim_msgs/msg/PushEvent',
    '/asim/lip_trajectory': 'asim_msgs/msg/LipTrajectory',
    '/asim/momentum_rate': 'asim_msgs/msg/MomentumRate',
    '/asim/certificate': 'asim_msgs/msg/Certificate',
    '/asim/joint_torque': 'asim_msgs/msg/JointTorque',
}


def assert_same(ros_msg, decoded, where='msg'):
    """A rclpy message equals what rosbags decoded, field by field (NaN equals NaN)."""
    for name in ros_msg.get_fields_and_field_types():
        a, b = getattr(ros_msg, name), getattr(decoded, name)
        here = f'{where}.{name}'
        if hasattr(a, 'get_fields_and_field_types'):
            assert_same(a, b, here)
        elif isinstance(a, float):
            assert (math.isnan(a) and math.isnan(b)) or a == b, here
        elif isinstance(a, (str, bool, int)):
            assert a == b, here
        else:   # sequences and arrays: array.array, numpy arrays, lists
            a, b = list(a), list(b)
            assert len(a) == len(b), here
            for i, (u, v) in enumerate(zip(a, b)):
                if hasattr(u, 'get_fields_and_field_types'):
                    assert_same(u, v, f'{here}[{i}]')
                else:
                    assert u == v or (u != u and v != v), f'{here}[{i}]'


def write_sample_bag(path, n=120, layout='file', compression='zstd', flush_every=None):
    """n messages of every asim message type, interleaved at 1 kHz; returns what was written, in order."""
    written = []
    with bag.BagWriter(path, **dict(bag.writer_arguments(RECORDER), layout=layout, compression=compression),
                       custom_data={'framework': 'proposed'}) as w:
        cids = {topic: w.add_topic(topic, type_name, [bag.qos_profile(depth=100)])
                for topic, type_name in TOPICS.items()}
        t = T0
        for k in range(n):
            for topic, type_name in TOPICS.items():
                msg = make_message(type_name, k)
                data = bag.cdr(msg)
                w.write(cids[topic], data, log_time=t, publish_time=t - 50_000, sequence=k + 1)
                written.append((topic, type_name, t, k, msg, data))
                t += STEP // len(TOPICS)
            if flush_every and (k + 1) % flush_every == 0:
                w.flush()
    return written


@pytest.fixture(scope='module')
def asim_typestore():
    """rosbags' Jazzy types plus asim_msgs, registered from the installed .msg files."""
    store = get_typestore(Stores.ROS2_JAZZY)
    msg_dir = Path(bag._share_dir('asim_msgs', bag._prefixes(None))) / 'msg'
    types = {}
    for path in sorted(msg_dir.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'asim_msgs/msg/{path.stem}'))
    store.register(types)
    return store


# -- message definitions -------------------------------------------------------------------------

def _msg_text(type_name):
    return bag._definition_file(type_name, '.msg', bag._prefixes(None)).read_text()


def test_full_definition_is_rosbag2s_concatenation():
    encoding, text = bag.message_definition('asim_msgs/msg/PushEvent')
    assert encoding == 'ros2msg'
    # The file itself, then each dependency once, depth first, sorted by name; Header's own
    # builtin_interfaces/Time is not repeated because PushEvent already brought it in.
    expected = _msg_text('asim_msgs/msg/PushEvent')
    for dep in ['builtin_interfaces/Time', 'geometry_msgs/Point', 'geometry_msgs/Vector3',
                'std_msgs/Header']:
        expected += f'\n{SEP}\nMSG: {dep}\n' + _msg_text(dep)
    assert text == expected


@pytest.mark.parametrize('type_name', sorted(set(TOPICS.values())) + [
    'diagnostic_msgs/msg/DiagnosticArray', 'visualization_msgs/msg/MarkerArray'])
def test_full_definition_alone_defines_every_nested_type(type_name):
    _, text = bag.message_definition(type_name)
    sections = [line[5:] for line in text.splitlines() if line.startswith('MSG: ')]
    assert len(sections) == len(set(sections))
    store = get_typestore(Stores.EMPTY)    # knows nothing: everything must come from the text
    store.register(get_types_from_msg(text, type_name))
    assert type_name in store.types
    for dep in sections:
        assert bag.normalize_type_name(dep) in store.types


def test_unknown_type_is_reported():
    with pytest.raises(bag.MessageDefinitionError, match='no_such_pkg'):
        bag.message_definition('no_such_pkg/msg/Nothing')


def test_type_hash_comes_from_the_installed_type_description():
    h = bag.type_description_hash('asim_msgs/msg/RobotState')
    assert h.startswith('RIHS01_') and len(h) == 7 + 64
    assert bag.type_description_hash('no_such_pkg/msg/Nothing') == ''


# -- round trips through rosbags ---------------------------------------------------------------

@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_file_bag_round_trip_through_rosbags(tmp_path, asim_typestore, compression):
    path = tmp_path / 'run.mcap'
    written = write_sample_bag(path, n=60, compression=compression)

    with Rosbag2Reader(path) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == TOPICS
        assert all(c.msgcount == 60 for c in conns.values())
        qos = conns['/joint_states'].ext.offered_qos_profiles
        assert len(qos) == 1 and qos[0].depth == 100 and qos[0].reliability.name == 'RELIABLE'
        got = list(reader.messages())
    assert len(got) == len(written)
    for (conn, stamp, raw), (topic, type_name, t, k, msg, data) in zip(got, written):
        assert (conn.topic, stamp, raw) == (topic, t, data)
        assert_same(msg, asim_typestore.deserialize_cdr(raw, type_name), f'{topic}[{k}]')


def test_embedded_definitions_suffice_to_decode(tmp_path):
    """AnyReader builds its types only from the schemas in the bag (an empty store otherwise)."""
    path = tmp_path / 'run.mcap'
    written = write_sample_bag(path, n=20)
    with AnyReader([path]) as reader:
        got = [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()]
    assert [g[0] for g in got] == [w[0] for w in written]
    for (topic, decoded), w in zip(got, written):
        assert_same(w[4], decoded, topic)


def test_directory_bag_has_rosbag2_metadata_yaml(tmp_path):
    path = tmp_path / 'run_dir'
    written = write_sample_bag(path, n=30, layout='directory')
    assert sorted(p.name for p in path.iterdir()) == ['metadata.yaml', 'run_dir_0.mcap']
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == ['run_dir_0.mcap']
    assert meta['message_count'] == len(written)
    assert meta['starting_time']['nanoseconds_since_epoch'] == T0
    assert meta['duration']['nanoseconds'] == written[-1][2] - T0
    assert meta['ros_distro'] == 'jazzy'
    assert meta['custom_data'] == {'framework': 'proposed'}
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert set(topics) == set(TOPICS)
    for name, entry in topics.items():
        tm = entry['topic_metadata']
        assert tm['type'] == TOPICS[name] and tm['serialization_format'] == 'cdr'
        assert entry['message_count'] == 30
        assert tm['offered_qos_profiles'][0]['history'] == 'keep_last'
        assert tm['type_description_hash'] == bag.type_description_hash(TOPICS[name])
    # rosbags reads the directory through metadata.yaml and checks every type hash given there
    # against the hash it computes from the embedded definitions.
    with AnyReader([path]) as reader:
        assert all(c.digest.startswith('RIHS01_') for c in reader.connections)
        decoded = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert len(decoded) == len(written)
    for w, d in zip(written, decoded):
        assert_same(w[4], d, w[0])


def test_file_carries_rosbag2_metadata_record_and_channel_metadata(tmp_path):
    path = tmp_path / 'run.mcap'
    written = write_sample_bag(path, n=10)
    info = bag.BagReader(path).info()
    assert not info.truncated and info.profile == 'ros2'
    assert info.message_count == len(written)
    assert (info.start_time, info.end_time) == (T0, written[-1][2])
    meta = info.rosbag2_metadata
    # every key rosbag2's YAML decoder requires for metadata version 9
    for key in ['version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
                'topics_with_message_count', 'compression_format', 'compression_mode',
                'relative_file_paths', 'files', 'custom_data', 'ros_distro']:
        assert key in meta, key
    assert meta['relative_file_paths'] == ['run.mcap']
    for topic, ch in info.channels.items():
        assert ch.message_encoding == 'cdr' and ch.schema_encoding == 'ros2msg'
        assert ch.type_name == TOPICS[topic] and ch.message_count == 10
        assert ch.definition == bag.message_definition(TOPICS[topic])[1]
        assert ch.type_hash == bag.type_description_hash(TOPICS[topic])
        assert ch.offered_qos == [bag.qos_profile(depth=100)]


def test_reader_gives_back_times_sequences_and_bytes(tmp_path):
    path = tmp_path / 'run.mcap'
    written = write_sample_bag(path, n=15)
    info, got = bag.read_bag(path, topics=['/asim/robot_state', '/clock'])
    assert not info.truncated
    expected = [w for w in written if w[0] in ('/asim/robot_state', '/clock')]
    assert [(m.topic, m.log_time, m.publish_time, m.sequence, m.data) for m in got] == \
        [(w[0], w[2], w[2] - 50_000, w[3] + 1, w[5]) for w in expected]


def test_existing_bag_is_never_overwritten(tmp_path):
    path = tmp_path / 'run.mcap'
    write_sample_bag(path, n=1)
    with pytest.raises(FileExistsError):
        bag.BagWriter(path, **bag.writer_arguments(RECORDER))
    with pytest.raises(ValueError):
        bag.BagWriter(tmp_path / 'run.bag', **bag.writer_arguments(RECORDER))


def test_default_bag_name():
    import datetime as dt
    when = dt.datetime(2026, 3, 4, 5, 6, 7)
    assert bag.default_bag_path('bags', 'standard', when, layout='file') == \
        Path('bags/20260304-050607_standard.mcap')


# -- truncated bags ------------------------------------------------------------------------------

def _cut_copy(src: Path, dst: Path, size: int) -> Path:
    with open(src, 'rb') as f:
        dst.write_bytes(f.read(size))
    return dst


def _chunk_ends(path: Path):
    """Byte offsets just after each chunk's message indexes (where a kill can leave a file)."""
    import struct
    ends, pos, data = [], 8, path.read_bytes()
    while pos + 9 <= len(data):
        op, length = struct.unpack_from('<BQ', data, pos)
        pos += 9 + length
        if op == 0x07 and (pos + 9 > len(data) or data[pos] != 0x07):  # last index of a chunk
            ends.append(pos)
        if op == 0x0F:    # data end
            break
    return ends


def test_truncated_bag_is_read_up_to_the_cut_and_flagged(tmp_path, asim_typestore):
    full = tmp_path / 'full.mcap'
    written = write_sample_bag(full, n=100, flush_every=10)     # 10 chunks of 80 messages
    per_chunk = 10 * len(TOPICS)
    ends = _chunk_ends(full)
    assert len(ends) == 10

    reader = bag.BagReader(full)
    assert len(list(reader.messages())) == len(written) and not reader.truncated

    cases = {
        'inside chunk 4': (ends[2] + 100, 3 * per_chunk),
        'right after chunk 6': (ends[5], 6 * per_chunk),
        'inside a record header': (ends[5] + 4, 6 * per_chunk),
        'in the summary': (full.stat().st_size - 200, len(written)),
        'without the closing magic': (full.stat().st_size - 8, len(written)),
    }
    for what, (size, n_readable) in cases.items():
        cut = _cut_copy(full, tmp_path / f'cut_{size}.mcap', size)
        reader = bag.BagReader(cut)
        got = list(reader.messages())
        assert reader.truncated, what
        assert reader.problem and cut.name in reader.problem, what
        assert len(got) == n_readable, what
        for m, w in zip(got, written):     # a prefix of what was written, intact
            assert (m.topic, m.log_time, m.data) == (w[0], w[2], w[5]), what
            assert_same(w[4], asim_typestore.deserialize_cdr(m.data, w[1]), what)
        info = bag.BagReader(cut).info()
        assert info.truncated and info.message_count == n_readable, what
        assert sum(c.message_count for c in info.channels.values()) == n_readable, what


def test_bag_cut_before_any_chunk_has_no_messages_but_is_not_an_error(tmp_path):
    full = tmp_path / 'full.mcap'
    write_sample_bag(full, n=5)
    for size in (0, 5, 8, 40):
        cut = _cut_copy(full, tmp_path / f'cut{size}.mcap', size)
        reader = bag.BagReader(cut)
        assert list(reader.messages()) == []
        assert reader.truncated and reader.problem


def test_not_a_bag(tmp_path):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(os.urandom(1000))
    with pytest.raises(bag.BagReadError, match='not an MCAP file'):
        list(bag.BagReader(junk).messages())
    with pytest.raises(bag.BagReadError, match='no such file'):
        bag.BagReader(tmp_path / 'missing.mcap')


def test_unclosed_directory_bag_is_read_from_its_mcap_files(tmp_path):
    full = tmp_path / 'src_dir'
    written = write_sample_bag(full, n=40, layout='directory', flush_every=10)
    cut_dir = tmp_path / 'cut_dir'
    cut_dir.mkdir()
    mcap_file = full / 'src_dir_0.mcap'
    _cut_copy(mcap_file, cut_dir / 'cut_dir_0.mcap', _chunk_ends(mcap_file)[1])  # no yaml
    reader = bag.BagReader(cut_dir)
    got = list(reader.messages())
    assert reader.truncated and len(got) == 20 * len(TOPICS)
    assert [m.data for m in got] == [w[5] for w in written[:len(got)]]
    shutil.rmtree(cut_dir)


def test_qos_profiles_round_trip_and_old_integer_codes():
    profiles = [bag.qos_profile(), bag.qos_profile(history='keep_all', reliability='best_effort',
                                                   durability='transient_local', depth=0,
                                                   deadline_ns=1_500_000_000)]
    text = bag.dump_qos_profiles(profiles)
    assert bag.parse_qos_profiles(text) == profiles
    assert yaml.safe_load(text)[1]['deadline'] == {'sec': 1, 'nsec': 500_000_000}
    old = ('- history: 1\n  depth: 10\n  reliability: 2\n  durability: 1\n'
           '  deadline: {sec: 0, nsec: 0}\n  lifespan: {sec: 0, nsec: 0}\n  liveliness: 1\n'
           '  liveliness_lease_duration: {sec: 0, nsec: 0}\n'
           '  avoid_ros_namespace_conventions: false\n')
    p = bag.parse_qos_profiles(old)[0]
    assert (p['history'], p['reliability'], p['durability'], p['liveliness']) == \
        ('keep_last', 'best_effort', 'transient_local', 'automatic')
    assert bag.parse_qos_profiles('') == []


def test_extreme_values_survive(tmp_path, asim_typestore):
    """Extreme floats and long strings are stored bit for bit."""
    m = RobotState()
    m.com_x, m.com_z, m.k = float('inf'), -0.0, 5e-324
    m.fallen_reason = 'x' * 5000
    path = tmp_path / 'edge.mcap'
    with bag.BagWriter(path, **bag.writer_arguments(RECORDER)) as w:
        cid = w.add_topic('/asim/robot_state', 'asim_msgs/msg/RobotState')
        w.write(cid, bag.cdr(m), T0)
    _, got = bag.read_bag(path)
    d = asim_typestore.deserialize_cdr(got[0].data, 'asim_msgs/msg/RobotState')
    assert d.com_x == float('inf') and np.signbit(d.com_z) and d.k == 5e-324
    assert d.fallen_reason == 'x' * 5000
