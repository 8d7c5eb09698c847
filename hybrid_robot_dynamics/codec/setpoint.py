"""The setpoint codec: serialized ``trajectory_msgs/msg/MultiDOFJointTrajectory`` -> platform
states, for one message (the node) or millions (``process``), with one validator.

The message (base frame, SI units; conventions in ``doc/model.md``):

* ``header.frame_id`` must equal the base frame (node parameter ``base_frame``);
* ``joint_names`` holds exactly ``lower_platform`` and ``upper_platform``, in any order; the
  j-th entry of ``transforms``, ``velocities`` and ``accelerations`` belongs to the j-th name;
* ``lower_platform``: translation G, rotation identity; twist linear G_dot, angular 0;
  acceleration linear G_ddot, angular 0;
* ``upper_platform``: translation H = G + (0, 0, h), rotation q_base_upper (x, y, z, w);
  twist linear G_dot (H moves with G), angular omega; acceleration linear G_ddot, angular eps;
* empty ``velocities`` / ``accelerations`` mean zero (the feedforward mode, :data:`MODES`);
* at most ``max_points`` points (node parameter), checked from the CDR length of ``points``
  before any point is read.

Bytes are read by :func:`.cdr.walk`, which reads and refuses exactly what rclpy's
deserialization does; its :class:`~.cdr.Layout` (derived from the ``.msg`` definitions) is
kept, so the next message of the same layout (same size, frame id, joint names, counts) is
read by one ``struct`` unpack (:class:`SetpointCodec`, the node) or a batch of them by one
numpy gather (:func:`decode_batch`, ``process``).

The validator is written once (:func:`_CHECKS`) over components that are Python floats (one
point: :func:`point_sample`) or numpy columns (many points or messages:
:func:`point_errors`); both give the same :class:`~..errors.StateError`: its ``field`` is the
message path of the offending value (``points[0].transforms[1].rotation``), ``value`` the
values, ``reason`` the rule. Tolerances: :mod:`..interface`.

A setpoint is rejected, in this order, for: bytes rclpy cannot deserialize (field
``setpoint``); more than ``max_points`` points (``points``); another frame id; missing,
unknown or repeated joints; no points; then point by point, its array lengths (2 transforms,
0 or 2 twists and accelerations), a value that is not finite, a lower quaternion that is not
unit or not the identity, an upper quaternion that is not unit, an upper platform not at
G + (0, 0, h), an upper linear velocity or acceleration that differs from the lower one, a
lower angular velocity or acceleration that is not zero. The library then rejects poses out
of the workspace or near a singularity (:func:`message_error` names their message path).
"""

from __future__ import annotations

import functools
import math
import operator
import struct
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..dynamics import PlatformState
from ..errors import HybridRobotError, StateError
from ..interface import (LOWER_JOINT, MATCH_TOL, MODES, QUATERNION_NORM_TOL, ROTATION_TOL,
                         SETPOINT, TRANSLATION_TOL_M, UPPER_JOINT)
from . import cdr

SETPOINT_TYPE = SETPOINT.type
_ZERO3 = (0.0, 0.0, 0.0)
__all__ = ['MODES', 'SETPOINT_TYPE', 'Setpoint', 'SetpointCodec', 'Stamp', 'Decoded',
           'decode_batch', 'joint_indices', 'check_header', 'count_error', 'points_error',
           'point_sample', 'point_errors', 'mode_of', 'message_error', 'error_text',
           'setpoint_spec', 'setpoint_encoder', 'encode_setpoints']


@functools.lru_cache(maxsize=None)
def setpoint_spec() -> tuple:
    """The CDR spec of the setpoint type, from its installed ``.msg`` definitions."""
    return cdr.spec(SETPOINT_TYPE)


# ---------------------------------------------------------------------------------------------
# Structure: frame id, joint names, number of points, per-point array lengths

def joint_indices(joint_names) -> tuple[int, int]:
    """Indices of ``lower_platform`` and ``upper_platform`` in ``joint_names``; a
    :class:`StateError` (field ``joint_names``) for a missing, unknown or repeated joint."""
    if len(joint_names) == 2:
        a, b = joint_names[0], joint_names[1]
        if a == LOWER_JOINT and b == UPPER_JOINT:
            return 0, 1
        if a == UPPER_JOINT and b == LOWER_JOINT:
            return 1, 0
    names = list(joint_names)
    expected = f'expected exactly {LOWER_JOINT!r} and {UPPER_JOINT!r}'
    for name in names:
        if name not in (LOWER_JOINT, UPPER_JOINT):
            raise StateError('joint_names', names, f'unknown joint {name!r}; {expected}')
    for name in (LOWER_JOINT, UPPER_JOINT):
        if names.count(name) > 1:
            raise StateError('joint_names', names, f'joint {name!r} listed twice; {expected}')
    for name in (LOWER_JOINT, UPPER_JOINT):
        if name not in names:
            raise StateError('joint_names', names, f'missing joint {name!r}; {expected}')
    raise StateError('joint_names', names, expected)  # pragma: no cover - unreachable


