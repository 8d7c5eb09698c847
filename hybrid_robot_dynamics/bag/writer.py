"""Writing rosbag2 bags in MCAP storage (profile ``ros2``), as ``ros2 bag record -s mcap``
writes them.

Two MCAP writers sit under :class:`BagWriter`:

* :class:`StreamMcap` (the default; ``record`` uses it): the ``mcap`` library's
  ``mcap.writer.Writer`` does all of it (records, chunks, compression, CRCs, message and chunk
  indexes, statistics, summary). Its ``flush()`` closes the pending chunk, which ``record``
  does on a timer, so a killed recorder loses at most that chunk.
* :class:`BlockMcap` (``bulk=True``; ``process`` uses it): ``process`` packs millions of
  Message records with numpy (:func:`message_block_dtype`) and hands them over a chunk at a
  time (:meth:`BlockMcap.add_block`). Every other record (Header, Schema, Channel, Chunk, Chunk
  Index, Metadata, Metadata Index, Statistics, Data End, Summary Offset, Footer) is built with
  the library's record types (``mcap.records``). The exception is a chunk's Message Index
  records, which are packed with numpy from the block's (log time, offset) pairs:
  through the library's record type they cost a Python object per message. The chunk and
  summary CRCs are left at 0 ("not computed", as the format allows); a compressed chunk carries
  the compressor's own content checksum instead (zstd's or lz4's frame checksum, checked
  whenever the chunk is decompressed).

Writes go straight to the file descriptor. A write that fails (a full disk) cuts the file back
to the end of the last complete write, so the records before stay whole and readable, and
raises :class:`BagWriteError` naming the file.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message,
                          Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.writer import MCAP0_MAGIC, CompressionType, IndexType, Writer

from .. import msgtypes as msgdefs
from . import layout
from .errors import BagError, BagExistsError, BagWriteError

DEFAULT_CHUNK_SIZE = 768 * 1024
"""Bytes of records per chunk before it is closed (rosbag2's MCAP default)."""

LIBRARY = 'hybrid_robot_dynamics.bag'
ZSTD_LEVEL = 1
"""zstd level of :class:`BlockMcap` (fast; the library writer uses zstd's default)."""


def message_block_dtype(data_size: int) -> np.dtype:
    """A packed structured dtype of one Message record with ``data_size`` bytes of data:
    ``op`` (set it to :data:`MESSAGE_OPCODE`), ``len`` (``data_size + 22``), ``channel``,
    ``seq``, ``log``, ``pub``, ``data``."""
    return np.dtype([('op', 'u1'), ('len', '<u8'), ('channel', '<u2'), ('seq', '<u4'),
                     ('log', '<u8'), ('pub', '<u8'), ('data', 'u1', (data_size,))])


MESSAGE_OPCODE = int(Opcode.MESSAGE)


class _Sink:
    """An unbuffered, append-only file written with ``os.write``: each :meth:`write` is one
    record group; a failed write cuts the file back to the end of the previous one."""

    def __init__(self, path: Path):
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self.pos = 0
        self.failed: OSError | None = None

    def write(self, data) -> int:
        if self.failed is not None:
            raise BagWriteError(f'{self.path}: cannot write: {self.failed.strerror}')
        view = memoryview(data)
        start = self.pos
        try:
            while view:
                n = os.write(self.fd, view)
                view = view[n:]
                self.pos += n
        except OSError as err:
            self.failed = err
            try:
                os.ftruncate(self.fd, start)
            except OSError:
                pass
            self.pos = start
            raise BagWriteError(f'{self.path}: cannot write: {err.strerror or err}') from err
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class _Counts:
    """Messages per channel and the time range of what was added."""

    def __init__(self):
        self.channel_counts: dict[int, int] = {}
        self.message_count = 0
        self.start_time = 2 ** 64 - 1
        self.end_time = 0

    def add(self, cid: int, n: int, lo: int, hi: int) -> None:
        self.channel_counts[cid] = self.channel_counts.get(cid, 0) + n
        self.message_count += n
        self.start_time = min(self.start_time, lo)
        self.end_time = max(self.end_time, hi)


class StreamMcap(_Counts):
    """An MCAP file written by ``mcap.writer.Writer`` (see the module docstring)."""

    def __init__(self, path: str | os.PathLike, *, profile: str = 'ros2',
                 compression: str = 'zstd', chunk_size: int = DEFAULT_CHUNK_SIZE,
                 library: str = LIBRARY):
        super().__init__()
        kinds = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                 '': CompressionType.NONE}
        if compression not in kinds:
            raise BagError(f'unsupported chunk compression {compression!r}')
        self.path = Path(path)
        self.compression = compression
        self.chunk_size = chunk_size
        self._sink = _Sink(self.path)
        self._w = Writer(self._sink, chunk_size=chunk_size, compression=kinds[compression],
                         index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                         use_chunking=True, use_statistics=True, use_summary_offsets=True,
                         enable_crcs=True)
        self._sequences: dict[int, int] = {}
        self._pending = 0
        self._closed = False
        self._w.start(profile=profile, library=library)

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        return self._w.register_schema(name, encoding, data)

    def add_channel(self, schema_id: int, topic: str, message_encoding: str,
                    metadata: dict[str, str]) -> int:
        cid = self._w.register_channel(topic, message_encoding, schema_id, dict(metadata))
        self._sequences[cid] = 0
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes,
                    publish_time: int | None = None) -> None:
        seq = self._sequences[channel_id]
        self._sequences[channel_id] = seq + 1
        self._w.add_message(channel_id, log_time, data,
                            log_time if publish_time is None else publish_time,
                            seq & 0xFFFFFFFF)
        self.add(channel_id, 1, log_time, log_time)
        self._pending += 1

    def add_block(self, *args, **kwargs) -> None:
        raise BagError('add_block needs a bulk writer: BagWriter(..., bulk=True)')

    def flush(self) -> bool:
        """Close the pending chunk and write it; returns whether there was one."""
        wrote = self._pending > 0
        self._w.flush()
        self._pending = 0
        return wrote

    def add_metadata(self, name: str, items: dict[str, str]) -> None:
        self._w.add_metadata(name, dict(items))

    def close(self) -> None:
        if not self._closed:
            self._w.finish()
            self._closed = True
            self._sink.close()

    def abort(self) -> None:
        self._closed = True
        self._sink.close()


