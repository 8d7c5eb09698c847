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

from .dynamics import DynamicsResult, FirstFailures, SampleResult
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
    return bool(model.limit_bounds) or model.min_singular_value_limit > 0


_CODES = {name: code for code, name in enumerate(LIMIT_NAMES)}


def _check(model: RobotModel, check, lam, vel, force, smin) -> None:
    """Every enabled limit in the documented order, on one sample (floats, each quantity a
    6-sequence) or on N (each quantity 6 rows (N,)). ``check(bad, code, leg, value, bound)``
    records the first broken limit of each sample and returns True when nothing more can be
    recorded."""
    for kind, k, bound in model.limit_bounds:
        if kind == 'stroke_min':
            value = lam[k]
            bad = value < bound
        elif kind == 'stroke_max':
            value = lam[k]
            bad = value > bound
        else:
            value = abs(vel[k] if kind == 'max_speed' else force[k])
            bad = value > bound
        if check(bad, _CODES[kind], k, value, bound):
            return
    margin = model.min_singular_value_limit
    if margin > 0:
        check(smin < margin, MIN_SINGULAR_VALUE, -1, smin, margin)


class _FirstOne:
    """One sample's check: keeps the first broken limit."""

    __slots__ = ('hit',)

    def __init__(self):
        self.hit = None

    def __call__(self, bad, code, leg, value, bound):
        if bad:
            self.hit = LimitViolation(LIMIT_NAMES[code], LEG_NAMES[leg] if leg >= 0 else '',
                                      float(value), float(bound))
            return True
        return False


def check_limits(model: RobotModel, result: DynamicsResult) -> LimitStatus:
    """Statuses of N samples of :func:`dynamics.inverse_dynamics` output (the checks of
    :func:`check_limits_one`, sample by sample)."""
    checks = FirstFailures(result.force.shape[0])
    _check(model, checks, result.displacement.T, result.velocity.T, result.force.T,
           result.min_singular_value)
    return LimitStatus(checks.code, checks.index, checks.value, checks.bound)


def check_limits_one(model: RobotModel, sample: SampleResult) -> LimitViolation | None:
    """The first limit one sample of :func:`dynamics.inverse_dynamics_one` breaks, or None."""
    if not model.limit_bounds and not model.min_singular_value_limit > 0:
        return None
    check = _FirstOne()
    _check(model, check, sample.displacement, sample.velocity, sample.force,
           sample.min_singular_value)
    return check.hit


def clamp_forces(model: RobotModel, force):
    """Forces clipped to +-limits.max_force per leg (unchanged where no force limit is set).
    Works on a 6-sequence or an (N, 6) array; returns the same kind (tuple or array)."""
    if isinstance(force, np.ndarray):
        lim = model.force_limits
        return np.clip(force, -lim, lim)
    lim = model.force_limits
    return tuple(max(-lim[k], min(lim[k], force[k])) if math.isfinite(lim[k]) else force[k]
                 for k in range(6))
