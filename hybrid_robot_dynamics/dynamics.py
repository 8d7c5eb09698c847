"""Inverse dynamics: platform motion in; actuator displacements, velocities, forces and powers out.

Method (MODEL.md "Inverse dynamics"): virtual power with the generalized speeds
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

One kernel (:func:`_leg_loads`) implements the per-leg formulas on plain components; it is
called with Python floats for one sample (:func:`inverse_dynamics_one`, the node's path) and
with numpy arrays for a batch (:func:`inverse_dynamics`), so both paths run the same algebra.

Units: m, m/s, m/s^2, rad/s, rad/s^2, N, W. Arrays: sample axis N first, legs axis of 6 in the
order A..F, 3-vectors in the base frame, quaternions (x, y, z, w).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

from .errors import SingularConfigurationError, StateError, WorkspaceError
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
    the moment about +z the translation lock exerts on the lower platform (MODEL.md; zero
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


# ---------------------------------------------------------------------------------------------
# The per-leg kernel: generic over Python floats and numpy arrays.

def _leg_constants(model: RobotModel) -> tuple:
    """The kernel's constants of a model, computed once per model (cached on it)."""
    k = model.__dict__.get('_kernel_constants')
    if k is None:
        Au, An, Aw = model.leg_inertia_unw
        gx, gy, gz = model.gravity
        k = (model.m1, model.m2, model.m3, Au, An, Aw, model.cross_inertia_z, gx, gy, gz,
             model.l2 / 2, model.l3 / 2)
        object.__setattr__(model, '_kernel_constants', k)  # a derived cache, not a change
    return k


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


def _leg_axes(model: RobotModel) -> tuple:
    """Per leg: None where the first U-joint axis is z, else its (kx, ky, kz) (cached)."""
    return _kernel_axes(model)[0]


def _group_axes(model: RobotModel) -> tuple:
    """The batch kernel's axis argument for legs A-C and D-F: None when all three are z,
    else three (3, 1) columns (cached)."""
    return _kernel_axes(model)[1]


def _kernel_axes(model: RobotModel) -> tuple:
    cached = model.__dict__.get('_kernel_axes')
    if cached is None:
        per_leg = tuple(None if a == (0.0, 0.0, 1.0) else a for a in model.first_axes_list)
        groups = []
        for legs in (slice(0, 3), slice(3, 6)):
            if all(a is None for a in per_leg[legs]):
                groups.append(None)
            else:
                fa = model.first_axes[legs]
                groups.append((fa[:, 0:1], fa[:, 1:2], fa[:, 2:3]))
        cached = (per_leg, tuple(groups))
        object.__setattr__(model, '_kernel_axes', cached)  # a derived cache, not a change
    return cached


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


# ---------------------------------------------------------------------------------------------
# One sample (the node's path): Python floats only.

