"""The frozen robot model: a validated parameter set and the geometry derived from it.

A :class:`RobotModel` is built once from a complete, validated parameter set
(:func:`build_model`) and never changes; a parameter change builds a new model and the caller
swaps it in whole. Lengths in m, masses in kg, inertias in kg m^2, angles in rad.

Derived constants (doc/model.md): tan(delta) = r sin(nu) / (R - r cos(nu)),
tan(beta) = h sin(delta) / (r sin(nu)), L0 = h / sin(beta), l1 = L0 - l3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from . import params as _params
from .errors import ParameterError

LEG_NAMES: tuple[str, ...] = ('A', 'B', 'C', 'D', 'E', 'F')
"""Actuator order in every array, message and CSV: lower module A, B, C, upper module D, E, F."""

AZIMUTHS: tuple[float, ...] = (0.0, 2 * math.pi / 3, -2 * math.pi / 3) * 2
"""Leg azimuths a (paper eq. 1): A/D 0, B/E 2 pi/3, C/F -2 pi/3."""


@dataclass(frozen=True)
class RobotModel:
    """Immutable robot model. Build it with :func:`build_model`; do not construct directly.

    ``parameters``: the validated parameter set it was built from, read-only (arrays as
    tuples).

    Geometry: ``R`` base radius, ``r`` platform radius, ``h`` module height, ``nu`` joint
    offset angle, ``l2`` cylinder length, ``l3`` piston length; derived ``delta``, ``beta``,
    ``L0`` (leg length at home), ``l1`` (piston inner-end offset at home).
    ``base_offsets`` (6, 3): S1 relative to O (legs A-C) or to G (legs D-F), base frame.
    ``platform_offsets`` (6, 3): S4 relative to G (legs A-C, base frame) or to H (legs D-F,
    upper-platform frame).

    ``first_axes`` (6, 3): unit first axis of each leg's base U joint, base frame (z for all
    legs, or tangential for the lower legs when ``geometry.lower_first_axis`` is
    ``tangential``); ``lower_yaw_free``: the lower legs do not resist yaw (vertical axes), so
    the translation lock carries tau_lock.
    Limits (``limits.*``, expanded per leg): ``stroke_limits`` (6, 2) [min, max] of lambda
    (-inf / inf where a bound is 0, i.e. disabled), ``speed_limits`` (6,) and
    ``force_limits`` (6,) (inf where disabled), ``min_singular_value_limit``;
    ``limit_bounds``: the enabled bounds as ``(kind, leg, bound)`` in the order the limits are
    checked (kind ``'stroke_min'``, ``'stroke_max'``, ``'max_speed'``, ``'max_force'``; legs
    0..5 within each).

    Inertia: ``m1``, ``m2``, ``m3`` (cross, cylinder, piston), ``mp_lower``, ``mp_upper``
    (platforms, the upper one with its payload); the upper platform's tensor about H in its
    frame, ``platform_inertia`` (diagonal Jxx, Jyy, Jzz) and ``platform_products`` (Jxy, Jxz,
    Jyz; tensor entries), whole as :attr:`upper_platform_tensor`; ``platform_com``, its mass
    centre relative to H in its frame; the rest as given in ``parameters``. The model holds
    no algorithm's constants: each algorithm derives (and caches) its own from these fields
    (e.g. :mod:`.dynamics.kernel`).
    """

    parameters: Mapping[str, Any] = field(repr=False)
    R: float
    r: float
    h: float
    nu: float
    l2: float
    l3: float
    delta: float
    beta: float
    L0: float
    l1: float
    m1: float
    m2: float
    m3: float
    mp_lower: float
    mp_upper: float
    platform_inertia: tuple[float, float, float]
    platform_products: tuple[float, float, float]
    platform_com: tuple[float, float, float]
    gravity: tuple[float, float, float]
    base_offsets: np.ndarray = field(repr=False)
    platform_offsets: np.ndarray = field(repr=False)
    first_axes: np.ndarray = field(repr=False, default=None)
    lower_yaw_free: bool = True
    stroke_limits: np.ndarray = field(repr=False, default=None)
    speed_limits: np.ndarray = field(repr=False, default=None)
    force_limits: np.ndarray = field(repr=False, default=None)
    min_singular_value_limit: float = 0.0
    limit_bounds: tuple = field(repr=False, default=())

    @property
    def stroke_min(self) -> float:
        """Smallest actuator displacement: the piston's inner end at the cylinder's S1 end."""
        return -self.l1

    @property
    def stroke_max(self) -> float:
        """Largest actuator displacement: the piston's inner end at the cylinder's far end."""
        return self.l2 - self.l1

    @property
    def upper_platform_tensor(self) -> np.ndarray:
        """The upper platform's (with payload) inertia tensor about H in its frame, (3, 3)
        kg m^2: :attr:`platform_inertia` on the diagonal, :attr:`platform_products` off it."""
        (xx, yy, zz), (xy, xz, yz) = self.platform_inertia, self.platform_products
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])

    def with_overrides(self, overrides: Mapping[str, Any]) -> 'RobotModel':
        """A new model: these parameters plus ``overrides`` (validated whole)."""
        return build_model(overrides, base=self.parameters)


def _limit_bounds(stroke, speed, force) -> tuple:
    out = []
    for kind, bounds in (('stroke_min', stroke[:, 0]), ('stroke_max', stroke[:, 1]),
                         ('max_speed', speed), ('max_force', force)):
        out.extend((kind, k, float(bounds[k])) for k in range(6) if math.isfinite(bounds[k]))
    return tuple(out)


def _central_diagonal(name: str, diag: list[float], mass: float, arm: float,
                      transverse: tuple[int, int], reference: str) -> list[float]:
    """Central inertia diagonal of a leg body. ``arm`` is the distance from the given
    reference point to the mass centre along the leg axis; ``transverse`` the indices of the
    two axes perpendicular to the leg."""
    out = list(diag)
    if reference == 'joint':
        for i in transverse:
            out[i] = diag[i] - mass * arm * arm
    tol = 1e-12 * max(1.0, max(abs(v) for v in diag))
    if min(out) < -tol:
        raise ParameterError(name, diag, f'about the mass centre the inertia would be {out} '
                             f'(negative) with inertia.reference = "{reference}"')
    _check_triangle(name, out, diag, f' about the mass centre (inertia.reference = '
                    f'"{reference}")' if reference == 'joint' else '')
    return out


def _check_triangle(name: str, d: list[float], shown: list[float], where: str = '') -> None:
    tol = 1e-12 * max(1.0, max(abs(v) for v in d))
    for i in range(3):
        if d[i] > d[(i + 1) % 3] + d[(i + 2) % 3] + tol:
            raise ParameterError(name, shown, f'violates the triangle inequality{where}: '
                                 f'element {i} ({d[i]:g}) exceeds the sum of the other two')


def build_model(overrides: Mapping[str, Any] | None = None,
                base: Mapping[str, Any] | None = None) -> RobotModel:
    """Validate a parameter set and build the frozen model.

    ``base`` (default: the declared defaults) is updated with ``overrides``; every value is
    checked (:func:`params.coerce`) and the combination is checked physically (home pose
    inside the workspace, inertias about the mass centres valid). Raises
    :class:`ParameterError` naming the parameter and the value; nothing is half-applied,
    because nothing is applied until the whole new model exists.
    """
    p = _params.merge(base if base is not None else _params.defaults(), overrides or {})
    missing = [n for n in _params.MODEL_PARAMETER_NAMES if n not in p]
    if missing:
        raise ParameterError(missing[0], None, 'missing parameter')
    extra = [n for n in p if n not in _params.MODEL_PARAMETER_NAMES]
    if extra:
        raise ParameterError(extra[0], p[extra[0]], 'not a model parameter')
    geometry = _geometry(p)
    _check_inertia(p)
    stroke, speed, force = _limits(p)
    frozen = MappingProxyType({n: tuple(v) if isinstance(v, list) else v for n, v in p.items()})
    return RobotModel(
        parameters=frozen, **geometry, m1=p['inertia.cross_mass'],
        m2=p['inertia.cylinder_mass'], m3=p['inertia.piston_mass'],
        mp_lower=p['inertia.lower_platform_mass'], mp_upper=p['inertia.upper_platform_mass'],
        platform_inertia=tuple(p['inertia.upper_platform_diagonal']),
        platform_products=tuple(p['inertia.upper_platform_products']),
        platform_com=tuple(p['inertia.upper_platform_com']),
        gravity=tuple(p['gravity']), first_axes=_first_axes(p['geometry.lower_first_axis']),
        lower_yaw_free=p['geometry.lower_first_axis'] == 'vertical', stroke_limits=stroke,
        speed_limits=speed, force_limits=force,
        min_singular_value_limit=p['limits.min_singular_value'],
        limit_bounds=_limit_bounds(stroke, speed, force))


def _geometry(p: Mapping[str, Any]) -> dict[str, Any]:
    """The geometry's fields of the model: the given lengths, the derived constants and the
    joints' offsets; the home pose must keep every piston inside its cylinder."""
    R = p['geometry.base_radius']
    r = p['geometry.platform_radius']
    h = p['geometry.module_height']
    nu = p['geometry.joint_offset_angle']
    l2 = p['geometry.cylinder_length']
    l3 = p['geometry.piston_length']
    delta = math.atan2(r * math.sin(nu), R - r * math.cos(nu))
    beta = math.atan2(h * math.sin(delta), r * math.sin(nu))
    L0 = h / math.sin(beta)
    l1 = L0 - l3
    if l1 < 0.0:
        raise ParameterError('geometry.piston_length', l3, f'longer than the home leg length '
                             f'L0 = {L0:.6g} m: the piston would leave its cylinder at home')
    if l1 > l2:
        raise ParameterError('geometry.cylinder_length', l2, f'shorter than l1 = L0 - l3 = '
                             f'{l1:.6g} m: the piston would leave its cylinder at home')
    base_off = np.zeros((6, 3))
    plat_off = np.zeros((6, 3))
    for k, a in enumerate(AZIMUTHS):
        base_off[k] = (R * math.cos(a), R * math.sin(a), 0.0)
        plat_off[k] = (r * math.cos(a + nu), r * math.sin(a + nu), 0.0)
    base_off.setflags(write=False)
    plat_off.setflags(write=False)
    return dict(R=R, r=r, h=h, nu=nu, l2=l2, l3=l3, delta=delta, beta=beta, L0=L0, l1=l1,
                base_offsets=base_off, platform_offsets=plat_off)


