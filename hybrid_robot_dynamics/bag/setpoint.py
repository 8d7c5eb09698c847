"""Setpoint messages (``trajectory_msgs/msg/MultiDOFJointTrajectory``) -> platform states,
in batches, with the node's validation rules.

The message: ``joint_names`` holds ``lower_platform`` and ``upper_platform`` in any
order; ``points[0]`` gives for each joint its pose, twist and acceleration in the base frame
(``header.frame_id`` = the base frame). Empty ``velocities`` or ``accelerations`` mean zero.
A setpoint is rejected (with a reason naming the field and value) for: another frame id,
missing, unknown or repeated joints, no points, mismatched array lengths, a value that is not
finite, a non-unit upper quaternion, a rotated lower platform, an upper platform not at
G + (0, 0, h), an upper linear velocity or acceleration that differs from the lower one, a
lower angular velocity or acceleration that is not zero; the library then rejects poses out
of the workspace or near a singularity.

The rules and tolerances are the node's (:mod:`hybrid_robot_dynamics.ros.conversions`):
messages decoded in batch are checked by a vectorized copy of ``point_sample`` (a test
compares the two on random and malformed setpoints); messages that go through rclpy (another
layout, or several points, all of which the node validates) are checked by the node's own
functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics import QUATERNION_NORM_TOL, PlatformState
from ..errors import HybridRobotError, StateError
from ..ros import conversions
from ..ros.conversions import MATCH_TOL, ROTATION_TOL, TRANSLATION_TOL_M
from . import cdr

SETPOINT_TYPE = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
LOWER = 'lower_platform'
UPPER = 'upper_platform'
JOINTS = (LOWER, UPPER)
DEFAULT_BASE_FRAME = 'base_link'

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
    stamp = cdr.header_stamps_ns(rows, lay)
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
    stamp = np.array([cdr.stamp_ns(msg.header.stamp)], dtype=np.int64)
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
    """The node's header-level checks (``check_header`` and the array counts of
    ``point_sample``) on a whole layout group."""
    try:
        if g.frame_id != base_frame:
            raise StateError('header.frame_id', g.frame_id,
                             f'expected {base_frame!r} (the node\'s base_frame parameter)')
        conversions.joint_indices(g.joint_names)
        if g.n_points == 0:
            raise StateError('points', [], 'no trajectory points')
        nt, nv, na = g.counts
        if nt != 2:
            raise StateError('points[0].transforms', nt,
                             'expected 2 transforms, one per joint_names entry', sample=0)
        if nv not in (0, 2):
            raise StateError('points[0].velocities', nv,
                             'expected 2 twists (one per joint_names entry) or none', sample=0)
        if na not in (0, 2):
            raise StateError('points[0].accelerations', na,
                             'expected 2 accelerations (one per joint_names entry) or none',
                             sample=0)
    except HybridRobotError as err:
        return _err_text(err)
    return None


def _row_checks(g: _Group, h: float):
    """Platform arrays of a well-formed group and a reason (or None) per row: the checks of
    :func:`~hybrid_robot_dynamics.ros.conversions.point_sample`, in its order, vectorized."""
    li = g.joint_names.index(LOWER)
    ui = g.joint_names.index(UPPER)
    n = len(g.rows)
    tf = g.transforms
    nv = g.velocities.shape[1]
    na = g.accelerations.shape[1]
    vel = g.velocities if nv else np.zeros((n, 2, 6))
    acc = g.accelerations if na else np.zeros((n, 2, 6))
    reasons: list = [None] * n

    def flag(mask: np.ndarray, text) -> None:
        for i in np.flatnonzero(mask):
            if reasons[i] is None:
                reasons[i] = text(i)

    def vals(a) -> str:
        return repr(a.tolist())

    groups = ((tf, li, 0, 'transforms', 'translation'), (tf, li, 3, 'transforms', 'rotation'),
              (tf, ui, 0, 'transforms', 'translation'), (tf, ui, 3, 'transforms', 'rotation'),
              (vel, li, 0, 'velocities', 'linear'), (vel, li, 3, 'velocities', 'angular'),
              (vel, ui, 0, 'velocities', 'linear'), (vel, ui, 3, 'velocities', 'angular'),
              (acc, li, 0, 'accelerations', 'linear'), (acc, li, 3, 'accelerations', 'angular'),
              (acc, ui, 0, 'accelerations', 'linear'), (acc, ui, 3, 'accelerations', 'angular'))
    for arr, j, c0, name, part in groups:
        width = 4 if part == 'rotation' else 3
        block = arr[:, j, c0:c0 + width]
        flag(~np.isfinite(block).all(axis=1), lambda i, block=block, j=j, name=name, part=part:
             f'points[0].{name}[{j}].{part}: not finite (value: {vals(block[i])})')
    G = tf[:, li, 0:3]
    q_low = tf[:, li, 3:7]
    H = tf[:, ui, 0:3]
    Q = tf[:, ui, 3:7]
    with np.errstate(invalid='ignore', over='ignore'):
        qln = np.sqrt(np.einsum('ni,ni->n', q_low, q_low))
        flag(np.abs(qln - 1.0) > QUATERNION_NORM_TOL, lambda i:
             f'points[0].transforms[{li}].rotation: not a unit quaternion (norm {qln[i]:.9g}, '
             f'tolerance {QUATERNION_NORM_TOL:g}) (value: {vals(q_low[i])})')
        flag(np.abs(q_low[:, 0:3]).max(axis=1) > ROTATION_TOL, lambda i:
             f'points[0].transforms[{li}].rotation: the lower platform only translates: its '
             f'rotation must be the identity (0, 0, 0, 1) (value: {vals(q_low[i])})')
        qn = np.sqrt(np.einsum('ni,ni->n', Q, Q))
        flag(np.abs(qn - 1.0) > QUATERNION_NORM_TOL, lambda i:
             f'points[0].transforms[{ui}].rotation: not a unit quaternion (norm {qn[i]:.9g}, '
             f'tolerance {QUATERNION_NORM_TOL:g}) (value: {vals(Q[i])})')
        d = H - G - np.array([0.0, 0.0, h])
        flag(np.sqrt(np.einsum('ni,ni->n', d, d)) > TRANSLATION_TOL_M, lambda i:
             f'points[0].transforms[{ui}].translation: the upper platform must be at the lower '
             f'platform\'s translation + (0, 0, h) = {vals(G[i] + [0.0, 0.0, h])} within '
             f'{TRANSLATION_TOL_M:g} m (value: {vals(H[i])})')
        for arr, k, name, what in ((vel, nv, 'velocities', 'velocity'),
                                   (acc, na, 'accelerations', 'acceleration')):
            if not k:
                continue
            lo_lin = arr[:, li, 0:3]
            up_lin = arr[:, ui, 0:3]
            flag((np.abs(up_lin - lo_lin) > MATCH_TOL * (1.0 + np.abs(lo_lin))).any(axis=1),
                 lambda i, lo_lin=lo_lin, up_lin=up_lin, name=name, what=what:
                 f'points[0].{name}[{ui}].linear: the upper platform\'s linear {what} must '
                 f'equal the lower platform\'s {vals(lo_lin[i])} (H moves with G) '
                 f'(value: {vals(up_lin[i])})')
            w = arr[:, li, 3:6]
            flag((np.abs(w) > MATCH_TOL).any(axis=1), lambda i, w=w, name=name, what=what:
                 f'points[0].{name}[{li}].angular: the lower platform does not rotate: its '
                 f'angular {what} must be zero (tolerance {MATCH_TOL:g}) (value: {vals(w[i])})')
    state = PlatformState(position=G, velocity=vel[:, li if nv else 0, 0:3],
                          acceleration=acc[:, li if na else 0, 0:3], quaternion=Q,
                          angular_velocity=vel[:, ui if nv else 1, 3:6],
                          angular_acceleration=acc[:, ui if na else 1, 3:6])
    return state, reasons


def _from_message(msg, position: int, base_frame: str, h: float):
    """One message through the node's own validation (the per-message fallback, and every
    setpoint with several points: the node validates all of them)."""
    try:
        sample, _, _, _ = conversions.setpoint_sample(msg, base_frame, h)
        if len(msg.points) > 1:
            conversions.setpoint_state(msg, base_frame, h)
    except HybridRobotError as err:
        return None, _err_text(err)
    return (position, cdr.stamp_ns(msg.header.stamp), sample), None


def _err_text(err: HybridRobotError) -> str:
    return f'{err.field}: {err.reason} (value: {err.value!r})'


def decode(arrays, first_index: int, h: float, base_frame: str = DEFAULT_BASE_FRAME
           ) -> tuple[Setpoints, list[tuple[int, str]]]:
    """Setpoints of one chunk's messages (a :class:`~.reader.MessageArrays` of the setpoint
    channel). ``first_index`` is the topic index of its first message. Returns the valid
    setpoints (``points[0]`` of each) and ``[(index, reason)]`` of the rejected ones (before
    the library's checks)."""
    rejected: list[tuple[int, str]] = []
    parts = []          # (positions, stamps, state)
    slow: list[int] = []
    for size, idx in cdr.split_by_size(arrays.size):
        sub = arrays.select(idx)
        rows = sub.uniform_rows()
        layouts, fallback = cdr.group_layouts(rows, cdr.MULTI_DOF_JOINT_TRAJECTORY)
        slow.extend(int(j) for j in idx[fallback])
        for lay, mask in layouts:
            if lay.counts[('points',)] > 1:
                slow.extend(int(j) for j in idx[mask])
                continue
            g = _group_from_layout(lay, rows[mask], idx[mask])
            err = _group_error(g, base_frame)
            if err is not None:
                rejected.extend((first_index + int(j), err) for j in g.rows)
                continue
            state, reasons = _row_checks(g, h)
            ok = np.array([r is None for r in reasons], dtype=bool)
            rejected.extend((first_index + int(j), r) for j, r in zip(g.rows, reasons)
                            if r is not None)
            parts.append((g.rows[ok], g.stamp_ns[ok],
                          [getattr(state, f)[ok] for f in PlatformState.FIELDS]))
    if slow:
        good = []
        for j in sorted(slow):
            try:
                msg = cdr.deserialize_rclpy(arrays.data(j), SETPOINT_TYPE)
            except Exception as err:  # noqa: BLE001 - rclpy raises plain exceptions on bad CDR
                rejected.append((first_index + j, f'cannot deserialize: {err}'))
                continue
            item, reason = _from_message(msg, j, base_frame, h)
            if reason is not None:
                rejected.append((first_index + j, reason))
            else:
                good.append(item)
        if good:
            parts.append((np.array([g[0] for g in good], dtype=np.int64),
                          np.array([g[1] for g in good], dtype=np.int64),
                          [np.array([g[2][k] for g in good], dtype=float) for k in range(6)]))
    if not parts:
        e3, e4 = np.empty((0, 3)), np.empty((0, 4))
        z = np.empty(0, dtype=np.int64)
        return Setpoints(z, z, z, z, PlatformState(e3, e3, e3, e4, e3, e3)), sorted(rejected)
    pos = np.concatenate([p[0] for p in parts])
    stamp = np.concatenate([p[1] for p in parts])
    fields = [np.concatenate([p[2][k] for p in parts]) for k in range(6)]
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
