"""The reference actuator controller: actuator-space PD plus feedforward, pure numpy.

``command = (f_ff if feedforward else 0) + kp (lambda_ref - lambda) + kd (v_ref - v)``,
then clipped to +-``max_effort`` (per leg; 0 = no clip). This is the part a ros2_control
effort controller with a PID plays on hardware. The same functions serve the closed loop of
:mod:`.loop` and the ``actuator_controller`` node, so the two cannot drift apart.

When the inputs go stale (no fresh reference or measurement for ``input_timeout_s``),
:func:`stale_command` says what to command, by ``on_stale``:

* ``pd_hold`` (default): PD to the last reference stroke with zero reference speed, and the
  last feedforward force kept. The robot brakes to the last reference pose and holds it; the
  held feedforward carries the load it carried (its inertial part fades as the motion stops,
  and the PD takes up the difference). This is what a motion controller does on a lost
  trajectory stream: hold position, never let go.
* ``hold_last``: repeat the last command unchanged (what a ``JointGroupEffortController``
  does when its command topic falls silent). With no feedback, the robot drifts.
* ``zero``: command zero force. The robot falls under gravity; only for a test bench.

:class:`Controller` is the node's whole logic without ROS: it checks every input and every
command it computes (:func:`check_inputs`, :func:`check_command`), pairs references with
measurements, decides when the reference is stale, and brings the robot back from the held
pose to a reference that returns after an outage along a bounded ramp (``recovery_speed``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import params as _params
from ..errors import HybridRobotError
from ..model import LEG_NAMES, RobotModel, default_model

ON_STALE = ('pd_hold', 'hold_last', 'zero')
"""Accepted ``on_stale`` behaviours (see the module docstring)."""

MAX_COMMAND_N = 1e9
"""Largest |force| (N) the controller ever commands (the simulated robot's bound, far beyond
any actuator of this robot); also the largest feedforward force a reference may carry.
``max_effort``, when set, is the tighter bound."""

GEOMETRY_NAMES = ('geometry.base_radius', 'geometry.platform_radius',
                  'geometry.module_height', 'geometry.joint_offset_angle',
                  'geometry.cylinder_length', 'geometry.piston_length')
"""The model parameters that set the cylinder's stroke [-l1, l2 - l1] (the controller's
node declares them too, so that the robot's params file applies)."""

REFERENCE_TOPIC = 'actuator_states'
MEASUREMENT_TOPIC = 'joint_states'
COMMAND_FIELD = 'actuator_commands.data'

RAMP_SHAPE_PEAK = 1.5
"""Peak slope of the ramp's smoothstep s(u) = 3u^2 - 2u^3 (at u = 1/2)."""


class InputError(HybridRobotError):
    """A refused input of the controller (``actuator_states``, ``joint_states``) or a
    computed command refused before publishing."""


@dataclass(frozen=True)
class ControllerGains:
    """Validated controller settings: ``kp`` (6,) N/m, ``kd`` (6,) N s/m, ``feedforward``,
    ``max_effort`` (6,) N (inf where no clip), ``input_timeout_s``, ``on_stale``,
    ``recovery_speed`` m/s, ``max_input_speed`` m/s (the plausible input speed),
    ``stroke_range`` (lowest, highest) m (the cylinder's, from the model), ``command_bound``
    (6,) N (the largest |command| published: ``max_effort`` where set, else
    :data:`MAX_COMMAND_N`)."""

    kp: np.ndarray
    kd: np.ndarray
    feedforward: bool
    max_effort: np.ndarray
    input_timeout_s: float
    on_stale: str
    recovery_speed: float
    max_input_speed: float
    stroke_range: tuple[float, float]
    command_bound: np.ndarray


def _per_leg(values) -> np.ndarray:
    a = np.array(values, dtype=float)
    out = np.repeat(a, 6) if a.size == 1 else a.copy()
    out.setflags(write=False)
    return out


