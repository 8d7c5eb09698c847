"""What the six actuators cannot do: stroke, speed and force limits and the singularity margin.

Limits come from the ``limits.*`` parameters (expanded per leg in the model: see
:class:`model.RobotModel`). Each sample gets one status: ``ok`` or the first limit it breaks,
checked in the order stroke (``stroke_min``, ``stroke_max``), ``max_speed``, ``max_force``,
``min_singular_value``, legs A..F within each. The cylinder's own stroke (a piston leaving
its cylinder) is not a limit but the edge of the workspace: the dynamics refuse such poses
with :class:`errors.WorkspaceError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .dynamics import DynamicsResult, SampleResult
from .model import LEG_NAMES, RobotModel

LIMIT_NAMES: tuple[str, ...] = ('ok', 'stroke_min', 'stroke_max', 'max_speed', 'max_force',
                                'min_singular_value')
"""Status codes: index into this tuple (0 is ok)."""

OK, STROKE_MIN, STROKE_MAX, MAX_SPEED, MAX_FORCE, MIN_SINGULAR_VALUE = range(6)


class LimitViolation(NamedTuple):
    """One broken limit: its name (``limits.<name>``), the leg ('A'..'F', or '' for the
    singularity margin), the value and the bound it breaks (SI units)."""

    limit: str
    leg: str
    value: float
    bound: float

    def describe(self) -> str:
        """One phrase, e.g. ``limits.max_force exceeded by leg A: |f| = 120 N > 100 N``."""
        what = {'stroke_min': ('lambda', '<', 'm'), 'stroke_max': ('lambda', '>', 'm'),
                'max_speed': ('|v|', '>', 'm/s'), 'max_force': ('|f|', '>', 'N'),
                'min_singular_value': ('sigma_min', '<', '')}[self.limit]
        who = f' by leg {self.leg}' if self.leg else ''
        unit = f' {what[2]}' if what[2] else ''
        return (f'limits.{self.limit} exceeded{who}: {what[0]} = {self.value:.6g}{unit} '
                f'{what[1]} {self.bound:.6g}{unit}')


@dataclass(frozen=True)
class LimitStatus:
    """Per-sample statuses for N samples: ``code`` (N,) int8 (index into
    :data:`LIMIT_NAMES`), ``leg`` (N,) int8 (0..5, or -1), ``value`` (N,) and ``bound``
    (N,) (NaN where ok)."""

    code: np.ndarray
    leg: np.ndarray
    value: np.ndarray
    bound: np.ndarray

    def violation(self, i: int) -> LimitViolation | None:
        """Sample ``i``'s violation, or None."""
        c = int(self.code[i])
        if c == OK:
            return None
        leg = int(self.leg[i])
        return LimitViolation(LIMIT_NAMES[c], LEG_NAMES[leg] if leg >= 0 else '',
                              float(self.value[i]), float(self.bound[i]))

    @property
    def ok(self) -> np.ndarray:
        """(N,) bool: no limit broken."""
        return self.code == OK


def has_limits(model: RobotModel) -> bool:
    """True when any limit is enabled."""
    return bool(np.isfinite(model.stroke_limits).any() or np.isfinite(model.speed_limits).any()
                or np.isfinite(model.force_limits).any() or model.min_singular_value_limit > 0)


def check_limits(model: RobotModel, result: DynamicsResult) -> LimitStatus:
    """Statuses of N samples of :func:`dynamics.inverse_dynamics` output."""
    n = result.force.shape[0]
    code = np.zeros(n, dtype=np.int8)
    leg = np.full(n, -1, dtype=np.int8)
    value = np.full(n, np.nan)
    bound = np.full(n, np.nan)
    smin = model.min_singular_value_limit
    checks = (
        (STROKE_MIN, result.displacement, model.stroke_limits[:, 0], np.less),
        (STROKE_MAX, result.displacement, model.stroke_limits[:, 1], np.greater),
        (MAX_SPEED, np.abs(result.velocity), model.speed_limits, np.greater),
        (MAX_FORCE, np.abs(result.force), model.force_limits, np.greater),
    )
    # later checks first, so that the first limit in the documented order wins
    if smin > 0:
        bad = result.min_singular_value < smin
        code[bad] = MIN_SINGULAR_VALUE
        value[bad] = result.min_singular_value[bad]
        bound[bad] = smin
        leg[bad] = -1
    for c, values, bounds, op in reversed(checks):
        if not np.isfinite(bounds).any():
            continue
        broken = op(values, bounds)
        bad = broken.any(axis=1)
        if not bad.any():
            continue
        first = np.argmax(broken, axis=1)
        rows = np.nonzero(bad)[0]
        code[rows] = c
        leg[rows] = first[rows]
        value[rows] = values[rows, first[rows]]
        bound[rows] = bounds[first[rows]]
    return LimitStatus(code, leg, value, bound)


def check_limits_one(model: RobotModel, sample: SampleResult) -> LimitViolation | None:
    """The first limit one sample of :func:`dynamics.inverse_dynamics_one` breaks, or None."""
    stroke = model.stroke_limits
    for k in range(6):
        lam = sample.displacement[k]
        if lam < stroke[k, 0]:
            return LimitViolation('stroke_min', LEG_NAMES[k], lam, float(stroke[k, 0]))
    for k in range(6):
        lam = sample.displacement[k]
        if lam > stroke[k, 1]:
            return LimitViolation('stroke_max', LEG_NAMES[k], lam, float(stroke[k, 1]))
    for k in range(6):
        v = abs(sample.velocity[k])
        if v > model.speed_limits[k]:
            return LimitViolation('max_speed', LEG_NAMES[k], v, float(model.speed_limits[k]))
    for k in range(6):
        f = abs(sample.force[k])
        if f > model.force_limits[k]:
            return LimitViolation('max_force', LEG_NAMES[k], f, float(model.force_limits[k]))
    if sample.min_singular_value < model.min_singular_value_limit:
        return LimitViolation('min_singular_value', '', sample.min_singular_value,
                              model.min_singular_value_limit)
    return None


def clamp_forces(model: RobotModel, force):
    """Forces clipped to +-limits.max_force per leg (unchanged where no force limit is set).
    Works on a 6-sequence or an (N, 6) array; returns the same kind (tuple or array)."""
    if isinstance(force, np.ndarray):
        lim = model.force_limits
        return np.clip(force, -lim, lim)
    lim = model.force_limits
    return tuple(max(-lim[k], min(lim[k], force[k])) if math.isfinite(lim[k]) else force[k]
                 for k in range(6))
