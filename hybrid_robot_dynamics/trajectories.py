"""The paper's reference trajectories (eq. 5) as platform states.

s(t) = 1 - cos(pi t / 3); xG = xG* s, yG = yG* s, zG = h - zG* s, alpha_l = alpha_l* s,
with exact first and second derivatives. The orientation is Q = Rx(a1) Ry(a2) Rz(a3)
(eq. 4); omega = E(alpha) alpha_dot and eps = E alpha_ddot + E_dot alpha_dot in the base
frame (:func:`kinematics.euler_rate_matrix`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .dynamics import PlatformState
from .kinematics import euler_rate_matrix, euler_to_quaternion, quaternion_to_matrix
from .model import RobotModel

SCENARIOS: dict[str, tuple[float, float, float, float, float, float]] = {
    # name: (xG*, yG*, zG*, alpha1*, alpha2*, alpha3*)  m, m, m, rad, rad, rad
    'general': (0.05, 0.05, 0.15, math.pi / 12, math.pi / 18, math.pi / 36),
    'vertical_yaw': (0.0, 0.0, 0.15, 0.0, 0.0, math.pi / 36),
    'x_roll': (0.05, 0.0, 0.0, math.pi / 12, 0.0, 0.0),
}
"""Amplitudes of the three scenarios (doc/model.md, "Scenarios"; paper Figs. 4-7 and 8-11)."""

PERIOD_S = 3.0
"""Duration of the paper's motion, s: s(t) goes from 0 (t = 0) to 2 (t = 3 s)."""


def sample_count(dt: float, duration: float) -> int:
    """Number of samples of :func:`time_grid`: round(duration / dt) + 1. ValueError naming
    dt or duration for a value that is not a positive (dt) or non-negative (duration) finite
    number of seconds, or when duration / dt overflows."""
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f'dt must be a positive number of seconds, got {dt!r}')
    if not (math.isfinite(duration) and duration >= 0):
        raise ValueError(f'duration must be a non-negative number of seconds, got {duration!r}')
    ratio = duration / dt
    if not math.isfinite(ratio):
        raise ValueError(f'duration / dt = {duration!r} / {dt!r} overflows')
    return int(round(ratio)) + 1


def time_grid(dt: float = 0.01, duration: float = PERIOD_S) -> np.ndarray:
    """Times t = i dt, i = 0 .. round(duration / dt), exactly (s)."""
    return np.arange(sample_count(dt, duration)) * dt