def _check_inertia(p: Mapping[str, Any]) -> None:
    """Every body's inertia one that a body can have (see :func:`_central_diagonal`)."""
    ref = p['inertia.reference']
    for name in ('inertia.cross_diagonal', 'inertia.cylinder_diagonal',
                 'inertia.piston_diagonal'):
        _check_triangle(name, p[name], p[name])
    # cylinder frame [u, n, w]: axial index 0; piston frame [n, w, u]: axial index 2
    _central_diagonal('inertia.cylinder_diagonal', p['inertia.cylinder_diagonal'],
                      p['inertia.cylinder_mass'], p['geometry.cylinder_length'] / 2, (1, 2), ref)
    _central_diagonal('inertia.piston_diagonal', p['inertia.piston_diagonal'],
                      p['inertia.piston_mass'], p['geometry.piston_length'] / 2, (0, 1), ref)
    _check_upper_platform(p)


_UPPER_PLATFORM = ('inertia.upper_platform_diagonal', 'inertia.upper_platform_products',
                   'inertia.upper_platform_com', 'inertia.upper_platform_mass')


def _check_upper_platform(p: Mapping[str, Any]) -> None:
    """The upper platform's tensor about its mass centre, J_c = J_H - m (|c|^2 I - c c^T),
    must be one a body can have: positive semidefinite, its principal moments satisfying the
    triangle inequality (to 1e-12 of the tensors' size). A refusal names the parameter that
    takes it outside (the mass centre if it is off H, else the products if any, else the
    diagonal) and quotes all four."""
    (xx, yy, zz), (xy, xz, yz) = p[_UPPER_PLATFORM[0]], p[_UPPER_PLATFORM[1]]
    c = np.array(p['inertia.upper_platform_com'], dtype=float)
    m = p['inertia.upper_platform_mass']
    shift = m * (float(c @ c) * np.eye(3) - np.outer(c, c))
    J_H = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    moments = np.linalg.eigvalsh(J_H - shift)
    tol = 1e-12 * max(float(np.abs(J_H).max()), float(np.abs(shift).max()))
    why = None
    if moments[0] < -tol:
        why = 'one of them negative'
    elif moments[2] > moments[0] + moments[1] + tol:
        why = 'breaking the triangle inequality (the largest exceeds the sum of the others)'
    if why is None:
        return
    name = (_UPPER_PLATFORM[2] if c.any() else _UPPER_PLATFORM[1]
            if any(p[_UPPER_PLATFORM[1]]) else _UPPER_PLATFORM[0])
    given = ', '.join(f'{n} = {p[n]!r}' for n in _UPPER_PLATFORM)
    raise ParameterError(name, p[name], 'no body has this upper platform: about its mass '
                         f'centre the inertia tensor has principal moments '
                         f'{[float(f"{v:.6g}") for v in moments]}, {why} ({given})')


