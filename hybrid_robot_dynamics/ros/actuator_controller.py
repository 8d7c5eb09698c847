"""The reference actuator controller (executable ``actuator_controller``, node
``actuator_controller``): actuator-space PD plus feedforward, the part a ros2_control effort
controller with PID plays on hardware. The logic is :class:`..sim.controller.Controller`
(pure, tested without ROS); this node is its wiring.

Topics (names, types and QoS from :mod:`..interface`):

* subscribes ``actuator_states`` (the ``inverse_dynamics`` node's output: reference stroke
  lambda_ref m, speed v_ref m/s, feedforward force f N, ``actuator_A..F``) and
  ``joint_states`` (the robot's measured lambda and v); names may come in any order and a
  ``joint_states`` may carry other joints too;
* publishes ``actuator_commands`` (``std_msgs/Float64MultiArray``, six forces A..F)::

      command = (f if feedforward else 0) + kp (lambda_ref - lambda) + kd (v_ref - v)

  clipped to +-``max_effort`` -- computed by :func:`..sim.controller.actuator_command` (the
  law the library's closed loop uses too); always six finite values within +-``max_effort``
  (where set) and +-1e9 N;
* ``/diagnostics`` at 1 Hz and promptly on a change: the reference's state (tracking, stale
  with the reason, recovering, held), stale measurements, refusals (counted, the last one
  named: field, value, reason), the last stroke error and feedback force, the settings.

When a command is computed:

* ``lockstep: false`` (default, real time): one command per measurement (``joint_states``),
  with the newest reference -- the controller runs at the robot's rate, as a ros2_control
  update does;
* ``lockstep: true`` (with the simulated robot's ``sim.lockstep``): one command per pair of a
  measurement and a reference with the *same stamp*, whichever arrives second. The simulated
  robot in lockstep stamps its state with its sim time and the setpoints carry the same clock
  (``setpoint_publisher`` on ``use_sim_time``), so each command depends only on the state and
  the reference of its instant: the run is deterministic. The controller itself needs no
  ``use_sim_time``.

Stale reference (``input_timeout_s``): none for ``input_timeout_s`` of wall time (so that it
also works when sim time stands still), or in lockstep the newest one stamped more than
``input_timeout_s`` before the measurement, or a measurement that waited ``input_timeout_s``
for its reference. Each measurement then gets at once the command ``on_stale`` says:
``pd_hold`` (PD to the last applied reference stroke with zero reference speed, plus its
feedforward force if ``feedforward``), ``hold_last`` (the last command again) or ``zero``
(zero force: the robot falls), so the loop keeps its rate. When fresh references return,
the reference ramps from the held pose back to the live one, adding at most
``recovery_speed`` to any stroke's speed; the diagnostics say "recovering" until it is back.
With the *measurement* stale nothing is published (there is nothing to feed back; an effort
interface, the simulated robot's too, holds the last command). Before the first reference
nothing is published.

Refused (counted, named in the diagnostics with field and value, the message ignored: the last
good input stays in use until it goes stale): a message with names missing or repeated,
lengths wrong, a value not finite, a stroke outside the cylinder [-l1, l2 - l1] (from the
``geometry.*`` parameters), a speed beyond ``max_input_speed``, a feedforward beyond 1e9 N. A
computed command that is not six finite values within the bound is not published: the
``on_stale`` command (or the last good command) is, and the diagnostics say ERROR.

Parameters: ``CONTROLLER_PARAMETERS`` (``kp``, ``kd``: one shared value or six; ``feedforward``,
switchable live; ``max_effort``; ``input_timeout_s``; ``on_stale``; ``recovery_speed``;
``max_input_speed``; ``lockstep``) and the six ``geometry.*`` parameters that set the
cylinder's stroke (the robot's params file applies), declared with descriptors; a change is
validated whole and swapped in whole, or refused with the reason.
"""

from __future__ import annotations

import gc
import math
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .. import interface as itf
from ..errors import HybridRobotError, shown
from ..model import build_model
from ..params import CONTROLLER_PARAMETERS, coerce, spec
from ..sim.controller import GEOMETRY_NAMES, Controller, InputError, controller_gains
from . import runtime
from .diagnostics import diagnostic_array
from .parameters import checked_value, declare_table, integers_to_doubles
from .qos import profile

NODE_NAME = 'actuator_controller'
DIAGNOSTICS_PERIOD_S = 1.0
DIAGNOSTICS_MIN_INTERVAL_S = 0.02
LOG_THROTTLE_S = 1.0
MAX_JOINTS = 256
"""A JointState with more names than this is refused (bounded cost per message)."""
MAX_MESSAGE_BYTES = 64 * 1024
"""A JointState whose serialized form is longer than this is refused before it is decoded
(256 joints with 64-character names and three arrays take about 25 KiB; decoding a 1e6-name
message would hold the callback for seconds)."""

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR

_INDEX = {name: i for i, name in enumerate(itf.ACTUATOR_NAMES)}
_NAMES = list(itf.ACTUATOR_NAMES)


def actuator_values(msg: JointState, topic: str, effort: bool
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``(position, velocity, effort or None)`` of the six actuators, each (6,) in the order
    A..F, from a JointState whose ``name`` holds ``actuator_A..F`` in any order (other joints
    allowed). Raises :class:`InputError` naming ``topic``'s field for a missing or repeated
    actuator or an array whose length is not one per name (the values themselves are checked
    by :func:`..sim.controller.check_inputs`)."""
    names = msg.name
    n = len(names)
    if n > MAX_JOINTS:
        raise InputError(f'{topic}.name', f'{n} names', f'more than {MAX_JOINTS} joints')
    if list(names) == _NAMES:
        idx = None
    else:
        idx = [-1] * 6
        for j, name in enumerate(names):
            k = _INDEX.get(name)
            if k is not None:
                if idx[k] >= 0:
                    raise InputError(f'{topic}.name', list(names), f'{name!r} given twice')
                idx[k] = j
        if min(idx) < 0:
            missing = [_NAMES[k] for k in range(6) if idx[k] < 0]
            raise InputError(f'{topic}.name', list(names)[:12],
                             'missing ' + ', '.join(missing))
    fields = ('position', 'velocity') + (('effort',) if effort else ())
    out = []
    for f in fields:
        arr = getattr(msg, f)
        if len(arr) != n:
            raise InputError(f'{topic}.{f}', f'{len(arr)} values',
                             f'expected {n} (one per name)')
        a = np.array(arr, dtype=float)
        out.append(a if idx is None else a[idx])
    return out[0], out[1], (out[2] if effort else None)


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class ActuatorController(Node):
    """See the module docstring. Raises :class:`HybridRobotError` at construction when the
    parameter overrides are invalid."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        table = CONTROLLER_PARAMETERS + tuple(spec(n) for n in GEOMETRY_NAMES)
        self._specs = {p.name: p for p in table}
        declared = declare_table(self, table)
        self._values = {n: coerce(n, v, self._specs) for n, v in declared.items()}
        self._gains = _gains(self._values)
        known = set(self._specs) | {'use_sim_time'}
        others = sorted(set(getattr(self, '_parameter_overrides', {})) - known)
        if others:  # a shared params file (/**) carries the other nodes' parameters too
            self.get_logger().info(f'{len(others)} parameters in the overrides are not '
                                   f'this node\'s, ignored: {", ".join(others)[:300]}')
        self._lockstep = bool(self._values['lockstep'])
        self._core = Controller(self._gains, self._lockstep)
        self._pending = None
        self.add_pre_set_parameters_callback(
            lambda params: integers_to_doubles(self._specs, params))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._state_key = None  # what the diagnostics said last (a change publishes them)
        self._reported_state = 'waiting'
        self._diag_dirty = True
        self._last_diag_mono = -math.inf

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._pub = self.create_publisher(Float64MultiArray, itf.ACTUATOR_COMMANDS.name,
                                          profile(itf.ACTUATOR_COMMANDS))
        self._pub_diag = self.create_publisher(DiagnosticArray, itf.DIAGNOSTICS.name,
                                               profile(itf.DIAGNOSTICS))
        self._msg = Float64MultiArray()
        # raw: the length is checked before anything is decoded (a bounded callback)
        self._sub_ref = self.create_subscription(JointState, itf.ACTUATOR_STATES.name,
                                                 self._on_reference,
                                                 profile(itf.ACTUATOR_STATES), raw=True)
        self._sub_meas = self.create_subscription(JointState, itf.JOINT_STATES.name,
                                                  self._on_measurement,
                                                  profile(itf.JOINT_STATES), raw=True)
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_diagnostics_timer,
                                             clock=steady)
        self._watchdog = self.create_timer(0.01, self._on_watchdog, clock=steady)
        g = self._gains
        self.get_logger().info(
            f'ready: actuator_states + joint_states -> actuator_commands (feedforward '
            f'{str(g.feedforward).lower()}, kp {_vec_text(g.kp)}, kd {_vec_text(g.kd)}, '
            f'pairing {"by stamp (lockstep)" if self._lockstep else "newest reference"}, '
            f'recovery_speed {g.recovery_speed:g} m/s)')

    # -- inputs -------------------------------------------------------------------------------

    def _read(self, raw: bytes, topic: str, effort: bool, what: str):
        """(lambda, v, f, stamp ns) of a serialized input message, or None after refusing it
        (counted under ``what``, diagnosed)."""
        try:
            if len(raw) > MAX_MESSAGE_BYTES:
                raise InputError(topic, f'{len(raw)} bytes', f'longer than '
                                 f'{MAX_MESSAGE_BYTES} bytes (at most {MAX_JOINTS} joints)')
            msg = deserialize_message(raw, JointState)
            return (*actuator_values(msg, topic, effort=effort), _ns(msg.header.stamp))
        except HybridRobotError as err:
            self._core.refuse(err, what)
        except Exception as err:  # noqa: BLE001 - never die in a callback
            self._core.refuse(InputError(topic, None, f'not a JointState: {err!r}'), what)
        return None

    @runtime.guarded
    def _on_reference(self, raw: bytes) -> None:
        got = self._read(raw, itf.ACTUATOR_STATES.name, True, 'references')
        cmd = None
        if got is not None:
            cmd = self._core.reference(*got, time.monotonic())
        self._send(cmd)

    @runtime.guarded
    def _on_measurement(self, raw: bytes) -> None:
        got = self._read(raw, itf.JOINT_STATES.name, False, 'measurements')
        cmd = None
        if got is not None:
            lam, v, _, stamp = got
            cmd = self._core.measurement(lam, v, stamp, time.monotonic())
        self._send(cmd)

    def _send(self, cmd) -> None:
        """Publish ``cmd`` (a checked :class:`..sim.controller.Command`) if any; then report
        what changed."""
        if cmd is not None:
            self._msg.data = cmd.force.tolist()
            self._pub.publish(self._msg)
        self._note_changes(time.monotonic())

    def _note_changes(self, now: float) -> None:
        core = self._core
        state = core.reference_state(now)
        meas_stale = core.measurement_stale(now)
        c = core.counts
        key = (state, meas_stale, core.last_refused, core.command_refused,
               c['references refused'], c['measurements refused'], c['commands refused'])
        if key == self._state_key:
            return
        if key[4:] != (self._state_key or (None,) * 7)[4:] and core.last_error is not None:
            level = 'error' if core.command_refused else 'warning'
            getattr(self.get_logger(), level)(f'refused: {core.last_error}',
                                              throttle_duration_sec=LOG_THROTTLE_S)
        if state != self._reported_state:
            self._log_state(state)
        self._state_key = key
        self._mark_diagnostics()

    def _log_state(self, state: str) -> None:
        g, log = self._gains, self.get_logger()
        if state == 'stale':
            log.warning(f'reference stale ({self._core.stale_reason}): on_stale {g.on_stale}')
        elif state == 'recovering':
            log.info(f'reference back: ramping from the held pose at up to '
                     f'{g.recovery_speed:g} m/s ({self._core.ramp_left():.3g} m to go)')
        elif state == 'tracking' and self._reported_state in ('stale', 'recovering', 'held'):
            log.info('tracking the reference again')
        self._reported_state = state

    # -- stale inputs and diagnostics ---------------------------------------------------------

    @runtime.guarded
    def _on_watchdog(self) -> None:
        now = time.monotonic()
        cmd = self._core.tick(now)
        was_meas_stale = self._state_key is not None and self._state_key[1]
        self._send(cmd)
        if not was_meas_stale and self._state_key[1]:
            self.get_logger().warning(
                f'measurement stale (no joint_states for {self._gains.input_timeout_s:g} s): '
                'publishing nothing')
        if self._diag_dirty and now - self._last_diag_mono >= DIAGNOSTICS_MIN_INTERVAL_S:
            self._publish_diagnostics()

    @runtime.guarded
    def _on_diagnostics_timer(self) -> None:
        gc.collect()
        self._publish_diagnostics()

    def _mark_diagnostics(self) -> None:
        self._diag_dirty = True
        if time.monotonic() - self._last_diag_mono >= DIAGNOSTICS_MIN_INTERVAL_S:
            self._publish_diagnostics()

    def _level(self, now: float) -> tuple[int, str, str, bool]:
        """(level, message, reference state, measurement stale)."""
        g, core = self._gains, self._core
        state = core.reference_state(now)
        meas_stale = core.measurement_stale(now)
        e = core.last_error
        if core.command_refused:
            return ERROR, (f'computed command refused ({e.reason}): holding '
                           f'(on_stale {g.on_stale}, else the last good command)'), state, \
                meas_stale
        if meas_stale:
            return WARN, (f'stale input: no joint_states for {g.input_timeout_s:g} s, '
                          'publishing nothing'), state, meas_stale
        if state == 'stale':
            return WARN, (f'stale input: {core.stale_reason}, on_stale {g.on_stale}'), state, \
                meas_stale
        if core.last_refused:
            return WARN, f'input refused: {e.field}: {e.reason}', state, meas_stale
        if not core.has_reference or not core.has_measurement:
            missing = [w for w, x in (('actuator_states', core.has_reference),
                                      ('joint_states', core.has_measurement)) if not x]
            return WARN, 'waiting for ' + ' and '.join(missing) + ': publishing nothing', \
                state, meas_stale
        if state == 'recovering':
            return WARN, (f'recovering: ramping from the held pose to the reference at up to '
                          f'{g.recovery_speed:g} m/s ({core.ramp_left():.3g} m to go)'), \
                state, meas_stale
        return OK, f'tracking ({"feedforward + PD" if g.feedforward else "PD only"})', state, \
            meas_stale

    @runtime.guarded
    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        level, message, state, meas_stale = self._level(now)
        g, core = self._gains, self._core
        e = core.last_error
        stale = [w for w, x in (('reference', state == 'stale'), ('measurement', meas_stale))
                 if x]
        lo, hi = g.stroke_range
        values = [
            ('feedforward', str(g.feedforward).lower()),
            ('kp (N/m)', _vec_text(g.kp)),
            ('kd (N s/m)', _vec_text(g.kd)),
            ('max_effort (N)', _vec_text(g.max_effort)),
            ('command bound (N)', _vec_text(g.command_bound)),
            ('on_stale', g.on_stale),
            ('input_timeout_s', f'{g.input_timeout_s:g}'),
            ('recovery_speed (m/s)', f'{g.recovery_speed:g}'),
            ('max_input_speed (m/s)', f'{g.max_input_speed:g}'),
            ('stroke range (m)', f'[{lo:.6g}, {hi:.6g}]'),
            ('pairing', 'by stamp (lockstep)' if self._lockstep else 'newest reference'),
            ('reference state', state),
            ('stale input', ', '.join(stale) if stale else 'none'),
            ('stale reason', core.stale_reason if state == 'stale' else ''),
            ('ramp left (m)', f'{core.ramp_left():.6g}'),
            ('reference age (s)', f'{core.reference_age(now):.6g}'),
            ('measurement age (s)', f'{core.measurement_age(now):.6g}'),
            ('last max stroke error (m)', f'{core.stroke_error:.6g}'),
            ('peak stroke error since the last return (m)', f'{core.return_peak_error:.6g}'),
            ('last rms feedback force (N)', f'{core.feedback_force:.6g}'),
            *((k, str(v)) for k, v in core.counts.items()),
            ('last refusal field', e.field if e else ''),
            ('last refusal value', shown(e.value) if e else ''),
            ('last refusal reason', e.reason if e else ''),
        ]
        self._pub_diag.publish(diagnostic_array(
            self.get_clock().now().to_msg(), f'{self.get_name()}: actuator controller',
            level, message, 'hybrid_robot', values))
        self._diag_dirty = False
        self._last_diag_mono = time.monotonic()

    # -- parameters ---------------------------------------------------------------------------

    def _validate_parameters(self, parameters) -> SetParametersResult:
        self._pending = None
        values = dict(self._values)
        try:
            for p in parameters:
                sp = self._specs.get(p.name)
                if sp is None:
                    continue
                values[p.name] = checked_value(sp, p, self._specs)
            gains = _gains(values)
        except HybridRobotError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._pending = (values, gains)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        pending, self._pending = self._pending, None
        if pending is None:
            return
        values, gains = pending
        changed = [p for p in parameters if p.name in self._specs]
        self._values, self._gains = values, gains  # swapped in whole
        self._lockstep = bool(values['lockstep'])
        self._core.configure(gains, self._lockstep)
        if changed:
            self.get_logger().info('parameters updated: ' + ', '.join(
                f'{p.name}={p.value!r}' for p in changed))
        self._mark_diagnostics()


def _gains(values: dict):
    """The controller's settings from the node's whole parameter set: the controller table,
    and the cylinder's stroke from the geometry (the model's other parameters at their
    defaults: they do not change the stroke). Raises HybridRobotError."""
    model = build_model({n: values[n] for n in GEOMETRY_NAMES})
    return controller_gains({p.name: values[p.name] for p in CONTROLLER_PARAMETERS}, model)


def _vec_text(v) -> str:
    v = np.asarray(v, dtype=float)
    if np.all(v == v[0]):
        return f'{v[0]:g}'
    return '[' + ', '.join(f'{x:g}' for x in v) + ']'


def main(args=None) -> int:
    """``actuator_controller --ros-args ...``; the exit status. No automatic cyclic collection
    mid-callback: the 1 Hz diagnostics timer collects."""
    return runtime.main(ActuatorController, NODE_NAME, args, executor_kind='events',
                        collect_in_node=True)


if __name__ == '__main__':
    sys.exit(main())
