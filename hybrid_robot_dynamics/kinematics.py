"""Position-level kinematics: joint positions, leg axes, actuator displacements, Jacobians.

This module owns the inverse kinematics (pose -> strokes) and the Jacobians; the forward
kinematics (strokes -> pose and twist) is :mod:`.forward` (doc/model.md).

Frames and names (written once here, used everywhere; doc/model.md is the reference):

* Base frame O, z up (ROS ``base_link`` by default). Every vector in this library is
  expressed in the base frame unless its name says otherwise.
* ``R_base_upper`` (3, 3) maps upper-platform coordinates to base coordinates
  (``Q = Rx(alpha1) Ry(alpha2) Rz(alpha3)``, paper eq. 4). ``q_base_upper`` is the same
  rotation as a unit quaternion in ROS order (x, y, z, w).
* ``p_G_in_base``: centre G of the lower platform; H = G + (0, 0, h).
* Task coordinates ``x = (xG, yG, zG, alpha1, alpha2, alpha3)`` (m, rad). The twist of the
  platforms is ``(G_dot, omega)`` with omega the upper platform's angular velocity in the
  base frame (6-vectors: linear first).
* Legs in the order A, B, C (lower 3-UPU module) then D, E, F (upper 3-UPS module); arrays
  have a leading sample axis N and a legs axis of 6.

Batch functions take ``(N, ...)`` arrays; add a leading axis for one sample.
"""

from __future__ import annotations

import numpy as np

from .model import RobotModel

VERTICAL_TOL = 1e-6
"""A leg whose axis has a horizontal part smaller than this (sin of its angle to the vertical)
is vertical: the U joint's second axis n = z x u / |z x u| is undefined there."""


def quaternion_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of unit quaternions (N, 4) in ROS order (x, y, z, w)."""
    q = np.asarray(q_xyzw, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def euler_to_matrix(alpha: np.ndarray) -> np.ndarray:
    """``R_base_upper = Rx(a1) Ry(a2) Rz(a3)`` (N, 3, 3) for angles (N, 3) in rad (eq. 4)."""
    a = np.asarray(alpha, dtype=float)
    c1, s1 = np.cos(a[..., 0]), np.sin(a[..., 0])
    c2, s2 = np.cos(a[..., 1]), np.sin(a[..., 1])
    c3, s3 = np.cos(a[..., 2]), np.sin(a[..., 2])
    out = np.empty(a.shape[:-1] + (3, 3))
    out[..., 0, 0] = c2 * c3
    out[..., 0, 1] = -c2 * s3
    out[..., 0, 2] = s2
    out[..., 1, 0] = c1 * s3 + s1 * s2 * c3
    out[..., 1, 1] = c1 * c3 - s1 * s2 * s3
    out[..., 1, 2] = -s1 * c2
    out[..., 2, 0] = s1 * s3 - c1 * s2 * c3
    out[..., 2, 1] = s1 * c3 + c1 * s2 * s3
    out[..., 2, 2] = c1 * c2
    return out


def euler_to_quaternion(alpha: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4), order (x, y, z, w), of ``Rx(a1) Ry(a2) Rz(a3)``."""
    a = np.asarray(alpha, dtype=float)
    c1, s1 = np.cos(a[..., 0] / 2), np.sin(a[..., 0] / 2)
    c2, s2 = np.cos(a[..., 1] / 2), np.sin(a[..., 1] / 2)
    c3, s3 = np.cos(a[..., 2] / 2), np.sin(a[..., 2] / 2)
    # qx(a1) * qy(a2) * qz(a3), Hamilton product
    w = c1 * c2 * c3 - s1 * s2 * s3
    x = s1 * c2 * c3 + c1 * s2 * s3
    y = c1 * s2 * c3 - s1 * c2 * s3
    z = c1 * c2 * s3 + s1 * s2 * c3
    return np.stack([x, y, z, w], axis=-1)


