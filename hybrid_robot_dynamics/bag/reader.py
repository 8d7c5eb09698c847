"""MCAP reader for rosbag2 bags, with batch access to the messages of each chunk.

:class:`McapReader` reads one MCAP file: the summary (schemas, channels, statistics, chunk
indexes) when the file is finalised, or else a linear scan of the data section (a file whose
recorder was killed: every complete chunk is read; a record cut off in the middle is an error,
as is a bad magic, a CRC mismatch or a chunk that does not decompress). Messages come chunk by
chunk as :class:`MessageArrays` (numpy arrays of channel, sequence, times and the data's offset
and size in the uncompressed chunk), found through the chunk's message indexes when they are
there and consistent, by walking the chunk's records otherwise.

:class:`BagReader` opens a bag directory (``metadata.yaml`` and its files), a directory holding
only ``.mcap`` files (a bag whose recorder was killed before it wrote ``metadata.yaml``), or one
``.mcap`` file.
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np
import yaml

from . import layout
from .errors import BagFormatError, BagNotFoundError, TopicError
from .writer import (MAGIC, OP_CHANNEL, OP_CHUNK, OP_CHUNK_INDEX, OP_DATA_END, OP_FOOTER,
                     OP_HEADER, OP_MESSAGE, OP_MESSAGE_INDEX, OP_METADATA, OP_SCHEMA,
                     OP_STATISTICS)

_U64_MAX = 2 ** 64 - 1
_HEADER_FIELDS = np.dtype([('op', 'u1'), ('len', '<u8'), ('channel', '<u2'), ('seq', '<u4'),
                           ('log', '<u8'), ('pub', '<u8')])


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict


@dataclass(frozen=True)
class ChunkInfo:
    """Where a chunk is: file offset and length of the Chunk record, its time range, and the
    file range of the message index records after it (length 0: none)."""

    start: int
    length: int
    message_start_time: int
    message_end_time: int
    index_offsets: tuple = ()
    index_length: int = 0


@dataclass
class MessageArrays:
    """The messages of one chunk (file order), optionally of some channels only.

    ``channel`` (uint16), ``sequence`` (uint32), ``log_time`` and ``publish_time`` (int64,
    ns), ``offset`` and ``size`` (int64) locate each message's data in ``buf``.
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
    return MessageArrays(buf, np.empty(0, dtype=np.uint16), np.empty(0, dtype=np.uint32),
                         z, z, z, z)


