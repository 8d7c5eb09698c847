"""The inverse dynamics' input and output types.

:class:`PlatformState` (the motion of both platforms for N samples), :class:`DynamicsResult`
(the outputs for N samples) and :class:`SampleResult` (the outputs of one sample). Units: m,
m/s, m/s^2, rad/s, rad/s^2, N, W, N m; vectors in the base frame; quaternions (x, y, z, w);
legs in the order A..F (doc/model.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .status import STATE_FIELDS


@dataclass(frozen=True)
class PlatformState:
    """Motion of the two platforms for N samples (all base frame, SI units).

    ``position`` (N, 3) G, m; ``velocity`` (N, 3) G_dot, m/s; ``acceleration`` (N, 3)
    G_ddot, m/s^2 (H moves with G); ``quaternion`` (N, 4) ``q_base_upper`` (x, y, z, w);
    ``angular_velocity`` (N, 3) omega, rad/s; ``angular_acceleration`` (N, 3) eps = d omega /
    dt, rad/s^2. The lower platform never rotates.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    quaternion: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray

    FIELDS = STATE_FIELDS

    def __len__(self) -> int:
        return int(np.shape(self.position)[0])

    def slice(self, sl: slice) -> 'PlatformState':
        """Samples ``sl`` of this state."""
        return PlatformState(*(getattr(self, f)[sl] for f in self.FIELDS))

    @classmethod
    def at_rest(cls, position, quaternion) -> 'PlatformState':
        """Zero velocities and accelerations at the given poses (N, 3) and (N, 4)."""
        G = np.atleast_2d(np.asarray(position, dtype=float))
        z = np.zeros_like(G)
        return cls(G, z, z, np.atleast_2d(np.asarray(quaternion, dtype=float)), z, z)


@dataclass(frozen=True)
class DynamicsResult:
    """Outputs for N samples. ``displacement`` lambda (N, 6) m; ``velocity`` v (N, 6) m/s;
    ``force`` f (N, 6) N (> 0 pushes the leg longer); ``power`` P = f v (N, 6) W;
    ``min_singular_value`` (N,) and ``condition`` (N,) of the normalised twist Jacobian
    (angular columns divided by the platform radius r); ``lock_torque`` tau_lock (N,) N m,
    the moment about +z the translation lock exerts on the lower platform (doc/model.md; zero
    when ``geometry.lower_first_axis`` is ``tangential``, whose legs hold the yaw)."""

    displacement: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    power: np.ndarray
    min_singular_value: np.ndarray
    condition: np.ndarray
    lock_torque: np.ndarray


class SampleResult(NamedTuple):
    """Outputs for one sample, as tuples of six floats in the order A..F (see
    :class:`DynamicsResult` for meanings and units)."""

    displacement: tuple
    velocity: tuple
    force: tuple
    power: tuple
    min_singular_value: float
    condition: float
    lock_torque: float