def euler_rate_matrix(alpha: np.ndarray) -> np.ndarray:
    """``E`` (N, 3, 3) with omega = E @ alpha_dot for ``Q = Rx(a1) Ry(a2) Rz(a3)``.

    Columns: x, Rx(a1) y, Rx(a1) Ry(a2) z, all in the base frame.
    """
    a = np.asarray(alpha, dtype=float)
    c1, s1 = np.cos(a[..., 0]), np.sin(a[..., 0])
    c2, s2 = np.cos(a[..., 1]), np.sin(a[..., 1])
    out = np.zeros(a.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1.0
    out[..., 1, 1] = c1
    out[..., 2, 1] = s1
    out[..., 0, 2] = s2
    out[..., 1, 2] = -s1 * c2
    out[..., 2, 2] = c1 * c2
    return out


def joint_positions(model: RobotModel, p_G_in_base: np.ndarray,
                    R_base_upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Base joints S1 and platform joints S4 (each (N, 6, 3), base frame, m).

    Lower legs: S1 = R (cos a, sin a, 0), S4 = G + r (cos(a+nu), sin(a+nu), 0).
    Upper legs: S1 = G + R (cos a, sin a, 0), S4 = H + Q r (cos(a+nu), sin(a+nu), 0).
    """
    G = np.asarray(p_G_in_base, dtype=float)
    Q = np.asarray(R_base_upper, dtype=float)
    n = G.shape[0]
    S1 = np.empty((n, 6, 3))
    S4 = np.empty((n, 6, 3))
    b, p = model.base_offsets, model.platform_offsets
    S1[:, :3] = b[:3]
    S1[:, 3:] = G[:, None, :] + b[3:]
    S4[:, :3] = G[:, None, :] + p[:3]
    H = G + np.array([0.0, 0.0, model.h])
    S4[:, 3:] = H[:, None, :] + np.einsum('nij,kj->nki', Q, p[3:])
    return S1, S4


def leg_axes(model: RobotModel, p_G_in_base: np.ndarray, R_base_upper: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Leg lengths L (N, 6) m, unit axes u (N, 6, 3) from S1 to S4, and lambda (N, 6) m.

    lambda = L - h / sin(beta), zero at home; it grows when the leg lengthens.
    """
    S1, S4 = joint_positions(model, p_G_in_base, R_base_upper)
    d = S4 - S1
    L = np.linalg.norm(d, axis=-1)
    return L, d / L[..., None], L - model.L0


def displacements(model: RobotModel, p_G_in_base: np.ndarray,
                  R_base_upper: np.ndarray) -> np.ndarray:
    """Actuator displacements lambda (N, 6), m, order A..F."""
    return leg_axes(model, p_G_in_base, R_base_upper)[2]


def jacobian_twist(model: RobotModel, p_G_in_base: np.ndarray,
                   R_base_upper: np.ndarray) -> np.ndarray:
    """Twist Jacobian (N, 6, 6): lambda_dot = J @ (G_dot, omega), omega in the base frame.

    Block diagonal: lower legs depend on G only (row = u_i, m/m), upper legs on the upper
    platform's orientation only (row = (S4_j - H) x u_j, m/rad).
    """
    G = np.asarray(p_G_in_base, dtype=float)
    Q = np.asarray(R_base_upper, dtype=float)
    _, u, _ = leg_axes(model, G, Q)
    q = np.einsum('nij,kj->nki', Q, model.platform_offsets[3:])
    J = np.zeros(G.shape[:1] + (6, 6))
    J[:, :3, :3] = u[:, :3]
    J[:, 3:, 3:] = np.cross(q, u[:, 3:])
    return J


def jacobian(model: RobotModel, p_G_in_base: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """``J_lambda = d lambda / d x`` (N, 6, 6) for task coordinates x = (G, alpha1..3)."""
    R = euler_to_matrix(alpha)
    Jt = jacobian_twist(model, p_G_in_base, R)
    Jt[:, 3:, 3:] = Jt[:, 3:, 3:] @ euler_rate_matrix(alpha)
    return Jt


def normalized_singular_values(model: RobotModel, J_twist: np.ndarray) -> np.ndarray:
    """Singular values (N, 6), descending, of the normalised twist Jacobian: the angular
    columns divided by the platform radius r (so both blocks are dimensionless)."""
    Jn = np.array(J_twist, dtype=float)
    Jn[..., 3:] /= model.r
    return np.linalg.svd(Jn, compute_uv=False)
