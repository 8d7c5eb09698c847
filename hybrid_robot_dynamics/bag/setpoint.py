"""Setpoint messages (``trajectory_msgs/msg/MultiDOFJointTrajectory``) -> platform states,
in batches, with the node's validation rules.

The message (issue 3): ``joint_names`` holds ``lower_platform`` and ``upper_platform`` in any
order; ``points[0]`` gives for each joint its pose, twist and acceleration in the base frame
(``header.frame_id`` = the base frame). Empty ``velocities`` or ``accelerations`` mean zero.
A setpoint is rejected (with a reason naming the field and value) for: another frame id,
missing, unknown or repeated joints, no points, mismatched array lengths, a value that is not
finite, a non-unit upper quaternion, a rotated lower platform, an upper platform not at
G + (0, 0, h), an upper linear velocity or acceleration that differs from the lower one, a
lower angular velocity or acceleration that is not zero; the library then rejects poses out
of the workspace or near a singularity.

This is the bag processor's own copy of the rules: ``hybrid_robot_dynamics/ros/conversions.py``
(the node's) did not exist when it was written; the two are meant to be merged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics import QUATERNION_NORM_TOL, PlatformState
from . import cdr

SETPOINT_TYPE = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
LOWER = 'lower_platform'
UPPER = 'upper_platform'
JOINTS = (LOWER, UPPER)
DEFAULT_BASE_FRAME = 'base_link'

POSITION_TOL_M = 1e-6
"""The upper platform must be at G + (0, 0, h) within this (m, per component)."""
MOTION_TOL = 1e-6
"""Upper linear velocity/acceleration must equal the lower one, the lower angular ones must
be zero, and the lower quaternion must be (0, 0, 0, +-1), within this (SI units)."""


@dataclass
class Setpoints:
    """Valid setpoints of a batch: their message ``index`` (within the topic), bag
    ``log_time`` and ``publish_time`` (ns), ``stamp_ns`` (header stamp) and the
    :class:`PlatformState`."""

    index: np.ndarray
    log_time: np.ndarray
    publish_time: np.ndarray
    stamp_ns: np.ndarray
    state: PlatformState

    def __len__(self) -> int:
        return len(self.index)

    def take(self, mask) -> 'Setpoints':
        st = self.state
        return Setpoints(self.index[mask], self.log_time[mask], self.publish_time[mask],
                         self.stamp_ns[mask],
                         PlatformState(*(getattr(st, f)[mask] for f in PlatformState.FIELDS)))


@dataclass
class _Group:
    """Setpoints of one layout: joint order, counts, and raw numeric arrays."""

    rows: np.ndarray            # message positions in the batch
    frame_id: str
    joint_names: tuple
    n_points: int
    stamp_ns: np.ndarray
    transforms: np.ndarray | None      # (n, J, 7) or None when the count is wrong
    velocities: np.ndarray | None      # (n, J, 6), zeros when empty
    accelerations: np.ndarray | None
    counts: tuple = (0, 0, 0)


def _group_from_layout(lay: cdr.Layout, rows: np.ndarray, positions: np.ndarray) -> _Group:
    names = tuple(lay.strings[('joint_names', i)] for i in range(lay.counts[('joint_names',)]))
    n_points = lay.counts[('points',)]
    sec = cdr.gather(rows, lay, [('header', 'stamp', 'sec')], '<i4')[:, 0].astype(np.int64)
    nsec = cdr.gather(rows, lay, [('header', 'stamp', 'nanosec')], '<u4')[:, 0]
    stamp = sec * 1_000_000_000 + nsec
    g = _Group(positions, lay.strings[('header', 'frame_id')], names, n_points, stamp,
               None, None, None)
    if n_points == 0:
        return g
    p = ('points', 0)
    counts = tuple(lay.counts[p + (f,)] for f in ('transforms', 'velocities', 'accelerations'))
    g.counts = counts
    n = len(rows)
    leaves_t = [p + ('transforms', j, a, c) for j in range(counts[0])
                for a, cs in (('translation', 'xyz'), ('rotation', 'xyzw')) for c in cs]
    g.transforms = (cdr.gather(rows, lay, leaves_t).reshape(n, counts[0], 7) if counts[0]
                    else np.zeros((n, 0, 7)))
    for name, k, attr in (('velocities', counts[1], 'velocities'),
                          ('accelerations', counts[2], 'accelerations')):
        leaves = [p + (name, j, a, c) for j in range(k) for a in ('linear', 'angular')
                  for c in 'xyz']
        setattr(g, attr, cdr.gather(rows, lay, leaves).reshape(n, k, 6) if k
                else np.zeros((n, 0, 6)))
    return g


def _group_from_message(msg, position: int) -> _Group:
    stamp = np.array([msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec],
                     dtype=np.int64)
    g = _Group(np.array([position]), msg.header.frame_id, tuple(msg.joint_names),
               len(msg.points), stamp, None, None, None)
    if not msg.points:
        return g
    pt = msg.points[0]
    g.counts = (len(pt.transforms), len(pt.velocities), len(pt.accelerations))
    g.transforms = np.array([[[t.translation.x, t.translation.y, t.translation.z,
                               t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w]
                              for t in pt.transforms]], dtype=float).reshape(1, -1, 7)
    g.velocities = np.array([[[v.linear.x, v.linear.y, v.linear.z, v.angular.x, v.angular.y,
                               v.angular.z] for v in pt.velocities]],
                            dtype=float).reshape(1, -1, 6)
    g.accelerations = np.array([[[v.linear.x, v.linear.y, v.linear.z, v.angular.x,
                                  v.angular.y, v.angular.z] for v in pt.accelerations]],
                               dtype=float).reshape(1, -1, 6)
    return g


def _group_error(g: _Group, base_frame: str) -> str | None:
    if g.frame_id != base_frame:
        return f'header.frame_id: {g.frame_id!r} is not the base frame {base_frame!r}'
    names = g.joint_names
    for n in names:
        if n not in JOINTS:
            return f'joint_names: unknown joint {n!r} (expected {LOWER!r} and {UPPER!r})'
    for j in JOINTS:
        if names.count(j) != 1:
            return (f'joint_names: {j!r} ' + ('missing' if j not in names else 'repeated')
                    + f' (value: {list(names)!r})')
    if g.n_points == 0:
        return 'points: empty (value: [])'
    nt, nv, na = g.counts
    if nt != len(names):
        return f'points[0].transforms: {nt} entries for {len(names)} joint names'
    if nv not in (0, len(names)):
        return f'points[0].velocities: {nv} entries for {len(names)} joint names (or 0)'
    if na not in (0, len(names)):
        return f'points[0].accelerations: {na} entries for {len(names)} joint names (or 0)'
    return None


def _first_bad(mask: np.ndarray) -> np.ndarray:
    return np.flatnonzero(mask)


def _row_checks(g: _Group, h: float):
    """Platform arrays of a well-formed group and a reason (or None) per row."""
    li = g.joint_names.index(LOWER)
    ui = g.joint_names.index(UPPER)
    n = len(g.rows)
    tf = g.transforms
    vel = g.velocities if g.velocities.shape[1] else np.zeros((n, 2, 6))
    acc = g.accelerations if g.accelerations.shape[1] else np.zeros((n, 2, 6))
    if not g.velocities.shape[1]:
        li_v, ui_v = 0, 1
    else:
        li_v, ui_v = li, ui
    if not g.accelerations.shape[1]:
        li_a, ui_a = 0, 1
    else:
        li_a, ui_a = li, ui
    reasons: list = [None] * n

    def flag(mask: np.ndarray, text) -> None:
        for i in np.flatnonzero(mask):
            if reasons[i] is None:
                reasons[i] = text(i)

    names = g.joint_names
    for arr, label in ((tf, 'transforms'), (g.velocities, 'velocities'),
                       (g.accelerations, 'accelerations')):
        if arr.shape[1]:
            bad = ~np.isfinite(arr).all(axis=2)
            for j in range(arr.shape[1]):
                flag(bad[:, j], lambda i, j=j, arr=arr, label=label:
                     f'points[0].{label}[{j}] ({names[j]}): not finite '
                     f'(value: {arr[i, j].tolist()})')
    G = tf[:, li, 0:3]
    q_low = tf[:, li, 3:7]
    H = tf[:, ui, 0:3]
    Q = tf[:, ui, 3:7]
    with np.errstate(invalid='ignore', over='ignore'):
        qn = np.sqrt(np.einsum('ni,ni->n', Q, Q))
        flag(np.abs(qn - 1.0) > QUATERNION_NORM_TOL, lambda i:
             f'points[0].transforms[{ui}].rotation ({UPPER}): not a unit quaternion '
             f'(norm {qn[i]:.9g}) (value: {Q[i].tolist()})')
        ident = np.array([0.0, 0.0, 0.0, 1.0])
        dq = np.minimum(np.abs(q_low - ident).max(axis=1), np.abs(q_low + ident).max(axis=1))
        flag(dq > MOTION_TOL, lambda i:
             f'points[0].transforms[{li}].rotation ({LOWER}): the lower platform does not '
             f'rotate, expected (0, 0, 0, 1) (value: {q_low[i].tolist()})')
        dH = np.abs(H - G - np.array([0.0, 0.0, h])).max(axis=1)
        flag(dH > POSITION_TOL_M, lambda i:
             f'points[0].transforms[{ui}].translation ({UPPER}): not at G + (0, 0, h) = '
             f'{(G[i] + [0.0, 0.0, h]).tolist()} (value: {H[i].tolist()})')
        for arr, lo, up, label in ((vel, li_v, ui_v, 'velocities'),
                                   (acc, li_a, ui_a, 'accelerations')):
            d = np.abs(arr[:, up, 0:3] - arr[:, lo, 0:3]).max(axis=1)
            flag(d > MOTION_TOL, lambda i, arr=arr, lo=lo, up=up, label=label:
                 f'points[0].{label}[{up}].linear ({UPPER}): differs from the lower '
                 f'platform\'s {arr[i, lo, 0:3].tolist()} (value: {arr[i, up, 0:3].tolist()})')
            w = np.abs(arr[:, lo, 3:6]).max(axis=1)
            flag(w > MOTION_TOL, lambda i, arr=arr, lo=lo, label=label:
                 f'points[0].{label}[{lo}].angular ({LOWER}): the lower platform does not '
                 f'rotate, expected 0 (value: {arr[i, lo, 3:6].tolist()})')
    state = PlatformState(position=G, velocity=vel[:, li_v, 0:3], acceleration=acc[:, li_a, 0:3],
                          quaternion=Q, angular_velocity=vel[:, ui_v, 3:6],
                          angular_acceleration=acc[:, ui_a, 3:6])
    return state, reasons


def decode(arrays, first_index: int, h: float, base_frame: str = DEFAULT_BASE_FRAME
           ) -> tuple[Setpoints, list[tuple[int, str]]]:
    """Setpoints of one chunk's messages (a :class:`~.reader.MessageArrays` of the setpoint
    channel). ``first_index`` is the topic index of its first message. Returns the valid
    setpoints and ``[(index, reason)]`` of the rejected ones (before the library's checks)."""
    n = len(arrays)
    groups: list[_Group] = []
    rejected: list[tuple[int, str]] = []
    for size, idx in cdr.split_by_size(arrays.size):
        sub = arrays.select(idx)
        rows = sub.uniform_rows()
        layouts, fallback = cdr.group_layouts(rows, cdr.MULTI_DOF_JOINT_TRAJECTORY)
        for lay, mask in layouts:
            groups.append(_group_from_layout(lay, rows[mask], idx[mask]))
        for j in idx[fallback]:
            try:
                msg = cdr.deserialize_rclpy(arrays.data(int(j)), SETPOINT_TYPE)
            except Exception as err:  # rclpy raises plain exceptions on bad CDR
                rejected.append((first_index + int(j), f'cannot deserialize: {err}'))
                continue
            groups.append(_group_from_message(msg, int(j)))
    pos_parts, states, reasons_all = [], [], []
    for g in groups:
        err = _group_error(g, base_frame)
        if err is not None:
            rejected.extend((first_index + int(j), err) for j in g.rows)
            continue
        state, reasons = _row_checks(g, h)
        ok = np.array([r is None for r in reasons], dtype=bool)
        rejected.extend((first_index + int(j), r) for j, r in zip(g.rows, reasons)
                        if r is not None)
        pos_parts.append(g.rows[ok])
        states.append((state, ok, g.stamp_ns[ok]))
    if not pos_parts:
        empty = np.empty((0, 3))
        return Setpoints(np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64),
                         np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64),
                         PlatformState(empty, empty, empty, np.empty((0, 4)), empty, empty)
                         ), sorted(rejected)
    pos = np.concatenate(pos_parts)
    fields = [np.concatenate([getattr(s, f)[ok] for s, ok, _ in states])
              for f in PlatformState.FIELDS]
    stamp = np.concatenate([st for _, _, st in states])
    order = np.argsort(pos, kind='stable')
    pos = pos[order]
    return (Setpoints(first_index + pos, arrays.log_time[pos], arrays.publish_time[pos],
                      stamp[order], PlatformState(*(f[order] for f in fields))),
            sorted(rejected))


