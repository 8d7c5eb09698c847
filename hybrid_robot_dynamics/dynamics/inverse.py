"""The inverse dynamics' two drivers: one sample on Python floats, a batch on numpy rows.

Both run the one assembly of :mod:`.kernel` (doc/model.md, "Inverse dynamics"). The
one-sample path (:func:`inverse_dynamics_one`, the node's) raises the first failed check as a
:class:`~hybrid_robot_dynamics.errors.HybridRobotError`; the batch gives every sample a status
(:func:`inverse_dynamics_status`) whose error for a bad sample is that same error, or raises
the first one (:func:`inverse_dynamics`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..errors import StateError
from ..model import RobotModel
from . import kernel
from .state import DynamicsResult, PlatformState, SampleResult
from .status import OK, DynamicsStatus, Failed, FirstFailures, fail_first, status_error

BATCH_CHUNK = 4096
"""Samples processed per pass of the batch kernel (keeps temporaries in cache)."""


def inverse_dynamics_one(model: RobotModel, position: Sequence[float],
                         velocity: Sequence[float], acceleration: Sequence[float],
                         quaternion: Sequence[float], angular_velocity: Sequence[float],
                         angular_acceleration: Sequence[float]) -> SampleResult:
    """Inverse dynamics of one sample. Arguments as in :class:`PlatformState` without the
    sample axis (3-sequences; the quaternion (x, y, z, w)). Equal to
    :func:`inverse_dynamics` on the same sample to round-off (the same assembly).

    Raises :class:`StateError`, :class:`WorkspaceError` or
    :class:`SingularConfigurationError` (sample index 0) naming the field and the leg: the
    error :meth:`DynamicsStatus.error` gives for this sample in a batch.
    """
    try:  # unpacking checks each field's length, float() each value's type
        Gx, Gy, Gz = position
        vGx, vGy, vGz = velocity
        aGx, aGy, aGz = acceleration
        qx, qy, qz, qw = quaternion
        wx, wy, wz = angular_velocity
        ex, ey, ez = angular_acceleration
        state = (float(Gx), float(Gy), float(Gz), float(vGx), float(vGy), float(vGz),
                 float(aGx), float(aGy), float(aGz), float(qx), float(qy), float(qz),
                 float(qw), float(wx), float(wy), float(wz), float(ex), float(ey), float(ez))
    except (TypeError, ValueError):
        _raise_shape_error_one((position, velocity, acceleration, quaternion,
                                angular_velocity, angular_acceleration))
        raise  # pragma: no cover - _raise_shape_error_one always raises
    try:
        return SampleResult._make(kernel.assemble(kernel.FLOAT, kernel.constants(model),
                                                  fail_first, state))
    except Failed as failed:
        code, index, value = failed.code, failed.index, failed.value
    # raised outside the handler: the error keeps no reference to the failed pass
    raise status_error(model, code, index, value, 0,
                       (state[0:3], state[3:6], state[6:9], state[9:13], state[13:16],
                        state[16:19]))


def _raise_shape_error_one(values):
    for name, v in zip(PlatformState.FIELDS, values):
        want = 4 if name == 'quaternion' else 3
        try:
            ok = len(v) == want and all(isinstance(float(c), float) for c in v)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise StateError(name, v, f'expected {want} numbers', sample=0)
    raise StateError('state', values, 'malformed state', sample=0)


def _state_arrays(state: PlatformState) -> tuple[np.ndarray, ...]:
    """The six fields as float arrays of shapes (N, 3) / (N, 4); :class:`StateError` naming
    the field for a non-numeric field, a wrong shape or a sample count unlike position's."""
    arrays = []
    n = None
    for name in PlatformState.FIELDS:
        want = 4 if name == 'quaternion' else 3
        try:
            a = np.asarray(getattr(state, name), dtype=float)
        except (TypeError, ValueError) as err:
            raise StateError(name, getattr(state, name), 'not numeric') from err
        if a.ndim != 2 or a.shape[1] != want:
            raise StateError(name, a.shape, f'expected shape (N, {want})')
        if n is None:
            n = a.shape[0]
        elif a.shape[0] != n:
            raise StateError(name, a.shape, f'expected {n} samples like position')
        arrays.append(a)
    return tuple(arrays)


def inverse_dynamics_status(model: RobotModel, state: PlatformState
                            ) -> tuple[DynamicsResult, DynamicsStatus]:
    """Inverse dynamics of N samples with a status per sample instead of an exception.

    Every sample goes through the same assembly as :func:`inverse_dynamics_one`; a sample
    that fails a check (a NaN, a non-unit quaternion, a pose outside the workspace, a
    singular pose, outputs that overflow) gets its status, its outputs are NaN, and the other
    samples are unaffected. Only a malformed state as a whole (a field of the wrong shape or
    sample count) raises :class:`StateError`.
    """
    return _batch(model, state, stop_at_error=False)


def _batch(model: RobotModel, state: PlatformState, stop_at_error: bool
           ) -> tuple[DynamicsResult, DynamicsStatus]:
    """The batch path; with ``stop_at_error`` it stops after the first chunk with a bad
    sample (the outputs and statuses after that chunk are then unset)."""
    arrays = _state_arrays(state)
    kc = kernel.constants(model)
    n = arrays[0].shape[0]
    out = [np.empty((n, 6)) for _ in range(4)] + [np.empty(n), np.empty(n), np.empty(n)]
    checks = FirstFailures(n)
    with np.errstate(all='ignore'):  # failed samples are reported by status, not warnings
        for start in range(0, n, BATCH_CHUNK):
            stop = min(n, start + BATCH_CHUNK)
            rows = tuple(r for a in arrays for r in np.ascontiguousarray(a[start:stop].T))
            chunk = FirstFailures(stop - start)
            lam, vel, force, power, smin, cond, tau = kernel.assemble(kernel.ARRAY, kc, chunk,
                                                                      rows)
            for o, cols in zip(out, (lam, vel, force, power)):
                block = o[start:stop]
                for j in range(6):
                    block[:, j] = cols[j]
            out[4][start:stop] = smin
            out[5][start:stop] = cond
            out[6][start:stop] = tau
            checks.code[start:stop] = chunk.code
            checks.index[start:stop] = chunk.index
            checks.value[start:stop] = chunk.value
            if stop_at_error and chunk.code.any():
                break
    bad = checks.code != OK
    if bad.any():
        for o in out:
            o[bad] = np.nan
    return DynamicsResult(*out), DynamicsStatus(checks.code, checks.index, checks.value,
                                                model, arrays)


def inverse_dynamics(model: RobotModel, state: PlatformState) -> DynamicsResult:
    """Inverse dynamics of N samples (see :mod:`.kernel` for the method).

    Raises, for the first bad sample, the error :func:`inverse_dynamics_one` raises for it
    (with its index in the batch): :class:`StateError` for malformed input,
    :class:`WorkspaceError` for a pose outside the workspace (naming the sample and leg), and
    :class:`SingularConfigurationError` for a singular pose. It stops at the first chunk of
    :data:`BATCH_CHUNK` samples that holds a bad one; :func:`inverse_dynamics_status` goes on
    and gives every sample's status.
    """
    result, status = _batch(model, state, stop_at_error=True)
    err = status.first_error()
    if err is not None:
        raise err
    return result


def static_forces(model: RobotModel, position, quaternion) -> np.ndarray:
    """Actuator forces (N, 6), N, holding the robot at rest at the given poses against
    gravity: position (N, 3) G, quaternion (N, 4) (x, y, z, w)."""
    return inverse_dynamics(model, PlatformState.at_rest(position, quaternion)).force