def check_header(frame_id: str, joint_names, n_points: int, base_frame: str
                 ) -> tuple[int, int]:
    """Frame id, joint names, at least one point; returns (lo, up) or raises StateError."""
    if frame_id != base_frame:
        raise StateError('header.frame_id', frame_id,
                         f'expected {base_frame!r} (the node\'s base_frame parameter)')
    lo, up = joint_indices(joint_names)
    if not n_points:
        raise StateError('points', [], 'no trajectory points')
    return lo, up


def points_error(n_points: int, max_points: int) -> StateError:
    """The error of a setpoint with more than ``max_points`` points."""
    return StateError('points', n_points, f'{n_points} points, more than max_points = '
                      f'{max_points} (the node parameter) allows; nothing was decoded')


def count_error(i: int, nt: int, nv: int, na: int) -> StateError | None:
    """The error (or None) of point ``i``'s array lengths: 2 transforms, 0 or 2 twists and
    accelerations."""
    if nt != 2:
        return StateError(f'points[{i}].transforms', nt,
                          'expected 2 transforms, one per joint_names entry', sample=i)
    if nv != 2 and nv != 0:
        return StateError(f'points[{i}].velocities', nv,
                          'expected 2 twists (one per joint_names entry) or none', sample=i)
    if na != 2 and na != 0:
        return StateError(f'points[{i}].accelerations', na,
                          'expected 2 accelerations (one per joint_names entry) or none',
                          sample=i)
    return None


def mode_of(nv: int, na: int) -> str:
    """The feedforward mode (:data:`MODES`) of a point with ``nv`` twists, ``na``
    accelerations."""
    if nv:
        return 'dynamic' if na else 'no_accelerations'
    return 'no_velocities' if na else 'quasi_static'


# ---------------------------------------------------------------------------------------------
# The value checks, written once. ``g`` holds the point's 12 groups, in this order, each a
# tuple of components (floats, or numpy columns of equal length):

_GROUPS = (
    ('transforms', 'lo', 'translation'), ('transforms', 'lo', 'rotation'),
    ('transforms', 'up', 'translation'), ('transforms', 'up', 'rotation'),
    ('velocities', 'lo', 'linear'), ('velocities', 'lo', 'angular'),
    ('velocities', 'up', 'linear'), ('velocities', 'up', 'angular'),
    ('accelerations', 'lo', 'linear'), ('accelerations', 'lo', 'angular'),
    ('accelerations', 'up', 'linear'), ('accelerations', 'up', 'angular'),
)
G_, QL, HP, QU, VG, WL, VH, OM, AG, EL, AH, EP = range(12)


class _Floats:
    sqrt = staticmethod(math.sqrt)
    isfinite = staticmethod(math.isfinite)

    @staticmethod
    def invert(b):
        return not b


class _Arrays:
    sqrt = staticmethod(np.sqrt)
    isfinite = staticmethod(np.isfinite)
    invert = staticmethod(np.logical_not)


def _path(i, lo, up, k):
    array, which, part = _GROUPS[k]
    return f'points[{i}].{array}[{lo if which == "lo" else up}].{part}'


def _norm4(S, q):
    return S.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


def _bad_finite(S, g, h):
    # one sum: finite only if every term is (an overflow is sorted out by the error)
    return S.invert(S.isfinite(sum(map(sum, g))))


def _err_finite(g, i, lo, up, h):
    # the sum may also overflow on finite values: then there is no error
    for k, vals in enumerate(g):
        if not all(math.isfinite(x) for x in vals):
            return StateError(_path(i, lo, up, k), list(vals), 'not finite', sample=i)
    return None


