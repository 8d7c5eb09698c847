"""Test helpers on rclpy message objects: setpoints built field by field, and the reference
"deserialize, then check" path (values read from the rclpy message objects, then the
codec's one validator), to compare the codec's byte reader against."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Transform, Twist  # noqa: F401 - re-exported for the tests
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from hybrid_robot_dynamics.codec.encoder import (LimitError, OutputError,  # noqa: F401
                                                 check_result, check_six_finite,
                                                 clamped_batch, clamped_result)
from hybrid_robot_dynamics.codec.setpoint import (check_header, count_error,  # noqa: F401
                                                  joint_indices, message_error, point_sample)
from hybrid_robot_dynamics.dynamics import PlatformState
from hybrid_robot_dynamics.interface import (ACTUATOR_NAMES, LOWER_JOINT,  # noqa: F401
                                             UPPER_JOINT)

_ZERO3 = (0.0, 0.0, 0.0)


def _vec(msg, v):
    msg.x, msg.y, msg.z = float(v[0]), float(v[1]), float(v[2])
    return msg


def setpoint_point(position, velocity, acceleration, quaternion, angular_velocity,
                   angular_acceleration, h: float, *, dynamic: bool = True,
                   time_from_start: Duration | None = None) -> MultiDOFJointTrajectoryPoint:
    """One setpoint point (joint order lower_platform, upper_platform) from one sample;
    ``dynamic=False`` leaves velocities and accelerations empty (quasi-static)."""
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


def setpoint_message(points, frame_id: str, stamp=None) -> MultiDOFJointTrajectory:
    """A setpoint with joint_names (lower_platform, upper_platform) and the given points."""
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.joint_names = [LOWER_JOINT, UPPER_JOINT]
    msg.points = list(points)
    return msg


def state_points(state: PlatformState, h: float, *, dynamic: bool = True,
                 times: Sequence[float] | None = None) -> list:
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


def _groups(point, lo, up):
    tr, vel, acc = point.transforms, point.velocities, point.accelerations

    def t(x):
        return ((x.translation.x, x.translation.y, x.translation.z),
                (x.rotation.x, x.rotation.y, x.rotation.z, x.rotation.w))

    def w(x):
        return (x.linear.x, x.linear.y, x.linear.z), (x.angular.x, x.angular.y, x.angular.z)

    g = [*t(tr[lo]), *t(tr[up])]
    for arr in (vel, acc):
        g += [*w(arr[lo]), *w(arr[up])] if len(arr) else [_ZERO3] * 4
    return tuple(g)


def setpoint_sample(msg, base_frame: str, h: float):
    """The reference path on a deserialized message, ``points[0]`` only (plus the header):
    ``(sample, mode, lo, up)`` or the codec's StateError."""
    lo, up = check_header(msg.header.frame_id, list(msg.joint_names), len(msg.points),
                          base_frame)
    p = msg.points[0]
    nv, na = len(p.velocities), len(p.accelerations)
    err = count_error(0, len(p.transforms), nv, na)
    if err is not None:
        raise err
    sample, mode = point_sample(0, lo, up, h, nv, na, _groups(p, lo, up))
    return sample, mode, lo, up


def setpoint_state(msg, base_frame: str, h: float, max_points: int | None = None):
    """The reference path on every point: ``(PlatformState, mode of point 0, lo, up)`` or
    the first StateError (points in order; per point its counts, then its values)."""
    from hybrid_robot_dynamics.codec.setpoint import points_error
    if max_points is not None and len(msg.points) > max_points:
        raise points_error(len(msg.points), max_points)
    lo, up = check_header(msg.header.frame_id, list(msg.joint_names), len(msg.points),
                          base_frame)
    rows, mode = [], None
    for i, p in enumerate(msg.points):
        nv, na = len(p.velocities), len(p.accelerations)
        err = count_error(i, len(p.transforms), nv, na)
        if err is not None:
            raise err
        sample, m = point_sample(i, lo, up, h, nv, na, _groups(p, lo, up))
        rows.append(sample)
        mode = mode or m
    cols = [np.array([r[k] for r in rows], dtype=float) for k in range(6)]
    return PlatformState(*cols), mode, lo, up
