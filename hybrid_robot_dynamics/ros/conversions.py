"""Pure conversions between ROS messages and the library's platform states and results.

No node, no rclpy runtime: functions take and return message objects, tuples and arrays, and
raise the library's exceptions (:class:`~hybrid_robot_dynamics.errors.StateError` and the
library's own :class:`~hybrid_robot_dynamics.errors.WorkspaceError` /
:class:`~hybrid_robot_dynamics.errors.SingularConfigurationError`) with ``field`` set to the
*message path* of the offending value, e.g. ``points[0].transforms[1].rotation``.

Setpoint layout (``trajectory_msgs/msg/MultiDOFJointTrajectory``, base frame, SI units):

* ``header.frame_id`` must equal the node's ``base_frame`` parameter;
* ``joint_names`` holds exactly ``lower_platform`` and ``upper_platform``, in any order; the
  i-th entry of ``transforms``, ``velocities`` and ``accelerations`` belongs to the i-th name;
* ``lower_platform``: transform translation G, rotation identity; twist linear G_dot, angular 0;
  acceleration linear G_ddot, angular 0;
* ``upper_platform``: translation H = G + (0, 0, h), rotation q_base_upper (x, y, z, w); twist
  linear G_dot (H moves with G), angular omega; acceleration linear G_ddot, angular eps
  (all in the base frame, doc/model.md);
* empty ``velocities`` / ``accelerations`` mean zero (quasi-static feedforward).

Outputs: six values in the actuator order A..F (:data:`ACTUATOR_NAMES`).
"""

from __future__ import annotations

import dataclasses
import math
import struct
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Transform, Twist, WrenchStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import (JointTrajectory, JointTrajectoryPoint,
                                 MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint)

from ..dynamics import QUATERNION_NORM_TOL, DynamicsResult, PlatformState, SampleResult
from ..errors import HybridRobotError, StateError
from ..model import LEG_NAMES

LOWER_JOINT = 'lower_platform'
UPPER_JOINT = 'upper_platform'
ACTUATOR_NAMES: tuple[str, ...] = tuple(f'actuator_{leg}' for leg in LEG_NAMES)
"""JointState / JointTrajectory names, order A..F."""

TRANSLATION_TOL_M = 1e-6
"""The upper platform's translation must be the lower platform's + (0, 0, h) within this (m)."""
ROTATION_TOL = 1e-6
"""The lower platform's rotation must be the identity: |x|, |y|, |z| of its quaternion at most
this (about 2e-6 rad)."""
MATCH_TOL = 1e-6
"""The upper platform's linear velocity / acceleration must equal the lower platform's within
``MATCH_TOL * (1 + |lower|)`` per component (m/s, m/s^2); the lower platform's angular
velocity / acceleration must be zero within ``MATCH_TOL`` per component (rad/s, rad/s^2)."""

MODES = ('dynamic', 'quasi_static', 'no_velocities', 'no_accelerations')
"""Feedforward mode of a setpoint: both velocities and accelerations given; neither (zero);
only accelerations; only velocities."""

_ZERO3 = (0.0, 0.0, 0.0)
_ISFINITE = math.isfinite


class OutputError(HybridRobotError):
    """A computed output is not six finite values; the node publishes nothing."""


class LimitError(HybridRobotError):
    """A sample breaks an actuator limit or the singularity margin (``limits.*``) and
    ``limits.on_violation`` is ``reject``: ``field`` is ``limits.<name>``, ``value`` the
    offending value, ``reason`` the violation's ``describe()`` text, ``leg`` the leg ('A'..'F',
    None for the singularity margin)."""

    def __init__(self, violation, sample: int | None = None):
        super().__init__(f'limits.{violation.limit}', violation.value, violation.describe(),
                         sample=sample, leg=violation.leg or None)
        self.violation = violation


Sample = tuple  # (position, velocity, acceleration, quaternion, angular_velocity, angular_acc.)


# ---------------------------------------------------------------------------------------------
# Setpoint -> library state

def joint_indices(joint_names: Sequence[str]) -> tuple[int, int]:
    """Indices of ``lower_platform`` and ``upper_platform`` in ``joint_names``.

    Raises :class:`StateError` (field ``joint_names``) for a missing, unknown or repeated joint.
    """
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