def profile(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s, s_dot, s_ddot of eq. 5 at times t (s)."""
    t = np.asarray(t, dtype=float)
    w = math.pi / 3
    return 1.0 - np.cos(w * t), w * np.sin(w * t), w * w * np.cos(w * t)


def task_coordinates(scenario: str, t: np.ndarray, h: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, x_dot, x_ddot (N, 6) = (G, alpha) and derivatives for a scenario at times t."""
    try:
        amp = SCENARIOS[scenario]
    except KeyError:
        raise ValueError(f'unknown scenario {scenario!r}; choose one of '
                         + ', '.join(SCENARIOS)) from None
    s, sd, sdd = profile(t)
    sign = np.array([1.0, 1.0, -1.0, 1.0, 1.0, 1.0])
    a = sign * np.array(amp)
    x = s[:, None] * a
    x[:, 2] += h
    return x, sd[:, None] * a, sdd[:, None] * a


def state_from_task(x: np.ndarray, xd: np.ndarray, xdd: np.ndarray) -> PlatformState:
    """Platform state from task coordinates (N, 6) x = (G, alpha1..3) and derivatives."""
    x, xd, xdd = (np.asarray(v, dtype=float) for v in (x, xd, xdd))
    alpha, ad, add = x[:, 3:], xd[:, 3:], xdd[:, 3:]
    E = euler_rate_matrix(alpha)
    omega = np.einsum('nij,nj->ni', E, ad)
    # E_dot alpha_dot: column 2 (Rx y) turns with a1_dot x; column 3 with a1_dot x + a2_dot Rx y
    e1, e2, e3 = E[:, :, 0], E[:, :, 1], E[:, :, 2]
    w12 = ad[:, 0:1] * e1 + ad[:, 1:2] * e2
    eps = (np.einsum('nij,nj->ni', E, add)
           + ad[:, 1:2] * np.cross(ad[:, 0:1] * e1, e2)
           + ad[:, 2:3] * np.cross(w12, e3))
    return PlatformState(position=x[:, :3].copy(), velocity=xd[:, :3].copy(),
                         acceleration=xdd[:, :3].copy(), quaternion=euler_to_quaternion(alpha),
                         angular_velocity=omega, angular_acceleration=eps)


def scenario_state(scenario, t: np.ndarray, h: float) -> PlatformState:
    """Platform states of a scenario at times t (s), for module height h (m). ``scenario``:
    the name of one of the paper's (:data:`SCENARIOS`) or a designed excitation
    (:class:`ExcitationMotion`, :func:`motion`)."""
    if isinstance(scenario, ExcitationMotion):
        return scenario.state(t, h)
    return state_from_task(*task_coordinates(scenario, t, h))


EXCITATION = 'excitation'
MOTIONS: tuple[str, ...] = tuple(SCENARIOS) + (EXCITATION,)
"""Every motion by name: the paper's scenarios and the excitation (:func:`motion`)."""


def motion(name: str, model: RobotModel, settings: 'Excitation | None' = None):
    """What :func:`scenario_state` takes for the motion ``name``: the name itself for one of
    the paper's scenarios, the excitation designed for ``model`` (with ``settings``) for
    ``excitation``. ValueError for an unknown name."""
    if name == EXCITATION:
        return design_excitation(model, settings or Excitation())
    if name not in SCENARIOS:
        raise ValueError(f'unknown motion {name!r}; choose one of ' + ', '.join(MOTIONS))
    return name


def motion_duration(scenario, periods: int = 2) -> float:
    """The natural length of a motion, s: the paper's 3 s, or ``periods`` periods of an
    excitation."""
    if isinstance(scenario, ExcitationMotion):
        return periods * scenario.settings.period_s
    return PERIOD_S


# ---------------------------------------------------------------------------------------------
# The excitation motion (identification)

@dataclass(frozen=True)
class Excitation:
    """Settings of the ``excitation`` motion (:func:`design_excitation`).

    A periodic Fourier series (Swevers et al. 1997) of each task coordinate about home:
    ``x_i(t) = x_home_i + sum_{k=1..harmonics} (a_ik sin(k w t) + b_ik cos(k w t)) + c_i``,
    ``w = 2 pi / period_s``, with x, x_dot and x_ddot zero at t = 0 (so at every multiple of
    the period: it starts and ends at rest at home). ``candidates`` such motions are drawn
    from ``seed``, each scaled to the largest amplitude that keeps it inside the limits, and
    then to ``amplitude`` (0 .. 1] of it; the one whose base regressor has the lowest
    condition number is kept.

    Limits over the whole period: every stroke at least ``stroke_margin_m`` inside its
    bounds (``limits.stroke_*`` or the cylinder), the normalised actuator Jacobian's
    smallest singular value at least ``singular_value_margin`` (or
    ``limits.min_singular_value`` when larger), every actuator speed at most the model's
    ``limits.max_speed`` or, where that is 0 (none), ``max_speed``.
    """

    period_s: float = 12.5
    harmonics: int = 5
    amplitude: float = 0.9
    seed: int = 0
    candidates: int = 16
    stroke_margin_m: float = 0.05
    singular_value_margin: float = 0.05
    max_speed: float = 0.5

    def check(self) -> None:
        """ValueError naming the setting for a value out of range."""
        if not (math.isfinite(self.period_s) and 0.1 <= self.period_s <= 3600.0):
            raise ValueError(f'period_s must be 0.1 .. 3600 s, got {self.period_s!r}')
        if not (isinstance(self.harmonics, int) and 1 <= self.harmonics <= 50):
            raise ValueError(f'harmonics must be an integer 1 .. 50, got {self.harmonics!r}')
        if not (math.isfinite(self.amplitude) and 0.0 < self.amplitude <= 1.0):
            raise ValueError(f'amplitude must be in (0, 1], got {self.amplitude!r}')
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2 ** 63):
            raise ValueError(f'seed must be a non-negative integer, got {self.seed!r}')
        if not (isinstance(self.candidates, int) and 1 <= self.candidates <= 1000):
            raise ValueError(f'candidates must be an integer 1 .. 1000, got '
                             f'{self.candidates!r}')
        for name in ('stroke_margin_m', 'singular_value_margin', 'max_speed'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'{name} must be >= 0, got {v!r}')


