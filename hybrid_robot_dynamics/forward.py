"""Forward kinematics: the platforms' pose and twist from the six actuator strokes.

This module owns the map strokes lambda A..F -> (G, Q) and stroke rates -> (G_dot, omega)
(doc/model.md, "Forward kinematics"):

* the lower platform only translates, so G is the intersection of three spheres (centre
  S1_i - p_i, radius L0 + lambda_i, legs A, B, C), in closed form, on the branch above the
  base (:func:`lower_platform_positions` gives both branches);
* the upper platform's orientation Q solves the three leg lengths D, E, F (they do not depend
  on G: both ends of an upper leg ride with the lower platform) by Newton's method on a
  rotation vector in the base frame, vectorised over samples. One sample starts from ``near``
  (default home); in a batch each sample starts from the previous sample's solution, so a
  recorded path is followed (:func:`_follow_path`: blocks seeded by the last solution, each
  sample then re-solved from its predecessor's solution and kept only where both agree, with
  a restart at the first disagreement, which gives the sequential continuation's answer);
* the twist from the actuator Jacobian: u_i . G_dot = v_i (legs A-C) and
  (q_j x u_j) . omega = v_j (legs D-F), q_j = S4_j - H.

Refusals (:class:`~hybrid_robot_dynamics.errors.HybridRobotError` subclasses naming the
sample and the legs; no pose is returned): malformed or non-finite input
(:class:`StateError`), a stroke outside the cylinder or strokes no pose has
(:class:`WorkspaceError`), a singular pose (:class:`SingularConfigurationError`, the
dynamics' threshold), no convergence (:class:`ConvergenceError`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dynamics import spectrum
from .dynamics.status import MIN_SINGULAR_VALUE, QUATERNION_NORM_TOL
from .errors import ConvergenceError, SingularConfigurationError, StateError, WorkspaceError
from .kinematics import VERTICAL_TOL
from .model import LEG_NAMES, RobotModel

RESIDUAL_TOL = 1e-12
"""Largest leg-length residual |L(pose) - (L0 + lambda)| of a returned pose, m."""

MAX_ITERATIONS = 50
"""Newton iterations before a sample counts as not converging."""

MAX_STEP = 0.5
"""Largest rotation of one Newton step, rad (a far seed is approached in steps)."""

SAME_SOLUTION = 1e-9
"""Two solutions of one sample closer than this (rotation angle, rad) are the same."""

_STOP = 1e-15
"""Newton goes on until every residual is below this times the longest leg (m): the round-off
level of a leg length, so that near a singularity (where the residual falls as the square of
the pose's error) the pose is as close as the strokes can fix it."""
_FIRST_BLOCK = 64
_LARGEST_BLOCK = 4096


@dataclass(frozen=True)
class ForwardKinematics:
    """The forward kinematics of N samples (or of one: no sample axis).

    ``position`` (N, 3) G, m, base frame; ``quaternion`` (N, 4) ``q_base_upper`` (x, y, z,
    w), w >= 0; with stroke rates, ``velocity`` (N, 3) G_dot, m/s, and ``angular_velocity``
    (N, 3) omega, rad/s, base frame (else None); ``residual`` (N,): the largest leg-length
    residual of the pose, m (at most :data:`RESIDUAL_TOL`).
    """

    position: np.ndarray
    quaternion: np.ndarray
    velocity: np.ndarray | None
    angular_velocity: np.ndarray | None
    residual: np.ndarray


def forward_kinematics(model: RobotModel, strokes, stroke_rates=None, near=None
                       ) -> ForwardKinematics:
    """The platforms' pose (and twist) from the actuator strokes.

    ``strokes``: lambda A..F (6,) or (N, 6), m; ``stroke_rates``: v A..F of the same shape,
    m/s (optional); ``near``: the upper platform's orientation (x, y, z, w) the first (or
    only) sample starts from, default home. Raises, for the first sample that has one (legs
    named): :class:`StateError` (shape, NaN), :class:`WorkspaceError` (a stroke outside the
    cylinder [-l1, l2 - l1], strokes no pose has, a vertical leg),
    :class:`SingularConfigurationError` (smallest normalised singular value of the actuator
    Jacobian below 1e-6, as in the dynamics) or :class:`ConvergenceError`.
    """
    lam, rates, single = _checked_inputs(strokes, stroke_rates)
    seed = _checked_near(near)
    n = lam.shape[0]
    refusals = _Refusals(n)
    _check_strokes(model, lam, refusals)
    G, z2 = _lower_closed_form(model, lam[:, :3])
    refusals.add(~(z2 > 0.0), 'lower', 'ABC', np.sqrt(np.maximum(z2, 0.0)))
    _check_upper_reach(model, lam[:, 3:], refusals)
    stop = refusals.first()
    q, worst = _follow_path(model, model.L0 + lam[:stop, 3:], seed)
    legs = _legs(model, G[:stop], q, lam[:stop])
    refusals.add(~(worst <= RESIDUAL_TOL) | ~(legs.residual <= RESIDUAL_TOL), 'converge',
                 'DEF', np.maximum(worst, legs.residual), upto=stop)
    _check_conditioning(model, legs, refusals, stop)
    bad = refusals.first()
    if bad < n:
        raise refusals.error(bad, lam, model)
    velocity = omega = None
    if rates is not None:
        velocity, omega = _twist(legs, rates)
    q = np.where(q[:, 3:4] < 0.0, -q, q)
    out = ForwardKinematics(G, q, velocity, omega, legs.residual)
    if single:
        out = ForwardKinematics(*(None if a is None else a[0] for a in (
            out.position, out.quaternion, out.velocity, out.angular_velocity)),
            out.residual[0])
    return out


# ---------------------------------------------------------------------------------------------
# inputs and refusals

def _checked_inputs(strokes, rates):
    try:
        lam = np.array(strokes, dtype=float)
    except (TypeError, ValueError) as err:
        raise StateError('strokes', strokes, 'not numeric') from err
    single = lam.ndim == 1
    lam = np.atleast_2d(lam)
    if lam.ndim != 2 or lam.shape[1] != 6:
        raise StateError('strokes', lam.shape, 'expected shape (6,) or (N, 6)')
    r = None
    if rates is not None:
        try:
            r = np.atleast_2d(np.array(rates, dtype=float))
        except (TypeError, ValueError) as err:
            raise StateError('stroke_rates', rates, 'not numeric') from err
        if r.shape != lam.shape:
            raise StateError('stroke_rates', r.shape, f'expected the strokes\' shape {lam.shape}')
    for name, a in (('strokes', lam), ('stroke_rates', r)):
        if a is not None and not np.isfinite(a).all():
            i = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
            raise StateError(name, a[i].tolist(), 'not finite', sample=i)
    return lam, r, single


def _checked_near(near) -> np.ndarray:
    if near is None:
        return np.array([0.0, 0.0, 0.0, 1.0])
    try:
        q = np.array(near, dtype=float)
    except (TypeError, ValueError) as err:
        raise StateError('near', near, 'not numeric') from err
    if q.shape != (4,) or not np.isfinite(q).all():
        raise StateError('near', near, 'expected a quaternion (x, y, z, w) of 4 finite values')
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOL:
        raise StateError('near', q.tolist(), f'not a unit quaternion (norm {norm:.9g})')
    return q / norm


class _Refusals:
    """Each sample's first refusal: its kind, the legs it names and the value judged."""

    def __init__(self, n: int):
        self.kind = np.full(n, '', dtype=object)
        self.legs = np.full(n, '', dtype=object)
        self.value = np.full(n, np.nan)

    def add(self, bad, kind, legs, value, upto=None):
        bad = np.asarray(bad, dtype=bool)
        sl = slice(0, bad.size if upto is None else upto)
        new = bad & (self.kind[sl] == '')
        self.kind[sl][new] = kind
        self.legs[sl][new] = legs if isinstance(legs, str) else np.asarray(legs)[new]
        self.value[sl][new] = np.broadcast_to(value, bad.shape)[new]

    def first(self) -> int:
        bad = np.flatnonzero(self.kind != '')
        return int(bad[0]) if bad.size else self.kind.size

    def error(self, i: int, lam: np.ndarray, model: RobotModel):
        kind, legs, value = self.kind[i], self.legs[i], float(self.value[i])
        shown = lam[i].tolist()
        if kind == 'stroke':
            return WorkspaceError('strokes', shown, f'lambda = {value:.6g} m outside the '
                                  f'cylinder [{model.stroke_min:.6g}, {model.stroke_max:.6g}] m',
                                  sample=i, leg=legs)
        if kind == 'lower':
            return WorkspaceError('strokes', shown, 'no position of the lower platform has '
                                  'these leg lengths (the three spheres do not meet above '
                                  'the base)', sample=i, leg=legs)
        if kind == 'upper':
            return WorkspaceError('strokes', shown, f'no orientation of the upper platform '
                                  f'gives this leg length (it misses the platform joint\'s '
                                  f'circle by {value:.3g} m)', sample=i, leg=legs)
        if kind == 'vertical':
            return WorkspaceError('strokes', shown, 'leg axis is vertical (|k x u| below '
                                  f'{VERTICAL_TOL:g}): the U joint\'s second axis is '
                                  'undefined', sample=i, leg=legs)
        if kind == 'singular':
            return SingularConfigurationError(
                'strokes', shown, f'singular pose: the normalised actuator Jacobian of legs '
                f'{", ".join(legs)} has smallest singular value {value:.3g} '
                f'(< {MIN_SINGULAR_VALUE:g})', sample=i, leg=legs)
        return ConvergenceError('strokes', shown, f'no orientation of the upper platform found '
                                f'in {MAX_ITERATIONS} Newton iterations from the previous '
                                f'sample\'s (or from near) (leg-length residual {value:.3g} m '
                                f'> {RESIDUAL_TOL:g} m): these strokes may have no pose near '
                                'the path', sample=i, leg=legs)


def _check_strokes(model: RobotModel, lam: np.ndarray, refusals: _Refusals) -> None:
    """Every piston inside its cylinder: -l1 <= lambda <= l2 - l1 (the first bad leg)."""
    out = (lam < model.stroke_min) | (lam > model.stroke_max)
    any_out = out.any(axis=1)
    leg = np.argmax(out, axis=1)
    refusals.add(any_out, 'stroke', np.array(LEG_NAMES, dtype=object)[leg],
                 lam[np.arange(lam.shape[0]), leg])


def _check_upper_reach(model: RobotModel, lam: np.ndarray, refusals: _Refusals) -> None:
    """An upper leg's platform joint S4 = H + Q p lies on the circle |Q p| = r about H; its
    length L reaches that sphere only if |L - e| <= r <= L + e, e = |S1 - H|."""
    e = np.linalg.norm(model.base_offsets[3:] - [0.0, 0.0, model.h], axis=1)
    L = model.L0 + lam
    miss = np.maximum(np.abs(L - e) - model.r, model.r - (L + e))
    out = miss > 0.0
    leg = np.argmax(out, axis=1)
    refusals.add(out.any(axis=1), 'upper', np.array(LEG_NAMES[3:], dtype=object)[leg],
                 miss[np.arange(lam.shape[0]), leg])


# ---------------------------------------------------------------------------------------------
# the lower platform: closed form

def _lower_closed_form(model: RobotModel, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """G (N, 3) on the branch above the base and z^2 (N,) (<= 0: no intersection)."""
    c = model.base_offsets[:3, :2] - model.platform_offsets[:3, :2]  # sphere centres, z = 0
    L2 = (model.L0 + lam) ** 2
    # |G - c_i|^2 = L_i^2, differences of pairs: 2 (c_j - c_0) . G_xy = known (j = 1, 2)
    M = 2.0 * (c[1:] - c[0])
    rhs = (c[1:] ** 2).sum(axis=1) - (c[0] ** 2).sum() - (L2[:, 1:] - L2[:, :1])
    xy = rhs @ np.linalg.inv(M).T
    z2 = L2[:, 0] - ((xy - c[0]) ** 2).sum(axis=1)
    G = np.column_stack([xy, np.sqrt(np.maximum(z2, 0.0))])
    return G, z2


def lower_platform_positions(model: RobotModel, strokes_abc) -> tuple[np.ndarray, np.ndarray]:
    """Both intersections of the lower legs' three spheres for strokes lambda A, B, C (N, 3):
    G above the base (z >= 0) and its mirror image below (z <= 0), each (N, 3); NaN where
    the spheres do not meet. The forward kinematics takes the one above."""
    G, z2 = _lower_closed_form(model, np.atleast_2d(np.asarray(strokes_abc, dtype=float)))
    G[z2 < 0.0] = np.nan
    below = G.copy()
    below[:, 2] *= -1.0
    return G, below


# ---------------------------------------------------------------------------------------------
# the upper platform: Newton along the path

def _upper_residual(model: RobotModel, L: np.ndarray, q: np.ndarray):
    """Residuals r (3, n) = |d_j| - L_j and rows a_j = q_j x u_j (three (3, n) components) for
    unit quaternions q (n, 4) and target lengths L (n, 3); d_j = Q p_j - (S1_j - H)."""
    x, y, z, w = q.T
    Q00 = 1 - 2 * (y * y + z * z)
    Q01 = 2 * (x * y - z * w)
    Q10 = 2 * (x * y + z * w)
    Q11 = 1 - 2 * (x * x + z * z)
    Q20 = 2 * (x * z - y * w)
    Q21 = 2 * (y * z + x * w)
    p = model.platform_offsets[3:]
    e = model.base_offsets[3:] - [0.0, 0.0, model.h]
    px, py = p[:, :1], p[:, 1:2]
    qx = Q00 * px + Q01 * py
    qy = Q10 * px + Q11 * py
    qz = Q20 * px + Q21 * py
    dx, dy, dz = qx - e[:, :1], qy - e[:, 1:2], qz - e[:, 2:]
    length = np.sqrt(dx * dx + dy * dy + dz * dz)
    ux, uy, uz = dx / length, dy / length, dz / length
    return length - L.T, (qy * uz - qz * uy, qz * ux - qx * uz, qx * uy - qy * ux)


def _solve_rows(a, b):
    """x (3, n) with a_k . x = b_k (k = 0, 1, 2) for rows a = (ax, ay, az), each (3, n)."""
    ax, ay, az = a
    c12 = (ay[1] * az[2] - az[1] * ay[2], az[1] * ax[2] - ax[1] * az[2],
           ax[1] * ay[2] - ay[1] * ax[2])
    c20 = (ay[2] * az[0] - az[2] * ay[0], az[2] * ax[0] - ax[2] * az[0],
           ax[2] * ay[0] - ay[2] * ax[0])
    c01 = (ay[0] * az[1] - az[0] * ay[1], az[0] * ax[1] - ax[0] * az[1],
           ax[0] * ay[1] - ay[0] * ax[1])
    det = ax[0] * c12[0] + ay[0] * c12[1] + az[0] * c12[2]
    return np.array([b[0] * c12[i] + b[1] * c20[i] + b[2] * c01[i] for i in range(3)]) / det


def _rotate(q: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """exp(delta) * q: q (n, 4) turned by the rotation vectors delta (3, n), base frame."""
    angle = np.sqrt((delta * delta).sum(axis=0))
    half = 0.5 * angle
    k = np.where(angle > 1e-300, np.sin(half) / np.where(angle > 1e-300, angle, 1.0), 0.5)
    vx, vy, vz = delta * k
    c = np.cos(half)
    x, y, z, w = q.T
    out = np.stack([c * x + vx * w + vy * z - vz * y, c * y - vx * z + vy * w + vz * x,
                    c * z + vx * y - vy * x + vz * w, c * w - vx * x - vy * y - vz * z], axis=1)
    return out / np.sqrt((out * out).sum(axis=1))[:, None]


def _newton(model: RobotModel, L: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Newton from the seeds q (n, 4) to orientations with leg lengths L (n, 3); also each
    sample's largest residual at the end (NaN where it broke down)."""
    stop = _STOP * max(1.0, model.L0 + model.stroke_max)
    with np.errstate(all='ignore'):
        for _ in range(MAX_ITERATIONS):
            r, a = _upper_residual(model, L, q)
            worst = np.abs(r).max(axis=0)
            if not (worst > stop).any():
                break
            delta = _solve_rows(a, -r)
            size = np.sqrt((delta * delta).sum(axis=0))
            delta *= np.where(size > MAX_STEP, MAX_STEP / np.where(size > 0, size, 1.0), 1.0)
            step = np.where(np.isfinite(delta).all(axis=0), 1.0, 0.0)  # a singular step: stay
            q = _rotate(q, np.nan_to_num(delta) * step)
        else:
            worst = np.abs(_upper_residual(model, L, q)[0]).max(axis=0)
    return q, np.where(np.isfinite(worst), worst, np.inf)


def _angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Rotation angle (n,) between orientations q1, q2 (n, 4), accurate when small."""
    x1, y1, z1, w1 = q1.T
    x2, y2, z2, w2 = q2.T
    vx = w2 * x1 - w1 * x2 - (y1 * z2 - z1 * y2)  # vector part of q1 * conj(q2)
    vy = w2 * y1 - w1 * y2 - (z1 * x2 - x1 * z2)
    vz = w2 * z1 - w1 * z2 - (x1 * y2 - y1 * x2)
    return 2.0 * np.arcsin(np.minimum(1.0, np.sqrt(vx * vx + vy * vy + vz * vz)))


def _follow_path(model: RobotModel, L: np.ndarray, seed: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The sequential continuation along the samples (sample i from sample i - 1's solution,
    the first from ``seed``), vectorised by blocks: a block is solved from the last accepted
    solution, then every sample again from its predecessor's block solution; where the two
    agree (by induction, the sequential answer) the samples are kept, and at the first
    disagreement the re-solved sample (whose seed, its predecessor, was kept) is the
    sequential answer and the next block starts after it. Returns q (n, 4) and each sample's
    largest residual (inf where Newton failed; the path stops there)."""
    n = L.shape[0]
    q = np.empty((n, 4))
    worst = np.full(n, np.inf)
    prev = seed
    start, size = 0, _FIRST_BLOCK
    while start < n:
        stop = min(n, start + size)
        cand, w_cand = _newton(model, L[start:stop], np.broadcast_to(prev, (stop - start, 4)))
        seeds = np.vstack([prev[None], cand[:-1]])
        again, w_again = _newton(model, L[start:stop], seeds)
        agree = (w_cand <= RESIDUAL_TOL) & (w_again <= RESIDUAL_TOL) & (
            _angle(cand, again) <= SAME_SOLUTION)
        k = int(np.argmin(agree)) if not agree.all() else stop - start
        q[start:start + k] = again[:k]
        worst[start:start + k] = w_again[:k]
        if k == stop - start:
            prev, start, size = again[-1], stop, min(2 * size, _LARGEST_BLOCK)
            continue
        q[start + k], worst[start + k] = again[k], w_again[k]
        if not w_again[k] <= RESIDUAL_TOL:
            return q, worst  # the sequential continuation fails here too
        prev, start, size = again[k], start + k + 1, max(8, k)
    return q, worst


# ---------------------------------------------------------------------------------------------
# the solved legs: residuals, conditioning, twist

@dataclass(frozen=True)
class _Legs:
    """Per solved sample: unit axes u (6 legs, three (6, n) components), the upper block's
    rows a_j = q_j x u_j, |k x u| per leg (6, n), the largest leg-length residual (n,)."""

    u: tuple
    a: tuple
    rho: np.ndarray
    residual: np.ndarray


def _legs(model: RobotModel, G: np.ndarray, q: np.ndarray, lam=None) -> _Legs:
    from .kinematics import leg_axes, quaternion_to_matrix

    Q = quaternion_to_matrix(q)
    L, u, lam_pose = leg_axes(model, G, Q)
    residual = np.zeros(G.shape[0]) if lam is None else np.abs(lam_pose - lam).max(axis=1)
    qv = np.einsum('nij,kj->nki', Q, model.platform_offsets[3:])
    a = np.cross(qv, u[:, 3:])
    k = np.broadcast_to(model.first_axes, u.shape)
    rho = np.linalg.norm(np.cross(k, u), axis=-1)
    return _Legs(tuple(u[:, :, i].T for i in range(3)), tuple(a[:, :, i].T for i in range(3)),
                 rho.T, residual)


def _check_conditioning(model: RobotModel, legs: _Legs, refusals: _Refusals, stop: int) -> None:
    """No leg vertical, and each block's smallest normalised singular value at least the
    dynamics' threshold (the same closed form, :mod:`.dynamics.spectrum`)."""
    if stop == 0:
        return
    vertical = legs.rho < VERTICAL_TOL
    leg = np.argmax(vertical, axis=0)
    refusals.add(vertical.any(axis=0), 'vertical', np.array(LEG_NAMES, dtype=object)[leg],
                 legs.rho[leg, np.arange(stop)], upto=stop)
    ux, uy, uz = legs.u
    low = (ux[:3], uy[:3], uz[:3])
    with np.errstate(all='ignore'):
        _, s_low = spectrum.block_conditioning(spectrum.ARRAY, *low, 1.0, _det(low))
        _, s_up = spectrum.block_conditioning(spectrum.ARRAY, *legs.a,
                                              1.0 / (model.r * model.r), _det(legs.a))
    lower = s_low <= s_up
    smin = np.where(lower, s_low, s_up)
    refusals.add(~(smin >= MIN_SINGULAR_VALUE), 'singular',
                 np.where(lower, 'ABC', 'DEF').astype(object), smin, upto=stop)


def _det(rows) -> np.ndarray:
    """det of the 3x3 blocks whose rows k have components (ax[k], ay[k], az[k])."""
    ax, ay, az = rows
    return (ax[0] * (ay[1] * az[2] - az[1] * ay[2]) + ay[0] * (az[1] * ax[2] - ax[1] * az[2])
            + az[0] * (ax[1] * ay[2] - ay[1] * ax[2]))


def _twist(legs: _Legs, rates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """G_dot from u_i . G_dot = v_i (A-C) and omega from (q_j x u_j) . omega = v_j (D-F)."""
    ux, uy, uz = legs.u
    G_dot = _solve_rows((ux[:3], uy[:3], uz[:3]), rates[:, :3].T)
    omega = _solve_rows(legs.a, rates[:, 3:].T)
    return G_dot.T.copy(), omega.T.copy()
