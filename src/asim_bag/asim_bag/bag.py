"""Writing and reading bags: MCAP files in the layout rosbag2 (ROS 2 Jazzy) writes and reads.

This module needs no ROS graph: it works on serialized (CDR) messages as bytes and on .msg files
found through AMENT_PREFIX_PATH, so tools and tests can use it without rclpy.

On-disk layout
--------------
A bag is one self-describing file, ``bags/<date-time>_<framework>.mcap`` (``layout='file'``, the
default, named as scripts/run.sh names it). rosbag2 does not need a directory for it: since
Humble (rosbag2 0.15.3) ``ros2 bag info``, ``ros2 bag play`` and the rosbag2 readers accept a
single storage file and then ask the MCAP storage plugin for the bag's metadata, which that plugin
takes from inside the file: the ``rosbag2`` metadata record (key ``serialized_metadata``, the bag
metadata as YAML) and the MCAP summary (statistics, channels, schemas). rosbag2 reads a
``metadata.yaml`` only when it is given a *directory*, which is how ``ros2 bag record`` lays out
bags that may be split into several files. For that case ``layout='directory'`` writes
``<name>/<name>_0.mcap`` plus ``<name>/metadata.yaml`` as ``ros2 bag record -s mcap`` would. The
single file is the default because it is what users are promised (one .mcap per run), it cannot lose its
metadata file, and after a kill -9 it is still one file that :class:`BagReader` reads up to the
cut, whereas rosbag2 refuses a bag directory whose metadata.yaml was never written ("Could not
find metadata in bag directory"). Both layouts are read by rosbag2, by the ``rosbags`` library
and by :class:`BagReader`.

What goes into the file (rosbag2_storage_mcap conventions)
----------------------------------------------------------
- MCAP header profile ``ros2``.
- One schema per message type, named ``pkg/msg/Name``, encoding ``ros2msg``. Its data is the
  complete message definition: the type's own .msg file verbatim, then every type it uses,
  recursively, each once (depth first, dependencies of one file in sorted order), each preceded
  by a newline, a line of 80 ``=`` and a line ``MSG: <type as written in the field>``; this is
  what rosbag2's LocalMessageDefinitionSource produces. Types that have only an .idl file fall
  back to encoding ``ros2idl`` the same way rosbag2 does.
- One channel per topic, message encoding ``cdr``, with metadata ``offered_qos_profiles`` (a YAML
  list of the publishers' QoS profiles in rosbag2's version-9 form: policy names as strings,
  durations as sec/nsec) and ``topic_type_hash`` (``RIHS01_...`` or empty).
- Messages: log time = when the message was received, publish time = when it was sent (both
  nanoseconds since the Unix epoch, system clock), sequence = the publisher's sequence number
  (modulo 2**32). The data are the CDR bytes as received, encapsulation header included.
- Chunked, zstd compressed (lz4 or none on request), with message indexes, chunk indexes,
  statistics and summary offsets, and the ``rosbag2`` metadata record written when the bag is
  closed.

A bag that was not closed (process killed, power lost) has no summary and no footer. Everything
up to the last complete chunk is still readable: :class:`BagReader` returns it and sets
``truncated`` with the reason. Writers should call :meth:`BagWriter.flush` regularly to bound what
such an end loses.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import re
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Iterable, Iterator, List, Mapping, Optional, Sequence, Tuple

import yaml
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType
from mcap.writer import Writer as _McapWriter

PROFILE = 'ros2'
MESSAGE_ENCODING = 'cdr'
STORAGE_IDENTIFIER = 'mcap'
METADATA_NAME = 'rosbag2'
METADATA_KEY = 'serialized_metadata'
METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9            # rosbag2 metadata version written by Jazzy
DEFAULT_ROS_DISTRO = 'jazzy'
LIBRARY = f'asim_bag.bag; {LIBRARY_IDENTIFIER}'
DEFINITION_SEPARATOR = '=' * 80
MCAP_MAGIC = b'\x89MCAP0\r\n'
_INFINITE_NS = 9223372036854775807   # RMW_DURATION_INFINITE as nanoseconds

__all__ = [
    'BagInfo', 'BagMessage', 'BagReadError', 'BagReader', 'BagWriter', 'ChannelInfo',
    'MessageDefinitionError', 'default_bag_path', 'dump_qos_profiles', 'message_definition',
    'normalize_type_name', 'parse_qos_profiles', 'qos_profile', 'read_bag',
    'type_description_hash',
]


# --------------------------------------------------------------------------------------------
# Message definitions
# --------------------------------------------------------------------------------------------

class MessageDefinitionError(LookupError):
    """A message type's definition file was not found under AMENT_PREFIX_PATH."""


_PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
# The type of a field at the start of a line ("pkg/Type" in "pkg/Type[] name"), found the way
# rosbag2 finds it.
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_IDL_INCLUDE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_2 = re.compile(rf'^({_NAME})/({_NAME})$')
_TYPE_3 = re.compile(rf'^({_NAME})/({_NAME})/({_NAME})$')


def normalize_type_name(type_name: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name`` (the form topics and schemas use)."""
    parts = _split_type(type_name)
    return '/'.join(parts)


def _split_type(type_name: str) -> Tuple[str, str, str]:
    m = _TYPE_2.match(type_name)
    if m:
        return m.group(1), 'msg', m.group(2)
    m = _TYPE_3.match(type_name)
    if m:
        return m.group(1), m.group(2), m.group(3)
    raise MessageDefinitionError(f'not a ROS message type name: {type_name!r}')


def _prefixes(prefixes: Optional[Sequence[str]]) -> List[Path]:
    if prefixes is None:
        prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return [Path(p) for p in prefixes]


def _share_dir(package: str, prefixes: List[Path]) -> Optional[Path]:
    # ament's rule: the first prefix that registers the package in its resource index owns it.
    for prefix in prefixes:
        if (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package).exists():
            return prefix / 'share' / package
    for prefix in prefixes:   # a prefix without an index (a plain share/ tree) still counts
        if (prefix / 'share' / package).is_dir():
            return prefix / 'share' / package
    return None


def _definition_file(type_name: str, extension: str, prefixes: List[Path]) -> Path:
    package, namespace, name = _split_type(type_name)
    share = _share_dir(package, prefixes)
    path = share / namespace / f'{name}{extension}' if share else None
    if path is None or not path.is_file():
        where = os.pathsep.join(str(p) for p in prefixes) or '(AMENT_PREFIX_PATH is empty)'
        raise MessageDefinitionError(
            f'no {extension} file for {type_name} (looked for share/{package}/{namespace}/'
            f'{name}{extension} under {where})')
    return path


def message_definition(type_name: str, prefixes: Optional[Sequence[str]] = None
                       ) -> Tuple[str, str]:
    """The complete definition of a message type as rosbag2 stores it: ``(encoding, text)``.

    ``encoding`` is ``ros2msg`` (or ``ros2idl`` for a type that has no .msg file). The text is
    the type's own definition file followed by the definition of every type it depends on,
    recursively, each included once, each after a separator line of 80 '=' and a line
    ``MSG: <type>``. Definitions are looked up in ``<prefix>/share/<pkg>/msg/<Name>.msg`` for the
    prefixes of ``prefixes`` (default: AMENT_PREFIX_PATH).
    """
    roots = _prefixes(prefixes)
    try:
        return 'ros2msg', _full_text(type_name, 'MSG', roots)
    except MessageDefinitionError as msg_error:
        try:
            return 'ros2idl', _full_text(type_name, 'IDL', roots)
        except MessageDefinitionError:
            raise msg_error from None


def _full_text(root: str, fmt: str, prefixes: List[Path]) -> str:
    extension = '.msg' if fmt == 'MSG' else '.idl'
    texts: Dict[str, Tuple[str, List[str]]] = {}
    seen: set = set()

    def load(type_name: str) -> Tuple[str, List[str]]:
        if type_name not in texts:
            text = _definition_file(type_name, extension, prefixes).read_bytes().decode('utf-8')
            package = _split_type(type_name)[0]
            deps = set()
            if fmt == 'MSG':
                for m in _MSG_FIELD_TYPE.finditer(text):
                    t = m.group(1)
                    if t in _PRIMITIVE_TYPES:
                        continue
                    deps.add(t if '/' in t else f'{package}/{t}')
            else:
                deps.update(m.group(1) for m in _IDL_INCLUDE.finditer(text))
            texts[type_name] = (text, sorted(deps))
        return texts[type_name]

    def delimiter(type_name: str) -> str:
        return f'{DEFINITION_SEPARATOR}\n{fmt}: {type_name}\n'

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise MessageDefinitionError(f'definition of {root} nests too deeply')
        text, deps = load(type_name)
        parts = [text]
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                parts.append('\n' + delimiter(dep) + append(dep, depth - 1))
        return ''.join(parts)

    if fmt == 'MSG':
        return append(root, 50)
    return delimiter(root) + append(root, 50)


def type_description_hash(type_name: str, prefixes: Optional[Sequence[str]] = None) -> str:
    """The type's RIHS01 hash from the type description rosidl installs next to the .msg
    (``share/<pkg>/msg/<Name>.json``); empty when there is none."""
    try:
        path = _definition_file(type_name, '.json', _prefixes(prefixes))
        full = normalize_type_name(type_name)
        for entry in json.loads(path.read_text()).get('type_hashes', []):
            if entry.get('type_name') == full:
                return str(entry.get('hash_string', ''))
    except (MessageDefinitionError, OSError, ValueError, AttributeError):
        pass
    return ''


# --------------------------------------------------------------------------------------------
# QoS profiles in rosbag2's YAML form
# --------------------------------------------------------------------------------------------

def _duration(ns: Optional[int]) -> Dict[str, int]:
    ns = _INFINITE_NS if ns is None else int(ns)
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_profile(history: str = 'keep_last', depth: int = 10, reliability: str = 'reliable',
                durability: str = 'volatile', deadline_ns: Optional[int] = None,
                lifespan_ns: Optional[int] = None, liveliness: str = 'automatic',
                liveliness_lease_duration_ns: Optional[int] = None,
                avoid_ros_namespace_conventions: bool = False) -> dict:
    """One offered QoS profile as rosbag2 (metadata version 9) writes it.

    Policy values are rmw's names (``keep_last``, ``keep_all``, ``reliable``, ``best_effort``,
    ``volatile``, ``transient_local``, ``automatic``, ``manual_by_topic``, ``system_default``,
    ``best_available``, ``unknown``); durations are nanoseconds, ``None`` meaning infinite.
    """
    return {
        'history': history,
        'depth': int(depth),
        'reliability': reliability,
        'durability': durability,
        'deadline': _duration(deadline_ns),
        'lifespan': _duration(lifespan_ns),
        'liveliness': liveliness,
        'liveliness_lease_duration': _duration(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def _yaml(data) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, allow_unicode=True,
                          width=1 << 20)


def dump_qos_profiles(profiles: Iterable[Mapping]) -> str:
    """The channel metadata value ``offered_qos_profiles``: a YAML list of profiles."""
    return _yaml([dict(p) for p in profiles])


def parse_qos_profiles(text: str) -> List[dict]:
    """Inverse of :func:`dump_qos_profiles`; accepts the older integer policy codes too."""
    if not text or not text.strip():
        return []
    data = yaml.safe_load(text)
    if not isinstance(data, list):
        raise ValueError('offered_qos_profiles is not a YAML list')
    codes = {
        'history': ['system_default', 'keep_last', 'keep_all', 'unknown'],
        'reliability': ['system_default', 'reliable', 'best_effort', 'unknown', 'best_available'],
        'durability': ['system_default', 'transient_local', 'volatile', 'unknown',
                       'best_available'],
        'liveliness': ['system_default', 'automatic', 'manual_by_node', 'manual_by_topic',
                       'unknown', 'best_available'],
    }
    out = []
    for item in data:
        item = dict(item)
        for key, names in codes.items():
            value = item.get(key)
            if isinstance(value, int):
                item[key] = names[value] if 0 <= value < len(names) else 'unknown'
        out.append(item)
    return out


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------

def default_bag_path(bag_dir: os.PathLike | str, framework: str,
                     when: Optional[_dt.datetime] = None, *, layout: str) -> Path:
    """``<bag_dir>/<YYYYmmdd-HHMMSS>_<framework>.mcap`` (local time, the form scripts/run.sh
    uses; no suffix for a directory layout)."""
    when = when or _dt.datetime.now()
    name = f'{when:%Y%m%d-%H%M%S}_{framework or "unknown"}'
    return Path(bag_dir) / (name if layout == 'directory' else name + '.mcap')


def writer_arguments(params) -> dict:
    """BagWriter's keyword arguments from the recorder's parameters (names as in
    config/recorder.yaml)."""
    return dict(layout=params['layout'], compression=params['compression'], chunk_size=params['chunk_size'])


@dataclass
class _Topic:
    channel_id: int
    topic: str
    type_name: str
    offered_qos: List[dict]
    type_hash: str
    count: int = 0


_COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE, '': CompressionType.NONE}


class BagWriter:
    """Writes one bag. Not thread safe: call it from one thread.

    ``path`` is the bag as users name it: the ``.mcap`` file for ``layout='file'``, the
    directory for ``layout='directory'``. An existing bag is never overwritten. ``layout``,
    ``compression`` and ``chunk_size`` are the recorder's parameters (config/recorder.yaml,
    see writer_arguments).
    """

    def __init__(self, path: os.PathLike | str, *, layout: str, compression: str, chunk_size: int,
                 ros_distro: Optional[str] = None, custom_data: Optional[Mapping[str, str]] = None,
                 definition_prefixes: Optional[Sequence[str]] = None):
        if layout not in ('file', 'directory'):
            raise ValueError(f"layout must be 'file' or 'directory', not {layout!r}")
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be 'zstd', 'lz4' or 'none', not {compression!r}")
        self.layout = layout
        self.bag_path = Path(path)
        if layout == 'directory':
            if self.bag_path.exists():
                raise FileExistsError(f'bag directory {self.bag_path} already exists')
            self.bag_path.mkdir(parents=True)
            self.file_path = self.bag_path / f'{self.bag_path.name}_0.mcap'
        else:
            if self.bag_path.suffix != '.mcap':
                raise ValueError(f'a bag file name must end in .mcap: {self.bag_path}')
            self.bag_path.parent.mkdir(parents=True, exist_ok=True)
            self.file_path = self.bag_path
        self.compression = compression or 'none'
        self.ros_distro = ros_distro or os.environ.get('ROS_DISTRO') or DEFAULT_ROS_DISTRO
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._prefixes = definition_prefixes
        self._stream = open(self.file_path, 'xb')   # 'x': refuse to overwrite
        self._mcap = _McapWriter(self._stream, chunk_size=chunk_size,
                                 compression=_COMPRESSION[self.compression],
                                 index_types=IndexType.ALL, repeat_channels=True,
                                 repeat_schemas=True, use_chunking=True, use_statistics=True,
                                 use_summary_offsets=True, enable_crcs=True)
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        self._schemas: Dict[str, int] = {}
        self._topics: Dict[str, _Topic] = {}
        self._by_channel: Dict[int, _Topic] = {}
        self.message_count = 0
        self.start_time: Optional[int] = None
        self.end_time: Optional[int] = None
        self.closed = False

    # -- set-up ------------------------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, offered_qos: Sequence[Mapping] = (),
                  type_hash: Optional[str] = None,
                  definition: Optional[Tuple[str, str]] = None) -> int:
        """Registers a topic (channel) and its type (schema, once per type); returns the
        channel id to pass to :meth:`write`. ``definition`` is ``(encoding, text)`` and defaults
        to :func:`message_definition` of the type; ``type_hash`` defaults to the installed
        type description's (see :func:`type_description_hash`)."""
        if topic in self._topics:
            raise ValueError(f'topic {topic} is already in the bag')
        type_name = normalize_type_name(type_name)
        if type_hash is None:
            type_hash = type_description_hash(type_name, self._prefixes)
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            encoding, text = definition or message_definition(type_name, self._prefixes)
            schema_id = self._mcap.register_schema(type_name, encoding, text.encode('utf-8'))
            self._schemas[type_name] = schema_id
        profiles = [dict(p) for p in offered_qos]
        channel_id = self._mcap.register_channel(
            topic, MESSAGE_ENCODING, schema_id,
            {'offered_qos_profiles': dump_qos_profiles(profiles), 'topic_type_hash': type_hash})
        entry = _Topic(channel_id, topic, type_name, profiles, type_hash)
        self._topics[topic] = entry
        self._by_channel[channel_id] = entry
        return channel_id

    def channel_id(self, topic: str) -> Optional[int]:
        entry = self._topics.get(topic)
        return entry.channel_id if entry else None

    # -- data --------------------------------------------------------------------------------
    def write(self, channel_id: int, data: bytes, log_time: int,
              publish_time: Optional[int] = None, sequence: int = 0) -> None:
        """Adds one serialized message. Times are integer nanoseconds."""
        entry = self._by_channel[channel_id]
        self._mcap.add_message(channel_id=channel_id, log_time=log_time, data=data,
                               publish_time=log_time if publish_time is None else publish_time,
                               sequence=sequence & 0xFFFFFFFF)
        entry.count += 1
        self.message_count += 1
        if self.start_time is None or log_time < self.start_time:
            self.start_time = log_time
        if self.end_time is None or log_time > self.end_time:
            self.end_time = log_time

    def counts(self) -> Dict[str, int]:
        return {t.topic: t.count for t in self._topics.values()}

    def flush(self) -> None:
        """Closes the chunk in progress and hands everything to the OS: what has been flushed
        survives the process being killed."""
        self._mcap.flush()

    # -- closing -----------------------------------------------------------------------------
    def metadata(self) -> dict:
        """The rosbag2 bag metadata (version 9) as it stands now."""
        start = self.start_time or 0
        duration = (self.end_time - start) if self.end_time is not None else 0
        rel = self.file_path.name
        return {
            'version': METADATA_VERSION,
            'storage_identifier': STORAGE_IDENTIFIER,
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self.message_count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': t.topic, 'type': t.type_name,
                                    'serialization_format': MESSAGE_ENCODING,
                                    'offered_qos_profiles': t.offered_qos,
                                    'type_description_hash': t.type_hash},
                 'message_count': t.count}
                for t in self._topics.values()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [rel],
            'files': [{'path': rel, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration},
                       'message_count': self.message_count}],
            'custom_data': dict(self.custom_data),
            'ros_distro': self.ros_distro,
        }

    def close(self) -> None:
        """Writes the rosbag2 metadata record, the summary and the footer (and metadata.yaml
        for a directory bag), then closes the file. Safe to call twice."""
        if self.closed:
            return
        self.closed = True
        try:
            meta = self.metadata()
            self._mcap.flush()
            self._mcap.add_metadata(METADATA_NAME, {METADATA_KEY: _yaml(meta)})
            self._mcap.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
        finally:
            self._stream.close()
        if self.layout == 'directory':
            tmp = self.bag_path / (METADATA_FILE + '.tmp')
            tmp.write_text(_yaml({'rosbag2_bagfile_information': meta}))
            os.replace(tmp, self.bag_path / METADATA_FILE)

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------

