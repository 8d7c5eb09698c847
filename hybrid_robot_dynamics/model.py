"""The frozen robot model: validated parameters plus every derived constant.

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
from typing import Any, Mapping, NamedTuple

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

    ``kernel``: the constants of the dynamics' per-leg kernel and assembly
    (:class:`KernelConstants`), computed here once so that the frozen model never changes.

    Leg inertia: cylinder and piston share the leg's rotation, so their *central* inertias are
    summed in the leg frame [u, n, u x n]: ``leg_inertia_unw`` = (axial, about n, about u x n).
    ``cross_inertia_z`` is J1 about z (the only axis the cross turns about).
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
    cross_inertia_z: float
    leg_inertia_unw: tuple[float, float, float]
    platform_inertia: tuple[float, float, float]
    gravity: tuple[float, float, float]
    base_offsets: np.ndarray = field(repr=False)
    platform_offsets: np.ndarray = field(repr=False)
    base_offsets_list: tuple = field(repr=False, default=())
    platform_offsets_list: tuple = field(repr=False, default=())
    first_axes: np.ndarray = field(repr=False, default=None)
    first_axes_list: tuple = field(repr=False, default=())
    lower_yaw_free: bool = True
    stroke_limits: np.ndarray = field(repr=False, default=None)
    speed_limits: np.ndarray = field(repr=False, default=None)
    force_limits: np.ndarray = field(repr=False, default=None)
    min_singular_value_limit: float = 0.0
    limit_bounds: tuple = field(repr=False, default=())
    kernel: 'KernelConstants' = field(repr=False, default=None)

    @property
    def stroke_min(self) -> float:
        """Smallest actuator displacement: the piston's inner end at the cylinder's S1 end."""
        return -self.l1

    @property
    def stroke_max(self) -> float:
        """Largest actuator displacement: the piston's inner end at the cylinder's far end."""
        return self.l2 - self.l1

    def with_overrides(self, overrides: Mapping[str, Any]) -> 'RobotModel':
        """A new model: these parameters plus ``overrides`` (validated whole)."""
        return build_model(overrides, base=self.parameters)


class KernelConstants(NamedTuple):
    """Derived constants of the inverse-dynamics assembly (:mod:`.dynamics`), in the forms its
    one-sample path (Python floats) and its batch path (numpy columns) take.

    ``leg``: (m1, m2, m3, axial, transverse n, transverse u x n inertia of a leg, J1 about its
    first axis, gx, gy, gz, l2 / 2, l3 / 2), in the order the per-leg kernel unpacks them.
    ``lower_float``: per lower leg (cx, cy, axis) with c = S4 offset - S1 (G = 0) and axis
    None (the base-frame z) or the leg's first U-joint axis (kx, ky, kz);
    ``upper_float``: per upper leg (px, py, bx, by, axis), p its S4 offset in the platform
    frame, b its S1 offset from G. ``lower_array`` / ``upper_array``: the same as (3, 1)
    columns, the axis None when all three are z, else three (3, 1) columns.
    ``lower_arms``: (px, py) of S4 - G per lower leg; ``upper_arms``: (bx, by) of S1 - G per
    upper leg (the lever arms of a yaw of the lower platform). ``platform_mass``: lower plus
    upper platform mass; ``inv_r2``: 1 / r^2, the scale of the rotation block's Gram matrix.
    """

    leg: tuple
    lower_float: tuple
    upper_float: tuple
    lower_array: tuple
    upper_array: tuple
    lower_arms: tuple
    upper_arms: tuple
    platform_mass: float
    inv_r2: float


def _kernel_constants(p, m1, m2, m3, leg_unw, gravity, l2, l3, r, base_off, plat_off,
                      axes) -> KernelConstants:
    axis_list = [None if tuple(a) == (0.0, 0.0, 1.0) else tuple(a) for a in axes.tolist()]
    b = base_off.tolist()
    q = plat_off.tolist()
    lower_float = tuple((q[j][0] - b[j][0], q[j][1] - b[j][1], axis_list[j]) for j in range(3))
    upper_float = tuple((q[j][0], q[j][1], b[j][0], b[j][1], axis_list[j])
                        for j in range(3, 6))

    def column(values):
        c = np.array(values, dtype=float).reshape(3, 1)
        c.setflags(write=False)
        return c

    def group_axis(legs):
        if all(axis_list[j] is None for j in legs):
            return None
        return tuple(column([axes[j, i] for j in legs]) for i in range(3))

    lower_array = (column([c[0] for c in lower_float]), column([c[1] for c in lower_float]),
                   group_axis(range(3)))
    upper_array = tuple(column([c[i] for c in upper_float]) for i in range(4)) + (
        group_axis(range(3, 6)),)
    return KernelConstants(
        leg=(m1, m2, m3, leg_unw[0], leg_unw[1], leg_unw[2], p['inertia.cross_diagonal'][2],
             gravity[0], gravity[1], gravity[2], l2 / 2, l3 / 2),
        lower_float=lower_float, upper_float=upper_float, lower_array=lower_array,
        upper_array=upper_array, lower_arms=tuple((q[j][0], q[j][1]) for j in range(3)),
        upper_arms=tuple((b[j][0], b[j][1]) for j in range(3, 6)),
        platform_mass=p['inertia.lower_platform_mass'] + p['inertia.upper_platform_mass'],
        inv_r2=1.0 / (r * r))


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
    ref = p['inertia.reference']
    m2 = p['inertia.cylinder_mass']
    m3 = p['inertia.piston_mass']
    for name in ('inertia.cross_diagonal', 'inertia.cylinder_diagonal',
                 'inertia.piston_diagonal', 'inertia.upper_platform_diagonal'):
        _check_triangle(name, p[name], p[name])
    # cylinder frame [u, n, w]: axial index 0; piston frame [n, w, u]: axial index 2
    cyl = _central_diagonal('inertia.cylinder_diagonal', p['inertia.cylinder_diagonal'], m2,
                            l2 / 2, (1, 2), ref)
    pis = _central_diagonal('inertia.piston_diagonal', p['inertia.piston_diagonal'], m3,
                            l3 / 2, (0, 1), ref)
    leg_unw = (cyl[0] + pis[2], cyl[1] + pis[0], cyl[2] + pis[1])
    axis_kind = p['geometry.lower_first_axis']
    axes = np.zeros((6, 3))
    axes[:, 2] = 1.0
    if axis_kind == 'tangential':
        for k, a in enumerate(AZIMUTHS[:3]):
            axes[k] = (-math.sin(a), math.cos(a), 0.0)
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
    for arr in (axes, stroke, speed, force):
        arr.setflags(write=False)
    base_off = np.zeros((6, 3))
    plat_off = np.zeros((6, 3))
    for k, a in enumerate(AZIMUTHS):
        base_off[k] = (R * math.cos(a), R * math.sin(a), 0.0)
        plat_off[k] = (r * math.cos(a + nu), r * math.sin(a + nu), 0.0)
    base_off.setflags(write=False)
    plat_off.setflags(write=False)
    frozen = MappingProxyType({n: tuple(v) if isinstance(v, list) else v for n, v in p.items()})
    gravity = tuple(p['gravity'])
    kernel = _kernel_constants(p, p['inertia.cross_mass'], m2, m3, leg_unw, gravity, l2, l3, r,
                               base_off, plat_off, axes)
    return RobotModel(
        parameters=frozen, R=R, r=r, h=h, nu=nu, l2=l2, l3=l3, delta=delta, beta=beta,
        L0=L0, l1=l1, m1=p['inertia.cross_mass'], m2=m2, m3=m3,
        mp_lower=p['inertia.lower_platform_mass'], mp_upper=p['inertia.upper_platform_mass'],
        cross_inertia_z=p['inertia.cross_diagonal'][2], leg_inertia_unw=leg_unw,
        platform_inertia=tuple(p['inertia.upper_platform_diagonal']),
        gravity=gravity, base_offsets=base_off, platform_offsets=plat_off,
        base_offsets_list=tuple(map(tuple, base_off.tolist())),
        platform_offsets_list=tuple(map(tuple, plat_off.tolist())),
        first_axes=axes, first_axes_list=tuple(map(tuple, axes.tolist())),
        lower_yaw_free=axis_kind == 'vertical', stroke_limits=stroke, speed_limits=speed,
        force_limits=force, min_singular_value_limit=p['limits.min_singular_value'],
        limit_bounds=_limit_bounds(stroke, speed, force), kernel=kernel)


def _per_leg(p: Mapping[str, Any], name: str) -> np.ndarray:
    values = np.array(p[name], dtype=float)
    return np.repeat(values, 6) if values.size == 1 else values.copy()


def default_model() -> RobotModel:
    """The paper's example robot (the declared defaults)."""
    return build_model()


def model_from_file(path: str, overrides: Mapping[str, Any] | None = None) -> RobotModel:
    """Model from a ROS 2 params file plus optional overrides."""
    return build_model(overrides, base=_params.load_params_file(path))
