"""CDR (XCDR1 / XCDR2 plain, either byte order) layouts derived from the installed ``.msg``
definitions; numpy batch gathers and template encoding. No rclpy.

A type's spec comes from its ``.msg`` file, found through the ament index
(:func:`hybrid_robot_dynamics.msgtypes.definition_text`), as rosbags' ``serde`` derives its
codecs: a struct is a tuple of ``(name, type)``; a type is a primitive code (``'f8'``,
``'i4'``, ``'u4'``, ... ``'bool'``, ``'string'``), a struct, ``('seq', type, bound)`` (bound
``None`` for an unbounded sequence) or ``('array', n, type)``.

:func:`walk` reads one message exactly as rclpy's deserialization (rmw_fastrtps, Fast-CDR)
does, and refuses exactly what it refuses:

* the encapsulation: byte 0 must be 0; byte 1 gives the kind, ``1``/``3`` little-endian
  XCDR1, ``0``/``2`` big-endian XCDR1, ``7``/``9``/``11`` (``6``/``8``/``10``) XCDR2 (8-byte
  values aligned to 4); anything else is refused; bytes 2-3 (options) are ignored;
* every value and string must fit in the bytes left; a bool other than 0 or 1 and a
  sequence longer than its bound are refused;
* a sequence length larger than the bytes left ends the deserialization of the message type
  that holds it (rclpy's generated code returns false there): its fields from there on keep
  their defaults (zero, empty), and the enclosing message carries on with its next field as
  rclpy's does; at the top level the message is refused;
* a string is its ``length`` bytes up to the first NUL (a missing terminator is not an
  error: ``base_linkX`` is read as such), decoded as UTF-8 with invalid bytes replaced by
  U+FFFD;
* bytes after the message are ignored.

The resulting :class:`Layout` (every byte that must be equal for another message to share
it, and the offset of every numeric leaf) lets a whole batch of same-layout messages be read
by one comparison and one gather (:func:`group_layouts`, :func:`gather`); the values are the
very bytes rclpy reads, so they are bit-identical to rclpy's.
"""

from __future__ import annotations

import functools
import re
import struct
from dataclasses import dataclass, field

import numpy as np

from .. import msgtypes

_PRIM = {
    'bool': ('bool', 1), 'byte': ('u1', 1), 'char': ('u1', 1), 'uint8': ('u1', 1),
    'int8': ('i1', 1), 'int16': ('i2', 2), 'uint16': ('u2', 2), 'int32': ('i4', 4),
    'uint32': ('u4', 4), 'int64': ('i8', 8), 'uint64': ('u8', 8), 'float32': ('f4', 4),
    'float64': ('f8', 8),
}
SIZES = {'bool': 1, 'u1': 1, 'i1': 1, 'i2': 2, 'u2': 2, 'i4': 4, 'u4': 4, 'i8': 8, 'u8': 8,
         'f4': 4, 'f8': 8}
STRUCT_CODE = {'bool': 'B', 'u1': 'B', 'i1': 'b', 'i2': 'h', 'u2': 'H', 'i4': 'i', 'u4': 'I',
               'i8': 'q', 'u8': 'Q', 'f4': 'f', 'f8': 'd'}
ENCAPSULATION_LE = b'\x00\x01\x00\x00'
_KINDS = {1: ('<', 8), 3: ('<', 8), 0: ('>', 8), 2: ('>', 8), 7: ('<', 4), 9: ('<', 4),
          11: ('<', 4), 6: ('>', 4), 8: ('>', 4), 10: ('>', 4)}
_FIELD_RE = re.compile(r'^\s*([A-Za-z][A-Za-z0-9_/]*)(\[[^\]]*\])?(?:<=\d+)?\s+'
                       r'([A-Za-z][A-Za-z0-9_]*)\s*(=)?')


class CdrError(ValueError):
    """A message does not parse with its type (rclpy refuses it too)."""


class CountLimitError(CdrError):
    """A sequence is longer than the caller's limit (checked when its length is read)."""

    def __init__(self, path: tuple, count: int, limit: int):
        super().__init__(f'sequence {".".join(map(str, path))}: {count} elements, more than '
                         f'{limit}')
        self.path, self.count, self.limit = path, count, limit


# -- specs from the .msg definitions ------------------------------------------------------

def _parse_type(text: str, package: str):
    base, _, bound = text.partition('<=')
    if base in _PRIM:
        return _PRIM[base][0]
    if base in ('string',):
        return 'string'
    if base == 'wstring':
        raise CdrError('wstring fields are not supported')
    if base == 'Header':
        return spec('std_msgs/msg/Header')
    if '/' not in base:
        base = f'{package}/{base}'
    return spec(base)