def point_sample(point: MultiDOFJointTrajectoryPoint, i: int, lo: int, up: int,
                 h: float) -> tuple[Sample, str]:
    """Validate point ``i`` of a setpoint and return its platform state and mode.

    ``lo``/``up``: indices of the lower/upper platform (:func:`joint_indices`); ``h``: the
    model's module height (m). Returns ``((G, G_dot, G_ddot, q_base_upper, omega, eps),
    mode)`` as tuples of floats (the arguments of
    :func:`~hybrid_robot_dynamics.dynamics.inverse_dynamics_one`) and one of :data:`MODES`.
    Raises :class:`StateError` whose ``field`` is the message path of the bad value.
    """
    tr = point.transforms
    vel = point.velocities
    acc = point.accelerations
    if len(tr) != 2:
        raise StateError(f'points[{i}].transforms', len(tr),
                         'expected 2 transforms, one per joint_names entry', sample=i)
    nv = len(vel)
    na = len(acc)
    if nv != 2 and nv != 0:
        raise StateError(f'points[{i}].velocities', nv,
                         'expected 2 twists (one per joint_names entry) or none', sample=i)
    if na != 2 and na != 0:
        raise StateError(f'points[{i}].accelerations', na,
                         'expected 2 accelerations (one per joint_names entry) or none',
                         sample=i)
    t = tr[lo]
    v = t.translation
    G = (v.x, v.y, v.z)
    v = t.rotation
    ql = (v.x, v.y, v.z, v.w)
    t = tr[up]
    v = t.translation
    Hp = (v.x, v.y, v.z)
    v = t.rotation
    qu = (v.x, v.y, v.z, v.w)
    if nv:
        t = vel[lo]
        v = t.linear
        vG = (v.x, v.y, v.z)
        v = t.angular
        wl = (v.x, v.y, v.z)
        t = vel[up]
        v = t.linear
        vH = (v.x, v.y, v.z)
        v = t.angular
        om = (v.x, v.y, v.z)
    else:
        vG = wl = vH = om = _ZERO3
    if na:
        t = acc[lo]
        v = t.linear
        aG = (v.x, v.y, v.z)
        v = t.angular
        el = (v.x, v.y, v.z)
        t = acc[up]
        v = t.linear
        aH = (v.x, v.y, v.z)
        v = t.angular
        ep = (v.x, v.y, v.z)
    else:
        aG = el = aH = ep = _ZERO3
    return values_sample(i, lo, up, h, nv, na, G, ql, Hp, qu, vG, wl, vH, om, aG, el, aH, ep)


def values_sample(i: int, lo: int, up: int, h: float, nv: int, na: int, G, ql, Hp, qu, vG, wl,
                  vH, om, aG, el, aH, ep) -> tuple[Sample, str]:
    """The checks of :func:`point_sample` on the values of point ``i``, already taken out of
    the message: translations and rotations of the lower / upper platform, their twists
    (linear, angular) and accelerations; ``nv`` / ``na`` the numbers of twists and
    accelerations (2, or 0: all zero)."""
    groups = (G, ql, Hp, qu, vG, wl, vH, om, aG, el, aH, ep)
    if not _ISFINITE(sum(G + ql + Hp + qu + vG + wl + vH + om + aG + el + aH + ep)):
        _raise_nonfinite(groups, i, lo, up)
    # lower platform: unit quaternion, identity rotation
    n = math.sqrt(ql[0] * ql[0] + ql[1] * ql[1] + ql[2] * ql[2] + ql[3] * ql[3])
    if abs(n - 1.0) > QUATERNION_NORM_TOL:
        raise StateError(f'points[{i}].transforms[{lo}].rotation', list(ql),
                         f'not a unit quaternion (norm {n:.9g}, tolerance '
                         f'{QUATERNION_NORM_TOL:g})', sample=i)
    if abs(ql[0]) > ROTATION_TOL or abs(ql[1]) > ROTATION_TOL or abs(ql[2]) > ROTATION_TOL:
        raise StateError(f'points[{i}].transforms[{lo}].rotation', list(ql),
                         'the lower platform only translates: its rotation must be the '
                         'identity (0, 0, 0, 1)', sample=i)
    n = math.sqrt(qu[0] * qu[0] + qu[1] * qu[1] + qu[2] * qu[2] + qu[3] * qu[3])
    if abs(n - 1.0) > QUATERNION_NORM_TOL:
        raise StateError(f'points[{i}].transforms[{up}].rotation', list(qu),
                         f'not a unit quaternion (norm {n:.9g}, tolerance '
                         f'{QUATERNION_NORM_TOL:g})', sample=i)
    dx = Hp[0] - G[0]
    dy = Hp[1] - G[1]
    dz = Hp[2] - G[2] - h
    if math.sqrt(dx * dx + dy * dy + dz * dz) > TRANSLATION_TOL_M:
        raise StateError(f'points[{i}].transforms[{up}].translation', list(Hp),
                         f'the upper platform must be at the lower platform\'s translation + '
                         f'(0, 0, h) = ({G[0]:.9g}, {G[1]:.9g}, {G[2] + h:.9g}) within '
                         f'{TRANSLATION_TOL_M:g} m', sample=i)
    if nv:
        _check_same(vH, vG, f'points[{i}].velocities[{up}].linear', 'linear velocity', i)
        _check_zero(wl, f'points[{i}].velocities[{lo}].angular', 'angular velocity', i)
    if na:
        _check_same(aH, aG, f'points[{i}].accelerations[{up}].linear', 'linear acceleration',
                    i)
        _check_zero(el, f'points[{i}].accelerations[{lo}].angular', 'angular acceleration',
                    i)
    if nv:
        mode = 'dynamic' if na else 'no_accelerations'
    else:
        mode = 'no_velocities' if na else 'quasi_static'
    return (G, vG, aG, qu, om, ep), mode


_GROUP_PATHS = (
    ('transforms', 'lo', 'translation'), ('transforms', 'lo', 'rotation'),
    ('transforms', 'up', 'translation'), ('transforms', 'up', 'rotation'),
    ('velocities', 'lo', 'linear'), ('velocities', 'lo', 'angular'),
    ('velocities', 'up', 'linear'), ('velocities', 'up', 'angular'),
    ('accelerations', 'lo', 'linear'), ('accelerations', 'lo', 'angular'),
    ('accelerations', 'up', 'linear'), ('accelerations', 'up', 'angular'),
)


def _raise_nonfinite(groups, i, lo, up):
    """Raise for the first non-finite group (the fast sum may also overflow on finite input:
    then nothing is raised)."""
    for (array, which, part), vals in zip(_GROUP_PATHS, groups):
        if not all(_ISFINITE(x) for x in vals):
            j = lo if which == 'lo' else up
            raise StateError(f'points[{i}].{array}[{j}].{part}', list(vals), 'not finite',
                             sample=i)


def _check_same(upper, lower, path, what, i):
    for a, b in zip(upper, lower):
        if abs(a - b) > MATCH_TOL * (1.0 + abs(b)):
            raise StateError(path, list(upper), f'the upper platform\'s {what} must equal the '
                             f'lower platform\'s {list(lower)} (H moves with G)', sample=i)


def _check_zero(vals, path, what, i):
    if abs(vals[0]) > MATCH_TOL or abs(vals[1]) > MATCH_TOL or abs(vals[2]) > MATCH_TOL:
        raise StateError(path, list(vals), f'the lower platform does not rotate: its {what} '
                         f'must be zero (tolerance {MATCH_TOL:g})', sample=i)


def check_header(msg: MultiDOFJointTrajectory, base_frame: str) -> tuple[int, int]:
    """Check frame id, joint names and that there is a point; return (lo, up) indices."""
    frame = msg.header.frame_id
    if frame != base_frame:
        raise StateError('header.frame_id', frame,
                         f'expected {base_frame!r} (the node\'s base_frame parameter)')
    lo, up = joint_indices(msg.joint_names)
    if not msg.points:
        raise StateError('points', [], 'no trajectory points')
    return lo, up