def _norm_check(k: int) -> tuple:
    """The unit-quaternion check of group ``k`` (QL or QU): (bad, error) as in the table."""
    def bad(S, g, h):
        return abs(_norm4(S, g[k]) - 1.0) > QUATERNION_NORM_TOL

    def err(g, i, lo, up, h):
        n = _norm4(_Floats, g[k])
        return StateError(_path(i, lo, up, k), list(g[k]), f'not a unit quaternion (norm '
                          f'{n:.9g}, tolerance {QUATERNION_NORM_TOL:g})', sample=i)
    return bad, err


def _bad_lower_rotation(S, g, h):
    q = g[QL]
    return (abs(q[0]) > ROTATION_TOL) | (abs(q[1]) > ROTATION_TOL) | (abs(q[2]) > ROTATION_TOL)


def _err_lower_rotation(g, i, lo, up, h):
    return StateError(_path(i, lo, up, QL), list(g[QL]), 'the lower platform only '
                      'translates: its rotation must be the identity (0, 0, 0, 1)', sample=i)


def _bad_upper_translation(S, g, h):
    G, Hp = g[G_], g[HP]
    dx = Hp[0] - G[0]
    dy = Hp[1] - G[1]
    dz = Hp[2] - G[2] - h
    return S.sqrt(dx * dx + dy * dy + dz * dz) > TRANSLATION_TOL_M


def _err_upper_translation(g, i, lo, up, h):
    G = g[G_]
    return StateError(_path(i, lo, up, HP), list(g[HP]), 'the upper platform must be at the '
                      f'lower platform\'s translation + (0, 0, h) = ({G[0]:.9g}, {G[1]:.9g}, '
                      f'{G[2] + h:.9g}) within {TRANSLATION_TOL_M:g} m', sample=i)


def _bad_same(upper, lower):
    return ((abs(upper[0] - lower[0]) > MATCH_TOL * (1.0 + abs(lower[0])))
            | (abs(upper[1] - lower[1]) > MATCH_TOL * (1.0 + abs(lower[1])))
            | (abs(upper[2] - lower[2]) > MATCH_TOL * (1.0 + abs(lower[2]))))


def _bad_zero(w):
    return (abs(w[0]) > MATCH_TOL) | (abs(w[1]) > MATCH_TOL) | (abs(w[2]) > MATCH_TOL)


def _err_same(k_up, k_lo, what):
    def err(g, i, lo, up, h):
        return StateError(_path(i, lo, up, k_up), list(g[k_up]), f'the upper platform\'s '
                          f'{what} must equal the lower platform\'s {list(g[k_lo])} (H moves '
                          'with G)', sample=i)
    return err


def _err_zero(k, what):
    def err(g, i, lo, up, h):
        return StateError(_path(i, lo, up, k), list(g[k]), f'the lower platform does not '
                          f'rotate: its {what} must be zero (tolerance {MATCH_TOL:g})', sample=i)
    return err


_BASE_CHECKS = ((_bad_finite, _err_finite), _norm_check(QL),
                (_bad_lower_rotation, _err_lower_rotation), _norm_check(QU),
                (_bad_upper_translation, _err_upper_translation))
_VEL_CHECKS = ((lambda S, g, h: _bad_same(g[VH], g[VG]), _err_same(VH, VG, 'linear velocity')),
               (lambda S, g, h: _bad_zero(g[WL]), _err_zero(WL, 'angular velocity')))
_ACC_CHECKS = ((lambda S, g, h: _bad_same(g[AH], g[AG]),
                _err_same(AH, AG, 'linear acceleration')),
               (lambda S, g, h: _bad_zero(g[EL]), _err_zero(EL, 'angular acceleration')))


_CHECK_TABLE = {(v, a): _BASE_CHECKS + (_VEL_CHECKS if v else ()) + (_ACC_CHECKS if a else ())
                for v in (False, True) for a in (False, True)}


def _CHECKS(nv: int, na: int) -> tuple:
    """The checks of a point with ``nv`` twists and ``na`` accelerations, in order: each a
    ``(bad(S, g, h), error(g, i, lo, up, h))`` pair; ``bad`` runs on floats or arrays."""
    return _CHECK_TABLE[nv != 0, na != 0]


def point_sample(i: int, lo: int, up: int, h: float, nv: int, na: int, g: tuple
                 ) -> tuple[tuple, str]:
    """Check point ``i`` (its 12 groups ``g`` of floats; zeros where ``nv`` / ``na`` is 0)
    and return ``((G, G_dot, G_ddot, q_base_upper, omega, eps), mode)``, the arguments of
    :func:`~..dynamics.inverse_dynamics_one`; raise the first :class:`StateError`."""
    for bad, error in _CHECK_TABLE[nv != 0, na != 0]:
        if bad(_Floats, g, h):
            err = error(g, i, lo, up, h)
            if err is not None:
                raise err
    return (g[G_], g[VG], g[AG], g[QU], g[OM], g[EP]), mode_of(nv, na)


