"""Reading rosbag2 bags in MCAP storage: the file structure through the ``mcap`` library, the
Message records of each chunk in bulk with numpy.

What the ``mcap`` library does here (``mcap.stream_reader``, ``mcap.reader``,
``mcap.records``): the magic; the records of the file's top level (Header, Footer, the
summary, Chunk, Chunk Index, Statistics, Metadata, Data End, and Schema, Channel and Message
records outside chunks), where its ``StreamReader`` skips records of opcodes it does not know
and notices a record cut off by the end of the file; chunk decompression and the chunk and
data-section CRCs; and parsing each Schema and Channel record found inside a chunk
(``Schema.read``, ``Channel.read``).

What this module does itself: it walks the records inside a decompressed chunk (its own loop,
:meth:`McapFile._messages`, not the library's ``breakup_chunk``): it skips records of opcodes
it does not know, refuses a record whose length runs past the chunk or a chunk that ends
inside a record head (the library's loop would return a cut-off Message's remaining bytes as
its data), and reads the fixed 31-byte heads of the Message records (channel, sequence, log
time, publish time) for all of a chunk's messages at once with numpy, instead of one Python
object per message (``bench/bench_bag.py`` measures the ratio). A chunk whose messages all
have the same size, the usual case for a recorded setpoint topic, is checked and read without
a Python loop.

:class:`McapFile` opens one file:

* with a summary that has chunk indexes, the chunks come from the indexes;
* otherwise the data section is read from the start: a complete file without a summary, or a
  file whose recorder was killed. Every record before the first cut or unreadable byte counts,
  and the data-section CRC is checked when the file has one;
* channels and schemas come from the summary when it lists them, otherwise from the records
  inside the chunks;
* counts and times always come from the messages themselves. A Statistics record is never
  trusted for them.

:class:`BagReader` opens a bag directory (``metadata.yaml`` and its files), a directory holding
only ``.mcap`` files (the recorder died before it wrote ``metadata.yaml``), or one ``.mcap``
file. Its messages come in log-time order across files and chunks, as ``ros2 bag play``
plays them: chunks are merged where their time ranges overlap.
"""

from __future__ import annotations

import io
import os
import struct
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import (EndOfFile, InvalidMagic, McapError, RecordLengthLimitExceeded,
                             UnsupportedCompressionError)
from mcap.opcode import Opcode
from mcap.reader import FOOTER_SIZE, SeekingReader
from mcap.records import (Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema,
                          Statistics)
from mcap.stream_reader import (MAGIC_SIZE, CRCValidationError, StreamReader,
                                get_chunk_data_stream, read_magic)

from .. import safe_yaml
from . import layout
from ..errors import cut
from .errors import BagFormatError, BagNotFoundError, TopicError

RECORD_LIMIT = 1 << 30
"""The largest record (and uncompressed chunk) accepted, bytes: a larger length is taken as
corruption instead of an allocation."""
LOOSE_BATCH = 4096
"""Messages outside chunks (an unchunked file) are grouped into batches of this many."""
SERVICE_EVENT_SUFFIX = '/_service_event'
ROSBAG2_RECORDS = 64
"""How many ``rosbag2`` Metadata records of a file are kept (the last ones count)."""

_MESSAGE_HEAD = np.dtype([('op', 'u1'), ('len', '<u8'), ('channel', '<u2'), ('seq', '<u4'),
                          ('log', '<u8'), ('pub', '<u8')])
"""The fixed head of a Message record: opcode, record length, then the Message fields before
its data (31 bytes)."""
_FRAME = 9
"""Opcode (1 byte) and record length (8 bytes) before every record's body."""
_U64 = struct.Struct('<Q')
_NO_TOPIC = np.uint16(0xFFFF)


@dataclass
class MessageArrays:
    """A batch of messages in log-time order.

    ``channel`` (uint16), ``sequence`` (uint32), ``log_time`` and ``publish_time`` (uint64
    ns, as MCAP stores them: 2^64 - 1 is a legal time and sorts last), ``offset`` and ``size``
    (int64) locate each message's data in ``buf``. From
    :class:`McapFile` the channel ids are the file's; from :class:`BagReader` they are the
    bag's topic ids (``BagReader.topic_names``).
    """

    buf: bytes
    channel: np.ndarray
    sequence: np.ndarray
    log_time: np.ndarray
    publish_time: np.ndarray
    offset: np.ndarray
    size: np.ndarray

    def __len__(self) -> int:
        return len(self.channel)

    def data(self, i: int) -> bytes:
        o = int(self.offset[i])
        return self.buf[o:o + int(self.size[i])]

    def select(self, mask: np.ndarray) -> 'MessageArrays':
        return MessageArrays(self.buf, self.channel[mask], self.sequence[mask],
                             self.log_time[mask], self.publish_time[mask], self.offset[mask],
                             self.size[mask])

    def uniform_rows(self) -> np.ndarray | None:
        """The data as an (N, size) uint8 array when all messages have the same size
        (a strided view when they are evenly spaced, else a gathered copy), else None."""
        n = len(self)
        if n == 0:
            return np.empty((0, 0), dtype=np.uint8)
        size = int(self.size[0])
        if not np.all(self.size == size):
            return None
        base = np.frombuffer(self.buf, dtype=np.uint8)
        first = int(self.offset[0])
        if n == 1:
            return base[first:first + size].reshape(1, size)
        steps = np.diff(self.offset)
        stride = int(steps[0])
        if stride >= size and np.all(steps == stride):
            return np.lib.stride_tricks.as_strided(base[first:], shape=(n, size),
                                                   strides=(stride, 1), writeable=False)
        return base[self.offset[:, None] + np.arange(size)]