_STAMP = struct.Struct('<iI').unpack_from
_U32 = struct.Struct('<I').unpack_from
_TRANSFORMS = struct.Struct('<14d').unpack_from  # two Transforms: translation xyz, rotation xyzw
_TWISTS = struct.Struct('<12d').unpack_from      # two Twists: linear xyz, angular xyz
_CDR_LE = b'\x00\x01\x00\x00'


def _cdr_string(data: bytes, pos: int) -> tuple[str, int]:
    pos += (4 - pos) % 4  # align 4 (CDR offsets count from after the 4-byte header)
    n = _U32(data, pos)[0]
    return data[pos + 4:pos + 3 + n].decode(), pos + 4 + n


def raw_setpoint_sample(data: bytes, base_frame: str, h: float):
    """:func:`setpoint_sample` straight from the serialized (CDR, little-endian) setpoint, for
    the usual layout: one point with 2 transforms and 0 or 2 twists and accelerations, the
    right frame id. Returns ``(sample, mode, lo, up, (sec, nanosec))``, raises exactly what
    :func:`setpoint_sample` raises for the same message (the same checks run on the same
    values), or returns None for any other layout: then deserialize the message and call
    :func:`setpoint_sample`, which reports what is wrong with it. About 10 us against the
    ~60 us of rclpy's deserialization of this type."""
    try:
        if data[:4] != _CDR_LE:
            return None
        stamp = _STAMP(data, 4)
        frame, pos = _cdr_string(data, 12)
        if frame != base_frame:
            return None
        pos += (4 - pos) % 4
        n = _U32(data, pos)[0]
        pos += 4
        names = []
        for _ in range(n):
            name, pos = _cdr_string(data, pos)
            names.append(name)
        lo, up = joint_indices(names)
        pos += (4 - pos) % 4
        if _U32(data, pos)[0] != 1:  # one point
            return None
        if _U32(data, pos + 4)[0] != 2:  # two transforms (pos + 4 is 4-aligned)
            return None
        pos += 8
        pos += (4 - pos) % 8  # align 8
        tr = _TRANSFORMS(data, pos)
        pos += 112
        nv = _U32(data, pos)[0]
        pos += 4
        if nv == 2:
            pos += (4 - pos) % 8
            vel = _TWISTS(data, pos)
            pos += 96
        elif nv != 0:
            return None
        pos += (4 - pos) % 4
        na = _U32(data, pos)[0]
        pos += 4
        if na == 2:
            pos += (4 - pos) % 8
            acc = _TWISTS(data, pos)
        elif na != 0:
            return None
    except (struct.error, UnicodeDecodeError):
        return None
    a, b = 7 * lo, 7 * up
    G, ql, Hp, qu = tr[a:a + 3], tr[a + 3:a + 7], tr[b:b + 3], tr[b + 3:b + 7]
    if nv:
        a, b = 6 * lo, 6 * up
        vG, wl, vH, om = vel[a:a + 3], vel[a + 3:a + 6], vel[b:b + 3], vel[b + 3:b + 6]
    else:
        vG = wl = vH = om = _ZERO3
    if na:
        a, b = 6 * lo, 6 * up
        aG, el, aH, ep = acc[a:a + 3], acc[a + 3:a + 6], acc[b:b + 3], acc[b + 3:b + 6]
    else:
        aG = el = aH = ep = _ZERO3
    sample, mode = values_sample(0, lo, up, h, nv, na, G, ql, Hp, qu, vG, wl, vH, om, aG, el,
                                 aH, ep)
    return sample, mode, lo, up, stamp


def setpoint_sample(msg: MultiDOFJointTrajectory, base_frame: str, h: float
                    ) -> tuple[Sample, str, int, int]:
    """Validate a setpoint's header and ``points[0]``; return ``(sample, mode, lo, up)``
    (see :func:`point_sample`)."""
    lo, up = check_header(msg, base_frame)
    sample, mode = point_sample(msg.points[0], 0, lo, up, h)
    return sample, mode, lo, up