def cdr(msg) -> bytes:
    """The CDR bytes of `msg` as the recorder stores them: ``serialize_message`` trimmed to the
    payload (for writing bags from Python messages).

    With rmw_fastrtps_cpp (these wheels), rmw_serialize reports the *estimated* (maximum) size
    as the buffer length, so ``serialize_message`` returns the payload followed by unused bytes
    whenever the estimate is generous (empty float64 sequences, for instance); what goes over
    the wire, and what the recorder stores, is only the payload. Strict decoders such as rosbags
    reject the extra bytes, so cut them: the payload is the shortest prefix that rclpy itself
    deserializes.
    """
    from rclpy.serialization import deserialize_message, serialize_message

    raw = serialize_message(msg)
    lo, hi = 5, len(raw)
    while lo < hi:
        mid = (lo + hi) // 2
        try:
            deserialize_message(raw[:mid], type(msg))
            hi = mid
        except Exception:   # noqa: BLE001  (rclpy raises a plain RuntimeError-like error)
            lo = mid + 1
    return raw[:lo]


class BagReadError(Exception):
    """The path is not a readable bag (missing, not MCAP, not the ros2 profile, ...)."""


@dataclass
class ChannelInfo:
    """One topic of a bag."""
    id: int
    topic: str
    type_name: str
    message_encoding: str
    schema_encoding: str
    definition: str
    metadata: Dict[str, str]
    message_count: int = 0

    @property
    def offered_qos(self) -> List[dict]:
        try:
            return parse_qos_profiles(self.metadata.get('offered_qos_profiles', ''))
        except (ValueError, yaml.YAMLError):
            return []

    @property
    def type_hash(self) -> str:
        return self.metadata.get('topic_type_hash', '')