@functools.lru_cache(maxsize=None)
def spec(type_name: str) -> tuple:
    """The spec of an installed message type, derived from its ``.msg`` definition."""
    pkg = msgtypes.split_type(type_name)[0]
    fields = []
    for line in msgtypes.definition_text(type_name).splitlines():
        line = line.split('#', 1)[0]
        if not line.strip():
            continue
        m = _FIELD_RE.match(line)
        if m is None:
            raise CdrError(f'{type_name}: cannot parse the definition line {line.strip()!r}')
        if m.group(4):  # a constant
            continue
        t = _parse_type(m.group(1), pkg)
        arr = m.group(2)
        if arr is not None:
            inner = arr[1:-1]
            if inner == '':
                t = ('seq', t, None)
            elif inner.startswith('<='):
                t = ('seq', t, int(inner[2:]))
            else:
                t = ('array', int(inner), t)
        fields.append((m.group(3), t))
    return tuple(fields)


# -- reading --------------------------------------------------------------------------------

@dataclass
class Layout:
    """The layout of one message: its ``size``; ``fixed`` (byte positions that must be equal
    in every message of this layout: encapsulation kind, sequence and string lengths, string
    bytes, bools); ``leaves`` path -> (offset, kind) of every numeric value in message
    order; ``strings`` path -> text, ``counts`` path -> sequence length; ``order`` ``'<'`` or
    ``'>'``."""

    size: int
    fixed: np.ndarray
    template: np.ndarray
    order: str = '<'
    end: int = 0
    leaves: dict = field(default_factory=dict)
    strings: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    values: dict = field(default_factory=dict)
    zeros: set = field(default_factory=set)

    def columns(self, paths) -> np.ndarray:
        """Byte positions of the numeric leaves ``paths`` (all of one kind), in order."""
        if not len(paths):
            return np.empty(0, dtype=np.intp)
        leaves = [self.leaves[p] for p in paths]
        k = SIZES[leaves[0][1]]
        if any(SIZES[kind] != k for _, kind in leaves):
            raise ValueError('columns of leaves of different sizes')
        offs = np.fromiter((o for o, _ in leaves), dtype=np.intp, count=len(leaves))
        return (offs[:, None] + np.arange(k)).ravel()

    def matches(self, rows: np.ndarray) -> np.ndarray:
        """Which rows (N, size) have this layout's fixed bytes."""
        if rows.shape[1] != self.size:
            return np.zeros(len(rows), dtype=bool)
        return np.all(rows[:, self.fixed] == self.template[self.fixed], axis=1)

    def fixed_runs(self) -> list[tuple[int, int]]:
        """The fixed bytes as sorted, merged ``(start, stop)`` runs."""
        runs: list[list[int]] = []
        for p in self.fixed.tolist():
            if runs and runs[-1][1] == p:
                runs[-1][1] = p + 1
            else:
                runs.append([p, p + 1])
        return [(a, b) for a, b in runs]


@functools.lru_cache(maxsize=None)
def _flat(t) -> bool:
    """Whether a type holds numbers only (no string, sequence or bool): its layout from an
    aligned start is the same wherever it starts."""
    if isinstance(t, str):
        return t not in ('string', 'bool')
    if t[0] == 'seq':
        return False
    if t[0] == 'array':
        return _flat(t[2])
    return all(_flat(sub) for _, sub in t)


def _read_string(buf: bytes, pos: int, n: int) -> str:
    raw = buf[pos:pos + n]
    cut = raw.find(b'\x00')
    if cut >= 0:
        raw = raw[:cut]
    return raw.decode('utf-8', 'replace')


