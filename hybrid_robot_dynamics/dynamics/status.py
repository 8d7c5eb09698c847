"""The status machinery of the inverse dynamics: the checks, their thresholds and their errors.

This module owns what a sample can fail and how a failure is reported (doc/model.md,
"Inverse dynamics"): the status codes in the order the kernel checks them
(:data:`STATUS_NAMES`), the thresholds (:data:`QUATERNION_NORM_TOL`,
:data:`MIN_SINGULAR_VALUE`), the two ways a check is recorded (the one-sample path stops at
the first failure, :func:`fail_first`; a batch keeps every sample's first failure,
:class:`FirstFailures`, also used by :mod:`..limits`) and the one
:class:`~hybrid_robot_dynamics.errors.HybridRobotError` each failure becomes
(:func:`status_error`, :class:`DynamicsStatus`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import HybridRobotError, SingularConfigurationError, StateError, WorkspaceError
from ..kinematics import VERTICAL_TOL
from ..model import LEG_NAMES, RobotModel

QUATERNION_NORM_TOL = 1e-6
"""A quaternion whose norm differs from 1 by more than this is rejected (never renormalised);
within it, the quaternion is divided by its norm to remove round-off."""

MIN_SINGULAR_VALUE = 1e-6
"""Poses whose normalised twist Jacobian has a smallest singular value below this are
singular (:class:`SingularConfigurationError`)."""

STATE_FIELDS = ('position', 'velocity', 'acceleration', 'quaternion', 'angular_velocity',
                'angular_acceleration')
"""The fields of a platform state, in the order they are checked."""

OK = 0
NOT_FINITE = 1
"""A state field has a NaN or inf (``index``: the field, in :data:`STATE_FIELDS`)."""
NOT_UNIT_QUATERNION = 2
"""The quaternion's norm is off by more than :data:`QUATERNION_NORM_TOL` (``value``: the norm)."""
STROKE = 3
"""A piston leaves its cylinder (``index``: the leg 0..5, ``value``: lambda)."""
VERTICAL = 4
"""A leg is vertical (``index``: the leg, ``value``: |z x u|)."""
SINGULAR = 5
"""The pose is singular (``index``: 0 legs A-C, 1 legs D-F; ``value``: sigma_min)."""
OVERFLOW = 6
"""The outputs are not finite (velocities or accelerations too large)."""

STATUS_NAMES: tuple[str, ...] = ('ok', 'not_finite', 'not_unit_quaternion', 'stroke',
                                 'vertical', 'singular', 'overflow')
"""Names of the status codes (index = code). A sample gets the first of these it fails, in
this order: the state (fields in order), then legs A..F (stroke, then vertical, per leg), then
the singularity, then the outputs."""


class Failed(Exception):
    """One sample failed a check (the one-sample path; turned into a HybridRobotError)."""

    def __init__(self, code, index, value):
        super().__init__()
        self.code = code
        self.index = index
        self.value = value


def fail_first(bad, code, index, value):
    """The one-sample path's check: the first failed check ends the sample."""
    if bad:
        raise Failed(code, index, value)


class FirstFailures:
    """A batch's checks (the dynamics' here, the limits' in :mod:`..limits`): called as
    ``check(bad, code, index, value[, bound])`` with ``bad`` (N,) for each check in order,
    each sample keeps the first check it fails: ``code`` (N,) int8 (0 where none),
    ``index``, ``value`` and ``bound`` (-1 / NaN where none)."""

    def __init__(self, n: int):
        self.code = np.zeros(n, dtype=np.int8)
        self.index = np.full(n, -1, dtype=np.int8)
        self.value = np.full(n, np.nan)
        self.bound = np.full(n, np.nan)

    def __call__(self, bad, code, index, value, bound=math.nan):
        if not bad.any():
            return False
        new = bad & (self.code == 0)
        self.code[new] = code
        self.index[new] = np.broadcast_to(index, new.shape)[new]
        self.value[new] = np.broadcast_to(value, new.shape)[new]
        self.bound[new] = np.broadcast_to(bound, new.shape)[new]
        return False


def status_error(model: RobotModel, code: int, index: int, value: float, sample: int,
                 fields) -> HybridRobotError:
    """The :class:`HybridRobotError` of a failed check. ``fields``: the sample's six state
    fields as given (before the quaternion is normalised)."""
    leg = None if not 0 <= index < 6 else LEG_NAMES[index]
    if code == NOT_FINITE:
        return StateError(STATE_FIELDS[index], list(fields[index]), 'not finite',
                          sample=sample)
    if code == NOT_UNIT_QUATERNION:
        return StateError('quaternion', list(fields[3]),
                          f'not a unit quaternion (norm {value:.9g})', sample=sample)
    field_name = 'position' if index < 3 else 'quaternion'
    if code == STROKE:
        return WorkspaceError(field_name, value,
                              f'actuator displacement lambda = {value:.6g} m outside the stroke '
                              f'[{model.stroke_min:.6g}, {model.stroke_max:.6g}] m: the piston '
                              'leaves its cylinder', sample=sample, leg=leg)
    if code == VERTICAL:
        return WorkspaceError(field_name, value, 'leg axis is vertical (|z x u| below '
                              f'{VERTICAL_TOL:g}): the U joint\'s second axis is undefined',
                              sample=sample, leg=leg)
    if code == SINGULAR:
        lower = index == 0
        return SingularConfigurationError(
            'position' if lower else 'quaternion', value,
            f'singular pose: the normalised actuator Jacobian of legs '
            f'{"A, B, C" if lower else "D, E, F"} has smallest singular value {value:.3g} '
            f'(< {MIN_SINGULAR_VALUE:g})', sample=sample, leg='ABC' if lower else 'DEF')
    return StateError('state', None, 'the velocities or accelerations are so large that the '
                      'forces overflow to inf/NaN', sample=sample)


@dataclass(frozen=True)
class DynamicsStatus:
    """Per-sample statuses of :func:`~hybrid_robot_dynamics.dynamics.inverse_dynamics_status`
    for N samples.

    ``code`` (N,) int8: 0 for ok, else the first check the sample fails (index into
    :data:`STATUS_NAMES`); ``index`` (N,) int8: the state field, the leg (0..5) or the block
    (0 legs A-C, 1 legs D-F) the check names, -1 where ok; ``value`` (N,): the value it
    judged (NaN where ok or meaningless). :meth:`error` gives the same
    :class:`HybridRobotError` the one-sample path raises for that sample, with the batch's
    sample index.
    """

    code: np.ndarray
    index: np.ndarray
    value: np.ndarray
    model: RobotModel = field(repr=False)
    fields: tuple = field(repr=False)

    @property
    def ok(self) -> np.ndarray:
        """(N,) bool: the sample's outputs are valid."""
        return self.code == OK

    def error(self, i: int) -> HybridRobotError | None:
        """Sample ``i``'s error, or None if it is ok."""
        c = int(self.code[i])
        if c == OK:
            return None
        return status_error(self.model, c, int(self.index[i]), float(self.value[i]), int(i),
                            tuple(a[i].tolist() for a in self.fields))

    def first_error(self) -> HybridRobotError | None:
        """The error of the first bad sample, or None."""
        bad = np.flatnonzero(self.code != OK)
        return self.error(int(bad[0])) if bad.size else None

    def errors(self) -> list[tuple[int, HybridRobotError]]:
        """``[(i, error)]`` of every bad sample, in sample order."""
        return [(int(i), self.error(int(i))) for i in np.flatnonzero(self.code != OK)]