def point_errors(i, lo: int, up: int, h: float, nv: int, na: int, g: tuple) -> list:
    """The same checks on M rows (``g``'s components are (M,) arrays; ``i`` the point index
    of all rows, or one per row): the first error of each row, or None."""
    n = len(g[0][0])
    errors: list = [None] * n
    open_ = np.ones(n, dtype=bool)
    with np.errstate(invalid='ignore', over='ignore'):
        for bad, error in _CHECKS(nv, na):
            flagged = np.flatnonzero(bad(_Arrays, g, h) & open_)
            for r in flagged.tolist():
                row = tuple(tuple(float(c[r]) for c in grp) for grp in g)
                err = error(row, i if isinstance(i, int) else int(i[r]), lo, up, h)
                if err is not None:
                    errors[r] = err
                    open_[r] = False
    return errors


def error_text(err: HybridRobotError) -> str:
    """One line for a report: ``field: reason (value: ...)``, the value quoted up to 200
    characters."""
    if err.value is None:
        return f'{err.field}: {err.reason}'
    shown = repr(err.value)
    if len(shown) > 200:
        shown = shown[:197] + '...'
    return f'{err.field}: {err.reason} (value: {shown})'


_LIB_FIELD_PATHS = {'position': G_, 'velocity': VG, 'acceleration': AG, 'quaternion': QU,
                    'angular_velocity': OM, 'angular_acceleration': EP}


def message_error(err: HybridRobotError, lo: int, up: int) -> HybridRobotError:
    """The library error ``err`` (field a :class:`PlatformState` field, ``sample`` the point
    index) re-made with ``field`` the message path, e.g. ``position`` of sample 2 ->
    ``points[2].transforms[0].translation``. Same class, value, reason and leg."""
    k = _LIB_FIELD_PATHS.get(err.field)
    if k is None:
        return err
    i = err.sample or 0
    new = type(err)(_path(i, lo, up, k), err.value, err.reason, sample=i, leg=err.leg)
    new.__cause__ = err
    return new


# ---------------------------------------------------------------------------------------------
# Layouts

def _leaf_paths(p: int, nt: int, nv: int, na: int):
    pt = ('points', p)
    tr = [pt + ('transforms', j, a, c) for j in range(nt)
          for a, cs in (('translation', 'xyz'), ('rotation', 'xyzw')) for c in cs]
    vel = [pt + ('velocities', j, a, c) for j in range(nv) for a in ('linear', 'angular')
           for c in 'xyz']
    acc = [pt + ('accelerations', j, a, c) for j in range(na) for a in ('linear', 'angular')
           for c in 'xyz']
    return tr, vel, acc


class _Structure:
    """What a layout says about a setpoint: header and per-point counts checked once."""

    def __init__(self, lay: cdr.Layout, base_frame: str):
        self.layout = lay
        self.frame_id = lay.strings[('header', 'frame_id')]
        self.joint_names = tuple(lay.strings[('joint_names', j)]
                                 for j in range(lay.counts[('joint_names',)]))
        self.n_points = lay.counts[('points',)]
        self.counts = [tuple(lay.counts[('points', p, f)]
                             for f in ('transforms', 'velocities', 'accelerations'))
                       for p in range(self.n_points)]
        self.error = None  # (field, value, reason, sample) of a structure error
        self.lo = self.up = 0
        self.valid_points = 0  # points before the first with bad counts
        self.count_err = None
        self.plan = None
        self.times = None
        try:
            self.lo, self.up = check_header(self.frame_id, self.joint_names, self.n_points,
                                            base_frame)
        except StateError as err:
            self.error = (err.field, err.value, err.reason, err.sample)
            return
        self.valid_points = self.n_points
        for p, (nt, nv, na) in enumerate(self.counts):
            e = count_error(p, nt, nv, na)
            if e is not None:
                self.valid_points = p
                self.count_err = (e.field, e.value, e.reason, e.sample)
                break

    def raise_error(self):
        f, v, r, s = self.error
        raise StateError(f, v, r, sample=s)


