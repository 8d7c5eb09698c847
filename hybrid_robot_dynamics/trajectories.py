"""The paper's reference trajectories (eq. 5) as platform states.

s(t) = 1 - cos(pi t / 3); xG = xG* s, yG = yG* s, zG = h - zG* s, alpha_l = alpha_l* s,
with exact first and second derivatives. The orientation is Q = Rx(a1) Ry(a2) Rz(a3)
(eq. 4); omega = E(alpha) alpha_dot and eps = E alpha_ddot + E_dot alpha_dot in the base
frame (:func:`kinematics.euler_rate_matrix`).
"""

from __future__ import annotations

import math

import numpy as np

from .dynamics import PlatformState
from .kinematics import euler_rate_matrix, euler_to_quaternion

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


def scenario_state(scenario: str, t: np.ndarray, h: float) -> PlatformState:
    """Platform states of a scenario at times t (s), for module height h (m)."""
    return state_from_task(*task_coordinates(scenario, t, h))