def inverse_dynamics_one(model: RobotModel, position: Sequence[float],
                         velocity: Sequence[float], acceleration: Sequence[float],
                         quaternion: Sequence[float], angular_velocity: Sequence[float],
                         angular_acceleration: Sequence[float]) -> SampleResult:
    """Inverse dynamics of one sample. Arguments as in :class:`PlatformState` without the
    sample axis (3-sequences; the quaternion (x, y, z, w)). Equal to
    :func:`inverse_dynamics` on the same sample to round-off.

    Raises :class:`StateError`, :class:`WorkspaceError` or
    :class:`SingularConfigurationError` (sample index 0) naming the field and the leg.
    """
    fields = (position, velocity, acceleration, angular_velocity, angular_acceleration)
    try:
        Gx, Gy, Gz = map(float, position)
        vGx, vGy, vGz = map(float, velocity)
        aGx, aGy, aGz = map(float, acceleration)
        qx, qy, qz, qw = map(float, quaternion)
        wx, wy, wz = map(float, angular_velocity)
        ex, ey, ez = map(float, angular_acceleration)
    except (TypeError, ValueError):
        _raise_shape_error_one(fields, quaternion)
        raise  # pragma: no cover - _raise_shape_error_one always raises
    # one sum is finite exactly when every term is (an overflow to inf is caught as well)
    if not math.isfinite(Gx + Gy + Gz + vGx + vGy + vGz + aGx + aGy + aGz + qx + qy + qz + qw
                         + wx + wy + wz + ex + ey + ez):
        _raise_not_finite_one(((Gx, Gy, Gz), (vGx, vGy, vGz), (aGx, aGy, aGz),
                               (qx, qy, qz, qw), (wx, wy, wz), (ex, ey, ez)))
    qn = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if abs(qn - 1.0) > QUATERNION_NORM_TOL:
        raise StateError('quaternion', [qx, qy, qz, qw],
                         f'not a unit quaternion (norm {qn:.9g})', sample=0)
    qx /= qn
    qy /= qn
    qz /= qn
    qw /= qn
    Q = _quaternion_matrix(qx, qy, qz, qw)

    k = _leg_constants(model)
    sqrt = math.sqrt
    b = model.base_offsets_list
    p = model.platform_offsets_list
    h = model.h
    L0 = model.L0
    lo, hi = model.stroke_min, model.stroke_max
    lam = [0.0] * 6
    vel = [0.0] * 6
    ux = [0.0] * 3
    uy = [0.0] * 3
    uz = [0.0] * 3
    # translation load on G: both platforms
    mp = model.mp_lower + model.mp_upper
    gx, gy, gz = model.gravity
    FGx = mp * (aGx - gx)
    FGy = mp * (aGy - gy)
    FGz = mp * (aGz - gz)
    MHx = MHy = MHz = 0.0
    ax_ = [0.0] * 3
    ay_ = [0.0] * 3
    az_ = [0.0] * 3
    # lock moment: F_psi and d lambda / d psi (a yaw psi of the lower platform about the
    # vertical through G turns the lower legs' S4 and the upper legs' S1)
    Fpsi = 0.0
    dpsi = [0.0] * 6
    axes = _leg_axes(model)
    for i in range(6):
        px, py, _ = p[i]
        bx0, by0, _ = b[i]
        axis = axes[i]
        if i < 3:
            dx = Gx + px - bx0
            dy = Gy + py - by0
            dz = Gz
            r = _leg_loads(sqrt, k, axis, dx, dy, dz, vGx, vGy, vGz, aGx, aGy, aGz,
                           0.0, 0.0, 0.0)
        else:
            qjx, qjy, qjz, vx, vy, vz, ddx, ddy, ddz = _upper_leg_motion(
                Q, px, py, wx, wy, wz, ex, ey, ez)
            r = _leg_loads(sqrt, k, axis, qjx - bx0, qjy - by0, h + qjz, vx, vy, vz,
                           ddx, ddy, ddz, aGx, aGy, aGz)
        L, Ld, u_x, u_y, u_z, Wx, Wy, Wz, Tx, Ty, Tz, rho = r
        lam_i = L - L0
        if not lo <= lam_i <= hi:
            _raise_stroke(i, lam_i, lo, hi, 0)
        if rho < VERTICAL_TOL:
            _raise_vertical(i, rho, 0)
        lam[i] = lam_i
        vel[i] = Ld
        if i < 3:
            ux[i] = u_x
            uy[i] = u_y
            uz[i] = u_z
            FGx += Wx
            FGy += Wy
            FGz += Wz
            Fpsi += Wy * px - Wx * py
            dpsi[i] = u_y * px - u_x * py
        else:
            FGx += Tx
            FGy += Ty
            FGz += Tz
            MHx += qjy * Wz - qjz * Wy
            MHy += qjz * Wx - qjx * Wz
            MHz += qjx * Wy - qjy * Wx
            Fpsi += (Ty - Wy) * bx0 - (Tx - Wx) * by0
            dpsi[i] = u_x * by0 - u_y * bx0
            j = i - 3
            ax_[j] = qjy * u_z - qjz * u_y
            ay_[j] = qjz * u_x - qjx * u_z
            az_[j] = qjx * u_y - qjy * u_x
    Mx, My, Mz = _platform_moment(Q, model.platform_inertia, wx, wy, wz, ex, ey, ez)
    MHx += Mx
    MHy += My
    MHz += Mz

    # conditioning of the normalised blocks; a singular pose is refused before solving
    emax_l, *rest = _block_spectrum(math.sqrt, _sym3_extreme_eigs_float, ux, uy, uz, 1.0)
    smin_l = _smallest_singular_float(emax_l, *rest)
    emax_u, *rest = _block_spectrum(math.sqrt, _sym3_extreme_eigs_float, ax_, ay_, az_,
                                    1.0 / (model.r * model.r))
    smin_u = _smallest_singular_float(emax_u, *rest)
    emax = emax_l if emax_l > emax_u else emax_u
    smin = smin_l if smin_l < smin_u else smin_u
    if smin < MIN_SINGULAR_VALUE:
        _raise_singular(smin_l <= smin_u, smin, 0)
    fl = _solve3(ux, uy, uz, FGx, FGy, FGz)
    fu = _solve3(ax_, ay_, az_, MHx, MHy, MHz)
    f0, f1, f2 = fl
    f3, f4, f5 = fu
    v0, v1, v2, v3, v4, v5 = vel
    if model.lower_yaw_free:
        tau = Fpsi - (f0 * dpsi[0] + f1 * dpsi[1] + f2 * dpsi[2] + f3 * dpsi[3]
                      + f4 * dpsi[4] + f5 * dpsi[5])
    else:
        tau = 0.0
    power = (f0 * v0, f1 * v1, f2 * v2, f3 * v3, f4 * v4, f5 * v5)
    cond = math.sqrt(emax) / smin
    if not math.isfinite(f0 + f1 + f2 + f3 + f4 + f5 + v0 + v1 + v2 + v3 + v4 + v5
                         + power[0] + power[1] + power[2] + power[3] + power[4] + power[5]
                         + tau + cond):
        _raise_overflow(0)
    return SampleResult(tuple(lam), tuple(vel), (f0, f1, f2, f3, f4, f5), power, smin, cond,
                        tau)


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