class BagMessage:
    """One recorded message: ``data`` are the serialized bytes; times in nanoseconds."""
    __slots__ = ('topic', 'type_name', 'log_time', 'publish_time', 'sequence', 'data',
                 'channel_id')

    def __init__(self, topic, type_name, log_time, publish_time, sequence, data, channel_id):
        self.topic = topic
        self.type_name = type_name
        self.log_time = log_time
        self.publish_time = publish_time
        self.sequence = sequence
        self.data = data
        self.channel_id = channel_id

    def __repr__(self) -> str:
        return (f'BagMessage({self.topic!r}, log_time={self.log_time}, '
                f'sequence={self.sequence}, {len(self.data)} bytes)')


@dataclass
class BagInfo:
    """What a bag holds. ``truncated`` is True when a file ends without the MCAP footer (the
    writer did not close it); ``problem`` then says where and why reading stopped."""
    path: Path
    files: List[Path]
    profile: str = ''
    library: str = ''
    channels: Dict[str, ChannelInfo] = field(default_factory=dict)
    metadata: Dict[str, Dict[str, str]] = field(default_factory=dict)
    message_count: int = 0
    start_time: Optional[int] = None
    end_time: Optional[int] = None
    truncated: bool = False
    problem: Optional[str] = None

    @property
    def duration_s(self) -> float:
        if self.start_time is None or self.end_time is None:
            return 0.0
        return (self.end_time - self.start_time) * 1e-9

    @property
    def rosbag2_metadata(self) -> Optional[dict]:
        record = self.metadata.get(METADATA_NAME)
        if not record or METADATA_KEY not in record:
            return None
        return yaml.safe_load(record[METADATA_KEY])