def _group_getter(n: int, lo: int, up: int, nv: int, na: int):
    """The 12 groups of a one-point layout from its ``n`` leaves (stamp sec and nanosec, 2
    transforms of 7, ``nv`` twists and ``na`` accelerations of 6) with ``_ZERO3`` appended
    (the zeros of absent twists or accelerations): one ``itemgetter`` of slices."""
    sl = []
    t0, t1 = 2 + 7 * lo, 2 + 7 * up
    sl += [slice(t0, t0 + 3), slice(t0 + 3, t0 + 7), slice(t1, t1 + 3), slice(t1 + 3, t1 + 7)]
    b = 16
    for k in (nv, na):
        if k:
            v0, v1 = b + 6 * lo, b + 6 * up
            sl += [slice(v0, v0 + 3), slice(v0 + 3, v0 + 6), slice(v1, v1 + 3),
                   slice(v1 + 3, v1 + 6)]
            b += 12
        else:
            sl += [slice(n, n + 3)] * 4
    return operator.itemgetter(*sl)


def _groups_from_arrays(T, V, A, lo: int, up: int) -> tuple:
    """The 12 groups of M rows from (M, 2, 7) transforms and (M, k, 6) twists and
    accelerations (k = 0: zeros)."""
    def cols(a, j, c0, c1):
        return tuple(a[:, j, c] for c in range(c0, c1))
    g = [cols(T, lo, 0, 3), cols(T, lo, 3, 7), cols(T, up, 0, 3), cols(T, up, 3, 7)]
    z = np.zeros(len(T))
    for arr in (V, A):
        if arr.shape[1]:
            g += [cols(arr, lo, 0, 3), cols(arr, lo, 3, 6), cols(arr, up, 0, 3),
                  cols(arr, up, 3, 6)]
        else:
            g += [(z, z, z)] * 4
    return tuple(g)


def _plan(st: _Structure) -> list:
    """How to read the checked points of a layout: per distinct ``(nt, nv, na)``, its point
    indices and the byte columns of their transforms, twists and accelerations (computed once
    per layout)."""
    if st.plan is None:
        lay = st.layout
        by_counts: dict = {}
        for p in range(st.valid_points):
            by_counts.setdefault(st.counts[p], []).append(p)
        plan = []
        for (nt, nv, na), plist in by_counts.items():
            tr, vel, acc = [], [], []
            for p in plist:
                t_, v_, a_ = _leaf_paths(p, nt, nv, na)
                tr += t_
                vel += v_
                acc += a_
            plan.append((np.array(plist), nv, na, lay.columns(tr), lay.columns(vel),
                         lay.columns(acc)))
        st.plan = plan
    return st.plan


def _f8(rows: np.ndarray, cols: np.ndarray, order: str) -> np.ndarray:
    out = np.ascontiguousarray(rows[:, cols]).view(order + 'f8')
    return out.astype('f8') if order == '>' else out


def _rows_errors(st: _Structure, rows: np.ndarray, h: float):
    """Per row of one layout: the first error (or None; points in order, each its counts
    then its values) and, per group of the plan, ``(point indices, T, V, A)``: the (n, k, 2, 7)
    transforms and (n, k, nv | na, 6) twists and accelerations of its k points."""
    n = len(rows)
    if st.error is not None:
        f, v, r, s = st.error
        return [StateError(f, v, r, sample=s) for _ in range(n)], {}
    order = st.layout.order
    first: list = [None] * n  # (point, error)
    points = []
    for plist, nv, na, tc, vc, ac in _plan(st):
        k = len(plist)
        T = _f8(rows, tc, order).reshape(n, k, 2, 7)
        V = _f8(rows, vc, order).reshape(n, k, nv, 6)
        A = _f8(rows, ac, order).reshape(n, k, na, 6)
        points.append((plist, T, V, A))
        errs = point_errors(np.tile(plist, n), st.lo, st.up, h, nv, na, _groups_from_arrays(
            T.reshape(n * k, 2, 7), V.reshape(n * k, nv, 6), A.reshape(n * k, na, 6),
            st.lo, st.up))
        for r, err in enumerate(errs):
            if err is not None:
                m, p = divmod(r, k)
                p = int(plist[p])
                if first[m] is None or p < first[m][0]:
                    first[m] = (p, err)
    errors = [e[1] if e is not None else None for e in first]
    if st.count_err is not None:
        f, v, r_, s = st.count_err
        for m in range(n):
            if errors[m] is None:
                errors[m] = StateError(f, v, r_, sample=s)
    return errors, points