def _raise_overflow(sample: int):
    raise StateError('state', None, 'the velocities or accelerations are so large that the '
                     'forces overflow to inf/NaN', sample=sample)


def _raise_stroke(leg: int, lam: float, lo: float, hi: float, sample: int):
    raise WorkspaceError('position' if leg < 3 else 'quaternion', lam,
                         f'actuator displacement lambda = {lam:.6g} m outside the stroke '
                         f'[{lo:.6g}, {hi:.6g}] m: the piston leaves its cylinder',
                         sample=sample, leg=LEG_NAMES[leg])


def _raise_vertical(leg: int, rho: float, sample: int):
    raise WorkspaceError('position' if leg < 3 else 'quaternion', rho,
                         'leg axis is vertical (|z x u| below '
                         f'{VERTICAL_TOL:g}): the U joint\'s second axis is undefined',
                         sample=sample, leg=LEG_NAMES[leg])


def _raise_singular(lower: bool, smin: float, sample: int):
    raise SingularConfigurationError(
        'position' if lower else 'quaternion', smin,
        f'singular pose: the normalised actuator Jacobian of legs '
        f'{"A, B, C" if lower else "D, E, F"} has smallest singular value {smin:.3g} '
        f'(< {MIN_SINGULAR_VALUE:g})', sample=sample, leg='ABC' if lower else 'DEF')


def _raise_not_finite_one(values):
    for name, vals in zip(PlatformState.FIELDS, values):
        if not all(math.isfinite(v) for v in vals):
            raise StateError(name, list(vals), 'not finite', sample=0)
    raise StateError('state', values, 'too large: the sum of the values overflows', sample=0)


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

