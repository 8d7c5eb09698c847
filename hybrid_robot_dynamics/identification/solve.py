"""The estimators: base parameters, weighted least squares with standard deviations, the
excitation check, and the physically consistent fit.

Notation: the observations are ``Y`` (m, 6, p) and ``f`` (m, 6): m (filtered, decimated)
samples of the six actuators, ``f = Y theta``.

* **Weights** (Gautier's IDIM-WLS): an ordinary least-squares fit first; each actuator's rows
  are then divided by the standard deviation of its residual, so every actuator counts by its
  own noise level (A-C push tens of newtons, D-F a few).
* **Base parameters** (the library's :func:`..dynamics.base_parameters`: QR with column
  pivoting on unit columns): the data determine only ``theta_base = theta_I + K theta_D``;
  the base regressor is ``Y_I``.
* **Standard deviations** of the base parameters: ``s^2 (W_b^T W_b)^-1`` with ``s^2`` the
  weighted residual variance, the residual count taken as the independent samples the
  zero-phase filter leaves (its noise bandwidth), not the decimated rows.
* **Excitation**: the weighted base regressor with unit columns must have a condition number
  below ``max_condition``; otherwise the base parameters in its weakest directions are named.
* **Consistent fit**: the weighted residual is minimised subject to every body's
  pseudo-inertia matrix minus a margin being positive semidefinite (:mod:`.inertial`); then,
  with the seen directions so fixed, the solution nearest the prior in the directions the
  data cannot see (the null space of the weighted regressor) is taken. Two semidefinite
  programs, solved by cvxpy with Clarabel (none when least squares is consistent already).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .errors import ExcitationError, SolverError
from .inertial import Body

def stack(Y: np.ndarray, f: np.ndarray, weights: np.ndarray | None = None
          ) -> tuple[np.ndarray, np.ndarray]:
    """Rows (m * 6, p) and (m * 6,) of the observations, actuator k's divided by
    ``weights[k]`` (its noise standard deviation) when given."""
    Y = np.asarray(Y, dtype=float)
    f = np.asarray(f, dtype=float)
    if weights is not None:
        Y = Y / weights[None, :, None]
        f = f / weights[None, :]
    return Y.reshape(-1, Y.shape[-1]), f.reshape(-1)


@dataclass
class LeastSquares:
    """A weighted least-squares fit of the base parameters: ``theta_base`` (r,),
    ``weights`` (6,) (N, the residual standard deviation of each actuator of the unweighted
    fit), ``std`` (r,) standard deviations, ``relative_std`` (r,) |std / theta_base|,
    ``condition`` of the weighted base regressor with unit columns, ``singular_values``
    of that matrix (descending), ``right_vectors`` its right singular vectors (columns)."""

    theta_base: np.ndarray
    weights: np.ndarray
    std: np.ndarray
    relative_std: np.ndarray
    condition: float
    singular_values: np.ndarray
    right_vectors: np.ndarray


def weighted_least_squares(Yb: np.ndarray, f: np.ndarray, independent_fraction: float = 1.0
                           ) -> LeastSquares:
    """IDIM-WLS on the base regressor ``Yb`` (m, 6, r) and forces ``f`` (m, 6).
    ``independent_fraction``: the fraction of the rows that are independent samples of the
    noise (the filter's 2 * noise bandwidth / decimated rate, at most 1)."""
    A, y = stack(Yb, f)
    theta0, *_ = np.linalg.lstsq(A, y, rcond=None)
    res = (np.asarray(f) - np.einsum('mkr,r->mk', Yb, theta0))
    m = res.shape[0]
    r = Yb.shape[-1]
    dof = max(m - r / 6.0, 1.0)
    sigma = np.sqrt(np.sum(res * res, axis=0) / dof)
    scale = np.sqrt(np.mean(np.asarray(f) ** 2, axis=0))
    floor = 1e-12 * np.maximum(scale, 1e-300)
    sigma = np.maximum(sigma, floor)
    Aw, yw = stack(Yb, f, sigma)
    norms = np.linalg.norm(Aw, axis=0)
    norms = np.where(norms > 0.0, norms, 1.0)  # a column the motion leaves at zero
    U, s, Vt = np.linalg.svd(Aw / norms, full_matrices=False)
    live = s > s[0] * 1e-14 if s[0] > 0 else np.zeros(len(s), dtype=bool)
    inv = np.where(live, 1.0 / np.where(live, s, 1.0), 0.0)
    theta = (Vt.T @ ((U.T @ yw) * inv)) / norms
    rw = yw - Aw @ theta
    n_eff = max(len(yw) * min(1.0, independent_fraction), r + 1.0)
    # correlated residuals: n rows carry n_eff independent samples; cov = s2 (A^T A)^-1 with
    # s2 = |rw|^2 / (n_eff - r) (the residual variance times the correlation length n / n_eff)
    s2 = float(rw @ rw) / (n_eff - r)
    # cov = s2 (Aw^T Aw)^-1 = s2 (V S^-2 V^T) / (norms norms^T)
    with np.errstate(divide='ignore', invalid='ignore'):
        cov_diag = s2 * np.sum((Vt.T / s) ** 2, axis=1) / norms ** 2
        std = np.sqrt(cov_diag)
        rel = np.where(theta != 0.0, std / np.abs(theta), np.inf)
        cond = float(s[0] / s[-1]) if s[-1] > 0 else np.inf
    return LeastSquares(theta, sigma, std, rel, cond, s, Vt.T)


def check_excitation(fit: LeastSquares, names: Sequence[str], max_condition: float) -> None:
    """:class:`ExcitationError` when the weighted base regressor's condition number exceeds
    ``max_condition``, naming the base parameters (``names``) of its weakest directions."""
    s = fit.singular_values
    weak = np.flatnonzero(~(s >= s[0] / max_condition))
    if not len(weak):
        return
    named = []
    for j in weak[::-1]:
        v = np.abs(fit.right_vectors[:, j])
        for i in np.argsort(-v):
            if v[i] < 0.25 * v.max():
                break
            if names[i] not in named:
                named.append(names[i])
    cond = 'infinite' if fit.condition > 1e30 else f'{fit.condition:.3g}'
    raise ExcitationError('excitation', None, f'the motion excites too little: the '
                          f'condition number of the weighted base regressor is {cond} (at '
                          f'most {max_condition:.3g}); the data cannot determine '
                          f'{len(weak)} direction(s) made of ' + ', '.join(named)
                          + '; record a richer motion (scenario excitation)')


@dataclass
class ConsistentFit:
    """The physically consistent solution ``theta`` (p,), which steps ran (``status``) and
    their time, the smallest eigenvalue of each body's scaled pseudo-inertia matrix (kg),
    and the least-squares solution it started from (the prior's in the unseen
    directions)."""

    theta: np.ndarray
    status: str
    solve_seconds: float
    min_eigenvalues: dict
    theta_least_squares: np.ndarray


SCALE_FLOORS = {'mass': 0.1, 'inertia': 1e-3, 'moment': 1e-3}
"""Parameter scales of the fit's variables: the prior's magnitude, at least this (kg, kg m^2,
kg m), so that a zero prior still has a scale."""


def parameter_scales(names: Sequence[str], prior: np.ndarray) -> np.ndarray:
    out = np.empty(len(names))
    for i, n in enumerate(names):
        kind = ('mass' if n.endswith('_mass') else 'moment' if 'first_moment' in n
                else 'inertia')
        out[i] = max(abs(float(prior[i])), SCALE_FLOORS[kind])
    return out


def consistent_fit(W: np.ndarray, y: np.ndarray, prior: np.ndarray, bodies: Sequence[Body],
                   names: Sequence[str], rank: int, *, margin: float) -> ConsistentFit:
    """The physically consistent fit of the weighted stacked rows ``W`` (rows, p), ``y``
    (rows,), of which ``rank`` directions are seen, each body's scaled pseudo-inertia matrix
    keeping ``margin`` (kg) as its smallest eigenvalue.

    The least-squares solution that keeps the ``prior`` (p,) in the unseen directions comes
    first; when its bodies are consistent it is the answer. Otherwise two semidefinite
    programs (Clarabel), in the least-squares solution's coordinates d = d_ls + D:

    1. the D of smallest weighted residual |R D| (R: the regressor, QR-compressed) whose
       bodies keep the margin; its seen part is unique (the residual is strictly convex in
       it);
    2. with that seen part fixed (a linear equality), the D nearest the prior in the unseen
       directions (each parameter scaled by :func:`parameter_scales`).

    So the data decide every direction they see, also where a body's constraint binds, and
    the prior only what they leave open."""
    import time

    import cvxpy as cp

    prior = np.asarray(prior, dtype=float)
    p = len(prior)
    S = parameter_scales(names, prior)
    A = np.asarray(W, dtype=float) * S
    r0 = np.asarray(y, dtype=float) - np.asarray(W, dtype=float) @ prior
    _, R = np.linalg.qr(A, mode='reduced')  # |A d - r0|^2 = |R (d - d_ls)|^2 + residual
    norm = np.linalg.norm(R, 2)
    if not np.isfinite(norm) or norm == 0.0:
        raise SolverError('regressor', None, 'the observations are all zero')
    R = R / norm
    U, sv, Vt = np.linalg.svd(A / norm, full_matrices=False)
    seen, unseen = Vt[:rank].T, Vt[rank:].T
    d_ls = seen @ ((U[:, :rank].T @ (r0 / norm)) / sv[:rank])  # no unseen part: the prior's
    theta_ls = prior + S * d_ls
    eig = {b.name: b.min_eigenvalue(theta_ls) for b in bodies}
    if min(eig.values()) >= margin:
        return ConsistentFit(theta_ls, 'least squares (consistent)', 0.0, eig, theta_ls)
    D = cp.Variable(p)
    constraints = _body_constraints(cp, D, bodies, theta_ls, S, margin)
    t0 = time.perf_counter()
    D1 = _solve(cp, cp.Problem(cp.Minimize(cp.sum_squares(R @ D)), constraints), D, 'data')
    status = 'data'
    if unseen.shape[1]:
        fixed = seen.T @ D1
        second = cp.Problem(cp.Minimize(cp.sum_squares(unseen.T @ D)),
                            constraints + [seen.T @ D == fixed])
        try:
            D2 = _solve(cp, second, D, 'prior')
        except SolverError as err:
            D2, status = None, f'data (the step toward the prior failed: {err.reason})'
        if D2 is not None:
            worse = np.sum((R @ D2) ** 2) - np.sum((R @ D1) ** 2)
            ok = min(b.min_eigenvalue(theta_ls + S * D2) for b in bodies) >= 0.0
            if ok and worse <= 1e-6 * float(np.sum((R @ D1) ** 2)) + 1e-9:
                D1, status = D2, 'data, then the prior'
            else:  # an inaccurate second step: the first step's solution is kept
                status = 'data (the step toward the prior was inaccurate: not taken)'
    seconds = time.perf_counter() - t0
    theta = theta_ls + S * D1
    eig = {b.name: b.min_eigenvalue(theta) for b in bodies}
    return ConsistentFit(theta, status, seconds, eig, theta_ls)


def _body_constraints(cp, d, bodies: Sequence[Body], origin: np.ndarray, S: np.ndarray,
                      margin: float) -> list:
    """Each body's scaled pseudo-inertia matrix at ``origin + S d`` minus ``margin`` I is
    positive semidefinite (a scalar >= for the 1 x 1 ones)."""
    p = len(origin)
    out = []
    for b in bodies:
        k = b.constant.shape[0]
        const = b.matrix(origin) - margin * np.eye(k)
        coef = (b.basis * S[:, None, None]).reshape(p, k * k).T  # (k*k, p), row-major
        expr = cp.reshape(coef @ d, (k, k), order='C') + const
        if k == 1:
            out.append(expr >= 0)
        else:
            Z = cp.Variable((k, k), PSD=True)
            out.append(Z == expr)
    return out


SOLVER_TOLERANCE = 1e-10
"""Clarabel's gap and feasibility tolerances (the problems are scaled to unit size)."""


def _solve(cp, problem, d, what: str) -> np.ndarray:
    import warnings
    try:
        with warnings.catch_warnings():  # an inaccurate solution is judged below, not warned
            warnings.simplefilter('ignore', UserWarning)
            problem.solve(solver=cp.CLARABEL, tol_gap_abs=SOLVER_TOLERANCE,
                          tol_gap_rel=SOLVER_TOLERANCE, tol_feas=SOLVER_TOLERANCE,
                          max_iter=500)
    except cp.error.SolverError as err:
        raise SolverError('consistent fit', what, f'Clarabel failed: {err}') from err
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or d.value is None:
        raise SolverError('consistent fit', what, f'no optimal solution ({problem.status})')
    return np.asarray(d.value, dtype=float)