def setpoint_state(msg: MultiDOFJointTrajectory, base_frame: str, h: float
                   ) -> tuple[PlatformState, str, int, int]:
    """Validate every point of a setpoint and return them as one :class:`PlatformState`
    (N = number of points), the mode of ``points[0]`` and (lo, up)."""
    lo, up = check_header(msg, base_frame)
    rows = []
    mode = None
    for i, point in enumerate(msg.points):
        sample, m = point_sample(point, i, lo, up, h)
        rows.append(sample)
        if mode is None:
            mode = m
    cols = [np.array([r[k] for r in rows], dtype=float) for k in range(6)]
    return PlatformState(*cols), mode, lo, up


_LIB_FIELD_PATHS = {
    'position': ('transforms', 'lo', 'translation'),
    'velocity': ('velocities', 'lo', 'linear'),
    'acceleration': ('accelerations', 'lo', 'linear'),
    'quaternion': ('transforms', 'up', 'rotation'),
    'angular_velocity': ('velocities', 'up', 'angular'),
    'angular_acceleration': ('accelerations', 'up', 'angular'),
}


def message_error(err: HybridRobotError, lo: int, up: int) -> HybridRobotError:
    """The library error ``err`` (field a :class:`PlatformState` field, ``sample`` the point
    index) re-made with ``field`` the message path, e.g. ``position`` of sample 2 ->
    ``points[2].transforms[0].translation``. Same class, value, reason and leg."""
    path = _LIB_FIELD_PATHS.get(err.field)
    if path is None or err.field.startswith('points'):
        return err
    i = err.sample or 0
    array, which, part = path
    field = f'points[{i}].{array}[{lo if which == "lo" else up}].{part}'
    new = type(err)(field, err.value, err.reason, sample=i, leg=err.leg)
    new.__cause__ = err
    return new


# ---------------------------------------------------------------------------------------------
# Library result -> outputs

def check_six_finite(values: Sequence[float], what: str) -> None:
    """Raise :class:`OutputError` unless ``values`` are exactly six finite numbers."""
    if len(values) != 6 or not all(_ISFINITE(x) for x in values):
        raise OutputError(what, list(values), 'output is not six finite values; not published')


def check_result(result: SampleResult) -> None:
    """Check every output vector of a single-sample result (:func:`check_six_finite`)."""
    f, p, x, v = result.force, result.power, result.displacement, result.velocity
    if (len(f) == len(p) == len(x) == len(v) == 6
            and _ISFINITE(sum(f) + sum(p) + sum(x) + sum(v) + result.lock_torque)):
        return  # the usual case, in one test: a sum is finite only if every term is
    check_six_finite(result.force, 'actuator_forces')
    check_six_finite(result.power, 'actuator_powers')
    check_six_finite(result.displacement, 'actuator_states.position')
    check_six_finite(result.velocity, 'actuator_states.velocity')
    if not _ISFINITE(result.lock_torque):
        raise OutputError('lock_torque', result.lock_torque, 'output is not finite; not '
                          'published')


def check_batch(result: DynamicsResult) -> None:
    """Check a batch result: shapes (N, 6) and every value finite."""
    for name in ('displacement', 'velocity', 'force', 'power'):
        a = getattr(result, name)
        if a.ndim != 2 or a.shape[1] != 6 or not np.isfinite(a).all():
            raise OutputError(f'actuator_trajectory.{name}', a.shape,
                              'output is not (N, 6) finite values; not published')
    if not np.isfinite(result.lock_torque).all():
        raise OutputError('lock_torque', result.lock_torque.shape,
                          'output is not finite; not published')


def clamped_result(result: SampleResult, force) -> SampleResult:
    """``result`` with the forces ``force`` (e.g. clamped to ``limits.max_force``) and the
    powers ``force * velocity`` that go with them; everything else unchanged."""
    force = tuple(float(f) for f in force)
    return result._replace(force=force, power=tuple(
        f * v for f, v in zip(force, result.velocity)))


def clamped_batch(result: DynamicsResult, force: np.ndarray) -> DynamicsResult:
    """Batch version of :func:`clamped_result`."""
    return dataclasses.replace(result, force=force, power=force * result.velocity)


def fill_lock_torque(msg: WrenchStamped, stamp, frame_id: str,
                     lock_torque: float) -> WrenchStamped:
    """Fill (in place) the ``lock_torque`` message: ``wrench.torque.z`` = tau_lock (N m, the
    moment about +z the translation lock exerts on the lower platform), every other
    component 0, ``header.stamp`` = ``stamp``, ``header.frame_id`` = ``frame_id``."""
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.wrench.torque.z = lock_torque
    return msg


