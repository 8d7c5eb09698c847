"""The inverse-dynamics regressor and the base (identifiable) parameters.

This module owns f = Y theta (doc/model.md, "The inertial parameters and the regressor"):

* :func:`inverse_dynamics_regressor` gives Y (N, 6, p) and the lock row (N, p) such that the
  forces are ``Y @ parameter_vector(model)`` and tau_lock the lock row's product, for every
  model (both readings of the leg inertias, both lower first-axis variants). The forces are
  linear and homogeneous in theta (:mod:`.inertial`), so column i of Y is the kernel's own
  assembly (:mod:`.kernel`) evaluated with the basis vector e_i as the inertial parameters:
  the same code as the forces, exact to round-off, no differencing.
* :func:`base_parameters` finds what a stacked (optionally weighted) regressor can identify:
  QR with column pivoting on the column-normalised regressor gives the rank, the independent
  columns and the combinations theta_base = theta_independent + K theta_dependent, reported
  by name; parameters without any effect are listed apart.

numpy only.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import NamedTuple

import numpy as np

from ..errors import HybridRobotError, StateError
from ..model import RobotModel
from . import kernel
from .inertial import N_PARAMETERS, PARAMETER_NAMES
from .inverse import BATCH_CHUNK, _state_arrays
from .state import PlatformState
from .status import FirstFailures, status_error


class Regressor(NamedTuple):
    """The regressor of N samples. ``force`` (N, 6, p): f = force @ theta, N, order A..F;
    ``names`` (p,): theta's entries (:data:`.inertial.PARAMETER_NAMES`); ``lock_torque``
    (N, p): tau_lock = lock_torque @ theta, N m (zero with tangential first axes)."""

    force: np.ndarray
    names: tuple
    lock_torque: np.ndarray


def _no_check(bad, code, index, value, bound=math.nan):
    return False


def inverse_dynamics_regressor(model: RobotModel, state: PlatformState) -> Regressor:
    """The regressor Y of the N samples of ``state`` for the geometry, gravity and inertia
    reading of ``model`` (its inertial values do not enter Y).

    ``Regressor.force @ parameter_vector(model)`` equals ``inverse_dynamics(model,
    state).force`` to round-off, and likewise for every other theta under the same reading:
    the columns are the kernel's forces for the basis vectors of theta. A bad sample (a NaN,
    a non-unit quaternion, a pose outside the workspace, a singular pose) raises the error
    :func:`~hybrid_robot_dynamics.dynamics.inverse_dynamics` raises for it.
    """
    arrays = _state_arrays(state)
    n = arrays[0].shape[0]
    base = kernel.constants(model)
    basis = [kernel.with_parameters(base, model, e) for e in np.eye(N_PARAMETERS)]
    Y = np.empty((n, 6, N_PARAMETERS))
    Y_lock = np.empty((n, N_PARAMETERS))
    with np.errstate(all='ignore'):
        for start in range(0, n, BATCH_CHUNK):
            stop = min(n, start + BATCH_CHUNK)
            rows = tuple(r for a in arrays for r in np.ascontiguousarray(a[start:stop].T))
            checks = FirstFailures(stop - start)
            for i, kc in enumerate(basis):
                _, _, force, _, _, _, tau = kernel.assemble(kernel.ARRAY, kc,
                                                            checks if i == 0 else _no_check,
                                                            rows)
                if i == 0 and checks.code.any():
                    raise _first_error(model, checks, start, arrays)
                for j in range(6):
                    Y[start:stop, j, i] = force[j]
                Y_lock[start:stop, i] = tau
    return Regressor(Y, PARAMETER_NAMES, Y_lock)


def _first_error(model, checks, start, arrays) -> HybridRobotError:
    i = int(np.flatnonzero(checks.code)[0])
    return status_error(model, int(checks.code[i]), int(checks.index[i]),
                        float(checks.value[i]), start + i,
                        tuple(a[start + i].tolist() for a in arrays))


# ---------------------------------------------------------------------------------------------
# Base parameters.

class BaseParameters(NamedTuple):
    """What a regressor can identify (:func:`base_parameters`).

    ``rank``; ``independent`` (rank,) and ``dependent`` indices into theta; ``K`` (rank,
    len(dependent)): theta_base = theta[independent] + K @ theta[dependent];
    ``unidentifiable``: indices of the parameters without any effect on the forces;
    ``names`` (rank,): each base parameter written out, e.g.
    ``"inertia.cross_mass + (inertia.lower_platform_mass + inertia.upper_platform_mass)/3"``;
    ``condition``: the condition number of the base regressor with weighted rows and unit
    columns; ``condition_unscaled``: the same without the column scaling; ``column_scale``
    (p,): the norms of the weighted columns (0 for an unidentifiable one).
    """

    rank: int
    independent: tuple
    dependent: tuple
    K: np.ndarray
    unidentifiable: tuple
    names: tuple
    condition: float
    condition_unscaled: float
    column_scale: np.ndarray

    def matrix(self) -> np.ndarray:
        """(rank, p): theta_base = matrix @ theta."""
        M = np.zeros((self.rank, self.column_scale.size))
        M[np.arange(self.rank), list(self.independent)] = 1.0
        if self.dependent:
            M[:, list(self.dependent)] = self.K
        return M

    def base(self, theta) -> np.ndarray:
        """theta_base (rank,) of a theta (p,)."""
        return self.matrix() @ np.asarray(theta, dtype=float)

    def base_regressor(self, Y) -> np.ndarray:
        """The columns of Y (..., p) that multiply theta_base: f = Y_base @ theta_base."""
        return np.asarray(Y)[..., list(self.independent)]


def base_parameters(Y, names=PARAMETER_NAMES, weights=None, tol: float | None = None
                    ) -> BaseParameters:
    """The base parameters of a stacked regressor ``Y`` (N, 6, p) or (M, p).

    ``weights``: per actuator (6,) (for Y (N, 6, p)) or per row, multiplying the rows (e.g.
    1 / the actuators' noise levels). The columns are scaled to unit norm, so the result does
    not depend on the parameters' units; a column of norm at most 1e-12 of the largest has no
    effect (``unidentifiable``). Column-pivoted QR (largest remaining column first, ties
    within 1e-9 going to the parameter listed first) gives the rank: the number of pivots
    above ``tol`` (default max(M, p) times the machine epsilon) of the first. Coefficients of K
    below 1e-8 in unit-column terms are round-off and set to 0.
    """
    A = _weighted(Y, weights)
    m, p = A.shape
    if len(names) != p:
        raise HybridRobotError('names', len(names), f'expected {p} names for {p} columns')
    scale = np.sqrt(np.einsum('ij,ij->j', A, A))
    live = np.flatnonzero(scale > 1e-12 * scale.max()) if scale.max() > 0 else np.array([], int)
    R = np.linalg.qr(A[:, live] / scale[live], mode='r')
    R, perm = _pivoted_qr(R)
    tol = max(m, p) * np.finfo(float).eps if tol is None else tol
    diag = np.abs(np.diag(R))
    rank = int((diag > tol * diag[0]).sum()) if diag.size else 0
    K_unit = (np.linalg.solve(R[:rank, :rank], R[:rank, rank:]) if rank < perm.size
              else np.zeros((rank, 0)))
    K_unit[np.abs(K_unit) < 1e-8] = 0.0
    s = np.linalg.svd(R[:rank, :rank], compute_uv=False)
    s_raw = np.linalg.svd(R[:rank, :rank] * scale[live[perm[:rank]]][None, :],
                          compute_uv=False)
    # the parameters in theta's order: independent ones (rows), dependent ones (columns)
    rows, cols = np.argsort(live[perm[:rank]]), np.argsort(live[perm[rank:]])
    ind, dep = live[perm[:rank]][rows], live[perm[rank:]][cols]
    K = K_unit[rows][:, cols] * scale[dep][None, :] / scale[ind][:, None]
    dead = tuple(int(j) for j in np.setdiff1d(np.arange(p), live))
    return BaseParameters(
        rank, tuple(int(j) for j in ind), tuple(int(j) for j in dep), K, dead,
        tuple(_written(names[ind[i]], [(K[i, j], names[dep[j]]) for j in range(dep.size)])
              for i in range(rank)),
        float(s[0] / s[-1]) if rank else math.inf,
        float(s_raw[0] / s_raw[-1]) if rank else math.inf, scale)


def _weighted(Y, weights) -> np.ndarray:
    Y = np.asarray(Y, dtype=float)
    if Y.ndim == 3:
        w = None if weights is None else np.asarray(weights, dtype=float)
        if w is not None and w.shape == (Y.shape[1],):
            Y = Y * w[None, :, None]
            w = None
        Y = Y.reshape(-1, Y.shape[-1])
    elif Y.ndim == 2:
        w = None if weights is None else np.asarray(weights, dtype=float)
    else:
        raise StateError('Y', Y.shape, 'expected a regressor of shape (N, 6, p) or (M, p)')
    if w is not None:
        if w.shape != (Y.shape[0],):
            raise StateError('weights', w.shape, f'expected {Y.shape[0]} row weights or one '
                             'per actuator')
        Y = Y * w[:, None]
    if not np.isfinite(Y).all():
        raise StateError('Y', None, 'not finite')
    return Y


def _pivoted_qr(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Householder QR with column pivoting of a small square-or-tall ``R`` (its Q is not
    kept: the pivots, the R factor and the permutation are what the base parameters need).
    The remaining column of largest norm goes first; a tie (within 1e-9) goes to the column
    that came first."""
    A = np.array(R, dtype=float)
    m, n = A.shape
    perm = np.arange(n)
    for k in range(min(m, n)):
        norms = np.sqrt(np.einsum('ij,ij->j', A[k:, k:], A[k:, k:]))
        j = k + int(np.flatnonzero(norms >= norms.max() * (1.0 - 1e-9))[0])
        A[:, [k, j]] = A[:, [j, k]]
        perm[[k, j]] = perm[[j, k]]
        x = A[k:, k]
        alpha = -math.copysign(np.linalg.norm(x), x[0]) if x[0] != 0 else -np.linalg.norm(x)
        v = x.copy()
        v[0] -= alpha
        vv = float(v @ v)
        if vv > 0.0:
            A[k:, k:] -= np.outer(v, (2.0 / vv) * (v @ A[k:, k:]))
        A[k + 1:, k] = 0.0
    return np.triu(A[:n] if m >= n else A), perm


def _written(lead: str, terms) -> str:
    """``lead`` plus its dependent terms (coefficient, name), equal coefficients grouped:
    "a + (b + c)/3", "a - 0.25 b"."""
    groups: dict[float, list[str]] = {}
    for coef, name in terms:
        if coef != 0.0:
            key = next((k for k in groups if abs(k - coef) <= 1e-9 * max(1.0, abs(k))), coef)
            groups.setdefault(key, []).append(name)
    out = lead
    for coef, members in groups.items():
        sign = ' - ' if coef < 0 else ' + '
        if abs(abs(coef) - 1.0) <= 1e-9:
            out += sign + sign.join(members)
            continue
        inner = members[0] if len(members) == 1 else '(' + ' + '.join(members) + ')'
        out += sign + _scaled(abs(coef), inner)
    return out


def _scaled(c: float, inner: str) -> str:
    frac = Fraction(c).limit_denominator(12)
    if abs(float(frac) - c) <= 1e-9 * max(1.0, c):
        num, den = frac.numerator, frac.denominator
        text = inner if num == 1 else f'{num} {inner}'
        return text if den == 1 else f'{text}/{den}'
    return f'{c:.6g} {inner}'
