"""The robot's inertial parameters as one vector theta, in which the forces are linear.

This module owns theta (doc/model.md, "The inertial parameters"): its names
(:data:`PARAMETER_NAMES`), theta of a model (:func:`parameter_vector`), the model parameters
of a theta (:func:`parameters_from_vector`) and the map from theta to the kernel's inertial
constants (:func:`inertial_constants`), which is linear for each reading of the leg
inertias. The kernel builds its constants for a model from this map, so the forces the
kernel computes for ``parameter_vector(model)`` are the model's forces, and the regressor
(:mod:`.regressor`) evaluates the same kernel at the basis vectors of theta.

theta, 23 values, SI units (kg, kg m^2, kg m), all six legs sharing one set of leg values:

======  ============================================================================
0       m1, the cross's mass
1-3     J1, the cross's inertia about S1 in [e_h, n, k]
4       m2, the cylinder's mass
5-7     J2, the cylinder's inertia in [u, n, w] (about S1 or central: the reading)
8       m3, the piston's mass
9-11    J3, the piston's inertia in [n, w, u] (about S3 or central: the reading)
12      the lower platform's mass
13      the upper platform's mass m (with its payload)
14-16   the upper platform's tensor about H, diagonal (Jxx, Jyy, Jzz), platform frame
17-19   the same tensor's products (Jxy, Jxz, Jyz) (tensor entries)
20-22   the upper platform's first moment m c about H, platform frame
======  ============================================================================
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..errors import ParameterError

PARAMETER_NAMES: tuple[str, ...] = (
    'inertia.cross_mass', 'inertia.cross_diagonal[0]', 'inertia.cross_diagonal[1]',
    'inertia.cross_diagonal[2]', 'inertia.cylinder_mass', 'inertia.cylinder_diagonal[0]',
    'inertia.cylinder_diagonal[1]', 'inertia.cylinder_diagonal[2]', 'inertia.piston_mass',
    'inertia.piston_diagonal[0]', 'inertia.piston_diagonal[1]', 'inertia.piston_diagonal[2]',
    'inertia.lower_platform_mass', 'inertia.upper_platform_mass',
    'inertia.upper_platform_diagonal[0]', 'inertia.upper_platform_diagonal[1]',
    'inertia.upper_platform_diagonal[2]', 'inertia.upper_platform_products[0]',
    'inertia.upper_platform_products[1]', 'inertia.upper_platform_products[2]',
    'upper_platform_first_moment[0]', 'upper_platform_first_moment[1]',
    'upper_platform_first_moment[2]',
)
"""The names of theta's entries: the model parameter (element) each one is, except the first
moment m c (kg m), which is ``inertia.upper_platform_mass`` times
``inertia.upper_platform_com``."""

N_PARAMETERS = len(PARAMETER_NAMES)

_ARRAYS = (('inertia.cross_diagonal', 1), ('inertia.cylinder_diagonal', 5),
           ('inertia.piston_diagonal', 9), ('inertia.upper_platform_diagonal', 14),
           ('inertia.upper_platform_products', 17))
_SCALARS = (('inertia.cross_mass', 0), ('inertia.cylinder_mass', 4), ('inertia.piston_mass', 8),
            ('inertia.lower_platform_mass', 12), ('inertia.upper_platform_mass', 13))


def parameter_vector(model) -> np.ndarray:
    """theta (23,) of a model (a :class:`~hybrid_robot_dynamics.model.RobotModel`), in the
    model's own reading of the leg inertias (``inertia.reference``)."""
    p = model.parameters
    theta = np.empty(N_PARAMETERS)
    for name, i in _SCALARS:
        theta[i] = p[name]
    for name, i in _ARRAYS:
        theta[i:i + 3] = p[name]
    theta[20:23] = p['inertia.upper_platform_mass'] * np.asarray(p['inertia.upper_platform_com'])
    return theta


def parameters_from_vector(theta, reference: str = 'joint') -> dict[str, Any]:
    """The model parameters (``inertia.*``) that theta (23,) describes, read with
    ``reference`` (``joint`` or ``com``, stored as ``inertia.reference``).

    The mass centre is the first moment divided by the upper platform's mass. No check of
    physical consistency is made here: :func:`~hybrid_robot_dynamics.model.build_model` makes
    it when a model is built from the result. Raises :class:`ParameterError` for a theta of the
    wrong shape, a non-finite one, or a first moment without mass.
    """
    t = np.asarray(theta, dtype=float)
    if t.shape != (N_PARAMETERS,) or not np.isfinite(t).all():
        raise ParameterError('theta', theta, f'expected {N_PARAMETERS} finite values')
    if reference not in ('joint', 'com'):
        raise ParameterError('inertia.reference', reference, 'must be one of "joint", "com"')
    out: dict[str, Any] = {'inertia.reference': reference}
    for name, i in _SCALARS:
        out[name] = float(t[i])
    for name, i in _ARRAYS:
        out[name] = [float(v) for v in t[i:i + 3]]
    m = t[13]
    if m > 0.0:
        out['inertia.upper_platform_com'] = [float(v) for v in t[20:23] / m]
    elif t[20:23].any():
        raise ParameterError(PARAMETER_NAMES[20], t[20:23].tolist(),
                             f'a first moment needs a mass (upper platform mass {m:g} kg)')
    else:
        out['inertia.upper_platform_com'] = [0.0, 0.0, 0.0]
    return out


