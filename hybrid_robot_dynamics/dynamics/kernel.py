"""The inverse-dynamics kernel: the per-leg loads and the one assembly, on floats and arrays.

This module owns the algorithm (doc/model.md, "Inverse dynamics") and its constants.

Method: virtual power with the generalized speeds (G_dot, omega). For every body the
inertia-plus-gravity load (m (a_c - g), I_c eps + omega x I_c omega) is paired with its
partial velocities; actuator force f_k (> 0 pushes the leg longer) pairs with lambda_dot_k.
The result is J_twist^T f = F with J_twist block diagonal, so it splits into two 3x3 systems:

* rotation (upper legs D, E, F only):
  sum_j f_j (q_j x u_j) = M_H + sum_j q_j x W_j
* translation (lower legs A, B, C):
  sum_i f_i u_i = m_lower (G_ddot - g) + F_up + sum_i W_i + sum_j T_j

where q_j = S4_j - H, W is the load a leg passes to its platform joint S4, T is the leg's
total inertia-plus-gravity force (all of it reaches G, because an upper leg's base joint rides
on the lower platform), and F_up, M_H the upper platform's force and moment about H
(:func:`_platform_load`). This is the paper's eqs. (9)-(15) recast; it keeps the upper
platform's omega x J omega and the U-joint-enforced spin of each leg, both of which the paper
drops or leaves implicit.

Leg model (per leg, given S1, S4 and their motion): u = (S4 - S1)/L, the leg frame
[u, n, w] with n = k x u / |k x u|, w = u x n, k the first U-joint axis. The leg (cylinder
and piston together) turns with omega_leg = u x u_dot + (k.u) phi_dot u, phi the cross's
angle about k. The cross is a point mass m1 at S1 with inertia J1 about k.

The kernel is written once, on plain components, and runs on Python floats for one sample
(:data:`FLOAT`, the node's path) and on numpy rows for a batch chunk (:data:`ARRAY`), so both
paths run the same algebra and the same checks in the same order.

Constants: :class:`KernelConstants`, derived here from the model's public fields and cached
per model (:func:`constants`); the model itself stays a pure description.
"""

from __future__ import annotations

import math
import operator
import weakref
from typing import NamedTuple

import numpy as np

from ..kinematics import VERTICAL_TOL
from ..model import RobotModel
from . import spectrum
from .inertial import inertial_constants, parameter_vector
from .status import (MIN_SINGULAR_VALUE, NOT_FINITE, NOT_UNIT_QUATERNION, OVERFLOW,
                     QUATERNION_NORM_TOL, SINGULAR, STROKE, VERTICAL)


# ---------------------------------------------------------------------------------------------
# The constants.

class KernelConstants(NamedTuple):
    """What the kernel needs of a robot, in the forms its one-sample path (Python floats) and
    its batch path (numpy columns) take.

    ``leg``: (m1, m2, m3, Au, An, Aw, J1, gx, gy, gz, l2 / 2, l3 / 2) in the order
    :func:`leg_loads` unpacks them: the leg body masses, the summed central inertias of
    cylinder and piston in the leg frame [u, n, w], J1 the cross's inertia about its first
    axis, gravity, the half lengths.
    ``lower_float``: per lower leg (cx, cy, axis) with c = S4 offset - S1 (G = 0) and axis
    None (the base-frame z) or the leg's first U-joint axis (kx, ky, kz);
    ``upper_float``: per upper leg (px, py, bx, by, axis), p its S4 offset in the platform
    frame, b its S1 offset from G. ``lower_array`` / ``upper_array``: the same as (3, 1)
    columns, the axis None when all three are z, else three (3, 1) columns.
    ``lower_arms``: (px, py) of S4 - G per lower leg; ``upper_arms``: (bx, by) of S1 - G per
    upper leg (the lever arms of a yaw of the lower platform).
    ``platform_mass``: lower plus upper platform mass; ``platform_tensor``: the upper
    platform's tensor about H in its frame (Jxx, Jyy, Jzz, Jxy, Jxz, Jyz); ``first_moment``:
    its first moment m c about H in its frame.
    ``gravity``, ``h``, ``L0``, ``stroke`` (min, max of lambda); ``inv_r2``: 1 / r^2, the
    scale of the rotation block's Gram matrix; ``yaw_free``: the lower legs do not hold the
    yaw (tau_lock is computed).
    """

    leg: tuple
    lower_float: tuple
    upper_float: tuple
    lower_array: tuple
    upper_array: tuple
    lower_arms: tuple
    upper_arms: tuple
    platform_mass: float
    platform_tensor: tuple
    first_moment: tuple
    gravity: tuple
    h: float
    L0: float
    stroke: tuple
    inv_r2: float
    yaw_free: bool


