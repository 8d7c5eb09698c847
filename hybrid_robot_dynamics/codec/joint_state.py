"""``sensor_msgs/msg/JointState`` from CDR, many messages at a time: the six actuators'
position, velocity and effort in the order A..F. No rclpy.

A JointState names its joints in ``name`` and gives ``position``, ``velocity`` and ``effort``
in that order; each of the three is either empty or one value per name (the message's own
rule). The actuators are ``actuator_A`` .. ``actuator_F`` (:data:`..interface.ACTUATOR_NAMES`)
in any order; other joints may be there too and are skipped.

Messages are read with the package's CDR walk (:mod:`.cdr`: the bytes rclpy reads, refused
where rclpy refuses); messages that share a layout (the same names, the same counts) are read
by one gather. A message is refused (with the reason, naming the field) when it does not
parse, has more than :data:`MAX_JOINTS` names, misses an actuator or names one twice, or has
a ``position``, ``velocity`` or ``effort`` whose length is neither 0 nor the number of
names. Values are returned as they are: checking them (finite, in range) is the caller's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import HybridRobotError, shown
from ..interface import ACTUATOR_NAMES
from . import cdr

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
MAX_JOINTS = 256
"""A JointState with more names (or values) than this is refused before its values are read
(a bounded cost per message)."""
FIELDS = ('position', 'velocity', 'effort')


class JointStateError(HybridRobotError):
    """A refused JointState: ``field`` names the part of the message (``name``,
    ``position``, ``velocity``, ``effort``, or ``message`` when it does not parse)."""


def joint_state_spec() -> tuple:
    """The CDR spec of ``sensor_msgs/msg/JointState`` (from the installed ``.msg`` file)."""
    return cdr.spec(JOINT_STATE_TYPE)


@dataclass
class JointStates:
    """The accepted messages of a batch.

    ``index`` (N,) int64: each message's position in the batch, increasing; ``stamp_ns``
    (N,) int64: ``header.stamp`` in ns; ``position``, ``velocity``, ``effort`` (N, 6)
    float64 in the order A..F (m, m/s, N for the prismatic actuators), NaN where the message
    gave that field empty; ``has_velocity``, ``has_effort`` (N,) bool: whether it gave it.
    """

    index: np.ndarray
    stamp_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    has_velocity: np.ndarray
    has_effort: np.ndarray

    def __len__(self) -> int:
        return len(self.index)

    @classmethod
    def empty(cls) -> 'JointStates':
        e6 = np.empty((0, 6))
        return cls(np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64), e6, e6.copy(),
                   e6.copy(), np.empty(0, dtype=bool), np.empty(0, dtype=bool))

    @classmethod
    def concatenate(cls, parts: list['JointStates']) -> 'JointStates':
        if not parts:
            return cls.empty()
        out = cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in (
            'index', 'stamp_ns', 'position', 'velocity', 'effort', 'has_velocity',
            'has_effort')))
        if len(parts) > 1:
            order = np.argsort(out.index, kind='stable')
            out = cls(*(getattr(out, f)[order] for f in (
                'index', 'stamp_ns', 'position', 'velocity', 'effort', 'has_velocity',
                'has_effort')))
        return out


def actuator_columns(names, actuator_names=ACTUATOR_NAMES) -> list[int]:
    """The position of each of ``actuator_names`` in ``names``; :class:`JointStateError`
    (field ``name``) when one is missing or given twice."""
    if len(names) > MAX_JOINTS:
        raise JointStateError('name', None, f'{len(names)} names, more than {MAX_JOINTS}')
    want = {n: k for k, n in enumerate(actuator_names)}
    idx = [-1] * len(actuator_names)
    for j, name in enumerate(names):
        k = want.get(name)
        if k is not None:
            if idx[k] >= 0:
                raise JointStateError('name', list(names)[:12], f'{name!r} given twice')
            idx[k] = j
    missing = [actuator_names[k] for k in range(len(idx)) if idx[k] < 0]
    if missing:
        raise JointStateError('name', list(names)[:12], 'missing ' + ', '.join(missing))
    return idx


def _layout_plan(lay: cdr.Layout) -> tuple[list[int], dict[str, bool]]:
    n = lay.counts.get(('name',), 0)
    names = [lay.strings[('name', i)] for i in range(n)]
    idx = actuator_columns(names)
    given = {}
    for f in FIELDS:
        k = lay.counts.get((f,), 0)
        if k not in (0, n):
            raise JointStateError(f, None, f'{k} values for {n} names (expected one per '
                                  'name, or none)')
        given[f] = k == n
    if not given['position']:
        raise JointStateError('position', None, f'0 values for {n} names (expected one '
                              'per name)')
    return idx, given


def decode_joint_states(buf, offset: np.ndarray, size: np.ndarray
                        ) -> tuple[JointStates, list[tuple[int, JointStateError]]]:
    """Decode N serialized JointStates lying in ``buf`` at ``offset`` (``size`` bytes each),
    e.g. one MCAP chunk's messages of a topic. Returns the accepted ones
    (:class:`JointStates`) and ``[(position in the batch, error)]`` of the refused ones, in
    position order."""
    offset = np.asarray(offset, dtype=np.int64)
    size = np.asarray(size, dtype=np.int64)
    spec = joint_state_spec()
    limits = {(f,): MAX_JOINTS for f in ('name',) + FIELDS}
    rejected: list[tuple[int, JointStateError]] = []
    parts: list[JointStates] = []
    for sz, where in cdr.split_by_size(size):
        rows = cdr.rows_of(buf, offset[where], sz)
        groups, errors = cdr.group_layouts(rows, spec, limits)
        for r, err in errors.items():
            if isinstance(err, cdr.CountLimitError):
                refused = JointStateError(str(err.path[0]), None, f'{err.count} values, more '
                                          f'than {err.limit}')
            else:
                refused = JointStateError('message', None,
                                          f'does not parse as {JOINT_STATE_TYPE}: {err}')
            rejected.append((int(where[r]), refused))
        for lay, mask in groups:
            at = where[mask]
            try:
                idx, given = _layout_plan(lay)
            except JointStateError as err:
                rejected.extend((int(i), err) for i in at)
                continue
            sub = rows[mask] if not mask.all() else rows
            m = len(at)
            values = {}
            for f in FIELDS:
                if given[f]:
                    values[f] = np.array(cdr.gather(sub, lay, [(f, j) for j in idx]),
                                         dtype=float)
                else:
                    values[f] = np.full((m, 6), np.nan)
            parts.append(JointStates(
                at.astype(np.int64), cdr.stamp_ns(sub, lay), values['position'],
                values['velocity'], values['effort'], np.full(m, given['velocity']),
                np.full(m, given['effort'])))
    rejected.sort(key=lambda t: t[0])
    return JointStates.concatenate(parts), rejected


def error_text(err: JointStateError) -> str:
    """One line for a refused message: the field, the reason, a bounded quote of the value."""
    quoted = '' if err.value is None else f' ({shown(err.value)})'
    return f'{err.field}: {err.reason}{quoted}'