def validate_state(state: PlatformState) -> tuple[np.ndarray, ...]:
    """Check shapes, finiteness and unit quaternions; return the six fields as float arrays
    (quaternions divided by their norms). Raises :class:`StateError` naming the field and the
    first bad sample."""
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
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            raise StateError(name, a[i].tolist(), 'not finite', sample=i)
        arrays.append(a)
    q = arrays[3]
    norm = np.sqrt(np.einsum('ni,ni->n', q, q))
    bad = np.abs(norm - 1.0) > QUATERNION_NORM_TOL
    if bad.any():
        i = int(np.argmax(bad))
        raise StateError('quaternion', q[i].tolist(),
                         f'not a unit quaternion (norm {norm[i]:.9g})', sample=i)
    arrays[3] = q / norm[:, None]
    return tuple(arrays)


def inverse_dynamics(model: RobotModel, state: PlatformState) -> DynamicsResult:
    """Inverse dynamics of N samples (see the module docstring for the method).

    Raises :class:`StateError` for malformed input, :class:`WorkspaceError` for a pose
    outside the workspace (naming the first sample and leg), and
    :class:`SingularConfigurationError` for a singular pose.
    """
    arrays = validate_state(state)
    n = arrays[0].shape[0]
    out = [np.empty((n, 6)) for _ in range(4)] + [np.empty(n), np.empty(n), np.empty(n)]
    k = _leg_constants(model)
    with np.errstate(all='ignore'):  # bad poses are reported by the checks, not by warnings
        for start in range(0, n, BATCH_CHUNK):
            stop = min(n, start + BATCH_CHUNK)
            _batch_chunk(model, k, [a[start:stop] for a in arrays],
                         [o[start:stop] for o in out], start)
    return DynamicsResult(*out)