def _state_of(points, lo: int, up: int, n_points: int, rows=slice(None)) -> PlatformState:
    """The platform states of every point (a message of n rows: point-major within a row,
    ``n_rows * n_points`` samples) from :func:`_rows_errors`' groups."""
    out = None
    for plist, T, V, A in points:
        T, V, A = T[rows], V[rows], A[rows]
        n = len(T)
        if out is None:
            out = [np.zeros((n, n_points, 3)), np.zeros((n, n_points, 3)),
                   np.zeros((n, n_points, 3)), np.zeros((n, n_points, 4)),
                   np.zeros((n, n_points, 3)), np.zeros((n, n_points, 3))]
        out[0][:, plist] = T[:, :, lo, 0:3]
        out[3][:, plist] = T[:, :, up, 3:7]
        if V.shape[2]:
            out[1][:, plist] = V[:, :, lo, 0:3]
            out[4][:, plist] = V[:, :, up, 3:6]
        if A.shape[2]:
            out[2][:, plist] = A[:, :, lo, 0:3]
            out[5][:, plist] = A[:, :, up, 3:6]
    return PlatformState(*(a.reshape(-1, a.shape[2]) for a in out))


def _first_point(points, lo: int, up: int, rows) -> PlatformState:
    """Point 0 of each row (a one-point state per message)."""
    for plist, T, V, A in points:
        if plist[0] == 0:
            one = [(plist[:1], T[:, :1], V[:, :1], A[:, :1])]
            return _state_of(one, lo, up, 1, rows)
    raise AssertionError('no point 0')  # pragma: no cover - point 0 is always checked


def _parse_error(err: cdr.CdrError, max_points: int | None) -> StateError:
    if isinstance(err, cdr.CountLimitError) and err.path == ('points',):
        return points_error(err.count, max_points)
    return StateError('setpoint', None, f'cannot deserialize: {err}')


# ---------------------------------------------------------------------------------------------
# One message (the node)

class Stamp(NamedTuple):
    """A header stamp (``builtin_interfaces/msg/Time``): ``sec``, ``nanosec``."""

    sec: int
    nanosec: int


@dataclass
class Setpoint:
    """A valid setpoint: ``stamp`` (:class:`Stamp`); ``sample`` (point 0, the arguments of
    :func:`~..dynamics.inverse_dynamics_one`) and its ``mode``; joint indices ``lo`` / ``up``;
    for several points ``state`` (all points, a :class:`PlatformState`) and ``times``
    (time_from_start of each point, (sec, nanosec) pairs), else None."""

    stamp: tuple
    sample: tuple
    mode: str
    lo: int
    up: int
    state: PlatformState | None = None
    times: list | None = None


class _Compiled:
    """A layout of one point compiled to two ``struct`` unpacks: its fixed bytes and its
    numeric leaves (stamp, the point's transforms, twists, accelerations)."""

    def __init__(self, st: _Structure):
        lay = st.layout
        self.structure = st
        fmt, at = '', 0
        for a, b in lay.fixed_runs():
            fmt += f'{a - at}x{b - a}s'
            at = b
        self.fixed = struct.Struct(fmt)
        self.expect = self.fixed.unpack_from(lay.template.tobytes())
        self.values = None
        if st.error is None and st.n_points == 1 and st.count_err is None:
            nt, nv, na = st.counts[0]
            tr, vel, acc = _leaf_paths(0, nt, nv, na)
            paths = [('header', 'stamp', 'sec'), ('header', 'stamp', 'nanosec')] + tr + vel + acc
            vfmt, at = lay.order, 0
            for p in paths:
                o, k = lay.leaves[p]
                vfmt += 'x' * (o - at) + cdr.STRUCT_CODE[k]
                at = o + cdr.SIZES[k]
            self.values = struct.Struct(vfmt)
            self.nv, self.na = nv, na
            self.mode = mode_of(nv, na)
            self.groups = _group_getter(len(paths), st.lo, st.up, nv, na)