@dataclass
class _Pending:
    parts: list
    size: int = 0
    start: int = 2 ** 64 - 1
    end: int = 0
    n: int = 0


class BlockMcap(_Counts):
    """An MCAP file written a chunk at a time from numpy-packed Message records (see the
    module docstring). :meth:`add_message` also works, one message at a time."""

    def __init__(self, path: str | os.PathLike, *, profile: str = 'ros2',
                 compression: str = 'zstd', chunk_size: int = DEFAULT_CHUNK_SIZE,
                 library: str = LIBRARY):
        super().__init__()
        if compression == 'zstd':
            import zstandard
            self._compress = zstandard.ZstdCompressor(level=ZSTD_LEVEL,
                                                      write_checksum=True).compress
        elif compression == 'lz4':
            import lz4.frame

            def lz4_compress(data: bytes) -> bytes:
                return lz4.frame.compress(data, content_checksum=True)
            self._compress = lz4_compress
        elif compression == '':
            self._compress = None
        else:
            raise BagError(f'unsupported chunk compression {compression!r}')
        self.path = Path(path)
        self.compression = compression
        self.chunk_size = chunk_size
        self._sink = _Sink(self.path)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.sequences: dict[int, int] = {}
        self.chunk_indexes: list[ChunkIndex] = []
        self.metadata_indexes: list[MetadataIndex] = []
        self._chunk = self._new_chunk()
        self._closed = False
        self._sink.write(MCAP0_MAGIC + self._bytes(Header(profile, library)))

    @staticmethod
    def _bytes(record) -> bytes:
        rb = RecordBuilder()
        record.write(rb)
        return rb.end()

    @staticmethod
    def _new_chunk() -> _Pending:
        p = _Pending([])
        p.index = {}  # channel -> ([log times], [offsets]) of blocks
        return p

    def _append(self, data: bytes) -> int:
        off = self._chunk.size
        self._chunk.parts.append(data)
        self._chunk.size += len(data)
        return off

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self.schemas) + 1
        self.schemas[sid] = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._append(self._bytes(self.schemas[sid]))
        return sid

    def add_channel(self, schema_id: int, topic: str, message_encoding: str,
                    metadata: dict[str, str]) -> int:
        cid = len(self.channels) + 1
        self.channels[cid] = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                                     metadata=dict(metadata), schema_id=schema_id)
        self.sequences[cid] = 0
        self._append(self._bytes(self.channels[cid]))
        return cid

    def _index(self, cid: int, times: np.ndarray, offsets: np.ndarray) -> None:
        entry = self._chunk.index.setdefault(cid, ([], []))
        entry[0].append(times)
        entry[1].append(offsets)

    def add_message(self, channel_id: int, log_time: int, data: bytes,
                    publish_time: int | None = None) -> None:
        seq = self.sequences[channel_id]
        self.sequences[channel_id] = seq + 1
        rec = Message(channel_id=channel_id, log_time=log_time, data=data,
                      publish_time=log_time if publish_time is None else publish_time,
                      sequence=seq & 0xFFFFFFFF)
        off = self._append(self._bytes(rec))
        self._index(channel_id, np.array([log_time], dtype=np.uint64),
                    np.array([off], dtype=np.uint64))
        self._note(channel_id, 1, log_time, log_time)
        if self._chunk.size >= self.chunk_size:
            self.flush()

    def _note(self, cid: int, n: int, lo: int, hi: int) -> None:
        ch = self._chunk
        ch.start, ch.end, ch.n = min(ch.start, lo), max(ch.end, hi), ch.n + n
        self.add(cid, n, lo, hi)

    def add_block(self, block: np.ndarray, channels: np.ndarray, log_times: np.ndarray,
                  offsets: np.ndarray) -> None:
        """Append a block of complete Message records built by the caller (rows of
        :func:`message_block_dtype` arrays laid side by side): ``block`` is its bytes as a
        uint8 or structured array; ``channels``/``log_times``/``offsets`` (per message,
        offsets from the block's start) feed the message index. Sequence numbers in the
        block are the caller's (:meth:`next_sequences`). The block is not split: keep it near
        :attr:`chunk_size`."""
        base = self._append(block.tobytes())
        log_times = np.asarray(log_times, dtype=np.uint64)
        channels = np.asarray(channels)
        offsets = np.asarray(offsets, dtype=np.uint64) + np.uint64(base)
        for cid in np.unique(channels).tolist():
            sel = channels == cid
            t = log_times[sel]
            self._index(cid, t, offsets[sel])
            self._note(cid, len(t), int(t.min()), int(t.max()))
        if self._chunk.size >= self.chunk_size:
            self.flush()

    def next_sequences(self, channel_id: int, n: int) -> np.ndarray:
        """Reserve ``n`` sequence numbers of a channel (for :meth:`add_block`)."""
        s = self.sequences[channel_id]
        self.sequences[channel_id] = s + n
        return (np.arange(s, s + n, dtype=np.uint64) & 0xFFFFFFFF).astype(np.uint32)

    def flush(self) -> bool:
        """Close the pending chunk, if it holds anything, and write it with its message
        indexes in one write. Returns whether a chunk was written."""
        ch = self._chunk
        if not ch.size:
            return False
        self._chunk = self._new_chunk()
        raw = b''.join(ch.parts)
        comp = self._compress(raw) if self._compress else raw
        start, end = (ch.start, ch.end) if ch.n else (0, 0)
        chunk = Chunk(compression=self.compression, data=comp, message_start_time=start,
                      message_end_time=end, uncompressed_crc=0,
                      uncompressed_size=len(raw))
        chunk_rec = self._bytes(chunk)
        chunk_start = self._sink.tell()
        parts = [chunk_rec]
        pos = chunk_start + len(chunk_rec)
        offsets = {}
        for cid in sorted(ch.index):
            t = np.concatenate(ch.index[cid][0])
            o = np.concatenate(ch.index[cid][1])
            order = np.lexsort((o, t))
            rec = _message_index(cid, t[order], o[order])
            offsets[cid] = pos
            parts.append(rec)
            pos += len(rec)
        self._sink.write(b''.join(parts))
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_start,
            chunk_length=len(chunk_rec), message_index_offsets=offsets,
            message_index_length=pos - chunk_start - len(chunk_rec),
            compression=self.compression, compressed_size=len(comp),
            uncompressed_size=len(raw)))
        return True

    def add_metadata(self, name: str, items: dict[str, str]) -> None:
        """A Metadata record (after flushing the pending chunk)."""
        self.flush()
        rec = self._bytes(Metadata(name=name, metadata=dict(items)))
        self.metadata_indexes.append(MetadataIndex(offset=self._sink.tell(), length=len(rec),
                                                   name=name))
        self._sink.write(rec)

    def close(self) -> None:
        """Flush, write Data End, the summary, the summary offsets and the footer."""
        if self._closed:
            return
        self.flush()
        self._sink.write(self._bytes(DataEnd(data_section_crc=0)))
        summary_start = self._sink.tell()
        rb = RecordBuilder()
        offsets = []
        counts = dict(sorted(self.channel_counts.items()))
        groups = [(Opcode.SCHEMA, list(self.schemas.values())),
                  (Opcode.CHANNEL, list(self.channels.values())),
                  (Opcode.STATISTICS, [Statistics(
                      message_count=self.message_count, schema_count=len(self.schemas),
                      channel_count=len(self.channels), attachment_count=0,
                      metadata_count=len(self.metadata_indexes),
                      chunk_count=len(self.chunk_indexes),
                      message_start_time=self.start_time if self.message_count else 0,
                      message_end_time=self.end_time, channel_message_counts=counts)]),
                  (Opcode.CHUNK_INDEX, self.chunk_indexes),
                  (Opcode.METADATA_INDEX, self.metadata_indexes)]
        for op, records in groups:
            if not records:
                continue
            begin = rb.count
            for r in records:
                r.write(rb)
            offsets.append(SummaryOffset(group_opcode=op, group_start=summary_start + begin,
                                         group_length=rb.count - begin))
        offset_start = summary_start + rb.count
        for so in offsets:
            so.write(rb)
        Footer(summary_start=summary_start, summary_offset_start=offset_start,
               summary_crc=0).write(rb)
        self._sink.write(rb.end() + MCAP0_MAGIC)
        self._sink.close()
        self._closed = True

    def abort(self) -> None:
        """Close the file descriptor without finishing the file."""
        self._closed = True
        self._sink.close()