def setpoint_encoder(frame_id: str = DEFAULT_BASE_FRAME, joint_names=JOINTS,
                     with_motion: bool = True) -> tuple[cdr.RowEncoder, dict]:
    """Encoder of setpoint messages of one layout (``joint_names`` in that order; one point
    with transforms, and velocities and accelerations unless ``with_motion`` is False)."""
    k = len(joint_names)
    zero_t = {'translation': {'x': 0.0, 'y': 0.0, 'z': 0.0},
              'rotation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}}
    zero_v = {'linear': {'x': 0.0, 'y': 0.0, 'z': 0.0}, 'angular': {'x': 0.0, 'y': 0.0, 'z': 0.0}}
    m = 1 if with_motion else 0
    enc = cdr.RowEncoder(cdr.MULTI_DOF_JOINT_TRAJECTORY, {
        'header': {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': frame_id},
        'joint_names': list(joint_names),
        'points': [{'transforms': [zero_t] * k, 'velocities': [zero_v] * (k * m),
                    'accelerations': [zero_v] * (k * m),
                    'time_from_start': {'sec': 0, 'nanosec': 0}}]})
    p = ('points', 0)
    paths = {'sec': (('header', 'stamp', 'sec'),), 'nanosec': (('header', 'stamp', 'nanosec'),)}
    for j, name in enumerate(joint_names):
        paths[('transforms', name)] = tuple(
            p + ('transforms', j, a, c) for a, cs in (('translation', 'xyz'),
                                                     ('rotation', 'xyzw')) for c in cs)
        if with_motion:
            for f in ('velocities', 'accelerations'):
                paths[(f, name)] = tuple(p + (f, j, a, c) for a in ('linear', 'angular')
                                         for c in 'xyz')
    return enc, paths


def encode_setpoints(stamp_ns: np.ndarray, state: PlatformState, h: float,
                     frame_id: str = DEFAULT_BASE_FRAME, joint_names=JOINTS) -> np.ndarray:
    """CDR rows (N, size) of setpoint messages for N platform states (the inverse of
    :func:`decode`): the lower platform at G, unrotated, the upper one at G + (0, 0, h)."""
    enc, paths = setpoint_encoder(frame_id, joint_names)
    n = len(stamp_ns)
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    G = np.asarray(state.position, dtype=float)
    zeros = np.zeros((n, 3))
    # roles by name; for test messages with other names, by position (first = lower)
    lo, up = (LOWER, UPPER) if set(joint_names) == set(JOINTS) else tuple(joint_names[:2])
    lower_t = np.hstack([G, zeros, np.ones((n, 1))])
    upper_t = np.hstack([G + [0.0, 0.0, h], state.quaternion])
    cols = {paths['sec']: ((stamp_ns // 1_000_000_000).reshape(-1, 1), '<i4'),
            paths['nanosec']: ((stamp_ns % 1_000_000_000).reshape(-1, 1), '<u4'),
            paths[('transforms', lo)]: (lower_t, '<f8'),
            paths[('transforms', up)]: (upper_t, '<f8'),
            paths[('velocities', lo)]: (np.hstack([state.velocity, zeros]), '<f8'),
            paths[('velocities', up)]: (np.hstack([state.velocity, state.angular_velocity]),
                                           '<f8'),
            paths[('accelerations', lo)]: (np.hstack([state.acceleration, zeros]), '<f8'),
            paths[('accelerations', up)]: (
                np.hstack([state.acceleration, state.angular_acceleration]), '<f8')}
    return enc.encode(cols, n)