def controller_gains(overrides: Mapping[str, Any] | None = None,
                     model: RobotModel | None = None) -> ControllerGains:
    """Validate controller parameters (``params.CONTROLLER_PARAMETERS``, overrides on the
    declared defaults); the stroke range is the cylinder's of ``model`` (default: the paper's
    robot). Raises :class:`ParameterError` naming the parameter and the value."""
    v = _params.table_values(_params.CONTROLLER_PARAMETERS, overrides)
    model = model if model is not None else default_model()
    limit = np.array(_per_leg(v['max_effort']))
    limit[limit == 0.0] = np.inf
    limit.setflags(write=False)
    bound = np.minimum(limit, MAX_COMMAND_N)
    bound.setflags(write=False)
    return ControllerGains(kp=_per_leg(v['kp']), kd=_per_leg(v['kd']),
                           feedforward=v['feedforward'], max_effort=limit,
                           input_timeout_s=v['input_timeout_s'], on_stale=v['on_stale'],
                           recovery_speed=v['recovery_speed'],
                           max_input_speed=v['max_input_speed'],
                           stroke_range=(float(model.stroke_min), float(model.stroke_max)),
                           command_bound=bound)


def pd_feedback(gains: ControllerGains, lambda_ref, v_ref, lam, v) -> np.ndarray:
    """The PD part kp (lambda_ref - lambda) + kd (v_ref - v), (6,) or (N, 6) N."""
    return gains.kp * (np.asarray(lambda_ref, float) - lam) \
        + gains.kd * (np.asarray(v_ref, float) - v)


def actuator_command(gains: ControllerGains, lambda_ref, v_ref, f_ff, lam, v) -> np.ndarray:
    """The command (6,) (or (N, 6)) N: feedforward (if enabled) + PD, clipped to
    +-max_effort. Arguments are arrays of six in the order A..F: reference stroke (m) and
    speed (m/s), feedforward force (N), measured stroke and speed."""
    cmd = pd_feedback(gains, lambda_ref, v_ref, lam, v)
    if gains.feedforward:
        cmd = cmd + np.asarray(f_ff, float)
    return np.clip(cmd, -gains.max_effort, gains.max_effort)


def stale_command(gains: ControllerGains, last_reference, last_command, lam, v
                  ) -> np.ndarray:
    """The command when the inputs are stale, by ``gains.on_stale``.

    ``last_reference`` = (lambda_ref, v_ref, f_ff) of the last valid reference (each (6,)),
    ``last_command`` the last command sent (6,), ``lam``/``v`` the newest measurement.
    """
    if gains.on_stale == 'zero':
        return np.zeros(6)
    if gains.on_stale == 'hold_last':
        return np.array(last_command, dtype=float)
    lam_ref, _, f_ff = last_reference
    return actuator_command(gains, lam_ref, np.zeros(6), f_ff, lam, v)


# -- what the controller accepts and publishes --------------------------------------------------

def _first(bad: np.ndarray) -> int:
    return int(np.argmax(bad))


def check_inputs(gains: ControllerGains, topic: str, lam, v, f=None) -> None:
    """Refuse an input that is not six finite, plausible values per field: a stroke outside
    the cylinder ``gains.stroke_range``, a speed beyond ``gains.max_input_speed``, a force (the
    reference's feedforward ``f``) beyond :data:`MAX_COMMAND_N`. Raises :class:`InputError`
    naming ``topic``'s field, the values, the leg and the bound."""
    lo, hi = gains.stroke_range
    fields = (('position', lam, 'm', None), ('velocity', v, 'm/s', gains.max_input_speed),
              ('effort', f, 'N', MAX_COMMAND_N))
    for name, x, unit, bound in fields:
        if x is None:
            continue
        x = np.asarray(x, dtype=float)
        if x.shape != (6,):
            raise InputError(f'{topic}.{name}', x.tolist()[:8], f'expected 6 values (A..F), '
                             f'got shape {x.shape}')
        bad = ~np.isfinite(x)
        if bad.any():
            k = _first(bad)
            raise InputError(f'{topic}.{name}', x.tolist(),
                             f'actuator_{LEG_NAMES[k]}: {float(x[k])!r} is not finite',
                             leg=LEG_NAMES[k])
        if bound is None:
            bad = (x < lo) | (x > hi)
            if bad.any():
                k = _first(bad)
                raise InputError(f'{topic}.{name}', x.tolist(),
                                 f'actuator_{LEG_NAMES[k]}: {float(x[k])!r} m is outside the '
                                 f'cylinder [{lo:.6g}, {hi:.6g}] m', leg=LEG_NAMES[k])
        else:
            bad = np.abs(x) > bound
            if bad.any():
                k = _first(bad)
                what = 'max_input_speed' if name == 'velocity' else 'the plausible force'
                raise InputError(f'{topic}.{name}', x.tolist(),
                                 f'actuator_{LEG_NAMES[k]}: {float(x[k])!r} {unit} is beyond '
                                 f'+-{bound:g} {unit} ({what})', leg=LEG_NAMES[k])


