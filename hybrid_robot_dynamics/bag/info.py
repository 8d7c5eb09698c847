"""``info``: what Jazzy's ``ros2 bag info`` prints on stdout, and on stderr where the messages
in the files disagree with it.

Stdout is rosbag2's text, computed as Jazzy computes it (``rosbag2_cpp::Info::read_metadata``,
then ``rosbag2_py``'s ``format_bag_meta_data``; Python's ``print`` adds the last newline):

* a bag directory with ``metadata.yaml``: the figures of the YAML (``MetadataIo``): the files,
  the storage id, the ROS distro (read from version 8 on), the starting time, the duration,
  the message count and the topics with their counts, in the YAML's order; the bag size is
  the size of the directory's files (``rcutils_calculate_directory_size``: regular files at
  its top level);
* one ``.mcap`` file: the MCAP storage plugin's metadata (``MCAPStorage::read_metadata``): the
  summary's Statistics record (count, start, end, counts per channel) and the summary's
  channels; without a summary or without a Statistics record, a scan of the file (its
  messages, its Channel records). The channels come in the order the plugin iterates them, a
  libstdc++ ``std::unordered_map`` keyed by channel id (:class:`StdUnorderedMapOrder`). The
  ROS distro comes from the file's ``rosbag2`` Metadata records, in turn: the
  ``serialized_metadata`` YAML's ``ros_distro`` (version 8 on), then a ``ROS_DISTRO`` key. The
  bag size is the file's size, the file is named as given;
* a directory without ``metadata.yaml`` (Jazzy refuses it): the messages of its files, with a
  warning that says so.

Jazzy's C++ types are kept: the YAML's counts and times are uint64 (a value outside [0, 2^64)
is refused, as yaml-cpp refuses it); times print as int64 nanoseconds (from 2^63 ns on they
wrap to negative), seconds truncated toward zero and a negative remainder zero-padded before
its sign; ``Messages`` is the count minus the service events, modulo 2^64.

Stderr: the reader's warnings (damage stepped over); one line where the messages disagree with
what stdout shows (counts per topic and type, the total, start and duration, compared as
unsigned integers); one line where a printed time wrapped. A bag in another storage or
compressed is printed from ``metadata.yaml`` and not checked (one line says so). Messages need
no Python class: they are counted as raw bytes.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from .. import safe_yaml
from ..errors import cut
from . import layout
from .errors import BagFormatError
from .reader import SERVICE_EVENT_SUFFIX, BagReader, McapFile, is_service_event

INDENT = 19
"""Width of the field names (rosbag2's "Topic information: ")."""
U64 = 1 << 64
MAX_DIFFERENCES = 8
"""Differences named in the warning line (the rest are counted)."""
_EVENT = '_Event'


@dataclass
class TopicLine:
    name: str
    type: str
    count: int
    serialization_format: str


@dataclass
class BagSummary:
    """The fields of ``rosbag2_storage::BagMetadata`` that ``ros2 bag info`` prints, as the
    C++ holds them: counts uint64, ``starting_time`` and ``duration`` the uint64 read from the
    YAML or the MCAP record (shown as int64)."""

    files: list[str]
    bag_size: int
    storage_identifier: str
    ros_distro: str
    starting_time: int
    duration: int
    message_count: int
    topics: list[TopicLine]


# -- the text ---------------------------------------------------------------------------------
def format_size(n: int) -> str:
    """rosbag2's ``format_file_size``: B without decimals, else one decimal (KiB .. TiB)."""
    size = float(n)
    units = ('B', 'KiB', 'MiB', 'GiB', 'TiB')
    i = 0
    while size >= 1024 and i < 4:
        size /= 1024
        i += 1
    return f'{size:.0f} {units[i]}' if i == 0 else f'{size:.1f} {units[i]}'


def _int64(value: int) -> int:
    """A uint64 as C++ converts it to ``std::chrono::nanoseconds`` (two's complement)."""
    value %= U64
    return value - U64 if value >= 1 << 63 else value


def _split(ns: int) -> tuple[int, str]:
    """``duration_cast<seconds>`` (toward zero) and the remainder as
    ``std::setw(9) << std::setfill('0')`` prints it (fill before a minus sign)."""
    sec = abs(ns) // 10 ** 9 * (1 if ns >= 0 else -1)
    return sec, str(ns - sec * 10 ** 9).rjust(9, '0')


def format_seconds(ns: int) -> str:
    """rosbag2's ``time_in_sec``: ``sec.nnnnnnnnn`` of int64 nanoseconds."""
    sec, frac = _split(ns)
    return f'{sec}.{frac}'


def format_time(ns: int) -> str:
    """rosbag2's ``format_time_point`` of int64 nanoseconds:
    ``%b %e %Y %H:%M:%S.nnnnnnnnn (sec.nnnnnnnnn)`` in local time."""
    sec, frac = _split(ns)
    t = time.localtime(sec)
    return (f'{time.strftime("%b %e %Y", t)} {time.strftime("%H:%M:%S", t)}.{frac} '
            f'({sec}.{frac})')


def format_bag_metadata(m: BagSummary) -> str:
    """``rosbag2_py::format_bag_meta_data(metadata)``: the text ``ros2 bag info`` prints,
    without the newline ``print`` adds."""
    pad = ' ' * INDENT
    services = [t for t in m.topics if is_service_event(t.name, t.type)]
    topics = [t for t in m.topics if not is_service_event(t.name, t.type)]
    start = _int64(m.starting_time)
    duration = _int64(m.duration)
    out = ['\n', 'Files:             ']
    if m.files:
        out.append(m.files[0] + '\n')
        out += [pad + f + '\n' for f in m.files[1:]]
    else:
        out.append('\n')
    out += [f'Bag size:          {format_size(m.bag_size)}\n',
            f'Storage id:        {m.storage_identifier}\n',
            f'ROS Distro:        {m.ros_distro or "unknown"}\n',
            f'Duration:          {format_seconds(duration)}s\n',
            f'Start:             {format_time(start)}\n',
            f'End:               {format_time(_int64(start + duration))}\n',
            f'Messages:          {(m.message_count - sum(s.count for s in services)) % U64}\n',
            'Topic information: ']
    if topics:
        out += [(pad if k else '') + f'Topic: {t.name} | Type: {t.type} | Count: {t.count} | '
                f'Serialization Format: {t.serialization_format}\n'
                for k, t in enumerate(topics)]
    else:
        out.append('\n')
    out += [f'Service:           {len(services)}\n', 'Service information: ']
    out += [(' ' * (INDENT + 2) if k else '')
            + f'Service: {s.name[:-len(SERVICE_EVENT_SUFFIX)]} | '
            f'Type: {s.type[:-len(_EVENT)]} | Event Count: {s.count} | '
            f'Serialization Format: {s.serialization_format}\n' for k, s in enumerate(services)]
    return ''.join(out)


# -- the channel order of rosbag2's MCAP plugin ---------------------------------------------
_FAST_BUCKETS = (2, 2, 2, 3, 5, 5, 7, 7, 11, 11, 11, 11, 13, 13)
_PRIMES = (13, 29, 59, 127, 257, 541, 1109, 2357, 5087, 10273, 20753, 42043, 85229)
"""libstdc++'s bucket counts as an ``unordered_map`` of up to 65536 keys grows (its
``_Prime_rehash_policy``: the smallest listed prime >= twice the count)."""
_BEFORE_BEGIN = object()


class StdUnorderedMapOrder:
    """The iteration order of a libstdc++ (GCC) ``std::unordered_map<uint16_t, T>`` after
    ``try_emplace`` of keys in turn (and ``clear()``, which keeps the buckets), as the MCAP
    plugin's ``mcap::McapReader`` fills its channel map and ``read_metadata`` iterates a copy
    of it (the copy keeps the order). Identity hash, maximum load factor 1, a node inserted
    at the front of its bucket, or of the whole list when its bucket is empty; a rehash
    re-links the nodes the same way."""

    def __init__(self):
        self.n_buckets = 1
        self.next_resize = 0
        self.next: dict[int, object] = {}
        self.head = None
        self.buckets: dict[int, object] = {}

    def _next_buckets(self, n: int) -> int:
        if n < len(_FAST_BUCKETS):
            self.next_resize = _FAST_BUCKETS[n]
            return _FAST_BUCKETS[n]
        for p in _PRIMES:
            if p >= n:
                self.next_resize = p
                return p
        raise ValueError(f'more than {_PRIMES[-1]} keys')

    def _after(self, prev):
        return self.head if prev is _BEFORE_BEGIN else self.next[prev]

    def _link(self, prev, node) -> None:
        if prev is _BEFORE_BEGIN:
            self.head = node
        else:
            self.next[prev] = node

    def insert(self, key: int) -> None:
        if key in self.next:
            return
        n = len(self.next)
        if n + 1 > self.next_resize:
            needed = max(n + 1, 0 if self.next_resize else 11)
            if needed >= self.n_buckets:
                self._rehash(self._next_buckets(max(needed + 1, 2 * self.n_buckets)))
            else:
                self.next_resize = self.n_buckets
        b = key % self.n_buckets
        if b in self.buckets:
            prev = self.buckets[b]
            self.next[key] = self._after(prev)
            self._link(prev, key)
        else:
            self.next[key] = self.head
            self.head = key
            if self.next[key] is not None:
                self.buckets[self.next[key] % self.n_buckets] = key
            self.buckets[b] = _BEFORE_BEGIN

    def _rehash(self, n: int) -> None:
        p, self.head = self.head, None
        new: dict[int, object] = {}
        first_bucket = None
        while p is not None:
            following = self.next[p]
            b = p % n
            if b not in new:
                self.next[p] = self.head
                self.head = p
                new[b] = _BEFORE_BEGIN
                if self.next[p] is not None:
                    new[first_bucket] = p
                first_bucket = b
            else:
                self.next[p] = self._after(new[b])
                self._link(new[b], p)
            p = following
        self.buckets = new
        self.n_buckets = n

    def clear(self) -> None:
        self.next, self.head, self.buckets = {}, None, {}

    def order(self) -> list[int]:
        out = []
        p = self.head
        while p is not None:
            out.append(p)
            p = self.next[p]
        return out


# -- what Jazzy reads --------------------------------------------------------------------------
def _uint64(value: int, field: str, where) -> int:
    if not 0 <= value < U64:
        raise BagFormatError(f'{where}: {field} must be an integer in [0, 2^64) (ros2 bag info '
                             f'reads it as uint64), got {cut(str(value))}')
    return value


def _bag_size(path: Path) -> int:
    """``rcutils_calculate_directory_size`` (depth 1): the regular files of the directory,
    symbolic links followed."""
    total = 0
    for p in path.iterdir():
        try:
            if p.is_file():
                total += p.stat().st_size
        except OSError:
            pass
    return total


def yaml_summary(path: Path, meta: layout.BagMetadata) -> BagSummary:
    """``MetadataIo::read_metadata``: the bag directory's ``metadata.yaml``."""
    where = path / layout.METADATA_NAME
    for k, t in enumerate(meta.topics):
        _uint64(t.message_count, f'topics_with_message_count[{k}] message_count', where)
    if meta.version >= 5:
        for k, f in enumerate(meta.files):
            _uint64(f.starting_time_ns, f'files[{k}] starting_time', where)
            _uint64(f.duration_ns, f'files[{k}] duration', where)
            _uint64(f.message_count, f'files[{k}] message_count', where)
    return BagSummary(
        files=meta.relative_file_paths, bag_size=_bag_size(path),
        storage_identifier=meta.storage_identifier,
        ros_distro=meta.ros_distro if meta.version >= 8 else '',
        starting_time=_uint64(meta.starting_time_ns, 'starting_time', where),
        duration=_uint64(meta.duration_ns, 'duration', where),
        message_count=_uint64(meta.message_count, 'message_count', where),
        topics=[TopicLine(t.name, t.type, t.message_count, t.serialization_format)
                for t in meta.topics])


def ros_distro(f: McapFile, notes: list) -> str:
    """The MCAP plugin's ``ros_distro``: each ``rosbag2`` record in turn, its
    ``serialized_metadata`` decoded (``ros_distro`` from version 8 on), then its
    ``ROS_DISTRO`` key."""
    distro = ''
    for rec in f.rosbag2_records:
        text = rec.get('serialized_metadata', '')
        if text:
            try:
                doc = safe_yaml.loads(text, f'{f.path}: rosbag2 metadata record')
                version = doc.get('version') if isinstance(doc, dict) else None
                if not isinstance(version, int) or isinstance(version, bool):
                    raise safe_yaml.YamlError(f'{f.path}: rosbag2 metadata record: no version')
                if version >= 8:
                    distro = str(doc.get('ros_distro') or '')
            except safe_yaml.YamlError as err:
                notes.append(f'{cut(str(err))} (ros2 bag info would fail on it); ignored')
        if 'ROS_DISTRO' in rec:
            distro = rec['ROS_DISTRO']
    return distro


def storage_summary(path: Path, f: McapFile, notes: list) -> BagSummary | None:
    """``MCAPStorage::read_metadata`` of one file (None where Jazzy's would fail: a channel
    without its schema; the reason goes to ``notes``)."""
    order = StdUnorderedMapOrder()
    s = f.summary
    if s is not None and s.statistics is not None:   # the summary section, as read
        for cid in s.channels:
            order.insert(cid)
        st = s.statistics
        count, start, end = st.message_count, st.message_start_time, st.message_end_time
        per_channel = st.channel_message_counts
        channels, schemas = s.channels, s.schemas
    else:                                            # a scan of the file
        if s is not None:        # the summary was read first, then cleared for the scan
            for cid in s.channels:
                order.insert(cid)
            order.clear()
        stats = f.stats()
        for cid in sorted(f.channels, key=lambda c: f.channel_pos.get(c, (U64, 0))):
            order.insert(cid)
        count = sum(stats.counts.values())
        start = stats.start if stats.start is not None and stats.start != U64 - 1 else 0
        end = stats.end or 0
        per_channel = stats.counts
        channels, schemas = f.channels, f.schemas
    topics = []
    for cid in order.order():
        ch = channels[cid]
        schema = schemas.get(ch.schema_id)
        if schema is None:
            notes.append(f'{path}: channel {cid} ({cut(ch.topic)}) has no schema in the file: '
                         'ros2 bag info fails here ("Could not find schema for topic"); shown '
                         'from the messages')
            return None
        topics.append(TopicLine(ch.topic, schema.name, per_channel.get(cid, 0),
                                ch.message_encoding))
    return BagSummary(files=[str(path)], bag_size=f.size, storage_identifier='mcap',
                      ros_distro=ros_distro(f, notes), starting_time=start,
                      duration=(end - start) % U64, message_count=count, topics=topics)


def data_summary(bag: BagReader, files: list[str], bag_size: int, distro: str) -> BagSummary:
    """The figures of the messages themselves (unsigned), one line per topic and type."""
    start, end = bag.time_range()
    topics = [TopicLine(t.name, t.type, t.message_count, t.serialization_format)
              for t in bag.all_topics]
    return BagSummary(files=files, bag_size=bag_size, storage_identifier='mcap',
                      ros_distro=distro, starting_time=start, duration=end - start,
                      message_count=sum(t.count for t in topics), topics=topics)


# -- the check ---------------------------------------------------------------------------------
def disagreements(shown: BagSummary, data: BagSummary, has_messages: bool) -> list[str]:
    """What ``data`` (the messages) says otherwise than ``shown``, one text per figure."""
    out = []
    if shown.message_count != data.message_count:
        out.append(f'message_count {shown.message_count} (the messages: {data.message_count})')
    if has_messages:
        if shown.starting_time != data.starting_time:
            out.append(f'starting_time {shown.starting_time} ns (the messages: '
                       f'{data.starting_time} ns)')
        if shown.duration != data.duration:
            out.append(f'duration {shown.duration} ns (the messages: {data.duration} ns)')
    counts: dict[tuple, list] = {}
    for t in shown.topics:
        counts.setdefault((t.name, t.type), [0, None])[0] += t.count
    for t in data.topics:
        entry = counts.setdefault((t.name, t.type), [None, 0])
        entry[1] = (entry[1] or 0) + t.count
    for (name, type_name), (a, b) in counts.items():
        label = f'{cut(name)} [{cut(type_name)}]'
        if a is None:
            if b:
                out.append(f'{label} not listed (the messages: {b})')
        elif a != (b or 0):
            out.append(f'{label} count {a} (the messages: {b or 0})')
    return out


def _wrap_note(where, shown: BagSummary, data: BagSummary | None) -> str | None:
    start, duration = shown.starting_time % U64, shown.duration % U64
    if start < 1 << 63 and duration < 1 << 63 and start + duration < 1 << 63:
        return None
    src = data if data is not None else shown
    return (f'{where}: times from 2^63 ns on are shown wrapped to negative, as ros2 bag info '
            f'(int64 nanoseconds) shows them; unsigned: start {src.starting_time} ns, end '
            f'{src.starting_time + src.duration} ns, duration {src.duration} ns')


def info_text(path: str | os.PathLike, warnings: list | None = None) -> str:
    """What ``ros2 bag info`` prints on stdout (the leading and the last newline included).
    Damage the reader stepped over and where the messages disagree with the text go to
    ``warnings`` (one line each)."""
    path = Path(path)
    warnings = [] if warnings is None else warnings
    notes: list[str] = []
    meta = None
    if path.is_dir() and (path / layout.METADATA_NAME).is_file():
        meta = layout.read_metadata(path)
        shown = yaml_summary(path, meta)
        source = path / layout.METADATA_NAME
        unread = None
        if meta.storage_identifier not in ('mcap', ''):
            unread = f'storage {cut(meta.storage_identifier)!r} is not read by this package'
        elif meta.compression_mode or meta.compression_format:
            unread = (f'a compressed bag (compression_format {cut(meta.compression_format)!r}, '
                      f'compression_mode {cut(meta.compression_mode)!r}) is not read by this '
                      'package')
        if unread:
            warnings.append(f'{path}: not checked against its files: {unread}')
            note = _wrap_note(source, shown, None)
            warnings.extend([note] if note else [])
            return format_bag_metadata(shown) + '\n'
    with BagReader(path, metadata=meta) as bag:
        warnings.extend(bag.warnings)
        if meta is not None:
            data = data_summary(bag, shown.files, shown.bag_size, shown.ros_distro)
        elif path.is_dir():
            distro = next((d for d in (ros_distro(f, notes) for f in bag.files) if d), '')
            shown = data = data_summary(bag, [f.path.name for f in bag.files],
                                        _bag_size(path), distro)
            source = path
            notes.append(f'{path}: no metadata.yaml: ros2 bag info refuses such a directory '
                         '("Could not find metadata in bag directory"); shown from the '
                         f'messages of its {len(bag.files)} .mcap file(s)')
        else:
            (f,) = bag.files
            data = data_summary(bag, [str(path)], f.size, '')
            shown = storage_summary(path, f, notes)
            source = f"{path}: the file's summary (Statistics record and channels)"
            if shown is None:
                shown = data
                data.ros_distro = ros_distro(f, [])
        has_messages = any(f.stats().counts for f in bag.files)
        diffs = disagreements(shown, data, has_messages)
    warnings.extend(notes)
    if diffs:
        more = len(diffs) - MAX_DIFFERENCES
        warnings.append(f'{source} disagrees with the messages in the files (stdout shows '
                        f'{"it" if meta is None else "metadata.yaml"}, as ros2 bag info '
                        'does): ' + '; '.join(diffs[:MAX_DIFFERENCES])
                        + (f'; and {more} more' if more > 0 else ''))
    note = _wrap_note(source if meta is not None or not path.is_file() else path, shown, data)
    if note:
        warnings.append(note)
    return format_bag_metadata(shown) + '\n'
