"""The output encoder: CDR bytes of the inverse-dynamics outputs, one sample at a time (the
node publishes them with ``publisher.publish(bytes)``) or N at a time (``process`` writes
them as MCAP message records). No rclpy.

Messages (topics and types in :mod:`..interface`), little-endian XCDR1 with zero padding,
byte for byte what rclpy serializes (padding aside, which rclpy leaves as found):

* ``actuator_forces`` / ``actuator_powers``: ``std_msgs/msg/Float64MultiArray``, empty
  layout, six values A..F (N, W);
* ``actuator_states``: ``sensor_msgs/msg/JointState``, frame ``base_frame``, names
  ``actuator_A..F``, position lambda (m), velocity v (m/s), effort f (N);
* ``lock_torque``: ``geometry_msgs/msg/WrenchStamped``, frame ``base_frame``,
  ``wrench.torque.z`` = tau_lock (N m, the moment about +z the translation lock exerts on
  the lower platform), every other component 0;
* ``actuator_trajectory``: ``trajectory_msgs/msg/JointTrajectory``, frame ``base_frame``,
  one point per setpoint point: positions lambda, velocities v, effort f,
  ``time_from_start`` of the setpoint's point.

Also here: what may be published (:func:`check_result`, :func:`check_batch`: six finite
values) and the clamped results of ``limits.on_violation: clamp``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from ..dynamics import DynamicsResult, SampleResult
from ..errors import HybridRobotError
from ..interface import (ACTUATOR_FORCES, ACTUATOR_NAMES, ACTUATOR_STATES, ACTUATOR_TRAJECTORY,
                         LOCK_TORQUE)
from . import cdr

_ISFINITE = math.isfinite


class OutputError(HybridRobotError):
    """A computed output is not six finite values; nothing is published."""


class LimitError(HybridRobotError):
    """A sample breaks an actuator limit or the singularity margin (``limits.*``) and
    ``limits.on_violation`` is ``reject``: ``field`` is ``limits.<name>``, ``value`` the
    offending value, ``reason`` the violation's ``describe()`` text, ``leg`` the leg ('A'..'F',
    None for the singularity margin)."""

    def __init__(self, violation, sample: int | None = None):
        super().__init__(f'limits.{violation.limit}', violation.value, violation.describe(),
                         sample=sample, leg=violation.leg or None)
        self.violation = violation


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


def batch_finite(result: DynamicsResult) -> np.ndarray:
    """Per sample of a batch result: whether every output is finite (N,) bool."""
    ok = np.isfinite(result.lock_torque).copy()
    for name in ('displacement', 'velocity', 'force', 'power'):
        ok &= np.isfinite(getattr(result, name)).all(axis=1)
    return ok


def check_batch(result: DynamicsResult) -> None:
    """Check a batch result: shapes (N, 6) and every value finite."""
    for name in ('displacement', 'velocity', 'force', 'power'):
        a = getattr(result, name)
        if a.ndim != 2 or a.shape[1] != 6 or not np.isfinite(a).all():
            raise OutputError(f'{ACTUATOR_TRAJECTORY.name}.{name}', a.shape,
                              'output is not (N, 6) finite values; not published')
    if not np.isfinite(result.lock_torque).all():
        raise OutputError(LOCK_TORQUE.name, result.lock_torque.shape,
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


# ---------------------------------------------------------------------------------------------

_SIX = tuple(range(6))


class OutputEncoder:
    """CDR bytes of the node's outputs with frame id ``base_frame`` (see the module
    docstring). One sample: :meth:`array`, :meth:`joint_state`, :meth:`lock_torque`,
    :meth:`trajectory` return ``bytes``. N samples: :meth:`arrays`, :meth:`joint_states`,
    :meth:`lock_torques` return (N, size) uint8 rows."""

    def __init__(self, base_frame: str, actuator_names: Sequence[str] = ACTUATOR_NAMES):
        self.base_frame = base_frame
        self.names = tuple(actuator_names)
        self._trajectories: dict = {}
        k = len(self.names)
        self.array_enc = cdr.RowEncoder(cdr.spec(ACTUATOR_FORCES.type), {'data': [0.0] * k})
        self.state_enc = cdr.RowEncoder(cdr.spec(ACTUATOR_STATES.type), {
            'header': {'frame_id': base_frame}, 'name': list(self.names),
            'position': [0.0] * k, 'velocity': [0.0] * k, 'effort': [0.0] * k})
        self.lock_enc = cdr.RowEncoder(cdr.spec(LOCK_TORQUE.type),
                                       {'header': {'frame_id': base_frame}})
        self.data_paths = tuple(('data', i) for i in range(k))
        self.stamp_paths = (('header', 'stamp', 'sec'), ('header', 'stamp', 'nanosec'))
        self.state_paths = {f: tuple((f, i) for i in range(k))
                            for f in ('position', 'velocity', 'effort')}
        self.torque_z = (('wrench', 'torque', 'z'),)
        (self._array_at, self._array_pack, _, _), = self.array_enc.packer(self.data_paths)
        (self._state_at, self._state_pack, _, _), = self.state_enc.packer(self.stamp_paths)
        self._state_runs = [r[:2] for r in self.state_enc.packer(
            self.state_paths['position'] + self.state_paths['velocity']
            + self.state_paths['effort'])]
        (self._lock_stamp_at, self._lock_stamp, _, _), = self.lock_enc.packer(self.stamp_paths)
        (self._lock_tau_at, self._lock_tau, _, _), = self.lock_enc.packer(self.torque_z)

    # -- one sample ----------------------------------------------------------------------------

    def array(self, values: Sequence[float]) -> bytes:
        """A Float64MultiArray of the six ``values`` (forces or powers)."""
        buf = bytearray(self.array_enc.data)
        self._array_pack.pack_into(buf, self._array_at, *values)
        return bytes(buf)

    def joint_state(self, sec: int, nanosec: int, result: SampleResult) -> bytes:
        """The JointState of one result, stamped ``sec``.``nanosec``."""
        buf = bytearray(self.state_enc.data)
        self._state_pack.pack_into(buf, self._state_at, sec, nanosec)
        (a, pa), (b, pb), (c, pc) = self._state_runs
        pa.pack_into(buf, a, *result.displacement)
        pb.pack_into(buf, b, *result.velocity)
        pc.pack_into(buf, c, *result.force)
        return bytes(buf)

    def lock_torque(self, sec: int, nanosec: int, tau: float) -> bytes:
        """The WrenchStamped carrying tau_lock, stamped ``sec``.``nanosec``."""
        buf = bytearray(self.lock_enc.data)
        self._lock_stamp.pack_into(buf, self._lock_stamp_at, sec, nanosec)
        self._lock_tau.pack_into(buf, self._lock_tau_at, tau)
        return bytes(buf)

    def _trajectory_encoder(self, n: int):
        got = self._trajectories.get(n)
        if got is not None:
            return got
        if len(self._trajectories) >= 8:
            self._trajectories.clear()
        k = len(self.names)
        point = {'positions': [0.0] * k, 'velocities': [0.0] * k, 'effort': [0.0] * k}
        enc = cdr.RowEncoder(cdr.spec(ACTUATOR_TRAJECTORY.type), {
            'header': {'frame_id': self.base_frame}, 'joint_names': list(self.names),
            'points': [point] * n})
        paths = {f: tuple(('points', p, f, i) for p in range(n) for i in range(k))
                 for f in ('positions', 'velocities', 'effort')}
        paths['sec'] = tuple(('points', p, 'time_from_start', 'sec') for p in range(n))
        paths['nanosec'] = tuple(('points', p, 'time_from_start', 'nanosec')
                                 for p in range(n))
        self._trajectories[n] = enc, paths
        return enc, paths

    def trajectory(self, sec: int, nanosec: int, result: DynamicsResult,
                   times: Sequence[tuple[int, int]]) -> bytes:
        """A JointTrajectory with one point per sample of ``result`` (positions lambda,
        velocities v, effort f), ``time_from_start`` from ``times`` ((sec, nanosec) pairs)."""
        n = len(times)
        enc, paths = self._trajectory_encoder(n)
        t = np.asarray(times, dtype=np.int64).reshape(n, 2)
        row = enc.encode({
            self.stamp_paths[:1]: (np.array([[sec]]), '<i4'),
            self.stamp_paths[1:]: (np.array([[nanosec]]), '<u4'),
            paths['positions']: (result.displacement.reshape(1, -1), '<f8'),
            paths['velocities']: (result.velocity.reshape(1, -1), '<f8'),
            paths['effort']: (result.force.reshape(1, -1), '<f8'),
            paths['sec']: (t[:, 0].reshape(1, -1), '<i4'),
            paths['nanosec']: (t[:, 1].reshape(1, -1), '<u4')}, 1)
        return row.tobytes()

    # -- N samples -----------------------------------------------------------------------------

    @staticmethod
    def _stamp_cols(paths, stamp_ns: np.ndarray) -> dict:
        stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
        return {paths[:1]: ((stamp_ns // 1_000_000_000).reshape(-1, 1), '<i4'),
                paths[1:]: ((stamp_ns % 1_000_000_000).reshape(-1, 1), '<u4')}

    def arrays(self, values: np.ndarray) -> np.ndarray:
        """Float64MultiArray rows of N six-vectors (N, 6)."""
        return self.array_enc.encode({self.data_paths: (values, '<f8')}, len(values))

    def joint_states(self, stamp_ns: np.ndarray, displacement: np.ndarray,
                     velocity: np.ndarray, force: np.ndarray) -> np.ndarray:
        """JointState rows of N samples, stamped ``stamp_ns`` (int64 ns)."""
        cols = self._stamp_cols(self.stamp_paths, stamp_ns)
        cols[self.state_paths['position']] = (displacement, '<f8')
        cols[self.state_paths['velocity']] = (velocity, '<f8')
        cols[self.state_paths['effort']] = (force, '<f8')
        return self.state_enc.encode(cols, len(stamp_ns))

    def lock_torques(self, stamp_ns: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """WrenchStamped rows of N lock moments, stamped ``stamp_ns`` (int64 ns)."""
        cols = self._stamp_cols(self.stamp_paths, stamp_ns)
        cols[self.torque_z] = (np.asarray(tau, dtype=float).reshape(-1, 1), '<f8')
        return self.lock_enc.encode(cols, len(stamp_ns))