def _empty_arrays(buf: bytes = b'') -> MessageArrays:
    z = np.empty(0, dtype=np.int64)
    t = np.empty(0, dtype=np.uint64)
    return MessageArrays(buf, np.empty(0, dtype=np.uint16), np.empty(0, dtype=np.uint32),
                         t, t, z, z)


def _sorted(arrays: MessageArrays) -> MessageArrays:
    """Stable log-time order (file order among equal times)."""
    t = arrays.log_time
    if len(t) < 2 or bool(np.all(t[1:] >= t[:-1])):
        return arrays
    return arrays.select(np.argsort(t, kind='stable'))


def _concat(parts: list[MessageArrays]) -> MessageArrays:
    """One batch of several (their buffers joined), in stable log-time order."""
    if len(parts) == 1:
        return _sorted(parts[0])
    shift = np.cumsum([0] + [len(p.buf) for p in parts[:-1]])
    merged = MessageArrays(
        b''.join(p.buf for p in parts),
        np.concatenate([p.channel for p in parts]),
        np.concatenate([p.sequence for p in parts]),
        np.concatenate([p.log_time for p in parts]),
        np.concatenate([p.publish_time for p in parts]),
        np.concatenate([p.offset + s for p, s in zip(parts, shift)]),
        np.concatenate([p.size for p in parts]))
    return _sorted(merged)


@dataclass(frozen=True)
class ChunkRef:
    """One chunk of a file: where a record reader started at ``offset`` meets it next, its
    declared time range, and the channel ids its index lists (None: not known)."""

    file: int
    order: int
    offset: int
    start: int
    end: int
    channels: frozenset | None = None


@dataclass
class _Stats:
    counts: dict = field(default_factory=dict)
    start: int | None = None
    end: int | None = None

    def add(self, arrays: MessageArrays) -> None:
        if not len(arrays):
            return
        ids, n = np.unique(arrays.channel, return_counts=True)
        for cid, k in zip(ids.tolist(), n.tolist()):
            self.counts[cid] = self.counts.get(cid, 0) + k
        lo, hi = int(arrays.log_time.min()), int(arrays.log_time.max())
        self.start = lo if self.start is None else min(self.start, lo)
        self.end = hi if self.end is None else max(self.end, hi)