def walk(data, type_spec, max_counts: dict | None = None) -> Layout:
    """Read one CDR message of ``type_spec`` (see the module docstring for what is refused:
    :class:`CdrError`). ``max_counts`` maps a sequence path (with ``'*'`` for any index,
    e.g. ``('points',)``) to a length limit checked as soon as the length is read
    (:class:`CountLimitError`), before any element is read."""
    buf = bytes(data)
    if len(buf) < 4:
        raise CdrError(f'{len(buf)} bytes: no CDR encapsulation header')
    if buf[0] != 0 or buf[1] not in _KINDS:
        raise CdrError(f'unsupported CDR encapsulation {buf[:2].hex()}')
    order, max_align = _KINDS[buf[1]]
    fixed: list[tuple[int, int]] = [(0, 2)]
    counted: list[tuple[int, int]] = []  # (position, value) of every sequence length read
    early = [0]  # how many message types ended early (a sequence longer than the bytes left)
    leaf_log: list = []  # every leaf in the order found (slices of it are one element's)

    def leaf(path, where) -> None:
        lay.leaves[path] = where
        leaf_log.append((path, where))
    lay = Layout(len(buf), np.empty(0, dtype=np.intp), np.frombuffer(buf, dtype=np.uint8),
                 order)
    u32 = struct.Struct(order + 'I').unpack_from
    limits = max_counts or {}
    pos = 4
    size = len(buf)

    def align(p: int, n: int) -> int:
        n = min(n, max_align)
        r = (p - 4) % n
        return p if r == 0 else p + n - r

    def need(p: int, n: int, what) -> None:
        if p + n > size:
            raise CdrError(f'{".".join(map(str, what)) or "message"}: the message ends at '
                           f'byte {size}, {n} more bytes needed at {p}')

    def defaults(t, path) -> None:
        """Fields rclpy leaves at their defaults (zero, empty)."""
        if isinstance(t, str):
            if t == 'string':
                lay.strings[path] = ''
            elif t == 'bool':
                lay.values[path] = False
            else:
                lay.zeros.add(path)
        elif t[0] == 'seq':
            lay.counts[path] = 0
        elif t[0] == 'array':
            for i in range(t[1]):
                defaults(t[2], path + (i,))
        else:
            for name, sub in t:
                defaults(sub, path + (name,))

    def read_struct(t, path) -> bool:
        """One message type's deserialization; False where rclpy's returns false (a sequence
        longer than the bytes left): the fields from there on keep their defaults, and the
        caller, as rclpy's generated code does, carries on with its next field."""
        for k, (name, sub) in enumerate(t):
            if not read(sub, path + (name,)):
                for name2, sub2 in t[k:]:
                    defaults(sub2, path + (name2,))
                early[0] += 1
                return False
        return True

    def repeat(sub, path, n) -> None:
        """Elements 1..n-1 of a sequence of messages: where an element's fixed bytes (counts,
        strings) equal element 0's at the same place, one element size further on, and every
        count still fits the bytes left there, it has element 0's layout shifted: copied
        instead of read (the result is the same as reading it)."""
        nonlocal pos
        start = pos
        marks = (len(leaf_log), len(lay.strings), len(lay.counts), len(lay.values),
                 len(fixed), len(counted), early[0])
        read(sub, path + (0,))
        step = pos - start
        i = 1
        if early[0] == marks[6] and step > 0 and step % max_align == 0:
            cut = len(path) + 1
            leaves = [(p[cut:], o - start, k) for p, (o, k) in leaf_log[marks[0]:]]
            strings = [(p[cut:], v) for p, v in list(lay.strings.items())[marks[1]:]]
            counts = [(p[cut:], v) for p, v in list(lay.counts.items())[marks[2]:]]
            values = [(p[cut:], v) for p, v in list(lay.values.items())[marks[3]:]]
            runs = [(a - start, b - start) for a, b in fixed[marks[4]:]]
            tpl = [buf[start + a:start + b] for a, b in runs]
            cpos = [(q - start, c) for q, c in counted[marks[5]:]]
            while i < n:
                base = start + i * step
                if base + step > size:
                    break
                if any(buf[base + a:base + b] != t_ for (a, b), t_ in zip(runs, tpl)):
                    break
                if any(c > size - (base + q + 4) for q, c in cpos):
                    break
                pre = path + (i,)
                new = [(pre + p, (base + o, k)) for p, o, k in leaves]
                lay.leaves.update(new)
                leaf_log.extend(new)
                for p, v in strings:
                    lay.strings[pre + p] = v
                for p, v in counts:
                    lay.counts[pre + p] = v
                for p, v in values:
                    lay.values[pre + p] = v
                fixed.extend((base + a, base + b) for a, b in runs)
                i += 1
            pos = start + i * step
        for j in range(i, n):
            read(sub, path + (j,))

    def read(t, path) -> bool:
        nonlocal pos
        if isinstance(t, str):
            if t == 'string':
                pos = align(pos, 4)
                need(pos, 4, path)
                (n,) = u32(buf, pos)
                need(pos + 4, n, path)
                fixed.append((pos, pos + 4 + n))
                lay.strings[path] = _read_string(buf, pos + 4, n)
                pos += 4 + n
                return True
            k = SIZES[t]
            pos = align(pos, k)
            need(pos, k, path)
            if t == 'bool':
                if buf[pos] > 1:
                    raise CdrError(f'{".".join(map(str, path))}: bool byte {buf[pos]}')
                fixed.append((pos, pos + 1))
                lay.values[path] = bool(buf[pos])
            else:
                leaf(path, (pos, t))
            pos += k
            return True
        if t[0] == 'seq' or t[0] == 'array':
            if t[0] == 'seq':
                sub, bound = t[1], t[2]
                pos = align(pos, 4)
                need(pos, 4, path)
                (n,) = u32(buf, pos)
                fixed.append((pos, pos + 4))
                counted.append((pos, n))
                pos += 4
                limit = limits.get(path)
                if limit is None:
                    limit = limits.get(tuple('*' if isinstance(x, int) else x for x in path))
                if limit is not None and n > limit:
                    raise CountLimitError(path, n, limit)
                if n > size - pos:  # rclpy: "sequence size exceeds remaining buffer"
                    return False
                if bound is not None and n > bound:
                    raise CdrError(f'{".".join(map(str, path))}: {n} elements, bound {bound}')
                lay.counts[path] = n
            else:
                n, sub = t[1], t[2]
            if n > 1 and _flat(sub):
                # elements of numbers only: the first one read, the others at the same
                # offsets one element size further (when that size keeps the alignment)
                start = pos
                before = len(leaf_log)
                read(sub, path + (0,))
                step = pos - start
                if step % max_align == 0 and step > 0:
                    need(pos, (n - 1) * step, path)
                    first = leaf_log[before:]
                    cut = len(path)
                    first = [(p[cut + 1:], o, k) for p, (o, k) in first]
                    for i in range(1, n):
                        shift = i * step
                        pre = path + (i,)
                        new = [(pre + p, (o + shift, k)) for p, o, k in first]
                        lay.leaves.update(new)
                        leaf_log.extend(new)
                    pos = start + n * step
                    return True
                for i in range(1, n):
                    read(sub, path + (i,))
                return True
            if n > 1 and isinstance(sub, tuple) and sub and not isinstance(sub[0], str):
                repeat(sub, path, n)
                return True
            for i in range(n):
                read(sub, path + (i,))
            return True
        read_struct(t, path)  # a nested message: its result is not checked (as in rclpy)
        return True

    if not read_struct(type_spec, ()):
        raise CdrError('a sequence is longer than the bytes left in the message')
    lay.end = pos
    lay.fixed = np.concatenate([np.arange(a, b) for a, b in fixed]).astype(np.intp)
    return lay