_INDEX_HEAD = np.dtype([('op', 'u1'), ('len', '<u8'), ('channel', '<u2'), ('nbytes', '<u4')])
"""The head of a Message Index record: opcode, record length, channel, bytes of entries."""
_FRAME = 9
"""Opcode (1 byte) and record length (8 bytes) before every record's body."""


def _message_index(cid: int, times: np.ndarray, offsets: np.ndarray) -> bytes:
    """A Message Index record of one channel from its (log time, offset) pairs."""
    pairs = np.empty((len(times), 2), dtype='<u8')
    pairs[:, 0] = times
    pairs[:, 1] = offsets
    head = np.zeros(1, dtype=_INDEX_HEAD)
    head['op'] = int(Opcode.MESSAGE_INDEX)
    head['len'] = _INDEX_HEAD.itemsize - _FRAME + pairs.nbytes
    head['channel'] = cid
    head['nbytes'] = pairs.nbytes
    return head.tobytes() + pairs.tobytes()


@dataclass
class Topic:
    """A topic of a :class:`BagWriter`: its MCAP channel and its metadata entry."""

    channel_id: int
    meta: layout.TopicMetadata


class BagWriter:
    """Write a rosbag2 bag directory (``metadata.yaml`` + ``NAME_0.mcap``).

    ``bag_dir`` must not exist, unless ``create`` is False: then it is an empty directory
    the caller made (a temporary from :func:`..outputs.atomic_dir`). ``name`` (default: the
    directory's name) names the MCAP file, so that a bag written under a temporary directory
    can be renamed to ``name``. ``bulk`` selects :class:`BlockMcap` (``writer.mcap.add_block``)
    instead of the library's writer. :meth:`flush` closes the pending chunk and rewrites
    ``metadata.yaml`` with the counts so far, so a killed recorder leaves a readable bag.
    """

    def __init__(self, bag_dir: str | os.PathLike, *, name: str | None = None,
                 compression: str = 'zstd', chunk_size: int = DEFAULT_CHUNK_SIZE,
                 bulk: bool = False, create: bool = True, reserve_bytes: int = 0):
        self.bag_dir = Path(bag_dir)
        if create:
            if self.bag_dir.exists() or self.bag_dir.is_symlink():
                raise BagExistsError(f'{self.bag_dir}: exists already, not overwriting')
            try:
                self.bag_dir.mkdir(parents=True)
            except FileExistsError as err:
                raise BagExistsError(f'{self.bag_dir}: exists already, not overwriting') \
                    from err
            except OSError as err:
                raise BagError(f'{self.bag_dir}: cannot create: {err.strerror}') from err
        self.file_name = layout.mcap_file_name(name or self.bag_dir.name)
        cls = BlockMcap if bulk else StreamMcap
        try:
            self.mcap = cls(self.bag_dir / self.file_name, compression=compression,
                            chunk_size=chunk_size)
        except OSError as err:
            raise BagError(f'{self.bag_dir / self.file_name}: cannot create: '
                           f'{err.strerror}') from err
        self.topics: dict[tuple[str, str], Topic] = {}   # by (name, type)
        self._schema_ids: dict[str, int] = {}
        self._flushed = self._snapshot()
        self._reserve = None
        if reserve_bytes > 0:
            self._reserve = self.bag_dir / f'.{self.file_name}.reserve'
            fd = os.open(self._reserve, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            try:
                os.posix_fallocate(fd, 0, reserve_bytes)
            except OSError:
                pass
            finally:
                os.close(fd)

    def release_reserve(self) -> None:
        """Give back the space reserved for the last ``metadata.yaml`` and the summary."""
        if self._reserve is not None:
            try:
                os.unlink(self._reserve)
            except OSError:
                pass
            self._reserve = None

    @property
    def path(self) -> Path:
        """The MCAP file."""
        return self.bag_dir / self.file_name

    def add_topic(self, name: str, type_name: str, qos_profiles: list[dict] | None = None,
                  *, definition: str | None = None, type_hash: str | None = None,
                  serialization_format: str = 'cdr') -> Topic:
        """Register a topic (``type_name`` ``pkg/msg/Type``); the schema text and hash come
        from the installed interface files (through the ament index) unless given. A name
        registered again with another type gets a channel of its own (as MCAP allows; rosbag2
        lists each channel), with the same type it is the same topic."""
        type_name = msgdefs.normalize_type(type_name)
        if (name, type_name) in self.topics:
            return self.topics[(name, type_name)]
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
        self.topics[(name, type_name)] = topic
        return topic

    def write(self, topic: Topic, log_time: int, data: bytes,
              publish_time: int | None = None) -> None:
        self.mcap.add_message(topic.channel_id, log_time, data, publish_time)

    def _snapshot(self) -> tuple:
        m = self.mcap
        return (dict(m.channel_counts), m.message_count, m.start_time, m.end_time)

    def metadata(self, snapshot: tuple | None = None) -> layout.BagMetadata:
        """``metadata.yaml`` of what was added (or of a :meth:`_snapshot`)."""
        counts, total, start, end = snapshot or self._snapshot()
        for t in self.topics.values():
            t.meta.message_count = counts.get(t.channel_id, 0)
        start = start if total else 0
        duration = max(0, end - start) if total else 0
        count = sum(t.meta.message_count for t in self.topics.values())
        return layout.BagMetadata(
            topics=[t.meta for t in self.topics.values()],
            files=[layout.FileInfo(self.file_name, start, duration, count)],
            starting_time_ns=start, duration_ns=duration, message_count=count)

    def flush(self) -> bool:
        """Close the pending chunk and update ``metadata.yaml`` (only counts of written
        chunks appear there). Raises :class:`BagWriteError` when the file cannot be written."""
        wrote = self.mcap.flush()
        if wrote:
            self._flushed = self._snapshot()
            layout.write_metadata(self.bag_dir, self.metadata(self._flushed))
        return wrote

    def close(self, rename_to: str | os.PathLike | None = None) -> Path:
        """Finish the MCAP file (with the ``rosbag2`` metadata record) and ``metadata.yaml``;
        optionally rename the directory (atomic, same file system). Returns the bag path."""
        self.release_reserve()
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

    def salvage(self) -> layout.BagMetadata:
        """After a failed write: close the file as it is (its complete records stay) and
        write ``metadata.yaml`` of the messages the file holds, read back from it. Raises
        :class:`BagWriteError` if even ``metadata.yaml`` cannot be written."""
        self.mcap.abort()
        self.release_reserve()
        from .reader import McapFile
        counts: dict[int, int] = {}
        start = end = None
        with McapFile(self.path) as f:     # this writer's file: its channel ids
            st = f.stats()
            start, end = st.start, st.end
        for t in self.topics.values():
            counts[t.channel_id] = st.counts.get(t.channel_id, 0)
        total = sum(counts.values())
        meta = self.metadata((counts, total, start or 0, end or 0))
        layout.write_metadata(self.bag_dir, meta)
        return meta

    def abort(self) -> None:
        """Stop writing and delete the directory (used for temporary outputs)."""
        self.mcap.abort()
        self.release_reserve()
        shutil.rmtree(self.bag_dir, ignore_errors=True)