class InertialConstants(NamedTuple):
    """The kernel's inertial constants: ``leg`` (m1, m2, m3, Au, An, Aw, J1k) with (Au, An,
    Aw) the summed central inertias of cylinder and piston in the leg frame [u, n, w] and J1k
    the cross's inertia about its first axis; ``platform_mass`` (both platforms);
    ``platform_tensor`` (Jxx, Jyy, Jzz, Jxy, Jxz, Jyz) about H and ``first_moment`` (m c),
    both in the upper platform's frame."""

    leg: tuple
    platform_mass: float
    platform_tensor: tuple
    first_moment: tuple


def inertial_constants(theta, reference: str, l2: float, l3: float) -> InertialConstants:
    """The kernel's inertial constants of theta (23,), linear in theta for a fixed
    ``reference`` and fixed lengths (theta is not checked: a basis vector is a valid input).

    The cylinder's frame is [u, n, w], the piston's [n, w, u]; under the ``joint`` reading
    each transverse entry loses m (l/2)^2 (parallel axes) on its way to the mass centre."""
    t = [float(v) for v in theta]
    m1, J1k, m2, m3 = t[0], t[3], t[4], t[8]
    s2 = s3 = 0.0
    if reference == 'joint':
        s2 = m2 * (l2 / 2) ** 2
        s3 = m3 * (l3 / 2) ** 2
    Au = t[5] + t[11]
    An = (t[6] - s2) + (t[9] - s3)
    Aw = (t[7] - s2) + (t[10] - s3)
    return InertialConstants((m1, m2, m3, Au, An, Aw, J1k), t[12] + t[13], tuple(t[14:20]),
                             tuple(t[20:23]))


BODIES = ('cross', 'cylinder', 'piston', 'lower_platform', 'upper_platform')
"""The bodies of :func:`pseudo_inertias`, in order (each of the six legs has a cross, a
cylinder and a piston with the same values)."""


def pseudo_inertias(theta, reference: str, l2: float, l3: float) -> dict[str, np.ndarray]:
    """The 4x4 pseudo-inertia matrix P = [[Sigma, h], [h^T, m]] of each body (Wensing, Kim,
    Slotine 2017), Sigma = tr(I_o)/2 1 - I_o the second moment and h = m c the first moment
    about the body frame's origin, I_o the tensor about that origin; linear in theta (23,)
    for a fixed ``reference`` and fixed lengths. A set of values is one that bodies can have
    exactly when every P is positive semidefinite.

    Origins and frames: the cross at S1 in [e_h, n, k] (its mass centre at S1); the cylinder
    at S1 in [u, n, w] (mass centre l2/2 along u); the piston at S3 in [n, w, u] (mass centre
    l3/2 along u); the lower platform at G (only its mass enters the dynamics, so its P has
    the mass alone); the upper platform at H in its frame.
    """
    t = np.asarray(theta, dtype=float)
    out = {}
    for name, m, diag, c in (('cross', t[0], t[1:4], (0.0, 0.0, 0.0)),
                             ('cylinder', t[4], t[5:8], (l2 / 2, 0.0, 0.0)),
                             ('piston', t[8], t[9:12], (0.0, 0.0, l3 / 2))):
        c = np.array(c)
        I_o = np.diag(diag)
        if reference == 'com' and name != 'cross':
            I_o = I_o + m * ((c @ c) * np.eye(3) - np.outer(c, c))
        out[name] = _pseudo(m, m * c, I_o)
    out['lower_platform'] = _pseudo(t[12], np.zeros(3), np.zeros((3, 3)))
    (xx, yy, zz), (xy, xz, yz) = t[14:17], t[17:20]
    out['upper_platform'] = _pseudo(t[13], t[20:23],
                                    np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    return out


def _pseudo(m, h, I_o) -> np.ndarray:
    P = np.empty((4, 4))
    P[:3, :3] = 0.5 * np.trace(I_o) * np.eye(3) - I_o
    P[:3, 3] = h
    P[3, :3] = h
    P[3, 3] = m
    return P