class SetpointCodec:
    """Decode one serialized setpoint at a time (the node's path).

    ``decode(data, h)`` returns a :class:`Setpoint` or raises :class:`StateError`. A message
    whose layout was seen before (same size and fixed bytes; up to :attr:`MAX_LAYOUTS`
    kept) is read by two ``struct`` unpacks; any other is read by :func:`.cdr.walk` once,
    with ``max_points`` checked from the CDR length of ``points`` first.
    """

    MAX_LAYOUTS = 32
    MAX_CACHED_BYTES = 1 << 16
    """Layouts of larger messages are not kept (each keeps a copy of its message)."""

    def __init__(self, base_frame: str, max_points: int):
        self.base_frame = base_frame
        self.max_points = int(max_points)
        self._cache: dict[int, list[_Compiled]] = {}
        self._cached = 0

    def decode(self, data: bytes, h: float) -> Setpoint:
        c = None
        for cand in self._cache.get(len(data), ()):
            if cand.fixed.unpack_from(data) == cand.expect:
                c = cand
                break
        if c is None:
            c = self._learn(data)
        st = c.structure
        if st.n_points > self.max_points:
            raise points_error(st.n_points, self.max_points)
        if c.values is not None:
            vals = c.values.unpack_from(data)
            sample, mode = point_sample(0, st.lo, st.up, h, c.nv, c.na,
                                        c.groups(vals + _ZERO3))
            return Setpoint(Stamp(vals[0], vals[1]), sample, mode, st.lo, st.up)
        if st.error is not None:
            st.raise_error()
        return self._trajectory(st, np.frombuffer(data, dtype=np.uint8).reshape(1, -1), h)

    def _learn(self, data: bytes) -> _Compiled:
        try:
            lay = cdr.walk(data, setpoint_spec(), {('points',): self.max_points})
        except cdr.CdrError as err:
            raise _parse_error(err, self.max_points) from None
        c = _Compiled(_Structure(lay, self.base_frame))
        if len(data) > self.MAX_CACHED_BYTES:
            return c
        if self._cached >= self.MAX_LAYOUTS:
            self._cache.clear()
            self._cached = 0
        self._cache.setdefault(len(data), []).append(c)
        self._cached += 1
        return c

    def _trajectory(self, st: _Structure, rows: np.ndarray, h: float) -> Setpoint:
        errors, points = _rows_errors(st, rows, h)
        if errors[0] is not None:
            raise errors[0]
        lay = st.layout
        lo, up = st.lo, st.up
        state = _state_of(points, lo, up, st.n_points)
        sample = tuple(tuple(getattr(state, f)[0].tolist()) for f in PlatformState.FIELDS)
        nv, na = st.counts[0][1:]
        stamp = Stamp(int(cdr.gather(rows, lay, [('header', 'stamp', 'sec')], 'i4')[0, 0]),
                      int(cdr.gather(rows, lay, [('header', 'stamp', 'nanosec')], 'u4')[0, 0]))
        if st.times is None:
            st.times = (
                [('points', p, 'time_from_start', 'sec') for p in range(st.n_points)],
                [('points', p, 'time_from_start', 'nanosec') for p in range(st.n_points)])
        sec = cdr.gather(rows, lay, st.times[0], 'i4')[0].tolist()
        nsec = cdr.gather(rows, lay, st.times[1], 'u4')[0].tolist()
        times = list(zip(sec, nsec))
        return Setpoint(stamp, sample, mode_of(nv, na), lo, up, state, times)


# ---------------------------------------------------------------------------------------------
# Many messages (process)

@dataclass
class Decoded:
    """The valid setpoints of a batch: ``position`` (index in the batch, increasing),
    ``stamp_ns`` (header stamp) and ``state`` (point 0 of each)."""

    position: np.ndarray
    stamp_ns: np.ndarray
    state: PlatformState

    def __len__(self) -> int:
        return len(self.position)


def decode_batch(buf, offset: np.ndarray, size: np.ndarray, h: float, base_frame: str,
                 max_points: int) -> tuple[Decoded, list[tuple[int, StateError]]]:
    """Decode and check N serialized setpoints lying in ``buf`` at ``offset`` (``size``
    bytes each), e.g. one MCAP chunk's messages. Returns the valid ones (point 0 of each; a
    setpoint with several points is valid only if all are) and ``[(position, error)]`` of the
    others, in position order; the same checks and errors as :class:`SetpointCodec`."""
    offset = np.asarray(offset, dtype=np.int64)
    size = np.asarray(size, dtype=np.int64)
    rejected: list = []
    parts = []
    for sz, idx in cdr.split_by_size(size):
        rows = cdr.rows_of(buf, offset[idx], sz)
        groups, errors = cdr.group_layouts(rows, setpoint_spec(), {('points',): max_points})
        for r, err in errors.items():
            rejected.append((int(idx[r]), _parse_error(err, max_points)))
        for lay, mask in groups:
            st = _Structure(lay, base_frame)
            sub = rows[mask] if not mask.all() else rows
            where = idx[mask]
            errs, points = _rows_errors(st, sub, h)
            ok = np.array([e is None for e in errs], dtype=bool)
            rejected.extend((int(j), e) for j, e in zip(where, errs) if e is not None)
            if ok.any():
                parts.append((where[ok], cdr.stamp_ns(sub[ok], lay),
                              _first_point(points, st.lo, st.up, ok)))
    rejected.sort(key=lambda t: t[0])
    if not parts:
        e3, e4 = np.empty((0, 3)), np.empty((0, 4))
        return (Decoded(np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64),
                        PlatformState(e3, e3, e3, e4, e3, e3)), rejected)
    pos = np.concatenate([p[0] for p in parts])
    stamp = np.concatenate([p[1] for p in parts])
    fields = [np.concatenate([getattr(p[2], f) for p in parts]) for f in PlatformState.FIELDS]
    if len(parts) > 1:
        order = np.argsort(pos, kind='stable')
        pos, stamp, fields = pos[order], stamp[order], [f[order] for f in fields]
    return Decoded(pos, stamp, PlatformState(*fields)), rejected


