"""Batch CDR codec (numpy) for the fixed message layouts of this package, exact to rclpy.

A message's CDR layout (XCDR1, little endian, encapsulation ``00 01``; offsets aligned
relative to the byte after the 4-byte encapsulation header, 8 for ``float64``) depends only on
its string contents and sequence lengths. :func:`walk` parses one message with a small type
spec and returns its :class:`Layout`: the byte positions of everything fixed (encapsulation,
sequence counts, string lengths and bytes; padding is skipped, rclpy leaves garbage there) and
the offset of every numeric leaf. Every other message of the same size whose fixed bytes are
equal has the same layout, so a whole chunk of messages is decoded by one comparison and one
gather of the numeric columns, which reinterprets the very bytes rclpy would read: the values
are bit-identical to rclpy's. Messages that do not match a layout are decoded one by one with
:func:`rclpy.serialization.deserialize_message` (imported only then).

Encoding builds a template message with :func:`serialize` (zero padding) and writes the
numeric columns of N messages into copies of it.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any

import numpy as np

# -- type specs: a struct is a list of (name, type); a type is 'f8' | 'i4' | 'u4' | 'string' |
#    a struct | ('seq', type)
TIME = [('sec', 'i4'), ('nanosec', 'u4')]
HEADER = [('stamp', TIME), ('frame_id', 'string')]
VECTOR3 = [('x', 'f8'), ('y', 'f8'), ('z', 'f8')]
QUATERNION = [('x', 'f8'), ('y', 'f8'), ('z', 'f8'), ('w', 'f8')]
TRANSFORM = [('translation', VECTOR3), ('rotation', QUATERNION)]
TWIST = [('linear', VECTOR3), ('angular', VECTOR3)]
MULTI_DOF_POINT = [('transforms', ('seq', TRANSFORM)), ('velocities', ('seq', TWIST)),
                   ('accelerations', ('seq', TWIST)), ('time_from_start', TIME)]
MULTI_DOF_JOINT_TRAJECTORY = [('header', HEADER), ('joint_names', ('seq', 'string')),
                              ('points', ('seq', MULTI_DOF_POINT))]
MULTI_ARRAY_DIMENSION = [('label', 'string'), ('size', 'u4'), ('stride', 'u4')]
FLOAT64_MULTI_ARRAY = [('layout', [('dim', ('seq', MULTI_ARRAY_DIMENSION)),
                                   ('data_offset', 'u4')]), ('data', ('seq', 'f8'))]
JOINT_STATE = [('header', HEADER), ('name', ('seq', 'string')), ('position', ('seq', 'f8')),
               ('velocity', ('seq', 'f8')), ('effort', ('seq', 'f8'))]
WRENCH = [('force', VECTOR3), ('torque', VECTOR3)]
WRENCH_STAMPED = [('header', HEADER), ('wrench', WRENCH)]

SPECS = {
    'trajectory_msgs/msg/MultiDOFJointTrajectory': MULTI_DOF_JOINT_TRAJECTORY,
    'std_msgs/msg/Float64MultiArray': FLOAT64_MULTI_ARRAY,
    'sensor_msgs/msg/JointState': JOINT_STATE,
    'geometry_msgs/msg/WrenchStamped': WRENCH_STAMPED,
}
ENCAPSULATION = b'\x00\x01\x00\x00'
_SIZES = {'f8': 8, 'i4': 4, 'u4': 4}
_FMT = {'f8': '<d', 'i4': '<i', 'u4': '<I'}


@dataclass
class Layout:
    """The layout of one message: ``size``; ``fixed`` (byte positions that must be equal in
    every message of this layout); ``leaves`` path -> (offset, kind) of every numeric value;
    ``strings`` path -> text and ``counts`` path -> sequence length."""

    size: int
    fixed: np.ndarray
    template: np.ndarray
    leaves: dict = field(default_factory=dict)
    strings: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)

    def columns(self, paths) -> np.ndarray:
        """Byte positions of the numeric leaves ``paths`` (all of one kind), in order."""
        return np.concatenate([np.arange(o, o + _SIZES[k])
                               for o, k in (self.leaves[p] for p in paths)])

    def matches(self, rows: np.ndarray) -> np.ndarray:
        """Which rows (N, size) have this layout's fixed bytes."""
        if rows.shape[1] != self.size:
            return np.zeros(len(rows), dtype=bool)
        return np.all(rows[:, self.fixed] == self.template[self.fixed], axis=1)


class CdrError(ValueError):
    """A message does not parse with its type spec."""


