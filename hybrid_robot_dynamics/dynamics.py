"""Inverse dynamics: platform motion in; actuator displacements, velocities, forces and powers out.

Method (doc/model.md, "Inverse dynamics"): virtual power with the generalized speeds
(G_dot, omega). For every body the inertia-plus-gravity load (m (a_c - g), I_c eps +
omega x I_c omega) is paired with its partial velocities; actuator force f_k (> 0 pushes the
leg longer) pairs with lambda_dot_k. The result is J_twist^T f = F with J_twist block diagonal
(see :func:`kinematics.jacobian_twist`), so it splits into two 3x3 systems:

* rotation (upper legs D, E, F only):
  sum_j f_j (q_j x u_j) = I_p eps + omega x I_p omega + sum_j q_j x W_j
* translation (lower legs A, B, C):
  sum_i f_i u_i = (m_lower + m_upper)(G_ddot - g) + sum_i W_i + sum_j T_j

where q_j = S4_j - H, W is the load a leg passes to its platform joint S4, and T is the leg's
total inertia-plus-gravity force (all of it reaches G, because an upper leg's base joint rides
on the lower platform). This is the paper's eqs. (9)-(15) recast; it keeps the upper
platform's omega x J omega and the U-joint-enforced spin of each leg, both of which the paper
drops or leaves implicit.

Leg model (per leg, given S1, S4 and their motion): u = (S4 - S1)/L, the leg frame
[u, n, w] with n = z x u / |z x u|, w = u x n. The leg (cylinder and piston together) turns
with omega_leg = u x u_dot + u_z phi_dot u, phi the azimuth of u (the cross turns about z with
phi_dot). The cross is a point mass m1 at S1 with inertia J1_zz about z.

One assembly (:func:`_assemble`: state checks, the legs' loads from the per-leg kernel
:func:`_leg_loads`, workspace checks, the two balances, conditioning and the singularity check,
the two solves, tau_lock, the output check) is written once on plain components. It runs on
Python floats for one sample (:func:`inverse_dynamics_one`, the node's path) and on numpy rows
for a batch (:func:`inverse_dynamics_status`, :func:`inverse_dynamics`), so both paths run the
same algebra and the same checks in the same order. The one-sample path raises the first
failed check as a :class:`HybridRobotError`; the batch gives every sample a status
(:class:`DynamicsStatus`) whose error for a bad sample is that same error.

Units: m, m/s, m/s^2, rad/s, rad/s^2, N, W. Arrays: sample axis N first, legs axis of 6 in the
order A..F, 3-vectors in the base frame, quaternions (x, y, z, w).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple, Sequence

import numpy as np

from .errors import HybridRobotError, SingularConfigurationError, StateError, WorkspaceError
from .kinematics import VERTICAL_TOL
from .model import LEG_NAMES, RobotModel

QUATERNION_NORM_TOL = 1e-6
"""A quaternion whose norm differs from 1 by more than this is rejected (never renormalised);
within it, the quaternion is divided by its norm to remove round-off."""

MIN_SINGULAR_VALUE = 1e-6
"""Poses whose normalised twist Jacobian has a smallest singular value below this are
singular (:class:`SingularConfigurationError`)."""

BATCH_CHUNK = 4096
"""Samples processed per pass of the batch kernel (keeps temporaries in cache)."""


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

    FIELDS = ('position', 'velocity', 'acceleration', 'quaternion', 'angular_velocity',
              'angular_acceleration')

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


def _leg_loads(sqrt, k, axis, dx, dy, dz, vx, vy, vz, ax, ay, az, bx, by, bz):
    """Loads of one leg (or of arrays of legs) from its end-point motion.

    ``axis``: None for the base-frame vertical z (every leg of the paper's robot), else
    (kx, ky, kz), the unit first axis of the leg's base U joint; the cross turns about it.
    d = S4 - S1 (dx, dy, dz), its rate d_dot (vx, vy, vz) and acceleration d_ddot
    (ax, ay, az); b = acceleration of S1 (bx, by, bz). Returns ``(L, L_dot, u, W, T, rho)``
    flattened to components: leg length and rate, axis u, the load W the leg passes to S4
    (its share of the generalized force of a motion of S4), the leg's total
    inertia-plus-gravity force T, and rho = |k x u|.
    """
    m1, m2, m3, Au, An, Aw, J1z, gx, gy, gz, hl2, hl3 = k
    L = sqrt(dx * dx + dy * dy + dz * dz)
    # "+ 1e-300" changes nothing for any leg inside the workspace; it keeps a collapsed or
    # vertical leg from dividing by zero so that the caller's workspace check can name it
    iL = 1.0 / (L + 1e-300)
    ux = dx * iL
    uy = dy * iL
    uz = dz * iL
    Ld = ux * vx + uy * vy + uz * vz
    udx = (vx - Ld * ux) * iL
    udy = (vy - Ld * uy) * iL
    udz = (vz - Ld * uz) * iL
    Ldd = (vx * vx + vy * vy + vz * vz - Ld * Ld) * iL + ux * ax + uy * ay + uz * az
    t = 2.0 * Ld
    uddx = (ax - Ldd * ux - t * udx) * iL
    uddy = (ay - Ldd * uy - t * udy) * iL
    uddz = (az - Ldd * uz - t * udz) * iL
    # leg frame: n = k x u / rho, w = u x n = (k - (k.u) u) / rho
    if axis is None:  # k = z: the same formulas with the zeros left out
        ua = uz
        rho = sqrt(ux * ux + uy * uy)
        ir = 1.0 / (rho + 1e-300)
        nx = -uy * ir
        ny = ux * ir
        nz = 0.0
        wx = -ua * ux * ir
        wy = -ua * uy * ir
        wz = rho
    else:
        kx, ky, kz = axis
        ua = kx * ux + ky * uy + kz * uz
        cx = ky * uz - kz * uy
        cy = kz * ux - kx * uz
        cz = kx * uy - ky * ux
        rho = sqrt(cx * cx + cy * cy + cz * cz)
        ir = 1.0 / (rho + 1e-300)
        nx = cx * ir
        ny = cy * ir
        nz = cz * ir
        wx = (kx - ua * ux) * ir
        wy = (ky - ua * uy) * ir
        wz = (kz - ua * uz) * ir
    un = nx * udx + ny * udy + nz * udz
    uw = wx * udx + wy * udy + wz * udz
    n_udd = nx * uddx + ny * uddy + nz * uddz
    w_udd = wx * uddx + wy * uddy + wz * uddz
    # rate and acceleration of the cross about k
    phid = un * ir
    phidd = (n_udd + 2.0 * un * ua * uw * ir) * ir
    # leg angular velocity / acceleration in the leg frame [u, n, w]
    om_u = ua * phid
    om_n = -uw
    om_w = un
    ep_u = uw * un + ua * phidd
    ep_n = om_u * un - w_udd
    ep_w = n_udd + om_u * uw
    # Euler's equations for the summed central inertias of cylinder and piston
    Mu = Au * ep_u + (Aw - An) * om_n * om_w
    Mn = An * ep_n + (Au - Aw) * om_w * om_u
    Mw = Aw * ep_w + (An - Au) * om_u * om_n
    # inertia-plus-gravity forces: cross (at S1), cylinder, piston
    ex = bx - gx
    ey = by - gy
    ez = bz - gz
    F2x = m2 * (ex + hl2 * uddx)
    F2y = m2 * (ey + hl2 * uddy)
    F2z = m2 * (ez + hl2 * uddz)
    F3x = m3 * (ex + ax - hl3 * uddx)
    F3y = m3 * (ey + ay - hl3 * uddy)
    F3z = m3 * (ez + az - hl3 * uddz)
    Tx = m1 * ex + F2x + F3x
    Ty = m1 * ey + F2y + F3y
    Tz = m1 * ez + F2z + F3z
    # load at S4 in the leg frame
    F3n = F3x * nx + F3y * ny + F3z * nz
    F3w = F3x * wx + F3y * wy + F3z * wz
    Wu = F3x * ux + F3y * uy + F3z * uz
    Wn = F3n + (hl2 * (F2x * nx + F2y * ny + F2z * nz) - hl3 * F3n + Mw
                + (ua * Mu + J1z * phidd) * ir) * iL
    Ww = F3w + (hl2 * (F2x * wx + F2y * wy + F2z * wz) - hl3 * F3w - Mn) * iL
    Wx = Wu * ux + Wn * nx + Ww * wx
    Wy = Wu * uy + Wn * ny + Ww * wy
    Wz = Wu * uz + Wn * nz + Ww * wz
    return L, Ld, ux, uy, uz, Wx, Wy, Wz, Tx, Ty, Tz, rho



def _sym3_closed_form(ops, a11, a22, a33, a12, a13, a23):
    """Largest and smallest eigenvalue of a symmetric 3x3 matrix in closed form (Smith
    1961), with the trigonometric argument r and p2 (6 p^2) for :func:`_sym3_refine`.

    Accurate to round-off when |r| < :data:`_CLOSED_FORM_R`; nearer +-1 two eigenvalues
    (nearly) coincide and acos loses up to half the digits of that pair. ``ops`` = (sqrt,
    acos, cos, clip, where, logical and, logical not): math or numpy versions.
    """
    sqrt, acos, cos, clip = ops[:4]
    q = (a11 + a22 + a33) / 3.0
    b11 = a11 - q
    b22 = a22 - q
    b33 = a33 - q
    p1 = a12 * a12 + a13 * a13 + a23 * a23
    p2 = b11 * b11 + b22 * b22 + b33 * b33 + 2.0 * p1
    p = sqrt(p2 / 6.0 + 1e-300)
    ip = 1.0 / p
    r = 0.5 * (b11 * (b22 * b33 - a23 * a23) - a12 * (a12 * b33 - a23 * a13)
               + a13 * (a12 * a23 - b22 * a13)) * ip * ip * ip
    phi = acos(clip(r, -1.0, 1.0)) / 3.0
    top = q + 2.0 * p * cos(phi)
    bottom = q + 2.0 * p * cos(phi + 2.0943951023931957)
    return top, bottom, r, p2


def _sym3_refine(ops, a11, a22, a33, a12, a13, a23, top, bottom, r, p2):
    """Largest and smallest eigenvalue, accurate to round-off also for a (nearly) repeated
    pair: keep the isolated eigenvalue from the closed form (the largest when r >= 0, else
    the smallest), deflate with its eigenvector (a cross product of two rows of A - lambda I,
    well conditioned because lambda is isolated) and take the pair from the 2x2 restriction
    of A to the orthogonal plane."""
    sqrt, _, _, _, where, land, lnot = ops
    upper = r >= 0.0
    iso = where(upper, top, bottom)
    # eigenvector of the isolated eigenvalue: the longest cross product of rows of A - iso I
    m11 = a11 - iso
    m22 = a22 - iso
    m33 = a33 - iso
    c1x = a12 * a23 - a13 * m22        # row1 x row2
    c1y = a13 * a12 - m11 * a23
    c1z = m11 * m22 - a12 * a12
    c2x = a12 * m33 - a13 * a23        # row1 x row3
    c2y = a13 * a13 - m11 * m33
    c2z = m11 * a23 - a12 * a13
    c3x = m22 * m33 - a23 * a23        # row2 x row3
    c3y = a23 * a13 - a12 * m33
    c3z = a12 * a23 - m22 * a13
    n1 = c1x * c1x + c1y * c1y + c1z * c1z
    n2 = c2x * c2x + c2y * c2y + c2z * c2z
    n3 = c3x * c3x + c3y * c3y + c3z * c3z
    pick1 = land(n1 >= n2, n1 >= n3)
    pick2 = n2 >= n3
    vx = where(pick1, c1x, where(pick2, c2x, c3x))
    vy = where(pick1, c1y, where(pick2, c2y, c3y))
    vz = where(pick1, c1z, where(pick2, c2z, c3z))
    nv = where(pick1, n1, where(pick2, n2, n3))
    iv = 1.0 / sqrt(nv + 1e-300)
    vx = vx * iv
    vy = vy * iv
    vz = vz * iv
    # orthonormal basis (e1, e2) of the plane orthogonal to v
    small_x = vx * vx < 0.5
    tx = where(small_x, 1.0, 0.0)
    ty = 1.0 - tx
    e1x = vy * 0.0 - vz * ty           # v x t with t = x or y axis
    e1y = vz * tx
    e1z = vx * ty - vy * tx
    ie = 1.0 / sqrt(e1x * e1x + e1y * e1y + e1z * e1z + 1e-300)
    e1x = e1x * ie
    e1y = e1y * ie
    e1z = e1z * ie
    e2x = vy * e1z - vz * e1y
    e2y = vz * e1x - vx * e1z
    e2z = vx * e1y - vy * e1x
    A1x = a11 * e1x + a12 * e1y + a13 * e1z
    A1y = a12 * e1x + a22 * e1y + a23 * e1z
    A1z = a13 * e1x + a23 * e1y + a33 * e1z
    d11 = e1x * A1x + e1y * A1y + e1z * A1z
    d12 = e2x * A1x + e2y * A1y + e2z * A1z
    d22 = (e2x * (a11 * e2x + a12 * e2y + a13 * e2z) + e2y * (a12 * e2x + a22 * e2y + a23 * e2z)
           + e2z * (a13 * e2x + a23 * e2y + a33 * e2z))
    mid = 0.5 * (d11 + d22)
    half = 0.5 * (d11 - d22)
    rad = sqrt(half * half + d12 * d12)
    # a (nearly) triple eigenvalue has no usable eigenvector, but there the closed form is
    # accurate relative to the eigenvalues themselves
    usable = nv > 1e-24 * (p2 * p2 + 1e-300) * p2
    return (where(land(usable, upper), top, where(usable, mid + rad, top)),
            where(land(usable, lnot(upper)), bottom, where(usable, mid - rad, bottom)))


def _fclip(x, lo, hi):
    return lo if x < lo else hi if x > hi else x


def _fwhere(cond, a, b):
    return a if cond else b


_FLOAT_OPS = (math.sqrt, math.acos, math.cos, _fclip, _fwhere, lambda a, b: a and b,
              lambda a: not a)
_ARRAY_OPS = (np.sqrt, np.arccos, np.cos, np.clip, np.where, np.logical_and, np.logical_not)


def _quaternion_matrix(qx, qy, qz, qw):
    """R_base_upper (9 components, row-major) of a unit quaternion (x, y, z, w)."""
    return (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw),
            2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw),
            2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy))


def _upper_leg_motion(Q, px, py, wx, wy, wz, ex, ey, ez):
    """q = S4 - H = Q (px, py, 0), d_dot = omega x q, d_ddot = eps x q + omega x (omega x q)."""
    Q00, Q01, _, Q10, Q11, _, Q20, Q21, _ = Q
    qjx = Q00 * px + Q01 * py
    qjy = Q10 * px + Q11 * py
    qjz = Q20 * px + Q21 * py
    vx = wy * qjz - wz * qjy
    vy = wz * qjx - wx * qjz
    vz = wx * qjy - wy * qjx
    return (qjx, qjy, qjz, vx, vy, vz, ey * qjz - ez * qjy + wy * vz - wz * vy,
            ez * qjx - ex * qjz + wz * vx - wx * vz, ex * qjy - ey * qjx + wx * vy - wy * vx)


def _platform_moment(Q, J, wx, wy, wz, ex, ey, ez):
    """Q (Jp eps_p + omega_p x Jp omega_p) with eps_p = Q^T eps, omega_p = Q^T omega: the
    upper platform's inertia moment about H, base frame (full Euler equation)."""
    Q00, Q01, Q02, Q10, Q11, Q12, Q20, Q21, Q22 = Q
    J1, J2, J3 = J
    op1 = Q00 * wx + Q10 * wy + Q20 * wz
    op2 = Q01 * wx + Q11 * wy + Q21 * wz
    op3 = Q02 * wx + Q12 * wy + Q22 * wz
    m1 = J1 * (Q00 * ex + Q10 * ey + Q20 * ez) + (J3 - J2) * op2 * op3
    m2 = J2 * (Q01 * ex + Q11 * ey + Q21 * ez) + (J1 - J3) * op3 * op1
    m3 = J3 * (Q02 * ex + Q12 * ey + Q22 * ez) + (J2 - J1) * op1 * op2
    return (Q00 * m1 + Q01 * m2 + Q02 * m3, Q10 * m1 + Q11 * m2 + Q12 * m3,
            Q20 * m1 + Q21 * m2 + Q22 * m3)


def _solve3(cx, cy, cz, Fx, Fy, Fz):
    """Cramer solve of sum_k f_k c_k = F for three columns c_k = (cx[k], cy[k], cz[k]) (floats,
    or rows of (3, n) arrays). Call only for a non-singular system (checked before)."""
    c12x = cy[1] * cz[2] - cz[1] * cy[2]
    c12y = cz[1] * cx[2] - cx[1] * cz[2]
    c12z = cx[1] * cy[2] - cy[1] * cx[2]
    c20x = cy[2] * cz[0] - cz[2] * cy[0]
    c20y = cz[2] * cx[0] - cx[2] * cz[0]
    c20z = cx[2] * cy[0] - cy[2] * cx[0]
    c01x = cy[0] * cz[1] - cz[0] * cy[1]
    c01y = cz[0] * cx[1] - cx[0] * cz[1]
    c01z = cx[0] * cy[1] - cy[0] * cx[1]
    idet = 1.0 / (cx[0] * c12x + cy[0] * c12y + cz[0] * c12z)
    return ((Fx * c12x + Fy * c12y + Fz * c12z) * idet,
            (Fx * c20x + Fy * c20y + Fz * c20z) * idet,
            (Fx * c01x + Fy * c01y + Fz * c01z) * idet)


def _block_spectrum(sqrt, eigs, cx, cy, cz, scale):
    """For the block J with rows c_k scaled by sqrt(scale): the largest and smallest
    eigenvalue of J J^T, the middle one, and det J.

    The smallest singular value is best taken as |det J| / sqrt(largest * middle)
    (:func:`_smallest_singular`): det J from the triple product carries an absolute error of
    about eps, so sigma_min gets a relative error of about eps * condition, where the smallest
    eigenvalue of J J^T would give eps * condition^2."""
    g = _gram(cx, cy, cz, scale)
    emax, emin = eigs(*g)
    det = (cx[0] * (cy[1] * cz[2] - cz[1] * cy[2]) + cy[0] * (cz[1] * cx[2] - cx[1] * cz[2])
           + cz[0] * (cx[1] * cy[2] - cy[1] * cx[2])) * (scale * sqrt(scale))
    return emax, emin, g[0] + g[1] + g[2] - emax - emin, det


def _smallest_singular_float(emax, emin, mid, det):
    if mid > 1e-12 * emax:
        return abs(det) / math.sqrt(emax * mid)
    return math.sqrt(emin) if emin > 0.0 else 0.0  # two (nearly) zero singular values


def _smallest_singular_array(emax, emin, mid, det):
    ok = mid > 1e-12 * emax
    return np.where(ok, np.abs(det) / np.sqrt(np.where(ok, emax * mid, 1.0)),
                    np.sqrt(np.maximum(emin, 0.0)))


def _gram(cx, cy, cz, scale):
    """The six distinct entries of scale * J J^T, J's rows c_k = (cx[k], cy[k], cz[k])."""
    x0, x1, x2 = cx[0], cx[1], cx[2]
    y0, y1, y2 = cy[0], cy[1], cy[2]
    z0, z1, z2 = cz[0], cz[1], cz[2]
    return (scale * (x0 * x0 + y0 * y0 + z0 * z0), scale * (x1 * x1 + y1 * y1 + z1 * z1),
            scale * (x2 * x2 + y2 * y2 + z2 * z2), scale * (x0 * x1 + y0 * y1 + z0 * z1),
            scale * (x0 * x2 + y0 * y2 + z0 * z2), scale * (x1 * x2 + y1 * y2 + z1 * z2))



_CLOSED_FORM_R = 1.0 - 1e-6
"""|r| below this: the closed form's eigenvalues are accurate to about 1e-13 of their spread
(the error of r, a few eps, grows by 1/sqrt(1 - r^2) <= 710 through acos); above it two
eigenvalues nearly coincide and :func:`_sym3_refine` takes over."""


def _sym3_extreme_eigs_float(a11, a22, a33, a12, a13, a23):
    top, bottom, r, p2 = _sym3_closed_form(_FLOAT_OPS, a11, a22, a33, a12, a13, a23)
    if -_CLOSED_FORM_R < r < _CLOSED_FORM_R:
        return top, bottom
    return _sym3_refine(_FLOAT_OPS, a11, a22, a33, a12, a13, a23, top, bottom, r, p2)


def _sym3_extreme_eigs_array(a11, a22, a33, a12, a13, a23):
    top, bottom, r, p2 = _sym3_closed_form(_ARRAY_OPS, a11, a22, a33, a12, a13, a23)
    near = np.abs(r) >= _CLOSED_FORM_R
    if near.any():
        idx = np.nonzero(near)[0]
        top = top.copy()
        bottom = bottom.copy()
        top[idx], bottom[idx] = _sym3_refine(
            _ARRAY_OPS, *(a[idx] for a in (a11, a22, a33, a12, a13, a23, top, bottom, r, p2)))
    return top, bottom



# ---------------------------------------------------------------------------------------------
# Per-sample statuses.

OK = 0
NOT_FINITE = 1
"""A state field has a NaN or inf (``index``: the field, in :attr:`PlatformState.FIELDS`)."""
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


class _Failed(Exception):
    """One sample failed a check (the one-sample path; turned into a HybridRobotError)."""

    def __init__(self, code, index, value):
        super().__init__()
        self.code = code
        self.index = index
        self.value = value


def _fail_first(bad, code, index, value):
    """The one-sample path's check: the first failed check ends the sample."""
    if bad:
        raise _Failed(code, index, value)


class FirstFailures:
    """A batch's checks (the dynamics' here, the limits' in :mod:`.limits`): called as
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


def _status_error(model: RobotModel, code: int, index: int, value: float, sample: int,
                  fields) -> Exception:
    """The :class:`HybridRobotError` of a failed check. ``fields``: the sample's six state
    fields as given (before the quaternion is normalised)."""
    leg = None if not 0 <= index < 6 else LEG_NAMES[index]
    if code == NOT_FINITE:
        return StateError(PlatformState.FIELDS[index], list(fields[index]), 'not finite',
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
    """Per-sample statuses of :func:`inverse_dynamics_status` for N samples.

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
        return _status_error(self.model, c, int(self.index[i]), float(self.value[i]), int(i),
                             tuple(a[i].tolist() for a in self.fields))

    def first_error(self) -> HybridRobotError | None:
        """The error of the first bad sample, or None."""
        bad = np.flatnonzero(self.code != OK)
        return self.error(int(bad[0])) if bad.size else None

    def errors(self) -> list[tuple[int, HybridRobotError]]:
        """``[(i, error)]`` of every bad sample, in sample order."""
        return [(int(i), self.error(int(i))) for i in np.flatnonzero(self.code != OK)]


# ---------------------------------------------------------------------------------------------
# The one assembly: loads -> checks -> balances -> solve -> tau_lock, on Python floats (one
# sample) or on numpy rows (a batch chunk). The per-leg kernel runs on a group of three legs
# at once in the batch form ((3, n) arrays) and on each leg in the float form; the assembly
# then sees every quantity per leg, a float or a row (n,).

class _Ops:
    """The primitives the assembly needs, in one form (floats or arrays)."""

    def __init__(self, *, form, sqrt, isfinite, lnot, all_, where, eigs, smallest, legs):
        self.form = form
        self.sqrt = sqrt
        self.isfinite = isfinite
        self.lnot = lnot
        self.all = all_
        self.where = where
        self.eigs = eigs
        self.smallest = smallest
        self.legs = legs


def _legs_float(leg, constants):
    """Run ``leg`` on each of three legs' constants: its components per leg."""
    a, b, c = constants
    return leg(*a), leg(*b), leg(*c)


def _legs_array(leg, constants):
    """Run ``leg`` once on (3, 1) columns of constants, for all three legs at once: the
    components per leg, as rows (n,) of the (3, n) results."""
    return tuple(zip(*leg(*constants)))


def _identity(x):
    return x


def _not(x):
    return not x


_FLOAT = _Ops(form=0, sqrt=math.sqrt, isfinite=math.isfinite, lnot=_not, all_=_identity,
              where=_fwhere, eigs=_sym3_extreme_eigs_float, smallest=_smallest_singular_float,
              legs=_legs_float)
_ARRAY = _Ops(form=1, sqrt=np.sqrt, isfinite=np.isfinite, lnot=np.logical_not, all_=np.all,
              where=np.where, eigs=_sym3_extreme_eigs_array, smallest=_smallest_singular_array,
              legs=_legs_array)


def _assemble(o: _Ops, model: RobotModel, check, Gx, Gy, Gz, vGx, vGy, vGz, aGx, aGy, aGz,
              qx, qy, qz, qw, wx, wy, wz, ex, ey, ez):
    """One pass of the inverse dynamics over one sample (floats) or a chunk (rows (n,)).

    ``check(bad, code, index, value)`` is called for every check in the documented order
    (:data:`STATUS_NAMES`); the one-sample path's ends the sample at the first failure, the
    batch's records it per sample and goes on (the failed samples' outputs are then
    meaningless). Returns (lambda, v, f, P) as 6-tuples and sigma_min, condition, tau_lock.
    """
    kc = model.kernel
    sqrt = o.sqrt
    isfinite = o.isfinite
    lnot = o.lnot
    # 1. the state: every value finite (one sum is finite when every term is, and a sum
    # that overflows only sends us to the detailed check), the quaternion a unit one
    if not o.all(isfinite(Gx + Gy + Gz + vGx + vGy + vGz + aGx + aGy + aGz + qx + qy + qz + qw
                          + wx + wy + wz + ex + ey + ez)):
        for f, comps in enumerate(((Gx, Gy, Gz), (vGx, vGy, vGz), (aGx, aGy, aGz),
                                   (qx, qy, qz, qw), (wx, wy, wz), (ex, ey, ez))):
            fin = isfinite(comps[0])
            for c in comps[1:]:
                fin = fin & isfinite(c)
            check(lnot(fin), NOT_FINITE, f, math.nan)
    qn = sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    check(abs(qn - 1.0) > QUATERNION_NORM_TOL, NOT_UNIT_QUATERNION, 3, qn)
    qx = qx / qn
    qy = qy / qn
    qz = qz / qn
    qw = qw / qn
    Q = _quaternion_matrix(qx, qy, qz, qw)

    # 2. the legs' loads
    k = kc.leg
    h = model.h

    def lower_leg(cx, cy, axis):
        return _leg_loads(sqrt, k, axis, Gx + cx, Gy + cy, Gz, vGx, vGy, vGz, aGx, aGy, aGz,
                          0.0, 0.0, 0.0)

    def upper_leg(px, py, bx, by, axis):
        qjx, qjy, qjz, vx, vy, vz, ddx, ddy, ddz = _upper_leg_motion(
            Q, px, py, wx, wy, wz, ex, ey, ez)
        return _leg_loads(sqrt, k, axis, qjx - bx, qjy - by, h + qjz, vx, vy, vz, ddx, ddy,
                          ddz, aGx, aGy, aGz) + (qjx, qjy, qjz)

    if o.form:
        lower_c, upper_c = kc.lower_array, kc.upper_array
    else:
        lower_c, upper_c = kc.lower_float, kc.upper_float
    ((LA, vA, uxA, uyA, uzA, WxA, WyA, WzA, _, _, _, rA),
     (LB, vB, uxB, uyB, uzB, WxB, WyB, WzB, _, _, _, rB),
     (LC, vC, uxC, uyC, uzC, WxC, WyC, WzC, _, _, _, rC)) = o.legs(lower_leg, lower_c)
    ((LD, vD, uxD, uyD, uzD, WxD, WyD, WzD, TxD, TyD, TzD, rD, qxD, qyD, qzD),
     (LE, vE, uxE, uyE, uzE, WxE, WyE, WzE, TxE, TyE, TzE, rE, qxE, qyE, qzE),
     (LF, vF, uxF, uyF, uzF, WxF, WyF, WzF, TxF, TyF, TzF, rF, qxF, qyF, qzF)
     ) = o.legs(upper_leg, upper_c)

    # 3. the workspace: every piston inside its cylinder, no leg vertical
    L0 = model.L0
    lo, hi = model.stroke_min, model.stroke_max
    lam = (LA - L0, LB - L0, LC - L0, LD - L0, LE - L0, LF - L0)
    lA, lB, lC, lD, lE, lF = lam
    vt = VERTICAL_TOL
    inside = ((lA >= lo) & (lA <= hi) & (rA >= vt) & (lB >= lo) & (lB <= hi) & (rB >= vt)
              & (lC >= lo) & (lC <= hi) & (rC >= vt) & (lD >= lo) & (lD <= hi) & (rD >= vt)
              & (lE >= lo) & (lE <= hi) & (rE >= vt) & (lF >= lo) & (lF <= hi) & (rF >= vt))
    if not o.all(inside):
        for i, (lam_i, rho_i) in enumerate(zip(lam, (rA, rB, rC, rD, rE, rF))):
            check(lnot((lam_i >= lo) & (lam_i <= hi)), STROKE, i, lam_i)
            check(lnot(rho_i >= vt), VERTICAL, i, rho_i)

    # 4. the balances: translation of G (both platforms, every leg; all of an upper leg's
    # load reaches G through the lower platform) and rotation about H (q x W of each upper
    # leg, q = S4 - H, and the platform's own moment)
    gx, gy, gz = model.gravity
    mp = kc.platform_mass
    FGx = mp * (aGx - gx) + (WxA + WxB + WxC) + (TxD + TxE + TxF)
    FGy = mp * (aGy - gy) + (WyA + WyB + WyC) + (TyD + TyE + TyF)
    FGz = mp * (aGz - gz) + (WzA + WzB + WzC) + (TzD + TzE + TzF)
    Mx, My, Mz = _platform_moment(Q, model.platform_inertia, wx, wy, wz, ex, ey, ez)
    MHx = Mx + ((qyD * WzD - qzD * WyD) + (qyE * WzE - qzE * WyE) + (qyF * WzF - qzF * WyF))
    MHy = My + ((qzD * WxD - qxD * WzD) + (qzE * WxE - qxE * WzE) + (qzF * WxF - qxF * WzF))
    MHz = Mz + ((qxD * WyD - qyD * WxD) + (qxE * WyE - qyE * WxE) + (qxF * WyF - qyF * WxF))
    # the blocks' columns: u_i (legs A-C) and a_j = q_j x u_j (legs D-F)
    ux = (uxA, uxB, uxC)
    uy = (uyA, uyB, uyC)
    uz = (uzA, uzB, uzC)
    ax = (qyD * uzD - qzD * uyD, qyE * uzE - qzE * uyE, qyF * uzF - qzF * uyF)
    ay = (qzD * uxD - qxD * uzD, qzE * uxE - qxE * uzE, qzF * uxF - qxF * uzF)
    az = (qxD * uyD - qyD * uxD, qxE * uyE - qyE * uxE, qxF * uyF - qyF * uxF)

    # 5. conditioning of the normalised blocks; a singular pose is refused before solving
    emax_l, *rest = _block_spectrum(sqrt, o.eigs, ux, uy, uz, 1.0)
    smin_l = o.smallest(emax_l, *rest)
    emax_u, *rest = _block_spectrum(sqrt, o.eigs, ax, ay, az, kc.inv_r2)
    smin_u = o.smallest(emax_u, *rest)
    lower_worst = smin_l <= smin_u
    smin = o.where(lower_worst, smin_l, smin_u)
    check(lnot(smin >= MIN_SINGULAR_VALUE), SINGULAR, o.where(lower_worst, 0, 1), smin)

    # 6. the solve, the powers
    f0, f1, f2 = _solve3(ux, uy, uz, FGx, FGy, FGz)
    f3, f4, f5 = _solve3(ax, ay, az, MHx, MHy, MHz)
    P = (f0 * vA, f1 * vB, f2 * vC, f3 * vD, f4 * vE, f5 * vF)
    cond = sqrt(o.where(emax_l > emax_u, emax_l, emax_u)) / smin

    # 7. tau_lock = F_psi - sum_k f_k d lambda_k / d psi, psi a yaw of the lower platform
    # about the vertical through G: it turns the lower legs' S4 (arm p = S4 - G) and the
    # upper legs' S1 (arm b = S1 - G)
    if model.lower_yaw_free:
        (pAx, pAy), (pBx, pBy), (pCx, pCy) = kc.lower_arms
        (bDx, bDy), (bEx, bEy), (bFx, bFy) = kc.upper_arms
        tau = ((WyA * pAx - WxA * pAy - f0 * (uyA * pAx - uxA * pAy))
               + (WyB * pBx - WxB * pBy - f1 * (uyB * pBx - uxB * pBy))
               + (WyC * pCx - WxC * pCy - f2 * (uyC * pCx - uxC * pCy))
               + ((TyD - WyD) * bDx - (TxD - WxD) * bDy - f3 * (uxD * bDy - uyD * bDx))
               + ((TyE - WyE) * bEx - (TxE - WxE) * bEy - f4 * (uxE * bEy - uyE * bEx))
               + ((TyF - WyF) * bFx - (TxF - WxF) * bFy - f5 * (uxF * bFy - uyF * bFx)))
    else:
        tau = 0.0

    # 8. the outputs: six finite values each (one sum, as in step 1)
    check(lnot(isfinite(f0 + f1 + f2 + f3 + f4 + f5 + vA + vB + vC + vD + vE + vF + P[0] + P[1]
                        + P[2] + P[3] + P[4] + P[5] + tau + cond)), OVERFLOW, -1, math.nan)
    return lam, (vA, vB, vC, vD, vE, vF), (f0, f1, f2, f3, f4, f5), P, smin, cond, tau


# ---------------------------------------------------------------------------------------------
# One sample (the node's path): Python floats only.

def inverse_dynamics_one(model: RobotModel, position: Sequence[float],
                         velocity: Sequence[float], acceleration: Sequence[float],
                         quaternion: Sequence[float], angular_velocity: Sequence[float],
                         angular_acceleration: Sequence[float]) -> SampleResult:
    """Inverse dynamics of one sample. Arguments as in :class:`PlatformState` without the
    sample axis (3-sequences; the quaternion (x, y, z, w)). Equal to
    :func:`inverse_dynamics` on the same sample to round-off (the same assembly).

    Raises :class:`StateError`, :class:`WorkspaceError` or
    :class:`SingularConfigurationError` (sample index 0) naming the field and the leg: the
    error :meth:`DynamicsStatus.error` gives for this sample in a batch.
    """
    try:
        Gx, Gy, Gz = map(float, position)
        vGx, vGy, vGz = map(float, velocity)
        aGx, aGy, aGz = map(float, acceleration)
        qx, qy, qz, qw = map(float, quaternion)
        wx, wy, wz = map(float, angular_velocity)
        ex, ey, ez = map(float, angular_acceleration)
    except (TypeError, ValueError):
        _raise_shape_error_one((position, velocity, acceleration, angular_velocity,
                                angular_acceleration), quaternion)
        raise  # pragma: no cover - _raise_shape_error_one always raises
    try:
        lam, vel, force, power, smin, cond, tau = _assemble(
            _FLOAT, model, _fail_first, Gx, Gy, Gz, vGx, vGy, vGz, aGx, aGy, aGz,
            qx, qy, qz, qw, wx, wy, wz, ex, ey, ez)
        return SampleResult(lam, vel, force, power, smin, cond, tau)
    except _Failed as failed:
        code, index, value = failed.code, failed.index, failed.value
    # raised outside the handler: the error keeps no reference to the failed pass
    raise _status_error(model, code, index, value, 0,
                        ((Gx, Gy, Gz), (vGx, vGy, vGz), (aGx, aGy, aGz), (qx, qy, qz, qw),
                         (wx, wy, wz), (ex, ey, ez)))


def _raise_shape_error_one(fields, quaternion):
    names = PlatformState.FIELDS
    values = (fields[0], fields[1], fields[2], quaternion, fields[3], fields[4])
    for name, v in zip(names, values):
        want = 4 if name == 'quaternion' else 3
        try:
            ok = len(v) == want and all(isinstance(float(c), float) for c in v)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise StateError(name, v, f'expected {want} numbers', sample=0)
    raise StateError('state', values, 'malformed state', sample=0)




# ---------------------------------------------------------------------------------------------
# Batch path.

def _state_arrays(state: PlatformState) -> tuple[np.ndarray, ...]:
    """The six fields as float arrays of shapes (N, 3) / (N, 4); :class:`StateError` naming
    the field for a non-numeric field, a wrong shape or a sample count unlike position's."""
    arrays = []
    n = None
    for name in PlatformState.FIELDS:
        want = 4 if name == 'quaternion' else 3
        try:
            a = np.asarray(getattr(state, name), dtype=float)
        except (TypeError, ValueError) as err:
            raise StateError(name, getattr(state, name), 'not numeric') from err
        if a.ndim != 2 or a.shape[1] != want:
            raise StateError(name, a.shape, f'expected shape (N, {want})')
        if n is None:
            n = a.shape[0]
        elif a.shape[0] != n:
            raise StateError(name, a.shape, f'expected {n} samples like position')
        arrays.append(a)
    return tuple(arrays)


def validate_state(state: PlatformState) -> tuple[np.ndarray, ...]:
    """Check shapes, finiteness and unit quaternions; return the six fields as float arrays
    (quaternions divided by their norms). Raises :class:`StateError` naming the field and the
    first bad sample (for finiteness and norms: the errors the dynamics give)."""
    arrays = list(_state_arrays(state))
    for f, a in enumerate(arrays):
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            raise StateError(PlatformState.FIELDS[f], a[i].tolist(), 'not finite', sample=i)
    q = arrays[3]
    norm = np.sqrt(np.einsum('ni,ni->n', q, q))
    bad = np.abs(norm - 1.0) > QUATERNION_NORM_TOL
    if bad.any():
        i = int(np.argmax(bad))
        raise StateError('quaternion', q[i].tolist(),
                         f'not a unit quaternion (norm {norm[i]:.9g})', sample=i)
    arrays[3] = q / norm[:, None]
    return tuple(arrays)


def inverse_dynamics_status(model: RobotModel, state: PlatformState
                            ) -> tuple[DynamicsResult, DynamicsStatus]:
    """Inverse dynamics of N samples with a status per sample instead of an exception.

    Every sample goes through the same assembly as :func:`inverse_dynamics_one`; a sample
    that fails a check (a NaN, a non-unit quaternion, a pose outside the workspace, a
    singular pose, outputs that overflow) gets its status, its outputs are NaN, and the other
    samples are unaffected. Only a malformed state as a whole (a field of the wrong shape or
    sample count) raises :class:`StateError`.
    """
    return _batch(model, state, stop_at_error=False)


def _batch(model: RobotModel, state: PlatformState, stop_at_error: bool
           ) -> tuple[DynamicsResult, DynamicsStatus]:
    """The batch path; with ``stop_at_error`` it stops after the first chunk with a bad
    sample (the outputs and statuses after that chunk are then unset)."""
    arrays = _state_arrays(state)
    n = arrays[0].shape[0]
    out = [np.empty((n, 6)) for _ in range(4)] + [np.empty(n), np.empty(n), np.empty(n)]
    code = np.zeros(n, dtype=np.int8)
    index = np.full(n, -1, dtype=np.int8)
    value = np.full(n, np.nan)
    with np.errstate(all='ignore'):  # failed samples are reported by status, not warnings
        for start in range(0, n, BATCH_CHUNK):
            stop = min(n, start + BATCH_CHUNK)
            rows = [r for a in arrays for r in np.ascontiguousarray(a[start:stop].T)]
            checks = FirstFailures(stop - start)
            lam, vel, force, power, smin, cond, tau = _assemble(_ARRAY, model, checks, *rows)
            for o, cols in zip(out, (lam, vel, force, power)):
                block = o[start:stop]
                for j in range(6):
                    block[:, j] = cols[j]
            out[4][start:stop] = smin
            out[5][start:stop] = cond
            out[6][start:stop] = tau
            code[start:stop] = checks.code
            index[start:stop] = checks.index
            value[start:stop] = checks.value
            if stop_at_error and checks.code.any():
                break
    bad = code != OK
    if bad.any():
        for o in out:
            o[bad] = np.nan
    return DynamicsResult(*out), DynamicsStatus(code, index, value, model, arrays)


def inverse_dynamics(model: RobotModel, state: PlatformState) -> DynamicsResult:
    """Inverse dynamics of N samples (see the module docstring for the method).

    Raises, for the first bad sample, the error :func:`inverse_dynamics_one` raises for it
    (with its index in the batch): :class:`StateError` for malformed input,
    :class:`WorkspaceError` for a pose outside the workspace (naming the sample and leg), and
    :class:`SingularConfigurationError` for a singular pose. It stops at the first chunk of
    :data:`BATCH_CHUNK` samples that holds a bad one; :func:`inverse_dynamics_status` goes on
    and gives every sample's status.
    """
    result, status = _batch(model, state, stop_at_error=True)
    err = status.first_error()
    if err is not None:
        raise err
    return result


def static_forces(model: RobotModel, position, quaternion) -> np.ndarray:
    """Actuator forces (N, 6), N, holding the robot at rest at the given poses against
    gravity: position (N, 3) G, quaternion (N, 4) (x, y, z, w)."""
    return inverse_dynamics(model, PlatformState.at_rest(position, quaternion)).force