class _ScanState:
    def __init__(self):
        self.truncated = False
        self.problem: Optional[str] = None


def _bag_files(path: Path) -> List[Path]:
    if not path.exists():
        raise BagReadError(f'{path}: no such file or directory')
    if path.is_file():
        return [path]
    meta = path / METADATA_FILE
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
            files = [path / Path(p).name for p in info['relative_file_paths']]
            storage = info.get('storage_identifier', STORAGE_IDENTIFIER)
        except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagReadError(f'{meta}: not a rosbag2 metadata file ({exc})') from None
        if storage != STORAGE_IDENTIFIER:
            raise BagReadError(f'{path}: storage {storage!r} is not MCAP')
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagReadError(f'{path}: files listed in metadata.yaml are missing: {missing}')
        return files
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise BagReadError(f'{path}: a directory with neither metadata.yaml nor .mcap files')
    return files   # a directory bag whose writer never closed it (no metadata.yaml yet)


# What the reader hands on: the records a bag's messages and summary are made of.
_KEPT = (Message, Schema, Channel, Metadata, Header, Statistics)


def _records(path: Path, state: _ScanState) -> Iterator[object]:
    """Top-level records of one MCAP file in file order, chunks opened into their records (the
    mcap package's StreamReader, CRCs checked). It raises at a cut or a damaged record; here that
    ends the file and ``state`` says where and why, so a recorder killed mid-write still yields
    everything before the cut."""
    try:
        f = open(path, 'rb')
    except OSError as exc:
        raise BagReadError(f'{path}: {exc.strerror}') from None
    with f:
        size = os.fstat(f.fileno()).st_size
        magic = f.read(8)
        if magic != MCAP_MAGIC:
            if len(magic) < 8 and MCAP_MAGIC.startswith(magic):
                state.truncated = True
                state.problem = f'{path.name}: file is {size} bytes, cut before the MCAP header'
                return
            raise BagReadError(f'{path}: not an MCAP file')
        f.seek(0)
        reader = StreamReader(f, validate_crcs=True)
        footer = False
        try:
            for record in reader.records:
                footer = footer or isinstance(record, Footer)
                if isinstance(record, _KEPT):
                    yield record
        except EndOfFile:
            state.truncated = True
            state.problem = (f'{path.name}: the closing MCAP magic is missing' if footer else
                             f'{path.name}: cut at byte {size}, before the MCAP footer '
                             f'(the writer did not close it)')
        except (McapError, ValueError, struct.error, zlib.error, UnicodeDecodeError) as exc:
            state.truncated = True
            state.problem = f'{path.name}: damaged record before byte {f.tell()}: {exc}'


