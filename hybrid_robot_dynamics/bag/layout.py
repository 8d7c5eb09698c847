"""The rosbag2 bag directory: ``metadata.yaml`` (version 9) and the names of its files.

A bag ``BAG`` is a directory holding ``metadata.yaml`` and ``BAG_0.mcap`` (named after the
directory, as ``ros2 bag record -s mcap -o BAG`` names it). QoS profiles are dictionaries in
the version-9 form (``history: keep_last``, ``reliability: reliable``, ... and durations as
``{sec, nsec}``); ``metadata.yaml`` holds them as YAML lists, the MCAP channel metadata
``offered_qos_profiles`` as the same list dumped to a YAML string.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .. import safe_yaml
from .errors import BagFormatError, BagNotFoundError, BagWriteError

VERSION = 9
STORAGE_ID = 'mcap'
ROS_DISTRO = 'jazzy'
METADATA_NAME = 'metadata.yaml'

INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}
"""``RMW_DURATION_INFINITE`` as rosbag2 writes it."""

DEFAULT_QOS: dict[str, Any] = {
    'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile',
    'deadline': dict(INFINITE_DURATION), 'lifespan': dict(INFINITE_DURATION),
    'liveliness': 'automatic', 'liveliness_lease_duration': dict(INFINITE_DURATION),
    'avoid_ros_namespace_conventions': False,
}
"""Reliable, volatile, depth 10: what the node's outputs offer."""


def mcap_file_name(bag_dir: str | os.PathLike, index: int = 0) -> str:
    """``BAG_0.mcap`` for the bag directory ``.../BAG``."""
    return f'{Path(bag_dir).name}_{index}.mcap'


@dataclass
class TopicMetadata:
    """One topic of a bag: name, type (``pkg/msg/Type``), count, QoS profiles, hash."""

    name: str
    type: str
    message_count: int = 0
    serialization_format: str = 'cdr'
    offered_qos_profiles: list[dict] = field(default_factory=list)
    type_description_hash: str = ''


@dataclass
class FileInfo:
    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int


@dataclass
class BagMetadata:
    """The content of ``metadata.yaml`` (``rosbag2_bagfile_information``)."""

    topics: list[TopicMetadata]
    files: list[FileInfo]
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0
    version: int = VERSION
    storage_identifier: str = STORAGE_ID
    compression_format: str = ''
    compression_mode: str = ''
    ros_distro: str = ROS_DISTRO
    custom_data: dict | None = None
    file_paths: list[str] | None = None

    @property
    def relative_file_paths(self) -> list[str]:
        """``relative_file_paths`` as listed (what rosbag2 reads), else the files' paths."""
        return list(self.file_paths) if self.file_paths else [f.path for f in self.files]

    def to_dict(self) -> dict:
        return {'rosbag2_bagfile_information': {
            'version': self.version,
            'storage_identifier': self.storage_identifier,
            'duration': {'nanoseconds': int(self.duration_ns)},
            'starting_time': {'nanoseconds_since_epoch': int(self.starting_time_ns)},
            'message_count': int(self.message_count),
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': t.name,
                    'type': t.type,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': list(t.offered_qos_profiles),
                    'type_description_hash': t.type_description_hash,
                }, 'message_count': int(t.message_count)} for t in self.topics],
            'compression_format': self.compression_format,
            'compression_mode': self.compression_mode,
            'relative_file_paths': self.relative_file_paths,
            'files': [{'path': f.path,
                       'starting_time': {'nanoseconds_since_epoch': int(f.starting_time_ns)},
                       'duration': {'nanoseconds': int(f.duration_ns)},
                       'message_count': int(f.message_count)} for f in self.files],
            'custom_data': self.custom_data,
            'ros_distro': self.ros_distro,
        }}