# -- writing --------------------------------------------------------------------------------

def serialize(type_spec, value: dict) -> bytes:
    """Little-endian XCDR1 bytes of ``value`` (nested dicts / lists following
    ``type_spec``; a missing field is zero / empty), with zero padding."""
    out = bytearray(ENCAPSULATION_LE)

    def align(n: int) -> None:
        r = (len(out) - 4) % n
        if r:
            out.extend(b'\x00' * (n - r))

    def write(t, v) -> None:
        if isinstance(t, str):
            if t == 'string':
                b = (v or '').encode('utf-8') + b'\x00'
                align(4)
                out.extend(struct.pack('<I', len(b)) + b)
            else:
                align(SIZES[t])
                out.extend(struct.pack('<' + STRUCT_CODE[t], v or 0))
        elif t[0] == 'seq':
            v = v or []
            align(4)
            out.extend(struct.pack('<I', len(v)))
            for item in v:
                write(t[1], item)
        elif t[0] == 'array':
            v = v if v is not None else [None] * t[1]
            for item in v:
                write(t[2], item)
        else:
            v = v or {}
            for name, sub in t:
                write(sub, v.get(name))

    write(type_spec, value)
    return bytes(out)


class RowEncoder:
    """Encode N messages of one layout: a template from :func:`serialize` and the byte
    columns of the numeric leaves that change."""

    def __init__(self, type_spec, value: dict):
        data = serialize(type_spec, value)
        self.layout = walk(data, type_spec)
        self.template = np.frombuffer(data, dtype=np.uint8)
        self.data = data
        self.size = len(data)
        self._columns: dict = {}

    def encode(self, columns: dict, n: int) -> np.ndarray:
        """(n, size) uint8 rows; ``columns`` maps a tuple of leaf paths (all of one kind) to
        ``(values (n, len(paths)), dtype)``."""
        rows = np.empty((n, self.size), dtype=np.uint8)
        rows[:] = self.template
        for paths, (values, dtype) in columns.items():
            cols = self._columns.get(paths)
            if cols is None:
                cols = self._columns[paths] = self.layout.columns(paths)
            rows[:, cols] = np.ascontiguousarray(values, dtype=dtype).view(np.uint8).reshape(
                n, -1)
        return rows

    def packer(self, paths) -> list[tuple[int, struct.Struct, int, int]]:
        """How to write the leaves ``paths`` (in message order) into a copy of the template
        one message at a time: ``[(offset, Struct, first, stop)]``, one ``pack_into`` per run
        of adjacent leaves taking ``values[first:stop]``."""
        runs: list = []
        at = -1
        for j, p in enumerate(paths):
            o, k = self.layout.leaves[p]
            if o != at:
                runs.append([o, '<', j, j])
            runs[-1][1] += STRUCT_CODE[k]
            runs[-1][3] = j + 1
            at = o + SIZES[k]
        return [(o, struct.Struct(fmt), a, b) for o, fmt, a, b in runs]


