"""The conditioning of the two 3x3 blocks of the actuator Jacobian, in closed form.

This module owns the symmetric 3x3 eigen-solver the kernel (:mod:`.kernel`) uses for the
smallest singular value and the condition number of the normalised twist Jacobian
(doc/model.md, "Inverse dynamics"): the largest and smallest eigenvalue of a block's Gram
matrix J J^T (Smith 1961, with a deflation step where two eigenvalues nearly coincide) and
sigma_min = |det J| / sqrt(largest * middle). Like the kernel, it is written once on plain
components and runs on Python floats (one sample) and on numpy rows (a batch):
:data:`FLOAT` and :data:`ARRAY` are the two forms.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

_TWO_PI_3 = 2.0943951023931957

_CLOSED_FORM_R = 1.0 - 1e-6
"""|r| below this: the closed form's eigenvalues are accurate to about 1e-13 of their spread
(the error of r, a few eps, grows by 1/sqrt(1 - r^2) <= 710 through acos); above it two
eigenvalues nearly coincide and :func:`_refine` takes over."""


class _Prims(NamedTuple):
    sqrt: object
    acos: object
    cos: object
    clip: object
    where: object
    land: object
    lnot: object


def _fclip(x, lo, hi):
    return lo if x < lo else hi if x > hi else x


def _fwhere(cond, a, b):
    return a if cond else b


def _fand(a, b):
    return a and b


def _fnot(a):
    return not a


_FLOAT_PRIMS = _Prims(math.sqrt, math.acos, math.cos, _fclip, _fwhere, _fand, _fnot)
_ARRAY_PRIMS = _Prims(np.sqrt, np.arccos, np.cos, np.clip, np.where, np.logical_and,
                      np.logical_not)


def _closed_form(ops, a11, a22, a33, a12, a13, a23):
    """Largest and smallest eigenvalue of a symmetric 3x3 matrix in closed form (Smith
    1961), with the trigonometric argument r and p2 (6 p^2) for :func:`_refine`.

    Accurate to round-off when |r| < :data:`_CLOSED_FORM_R`; nearer +-1 two eigenvalues
    (nearly) coincide and acos loses up to half the digits of that pair.
    """
    sqrt = ops.sqrt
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
    phi = ops.acos(ops.clip(r, -1.0, 1.0)) / 3.0
    top = q + 2.0 * p * ops.cos(phi)
    bottom = q + 2.0 * p * ops.cos(phi + _TWO_PI_3)
    return top, bottom, r, p2


def _isolated_eigenvector(ops, a11, a22, a33, a12, a13, a23, iso):
    """Unit eigenvector of the isolated eigenvalue ``iso``: the longest cross product of two
    rows of A - iso I (well conditioned because iso is isolated); also its squared length
    before normalising (tiny for a (nearly) triple eigenvalue)."""
    where = ops.where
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
    pick1 = ops.land(n1 >= n2, n1 >= n3)
    pick2 = n2 >= n3
    vx = where(pick1, c1x, where(pick2, c2x, c3x))
    vy = where(pick1, c1y, where(pick2, c2y, c3y))
    vz = where(pick1, c1z, where(pick2, c2z, c3z))
    nv = where(pick1, n1, where(pick2, n2, n3))
    iv = 1.0 / ops.sqrt(nv + 1e-300)
    return vx * iv, vy * iv, vz * iv, nv


def _refine(ops, a11, a22, a33, a12, a13, a23, top, bottom, r, p2):
    """Largest and smallest eigenvalue, accurate to round-off also for a (nearly) repeated
    pair: keep the isolated eigenvalue from the closed form (the largest when r >= 0, else
    the smallest), deflate with its eigenvector and take the pair from the 2x2 restriction
    of A to the orthogonal plane."""
    sqrt, where, land, lnot = ops.sqrt, ops.where, ops.land, ops.lnot
    upper = r >= 0.0
    vx, vy, vz, nv = _isolated_eigenvector(ops, a11, a22, a33, a12, a13, a23,
                                           where(upper, top, bottom))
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


def _extreme_eigs_float(a11, a22, a33, a12, a13, a23):
    top, bottom, r, p2 = _closed_form(_FLOAT_PRIMS, a11, a22, a33, a12, a13, a23)
    if -_CLOSED_FORM_R < r < _CLOSED_FORM_R:
        return top, bottom
    return _refine(_FLOAT_PRIMS, a11, a22, a33, a12, a13, a23, top, bottom, r, p2)


def _extreme_eigs_array(a11, a22, a33, a12, a13, a23):
    top, bottom, r, p2 = _closed_form(_ARRAY_PRIMS, a11, a22, a33, a12, a13, a23)
    near = np.abs(r) >= _CLOSED_FORM_R
    if near.any():
        idx = np.nonzero(near)[0]
        top = top.copy()
        bottom = bottom.copy()
        top[idx], bottom[idx] = _refine(
            _ARRAY_PRIMS, *(a[idx] for a in (a11, a22, a33, a12, a13, a23, top, bottom, r, p2)))
    return top, bottom


def _smallest_singular_float(emax, emin, mid, det):
    if mid > 1e-12 * emax:
        return abs(det) / math.sqrt(emax * mid)
    return math.sqrt(emin) if emin > 0.0 else 0.0  # two (nearly) zero singular values


def _smallest_singular_array(emax, emin, mid, det):
    ok = mid > 1e-12 * emax
    return np.where(ok, np.abs(det) / np.sqrt(np.where(ok, emax * mid, 1.0)),
                    np.sqrt(np.maximum(emin, 0.0)))


class Spectrum(NamedTuple):
    """One form (floats or arrays) of :func:`block_conditioning`'s primitives."""

    sqrt: object
    extreme_eigs: object
    smallest_singular: object


FLOAT = Spectrum(math.sqrt, _extreme_eigs_float, _smallest_singular_float)
ARRAY = Spectrum(np.sqrt, _extreme_eigs_array, _smallest_singular_array)


def block_conditioning(form: Spectrum, cx, cy, cz, scale, det):
    """For the block J with rows c_k = (cx[k], cy[k], cz[k]) scaled by sqrt(scale), ``det``
    the determinant of the unscaled rows: the largest eigenvalue of J J^T (sigma_max^2) and
    the smallest singular value of J.

    The smallest singular value is taken as |det J| / sqrt(largest * middle): det J from the
    triple product carries an absolute error of about eps, so sigma_min gets a relative error
    of about eps * condition, where the smallest eigenvalue of J J^T would give
    eps * condition^2.
    """
    x0, x1, x2 = cx
    y0, y1, y2 = cy
    z0, z1, z2 = cz
    g11 = scale * (x0 * x0 + y0 * y0 + z0 * z0)
    g22 = scale * (x1 * x1 + y1 * y1 + z1 * z1)
    g33 = scale * (x2 * x2 + y2 * y2 + z2 * z2)
    emax, emin = form.extreme_eigs(g11, g22, g33, scale * (x0 * x1 + y0 * y1 + z0 * z1),
                                   scale * (x0 * x2 + y0 * y2 + z0 * z2),
                                   scale * (x1 * x2 + y1 * y2 + z1 * z2))
    return emax, form.smallest_singular(emax, emin, g11 + g22 + g33 - emax - emin,
                                        det * (scale * form.sqrt(scale)))