def check_command(gains: ControllerGains, cmd) -> np.ndarray:
    """``cmd`` as a (6,) float array if it is six finite values within
    ``gains.command_bound``; else :class:`InputError` naming ``actuator_commands.data``."""
    c = np.asarray(cmd, dtype=float)
    if c.shape != (6,):
        raise InputError(COMMAND_FIELD, c.ravel().tolist()[:8],
                         f'computed command has shape {c.shape}, expected 6 values')
    bad = ~np.isfinite(c)
    if bad.any():
        k = _first(bad)
        raise InputError(COMMAND_FIELD, c.tolist(), f'actuator_{LEG_NAMES[k]}: computed '
                         f'{float(c[k])!r} is not finite', leg=LEG_NAMES[k])
    bad = np.abs(c) > gains.command_bound
    if bad.any():
        k = _first(bad)
        raise InputError(COMMAND_FIELD, c.tolist(), f'actuator_{LEG_NAMES[k]}: computed '
                         f'{float(c[k])!r} N is beyond +-{gains.command_bound[k]:g} N',
                         leg=LEG_NAMES[k])
    return c


# -- the state machine ------------------------------------------------------------------------

@dataclass(frozen=True)
class Command:
    """One command to publish: ``force`` (6,) N (six finite values within the bound),
    ``stamp_ns`` (the stamp of the measurement it answers) and ``kind``: ``'tracking'``,
    ``'recovering'`` (on the ramp back from the held pose), ``'stale'`` (by ``on_stale``) or
    ``'held'`` (the computed command was refused; the fallback of ``on_stale`` or the last
    good command instead)."""

    force: np.ndarray
    stamp_ns: int
    kind: str


@dataclass
class _Input:
    lam: np.ndarray
    v: np.ndarray
    f: np.ndarray | None
    stamp_ns: int
    wall: float  # monotonic seconds of its arrival


@dataclass
class _Ramp:
    lam_hold: np.ndarray  # the held stroke the ramp leaves
    f_hold: np.ndarray  # the held feedforward
    u: float  # progress 0..1
    stamp_ns: int  # the measurement stamp of the last step


COUNTERS = ('references received', 'references refused', 'measurements received',
            'measurements refused', 'commands published', 'stale commands',
            'commands refused', 'recoveries')