def walk(data, spec) -> Layout:
    """Parse one CDR message with ``spec``; raise :class:`CdrError` if it does not fit."""
    buf = bytes(data)
    if len(buf) < 4 or buf[:2] != ENCAPSULATION[:2]:
        raise CdrError('not little-endian CDR (encapsulation '
                       f'{buf[:4].hex() if len(buf) >= 4 else "missing"})')
    fixed: list[range] = [range(0, 2)]
    lay = Layout(len(buf), np.empty(0, dtype=np.intp), np.frombuffer(buf, dtype=np.uint8))
    pos = 4

    def align(p: int, n: int) -> int:
        r = (p - 4) % n
        return p if r == 0 else p + n - r

    def need(p: int, n: int) -> None:
        if p + n > len(buf):
            raise CdrError(f'message ends at byte {len(buf)}, {n} more bytes needed at {p}')

    def read(t, path) -> None:
        nonlocal pos
        if isinstance(t, list):
            for name, sub in t:
                read(sub, path + (name,))
        elif isinstance(t, tuple):
            pos = align(pos, 4)
            need(pos, 4)
            (n,) = struct.unpack_from('<I', buf, pos)
            fixed.append(range(pos, pos + 4))
            pos += 4
            if n > len(buf):
                raise CdrError(f'sequence {".".join(map(str, path))} claims {n} elements')
            lay.counts[path] = n
            for i in range(n):
                read(t[1], path + (i,))
        elif t == 'string':
            pos = align(pos, 4)
            need(pos, 4)
            (n,) = struct.unpack_from('<I', buf, pos)
            need(pos + 4, n)
            if n == 0 or buf[pos + 4 + n - 1] != 0:
                raise CdrError(f'string {".".join(map(str, path))} is not NUL-terminated')
            fixed.append(range(pos, pos + 4 + n))
            try:
                lay.strings[path] = buf[pos + 4:pos + 4 + n - 1].decode('utf-8')
            except UnicodeDecodeError as err:
                raise CdrError(f'string {".".join(map(str, path))} is not UTF-8') from err
            pos += 4 + n
        else:
            size = _SIZES[t]
            pos = align(pos, size)
            need(pos, size)
            lay.leaves[path] = (pos, t)
            pos += size

    read(spec, ())
    if pos != len(buf):
        raise CdrError(f'{len(buf) - pos} bytes left over after the message')
    lay.fixed = np.concatenate([np.arange(r.start, r.stop) for r in fixed]).astype(np.intp)
    return lay


def serialize(spec, value: dict) -> bytes:
    """CDR bytes of ``value`` (nested dicts / lists following ``spec``), zero padding."""
    out = bytearray(ENCAPSULATION)

    def align(n: int) -> None:
        r = (len(out) - 4) % n
        if r:
            out.extend(b'\x00' * (n - r))

    def write(t, v) -> None:
        if isinstance(t, list):
            for name, sub in t:
                write(sub, v[name])
        elif isinstance(t, tuple):
            align(4)
            out.extend(struct.pack('<I', len(v)))
            for item in v:
                write(t[1], item)
        elif t == 'string':
            b = v.encode('utf-8') + b'\x00'
            align(4)
            out.extend(struct.pack('<I', len(b)) + b)
        else:
            align(_SIZES[t])
            out.extend(struct.pack(_FMT[t], v))

    write(spec, value)
    return bytes(out)


def gather(rows: np.ndarray, layout: Layout, paths, dtype: str = '<f8') -> np.ndarray:
    """The numeric leaves ``paths`` of N rows, shape (N, len(paths))."""
    cols = layout.columns(paths)
    return np.ascontiguousarray(rows[:, cols]).view(dtype)


def group_layouts(rows: np.ndarray, spec, max_layouts: int = 4
                  ) -> tuple[list[tuple[Layout, np.ndarray]], np.ndarray]:
    """Split N same-size rows into layouts: ``([(layout, row mask)], leftover mask)``.
    At most ``max_layouts`` layouts are tried; rows that fit none (or do not parse) are
    left over for the per-message fallback."""
    left = np.ones(len(rows), dtype=bool)
    out = []
    tried = 0
    while left.any() and tried < max_layouts:
        i = int(np.argmax(left))
        tried += 1
        try:
            lay = walk(rows[i], spec)
        except CdrError:
            # this row goes to the fallback; keep looking at the others
            left[i] = False
            out.append((None, _one(len(rows), i)))
            continue
        mask = left & lay.matches(rows)
        mask[i] = True
        left &= ~mask
        out.append((lay, mask))
    fallback = left.copy()
    for lay, mask in out:
        if lay is None:
            fallback |= mask
    return [(lay, m) for lay, m in out if lay is not None], fallback