def _column(values) -> np.ndarray:
    c = np.array(values, dtype=float).reshape(3, 1)
    c.setflags(write=False)
    return c


def _build(model: RobotModel) -> KernelConstants:
    axes = model.first_axes
    axis_list = [None if tuple(a) == (0.0, 0.0, 1.0) else tuple(a) for a in axes.tolist()]
    b = model.base_offsets.tolist()
    q = model.platform_offsets.tolist()
    lower_float = tuple((q[j][0] - b[j][0], q[j][1] - b[j][1], axis_list[j]) for j in range(3))
    upper_float = tuple((q[j][0], q[j][1], b[j][0], b[j][1], axis_list[j])
                        for j in range(3, 6))

    def group_axis(legs):
        if all(axis_list[j] is None for j in legs):
            return None
        return tuple(_column([axes[j, i] for j in legs]) for i in range(3))

    lower_array = (_column([c[0] for c in lower_float]), _column([c[1] for c in lower_float]),
                   group_axis(range(3)))
    upper_array = tuple(_column([c[i] for c in upper_float]) for i in range(4)) + (
        group_axis(range(3, 6)),)
    kc = KernelConstants(
        leg=(), lower_float=lower_float, upper_float=upper_float, lower_array=lower_array,
        upper_array=upper_array, lower_arms=tuple((q[j][0], q[j][1]) for j in range(3)),
        upper_arms=tuple((b[j][0], b[j][1]) for j in range(3, 6)), platform_mass=0.0,
        platform_tensor=(), first_moment=(), gravity=tuple(model.gravity), h=model.h,
        L0=model.L0, stroke=(model.stroke_min, model.stroke_max),
        inv_r2=1.0 / (model.r * model.r), yaw_free=model.lower_yaw_free)
    return with_parameters(kc, model, parameter_vector(model))


def with_parameters(kc: KernelConstants, model: RobotModel, theta) -> KernelConstants:
    """``kc`` (the constants of ``model``) with the inertial ones of theta (23,) instead, in
    the model's reading of the leg inertias (:mod:`.inertial`; theta is not validated: the
    regressor passes basis vectors)."""
    c = inertial_constants(theta, model.parameters['inertia.reference'], model.l2, model.l3)
    return kc._replace(leg=c.leg + kc.gravity + (model.l2 / 2, model.l3 / 2),
                       platform_mass=c.platform_mass, platform_tensor=c.platform_tensor,
                       first_moment=c.first_moment)


_CACHE: dict[int, tuple] = {}


def constants(model: RobotModel) -> KernelConstants:
    """The kernel's constants of ``model``, built on first use and kept while the model
    lives (the model is frozen, so they never go stale)."""
    entry = _CACHE.get(id(model))
    if entry is not None and entry[0]() is model:
        return entry[1]
    built = _build(model)
    key = id(model)

    def forget(ref, key=key):
        entry = _CACHE.get(key)
        if entry is not None and entry[0] is ref:
            _CACHE.pop(key, None)

    _CACHE[key] = (weakref.ref(model, forget), built)
    return built


# ---------------------------------------------------------------------------------------------
# The per-leg kernel.