def _read_str(buf, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from('<I', buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise ValueError('string runs past the end of its record')
    return bytes(buf[pos:pos + n]).decode('utf-8'), pos + n


def _read_map(buf, pos: int) -> tuple[dict, int]:
    (n,) = struct.unpack_from('<I', buf, pos)
    pos += 4
    end = pos + n
    out = {}
    while pos < end:
        k, pos = _read_str(buf, pos)
        v, pos = _read_str(buf, pos)
        out[k] = v
    return out, end


def _parse_schema(body) -> Schema:
    (sid,) = struct.unpack_from('<H', body, 0)
    name, pos = _read_str(body, 2)
    enc, pos = _read_str(body, pos)
    (n,) = struct.unpack_from('<I', body, pos)
    return Schema(sid, name, enc, bytes(body[pos + 4:pos + 4 + n]))


def _parse_channel(body) -> Channel:
    cid, sid = struct.unpack_from('<HH', body, 0)
    topic, pos = _read_str(body, 4)
    enc, pos = _read_str(body, pos)
    meta, pos = _read_map(body, pos)
    return Channel(cid, sid, topic, enc, meta)


class McapReader:
    """Read one MCAP file (see the module docstring)."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        try:
            self._fh = open(self.path, 'rb')
        except FileNotFoundError as err:
            raise BagNotFoundError(f'{self.path}: no such file') from err
        except OSError as err:
            raise BagNotFoundError(f'{self.path}: {err.strerror}') from err
        self.size = os.fstat(self._fh.fileno()).st_size
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunks: list[ChunkInfo] = []
        self.channel_counts: dict[int, int] = {}
        self.metadata: dict[str, dict] = {}
        self.profile = ''
        self.library = ''
        self.finalised = False
        self.message_start_time = 0
        self.message_end_time = 0
        self._counted = False
        try:
            self._open()
        except BagFormatError:
            self._fh.close()
            raise
        except (struct.error, ValueError, UnicodeDecodeError) as err:
            self._fh.close()
            raise BagFormatError(f'{self.path}: corrupt MCAP: {err}') from err

    def close(self) -> None:
        self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _err(self, text: str) -> BagFormatError:
        return BagFormatError(f'{self.path}: {text}')

    def _pread(self, offset: int, n: int) -> bytes:
        self._fh.seek(offset)
        data = self._fh.read(n)
        if len(data) != n:
            raise self._err(f'truncated MCAP: {n} bytes expected at byte {offset}, the file '
                            f'ends at byte {self.size}')
        return data

    # -- opening -----------------------------------------------------------------------------
    def _open(self) -> None:
        if self.size < 8 or self._pread(0, 8) != MAGIC:
            raise self._err('not an MCAP file (bad magic)')
        op, n = struct.unpack('<BQ', self._pread(8, 9))
        if op != OP_HEADER or n > self.size:
            raise self._err('corrupt MCAP: no Header record at byte 8')
        body = self._pread(17, n)
        self.profile, pos = _read_str(body, 0)
        self.library, _ = _read_str(body, pos)
        self._data_start = 17 + n
        if not self._read_summary():
            self._scan()

    def _read_summary(self) -> bool:
        if self.size < self._data_start + 37:
            return False
        tail = self._pread(self.size - 37, 37)
        if tail[-8:] != MAGIC or tail[0] != OP_FOOTER:
            return False
        _, _, summary_start, _, crc = struct.unpack('<BQQQI', tail[:29])
        if summary_start == 0:
            return False
        if not self._data_start <= summary_start <= self.size - 37:
            raise self._err(f'corrupt MCAP: summary start {summary_start} outside the file')
        summary = self._pread(summary_start, self.size - 37 - summary_start)
        if crc and zlib.crc32(summary + tail[:25]) != crc:
            raise self._err('corrupt MCAP: summary CRC mismatch')
        pos = 0
        stats = None
        while pos < len(summary):
            op, n = struct.unpack_from('<BQ', summary, pos)
            body = memoryview(summary)[pos + 9:pos + 9 + n]
            if len(body) != n:
                raise self._err(f'corrupt MCAP: summary record at byte {summary_start + pos} '
                                'runs past the footer')
            if op == OP_SCHEMA:
                s = _parse_schema(body)
                self.schemas[s.id] = s
            elif op == OP_CHANNEL:
                c = _parse_channel(body)
                self.channels[c.id] = c
            elif op == OP_CHUNK_INDEX:
                st, en, cstart, clen = struct.unpack_from('<QQQQ', body, 0)
                (mlen,) = struct.unpack_from('<I', body, 32)
                offs = tuple(struct.unpack_from('<HQ', body, 36 + 10 * i)
                             for i in range(mlen // 10))
                (ilen,) = struct.unpack_from('<Q', body, 36 + mlen)
                if cstart + clen > self.size:
                    raise self._err(f'corrupt MCAP: chunk at byte {cstart} runs past the end')
                self.chunks.append(ChunkInfo(cstart, clen, st, en, offs, ilen))
            elif op == OP_STATISTICS:
                stats = body
            pos += 9 + n
        if stats is not None:
            (count,) = struct.unpack_from('<Q', stats, 0)
            st, en = struct.unpack_from('<QQ', stats, 26)
            (mlen,) = struct.unpack_from('<I', stats, 42)
            for i in range(mlen // 10):
                cid, cnt = struct.unpack_from('<HQ', stats, 46 + 10 * i)
                self.channel_counts[cid] = cnt
            self.message_start_time, self.message_end_time = st, en
            self._counted = True
        if not self.chunks and self._data_start < summary_start - 13:
            # unchunked data section, or a summary without chunk indexes: scan it
            self._scan(summary_start)
        self.finalised = True
        return True

    def _scan(self, stop: int | None = None) -> None:
        """Walk the data section's records (no summary, or an incomplete one)."""
        end = self.size if stop is None else stop
        pos = self._data_start
        self.chunks = []
        self._fh.seek(pos)
        unchunked = False
        while pos < end:
            if pos + 9 > end:
                raise self._err(f'truncated MCAP: record header cut off at byte {pos}')
            op, n = struct.unpack('<BQ', self._pread(pos, 9))
            if pos + 9 + n > end:
                raise self._err(f'truncated MCAP: record (opcode 0x{op:02x}) at byte {pos} '
                                f'needs {n} bytes, the file ends at byte {end}')
            if op == OP_CHUNK:
                st, en = struct.unpack('<QQ', self._pread(pos + 9, 16))
                self.chunks.append(ChunkInfo(pos, 9 + n, st, en))
            elif op in (OP_SCHEMA, OP_CHANNEL):
                body = self._pread(pos + 9, n)
                self._register(op, body)
            elif op == OP_MESSAGE:
                unchunked = True
            elif op == OP_METADATA:
                body = self._pread(pos + 9, n)
                name, p = _read_str(body, 0)
                self.metadata[name], _ = _read_map(body, p)
            elif op == OP_DATA_END:
                break
            elif op == 0 or op > 0x0F and op < 0x80:
                raise self._err(f'corrupt MCAP: unknown opcode 0x{op:02x} at byte {pos}')
            pos += 9 + n
        if unchunked:
            self.chunks.append(ChunkInfo(self._data_start, pos - self._data_start, 0, 0))
            self._unchunked_span = (self._data_start, pos)

    def _register(self, op: int, body) -> None:
        if op == OP_SCHEMA:
            s = _parse_schema(body)
            self.schemas.setdefault(s.id, s)
        else:
            c = _parse_channel(body)
            self.channels.setdefault(c.id, c)

    # -- chunks ------------------------------------------------------------------------------
    def chunk_data(self, chunk: ChunkInfo) -> bytes:
        """The uncompressed records of a chunk (CRC checked)."""
        if getattr(self, '_unchunked_span', None) == (chunk.start, chunk.start + chunk.length):
            return self._pread(chunk.start, chunk.length)
        rec = self._pread(chunk.start, chunk.length)
        if rec[0] != OP_CHUNK:
            raise self._err(f'corrupt MCAP: no Chunk record at byte {chunk.start}')
        try:
            _, _, usize, crc = struct.unpack_from('<QQQI', rec, 9)
            comp, pos = _read_str(rec, 37)
            (clen,) = struct.unpack_from('<Q', rec, pos)
        except (struct.error, ValueError, UnicodeDecodeError) as err:
            raise self._err(f'corrupt MCAP: bad Chunk record at byte {chunk.start}') from err
        data = rec[pos + 8:pos + 8 + clen]
        if len(data) != clen:
            raise self._err(f'corrupt MCAP: chunk at byte {chunk.start} is cut off')
        try:
            if comp == '':
                raw = data
            elif comp == 'zstd':
                import zstandard
                raw = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
            elif comp == 'lz4':
                import lz4.frame
                raw = lz4.frame.decompress(data)
            else:
                raise self._err(f'chunk at byte {chunk.start}: unsupported compression {comp!r}')
        except BagFormatError:
            raise
        except Exception as err:  # zstd / lz4 raise their own error types
            raise self._err(f'corrupt MCAP: chunk at byte {chunk.start} does not decompress '
                            f'({comp}): {err}') from err
        if len(raw) != usize:
            raise self._err(f'corrupt MCAP: chunk at byte {chunk.start} holds {len(raw)} bytes, '
                            f'its header says {usize}')
        if crc and zlib.crc32(raw) != crc:
            raise self._err(f'corrupt MCAP: chunk at byte {chunk.start}: CRC mismatch')
        return raw

    def _walk(self, raw: bytes, where: int, channels: set | None) -> MessageArrays:
        """Walk a chunk's records; register schemas and channels; collect messages."""
        cols = ([], [], [], [], [], [])
        pos = 0
        end = len(raw)
        unpack = struct.unpack_from
        while pos < end:
            if pos + 9 > end:
                raise self._err(f'corrupt MCAP: record cut off in chunk at byte {where}')
            op, n = unpack('<BQ', raw, pos)
            if pos + 9 + n > end:
                raise self._err(f'corrupt MCAP: record at offset {pos} of the chunk at byte '
                                f'{where} runs past the chunk')
            if op == OP_MESSAGE:
                cid, seq, log, pub = unpack('<HIQQ', raw, pos + 9)
                if channels is None or cid in channels:
                    cols[0].append(cid)
                    cols[1].append(seq)
                    cols[2].append(log)
                    cols[3].append(pub)
                    cols[4].append(pos + 31)
                    cols[5].append(n - 22)
            elif op in (OP_SCHEMA, OP_CHANNEL):
                self._register(op, memoryview(raw)[pos + 9:pos + 9 + n])
            pos += 9 + n
        return MessageArrays(raw, np.array(cols[0], dtype=np.uint16),
                             np.array(cols[1], dtype=np.uint32),
                             np.array(cols[2], dtype=np.uint64).astype(np.int64),
                             np.array(cols[3], dtype=np.uint64).astype(np.int64),
                             np.array(cols[4], dtype=np.int64), np.array(cols[5], dtype=np.int64))

    def _indexed(self, raw: bytes, chunk: ChunkInfo, channels: set | None
                 ) -> MessageArrays | None:
        """Messages through the chunk's message indexes (None if absent or inconsistent)."""
        if not chunk.index_length or not chunk.index_offsets:
            return None
        base = chunk.start + chunk.length
        block = self._pread(base, chunk.index_length)
        offs = []
        cids = []
        for cid, off in chunk.index_offsets:
            if channels is not None and cid not in channels:
                continue
            p = off - base
            if p < 0 or p + 15 > len(block) or block[p] != OP_MESSAGE_INDEX:
                return None
            (n,) = struct.unpack_from('<Q', block, p + 1)
            c2, nbytes = struct.unpack_from('<HI', block, p + 9)
            if c2 != cid or nbytes % 16 or p + 15 + nbytes > len(block):
                return None
            pairs = np.frombuffer(block, dtype='<u8', count=nbytes // 8, offset=p + 15)
            offs.append(pairs[1::2].astype(np.int64))
            cids.append(np.full(nbytes // 16, cid, dtype=np.uint16))
        if not offs:
            return _empty_arrays(raw)
        o = np.concatenate(offs)
        order = np.argsort(o, kind='stable')
        o = o[order]
        if len(o) == 0:
            return _empty_arrays(raw)
        if o[0] < 0 or o[-1] + 31 > len(raw):
            return None
        buf = np.frombuffer(raw, dtype=np.uint8)
        heads = buf[o[:, None] + np.arange(31)].copy().view(_HEADER_FIELDS).ravel()
        cid = np.concatenate(cids)[order]
        size = heads['len'].astype(np.int64) - 22
        if (np.any(heads['op'] != OP_MESSAGE) or np.any(heads['channel'] != cid)
                or np.any(size < 0) or np.any(o + 31 + size > len(raw))
                or np.any(o[1:] < o[:-1] + 31 + size[:-1])):
            return None
        return MessageArrays(raw, cid, heads['seq'].copy(), heads['log'].astype(np.int64),
                             heads['pub'].astype(np.int64), o + 31, size)

    def iter_chunks(self, channels: Sequence[int] | None = None
                    ) -> Iterator[MessageArrays]:
        """Messages chunk by chunk (chunks in time order, messages in file order)."""
        want = None if channels is None else set(int(c) for c in channels)
        for chunk in sorted(self.chunks, key=lambda c: (c.message_start_time, c.start)):
            if (want is not None and chunk.index_offsets
                    and not any(cid in want for cid, _ in chunk.index_offsets)):
                continue
            raw = self.chunk_data(chunk)
            arrays = None
            if self.channels:
                arrays = self._indexed(raw, chunk, want)
            if arrays is None:
                arrays = self._walk(raw, chunk.start, want)
            yield arrays

    def message_counts(self) -> dict[int, int]:
        """Messages per channel (from the statistics, else by reading every chunk)."""
        if not self._counted:
            counts = {cid: 0 for cid in self.channels}
            start, end = _U64_MAX, 0
            for arrays in self.iter_chunks():
                for cid, n in zip(*np.unique(arrays.channel, return_counts=True)):
                    counts[int(cid)] = counts.get(int(cid), 0) + int(n)
                if len(arrays):
                    start = min(start, int(arrays.log_time.min()))
                    end = max(end, int(arrays.log_time.max()))
            self.channel_counts = counts
            self.message_start_time, self.message_end_time = (start, end) if end else (0, 0)
            self._counted = True
        return dict(self.channel_counts)


@dataclass
class TopicInfo:
    """A topic of a bag as :class:`BagReader` sees it."""

    name: str
    type: str
    message_count: int
    serialization_format: str
    offered_qos_profiles: list = field(default_factory=list)
    type_description_hash: str = ''


class BagReader:
    """A rosbag2 bag (see the module docstring). Raises :class:`BagNotFoundError` or
    :class:`BagFormatError`."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.metadata: layout.BagMetadata | None = None
        if not self.path.exists():
            raise BagNotFoundError(f'{self.path}: no such bag (no file or directory)')
        if self.path.is_dir():
            if (self.path / layout.METADATA_NAME).is_file():
                self.metadata = layout.read_metadata(self.path)
                if self.metadata.storage_identifier not in ('mcap', ''):
                    raise BagFormatError(
                        f'{self.path}: storage {self.metadata.storage_identifier!r} is not '
                        'supported (only mcap)')
                files = [self.path / p for p in self.metadata.relative_file_paths]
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
        self.files: list[McapReader] = []
        try:
            for f in files:
                self.files.append(McapReader(f))
        except Exception:
            self.close()
            raise
        self.topics = self._topics()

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

    def _topics(self) -> dict[str, TopicInfo]:
        meta = {t.name: t for t in self.metadata.topics} if self.metadata else {}
        out: dict[str, TopicInfo] = {}
        for f in self.files:
            counts = f.message_counts()
            for cid, ch in sorted(f.channels.items()):
                schema = f.schemas.get(ch.schema_id)
                type_name = schema.name if schema else ''
                info = out.get(ch.topic)
                if info is None:
                    m = meta.get(ch.topic)
                    qos = m.offered_qos_profiles if m else _channel_qos(ch)
                    info = out[ch.topic] = TopicInfo(
                        ch.topic, m.type if m else type_name, 0, ch.message_encoding, qos,
                        (m.type_description_hash if m else ch.metadata.get('topic_type_hash',
                                                                            '')))
                info.message_count += counts.get(cid, 0)
        return out

    def topic(self, name: str, type_name: str | None = None) -> TopicInfo:
        """The topic ``name`` (a leading ``/`` is optional); checks its type if given."""
        if not name.startswith('/'):
            name = '/' + name
        info = self.topics.get(name)
        if info is None:
            have = ', '.join(f'{t.name} ({t.type}, {t.message_count})'
                             for t in self.topics.values()) or 'none'
            raise TopicError(f'{self.path}: no topic {name} in the bag; its topics: {have}')
        if type_name is not None and info.type != type_name:
            raise TopicError(f'{self.path}: topic {name} has type {info.type}, expected '
                             f'{type_name}')
        return info

    def iter_chunks(self, topics: Sequence[str] | None = None
                    ) -> Iterator[tuple[McapReader, MessageArrays]]:
        """(file, messages of one chunk) for the given topics (all if None)."""
        for f in self.files:
            ids = None
            if topics is not None:
                ids = [cid for cid, ch in f.channels.items() if ch.topic in topics]
                if not ids and f.finalised:
                    continue
            for arrays in f.iter_chunks(ids):
                if ids is None and topics is not None:
                    ids2 = [cid for cid, ch in f.channels.items() if ch.topic in topics]
                    arrays = arrays.select(np.isin(arrays.channel, ids2))
                yield f, arrays

    def iter_messages(self, topics: Sequence[str] | None = None
                      ) -> Iterator[tuple[str, int, int, bytes]]:
        """(topic, log_time, publish_time, data) in log-time order within each chunk
        (chunks taken in time order)."""
        for f, arrays in self.iter_chunks(topics):
            order = np.argsort(arrays.log_time, kind='stable')
            names = {cid: ch.topic for cid, ch in f.channels.items()}
            buf = arrays.buf
            for i in order:
                o = int(arrays.offset[i])
                yield (names[int(arrays.channel[i])], int(arrays.log_time[i]),
                       int(arrays.publish_time[i]), buf[o:o + int(arrays.size[i])])


def _channel_qos(ch: Channel) -> list:
    text = ch.metadata.get('offered_qos_profiles', '')
    if not text:
        return []
    try:
        return layout.parse_qos(yaml.safe_load(text), str(ch.topic))
    except (yaml.YAMLError, BagFormatError):
        return []