class BagReader:
    """Reads a bag written by :class:`BagWriter` or by rosbag2 (MCAP storage): a ``.mcap`` file,
    or a bag directory (with metadata.yaml, or just its .mcap files if it was never closed).

    Bags cut short (no summary, no footer) are read up to their last complete record;
    ``truncated`` and ``problem`` report it after :meth:`info` or a full pass of :meth:`messages`.
    """

    def __init__(self, path: os.PathLike | str):
        self.path = Path(path)
        self.files = _bag_files(self.path)
        self.truncated = False
        self.problem: Optional[str] = None
        self._info: Optional[BagInfo] = None

    def _note(self, state: _ScanState) -> None:
        if state.truncated and not self.truncated:
            self.truncated = True
            self.problem = state.problem

    def messages(self, topics: Optional[Iterable[str]] = None,
                 start_time: Optional[int] = None) -> Iterator[BagMessage]:
        """Messages in file order (the order they were recorded in), optionally only those of
        ``topics`` and with log time >= ``start_time``."""
        wanted = set(topics) if topics is not None else None
        for path in self.files:
            state = _ScanState()
            schemas: Dict[int, str] = {}
            channels: Dict[int, Tuple[str, str]] = {}
            skip: set = set()
            try:
                for rec in _records(path, state):
                    if type(rec) is Message:
                        cid = rec.channel_id
                        if cid in skip or (start_time is not None and rec.log_time < start_time):
                            continue
                        ch = channels.get(cid)
                        if ch is None:
                            continue
                        yield BagMessage(ch[0], ch[1], rec.log_time, rec.publish_time,
                                         rec.sequence, rec.data, cid)
                    elif isinstance(rec, Schema):
                        schemas[rec.id] = rec.name
                    elif isinstance(rec, Channel):
                        channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ''))
                        if wanted is not None and rec.topic not in wanted:
                            skip.add(rec.id)
                        else:
                            skip.discard(rec.id)
            finally:
                self._note(state)

    def info(self) -> BagInfo:
        """Topics, counts, times and metadata. Reads the MCAP summary when the file has one and
        scans the whole file otherwise (which is also how truncation is found)."""
        if self._info is None:
            info = BagInfo(path=self.path, files=list(self.files))
            for path in self.files:
                if not self._summary_into(path, info):
                    state = _ScanState()
                    self._scan_into(path, info, state)
                    self._note(state)
            info.truncated = self.truncated
            info.problem = self.problem
            self._info = info
        return self._info

    def _scan_into(self, path: Path, info: BagInfo, state: _ScanState) -> None:
        schemas: Dict[int, Schema] = {}
        channel_by_id: Dict[int, ChannelInfo] = {}
        for rec in _records(path, state):
            if type(rec) is Message:
                ch = channel_by_id.get(rec.channel_id)
                if ch is not None:
                    ch.message_count += 1
                    self._count(info, rec.log_time)
            elif isinstance(rec, Header):
                info.profile, info.library = rec.profile, rec.library
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                ch = self._channel(rec, schemas.get(rec.schema_id))
                channel_by_id[rec.id] = info.channels.setdefault(rec.topic, ch)
            elif isinstance(rec, Metadata):
                info.metadata[rec.name] = dict(rec.metadata)
        self._check_profile(path, info)

    @staticmethod
    def _count(info: BagInfo, log_time: int, n: int = 1) -> None:
        info.message_count += n
        if info.start_time is None or log_time < info.start_time:
            info.start_time = log_time
        if info.end_time is None or log_time > info.end_time:
            info.end_time = log_time

    @staticmethod
    def _channel(rec: Channel, schema: Optional[Schema]) -> ChannelInfo:
        return ChannelInfo(
            id=rec.id, topic=rec.topic, type_name=schema.name if schema else '',
            message_encoding=rec.message_encoding,
            schema_encoding=schema.encoding if schema else '',
            definition=schema.data.decode('utf-8', 'replace') if schema else '',
            metadata=dict(rec.metadata))

    @staticmethod
    def _check_profile(path: Path, info: BagInfo) -> None:
        if info.profile and info.profile != PROFILE:
            raise BagReadError(f'{path}: MCAP profile is {info.profile!r}, not {PROFILE!r}')

    def _summary_into(self, path: Path, info: BagInfo) -> bool:
        """Fills ``info`` from the MCAP summary; False when the file has no usable summary."""
        from mcap.reader import make_reader
        try:
            with open(path, 'rb') as f:
                size = os.fstat(f.fileno()).st_size
                if size < 8 + 9 + 20 + 8:
                    return False
                f.seek(size - 8)
                if f.read(8) != MCAP_MAGIC:
                    return False
                f.seek(0)
                reader = make_reader(f)
                header = reader.get_header()
                summary = reader.get_summary()
                if summary is None or summary.statistics is None:
                    return False
                info.profile, info.library = header.profile, header.library
                self._check_profile(path, info)
                for cid, rec in summary.channels.items():
                    ch = self._channel(rec, summary.schemas.get(rec.schema_id))
                    ch.message_count = summary.statistics.channel_message_counts.get(cid, 0)
                    existing = info.channels.get(rec.topic)
                    if existing is None:
                        info.channels[rec.topic] = ch
                    else:
                        existing.message_count += ch.message_count
                stats = summary.statistics
                if stats.message_count:
                    self._count(info, stats.message_start_time, 0)
                    self._count(info, stats.message_end_time, 0)
                    info.message_count += stats.message_count
                for record in reader.iter_metadata():
                    info.metadata[record.name] = dict(record.metadata)
                return True
        except BagReadError:
            raise
        except (McapError, OSError, ValueError, struct.error, EOFError):
            return False


def read_bag(path: os.PathLike | str, topics: Optional[Iterable[str]] = None
             ) -> Tuple[BagInfo, List[BagMessage]]:
    """All of a bag at once (for tests and small bags): ``(info, messages)``."""
    reader = BagReader(path)
    messages = list(reader.messages(topics))
    info = reader.info()
    return info, messages