class McapFile:
    """One MCAP file (see the module docstring). Raises :class:`BagNotFoundError` or
    :class:`BagFormatError`; damage the reader can step over (a cut at the end, an
    unreadable summary) goes to :attr:`warnings` instead."""

    def __init__(self, path: str | os.PathLike, index: int = 0):
        self.path = Path(path)
        self.index = index
        try:
            self._fh = open(self.path, 'rb')
        except FileNotFoundError as err:
            raise BagNotFoundError(f'{self.path}: no such file') from err
        except OSError as err:
            raise BagNotFoundError(f'{self.path}: {err.strerror}') from err
        self.size = os.fstat(self._fh.fileno()).st_size
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunks: list[ChunkRef] = []
        self.loose: list[MessageArrays] = []
        self.metadata: dict[str, dict] = {}
        self.rosbag2_records: deque[dict] = deque(maxlen=ROSBAG2_RECORDS)
        """The ``rosbag2`` Metadata records in file (summary index) order, the last
        :data:`ROSBAG2_RECORDS` of them."""
        self.summary = None
        """The summary section as the ``mcap`` library reads it (None: none readable)."""
        self.channel_pos: dict[int, tuple[int, int]] = {}
        """Where each channel's first Channel record was met: (file offset, -1) at the top
        level, (chunk offset, offset inside the chunk) inside a chunk."""
        self.statistics: Statistics | None = None
        self.profile = ''
        self.library = ''
        self.has_summary = False
        self.complete = False
        self.truncated_at: int | None = None
        self.warnings: list[str] = []
        self._stats: dict[int, _Stats] = {}
        try:
            self._open()
        except BagFormatError:
            self._fh.close()
            raise
        except (struct.error, ValueError, UnicodeDecodeError, McapError) as err:
            self._fh.close()
            raise self._err(f'corrupt MCAP: {cut(str(err))}') from err

    # -- helpers -----------------------------------------------------------------------------
    def close(self) -> None:
        self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _err(self, text: str) -> BagFormatError:
        return BagFormatError(f'{self.path}: {text}')

    def _warn(self, text: str) -> None:
        self.warnings.append(f'{self.path}: {text}')

    @property
    def finalised(self) -> bool:
        """The file ends with its footer (the writer closed it)."""
        return self.complete

    def _records(self, offset: int, **kw) -> Iterator:
        self._fh.seek(offset)
        return StreamReader(self._fh, skip_magic=True, record_size_limit=RECORD_LIMIT,
                            **kw).records

    # -- opening -----------------------------------------------------------------------------
    def _open(self) -> None:
        if self.size < MAGIC_SIZE:
            raise self._err(f'not an MCAP file ({self.size} bytes, shorter than the magic)')
        self._fh.seek(0)
        try:
            header = next(StreamReader(self._fh, record_size_limit=RECORD_LIMIT).records)
        except InvalidMagic as err:
            raise self._err('not an MCAP file (bad magic)') from err
        except (EndOfFile, struct.error) as err:
            raise self._err(f'truncated MCAP: the file ends at byte {self.size}, inside its '
                            'header') from err
        if not isinstance(header, Header):
            raise self._err('corrupt MCAP: no Header record after the magic')
        self.profile, self.library = header.profile, header.library
        if not self._read_summary():
            self._scan()
        if self._channels_incomplete():
            for ref in self.chunks:
                self.read_chunk(ref)

    def _footer(self) -> Footer | None:
        if self.size < 2 * MAGIC_SIZE + FOOTER_SIZE:
            return None
        self._fh.seek(self.size - MAGIC_SIZE)
        try:
            read_magic(ReadDataStream(self._fh))
        except (InvalidMagic, EndOfFile, struct.error):
            return None
        try:
            footer = next(self._records(self.size - MAGIC_SIZE - FOOTER_SIZE))
        except (McapError, struct.error, ValueError, StopIteration):
            return None
        return footer if isinstance(footer, Footer) else None

    def _read_summary(self) -> bool:
        footer = self._footer()
        if footer is None:
            return False
        self.complete = True
        if footer.summary_start == 0:
            return False     # a complete file without a summary: read its data section
        try:
            self._fh.seek(0)
            summary = SeekingReader(self._fh, record_size_limit=RECORD_LIMIT).get_summary()
        except (McapError, struct.error, ValueError, UnicodeDecodeError) as err:
            self._warn(f'unreadable MCAP summary ({cut(str(err))}); reading the data '
                       'section instead')
            return False
        if summary is None:
            return False
        self.summary = summary
        end = footer.summary_start
        bad = [ci for ci in summary.chunk_indexes
               if not 0 < ci.chunk_start_offset < ci.chunk_start_offset + ci.chunk_length <= end]
        if bad or not summary.chunk_indexes:
            if bad:
                self._warn(f'the summary\'s chunk index points outside the data section (to '
                           f'byte {bad[0].chunk_start_offset}); reading the data section '
                           'instead')
            return False
        self.has_summary = True
        self.schemas.update(summary.schemas)
        self.channels.update(summary.channels)
        self.statistics = summary.statistics
        self.chunks = [ChunkRef(self.index, i, ci.chunk_start_offset, ci.message_start_time,
                                ci.message_end_time,
                                frozenset(ci.message_index_offsets) if ci.message_index_offsets
                                and self.channels else None)
                       for i, ci in enumerate(summary.chunk_indexes)]
        try:
            self._fh.seek(0)
            for rec in SeekingReader(self._fh, record_size_limit=RECORD_LIMIT).iter_metadata():
                self._add_metadata(rec)
        except (McapError, struct.error, ValueError, UnicodeDecodeError, StopIteration):
            self._warn('unreadable MCAP metadata records; ignored')
        return True

    def _scan(self) -> None:
        """Read the records from the start (no usable summary)."""
        self._fh.seek(0)
        records = StreamReader(self._fh, emit_chunks=True, validate_crcs=True,
                               record_size_limit=RECORD_LIMIT).records
        loose: list[Message] = []
        order = 0
        while True:
            pos = self._fh.tell()
            try:
                rec = next(records)
            except StopIteration:
                break
            except CRCValidationError as err:
                raise self._err(f'corrupt MCAP: data section CRC mismatch (Data End says '
                                f'{err.expected:#010x}, the data give {err.actual:#010x})'
                                ) from err
            except (EndOfFile, struct.error):
                if pos < self.size:
                    self.truncated_at = pos
                    self._warn(f'truncated MCAP: the record at byte {pos} is cut off by the '
                               f'end of the file (byte {self.size}); read up to there')
                elif not self.complete:
                    self._warn('not finalised (no MCAP footer: the recorder did not stop '
                               'cleanly); read every complete chunk')
                break
            except RecordLengthLimitExceeded as err:
                raise self._err(f'corrupt MCAP: record at byte {pos}: {err}') from err
            except (McapError, ValueError, UnicodeDecodeError) as err:
                raise self._err(f'corrupt MCAP: record at byte {pos}: {cut(str(err))}'
                                ) from err
            if isinstance(rec, Chunk):
                self.chunks.append(ChunkRef(self.index, order, pos, rec.message_start_time,
                                            rec.message_end_time))
                order += 1
            elif isinstance(rec, Schema):
                self.schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel):
                self.channels.setdefault(rec.id, rec)
                self._seen_channel(rec.id, (pos, -1))
            elif isinstance(rec, Message):
                loose.append(rec)
                if len(loose) >= LOOSE_BATCH:
                    self._add_loose(loose)
                    loose = []
            elif isinstance(rec, Metadata):
                self._add_metadata(rec)
            elif isinstance(rec, Statistics):
                self.statistics = rec
            elif isinstance(rec, Footer):
                self.complete = True
            elif isinstance(rec, DataEnd):
                pass
        self._add_loose(loose)

    def _add_loose(self, msgs: list[Message]) -> None:
        if not msgs:
            return
        sizes = np.array([len(m.data) for m in msgs], dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        arrays = _sorted(MessageArrays(
            b''.join(m.data for m in msgs),
            np.array([m.channel_id for m in msgs], dtype=np.uint16),
            np.array([m.sequence for m in msgs], dtype=np.uint32),
            np.array([m.log_time for m in msgs], dtype=np.uint64),
            np.array([m.publish_time for m in msgs], dtype=np.uint64),
            offsets, sizes))
        k = len(self.loose)
        self.loose.append(arrays)
        ref = ChunkRef(self.index, -1 - k, -1, int(arrays.log_time[0]),
                       int(arrays.log_time.max()))
        self.chunks.append(ref)
        st = self._stats[ref.order] = _Stats()
        st.add(arrays)

    def _channels_incomplete(self) -> bool:
        if any(ref.offset >= 0 for ref in self.chunks) and not self.has_summary:
            return True   # read from the start: channels may be inside the chunks only
        if not self.channels:
            return any(ref.offset >= 0 for ref in self.chunks)
        if any(ch.schema_id and ch.schema_id not in self.schemas
               for ch in self.channels.values()):
            return True   # the summary repeats the channels but not their schemas
        return any(ref.channels is not None and not ref.channels <= self.channels.keys()
                   for ref in self.chunks)

    # -- chunks ------------------------------------------------------------------------------
    def chunk_bytes(self, ref: ChunkRef) -> bytes:
        """The uncompressed records of a chunk (its CRC checked by the library)."""
        where = f'chunk at byte {ref.offset}'
        try:
            rec = next(self._records(ref.offset, emit_chunks=True))
        except (EndOfFile, struct.error, StopIteration) as err:
            raise self._err(f'truncated MCAP: {where} runs past the end of the file (byte '
                            f'{self.size})') from err
        except (McapError, ValueError, UnicodeDecodeError) as err:
            raise self._err(f'corrupt MCAP: {where}: {cut(str(err))}') from err
        if not isinstance(rec, Chunk):
            raise self._err(f'corrupt MCAP: no Chunk record at byte {ref.offset}')
        if rec.compression not in ('', 'zstd', 'lz4'):
            raise self._err(f'{where}: unsupported compression {cut(rec.compression)!r}')
        if rec.uncompressed_size > RECORD_LIMIT:
            raise self._err(f'corrupt MCAP: {where} claims {rec.uncompressed_size} bytes')
        try:
            stream, n = get_chunk_data_stream(rec, validate_crc=True)
            raw = stream.read(n) if n else b''
        except CRCValidationError as err:
            raise self._err(f'corrupt MCAP: {where}: CRC mismatch') from err
        except UnsupportedCompressionError as err:
            raise self._err(f'{where}: {err}') from err
        except Exception as err:  # zstd and lz4 raise their own error types
            raise self._err(f'corrupt MCAP: {where} does not decompress '
                            f'({rec.compression or "none"}): {cut(str(err))}') from err
        if len(raw) != rec.uncompressed_size:
            raise self._err(f'corrupt MCAP: {where} holds {len(raw)} bytes, its record says '
                            f'{rec.uncompressed_size}')
        return raw

    def read_chunk(self, ref: ChunkRef) -> MessageArrays:
        """The messages of a chunk in log-time order (file channel ids); registers the
        schemas and channels found inside it."""
        if ref.offset < 0:
            return self.loose[-1 - ref.order]
        raw = self.chunk_bytes(ref)
        arrays = _sorted(self._messages(raw, ref.offset))
        if ref.order not in self._stats:
            st = self._stats[ref.order] = _Stats()
            st.add(arrays)
        return arrays

    def _add_metadata(self, rec: Metadata) -> None:
        self.metadata[rec.name] = dict(rec.metadata)
        if rec.name == 'rosbag2':
            self.rosbag2_records.append(dict(rec.metadata))

    def _seen_channel(self, cid: int, where: tuple[int, int]) -> None:
        old = self.channel_pos.get(cid)
        if old is None or where < old:
            self.channel_pos[cid] = where

    def _register(self, op: int, body: bytes, where: int, inner: int = 0) -> None:
        try:
            stream = ReadDataStream(io.BytesIO(body))
            if op == Opcode.SCHEMA:
                s = Schema.read(stream)
                self.schemas.setdefault(s.id, s)
            else:
                c = Channel.read(stream)
                self.channels.setdefault(c.id, c)
                self._seen_channel(c.id, (where, inner))
        except (McapError, struct.error, ValueError, UnicodeDecodeError) as err:
            raise self._err(f'corrupt MCAP: bad {Opcode(op).name.title()} record in the chunk '
                            f'at byte {where}') from err

    def _messages(self, raw: bytes, where: int) -> MessageArrays:
        """Find the Message records of a decompressed chunk and read their heads."""
        end = len(raw)
        buf = np.frombuffer(raw, dtype=np.uint8)
        singles: list[int] = []
        block = None
        pos = 0
        tried = False
        message, schema, channel = int(Opcode.MESSAGE), int(Opcode.SCHEMA), int(Opcode.CHANNEL)
        while pos < end:
            if pos + _FRAME > end:
                raise self._err(f'corrupt MCAP: record cut off inside the chunk at byte {where}')
            op = raw[pos]
            (n,) = _U64.unpack_from(raw, pos + 1)
            nxt = pos + _FRAME + n
            if nxt > end:
                raise self._err(f'corrupt MCAP: record at offset {pos} of the chunk at byte '
                                f'{where} runs past the chunk')
            if op == message:
                if n < _MESSAGE_HEAD.itemsize - _FRAME:
                    raise self._err(f'corrupt MCAP: short Message record in the chunk at byte '
                                    f'{where}')
                if not tried:
                    tried = True
                    stride = _FRAME + n
                    if (end - pos) % stride == 0:
                        k = (end - pos) // stride
                        view = np.lib.stride_tricks.as_strided(
                            buf[pos:], shape=(k, _MESSAGE_HEAD.itemsize), strides=(stride, 1))
                        heads = view.copy().view(_MESSAGE_HEAD).ravel()
                        if np.all(heads['op'] == message) and np.all(heads['len'] == n):
                            block = (pos, stride, heads)
                            break
                singles.append(pos)
            elif op == schema or op == channel:
                self._register(op, raw[pos + _FRAME:nxt], where, pos)
            pos = nxt
        if block is not None:     # the first Message and every record after it: one size
            first, stride, heads = block
            start = np.arange(first, end, stride, dtype=np.int64)
        elif singles:
            start = np.asarray(singles, dtype=np.int64)
            heads = buf[start[:, None] + np.arange(_MESSAGE_HEAD.itemsize)].copy().view(
                _MESSAGE_HEAD).ravel()
        else:
            return _empty_arrays(raw)
        size = heads['len'].astype(np.int64) - (_MESSAGE_HEAD.itemsize - _FRAME)
        return MessageArrays(raw, heads['channel'].copy(), heads['seq'].copy(),
                             heads['log'].astype(np.uint64), heads['pub'].astype(np.uint64),
                             start + _MESSAGE_HEAD.itemsize, size)

    def stats(self) -> _Stats:
        """Messages per channel and the time range, from every message of the file."""
        for ref in self.chunks:
            if ref.order not in self._stats:
                self.read_chunk(ref)
        total = _Stats()
        for st in self._stats.values():
            for cid, n in st.counts.items():
                total.counts[cid] = total.counts.get(cid, 0) + n
            for t in (st.start, st.end):
                if t is not None:
                    total.start = t if total.start is None else min(total.start, t)
                    total.end = t if total.end is None else max(total.end, t)
        return total


@dataclass
class TopicInfo:
    """A topic of a bag as :class:`BagReader` sees it (``message_count`` from the messages)."""

    name: str
    type: str
    serialization_format: str
    offered_qos_profiles: list = field(default_factory=list)
    type_description_hash: str = ''
    id: int = 0
    count: int = field(default=0, repr=False)
    reader: 'BagReader | None' = field(default=None, repr=False, compare=False)

    @property
    def message_count(self) -> int:
        """Messages of the topic in the bag's files (counted on first use)."""
        if self.reader is not None:
            self.reader._count()
        return self.count

    @property
    def is_service_event(self) -> bool:
        """A service's event topic, as rosbag2 tells them: ``.../_service_event`` of a type
        ``pkg/srv/Name_Event``."""
        return is_service_event(self.name, self.type)


def is_service_event(topic: str, type_name: str) -> bool:
    return (len(topic) > len(SERVICE_EVENT_SUFFIX) and topic.endswith(SERVICE_EVENT_SUFFIX)
            and len(type_name) > len('_Event') and '/srv/' in type_name
            and type_name.endswith('_Event'))


def _absolute(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def bag_files(path: Path, metadata: layout.BagMetadata) -> tuple[list[Path], list[str]]:
    """The files ``metadata.yaml`` lists, resolved as rosbag2 resolves them (relative to the
    bag directory; version 3 and older: relative to its parent, the names include the bag
    directory). A file listed twice is read once (with a warning); a path outside the bag
    directory is refused."""
    base = path.parent if metadata.version < 4 else path
    root = os.path.realpath(path)
    out: list[Path] = []
    seen: set[str] = set()
    warnings = []
    for name in metadata.relative_file_paths:
        p = Path(name)
        where = f'{path / layout.METADATA_NAME}: file {cut(name)!r}'
        if p.is_absolute():
            raise BagFormatError(f'{where}: an absolute path (only files of the bag directory '
                                 'are read)')
        real = os.path.realpath(base / p)
        if not real.startswith(root.rstrip(os.sep) + os.sep):
            raise BagFormatError(f'{where}: outside the bag directory {path}')
        if real in seen:
            warnings.append(f'{where}: listed twice; read once')
            continue
        seen.add(real)
        out.append(base / p)
    return out, warnings


class BagReader:
    """A rosbag2 bag (see the module docstring). Raises :class:`BagNotFoundError` or
    :class:`BagFormatError`. :attr:`warnings` holds one line per damage stepped over."""

    def __init__(self, path: str | os.PathLike, metadata: layout.BagMetadata | None = None):
        """``metadata``: the bag directory's ``metadata.yaml`` when the caller has read it
        already (it is read here otherwise)."""
        self.path = Path(path)
        self.metadata: layout.BagMetadata | None = None
        self.warnings: list[str] = []
        if not self.path.exists():
            raise BagNotFoundError(f'{self.path}: no such bag (no file or directory)')
        if self.path.is_dir():
            if (self.path / layout.METADATA_NAME).is_file():
                self.metadata = metadata or layout.read_metadata(self.path)
                if self.metadata.storage_identifier not in ('mcap', ''):
                    raise BagFormatError(
                        f'{self.path}: storage {cut(self.metadata.storage_identifier)!r} is '
                        'not supported (only mcap)')
                if self.metadata.compression_mode or self.metadata.compression_format:
                    raise BagFormatError(
                        f'{self.path}: a compressed bag (compression_format '
                        f'{cut(self.metadata.compression_format)!r}, compression_mode '
                        f'{cut(self.metadata.compression_mode)!r}) is not supported; '
                        'decompress it first (ros2 bag convert)')
                files, warn = bag_files(self.path, self.metadata)
                self.warnings += warn
                if not files:
                    raise BagFormatError(f'{self.path / layout.METADATA_NAME}: lists no files')
            else:
                files = sorted(self.path.glob('*.mcap'))
                if not files:
                    raise BagNotFoundError(f'{self.path}: not a bag (no metadata.yaml and no '
                                           '.mcap file)')
        else:
            files = [self.path]
        for f in files:
            if not f.is_file():
                raise BagNotFoundError(f'{f}: no such file (listed in '
                                       f'{self.path / layout.METADATA_NAME})')
        self.files: list[McapFile] = []
        try:
            for i, f in enumerate(files):
                mf = McapFile(f, i)
                self.files.append(mf)
                self.warnings += mf.warnings
        except Exception:
            self.close()
            raise
        self._build_topics()
        self._counted = False

    def close(self) -> None:
        for f in self.files:
            f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def finalised(self) -> bool:
        return all(f.finalised for f in self.files)

    # -- topics ------------------------------------------------------------------------------
    def _build_topics(self) -> None:
        """One :class:`TopicInfo` per (name, type): two channels of one topic name with two
        types stay two topics (rosbag2 lists MCAP channels that way), channels of one name and
        type in several files are one. ``metadata.yaml``'s entries come first, in its order."""
        old = getattr(self, '_all', {})
        self._all: dict[tuple[str, str], TopicInfo] = dict(old)   # known topics keep ids
        if self.metadata:
            for m in self.metadata.topics:
                key = (m.name, m.type)
                if key not in self._all:
                    self._all[key] = TopicInfo(m.name, m.type, m.serialization_format,
                                               m.offered_qos_profiles, m.type_description_hash,
                                               reader=self)
        self._luts: list[np.ndarray] = []
        index = {k: i for i, k in enumerate(self._all)}
        self._names: dict[str, list[tuple[str, str]]] = {}
        for k in self._all:
            self._names.setdefault(k[0], []).append(k)
        for f in self.files:
            lut = np.full(65536, _NO_TOPIC, dtype=np.uint16)
            for cid, ch in sorted(f.channels.items()):
                schema = f.schemas.get(ch.schema_id)
                key = self._channel_key(ch.topic, schema.name if schema else '')
                if key not in self._all:
                    self._all[key] = TopicInfo(
                        ch.topic, key[1], ch.message_encoding, _channel_qos(ch),
                        ch.metadata.get('topic_type_hash', ''), reader=self)
                    index[key] = len(index)
                    self._names.setdefault(key[0], []).append(key)
                lut[cid] = index[key]
            self._luts.append(lut)
        if len(self._all) >= int(_NO_TOPIC):
            raise BagFormatError(f'{self.path}: {len(self._all)} topics (names and types); at '
                                 f'most {int(_NO_TOPIC) - 1} are read')
        self._by_name: dict[str, list[TopicInfo]] = {}
        for k, info in enumerate(self._all.values()):
            info.id = k
            self._by_name.setdefault(_absolute(info.name), []).append(info)
        self.topic_names = [info.name for info in self._all.values()]

    def _channel_key(self, topic: str, type_name: str) -> tuple[str, str]:
        """The (name, type) a channel belongs to: its own, or a known topic of that name whose
        type is the same once normalised (``pkg/Type`` = ``pkg/msg/Type``); a channel without
        a schema joins the one known topic of its name."""
        key = (topic, type_name)
        if key in self._all:
            return key
        same = self._names.get(topic, ())
        if not type_name:
            return same[0] if len(same) == 1 else key
        for k in same:
            try:
                if _normalized_type(k[1]) == _normalized_type(type_name):
                    return k
            except ValueError:
                continue
        return key

    def _count(self) -> None:
        if self._counted:
            return
        self._counted = True
        stats = [f.stats() for f in self.files]
        if any(int(lut[cid]) == _NO_TOPIC for lut, st in zip(self._luts, stats)
               for cid in st.counts):
            self._build_topics()    # channels found inside chunks while counting
        for info in self._all.values():
            info.count = 0
        self.start_ns = self.end_ns = None
        infos = list(self._all.values())
        for f, lut, st in zip(self.files, self._luts, stats):
            for cid, n in st.counts.items():
                tid = int(lut[cid])
                if tid == _NO_TOPIC:
                    raise f._err(f'corrupt MCAP: {n} message(s) on channel {cid}, which no '
                                 'Channel record defines')
                infos[tid].count += n
            for t in (st.start, st.end):
                if t is not None:
                    self.start_ns = t if self.start_ns is None else min(self.start_ns, t)
                    self.end_ns = t if self.end_ns is None else max(self.end_ns, t)

    def declared_topics(self) -> list[TopicInfo]:
        """The topics without the service-event topics, without reading the messages
        (``message_count`` is filled only once :attr:`topics` was asked for)."""
        return [t for t in self._all.values() if not t.is_service_event]

    @property
    def all_topics(self) -> list[TopicInfo]:
        """Every topic (one per name and type), service-event topics included, with counts
        from the messages."""
        self._count()
        return list(self._all.values())

    @property
    def topics(self) -> list[TopicInfo]:
        """The topics without the service-event topics, with counts from the messages."""
        return [t for t in self.all_topics if not t.is_service_event]

    @property
    def services(self) -> list[TopicInfo]:
        """The service-event topics."""
        return [t for t in self.all_topics if t.is_service_event]

    def time_range(self) -> tuple[int, int]:
        """(first, last) log time of all messages, ns ((0, 0) for none)."""
        self._count()
        if self.start_ns is None:
            return 0, 0
        return self.start_ns, self.end_ns

    def expected_count(self, topic: 'TopicInfo | str') -> int:
        """The count of a topic from ``metadata.yaml`` or the MCAP statistics, without reading
        the messages (for a progress bar; 0 when unknown)."""
        info = topic if isinstance(topic, TopicInfo) else self.topic(topic)
        if self.metadata:
            for t in self.metadata.topics:
                if (t.name, t.type) == (info.name, info.type):
                    return t.message_count
        total = 0
        for f, lut in zip(self.files, self._luts):
            if f.statistics:
                total += sum(n for cid, n in f.statistics.channel_message_counts.items()
                             if cid < 65536 and int(lut[cid]) == info.id)
        return total

    def topics_named(self, name: str) -> list[TopicInfo]:
        """The topics (one per type) of the name ``name`` (``/x`` and ``x`` are the same)."""
        return list(self._by_name.get(_absolute(name), []))

    def topic(self, name: str, type_name: str | None = None) -> TopicInfo:
        """The topic ``name``; ``/x`` and ``x`` name the same topic whichever way it was
        recorded. With ``type_name``, the topic of that name and type; without, the name must
        have one type in the bag (:class:`TopicError` naming the types otherwise)."""
        found = self.topics_named(name)
        if not found:
            have = ', '.join(f'{t.name} ({t.type}, {t.message_count})'
                             for t in self.topics) or 'none'
            raise TopicError(f'{self.path}: no topic {_absolute(cut(name))} in the bag; its '
                             f'topics: {cut(have, 1000)}')
        if type_name is not None:
            for info in found:
                if info.type == type_name:
                    return info
            raise TopicError(f'{self.path}: topic {found[0].name} has type '
                             f'{_types_text(found)}, expected {type_name}')
        if len(found) > 1:
            raise TopicError(f'{self.path}: topic {found[0].name} carries {len(found)} types '
                             f'in the bag: {_types_text(found, counts=True)}')
        return found[0]

    # -- messages ----------------------------------------------------------------------------
    def _load(self, ref: ChunkRef) -> MessageArrays:
        f = self.files[ref.file]
        arrays = f.read_chunk(ref)
        if not len(arrays):
            return arrays
        lut = self._luts[ref.file]
        tid = lut[arrays.channel]
        if np.any(tid == _NO_TOPIC):
            # channels defined inside this very chunk: refresh the table once
            self._build_topics()
            self._counted = False
            lut = self._luts[ref.file]
            tid = lut[arrays.channel]
            if np.any(tid == _NO_TOPIC):
                cid = int(arrays.channel[np.flatnonzero(tid == _NO_TOPIC)[0]])
                raise f._err(f'corrupt MCAP: a message on channel {cid}, which no Channel '
                             'record defines')
        return MessageArrays(arrays.buf, tid, arrays.sequence, arrays.log_time,
                             arrays.publish_time, arrays.offset, arrays.size)

    def iter_chunks(self, topics: 'Sequence[str | TopicInfo] | None' = None
                    ) -> Iterator[tuple[McapFile | None, MessageArrays]]:
        """Batches of messages of the given topics (all if None; a name must have one type,
        a :class:`TopicInfo` names one type) in log-time order across files and chunks:
        ``(file, arrays)``, ``file`` None for a batch merged from several files;
        ``arrays.channel`` holds topic ids (:attr:`topic_names`)."""
        want = None
        if topics is not None:
            want = np.zeros(65536, dtype=bool)
            for t in topics:
                want[(t if isinstance(t, TopicInfo) else self.topic(t)).id] = True
        refs = []
        for f, lut in zip(self.files, self._luts):
            for ref in f.chunks:
                if want is not None and ref.channels is not None and not any(
                        want[lut[c]] for c in ref.channels if lut[c] != _NO_TOPIC):
                    continue
                refs.append(ref)
        refs.sort(key=lambda r: (r.start, r.file, r.order))

        def load(ref):
            a = self._load(ref)
            if want is not None and len(a):
                mask = want[a.channel]
                if not mask.all():
                    a = a.select(mask)
            return a

        pending: list[MessageArrays] = []
        i = 0
        while i < len(refs) or pending:
            if not pending:
                a = load(refs[i])
                i += 1
                if len(a):
                    pending.append(a)
                continue
            tmin = min(int(p.log_time[0]) for p in pending)
            while i < len(refs) and refs[i].start <= tmin:
                a = load(refs[i])
                i += 1
                if len(a):
                    pending.append(a)
                    tmin = min(tmin, int(a.log_time[0]))
            horizon = refs[i].start if i < len(refs) else None
            if horizon is None:
                out, pending = pending, []
            else:
                out, rest = [], []
                for p in pending:
                    k = int(np.searchsorted(p.log_time, np.uint64(horizon), side='left'))
                    if k == len(p):
                        out.append(p)
                    else:
                        if k:
                            out.append(p.select(slice(0, k)))
                        rest.append(p.select(slice(k, None)))
                pending = rest
            if not out:
                continue
            src = self.files[refs[0].file] if len(self.files) == 1 else None
            yield src, _concat(out)

    def iter_messages(self, topics: 'Sequence[str | TopicInfo] | None' = None
                      ) -> Iterator[tuple[str, int, int, bytes]]:
        """(topic, log_time, publish_time, data) in log-time order across files and
        chunks."""
        names = self.topic_names
        for _, arrays in self.iter_chunks(topics):
            buf = arrays.buf
            for cid, log, pub, o, n in zip(arrays.channel.tolist(), arrays.log_time.tolist(),
                                           arrays.publish_time.tolist(),
                                           arrays.offset.tolist(), arrays.size.tolist()):
                yield names[cid], log, pub, buf[o:o + n]


def _types_text(found: list, counts: bool = False) -> str:
    return ', '.join(f'{t.type or "(no schema)"}' + (f' ({t.message_count} messages)'
                                                      if counts else '') for t in found)


def _normalized_type(type_name: str) -> str:
    """``pkg/Type`` and ``pkg/msg/Type`` as one spelling (no lookup: names are compared)."""
    parts = type_name.split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3:
        return type_name
    raise ValueError(type_name)


def _channel_qos(ch: Channel) -> list:
    text = ch.metadata.get('offered_qos_profiles', '')
    if not text:
        return []
    try:
        return layout.parse_qos(safe_yaml.loads(text, f'channel {ch.topic}'), str(ch.topic))
    except (safe_yaml.YamlError, BagFormatError):
        return []