EXCITATION_NOMINAL = (0.1, 0.1, 0.3, 0.5, 0.5, 0.5)
"""Relative amplitudes of the six task coordinates before the common scaling (m, m, m, rad,
rad, rad): each coordinate's shape is normalised to a peak of 1, times this."""
EXCITATION_SAMPLES_PER_HARMONIC = 60
"""Samples per period of the highest harmonic on which the limits are checked (at least
600 per period)."""
CONDITION_SAMPLES = 400
"""Samples of one period on which the base regressor's condition number is evaluated."""


@dataclass(frozen=True)
class ExcitationMotion:
    """A designed excitation: ``coefficients`` (6, 2 * harmonics + 1) per task coordinate,
    ``(a_1..a_H, b_1..b_H, c)`` in m or rad; ``condition`` of its base regressor (weighted
    per actuator by the model's RMS force, unit columns); ``scale_limit`` the largest common
    scale the limits allowed (the coefficients are ``amplitude`` times it);
    ``candidate`` the index of the chosen draw."""

    settings: Excitation
    coefficients: np.ndarray
    condition: float
    scale_limit: float
    candidate: int

    def task(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, x_dot, x_ddot (N, 6) at times t (s); x about home (0, 0, h, 0, 0, 0) is added by
        :meth:`state`."""
        return _fourier(self.coefficients, self.settings, t)

    def state(self, t: np.ndarray, h: float) -> PlatformState:
        """Platform states at times t (s) for module height h (m)."""
        x, xd, xdd = self.task(t)
        x = x.copy()
        x[:, 2] += h
        return state_from_task(x, xd, xdd)

    def duration(self, periods: int = 1) -> float:
        return periods * self.settings.period_s

    def __str__(self) -> str:
        return EXCITATION


def _fourier(coef: np.ndarray, s: Excitation, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    H = s.harmonics
    w = 2.0 * math.pi / s.period_s
    k = np.arange(1, H + 1)
    ph = np.outer(t, k * w)
    sn, cs = np.sin(ph), np.cos(ph)
    a, b, c = coef[:, :H], coef[:, H:2 * H], coef[:, 2 * H]
    kw = k * w
    x = sn @ a.T + cs @ b.T + c
    xd = (cs * kw) @ a.T - (sn * kw) @ b.T
    xdd = -(sn * kw ** 2) @ a.T - (cs * kw ** 2) @ b.T
    return x, xd, xdd


def _rest_projector(H: int, w: float) -> np.ndarray:
    """The orthogonal projector onto coefficient vectors (a, b, c) with x(0) = x_dot(0) =
    x_ddot(0) = 0."""
    k = np.arange(1, H + 1, dtype=float)
    C = np.zeros((3, 2 * H + 1))
    C[0, H:2 * H] = 1.0
    C[0, 2 * H] = 1.0
    C[1, :H] = k * w
    C[2, H:2 * H] = (k * w) ** 2
    return np.eye(2 * H + 1) - np.linalg.pinv(C) @ C


def _limit_check(model: RobotModel, s: Excitation, coef: np.ndarray, t: np.ndarray) -> bool:
    """Whether the motion of ``coef`` keeps the strokes, the singularity margin and the
    speeds within the limits at times ``t``."""
    from .kinematics import jacobian_twist, leg_axes, normalized_singular_values
    st = _motion_state(model, s, coef, t)
    R = quaternion_to_matrix(st.quaternion)
    _, _, lam = leg_axes(model, st.position, R)
    lo = np.maximum(model.stroke_limits[:, 0], model.stroke_min) + s.stroke_margin_m
    hi = np.minimum(model.stroke_limits[:, 1], model.stroke_max) - s.stroke_margin_m
    if np.any(lam < lo) or np.any(lam > hi):
        return False
    J = jacobian_twist(model, st.position, R)
    sv = normalized_singular_values(model, J)
    if np.min(sv[:, -1]) < max(s.singular_value_margin, model.min_singular_value_limit):
        return False
    v = np.einsum('nij,nj->ni', J, np.hstack([st.velocity, st.angular_velocity]))
    vmax = np.where(np.isfinite(model.speed_limits), model.speed_limits, s.max_speed)
    return bool(np.all(np.abs(v) <= vmax))


def _motion_state(model: RobotModel, s: Excitation, coef: np.ndarray, t) -> PlatformState:
    x, xd, xdd = _fourier(coef, s, t)
    x[:, 2] += model.h
    return state_from_task(x, xd, xdd)


def _largest_scale(model: RobotModel, s: Excitation, shape: np.ndarray, t: np.ndarray
                   ) -> float:
    """The largest common factor of ``shape`` within the limits (bisection to 1e-3)."""
    lo, hi = 0.0, 1.0
    while _limit_check(model, s, hi * shape, t):
        lo, hi = hi, 2.0 * hi
        if hi > 64.0:
            return lo
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        if _limit_check(model, s, mid * shape, t):
            lo = mid
        else:
            hi = mid
    return lo


STRUCTURE_SAMPLES = 200
"""Random states on which the structure of the base parameters is found."""


def structural_base(model: RobotModel):
    """The base parameters of the model's structure (:func:`.dynamics.base_parameters` of the
    regressor on random states near home, every velocity and acceleration present,
    deterministic): which parameters a motion can determine at best, and in which
    combinations. A motion is judged against it (a recording that excites less is not taken
    for a smaller structure)."""
    from .dynamics import base_parameters, inverse_dynamics_regressor

    rng = np.random.default_rng(0)
    n = STRUCTURE_SAMPLES
    x = np.zeros((n, 6))
    x[:, 2] = model.h
    x += rng.uniform(-1, 1, (n, 6)) * [0.03, 0.03, 0.03, 0.1, 0.1, 0.1]
    st = state_from_task(x, rng.normal(size=(n, 6)) * [0.2, 0.2, 0.2, 0.5, 0.5, 0.5],
                         rng.normal(size=(n, 6)) * [1, 1, 1, 3, 3, 3.0])
    return base_parameters(inverse_dynamics_regressor(model, st).force)


def excitation_condition(model: RobotModel, state: PlatformState, base=None) -> float:
    """The condition number of the base regressor of a motion: the columns of ``base``'s
    independent parameters (default :func:`structural_base`), each actuator's rows divided by
    the model's RMS force of that actuator on the motion (as a noise level proportional to
    each actuator's force would weight them), every column scaled to unit length. From the
    eigenvalues of its 15 x 15 Gram matrix (the square of the condition number, ~1e7, is far
    from round-off)."""
    from .dynamics import inverse_dynamics_regressor, parameter_vector
    base = structural_base(model) if base is None else base
    Y = inverse_dynamics_regressor(model, state).force
    f = Y @ parameter_vector(model)
    rms = np.sqrt(np.mean(f * f, axis=0))
    B = base.base_regressor(Y) / np.where(rms > 0, rms, 1.0)[None, :, None]
    G = np.einsum('nki,nkj->ij', B, B)
    d = np.sqrt(np.diag(G))
    ev = np.linalg.eigvalsh(G / np.outer(d, d))
    return float(np.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else math.inf


def design_excitation(model: RobotModel, settings: Excitation = Excitation()
                      ) -> ExcitationMotion:
    """The excitation motion for ``model`` (see :class:`Excitation`): deterministic for a
    seed. Raises ValueError for bad settings or when no candidate fits the limits (a model
    whose home pose is not inside the margins)."""
    settings.check()
    H = settings.harmonics
    w = 2.0 * math.pi / settings.period_s
    P = _rest_projector(H, w)
    n_check = max(600, EXCITATION_SAMPLES_PER_HARMONIC * H)
    t_check = np.arange(n_check) * (settings.period_s / n_check)
    t_cond = np.arange(CONDITION_SAMPLES) * (settings.period_s / CONDITION_SAMPLES)
    rng = np.random.default_rng(settings.seed)
    nominal = np.array(EXCITATION_NOMINAL)
    base = structural_base(model)
    best = None
    for cand in range(settings.candidates):
        k = np.arange(1, H + 1, dtype=float)
        raw = rng.standard_normal((6, 2 * H + 1))
        raw[:, :H] /= k      # smaller amplitudes for higher harmonics: bounded accelerations
        raw[:, H:2 * H] /= k
        shape = raw @ P.T
        x, _, _ = _fourier(shape, settings, t_check)
        peak = np.max(np.abs(x), axis=0)
        shape = shape * (nominal / np.where(peak > 0, peak, 1.0))[:, None]
        limit = _largest_scale(model, settings, shape, t_check)
        if limit <= 0.0:
            continue
        coef = settings.amplitude * limit * shape
        cond = excitation_condition(model, _motion_state(model, settings, coef, t_cond), base)
        if best is None or cond < best.condition:
            best = ExcitationMotion(settings, coef, cond, limit, cand)
    if best is None:
        raise ValueError('no excitation fits the limits: the home pose is not inside the '
                         'stroke, singularity and speed margins')
    return best