def fill_joint_state(msg: JointState, stamp, frame_id: str, result: SampleResult) -> JointState:
    """Fill (in place) a JointState with names actuator_A..F, position lambda (m), velocity v
    (m/s), effort f (N); ``header.stamp`` = ``stamp``."""
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    if len(msg.name) != 6:
        msg.name = list(ACTUATOR_NAMES)
    msg.position = result.displacement
    msg.velocity = result.velocity
    msg.effort = result.force
    return msg


def actuator_trajectory(header, result: DynamicsResult,
                        times: Sequence[Duration]) -> JointTrajectory:
    """A JointTrajectory with one point per sample of ``result``: positions lambda,
    velocities v, effort f (order A..F), ``time_from_start`` copied from ``times``."""
    out = JointTrajectory()
    out.header = header
    out.joint_names = list(ACTUATOR_NAMES)
    lam = result.displacement.tolist()
    vel = result.velocity.tolist()
    force = result.force.tolist()
    points = []
    for k, t in enumerate(times):
        p = JointTrajectoryPoint()
        p.positions = lam[k]
        p.velocities = vel[k]
        p.effort = force[k]
        p.time_from_start = Duration(sec=t.sec, nanosec=t.nanosec)
        points.append(p)
    out.points = points
    return out


# ---------------------------------------------------------------------------------------------
# Library state -> setpoint (setpoint_publisher, tests, bench)

def _vec(msg, v):
    msg.x, msg.y, msg.z = float(v[0]), float(v[1]), float(v[2])
    return msg


def setpoint_point(position, velocity, acceleration, quaternion, angular_velocity,
                   angular_acceleration, h: float, *, dynamic: bool = True,
                   time_from_start: Duration | None = None) -> MultiDOFJointTrajectoryPoint:
    """One setpoint point (joint order lower_platform, upper_platform) from one sample of a
    :class:`PlatformState` (3-sequences, quaternion (x, y, z, w)); ``dynamic=False`` leaves
    velocities and accelerations empty (quasi-static)."""
    lower = Transform()
    _vec(lower.translation, position)
    lower.rotation.w = 1.0
    upper = Transform()
    _vec(upper.translation, (position[0], position[1], position[2] + h))
    q = upper.rotation
    q.x, q.y, q.z, q.w = (float(c) for c in quaternion)
    point = MultiDOFJointTrajectoryPoint()
    point.transforms = [lower, upper]
    if dynamic:
        tl, tu, al, au = Twist(), Twist(), Twist(), Twist()
        _vec(tl.linear, velocity)
        _vec(tu.linear, velocity)
        _vec(tu.angular, angular_velocity)
        _vec(al.linear, acceleration)
        _vec(au.linear, acceleration)
        _vec(au.angular, angular_acceleration)
        point.velocities = [tl, tu]
        point.accelerations = [al, au]
    if time_from_start is not None:
        point.time_from_start = time_from_start
    return point


def setpoint_message(points: Sequence[MultiDOFJointTrajectoryPoint], frame_id: str,
                     stamp=None) -> MultiDOFJointTrajectory:
    """A setpoint with joint_names (lower_platform, upper_platform) and the given points."""
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.joint_names = [LOWER_JOINT, UPPER_JOINT]
    msg.points = list(points)
    return msg


def state_points(state: PlatformState, h: float, *, dynamic: bool = True,
                 times: Sequence[float] | None = None) -> list[MultiDOFJointTrajectoryPoint]:
    """Setpoint points for every sample of ``state`` (``times`` in s -> time_from_start)."""
    out = []
    arrays = [np.asarray(getattr(state, f), dtype=float).tolist() for f in PlatformState.FIELDS]
    for k in range(len(state)):
        tfs = None
        if times is not None:
            ns = int(round(float(times[k]) * 1e9))
            tfs = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        out.append(setpoint_point(*(a[k] for a in arrays), h, dynamic=dynamic,
                                  time_from_start=tfs))
    return out