class _Dumper(yaml.SafeDumper):
    """Block style with indented lists, as yaml-cpp (rosbag2) writes them."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)

    def ignore_aliases(self, data):  # shared dicts are written out, never as anchors
        return True


def dump_yaml(doc: Any) -> str:
    return yaml.dump(doc, Dumper=_Dumper, default_flow_style=False, sort_keys=False,
                     allow_unicode=True, width=100000)


def qos_yaml_string(profiles: list[dict]) -> str:
    """The MCAP channel metadata ``offered_qos_profiles``: the list dumped to YAML."""
    return dump_yaml(list(profiles)).strip() if profiles else ''


def write_metadata(bag_dir: str | os.PathLike, meta: BagMetadata) -> None:
    """Write ``metadata.yaml`` atomically (temporary name in the bag directory the writer
    created, then rename); :class:`BagWriteError` naming it if that fails."""
    path = Path(bag_dir) / METADATA_NAME
    tmp = path.with_name(METADATA_NAME + '.tmp')
    try:
        tmp.write_text(dump_yaml(meta.to_dict()), encoding='utf-8')
        os.replace(tmp, path)
    except OSError as err:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise BagWriteError(f'{path}: cannot write: {err.strerror or err}') from err


def _cut(value: Any, n: int = 200) -> str:
    """``repr`` of a value from a file, at most about ``n`` characters."""
    if isinstance(value, (dict, list)):
        text = f'<{type(value).__name__} of {len(value)}>'
    else:
        text = repr(value)
    return text if len(text) <= n else text[:n] + '...'


def _ns(node: Any, key: str, where: str) -> int:
    value = node.get(key) if isinstance(node, dict) else None
    if isinstance(value, bool) or not isinstance(value, int):
        raise BagFormatError(f'{where}: missing or bad {key!r}: {_cut(value)}')
    return value


def _int(value: Any, key: str, where: str, default: int = 0) -> int:
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, int):
        raise BagFormatError(f'{where}: {key} must be an integer, got {_cut(value)}')
    return value


def _text(value: Any, key: str, where: str) -> str:
    if value is None:
        return ''
    if not isinstance(value, (str, int, float)) or isinstance(value, bool):
        raise BagFormatError(f'{where}: {key} must be a string, got {_cut(value)}')
    return str(value)


QOS_NAMES = {'history': {1: 'keep_last', 2: 'keep_all', 0: 'system_default'},
             'reliability': {1: 'reliable', 2: 'best_effort', 0: 'system_default'},
             'durability': {1: 'transient_local', 2: 'volatile', 0: 'system_default'},
             'liveliness': {1: 'automatic', 3: 'manual_by_topic', 0: 'system_default'}}
"""The enum numbers metadata versions <= 8 use for the QoS policies."""


def parse_qos(value: Any, where: str) -> list[dict]:
    """QoS profiles from ``metadata.yaml`` (version 9 lists, or version <= 8 YAML strings).
    ``depth`` must be an integer >= 0."""
    if value in (None, ''):
        return []
    if isinstance(value, str):
        try:
            value = safe_yaml.loads(value, f'{where}: offered_qos_profiles')
        except safe_yaml.YamlError as err:
            raise BagFormatError(str(err)) from err
        if value in (None, ''):
            return []
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise BagFormatError(f'{where}: offered_qos_profiles is not a list of profiles: '
                             f'{_cut(value)}')
    out = []
    for prof in value:
        prof = dict(prof)
        for key, table in QOS_NAMES.items():
            if isinstance(prof.get(key), int) and not isinstance(prof.get(key), bool):
                prof[key] = table.get(prof[key], 'unknown')
        depth = prof.get('depth', 0)
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
            raise BagFormatError(f'{where}: offered_qos_profiles depth must be an integer '
                                 f'>= 0, got {_cut(depth)}')
        out.append(prof)
    return out


def read_metadata(bag_dir: str | os.PathLike) -> BagMetadata:
    """Parse ``BAG/metadata.yaml`` (any rosbag2 version, through the package's bounded YAML
    reader: no aliases). Raises :class:`BagNotFoundError` if it is missing and
    :class:`BagFormatError` if it is not a rosbag2 metadata file; values are quoted up to
    about 200 characters."""
    path = Path(bag_dir) / METADATA_NAME
    if not path.is_file():
        raise BagNotFoundError(f'{path}: no such file')
    try:
        doc = safe_yaml.load_file(path)
    except safe_yaml.YamlError as err:
        raise BagFormatError(' '.join(str(err).split())) from err
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagFormatError(f'{path}: no rosbag2_bagfile_information')
    where = str(path)
    version = _int(info.get('version'), 'version', where)
    topics = []
    for k, item in enumerate(info.get('topics_with_message_count') or []):
        w = f'{where}: topics_with_message_count[{k}]'
        tm = item.get('topic_metadata') if isinstance(item, dict) else None
        if not isinstance(tm, dict) or 'name' not in tm or 'type' not in tm:
            raise BagFormatError(f'{w}: no topic_metadata with name and type: {_cut(item)}')
        topics.append(TopicMetadata(
            name=_text(tm['name'], 'name', w), type=_text(tm['type'], 'type', w),
            message_count=_int(item.get('message_count'), 'message_count', w),
            serialization_format=_text(tm.get('serialization_format', 'cdr'),
                                       'serialization_format', w),
            offered_qos_profiles=parse_qos(tm.get('offered_qos_profiles'), w),
            type_description_hash=_text(tm.get('type_description_hash'),
                                        'type_description_hash', w)))
    paths = info.get('relative_file_paths') or []
    if not isinstance(paths, list):
        raise BagFormatError(f'{where}: relative_file_paths is not a list: {_cut(paths)}')
    names = [_text(p, f'relative_file_paths[{k}]', where) for k, p in enumerate(paths)]
    files = []
    for k, item in enumerate(info.get('files') or []):
        w = f'{where}: files[{k}]'
        if not isinstance(item, dict) or 'path' not in item:
            raise BagFormatError(f'{w}: no path: {_cut(item)}')
        files.append(FileInfo(
            _text(item['path'], 'path', w), _ns(item.get('starting_time'),
                                                'nanoseconds_since_epoch', w),
            _ns(item.get('duration'), 'nanoseconds', w),
            _int(item.get('message_count'), 'message_count', w)))
    if not names:
        names = [f.path for f in files]
    if not files:
        files = [FileInfo(p, 0, 0, 0) for p in names]
    if not names:
        raise BagFormatError(f'{path}: lists no files')
    custom = info.get('custom_data')
    return BagMetadata(
        topics=topics, files=files,
        starting_time_ns=_ns(info.get('starting_time') or {'nanoseconds_since_epoch': 0},
                             'nanoseconds_since_epoch', where),
        duration_ns=_ns(info.get('duration') or {'nanoseconds': 0}, 'nanoseconds', where),
        message_count=_int(info.get('message_count'), 'message_count', where),
        version=version,
        storage_identifier=_text(info.get('storage_identifier'), 'storage_identifier', where),
        compression_format=_text(info.get('compression_format'), 'compression_format', where),
        compression_mode=_text(info.get('compression_mode'), 'compression_mode', where),
        ros_distro=_text(info.get('ros_distro'), 'ros_distro', where),
        custom_data=custom if isinstance(custom, dict) else None,
        file_paths=names)


def qos_from_endpoint(qos) -> dict:
    """A version-9 QoS dictionary from an ``rclpy.qos.QoSProfile`` (as the graph reports
    publishers' offered QoS)."""
    def dur(d) -> dict:
        ns = int(d.nanoseconds)
        if ns >= 2147483647 * 10 ** 9 or ns < 0:
            return dict(INFINITE_DURATION)
        return {'sec': ns // 10 ** 9, 'nsec': ns % 10 ** 9}

    def name(enum_value) -> str:
        return getattr(enum_value, 'name', str(enum_value)).lower()

    return {
        'history': name(qos.history), 'depth': int(qos.depth),
        'reliability': name(qos.reliability), 'durability': name(qos.durability),
        'deadline': dur(qos.deadline), 'lifespan': dur(qos.lifespan),
        'liveliness': name(qos.liveliness),
        'liveliness_lease_duration': dur(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }
