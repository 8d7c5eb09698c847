"""The one declaration table of the robot's parameters, params-file loading and validation.

Every parameter the library (and the ROS node) knows is declared exactly once, in
:data:`MODEL_PARAMETERS` (the robot model), :data:`NODE_PARAMETERS` (the node's own
settings), :data:`SIM_PARAMETERS` (the simulated robot's settings) and
:data:`CONTROLLER_PARAMETERS` (the reference actuator controller's). The params file
``config/hybrid_robot.yaml`` only overrides values; a test checks that its keys equal the declared
names. The ROS node builds its parameter descriptors from
these same tables.

Type rules (the same in YAML, ``-p NAME:=VALUE`` and ``ros2 param set``): an integer given for a
``double`` is the equal double (``mass: 2`` is 2.0); a bool or a string for a number is an
error; arrays must have the declared length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from .errors import ParameterError

DOUBLE = 'double'
DOUBLE_ARRAY = 'double_array'
STRING = 'string'
INTEGER = 'integer'
BOOL = 'bool'


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    ``low``/``high`` bound a double (or every element of an array); ``low_open`` makes the
    lower bound strict (``> low``). ``choices`` lists the allowed strings. ``read_only`` marks
    parameters a running node must not change.
    """

    name: str
    type: str
    default: Any
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    length: int | tuple[int, ...] | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False

    def range_text(self) -> str:
        """The valid range in words, for messages and descriptors."""
        if self.type == BOOL:
            return 'true or false'
        if self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.type == BOOL:
            return 'true or false'
        parts = []
        if self.low is not None:
            parts.append(f'{">" if self.low_open else ">="} {self.low:g}')
        if self.high is not None:
            parts.append(f'<= {self.high:g}')
        text = ' and '.join(parts) if parts else 'any finite value'
        if self.length is not None:
            text = f'{self._length_text()} values, each {text}'
        return text

    def lengths(self) -> tuple[int, ...]:
        """Allowed array lengths."""
        return self.length if isinstance(self.length, tuple) else (self.length,)

    def _length_text(self) -> str:
        return ' or '.join(str(n) for n in self.lengths())


_PI = math.pi

MODEL_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('geometry.base_radius', DOUBLE, 0.6, 'm',
              'R: radius of the circle of the legs\' base joints S1 (base for A, B, C; lower '
              'platform for D, E, F)', low=0.0, low_open=True),
    ParamSpec('geometry.platform_radius', DOUBLE, 0.2, 'm',
              'r: radius of the circle of the legs\' platform joints S4', low=0.0,
              low_open=True),
    ParamSpec('geometry.module_height', DOUBLE, 0.8, 'm',
              'h: height of G above O and of H above G at home', low=0.0, low_open=True),
    ParamSpec('geometry.joint_offset_angle', DOUBLE, _PI / 6, 'rad',
              'nu: azimuth offset of a leg\'s platform joint from its base joint (paper eq. 1)',
              low=0.0, high=_PI, low_open=True),
    ParamSpec('geometry.cylinder_length', DOUBLE, 1.0, 'm', 'l2: length of each cylinder',
              low=0.0, low_open=True),
    ParamSpec('geometry.piston_length', DOUBLE, 0.6, 'm', 'l3: length of each piston',
              low=0.0, low_open=True),
    ParamSpec('geometry.lower_first_axis', STRING, 'vertical', '',
              'first axis of the lower legs\' base U joints: "vertical" (the paper: the legs '
              'do not resist yaw of the lower platform, an ideal translation lock does, see '
              'tau_lock) or "tangential" (Tsai-style: horizontal, tangent to the base circle; '
              'the legs hold the yaw)', choices=('vertical', 'tangential')),
    ParamSpec('inertia.reference', STRING, 'joint', '',
              'point the leg bodies\' inertia tensors are given about: "joint" (S1 for the '
              'cylinder, S3 for the piston; the paper\'s eq. 9) or "com" (central)',
              choices=('joint', 'com')),
    ParamSpec('inertia.cross_mass', DOUBLE, 0.0, 'kg',
              'm1: mass of each U-joint cross, a point mass at S1', low=0.0),
    ParamSpec('inertia.cross_diagonal', DOUBLE_ARRAY, [0.0, 0.0, 0.0], 'kg m^2',
              'J1: inertia of the cross about S1 in the cross frame [e_h, n, z]', low=0.0,
              length=3),
    ParamSpec('inertia.cylinder_mass', DOUBLE, 1.0, 'kg', 'm2: mass of each cylinder',
              low=0.0),
    ParamSpec('inertia.cylinder_diagonal', DOUBLE_ARRAY, [0.01, 0.325, 0.325], 'kg m^2',
              'J2: cylinder inertia in the cylinder frame [u, n, u x n], about S1 (joint) or '
              'the mass centre (com)', low=0.0, length=3),
    ParamSpec('inertia.piston_mass', DOUBLE, 0.75, 'kg', 'm3: mass of each piston', low=0.0),
    ParamSpec('inertia.piston_diagonal', DOUBLE_ARRAY, [0.325, 0.325, 0.01], 'kg m^2',
              'J3: piston inertia in the piston frame [n, u x n, u], about S3 (joint) or the '
              'mass centre (com)', low=0.0, length=3),
    ParamSpec('inertia.lower_platform_mass', DOUBLE, 5.0, 'kg',
              'mass of the lower (translating) platform, centred at G', low=0.0),
    ParamSpec('inertia.upper_platform_mass', DOUBLE, 5.0, 'kg',
              'mass of the upper (rotating) platform with its payload; its mass centre is '
              'inertia.upper_platform_com', low=0.0),
    ParamSpec('inertia.upper_platform_diagonal', DOUBLE_ARRAY, [0.6, 0.6, 1.2], 'kg m^2',
              'Jp: diagonal [Jxx, Jyy, Jzz] of the upper platform\'s (with payload) inertia '
              'tensor about H in the platform frame', low=0.0, length=3),
    ParamSpec('inertia.upper_platform_products', DOUBLE_ARRAY, [0.0, 0.0, 0.0], 'kg m^2',
              'off-diagonal entries [Jxy, Jxz, Jyz] of the same tensor about H (tensor entries: '
              'a point mass m at (x, y, z) adds Jxy = -m x y); with the diagonal and the mass '
              'centre, the tensor about the mass centre must be one a body can have', length=3),
    ParamSpec('inertia.upper_platform_com', DOUBLE_ARRAY, [0.0, 0.0, 0.0], 'm',
              'mass centre of the upper platform with its payload, relative to H, in the '
              'platform frame', length=3),
    ParamSpec('gravity', DOUBLE_ARRAY, [0.0, 0.0, -9.81], 'm/s^2',
              'gravitational acceleration in the base frame', length=3),
    ParamSpec('limits.stroke_min', DOUBLE_ARRAY, [0.0], 'm',
              'lowest allowed actuator displacement lambda, shared (1 value) or per leg A..F '
              '(6 values); 0 means no bound beyond the cylinder (lambda >= -l1); a nonzero '
              'bound must be below the leg\'s limits.stroke_max (equal nonzero bounds, an '
              'empty stroke, are refused)', length=(1, 6)),
    ParamSpec('limits.stroke_max', DOUBLE_ARRAY, [0.0], 'm',
              'highest allowed actuator displacement lambda, shared or per leg; 0 means no '
              'bound beyond the cylinder (lambda <= l2 - l1); both 0 means no stroke limit',
              length=(1, 6)),
    ParamSpec('limits.max_speed', DOUBLE_ARRAY, [0.0], 'm/s',
              'largest allowed actuator speed |v|, shared or per leg; 0 means no limit',
              low=0.0, length=(1, 6)),
    ParamSpec('limits.max_force', DOUBLE_ARRAY, [0.0], 'N',
              'largest allowed actuator force |f|, shared or per leg; 0 means no limit',
              low=0.0, length=(1, 6)),
    ParamSpec('limits.min_singular_value', DOUBLE, 0.0, '',
              'singularity margin: smallest allowed singular value of the normalised '
              'actuator Jacobian (angular columns divided by r); 0 means no margin (poses '
              'below 1e-6 are always refused as singular)', low=0.0),
)

MAX_POINTS_DEFAULT = 20
"""Default of ``max_points``. Measured on the 2-core development machine (shared): a
setpoint with several points costs about 1 ms whatever its length (about 0.6 ms the batch
library call, 0.15 ms decoding and checking, the rest the outputs); its points add about
5 us each once their layout is known and about 40 us each the first time a layout is seen
(the CDR walk). 20 points keep what the points add within one 1 ms control period (1 kHz)
in both cases."""

NODE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('base_frame', STRING, 'base_link', '',
              'frame id setpoints must carry and outputs are expressed in', read_only=True),
    ParamSpec('input_timeout_s', DOUBLE, 0.1, 's',
              'time without a valid setpoint after which the node times out; the node '
              'waits at least 10 input periods of the live stream (and at least 0.1 s '
              'until the period is measured), so static forces never interleave with a '
              'live stream', low=0.0, low_open=True),
    ParamSpec('on_timeout', STRING, 'stop', '',
              'what to do on timeout: "stop" (publish nothing) or "hold_static" (publish the '
              'static forces at the last valid pose)', choices=('stop', 'hold_static')),
    ParamSpec('limits.on_violation', STRING, 'reject', '',
              'a sample beyond a limit (limits.*): "reject" (publish nothing, diagnostics '
              'ERROR) or "clamp" (forces clamped to limits.max_force, diagnostics WARN)',
              choices=('reject', 'clamp')),
    ParamSpec('max_points', INTEGER, MAX_POINTS_DEFAULT, '',
              'most points a setpoint may carry; a longer one is rejected from the CDR length '
              'of its points before anything is decoded (the default keeps the cost the '
              'points add to a setpoint within one 1 ms control period)', low=1,
              high=1_000_000),
)

SCENARIO_NAMES = ('general', 'vertical_yaw', 'x_roll')
"""The paper's eq. 5 reference motions (``trajectories.SCENARIOS``; a test checks they agree)."""

MOTION_NAMES = SCENARIO_NAMES + ('excitation',)
"""Every motion the publisher plays: the paper's and the excitation (``trajectories.MOTIONS``;
a test checks they agree)."""

PUBLISHER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('rate_hz', DOUBLE, 1000.0, 'Hz', 'publish rate (the pass is precomputed: the '
              '3 s of a paper scenario, excitation.periods periods of the excitation, at most '
              '1,000,000 setpoints)', low=0.0, low_open=True, high=10_000.0, read_only=True),
    ParamSpec('scenario', STRING, 'general', '', 'reference motion: the paper\'s eq. 5 '
              'scenarios, or excitation (a periodic Fourier motion for identify, designed at '
              'start for the robot of the model parameters: limits, low condition number)',
              choices=MOTION_NAMES, read_only=True),
    ParamSpec('loop', BOOL, False, '', 'true: play forward and backward forever; false: one '
              'pass, then idle', read_only=True),
    ParamSpec('wait_for_subscribers', INTEGER, 0, '', 'matched subscriptions of setpoint to '
              'wait for before starting', low=0, high=1000, read_only=True),
    ParamSpec('excitation.period_s', DOUBLE, 12.5, 's', 'period of the excitation motion',
              low=0.1, high=3600.0, read_only=True),
    ParamSpec('excitation.harmonics', INTEGER, 5, '', 'harmonics of the excitation\'s Fourier '
              'series', low=1, high=50, read_only=True),
    ParamSpec('excitation.amplitude', DOUBLE, 0.9, '', 'fraction of the largest amplitude '
              'within the limits', low=0.0, low_open=True, high=1.0, read_only=True),
    ParamSpec('excitation.seed', INTEGER, 0, '', 'seed of the excitation\'s candidate draws '
              '(the motion is deterministic for a seed)', low=0, high=2 ** 62, read_only=True),
    ParamSpec('excitation.periods', INTEGER, 2, '', 'periods in one pass of the excitation',
              low=1, high=1000, read_only=True),
    next(p for p in NODE_PARAMETERS if p.name == 'base_frame'),
)
"""The parameters of ``setpoint_publisher`` (with the model table, whose robot the excitation
is designed for; ``base_frame`` is the node's)."""

SIM_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('sim.timestep', DOUBLE, 1e-4, 's',
              'physics time step of the simulated robot (MuJoCo); 1e-4 s with RK4 keeps the '
              'open-loop robot within 1e-4 m of the library\'s motion over 3 s; at most 100 '
              'steps per sim.control_period_s', low=0.0, high=0.01, low_open=True),
    ParamSpec('sim.integrator', STRING, 'RK4', '',
              'MuJoCo integrator: "RK4" (4th-order Runge-Kutta, what the open-loop accuracy '
              'needs), "implicitfast", "implicit" or "Euler" (semi-implicit)',
              choices=('RK4', 'implicitfast', 'implicit', 'Euler')),
    ParamSpec('sim.translation_lock', BOOL, True, '',
              'true: the lower platform only translates (three slide joints, the ideal guide '
              'the paper assumes); false: it is free and the lower legs\' platform-side U '
              'joints are modelled as built, so nothing but sim.apply_lock_torque resists '
              'its yaw'),
    ParamSpec('sim.apply_lock_torque', BOOL, False, '',
              'with sim.translation_lock false: apply the given lock torque (the node\'s '
              'lock_torque, N m about +z) to the lower platform, as a guide would'),
    ParamSpec('sim.payload_mass', DOUBLE, 0.0, 'kg',
              'payload on the upper platform, its mass centre at H (the true robot differs '
              'from the controller\'s model)', low=0.0),
    ParamSpec('sim.payload_inertia', DOUBLE_ARRAY, [0.0, 0.0, 0.0], 'kg m^2',
              'payload inertia about H in the upper-platform frame (diagonal)', low=0.0,
              length=3),
    ParamSpec('sim.lower_platform_inertia', DOUBLE_ARRAY, [0.6, 0.6, 1.2], 'kg m^2',
              'central inertia of the lower platform in its frame (diagonal; by default the '
              'upper platform\'s Jp, the paper\'s two platforms being alike); it matters '
              'only with sim.translation_lock false, when the platform can yaw', low=0.0,
              length=3),
    ParamSpec('sim.constraint_time_constant_s', DOUBLE, 1e-4, 's',
              'time constant of the loop closures\' stabilisation (MuJoCo solref, critically '
              'damped): how fast a closure error is pulled back. Smaller is stiffer: 1e-4 '
              'keeps the open loop without the translation lock within 1e-4 m over 3 s, 1e-3 '
              'lets it drift up to 3e-3 m. At least sim.timestep with RK4, 2 sim.timestep '
              'with the other integrators (below that they go unstable)', low=0.0,
              high=0.02, low_open=True),
    ParamSpec('sim.max_residual_m', DOUBLE, 1e-3, 'm',
              'loop-closure residual above which the simulation counts as diverged and stops '
              'stepping', low=0.0, low_open=True),
    ParamSpec('sim.lockstep', BOOL, False, '',
              'false: run in real time; true: advance sim.control_period_s per command '
              'received (deterministic, as fast as the machine allows)'),
    ParamSpec('sim.control_period_s', DOUBLE, 1e-3, 's',
              'control period: how long one command is held (lockstep advances this much '
              'per command); a whole number of sim.timestep (at most 100 of them) and of '
              'nanoseconds', low=1e-4, high=1.0),
)
"""The simulated robot's own settings (``hybrid_robot_dynamics.sim``); the robot itself comes
from :data:`MODEL_PARAMETERS`."""

CONTROLLER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('kp', DOUBLE_ARRAY, [2.0e4], 'N/m',
              'stroke gain of the actuator PD, shared (1 value) or per leg A..F (6); 2e4: '
              '50 um of stroke per newton of force error', low=0.0, length=(1, 6)),
    ParamSpec('kd', DOUBLE_ARRAY, [2000.0], 'N s/m',
              'stroke-rate gain of the actuator PD, shared or per leg; 2000 (with kp 2e4): '
              'every mode of the paper\'s robot (actuator-space inertia 7.7 to 102 kg) decays '
              'at 10 /s or faster', low=0.0, length=(1, 6)),
    ParamSpec('feedforward', BOOL, True, '',
              'add the inverse-dynamics force f to the PD command'),
    ParamSpec('max_effort', DOUBLE_ARRAY, [0.0], 'N',
              'the command is clipped to +-max_effort, shared or per leg; 0 means no clip '
              '(a command beyond +-1e9 N, the simulated robot\'s bound, is never published)',
              low=0.0, high=1e9, length=(1, 6)),
    ParamSpec('input_timeout_s', DOUBLE, 0.1, 's',
              'age of the newest reference or measurement after which the inputs are stale '
              '(wall time; in lockstep also a reference whose stamp is this much older than '
              'the measurement\'s, or a measurement that waited this long for its reference)',
              low=0.0, low_open=True),
    ParamSpec('recovery_speed', DOUBLE, 0.1, 'm/s',
              'after stale input, the reference returns from the held pose to the live one '
              'along a ramp that adds at most this speed to any stroke (a distance D takes '
              'about 1.5 D / recovery_speed; the command is continuous where the ramp starts '
              'and ends); 0.1: about the fastest stroke speed of the paper\'s motions '
              '(0.13 m/s)', low=0.0, low_open=True, high=10.0),
    ParamSpec('max_input_speed', DOUBLE, 10.0, 'm/s',
              'largest |stroke speed| a reference or a measurement may carry; beyond it the '
              'message is refused (as a stroke outside the cylinder is)', low=0.0,
              low_open=True, high=1e6),
    ParamSpec('on_stale', STRING, 'pd_hold', '',
              'stale inputs: "pd_hold" (PD to the last reference stroke with zero reference '
              'speed, the last feedforward force kept), "hold_last" (repeat the last '
              'command) or "zero" (command zero force: the robot falls)',
              choices=('pd_hold', 'hold_last', 'zero')),
    ParamSpec('lockstep', BOOL, False, '',
              'true: one command per measurement and reference of the same stamp, whichever '
              'arrives second (with the simulated robot\'s sim.lockstep: a deterministic '
              'loop); false: one command per measurement, with the newest reference'),
)
"""The reference actuator controller's settings (``sim.controller``, ``actuator_controller``).
Its names may repeat a node parameter's (``input_timeout_s``): it is another node's table."""

MODEL_PARAMETER_NAMES: tuple[str, ...] = tuple(p.name for p in MODEL_PARAMETERS)
SIM_PARAMETER_NAMES: tuple[str, ...] = tuple(p.name for p in SIM_PARAMETERS)
_SPECS: dict[str, ParamSpec] = {p.name: p for p in MODEL_PARAMETERS + NODE_PARAMETERS
                                + SIM_PARAMETERS}
_CONTROLLER_SPECS: dict[str, ParamSpec] = {p.name: p for p in CONTROLLER_PARAMETERS}


def spec(name: str,
         table: Iterable[ParamSpec] | Mapping[str, ParamSpec] | None = None) -> ParamSpec:
    """The declaration of ``name`` (in ``table``, a tuple of specs or a name -> spec mapping;
    default: the model, node and sim tables); :class:`ParameterError` if no such parameter
    exists."""
    if table is None:
        specs = _SPECS
    elif table is CONTROLLER_PARAMETERS:
        specs = _CONTROLLER_SPECS
    elif isinstance(table, Mapping):
        specs = table
    else:
        specs = {p.name: p for p in table}
    try:
        return specs[name]
    except (KeyError, TypeError):
        raise ParameterError(name, None, unknown_reason(name, specs)) from None


def unknown_reason(name: str, known: Iterable[str]) -> str:
    """The reason for an unknown parameter name: the closest declared name, then all."""
    import difflib

    known = sorted(known)
    close = difflib.get_close_matches(str(name)[:200], known, n=1, cutoff=0.6)
    hint = f'did you mean {close[0]!r}? ' if close else ''
    return f'unknown parameter; {hint}declared: ' + ', '.join(known)


def defaults(table: Iterable[ParamSpec] = MODEL_PARAMETERS) -> dict[str, Any]:
    """The declared defaults as a flat ``{name: value}`` dict (fresh copies of lists)."""
    return {p.name: (list(p.default) if isinstance(p.default, list) else p.default)
            for p in table}


def coerce(name: str, value: Any,
           table: Iterable[ParamSpec] | Mapping[str, ParamSpec] | None = None) -> Any:
    """Check ``value`` against the declaration of ``name`` and return it in canonical form.

    Doubles come back as ``float`` (an ``int`` is accepted and converted), arrays as a
    ``list`` of ``float``, strings as ``str``, bools as ``bool`` (only a bool is one).
    ``table`` selects the declaration table (a tuple of specs or a name -> spec mapping;
    default: the model, node and sim tables). Raises :class:`ParameterError` naming the
    parameter and the value for a wrong type, a wrong length, a non-finite number or a value
    outside the declared range.
    """
    try:
        p = spec(name, table)
    except ParameterError as err:
        raise ParameterError(name, value, err.reason) from None
    if p.type == BOOL:
        if not isinstance(value, bool):
            try:
                import numpy as np
                ok = isinstance(value, np.bool_)
            except ImportError:  # pragma: no cover - numpy is a hard dependency
                ok = False
            if not ok:
                raise ParameterError(name, value, 'expected a bool (true or false), got '
                                     + type(value).__name__)
        return bool(value)
    if p.type == STRING:
        if not isinstance(value, str):
            raise ParameterError(name, value, f'expected a string, {p.range_text()}')
        if p.choices and value not in p.choices:
            raise ParameterError(name, value, f'must be {p.range_text()}')
        return value
    if p.type == DOUBLE:
        return _check_number(p, name, value)
    if p.type == INTEGER:
        if isinstance(value, bool) or not isinstance(value, int):
            try:
                import numpy as np
                ok = isinstance(value, np.integer)
            except ImportError:  # pragma: no cover - numpy is a hard dependency
                ok = False
            if not ok:
                raise ParameterError(name, value, 'expected an integer, got '
                                     + type(value).__name__)
        x = int(value)
        if (p.low is not None and x < p.low) or (p.high is not None and x > p.high):
            raise ParameterError(name, value, f'must be {p.range_text()}')
        return x
    # DOUBLE_ARRAY
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        raise ParameterError(name, value, f'expected an array of {p.length} numbers')
    items = list(value)
    if p.length is not None and len(items) not in p.lengths():
        raise ParameterError(name, value,
                             f'expected {p._length_text()} values, got {len(items)}')
    return [_check_number(p, f'{name}[{i}]', v, whole=value) for i, v in enumerate(items)]


def _check_number(p: ParamSpec, label: str, value: Any, whole: Any = None) -> float:
    shown = value if whole is None else whole
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            import numpy as np
            ok = isinstance(value, (np.integer, np.floating))
        except ImportError:  # pragma: no cover - numpy is a hard dependency
            ok = False
        if not ok:
            raise ParameterError(label, shown, 'expected a number (write e.g. 2.0), got '
                                 + type(value).__name__)
    x = float(value)
    if not math.isfinite(x):
        raise ParameterError(label, shown, 'must be finite')
    if p.low is not None and (x <= p.low if p.low_open else x < p.low):
        raise ParameterError(label, shown, f'must be {p.range_text()}')
    if p.high is not None and x > p.high:
        raise ParameterError(label, shown, f'must be {p.range_text()}')
    return x


def merge(base: Mapping[str, Any], overrides: Mapping[str, Any],
          table: Iterable[ParamSpec] | None = None) -> dict[str, Any]:
    """``base`` updated with ``overrides``, every override coerced (against ``table``, see
    :func:`coerce`); nothing is applied if any override is bad (the caller's ``base`` is never
    modified)."""
    out = dict(base)
    for name, value in overrides.items():
        out[name] = coerce(name, value, table)
    return out


def table_values(table: tuple[ParamSpec, ...], overrides: Mapping[str, Any] | None = None
                 ) -> dict[str, Any]:
    """The declared defaults of ``table`` updated with ``overrides``, each validated; a name
    not in ``table`` is an error. Nothing is half-applied: the result exists only if every
    override is valid."""
    return merge(defaults(table), overrides or {}, table)


def flatten_params_yaml(doc: Any, source: str = 'params file',
                        node_name: str = 'inverse_dynamics') -> dict[str, Any]:
    """Flatten a ROS 2 params-file document to ``{dotted.name: value}``.

    Accepts the standard layout ``{'/**': {'ros__parameters': {...nested...}}}``; entries
    for ``/**``, ``node_name`` and ``/node_name`` are merged in that order. Names are not
    checked here (see :func:`load_params_file`).
    """
    if not isinstance(doc, dict):
        raise ParameterError(source, doc, 'not a ROS 2 params file (expected a mapping '
                             'like "/**: {ros__parameters: {...}}")')
    flat: dict[str, Any] = {}
    found = False
    for key in ('/**', node_name, '/' + node_name):
        entry = doc.get(key)
        if entry is None:
            continue
        if not isinstance(entry, dict) or 'ros__parameters' not in entry:
            raise ParameterError(f'{source}: {key}', entry, 'expected "ros__parameters:"')
        found = True
        _flatten(entry['ros__parameters'] or {}, '', flat)
    if not found:
        raise ParameterError(source, sorted(doc), 'no "/**" or '
                             f'"{node_name}" entry with ros__parameters')
    return flat


def _flatten(node: Mapping[str, Any], prefix: str, out: dict[str, Any]) -> None:
    for key, value in node.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            _flatten(value, name + '.', out)
        else:
            out[name] = value


def load_params_file(path: str, node_name: str = 'inverse_dynamics') -> dict[str, Any]:
    """Read a ROS 2 params file and return the validated model parameters (defaults updated
    with the file's values). Node parameters in the file are checked but not returned.

    The file is read through :mod:`.safe_yaml` (a regular file of bounded size, no aliases or
    anchors, scalars typed as ROS 2's params parser types them). Raises
    :class:`ParameterError` naming the file and the parameter for anything bad; an unknown
    name gets the closest declared one.
    """
    from . import safe_yaml  # local import: only file loading needs YAML

    try:
        doc = safe_yaml.load_file(path, scalars='ros')
    except safe_yaml.YamlError as err:
        raise ParameterError(str(path), None, _without_source(str(err), str(path))) from None
    flat = flatten_params_yaml(doc, str(path), node_name)
    model_over = {}
    for name, value in flat.items():
        try:
            coerce(name, value)  # unknown names and bad node values fail here, too
        except ParameterError as err:
            raise ParameterError(err.field, err.value, f'{err.reason} (in {path})') from None
        if name in MODEL_PARAMETER_NAMES:
            model_over[name] = value
    return merge(defaults(), model_over)


def parse_override(text: str) -> tuple[str, Any]:
    """Parse one ``NAME:=VALUE`` override as ``--ros-args -p`` does (YAML value syntax, read
    through :mod:`.safe_yaml`: no aliases or anchors; scalars typed as ROS 2's params parser
    types them, see ``safe_yaml``'s ``'ros'`` scalars).

    ``-p inertia.cylinder_mass:=2`` gives 2 (later coerced to 2.0), ``-p sim.timestep:=1e-4``
    1e-4, ``-p gravity:=[0, 0, -1.62]`` a list, ``-p inertia.reference:=com`` a string.
    """
    from . import safe_yaml

    name, sep, raw = text.partition(':=')
    if not sep or not name:
        raise ParameterError(text, text, 'expected NAME:=VALUE')
    name = name.strip()
    try:
        value = safe_yaml.loads(raw, source=name, scalars='ros') if raw.strip() else ''
    except safe_yaml.YamlError as err:
        raise ParameterError(name, raw, 'cannot parse value: '
                             + _without_source(str(err), name)) from None
    return name, value


def _without_source(message: str, source: str) -> str:
    """A :class:`safe_yaml.YamlError` message without its leading ``source: ``."""
    prefix = f'{source}: '
    return message[len(prefix):] if message.startswith(prefix) else message
