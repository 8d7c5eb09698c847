"""The reference actuator controller (executable ``actuator_controller``, node
``actuator_controller``): actuator-space PD plus feedforward, the part a ros2_control effort
controller with PID plays on hardware.

Topics (names, types and QoS from :mod:`..interface`):

* subscribes ``actuator_states`` (the ``inverse_dynamics`` node's output: reference stroke
  lambda_ref m, speed v_ref m/s, feedforward force f N, ``actuator_A..F``) and
  ``joint_states`` (the robot's measured lambda and v); names may come in any order and a
  ``joint_states`` may carry other joints too;
* publishes ``actuator_commands`` (``std_msgs/Float64MultiArray``, six forces A..F)::

      command = (f if feedforward else 0) + kp (lambda_ref - lambda) + kd (v_ref - v)

  clipped to +-``max_effort`` -- computed by :func:`..sim.controller.actuator_command` (the
  law the library's closed loop uses too), never NaN, always six values;
* ``/diagnostics`` at 1 Hz and promptly on a change: stale inputs, refused messages, the last
  stroke error and feedback force, the gains.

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

Stale inputs (``input_timeout_s``, wall time, so that it also works when sim time stands
still): with the *reference* stale (none for ``input_timeout_s``) each measurement gets the
command ``on_stale`` says: ``pd_hold`` (PD to the last reference stroke with zero reference
speed, plus the last feedforward force if ``feedforward``), ``hold_last`` (the last command
again) or ``zero`` (zero force: the robot falls). With the *measurement* stale nothing is
published (there is nothing to feed back; an effort interface, the simulated robot's too,
holds the last command). Both show as WARN in the diagnostics. Before the first reference
nothing is published.

Bad input (names missing, lengths wrong, NaN/inf) is refused: counted, named in the
diagnostics (field and value), the message ignored.

Parameters: ``CONTROLLER_PARAMETERS`` (``kp``, ``kd``: one shared value or six; ``feedforward``,
switchable live; ``max_effort``; ``input_timeout_s``; ``on_stale``; ``lockstep``), declared with
descriptors; a change is validated whole and swapped in whole, or refused with the reason.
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
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .. import interface as itf
from ..errors import HybridRobotError, shown
from ..params import CONTROLLER_PARAMETERS, coerce
from ..sim.controller import actuator_command, controller_gains, stale_command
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

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR

_INDEX = {name: i for i, name in enumerate(itf.ACTUATOR_NAMES)}
_NAMES = list(itf.ACTUATOR_NAMES)


class InputError(HybridRobotError):
    """A refused ``actuator_states`` or ``joint_states`` message."""


def actuator_values(msg: JointState, topic: str, effort: bool
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``(position, velocity, effort or None)`` of the six actuators, each (6,) in the order
    A..F, from a JointState whose ``name`` holds ``actuator_A..F`` in any order (other joints
    allowed). Raises :class:`InputError` naming ``topic``'s field for a missing or repeated
    actuator, a too short array, or a value that is not finite."""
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
        if idx is not None:
            a = a[idx]
        bad = ~np.isfinite(a)
        if bad.any():
            k = int(np.argmax(bad))
            raise InputError(f'{topic}.{f}', a.tolist(), f'{_NAMES[k]}: {a[k]!r} is not finite',
                             leg='ABCDEF'[k])
        out.append(a)
    return out[0], out[1], (out[2] if effort else None)


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class ActuatorController(Node):
    """See the module docstring. Raises :class:`HybridRobotError` at construction when the
    parameter overrides are invalid."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._specs = {p.name: p for p in CONTROLLER_PARAMETERS}
        declared = declare_table(self, CONTROLLER_PARAMETERS)
        self._values = {n: coerce(n, v, CONTROLLER_PARAMETERS) for n, v in declared.items()}
        self._gains = controller_gains(self._values)
        known = set(self._specs) | {'use_sim_time'}
        others = sorted(set(getattr(self, '_parameter_overrides', {})) - known)
        if others:  # a shared params file (/**) carries the other nodes' parameters too
            self.get_logger().info(f'{len(others)} parameters in the overrides are not '
                                   f'this node\'s, ignored: {", ".join(others)[:300]}')
        self._lockstep = bool(self._values['lockstep'])
        self._pending = None
        self.add_pre_set_parameters_callback(
            lambda params: integers_to_doubles(self._specs, params))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._ref = None  # (lambda_ref, v_ref, f, stamp ns) of the newest valid reference
        self._meas = None  # (lambda, v, stamp ns)
        self._ref_mono: float | None = None
        self._meas_mono: float | None = None
        self._commanded_ns: int | None = None  # sim time: the stamp last commanded
        self._last_command = np.zeros(6)
        self._counts = {'references received': 0, 'references refused': 0,
                        'measurements received': 0, 'measurements refused': 0,
                        'commands published': 0, 'stale commands': 0,
                        'commands not finite': 0}
        self._last_error: HybridRobotError | None = None
        self._last_refused = False
        self._bad_command = False
        self._stale_ref = False
        self._stale_meas = False
        self._stroke_error = math.nan
        self._feedback_force = math.nan
        self._diag_dirty = True
        self._last_diag_mono = -math.inf

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._pub = self.create_publisher(Float64MultiArray, itf.ACTUATOR_COMMANDS.name,
                                          profile(itf.ACTUATOR_COMMANDS))
        self._pub_diag = self.create_publisher(DiagnosticArray, itf.DIAGNOSTICS.name,
                                               profile(itf.DIAGNOSTICS))
        self._msg = Float64MultiArray()
        self._sub_ref = self.create_subscription(JointState, itf.ACTUATOR_STATES.name,
                                                 self._on_reference,
                                                 profile(itf.ACTUATOR_STATES))
        self._sub_meas = self.create_subscription(JointState, itf.JOINT_STATES.name,
                                                  self._on_measurement,
                                                  profile(itf.JOINT_STATES))
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_diagnostics_timer,
                                             clock=steady)
        self._watchdog = self.create_timer(0.01, self._on_watchdog, clock=steady)
        g = self._gains
        self.get_logger().info(
            f'ready: actuator_states + joint_states -> actuator_commands (feedforward '
            f'{str(g.feedforward).lower()}, kp {_vec_text(g.kp)}, kd {_vec_text(g.kd)}, '
            f'pairing {"by stamp (lockstep)" if self._lockstep else "newest reference"})')

    # -- inputs -------------------------------------------------------------------------------

    def _read(self, msg: JointState, topic: str, effort: bool, refused: str):
        """(lambda, v, f) of an input message, or None after refusing it (counted under
        ``refused``, diagnosed)."""
        try:
            return actuator_values(msg, topic, effort=effort)
        except HybridRobotError as err:
            self._refuse(err, refused)
        except Exception as err:  # noqa: BLE001 - never die in a callback
            self._refuse(InputError(topic, None, f'internal error: {err!r}'), refused)
        return None

    @runtime.guarded
    def _on_reference(self, msg: JointState) -> None:
        self._counts['references received'] += 1
        got = self._read(msg, itf.ACTUATOR_STATES.name, True, 'references refused')
        if got is None:
            return
        lam, v, f = got
        self._ref = (lam, v, f, _ns(msg.header.stamp))
        self._ref_mono = time.monotonic()
        if self._stale_ref or self._last_refused:
            self._stale_ref = self._last_refused = False
            self._mark_diagnostics()
        if self._lockstep:
            self._try_pair()

    @runtime.guarded
    def _on_measurement(self, msg: JointState) -> None:
        self._counts['measurements received'] += 1
        got = self._read(msg, itf.JOINT_STATES.name, False, 'measurements refused')
        if got is None:
            return
        lam, v, _ = got
        self._meas = (lam, v, _ns(msg.header.stamp))
        self._meas_mono = time.monotonic()
        if self._stale_meas or self._last_refused:
            self._stale_meas = self._last_refused = False
            self._mark_diagnostics()
        if self._ref is None:
            return
        if self._reference_stale(self._meas_mono):
            self._command_stale()
        elif self._lockstep:
            self._try_pair()
        else:
            self._command(self._ref)

    def _refuse(self, err: HybridRobotError, counter: str) -> None:
        self._counts[counter] += 1
        self._last_refused = True
        self._last_error = err
        self.get_logger().warning(f'input refused: {err}', throttle_duration_sec=LOG_THROTTLE_S)
        self._mark_diagnostics()

    def _reference_stale(self, now: float) -> bool:
        return self._ref_mono is not None and now - self._ref_mono > self._gains.input_timeout_s

    # -- the law ------------------------------------------------------------------------------

    def _try_pair(self) -> None:
        ref, meas = self._ref, self._meas
        if ref is None or meas is None:
            return
        if ref[3] == meas[2] and meas[2] != self._commanded_ns:
            self._command(ref)

    def _command(self, ref) -> None:
        lam, v, stamp = self._meas
        g = self._gains
        cmd = actuator_command(g, ref[0], ref[1], ref[2], lam, v)
        self._stroke_error = float(np.max(np.abs(ref[0] - lam)))
        ff = ref[2] if g.feedforward else 0.0
        self._feedback_force = float(np.sqrt(np.mean((cmd - ff) ** 2)))
        self._publish(cmd, stamp)

    def _command_stale(self) -> None:
        g = self._gains
        lam, v, stamp = self._meas
        if self._commanded_ns == stamp and self._lockstep:
            return
        lam_ref, v_ref, f, _ = self._ref
        cmd = stale_command(g, (lam_ref, v_ref, f), self._last_command, lam, v)
        if g.on_stale == 'pd_hold':
            self._stroke_error = float(np.max(np.abs(lam_ref - lam)))
        self._counts['stale commands'] += 1
        self._publish(cmd, stamp)

    def _publish(self, cmd, stamp_ns: int) -> None:
        cmd = np.asarray(cmd, dtype=float)
        if cmd.shape != (6,) or not np.isfinite(cmd).all():
            self._counts['commands not finite'] += 1
            self._bad_command = True
            self.get_logger().error(f'computed command {cmd.tolist()!r} is not six finite '
                                    'values: nothing published',
                                    throttle_duration_sec=LOG_THROTTLE_S)
            self._mark_diagnostics()
            return
        self._msg.data = cmd.tolist()
        self._pub.publish(self._msg)
        self._last_command = cmd
        self._commanded_ns = stamp_ns
        self._counts['commands published'] += 1
        if self._bad_command:
            self._bad_command = False
            self._mark_diagnostics()

    # -- stale inputs and diagnostics ---------------------------------------------------------

    @runtime.guarded
    def _on_watchdog(self) -> None:
        now = time.monotonic()
        timeout = self._gains.input_timeout_s
        if not self._stale_ref and self._reference_stale(now):
            self._stale_ref = True
            self.get_logger().warning(
                f'reference stale (no actuator_states for {timeout:g} s): on_stale '
                f'{self._gains.on_stale}')
            self._mark_diagnostics()
            meas = self._meas
            if meas is not None and self._ref is not None and (
                    (self._lockstep and meas[2] != self._commanded_ns)
                    or now - self._meas_mono <= timeout):
                # the newest measurement gets its command: in lockstep the robot waits for
                # it (sim time stands still, however old the measurement is in wall time)
                self._command_stale()
        if not self._stale_meas and self._meas_mono is not None \
                and now - self._meas_mono > timeout \
                and not (self._lockstep and self._meas is not None
                         and self._meas[2] != self._commanded_ns):
            self._stale_meas = True
            self.get_logger().warning(f'measurement stale (no joint_states for {timeout:g} s): '
                                      'publishing nothing')
            self._mark_diagnostics()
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

    def _stale_text(self) -> str:
        parts = [w for w, s in (('reference', self._stale_ref),
                                ('measurement', self._stale_meas)) if s]
        return ', '.join(parts) if parts else 'none'

    def _level(self) -> tuple[int, str]:
        g = self._gains
        if self._bad_command:
            return ERROR, 'a computed command was not finite: nothing published for it'
        if self._stale_meas:
            return WARN, (f'stale input: no joint_states for {g.input_timeout_s:g} s, '
                          'publishing nothing')
        if self._stale_ref:
            return WARN, (f'stale input: no actuator_states for {g.input_timeout_s:g} s, '
                          f'on_stale {g.on_stale}')
        if self._last_refused:
            e = self._last_error
            return WARN, f'input refused: {e.field}: {e.reason}'
        if self._ref is None or self._meas is None:
            missing = [w for w, x in (('actuator_states', self._ref),
                                      ('joint_states', self._meas)) if x is None]
            return WARN, 'waiting for ' + ' and '.join(missing) + ': publishing nothing'
        return OK, f'tracking ({"feedforward + PD" if g.feedforward else "PD only"})'

    @runtime.guarded
    def _publish_diagnostics(self) -> None:
        level, message = self._level()
        g = self._gains
        e = self._last_error
        now = time.monotonic()

        def age(t):
            return f'{now - t:.6g}' if t is not None else 'nan'
        values = [
            ('feedforward', str(g.feedforward).lower()),
            ('kp (N/m)', _vec_text(g.kp)),
            ('kd (N s/m)', _vec_text(g.kd)),
            ('max_effort (N)', _vec_text(g.max_effort)),
            ('on_stale', g.on_stale),
            ('input_timeout_s', f'{g.input_timeout_s:g}'),
            ('pairing', 'by stamp (lockstep)' if self._lockstep else 'newest reference'),
            ('stale input', self._stale_text()),
            ('reference age (s)', age(self._ref_mono)),
            ('measurement age (s)', age(self._meas_mono)),
            ('last max stroke error (m)', f'{self._stroke_error:.6g}'),
            ('last rms feedback force (N)', f'{self._feedback_force:.6g}'),
            *((k, str(v)) for k, v in self._counts.items()),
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
                values[p.name] = checked_value(sp, p, CONTROLLER_PARAMETERS)
            gains = controller_gains(values)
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
        if changed:
            self.get_logger().info('parameters updated: ' + ', '.join(
                f'{p.name}={p.value!r}' for p in changed))
        self._mark_diagnostics()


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