def leg_loads(sqrt, k, axis, dx, dy, dz, vx, vy, vz, ax, ay, az, bx, by, bz):
    """Loads of one leg (or of arrays of legs) from its end-point motion.

    Unrolled into components, on purpose: the same lines run on Python floats (one sample,
    where numpy's per-call overhead on 3-vectors would cost more than the arithmetic) and on
    (3, n) arrays (three legs of a batch chunk at once).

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


def _lower_legs(o, kc, state):
    """The loads of legs A, B, C: S1 fixed on the base, S4 = G + c. The same loop runs over
    the three legs' constants (floats) or once over their (3, 1) columns (arrays, three legs
    at once); either way the result is the components per leg (rows (n,) for arrays)."""
    Gx, Gy, Gz, vGx, vGy, vGz, aGx, aGy, aGz = state[:9]
    k = kc.leg
    sqrt = o.sqrt
    out = [leg_loads(sqrt, k, axis, Gx + cx, Gy + cy, Gz, vGx, vGy, vGz, aGx, aGy, aGz, 0.0,
                     0.0, 0.0)
           for cx, cy, axis in ((kc.lower_array,) if o.form else kc.lower_float)]
    return tuple(zip(*out[0])) if o.form else out


def _upper_legs(o, kc, Q, state):
    """The loads of legs D, E, F (as :func:`_lower_legs`), each with q = S4 - H: S1 = G + b
    rides on the lower platform, S4 = H + Q p, d_dot = omega x q, d_ddot = eps x q +
    omega x (omega x q)."""
    Q00, Q01, _, Q10, Q11, _, Q20, Q21, _ = Q
    aGx, aGy, aGz = state[6:9]
    wx, wy, wz, ex, ey, ez = state[13:]
    k = kc.leg
    h = kc.h
    sqrt = o.sqrt
    out = []
    for px, py, bx, by, axis in ((kc.upper_array,) if o.form else kc.upper_float):
        qx = Q00 * px + Q01 * py
        qy = Q10 * px + Q11 * py
        qz = Q20 * px + Q21 * py
        vx = wy * qz - wz * qy
        vy = wz * qx - wx * qz
        vz = wx * qy - wy * qx
        out.append(leg_loads(sqrt, k, axis, qx - bx, qy - by, h + qz, vx, vy, vz,
                             ey * qz - ez * qy + wy * vz - wz * vy,
                             ez * qx - ex * qz + wz * vx - wx * vz,
                             ex * qy - ey * qx + wx * vy - wy * vx, aGx, aGy, aGz)
                   + (qx, qy, qz))
    return tuple(zip(*out[0])) if o.form else out


# ---------------------------------------------------------------------------------------------
# The assembly's steps.

def _quaternion_matrix(qx, qy, qz, qw):
    """R_base_upper (9 components, row-major) of a unit quaternion (x, y, z, w)."""
    return (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw),
            2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw),
            2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy))


def _checked_rotation(o, check, state):
    """Check the state (every value finite, the quaternion a unit one) and return Q."""
    isfinite = o.isfinite
    # one sum is finite when every term is, and a sum that overflows only sends us to the
    # detailed check
    if not o.all(isfinite(sum(state))):
        for f, (start, stop) in enumerate(((0, 3), (3, 6), (6, 9), (9, 13), (13, 16),
                                           (16, 19))):
            fin = isfinite(state[start])
            for c in state[start + 1:stop]:
                fin = fin & isfinite(c)
            check(o.lnot(fin), NOT_FINITE, f, math.nan)
    qx, qy, qz, qw = state[9:13]
    qn = o.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    check(abs(qn - 1.0) > QUATERNION_NORM_TOL, NOT_UNIT_QUATERNION, 3, qn)
    return _quaternion_matrix(qx / qn, qy / qn, qz / qn, qw / qn)


def _workspace(o, kc, check, L, rho):
    """lambda of the six legs; check every piston inside its cylinder and no leg vertical."""
    L0 = kc.L0
    lo, hi = kc.stroke
    LA, LB, LC, LD, LE, LF = L
    lam = lA, lB, lC, lD, lE, lF = (LA - L0, LB - L0, LC - L0, LD - L0, LE - L0, LF - L0)
    rA, rB, rC, rD, rE, rF = rho
    vt = VERTICAL_TOL
    inside = ((lA >= lo) & (lA <= hi) & (rA >= vt) & (lB >= lo) & (lB <= hi) & (rB >= vt)
              & (lC >= lo) & (lC <= hi) & (rC >= vt) & (lD >= lo) & (lD <= hi) & (rD >= vt)
              & (lE >= lo) & (lE <= hi) & (rE >= vt) & (lF >= lo) & (lF <= hi) & (rF >= vt))
    if not o.all(inside):
        for i, (lam_i, rho_i) in enumerate(zip(lam, rho)):
            check(o.lnot((lam_i >= lo) & (lam_i <= hi)), STROKE, i, lam_i)
            check(o.lnot(rho_i >= vt), VERTICAL, i, rho_i)
    return lam


def _platform_load(kc, Q, state):
    """The upper platform's inertia-plus-gravity force F (passed to G through H) and moment
    M_H about H, base frame, for the tensor J about H and the first moment m c (platform
    frame) of :class:`KernelConstants`:

    * F = m (G_ddot - g) + eps x c_b + omega x (omega x c_b), with the lower platform's
      m_lower (G_ddot - g) added (``platform_mass`` is both masses) and c_b = Q (m c);
    * M_H = Q (J eps_p + omega_p x J omega_p) + c_b x (G_ddot - g), eps_p = Q^T eps,
      omega_p = Q^T omega (the full Euler equation about H, which moves with G).
    """
    Q00, Q01, Q02, Q10, Q11, Q12, Q20, Q21, Q22 = Q
    ax, ay, az = state[6:9]
    wx, wy, wz, ex, ey, ez = state[13:]
    gx, gy, gz = kc.gravity
    ax = ax - gx
    ay = ay - gy
    az = az - gz
    Jxx, Jyy, Jzz, Jxy, Jxz, Jyz = kc.platform_tensor
    op1 = Q00 * wx + Q10 * wy + Q20 * wz
    op2 = Q01 * wx + Q11 * wy + Q21 * wz
    op3 = Q02 * wx + Q12 * wy + Q22 * wz
    ep1 = Q00 * ex + Q10 * ey + Q20 * ez
    ep2 = Q01 * ex + Q11 * ey + Q21 * ez
    ep3 = Q02 * ex + Q12 * ey + Q22 * ez
    Jo1 = Jxx * op1 + Jxy * op2 + Jxz * op3
    Jo2 = Jxy * op1 + Jyy * op2 + Jyz * op3
    Jo3 = Jxz * op1 + Jyz * op2 + Jzz * op3
    m1 = Jxx * ep1 + Jxy * ep2 + Jxz * ep3 + (op2 * Jo3 - op3 * Jo2)
    m2 = Jxy * ep1 + Jyy * ep2 + Jyz * ep3 + (op3 * Jo1 - op1 * Jo3)
    m3 = Jxz * ep1 + Jyz * ep2 + Jzz * ep3 + (op1 * Jo2 - op2 * Jo1)
    c1, c2, c3 = kc.first_moment
    cx = Q00 * c1 + Q01 * c2 + Q02 * c3
    cy = Q10 * c1 + Q11 * c2 + Q12 * c3
    cz = Q20 * c1 + Q21 * c2 + Q22 * c3
    vx = wy * cz - wz * cy  # omega x c_b
    vy = wz * cx - wx * cz
    vz = wx * cy - wy * cx
    mp = kc.platform_mass
    return ((mp * ax + (ey * cz - ez * cy) + (wy * vz - wz * vy),
             mp * ay + (ez * cx - ex * cz) + (wz * vx - wx * vz),
             mp * az + (ex * cy - ey * cx) + (wx * vy - wy * vx)),
            (Q00 * m1 + Q01 * m2 + Q02 * m3 + (cy * az - cz * ay),
             Q10 * m1 + Q11 * m2 + Q12 * m3 + (cz * ax - cx * az),
             Q20 * m1 + Q21 * m2 + Q22 * m3 + (cx * ay - cy * ax)))


def _cofactors(cx, cy, cz):
    """For the 3x3 system with columns c_k = (cx[k], cy[k], cz[k]) (floats, or rows of (3, n)
    arrays): the cross products c1 x c2, c2 x c0, c0 x c1 (9 components) and the determinant
    c0 . (c1 x c2)."""
    x0, x1, x2 = cx
    y0, y1, y2 = cy
    z0, z1, z2 = cz
    c12x = y1 * z2 - z1 * y2
    c12y = z1 * x2 - x1 * z2
    c12z = x1 * y2 - y1 * x2
    return (c12x, c12y, c12z, y2 * z0 - z2 * y0, z2 * x0 - x2 * z0, x2 * y0 - y2 * x0,
            y0 * z1 - z0 * y1, z0 * x1 - x0 * z1, x0 * y1 - y0 * x1,
            x0 * c12x + y0 * c12y + z0 * c12z)


def _solve3(cof, Fx, Fy, Fz):
    """Cramer solve of sum_k f_k c_k = F from :func:`_cofactors` of the columns. Call only
    for a non-singular system (checked before)."""
    c12x, c12y, c12z, c20x, c20y, c20z, c01x, c01y, c01z, det = cof
    idet = 1.0 / det
    return ((Fx * c12x + Fy * c12y + Fz * c12z) * idet,
            (Fx * c20x + Fy * c20y + Fz * c20z) * idet,
            (Fx * c01x + Fy * c01y + Fz * c01z) * idet)


def _solve(o, kc, check, lower_cols, upper_cols, FG, MH):
    """The conditioning of the normalised blocks (a singular pose is refused before solving),
    then the two 3x3 solves: f (6-tuple), sigma_min and the condition number."""
    low = _cofactors(*lower_cols)
    up = _cofactors(*upper_cols)
    emax_l, smin_l = spectrum.block_conditioning(o.spectrum, *lower_cols, 1.0, low[9])
    emax_u, smin_u = spectrum.block_conditioning(o.spectrum, *upper_cols, kc.inv_r2, up[9])
    lower_worst = smin_l <= smin_u
    smin = o.where(lower_worst, smin_l, smin_u)
    check(o.lnot(smin >= MIN_SINGULAR_VALUE), SINGULAR, o.where(lower_worst, 0, 1), smin)
    cond = o.sqrt(o.where(emax_l > emax_u, emax_l, emax_u)) / smin
    return _solve3(low, *FG) + _solve3(up, *MH), smin, cond


def _lock_torque(kc, f, lower, upper):
    """tau_lock = F_psi - sum_k f_k d lambda_k / d psi, psi a yaw of the lower platform about
    the vertical through G: it turns the lower legs' S4 (arm p = S4 - G) and the upper legs'
    S1 (arm b = S1 - G). ``lower``: (ux, uy, Wx, Wy) of legs A, B, C; ``upper``: (ux, uy,
    Tx - Wx, Ty - Wy) of legs D, E, F."""
    (pAx, pAy), (pBx, pBy), (pCx, pCy) = kc.lower_arms
    (bDx, bDy), (bEx, bEy), (bFx, bFy) = kc.upper_arms
    (uxA, uyA, WxA, WyA), (uxB, uyB, WxB, WyB), (uxC, uyC, WxC, WyC) = lower
    (uxD, uyD, DxD, DyD), (uxE, uyE, DxE, DyE), (uxF, uyF, DxF, DyF) = upper
    f0, f1, f2, f3, f4, f5 = f
    return ((WyA * pAx - WxA * pAy - f0 * (uyA * pAx - uxA * pAy))
            + (WyB * pBx - WxB * pBy - f1 * (uyB * pBx - uxB * pBy))
            + (WyC * pCx - WxC * pCy - f2 * (uyC * pCx - uxC * pCy))
            + (DyD * bDx - DxD * bDy - f3 * (uxD * bDy - uyD * bDx))
            + (DyE * bEx - DxE * bEy - f4 * (uxE * bEy - uyE * bEx))
            + (DyF * bFx - DxF * bFy - f5 * (uxF * bFy - uyF * bFx)))


# ---------------------------------------------------------------------------------------------
# The one assembly.

def assemble(o, kc, check, state):
    """One pass of the inverse dynamics over one sample (floats) or a chunk (rows (n,)).

    ``o``: :data:`FLOAT` or :data:`ARRAY`; ``kc``: :class:`KernelConstants`; ``state``: the
    19 components (G, G_dot, G_ddot, quaternion x y z w, omega, eps). ``check(bad, code,
    index, value)`` is called for every check in the documented order
    (:data:`.status.STATUS_NAMES`); the one-sample path's ends the sample at the first
    failure, the batch's records it per sample and goes on (the failed samples' outputs are
    then meaningless). Returns (lambda, v, f, P) as 6-tuples and sigma_min, condition,
    tau_lock.
    """
    Q = _checked_rotation(o, check, state)
    ((LA, vA, uxA, uyA, uzA, WxA, WyA, WzA, _, _, _, rA),
     (LB, vB, uxB, uyB, uzB, WxB, WyB, WzB, _, _, _, rB),
     (LC, vC, uxC, uyC, uzC, WxC, WyC, WzC, _, _, _, rC)
     ) = _lower_legs(o, kc, state)
    ((LD, vD, uxD, uyD, uzD, WxD, WyD, WzD, TxD, TyD, TzD, rD, qxD, qyD, qzD),
     (LE, vE, uxE, uyE, uzE, WxE, WyE, WzE, TxE, TyE, TzE, rE, qxE, qyE, qzE),
     (LF, vF, uxF, uyF, uzF, WxF, WyF, WzF, TxF, TyF, TzF, rF, qxF, qyF, qzF)
     ) = _upper_legs(o, kc, Q, state)
    lam = _workspace(o, kc, check, (LA, LB, LC, LD, LE, LF), (rA, rB, rC, rD, rE, rF))
    # the balances: translation of G (both platforms, every leg; all of an upper leg's load
    # and the upper platform's force reach G through the lower platform) and rotation about H
    # (q x W of each upper leg, q = S4 - H, and the platform's own moment about H)
    (Fx, Fy, Fz), (Mx, My, Mz) = _platform_load(kc, Q, state)
    FG = (Fx + (WxA + WxB + WxC) + (TxD + TxE + TxF),
          Fy + (WyA + WyB + WyC) + (TyD + TyE + TyF),
          Fz + (WzA + WzB + WzC) + (TzD + TzE + TzF))
    MH = (Mx + ((qyD * WzD - qzD * WyD) + (qyE * WzE - qzE * WyE) + (qyF * WzF - qzF * WyF)),
          My + ((qzD * WxD - qxD * WzD) + (qzE * WxE - qxE * WzE) + (qzF * WxF - qxF * WzF)),
          Mz + ((qxD * WyD - qyD * WxD) + (qxE * WyE - qyE * WxE) + (qxF * WyF - qyF * WxF)))
    # the blocks' columns: u_i (legs A-C) and a_j = q_j x u_j (legs D-F)
    upper_cols = ((qyD * uzD - qzD * uyD, qyE * uzE - qzE * uyE, qyF * uzF - qzF * uyF),
                  (qzD * uxD - qxD * uzD, qzE * uxE - qxE * uzE, qzF * uxF - qxF * uzF),
                  (qxD * uyD - qyD * uxD, qxE * uyE - qyE * uxE, qxF * uyF - qyF * uxF))
    f, smin, cond = _solve(o, kc, check, ((uxA, uxB, uxC), (uyA, uyB, uyC), (uzA, uzB, uzC)),
                           upper_cols, FG, MH)
    f0, f1, f2, f3, f4, f5 = f
    P = (f0 * vA, f1 * vB, f2 * vC, f3 * vD, f4 * vE, f5 * vF)
    tau = 0.0
    if kc.yaw_free:
        tau = _lock_torque(kc, f, ((uxA, uyA, WxA, WyA), (uxB, uyB, WxB, WyB),
                                   (uxC, uyC, WxC, WyC)),
                           ((uxD, uyD, TxD - WxD, TyD - WyD), (uxE, uyE, TxE - WxE, TyE - WyE),
                            (uxF, uyF, TxF - WxF, TyF - WyF)))
    # the outputs: six finite values each (one sum, as for the state)
    check(o.lnot(o.isfinite(f0 + f1 + f2 + f3 + f4 + f5 + vA + vB + vC + vD + vE + vF + P[0]
                            + P[1] + P[2] + P[3] + P[4] + P[5] + tau + cond)),
          OVERFLOW, -1, math.nan)
    return lam, (vA, vB, vC, vD, vE, vF), f, P, smin, cond, tau


# ---------------------------------------------------------------------------------------------
# The two forms.

class Form(NamedTuple):
    """The primitives the assembly needs, in one form (floats or arrays)."""

    form: int
    sqrt: object
    isfinite: object
    lnot: object
    all: object
    where: object
    spectrum: spectrum.Spectrum


def _fwhere(cond, a, b):
    return a if cond else b


FLOAT = Form(0, math.sqrt, math.isfinite, operator.not_, bool, _fwhere, spectrum.FLOAT)
ARRAY = Form(1, np.sqrt, np.isfinite, np.logical_not, np.all, np.where, spectrum.ARRAY)