def _batch_chunk(model, k, arrays, out, offset):
    """One cache-sized chunk. Work arrays are laid out (3 legs, n samples) so that every
    elementwise operation runs over contiguous rows."""
    G, vG, aG, q, w, e = (np.ascontiguousarray(a.T) for a in arrays)
    lam, vel, force, power, smin_out, cond_out, tau_out = out
    sqrt = np.sqrt
    b = model.base_offsets
    p = model.platform_offsets
    col = np.newaxis
    Gx, Gy, Gz = G
    vGx, vGy, vGz = vG
    aGx, aGy, aGz = aG
    # lower legs (3, n)
    lower_axis, upper_axis = _group_axes(model)
    lower = _leg_loads(sqrt, k, lower_axis, Gx + (p[:3, 0] - b[:3, 0])[:, col],
                       Gy + (p[:3, 1] - b[:3, 1])[:, col], np.broadcast_to(Gz, (3, Gz.size)),
                       vGx, vGy, vGz, aGx, aGy, aGz, 0.0, 0.0, 0.0)
    # upper legs: q_j = Q p_j (3, n)
    Q = _quaternion_matrix(*q)
    wx, wy, wz = w
    ex, ey, ez = e
    qjx, qjy, qjz, vx, vy, vz, ddx, ddy, ddz = _upper_leg_motion(
        Q, p[3:, 0][:, col], p[3:, 1][:, col], wx, wy, wz, ex, ey, ez)
    upper = _leg_loads(sqrt, k, upper_axis, qjx - b[3:, 0][:, col],
                       qjy - b[3:, 1][:, col],
                       model.h + qjz, vx, vy, vz, ddx, ddy, ddz, aGx, aGy, aGz)
    Ll, Ldl, uxl, uyl, uzl, Wxl, Wyl, Wzl, _, _, _, rhol = lower
    Lu, Ldu, uxu, uyu, uzu, Wxu, Wyu, Wzu, Txu, Tyu, Tzu, rhou = upper

    lam[:, :3] = (Ll - model.L0).T
    lam[:, 3:] = (Lu - model.L0).T
    _check_workspace(model, lam, np.concatenate([rhol, rhou]).T, offset)
    vel[:, :3] = Ldl.T
    vel[:, 3:] = Ldu.T

    mp = model.mp_lower + model.mp_upper
    gx, gy, gz = model.gravity
    FGx = mp * (aGx - gx) + _sum3(Wxl) + _sum3(Txu)
    FGy = mp * (aGy - gy) + _sum3(Wyl) + _sum3(Tyu)
    FGz = mp * (aGz - gz) + _sum3(Wzl) + _sum3(Tzu)
    Mx, My, Mz = _platform_moment(Q, model.platform_inertia, wx, wy, wz, ex, ey, ez)
    MHx = Mx + _sum3(qjy * Wzu - qjz * Wyu)
    MHy = My + _sum3(qjz * Wxu - qjx * Wzu)
    MHz = Mz + _sum3(qjx * Wyu - qjy * Wxu)
    # columns of the rotation block: a_j = q_j x u_j
    axu = qjy * uzu - qjz * uyu
    ayu = qjz * uxu - qjx * uzu
    azu = qjx * uyu - qjy * uxu
    # conditioning of the normalised blocks; a singular pose is refused before solving
    emax_l, *rest = _block_spectrum(np.sqrt, _sym3_extreme_eigs_array, uxl, uyl, uzl, 1.0)
    smin_l = _smallest_singular_array(emax_l, *rest)
    emax_u, *rest = _block_spectrum(np.sqrt, _sym3_extreme_eigs_array, axu, ayu, azu,
                                    1.0 / (model.r * model.r))
    smin_u = _smallest_singular_array(emax_u, *rest)
    smin = np.minimum(smin_l, smin_u)
    bad = smin < MIN_SINGULAR_VALUE
    if bad.any():
        i = int(np.argmax(bad))
        _raise_singular(bool(smin_l[i] <= smin_u[i]), float(smin[i]), offset + i)
    for col0, f in ((0, _solve3(uxl, uyl, uzl, FGx, FGy, FGz)),
                    (3, _solve3(axu, ayu, azu, MHx, MHy, MHz))):
        for j in range(3):
            force[:, col0 + j] = f[j]
    np.multiply(force, vel, out=power)
    smin_out[:] = smin
    cond_out[:] = np.sqrt(np.maximum(emax_l, emax_u)) / smin
    if model.lower_yaw_free:
        # tau_lock = F_psi - sum_k f_k d lambda_k / d psi (see inverse_dynamics_one)
        pxl, pyl = p[:3, 0][:, col], p[:3, 1][:, col]
        bxu, byu = b[3:, 0][:, col], b[3:, 1][:, col]
        fl = force[:, :3].T
        fu = force[:, 3:].T
        tau_out[:] = (_sum3(Wyl * pxl - Wxl * pyl - fl * (uyl * pxl - uxl * pyl))
                      + _sum3((Tyu - Wyu) * bxu - (Txu - Wxu) * byu
                              - fu * (uxu * byu - uyu * bxu)))
    else:
        tau_out[:] = 0.0
    bad = ~(np.isfinite(force).all(axis=1) & np.isfinite(power).all(axis=1)
            & np.isfinite(vel).all(axis=1) & np.isfinite(tau_out) & np.isfinite(cond_out))
    if bad.any():
        _raise_overflow(offset + int(np.argmax(bad)))


def _sum3(a):
    return a[0] + a[1] + a[2]


def _check_workspace(model, lam, rho, offset):
    lo, hi = model.stroke_min, model.stroke_max
    bad = (lam < lo) | (lam > hi)
    if bad.any():
        i, leg = np.unravel_index(int(np.argmax(bad)), bad.shape)
        _raise_stroke(int(leg), float(lam[i, leg]), lo, hi, offset + int(i))
    bad = rho < VERTICAL_TOL
    if bad.any():
        i, leg = np.unravel_index(int(np.argmax(bad)), bad.shape)
        _raise_vertical(int(leg), float(rho[i, leg]), offset + int(i))


def static_forces(model: RobotModel, position, quaternion) -> np.ndarray:
    """Actuator forces (N, 6), N, holding the robot at rest at the given poses against
    gravity: position (N, 3) G, quaternion (N, 4) (x, y, z, w)."""
    return inverse_dynamics(model, PlatformState.at_rest(position, quaternion)).force
