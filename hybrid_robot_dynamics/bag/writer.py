"""MCAP writer (``ros2`` profile) and the rosbag2 bag writer on top of it.

:class:`McapWriter` writes the records of the MCAP specification itself, so that it can
close a chunk whenever asked (``record`` does so on a timer: a killed recorder loses at most
the chunk it was filling) and so that ``process`` can append whole blocks of Message records
built with numpy. The file is the one ``rosbag2_storage_mcap`` writes: Header (profile
``ros2``), zstd chunks holding Schema, Channel and Message records, a Message Index per channel
after each chunk, a ``rosbag2`` Metadata record, Data End with the data-section CRC, then the
summary (Schemas, Channels, Statistics, Chunk Indexes, Metadata Index), Summary Offsets and the
Footer with the summary CRC.

Each chunk with its message indexes goes to the file in one unbuffered ``write``, so an
interrupted process leaves whole records behind.
"""

from __future__ import annotations

import os
import shutil
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import msgtypes as msgdefs
from . import layout
from .errors import BagExistsError, BagError

MAGIC = b'\x89MCAP0\r\n'
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA = 7, 8, 11, 12
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 13, 14, 15

DEFAULT_CHUNK_SIZE = 768 * 1024
"""Bytes of records per chunk before it is closed (mcap's default)."""

LIBRARY = 'hybrid_robot_dynamics.bag'

MESSAGE_HEADER = struct.Struct('<BQHIQQ')
"""opcode, record length, channel id, sequence, log time, publish time (31 bytes)."""


def _str(s: str) -> bytes:
    b = s.encode('utf-8')
    return struct.pack('<I', len(b)) + b


def _bytes(b: bytes) -> bytes:
    return struct.pack('<I', len(b)) + b


def _map(items: dict[str, str]) -> bytes:
    body = b''.join(_str(k) + _str(v) for k, v in items.items())
    return struct.pack('<I', len(body)) + body


def _record(op: int, body: bytes) -> bytes:
    return struct.pack('<BQ', op, len(body)) + body


def message_block_dtype(data_size: int) -> np.dtype:
    """A packed structured dtype of one Message record with ``data_size`` bytes of data."""
    return np.dtype([('op', 'u1'), ('len', '<u8'), ('channel', '<u2'), ('seq', '<u4'),
                     ('log', '<u8'), ('pub', '<u8'), ('data', 'u1', (data_size,))])


@dataclass
class _Chunk:
    buf: list = field(default_factory=list)
    size: int = 0
    start: int = 2 ** 64 - 1
    end: int = 0
    # channel -> (log times, offsets, blocks of log times, blocks of offsets)
    index: dict = field(default_factory=dict)