def _one(n: int, i: int) -> np.ndarray:
    m = np.zeros(n, dtype=bool)
    m[i] = True
    return m


def split_by_size(sizes: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """``[(size, indices)]`` of the messages of each size."""
    if len(sizes) == 0:
        return []
    first = int(sizes[0])
    if np.all(sizes == first):
        return [(first, np.arange(len(sizes)))]
    return [(int(s), np.flatnonzero(sizes == s)) for s in np.unique(sizes)]


def deserialize_rclpy(data: bytes, type_name: str) -> Any:
    """One message through rclpy (the reference decoder and the fallback)."""
    from rclpy.serialization import deserialize_message

    from ..msgtypes import message_class
    return deserialize_message(data, message_class(type_name))


# -- the output messages ----------------------------------------------------------------------
class RowEncoder:
    """Encode N messages of one layout: a template from :func:`serialize` and the byte
    columns of the numeric leaves that change."""

    def __init__(self, spec, value: dict):
        data = serialize(spec, value)
        self.layout = walk(data, spec)
        self.template = np.frombuffer(data, dtype=np.uint8)
        self.size = len(data)

    def encode(self, columns: dict[tuple, tuple[np.ndarray, str]], n: int) -> np.ndarray:
        """(n, size) uint8 rows; ``columns`` maps a leaf path prefix's list of leaf paths to
        values: ``{paths: (values (n, len(paths)), dtype)}``."""
        rows = np.empty((n, self.size), dtype=np.uint8)
        rows[:] = self.template
        for paths, (values, dtype) in columns.items():
            cols = self.layout.columns(paths)
            rows[:, cols] = np.ascontiguousarray(values, dtype=dtype).view(np.uint8).reshape(
                n, -1)
        return rows


def float64_multi_array_encoder(k: int = 6) -> tuple[RowEncoder, tuple]:
    """Encoder of ``Float64MultiArray`` with an empty layout and ``k`` values, and the data
    leaf paths."""
    enc = RowEncoder(FLOAT64_MULTI_ARRAY, {'layout': {'dim': [], 'data_offset': 0},
                                           'data': [0.0] * k})
    return enc, tuple(('data', i) for i in range(k))


def joint_state_encoder(names, frame_id: str = '') -> tuple[RowEncoder, dict]:
    """Encoder of ``JointState`` with the given names; returns the leaf paths of stamp,
    position, velocity and effort."""
    k = len(names)
    enc = RowEncoder(JOINT_STATE, {
        'header': {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': frame_id},
        'name': list(names), 'position': [0.0] * k, 'velocity': [0.0] * k,
        'effort': [0.0] * k})
    paths = {
        'sec': (('header', 'stamp', 'sec'),), 'nanosec': (('header', 'stamp', 'nanosec'),),
        'position': tuple(('position', i) for i in range(k)),
        'velocity': tuple(('velocity', i) for i in range(k)),
        'effort': tuple(('effort', i) for i in range(k))}
    return enc, paths


WRENCH_LEAVES = tuple(('wrench', part, axis) for part in ('force', 'torque')
                      for axis in ('x', 'y', 'z'))
"""Leaf paths of a WrenchStamped's six wrench components: force x, y, z, torque x, y, z."""


def wrench_stamped_encoder(frame_id: str = '') -> tuple[RowEncoder, dict]:
    """Encoder of ``WrenchStamped`` with the given frame id; returns the leaf paths of
    ``sec``, ``nanosec``, ``force`` (3), ``torque`` (3), ``torque_z`` and ``wrench`` (6)."""
    zero3 = {'x': 0.0, 'y': 0.0, 'z': 0.0}
    enc = RowEncoder(WRENCH_STAMPED, {
        'header': {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': frame_id},
        'wrench': {'force': dict(zero3), 'torque': dict(zero3)}})
    paths = {
        'sec': (('header', 'stamp', 'sec'),), 'nanosec': (('header', 'stamp', 'nanosec'),),
        'force': WRENCH_LEAVES[:3], 'torque': WRENCH_LEAVES[3:],
        'torque_z': (('wrench', 'torque', 'z'),), 'wrench': WRENCH_LEAVES}
    return enc, paths


def header_stamps_ns(rows: np.ndarray, lay: Layout) -> np.ndarray:
    """``header.stamp`` of rows of one layout, as int64 nanoseconds."""
    sec = gather(rows, lay, [('header', 'stamp', 'sec')], '<i4')[:, 0].astype(np.int64)
    return sec * 1_000_000_000 + gather(rows, lay, [('header', 'stamp', 'nanosec')], '<u4')[:, 0]


def stamp_ns(stamp) -> int:
    """A ``builtin_interfaces/Time`` (anything with ``sec`` and ``nanosec``) in nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def decode_wrench_stamped(arrays) -> dict[str, Any]:
    """Stamps (ns), frame ids and wrenches (N, 6: force x, y, z, torque x, y, z) of
    WrenchStamped messages; rclpy per message for those that fit no layout."""
    n = len(arrays)
    stamp = np.empty(n, dtype=np.int64)
    frame: list = [None] * n
    wrench = np.empty((n, 6))
    for size, idx in split_by_size(arrays.size):
        rows = arrays.select(idx).uniform_rows()
        layouts, fallback = group_layouts(rows, WRENCH_STAMPED)
        for lay, mask in layouts:
            r = rows[mask]
            stamp[idx[mask]] = header_stamps_ns(r, lay)
            wrench[idx[mask]] = gather(r, lay, WRENCH_LEAVES)
            for j in idx[mask]:
                frame[j] = lay.strings[('header', 'frame_id')]
        for j in idx[fallback]:
            msg = deserialize_rclpy(arrays.data(int(j)), 'geometry_msgs/msg/WrenchStamped')
            stamp[j] = stamp_ns(msg.header.stamp)
            frame[j] = msg.header.frame_id
            f, t = msg.wrench.force, msg.wrench.torque
            wrench[j] = (f.x, f.y, f.z, t.x, t.y, t.z)
    return {'stamp_ns': stamp, 'frame_id': frame, 'wrench': wrench}


def decode_float64_arrays(arrays, type_name: str = 'std_msgs/msg/Float64MultiArray'
                          ) -> list[np.ndarray]:
    """The ``data`` of each Float64MultiArray message of a
    :class:`~hybrid_robot_dynamics.bag.reader.MessageArrays` (list of 1-D arrays)."""
    out: list[Any] = [None] * len(arrays)
    for size, idx in split_by_size(arrays.size):
        sub = arrays.select(idx)
        rows = sub.uniform_rows()
        layouts, fallback = group_layouts(rows, FLOAT64_MULTI_ARRAY)
        for lay, mask in layouts:
            k = lay.counts[('data',)]
            vals = gather(rows[mask], lay, [('data', i) for i in range(k)]) if k else \
                np.empty((int(mask.sum()), 0))
            for j, v in zip(idx[mask], vals):
                out[j] = v
        for j in idx[fallback]:
            out[j] = np.array(deserialize_rclpy(arrays.data(int(j)), type_name).data)
    return out


def decode_joint_states(arrays) -> dict[str, Any]:
    """Stamps (ns), names and position/velocity/effort (N, k) of JointState messages that all
    share one layout; falls back to rclpy per message otherwise."""
    n = len(arrays)
    stamp = np.empty(n, dtype=np.int64)
    names: list = [None] * n
    fields = {f: [None] * n for f in ('position', 'velocity', 'effort')}
    for size, idx in split_by_size(arrays.size):
        sub = arrays.select(idx)
        rows = sub.uniform_rows()
        layouts, fallback = group_layouts(rows, JOINT_STATE)
        for lay, mask in layouts:
            r = rows[mask]
            stamp[idx[mask]] = header_stamps_ns(r, lay)
            k = lay.counts[('name',)]
            nm = tuple(lay.strings[('name', i)] for i in range(k))
            for f in fields:
                kf = lay.counts[(f,)]
                vals = gather(r, lay, [(f, i) for i in range(kf)]) if kf else \
                    np.empty((len(r), 0))
                for j, v in zip(idx[mask], vals):
                    fields[f][j] = v
            for j in idx[mask]:
                names[j] = nm
        for j in idx[fallback]:
            msg = deserialize_rclpy(arrays.data(int(j)), 'sensor_msgs/msg/JointState')
            stamp[j] = stamp_ns(msg.header.stamp)
            names[j] = tuple(msg.name)
            for f in fields:
                fields[f][j] = np.array(getattr(msg, f), dtype=float)
    out: dict[str, Any] = {'stamp_ns': stamp, 'name': names}
    for f, vals in fields.items():
        try:
            out[f] = np.array(vals, dtype=float)
        except ValueError:
            out[f] = vals
    return out