# ---------------------------------------------------------------------------------------------
# Platform states -> setpoints (setpoint_publisher, benches, tests)

def setpoint_encoder(frame_id: str, joint_names=(LOWER_JOINT, UPPER_JOINT),
                     with_motion: bool = True) -> tuple[cdr.RowEncoder, dict]:
    """Encoder of one-point setpoints of one layout (``joint_names`` in that order, with
    velocities and accelerations unless ``with_motion`` is False); returns it and the leaf
    paths ``{'sec', 'nanosec', ('transforms' | 'velocities' | 'accelerations', name)}``."""
    k = len(joint_names)
    m = 1 if with_motion else 0
    enc = cdr.RowEncoder(setpoint_spec(), {
        'header': {'frame_id': frame_id}, 'joint_names': list(joint_names),
        'points': [{'transforms': [{'rotation': {'w': 1.0}}] * k, 'velocities': [{}] * (k * m),
                    'accelerations': [{}] * (k * m)}]})
    paths: dict = {'sec': (('header', 'stamp', 'sec'),),
                   'nanosec': (('header', 'stamp', 'nanosec'),)}
    tr, vel, acc = _leaf_paths(0, k, k * m, k * m)
    for j, name in enumerate(joint_names):
        paths[('transforms', name)] = tuple(tr[7 * j:7 * j + 7])
        if with_motion:
            paths[('velocities', name)] = tuple(vel[6 * j:6 * j + 6])
            paths[('accelerations', name)] = tuple(acc[6 * j:6 * j + 6])
    return enc, paths


def encode_setpoints(stamp_ns: np.ndarray, state: PlatformState, h: float, frame_id: str,
                     joint_names=(LOWER_JOINT, UPPER_JOINT), with_motion: bool = True
                     ) -> np.ndarray:
    """CDR rows (N, size) of one-point setpoints for N platform states (the inverse of
    :func:`decode_batch`): the lower platform at G, unrotated, the upper one at
    G + (0, 0, h); ``with_motion=False`` leaves velocities and accelerations empty."""
    enc, paths = setpoint_encoder(frame_id, joint_names, with_motion)
    n = len(stamp_ns)
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    G = np.asarray(state.position, dtype=float)
    zeros = np.zeros((n, 3))
    # roles by name; with other names (test messages), by position: the first is the lower
    lo, up = ((LOWER_JOINT, UPPER_JOINT) if set(joint_names) == {LOWER_JOINT, UPPER_JOINT}
              else tuple(joint_names[:2]))
    cols = {paths['sec']: ((stamp_ns // 1_000_000_000).reshape(-1, 1), '<i4'),
            paths['nanosec']: ((stamp_ns % 1_000_000_000).reshape(-1, 1), '<u4'),
            paths[('transforms', lo)]: (np.hstack([G, zeros, np.ones((n, 1))]), '<f8'),
            paths[('transforms', up)]: (np.hstack([G + [0.0, 0.0, h], state.quaternion]),
                                        '<f8')}
    if with_motion:
        cols.update({
            paths[('velocities', lo)]: (np.hstack([state.velocity, zeros]), '<f8'),
            paths[('velocities', up)]: (np.hstack([state.velocity, state.angular_velocity]),
                                        '<f8'),
            paths[('accelerations', lo)]: (np.hstack([state.acceleration, zeros]), '<f8'),
            paths[('accelerations', up)]: (
                np.hstack([state.acceleration, state.angular_acceleration]), '<f8')})
    return enc.encode(cols, n)