def _first_axes(kind: str) -> np.ndarray:
    """(6, 3) unit first axes of the legs' base U joints: z, or tangential for legs A-C."""
    axes = np.zeros((6, 3))
    axes[:, 2] = 1.0
    if kind == 'tangential':
        for k, a in enumerate(AZIMUTHS[:3]):
            axes[k] = (-math.sin(a), math.cos(a), 0.0)
    axes.setflags(write=False)
    return axes


def _limits(p: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """stroke (6, 2), speed (6,), force (6,) limits per leg, +-inf where disabled (0)."""
    stroke = np.empty((6, 2))
    stroke[:, 0] = _per_leg(p, 'limits.stroke_min')
    stroke[:, 1] = _per_leg(p, 'limits.stroke_max')
    stroke[stroke[:, 0] == 0.0, 0] = -math.inf  # 0: no bound beyond the cylinder
    stroke[stroke[:, 1] == 0.0, 1] = math.inf
    for k in range(6):
        # equal nonzero bounds would leave the actuator no stroke at all: refused, never read
        # as "no limit" (only 0 disables a bound)
        if stroke[k, 0] >= stroke[k, 1]:
            raise ParameterError('limits.stroke_min', list(p['limits.stroke_min']),
                                 f'not below limits.stroke_max for leg {LEG_NAMES[k]} '
                                 f'({stroke[k, 0]:g} >= {stroke[k, 1]:g}): the allowed '
                                 'stroke would be empty (0 disables a bound)')
    speed = _per_leg(p, 'limits.max_speed')
    force = _per_leg(p, 'limits.max_force')
    speed[speed == 0.0] = math.inf
    force[force == 0.0] = math.inf
    for arr in (stroke, speed, force):
        arr.setflags(write=False)
    return stroke, speed, force


def _per_leg(p: Mapping[str, Any], name: str) -> np.ndarray:
    values = np.array(p[name], dtype=float)
    return np.repeat(values, 6) if values.size == 1 else values.copy()


def default_model() -> RobotModel:
    """The paper's example robot (the declared defaults)."""
    return build_model()


def model_from_file(path: str, overrides: Mapping[str, Any] | None = None) -> RobotModel:
    """Model from a ROS 2 params file plus optional overrides."""
    return build_model(overrides, base=_params.load_params_file(path))