class Controller:
    """The controller's logic without ROS: feed it inputs with their stamp (ns) and arrival
    time (monotonic s), call :meth:`tick` from a watchdog; each call returns the
    :class:`Command` to publish, or None.

    Pairing:

    * ``lockstep`` false: one command per measurement, with the newest reference;
    * ``lockstep`` true: one command per measurement, with the reference of the same stamp,
      whichever arrives second; until it arrives the measurement waits (a measurement older
      than the newest reference gets no command: the robot has moved on, its state of the
      reference's instant is on its way).

    The reference is *stale* for a measurement when none arrived for ``input_timeout_s``
    (wall time), when (lockstep) the newest reference's stamp is more than
    ``input_timeout_s`` away from the measurement's (a stream that fell behind the loop, or
    runs ahead of it, can never pair again), or when (lockstep) a measurement waited
    ``input_timeout_s`` for its reference.
    A stale measurement gets the ``on_stale`` command at once, so the loop keeps its rate.

    The return: the first fresh command after stale ones starts a ramp from the held pose
    (the stroke and feedforward ``pd_hold`` held; with ``hold_last`` or ``zero``, the measured
    stroke) to the live reference, ``lambda = (1 - s) lambda_hold + s lambda_ref`` (the same
    blend for the feedforward, and its derivative for the reference speed), ``s`` a
    smoothstep of progress ``u`` advanced by the measurements' stamps so that the blend adds
    at most ``recovery_speed`` to any stroke's reference speed. The command is continuous
    where the ramp starts (the ramp's first reference is the held one, at zero speed) and
    where it ends; the return from a distance D takes about 1.5 D / ``recovery_speed``.

    Refusals: an input that :func:`check_inputs` refuses is counted and ignored (the last
    good input stays in use and goes stale); a computed command that :func:`check_command`
    refuses is counted and replaced by the ``on_stale`` command, or the last good command
    if that is refused too (nothing before the first good command).
    """

    def __init__(self, gains: ControllerGains, lockstep: bool = False):
        self.gains = gains
        self.lockstep = bool(lockstep)
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.last_error: InputError | None = None
        self.last_refused = False  # the newest input (or command) was refused
        self.command_refused = False  # the newest computed command was refused
        self.stroke_error = math.nan  # max |lambda_applied - lambda| of the last command
        self.feedback_force = math.nan  # rms of the PD part of the last command
        self.return_peak_error = math.nan  # max |lambda_applied - lambda| since a return began
        self.stale_reason = ''
        self._ref: _Input | None = None
        self._meas: _Input | None = None
        self._commanded: int | None = None  # stamp of the measurement last commanded
        self._kind: str | None = None  # kind of the last command
        self._applied: tuple[np.ndarray, np.ndarray] | None = None  # (lambda, f) last applied
        self._ramp: _Ramp | None = None
        self._last_good: np.ndarray | None = None

    def configure(self, gains: ControllerGains, lockstep: bool) -> None:
        """New settings (swapped in whole); the state is kept."""
        self.gains = gains
        self.lockstep = bool(lockstep)

    # -- inputs ----------------------------------------------------------------------------

    def refuse(self, err: InputError, what: str) -> None:
        """Count a refused input (``what``: ``'references'`` or ``'measurements'``) that
        never reached :meth:`reference` / :meth:`measurement` (a malformed message)."""
        self.counts[f'{what} received'] += 1
        self._refused(err, f'{what} refused')

    def _refused(self, err: InputError, counter: str) -> None:
        self.counts[counter] += 1
        self.last_error = err
        self.last_refused = True

    def reference(self, lam, v, f, stamp_ns: int, now: float) -> Command | None:
        """A reference (lambda_ref, v_ref, feedforward f, each (6,) A..F) stamped
        ``stamp_ns``, arrived at ``now``."""
        self.counts['references received'] += 1
        try:
            check_inputs(self.gains, REFERENCE_TOPIC, lam, v, f)
        except InputError as err:
            self._refused(err, 'references refused')
            return None
        self._ref = _Input(np.array(lam, float), np.array(v, float), np.array(f, float),
                           int(stamp_ns), now)
        self.last_refused = False
        return self._pair(now) if self.lockstep else None

    def measurement(self, lam, v, stamp_ns: int, now: float) -> Command | None:
        """A measurement (lambda, v, each (6,) A..F) stamped ``stamp_ns``, arrived at
        ``now``."""
        self.counts['measurements received'] += 1
        try:
            check_inputs(self.gains, MEASUREMENT_TOPIC, lam, v)
        except InputError as err:
            self._refused(err, 'measurements refused')
            return None
        self._meas = _Input(np.array(lam, float), np.array(v, float), None, int(stamp_ns), now)
        self.last_refused = False
        if self._ref is None:
            return None
        if self.lockstep:
            return self._pair(now)
        reason = self._stale_now(now)
        return self._stale(reason) if reason else self._fresh()

    def tick(self, now: float) -> Command | None:
        """The watchdog (call it often, e.g. every 10 ms): in lockstep, a measurement that
        waited ``input_timeout_s`` for its reference gets the ``on_stale`` command."""
        if not self.lockstep or self._ref is None or not self._pending():
            return None
        reason = self._stale_now(now)
        if not reason and now - self._meas.wall > self.gains.input_timeout_s:
            reason = (f'no actuator_states stamped {self._meas.stamp_ns * 1e-9:.9g} s (the '
                      f'measurement\'s) within {self.gains.input_timeout_s:g} s')
        return self._stale(reason) if reason else None

    # -- what the node reports ---------------------------------------------------------------

    def reference_state(self, now: float) -> str:
        """``'waiting'`` (no reference yet), ``'stale'``, ``'recovering'``, ``'held'`` (the
        last computed command was refused) or ``'tracking'``."""
        if self._ref is None:
            return 'waiting'
        reason = self._wall_stale(now)
        if reason:
            self.stale_reason = reason
            return 'stale'
        if self._kind == 'stale':
            return 'stale'
        if self._kind == 'held':
            return 'held'
        if self._ramp is not None:
            return 'recovering'
        return 'tracking'

    def measurement_stale(self, now: float) -> bool:
        """No measurement for ``input_timeout_s`` (in lockstep not while the newest one
        still waits for its command: the robot waits for it, sim time stands still)."""
        m = self._meas
        if m is None or now - m.wall <= self.gains.input_timeout_s:
            return False
        return not (self.lockstep and self._pending() and self._ref is not None)

    def ramp_left(self) -> float:
        """How far (max over the legs, m) the applied reference still is from the live one
        on the ramp (0 when not recovering)."""
        r, ref = self._ramp, self._ref
        if r is None or ref is None:
            return 0.0
        s = _smoothstep(r.u)
        return float((1.0 - s) * np.max(np.abs(ref.lam - r.lam_hold)))

    def reference_age(self, now: float) -> float:
        return now - self._ref.wall if self._ref is not None else math.nan

    def measurement_age(self, now: float) -> float:
        return now - self._meas.wall if self._meas is not None else math.nan

    @property
    def has_reference(self) -> bool:
        return self._ref is not None

    @property
    def has_measurement(self) -> bool:
        return self._meas is not None

    # -- the decisions ----------------------------------------------------------------------

    def _pending(self) -> bool:
        return self._meas is not None and self._meas.stamp_ns != self._commanded

    def _wall_stale(self, now: float) -> str:
        timeout = self.gains.input_timeout_s
        if now - self._ref.wall > timeout:
            return f'no actuator_states for {timeout:g} s'
        return ''

    def _stale_now(self, now: float) -> str:
        reason = self._wall_stale(now)
        if reason or not self.lockstep or self._meas is None:
            return reason
        lag = (self._meas.stamp_ns - self._ref.stamp_ns) * 1e-9
        if abs(lag) > self.gains.input_timeout_s:
            return (f'the newest actuator_states is {abs(lag):.6g} s (stamp time) '
                    f'{"older" if lag > 0 else "newer"} than the measurement')
        return ''

    def _pair(self, now: float) -> Command | None:
        if self._ref is None or not self._pending():
            return None
        reason = self._stale_now(now)
        if reason:
            return self._stale(reason)
        if self._ref.stamp_ns == self._meas.stamp_ns:
            return self._fresh()
        return None  # the reference (or the state) of this instant is still on its way

    def _fresh(self) -> Command | None:
        g, ref, meas = self.gains, self._ref, self._meas
        if self._kind in ('stale', 'held') and self._ramp is None:
            if g.on_stale == 'pd_hold' and self._applied is not None:
                lam_hold, f_hold = self._applied
            else:
                lam_hold = meas.lam.copy()
                f_hold = self._applied[1] if self._applied is not None else ref.f
            self._ramp = _Ramp(lam_hold, f_hold, 0.0, meas.stamp_ns)
            self.counts['recoveries'] += 1
            self.return_peak_error = 0.0
        lam_a, v_a, f_a = ref.lam, ref.v, ref.f
        kind = 'tracking'
        if self._ramp is not None:
            lam_a, v_a, f_a = self._ramp_step(self._ramp, ref, meas.stamp_ns)
            if self._ramp.u >= 1.0:
                self._ramp = None
            else:
                kind = 'recovering'
        cmd = actuator_command(g, lam_a, v_a, f_a, meas.lam, meas.v)
        return self._emit(cmd, kind, lam_a, f_a)

    def _ramp_step(self, r: _Ramp, ref: _Input, stamp_ns: int):
        g = self.gains
        dt = min(max((stamp_ns - r.stamp_ns) * 1e-9, 0.0), g.input_timeout_s)
        r.stamp_ns = max(r.stamp_ns, stamp_ns)
        gap = ref.lam - r.lam_hold
        dist = float(np.max(np.abs(gap)))
        if dist <= 1e-12:
            r.u = 1.0
            rate = 0.0
        else:
            rate = g.recovery_speed / (RAMP_SHAPE_PEAK * dist)  # du/dt
            r.u = min(1.0, r.u + rate * dt)
        u = r.u
        s = _smoothstep(u)
        s_dot = 6.0 * u * (1.0 - u) * rate if u < 1.0 else 0.0
        lam_a = r.lam_hold + s * gap
        v_a = s * ref.v + s_dot * gap
        f_a = r.f_hold + s * (ref.f - r.f_hold)
        return lam_a, v_a, f_a

    def _stale(self, reason: str) -> Command | None:
        g, ref, meas = self.gains, self._ref, self._meas
        self.stale_reason = reason
        self._ramp = None  # a return under way is abandoned; the next one starts anew
        lam_h, f_h = self._applied if self._applied is not None else (ref.lam, ref.f)
        if g.on_stale == 'hold_last' and self._last_good is None:
            cmd = None
        else:
            last = self._last_good if self._last_good is not None else np.zeros(6)
            cmd = stale_command(g, (lam_h, None, f_h), last, meas.lam, meas.v)
        self.counts['stale commands'] += 1
        if cmd is None:
            self._commanded = meas.stamp_ns
            self._kind = 'stale'
            return None
        return self._emit(cmd, 'stale', lam_h if g.on_stale == 'pd_hold' else None, None)

    def _emit(self, cmd, kind: str, lam_a, f_a) -> Command | None:
        g, meas = self.gains, self._meas
        try:
            force = check_command(g, cmd)
        except InputError as err:
            self._refused(err, 'commands refused')
            self.command_refused = True
            force = self._fallback(kind)
            kind = 'held'
            if force is None:
                self._commanded = meas.stamp_ns
                self._kind = kind
                return None
        else:
            self.command_refused = False
            if kind != 'stale':
                self._applied = (np.array(lam_a, float), np.array(f_a, float))
        if lam_a is not None:
            self.stroke_error = float(np.max(np.abs(np.asarray(lam_a) - meas.lam)))
            if kind in ('tracking', 'recovering') and not math.isnan(self.return_peak_error):
                self.return_peak_error = max(self.return_peak_error, self.stroke_error)
        ff = f_a if (g.feedforward and f_a is not None) else 0.0
        self.feedback_force = float(np.sqrt(np.mean((force - ff) ** 2)))
        self._commanded = meas.stamp_ns
        self._kind = kind
        self._last_good = force
        self.counts['commands published'] += 1
        return Command(force, meas.stamp_ns, kind)

    def _fallback(self, kind: str) -> np.ndarray | None:
        """The command instead of a refused one: the ``on_stale`` command (unless that was
        the refused one), else the last good command."""
        g, ref, meas = self.gains, self._ref, self._meas
        if kind != 'stale' and not (g.on_stale == 'hold_last' and self._last_good is None):
            lam_h, f_h = self._applied if self._applied is not None else (ref.lam, ref.f)
            last = self._last_good if self._last_good is not None else np.zeros(6)
            try:
                return check_command(g, stale_command(g, (lam_h, None, f_h), last,
                                                      meas.lam, meas.v))
            except InputError:
                pass
        return self._last_good


def _smoothstep(u: float) -> float:
    return u * u * (3.0 - 2.0 * u)