class McapWriter:
    """Write an MCAP file. Use :meth:`add_schema`, :meth:`add_channel`, then
    :meth:`add_message` / :meth:`add_block`, :meth:`flush` to close the pending chunk, and
    :meth:`close` to write the summary. Times are nanoseconds since the epoch."""

    def __init__(self, path: str | os.PathLike, *, profile: str = 'ros2',
                 compression: str = 'zstd', chunk_size: int = DEFAULT_CHUNK_SIZE,
                 library: str = LIBRARY):
        if compression not in ('zstd', 'lz4', ''):
            raise BagError(f'unsupported chunk compression {compression!r}')
        self.path = Path(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0
        self._crc = 0
        self.compression = compression
        self.chunk_size = chunk_size
        if compression == 'zstd':
            import zstandard
            self._compress = zstandard.ZstdCompressor(level=1).compress
        elif compression == 'lz4':
            import lz4.frame
            self._compress = lz4.frame.compress
        else:
            self._compress = None
        self.schemas: dict[int, bytes] = {}
        self.channels: dict[int, bytes] = {}
        self.channel_counts: dict[int, int] = {}
        self.sequences: dict[int, int] = {}
        self.chunk_indexes: list[bytes] = []
        self.metadata_records: list[tuple[int, int, str]] = []
        self.message_count = 0
        self.start_time = 2 ** 64 - 1
        self.end_time = 0
        self._chunk = _Chunk()
        self._closed = False
        self._write(MAGIC + _record(OP_HEADER, _str(profile) + _str(library)))

    # -- low level ---------------------------------------------------------------------------
    def _write(self, data: bytes, crc: bool = True) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        self._pos += len(data)
        if crc:
            self._crc = zlib.crc32(data, self._crc)

    def _chunk_append(self, data: bytes) -> int:
        off = self._chunk.size
        self._chunk.buf.append(data)
        self._chunk.size += len(data)
        return off

    # -- schemas, channels -------------------------------------------------------------------
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self.schemas) + 1
        rec = _record(OP_SCHEMA, struct.pack('<H', sid) + _str(name) + _str(encoding)
                      + _bytes(data))
        self.schemas[sid] = rec
        self._chunk_append(rec)
        return sid

    def add_channel(self, schema_id: int, topic: str, message_encoding: str,
                    metadata: dict[str, str]) -> int:
        cid = len(self.channels) + 1
        rec = _record(OP_CHANNEL, struct.pack('<HH', cid, schema_id) + _str(topic)
                      + _str(message_encoding) + _map(metadata))
        self.channels[cid] = rec
        self.channel_counts[cid] = 0
        self.sequences[cid] = 0
        self._chunk_append(rec)
        return cid

    # -- messages ----------------------------------------------------------------------------
    def add_message(self, channel_id: int, log_time: int, data: bytes,
                    publish_time: int | None = None) -> None:
        """Append one message to the pending chunk (closing it when it is full)."""
        seq = self.sequences[channel_id]
        self.sequences[channel_id] = seq + 1
        pub = log_time if publish_time is None else publish_time
        head = MESSAGE_HEADER.pack(OP_MESSAGE, 22 + len(data), channel_id, seq & 0xFFFFFFFF,
                                   log_time, pub)
        ch = self._chunk
        off = ch.size
        ch.buf.append(head)
        ch.buf.append(data)
        ch.size += 31 + len(data)
        entry = ch.index.get(channel_id)
        if entry is None:
            entry = ch.index[channel_id] = ([], [], [], [])
        entry[0].append(log_time)
        entry[1].append(off)
        if log_time < ch.start:
            ch.start = log_time
        if log_time > ch.end:
            ch.end = log_time
        self.channel_counts[channel_id] += 1
        self.message_count += 1
        if ch.size >= self.chunk_size:
            self.flush()

    def add_block(self, block: np.ndarray, channels: np.ndarray, log_times: np.ndarray,
                  offsets: np.ndarray) -> None:
        """Append a block of complete Message records built by the caller (e.g. rows of
        :func:`message_block_dtype` arrays laid side by side): ``block`` is its bytes as a
        uint8 array or structured array, ``channels``/``log_times``/``offsets`` (per message,
        offsets from the block's start) feed the message index. Sequence numbers in the
        block are the caller's (use :meth:`next_sequences`). The block is not split: keep it
        near :attr:`chunk_size`."""
        data = block.tobytes()
        base = self._chunk_append(data)
        ch = self._chunk
        log_times = np.asarray(log_times, dtype=np.uint64)
        channels = np.asarray(channels)
        offsets = np.asarray(offsets, dtype=np.uint64) + np.uint64(base)
        for cid in np.unique(channels):
            sel = channels == cid
            cid = int(cid)
            entry = ch.index.get(cid)
            if entry is None:
                entry = ch.index[cid] = ([], [], [], [])
            entry[2].append(log_times[sel])
            entry[3].append(offsets[sel])
            n = int(np.count_nonzero(sel))
            self.channel_counts[cid] += n
            self.message_count += n
        if len(log_times):
            ch.start = min(ch.start, int(log_times.min()))
            ch.end = max(ch.end, int(log_times.max()))
        if ch.size >= self.chunk_size:
            self.flush()

    def next_sequences(self, channel_id: int, n: int) -> np.ndarray:
        """Reserve ``n`` sequence numbers of a channel (for :meth:`add_block`)."""
        s = self.sequences[channel_id]
        self.sequences[channel_id] = s + n
        return (np.arange(s, s + n, dtype=np.uint64) & 0xFFFFFFFF).astype(np.uint32)

    def flush(self) -> bool:
        """Close the pending chunk, if it holds anything, and write it with its message
        indexes in one ``write``. Returns whether a chunk was written."""
        ch = self._chunk
        if not ch.size:
            return False
        self._chunk = _Chunk()
        raw = b''.join(ch.buf)
        crc = zlib.crc32(raw)
        comp = self._compress(raw) if self._compress else raw
        start = ch.start if ch.index else 0
        end = ch.end if ch.index else 0
        body = (struct.pack('<QQQI', start, end, len(raw), crc) + _str(self.compression)
                + struct.pack('<Q', len(comp)))
        chunk_rec = struct.pack('<BQ', OP_CHUNK, len(body) + len(comp)) + body
        chunk_start = self._pos
        chunk_len = len(chunk_rec) + len(comp)
        parts = [chunk_rec, comp]
        idx_offsets = []
        pos = chunk_start + chunk_len
        for cid in sorted(ch.index):
            times, offs, time_blocks, off_blocks = ch.index[cid]
            t = np.concatenate([np.asarray(times, dtype=np.uint64)] + time_blocks)
            o = np.concatenate([np.asarray(offs, dtype=np.uint64)] + off_blocks)
            order = np.lexsort((o, t))
            pairs = np.empty((len(t), 2), dtype='<u8')
            pairs[:, 0] = t[order]
            pairs[:, 1] = o[order]
            rec = _record(OP_MESSAGE_INDEX, struct.pack('<HI', cid, pairs.nbytes)
                          + pairs.tobytes())
            idx_offsets.append((cid, pos))
            parts.append(rec)
            pos += len(rec)
        index_len = pos - chunk_start - chunk_len
        self._write(b''.join(parts))
        if ch.index:
            self.start_time = min(self.start_time, start)
            self.end_time = max(self.end_time, end)
        offs_body = b''.join(struct.pack('<HQ', c, o) for c, o in idx_offsets)
        self.chunk_indexes.append(_record(
            OP_CHUNK_INDEX,
            struct.pack('<QQQQ', start, end, chunk_start, chunk_len)
            + struct.pack('<I', len(offs_body)) + offs_body
            + struct.pack('<Q', index_len) + _str(self.compression)
            + struct.pack('<QQ', len(comp), len(raw))))
        return True

    def add_metadata(self, name: str, items: dict[str, str]) -> None:
        """A Metadata record (after flushing the pending chunk)."""
        self.flush()
        rec = _record(OP_METADATA, _str(name) + _map(items))
        self.metadata_records.append((self._pos, len(rec), name))
        self._write(rec)

    def close(self) -> None:
        """Flush, write Data End, the summary, the summary offsets and the footer."""
        if self._closed:
            return
        self.flush()
        self._write(_record(OP_DATA_END, struct.pack('<I', self._crc)), crc=False)
        summary_start = self._pos
        groups = []
        out = []
        pos = summary_start

        def group(op: int, records: list[bytes]) -> None:
            nonlocal pos
            if not records:
                return
            data = b''.join(records)
            groups.append((op, pos, len(data)))
            out.append(data)
            pos += len(data)

        group(OP_SCHEMA, list(self.schemas.values()))
        group(OP_CHANNEL, list(self.channels.values()))
        counts = b''.join(struct.pack('<HQ', c, n) for c, n in sorted(self.channel_counts.items()))
        start = self.start_time if self.message_count else 0
        group(OP_STATISTICS, [_record(OP_STATISTICS, struct.pack(
            '<QHIIIIQQ', self.message_count, len(self.schemas), len(self.channels), 0,
            len(self.metadata_records), len(self.chunk_indexes), start, self.end_time)
            + struct.pack('<I', len(counts)) + counts)])
        group(OP_CHUNK_INDEX, self.chunk_indexes)
        group(OP_METADATA_INDEX, [_record(OP_METADATA_INDEX, struct.pack('<QQ', o, n) + _str(nm))
                                  for o, n, nm in self.metadata_records])
        offset_start = pos
        for op, gstart, glen in groups:
            out.append(_record(OP_SUMMARY_OFFSET, struct.pack('<BQQ', op, gstart, glen)))
        footer_head = struct.pack('<BQQQ', OP_FOOTER, 20, summary_start, offset_start)
        summary = b''.join(out) + footer_head
        crc = zlib.crc32(summary)
        self._write(summary + struct.pack('<I', crc) + MAGIC, crc=False)
        os.close(self._fd)
        self._closed = True

    def abort(self) -> None:
        """Close the file descriptor without finishing the file."""
        if not self._closed:
            self._closed = True
            os.close(self._fd)