# -- batches --------------------------------------------------------------------------------

def rows_of(buf, offset: np.ndarray, size: int) -> np.ndarray:
    """The messages at ``offset`` (all ``size`` bytes) of ``buf`` as an (N, size) uint8 array:
    a strided view when they are evenly spaced, else a gathered copy."""
    n = len(offset)
    base = np.frombuffer(buf, dtype=np.uint8)
    if n == 0:
        return np.empty((0, size), dtype=np.uint8)
    first = int(offset[0])
    if n == 1:
        return base[first:first + size].reshape(1, size)
    steps = np.diff(offset)
    stride = int(steps[0])
    if stride >= size and np.all(steps == stride):
        return np.lib.stride_tricks.as_strided(base[first:], shape=(n, size),
                                               strides=(stride, 1), writeable=False)
    return base[np.asarray(offset, dtype=np.intp)[:, None] + np.arange(size)]


def gather(rows: np.ndarray, layout: Layout, paths, kind: str = 'f8') -> np.ndarray:
    """The numeric leaves ``paths`` (all of ``kind``) of N rows, shape (N, len(paths)), in
    native numpy dtypes."""
    if not len(paths):
        return np.empty((len(rows), 0), dtype=layout.order + kind)
    if layout.zeros and any(p in layout.zeros for p in paths):
        out = np.zeros((len(rows), len(paths)), dtype=kind)
        have = [j for j, p in enumerate(paths) if p not in layout.zeros]
        if have:
            out[:, have] = gather(rows, layout, [paths[j] for j in have], kind)
        return out
    cols = layout.columns(paths)
    out = np.ascontiguousarray(rows[:, cols]).view(layout.order + kind)
    return out.astype(kind, copy=False) if layout.order == '>' else out


def split_by_size(sizes: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """``[(size, indices)]`` of the messages of each size."""
    if len(sizes) == 0:
        return []
    first = int(sizes[0])
    if np.all(sizes == first):
        return [(first, np.arange(len(sizes)))]
    return [(int(s), np.flatnonzero(sizes == s)) for s in np.unique(sizes)]


def group_layouts(rows: np.ndarray, type_spec, max_counts: dict | None = None,
                  max_layouts: int = 8):
    """Split N same-size rows into layouts. Returns ``(groups, errors)``: ``groups`` a list
    of ``(layout, row mask)``, ``errors`` ``{row: CdrError}`` of rows that do not parse. After
    ``max_layouts`` layouts, the remaining rows are walked one by one (each its own
    group)."""
    left = np.ones(len(rows), dtype=bool)
    groups = []
    errors: dict = {}
    tried = 0
    while left.any():
        i = int(np.argmax(left))
        try:
            lay = walk(rows[i], type_spec, max_counts)
        except CdrError as err:
            errors[i] = err
            left[i] = False
            continue
        tried += 1
        if tried <= max_layouts:
            mask = left & lay.matches(rows)
        else:
            mask = np.zeros(len(rows), dtype=bool)
        mask[i] = True
        left &= ~mask
        groups.append((lay, mask))
    return groups, errors


def stamp_ns(rows: np.ndarray, layout: Layout, prefix=('header', 'stamp')) -> np.ndarray:
    """The ``builtin_interfaces/Time`` at ``prefix`` of rows of one layout, in int64 ns."""
    sec = gather(rows, layout, [prefix + ('sec',)], 'i4')[:, 0].astype(np.int64)
    return sec * 1_000_000_000 + gather(rows, layout, [prefix + ('nanosec',)], 'u4')[:, 0]