@dataclass
class Topic:
    """A topic of a :class:`BagWriter`: its MCAP channel and its metadata entry."""

    channel_id: int
    meta: layout.TopicMetadata


class BagWriter:
    """Write a rosbag2 bag directory (``metadata.yaml`` + ``NAME_0.mcap``).

    ``bag_dir`` must not exist. ``name`` (default: the directory's name) names the MCAP
    file, so that a bag written under a temporary directory can be renamed to ``name``
    (:meth:`close` with ``rename_to``). :meth:`flush` closes the pending chunk and rewrites
    ``metadata.yaml`` with the counts so far, so a killed recorder leaves a readable bag.
    """

    def __init__(self, bag_dir: str | os.PathLike, *, name: str | None = None,
                 compression: str = 'zstd', chunk_size: int = DEFAULT_CHUNK_SIZE):
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists():
            raise BagExistsError(f'{self.bag_dir}: exists already, not overwriting')
        try:
            self.bag_dir.mkdir(parents=True)
        except FileExistsError as err:
            raise BagExistsError(f'{self.bag_dir}: exists already, not overwriting') from err
        except OSError as err:
            raise BagError(f'{self.bag_dir}: cannot create: {err.strerror}') from err
        self.file_name = layout.mcap_file_name(name or self.bag_dir.name)
        self.mcap = McapWriter(self.bag_dir / self.file_name, compression=compression,
                               chunk_size=chunk_size)
        self.topics: dict[str, Topic] = {}
        self._schema_ids: dict[str, int] = {}

    def add_topic(self, name: str, type_name: str, qos_profiles: list[dict] | None = None,
                  *, definition: str | None = None, type_hash: str | None = None,
                  serialization_format: str = 'cdr') -> Topic:
        """Register a topic (``type_name`` ``pkg/msg/Type``); the schema text and hash come
        from the installed interface files unless given."""
        if name in self.topics:
            return self.topics[name]
        type_name = msgdefs.normalize_type(type_name)
        sid = self._schema_ids.get(type_name)
        if sid is None:
            text = definition if definition is not None else msgdefs.message_definition(
                type_name)
            sid = self.mcap.add_schema(type_name, 'ros2msg', text.encode('utf-8'))
            self._schema_ids[type_name] = sid
        thash = msgdefs.type_hash(type_name) if type_hash is None else type_hash
        profiles = list(qos_profiles) if qos_profiles is not None else [dict(layout.DEFAULT_QOS)]
        cid = self.mcap.add_channel(sid, name, serialization_format, {
            'offered_qos_profiles': layout.qos_yaml_string(profiles),
            'topic_type_hash': thash})
        topic = Topic(cid, layout.TopicMetadata(name, type_name, 0, serialization_format,
                                                profiles, thash))
        self.topics[name] = topic
        return topic

    def write(self, topic: Topic, log_time: int, data: bytes,
              publish_time: int | None = None) -> None:
        self.mcap.add_message(topic.channel_id, log_time, data, publish_time)

    def metadata(self) -> layout.BagMetadata:
        m = self.mcap
        for t in self.topics.values():
            t.meta.message_count = m.channel_counts[t.channel_id]
        start = m.start_time if m.message_count and m.start_time < 2 ** 64 - 1 else 0
        duration = max(0, m.end_time - start) if m.message_count else 0
        count = sum(t.meta.message_count for t in self.topics.values())
        return layout.BagMetadata(
            topics=[t.meta for t in self.topics.values()],
            files=[layout.FileInfo(self.file_name, start, duration, count)],
            starting_time_ns=start, duration_ns=duration, message_count=count)

    def flush(self) -> bool:
        """Close the pending chunk and update ``metadata.yaml`` (only counts of written
        chunks appear there)."""
        wrote = self.mcap.flush()
        if wrote:
            layout.write_metadata(self.bag_dir, self.metadata())
        return wrote

    def close(self, rename_to: str | os.PathLike | None = None) -> Path:
        """Finish the MCAP file (with the ``rosbag2`` metadata record) and ``metadata.yaml``;
        optionally rename the directory (atomic, same file system). Returns the bag path."""
        self.mcap.flush()
        meta = self.metadata()
        info = layout.dump_yaml(meta.to_dict()['rosbag2_bagfile_information'])
        self.mcap.add_metadata('rosbag2', {'serialized_metadata': info,
                                           'ROS_DISTRO': layout.ROS_DISTRO})
        self.mcap.close()
        layout.write_metadata(self.bag_dir, meta)
        if rename_to is not None:
            target = Path(rename_to)
            if target.exists():
                raise BagExistsError(f'{target}: exists already, not overwriting')
            os.rename(self.bag_dir, target)
            self.bag_dir = target
        return self.bag_dir

    def abort(self) -> None:
        """Stop writing and delete the directory (used for temporary outputs)."""
        self.mcap.abort()
        shutil.rmtree(self.bag_dir, ignore_errors=True)
