"""The ``inverse_dynamics`` node: setpoints in, actuator forces out (executable
``inverse_dynamics_node``).

Topics (relative names, so namespaces and remapping work):

* subscribes ``setpoint`` (``trajectory_msgs/MultiDOFJointTrajectory``, layout and checks
  in :mod:`..codec.setpoint`; at most ``max_points`` points, checked from the CDR length of
  ``points`` before anything else is read);
* publishes for ``points[0]`` of each valid setpoint, in this order, ``actuator_forces``
  (``std_msgs/Float64MultiArray``, six values A..F, N -- the layout a
  ``JointGroupEffortController`` takes on ``commands``), ``actuator_powers`` (W) and
  ``actuator_states`` (``sensor_msgs/JointState``, names actuator_A..F, position lambda m,
  velocity v m/s, effort f N, ``header.stamp`` = the setpoint's stamp), ``lock_torque``
  (``geometry_msgs/WrenchStamped``: ``wrench.torque.z`` = tau_lock N m, the moment about +z
  the translation lock exerts on the lower platform, frame ``base_frame``, stamp = the
  setpoint's); for a setpoint with several points also ``actuator_trajectory``
  (``trajectory_msgs/JointTrajectory``, computed in one batch). All outputs reliable, keep
  last 10.
* ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``) at 1 Hz and promptly (at most every
  20 ms) on a change of level or a new rejection.

Limits (``limits.*``, :mod:`..limits`): every computed sample is checked (a multi-point
setpoint: every point, on the batch). ``limits.on_violation: reject`` gives a sample beyond a
limit no output at all and an ERROR naming the limit (field ``limits.<name>``, leg, value,
bound); ``clamp`` publishes the forces clamped to ``limits.max_force`` (powers = clamped f * v,
``actuator_states`` effort = clamped f) and marks WARN with the violation. Diagnostics always
carry the J_lambda margin, ``limits.min_singular_value``, the last limit state and tau_lock.

A bad setpoint (see :mod:`..codec.setpoint`; the library adds workspace and singularity checks)
gets no output at all -- not even for its valid points -- a throttled log line and a
diagnostic naming the message field and value. A computed output that is not six finite
values is treated the same way. The node never judges a setpoint by the age of its stamp.

Timeout: when no valid setpoint has arrived for the effective timeout the level goes to
WARN; ``on_timeout: stop`` publishes nothing, ``hold_static`` publishes the static (gravity)
forces at the last valid pose (and their tau_lock), at the input rate measured while the
stream was live, until a valid setpoint arrives; the limits apply to them too (reject:
nothing is held, ERROR). The effective timeout is ``input_timeout_s``, but at least
INPUT_PERIODS_PER_TIMEOUT (10) input periods of the live stream and LONGEST_FACTOR (2) times
its longest recent interval, and at least UNMEASURED_TIMEOUT_S (0.1 s) while the period is
not measured yet (the stream's first 0.1 s and MIN_INTERVALS (10) intervals, and again after
a timeout): static forces never interleave with a live stream, however small
``input_timeout_s`` is. The input period is the mean interval over the last PERIOD_WINDOW
(100, as many as the setpoint queue keeps) valid setpoints since the stream last (re)started
after a timeout, the longest interval the longest of those. So a burst (a sender catching up;
the setpoints queued while the node was descheduled) does not shrink the timeout. A stall of
the node itself (a busy machine deschedules it: a watchdog tick later than half the effective
timeout) is not silence of its input: the silence is counted from the end of the stall, so
the setpoints that arrived meanwhile are taken first. Diagnostics report both timeouts and the
period.

Clocks: the watchdog, the hold timer and the diagnostics period run on the steady clock
whatever the ROS clock is, so with ``use_sim_time`` a stopped ``/clock`` (a crashed
simulator) still times out, holds and reports; output stamps (of held forces and of
diagnostics) and the reported input age are on the ROS clock.

Parameters: the library's declaration table (MODEL_PARAMETERS + NODE_PARAMETERS), declared
once with descriptors (:mod:`.parameters`). An override (params file, ``-p``) that names no
declared parameter -- neither the table's nor rclpy's own, such as ``use_sim_time`` -- stops
the node at start with one line naming it and the closest declared name. A change validates
the whole new model and swaps it in whole (one attribute assignment) or is refused with a
reason naming parameter and value.

Start-up, spinning and signals: :mod:`.runtime`.

Command line: ``inverse_dynamics_node [--executor events|single] --ros-args ...``.
"""

from __future__ import annotations

import gc
import math
import sys
import time
from collections import deque
from typing import NamedTuple

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from .. import interface
from ..codec.encoder import (LimitError, OutputEncoder, OutputError, check_batch, check_result,
                             clamped_batch, clamped_result)
from ..codec.setpoint import SetpointCodec, message_error
from ..dynamics import inverse_dynamics, inverse_dynamics_one
from ..errors import HybridRobotError, shown
from ..limits import check_limits, check_limits_one, clamp_forces, has_limits
from ..model import build_model
from ..params import MODEL_PARAMETER_NAMES, MODEL_PARAMETERS, NODE_PARAMETERS, coerce
from . import runtime
from .diagnostics import diagnostic_array
from .parameters import (checked_value, declare_table, integers_to_doubles,
                         refuse_unknown_overrides)
from .qos import endpoint

NODE_NAME = 'inverse_dynamics'

DIAGNOSTICS_PERIOD_S = 1.0
DIAGNOSTICS_MIN_INTERVAL_S = 0.02
"""Extra diagnostics (level change, new rejection) are published at most this often."""
LOG_THROTTLE_S = 1.0
INPUT_PERIODS_PER_TIMEOUT = 10
"""The effective timeout is at least this many measured input periods of the live stream."""
MIN_INTERVALS = 10
"""The input period counts as measured once the stream has this many intervals and has lasted
UNMEASURED_TIMEOUT_S (so a burst at its start is not its period)."""
PERIOD_WINDOW = interface.SETPOINT_QOS.depth
"""The input period is the mean interval over this many last valid setpoints: at least as
many as the setpoint queue keeps, so a window that ends in a backlog taken after a stall of
the node also spans the stall."""
LONGEST_FACTOR = 2.0
"""The effective timeout is at least this many times the longest of the window's intervals."""
STALL_FRACTION = 0.5
"""A watchdog tick later than this fraction of the effective timeout after the previous one:
the node itself was not running; the input's silence is counted from that tick."""
UNMEASURED_TIMEOUT_S = 0.1
"""... and at least this (s) while the stream's period is not measured yet."""

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
_ZERO3 = (0.0, 0.0, 0.0)


class InverseDynamicsNode(Node):
    """See the module docstring. Raises :class:`HybridRobotError` (a ``ParameterError``) at
    construction when the parameter overrides are invalid."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        table = MODEL_PARAMETERS + NODE_PARAMETERS
        self._specs = {p.name: p for p in table}
        values = declare_table(self, table)
        self._model = build_model({n: values[n] for n in MODEL_PARAMETER_NAMES})
        self._base_frame = coerce('base_frame', values['base_frame'])
        self._timeout_s = coerce('input_timeout_s', values['input_timeout_s'])
        self._on_timeout = coerce('on_timeout', values['on_timeout'])
        self._on_violation = coerce('limits.on_violation', values['limits.on_violation'])
        refuse_unknown_overrides(self, self._specs)
        self._pending = None
        self.add_pre_set_parameters_callback(self._pre_set_parameters)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        # state (touched only from this node's callbacks: one executor thread)
        self._received = 0
        self._valid = 0
        self._rejected = 0
        self._last_rejected = False
        self._last_error: Rejection | None = None
        self._last_valid_mono: float | None = None
        self._period_s: float | None = None  # input period of the live stream (see _accepted)
        # arrival times of the valid setpoints since the stream (re)started, the last
        # PERIOD_WINDOW + 1; whether they measure the period yet
        self._arrivals: deque[float] = deque(maxlen=PERIOD_WINDOW + 1)
        self._intervals: deque[float] = deque(maxlen=PERIOD_WINDOW)
        self._longest_s = math.nan  # the longest of the intervals, once measured
        self._measured = False
        self._last_tick_mono: float | None = None  # the watchdog's previous tick
        self._stall_end_mono: float | None = None  # the node's last stall ended then
        self._last_pose = None  # (G, q_base_upper) of the last valid setpoint
        self._last_stamp = None
        self._mode = 'none yet'
        self._condition = math.nan
        self._min_singular = math.nan
        self._lock_torque = math.nan
        self._limits_model = None  # the model self._limits_on was computed for
        self._limits_on = False
        self._violation = None  # LimitViolation of the last computed sample, or None
        self._limit_checked = False
        self._clamped = 0
        self._timed_out = False
        self._overdue = False  # the last watchdog tick saw the input overdue
        self._fired_timeout_s = math.nan  # the effective timeout of the last timeout
        self._hold_timer = None
        self._hold_error: str | None = None
        self._published_level: int | None = None
        self._diag_dirty = True
        self._last_diag_mono = -math.inf
        self._rate_hz = 0.0
        self._rate_count = 0
        self._rate_mono = time.monotonic()

        # the outputs are published as CDR bytes from the codec's encoder, the setpoint is
        # taken serialized (raw) and decoded by the codec
        self._codec = SetpointCodec(self._base_frame, values['max_points'])
        self._encoder = OutputEncoder(self._base_frame)
        self._pub_forces = self.create_publisher(*endpoint(interface.ACTUATOR_FORCES))
        self._pub_powers = self.create_publisher(*endpoint(interface.ACTUATOR_POWERS))
        self._pub_states = self.create_publisher(*endpoint(interface.ACTUATOR_STATES))
        self._pub_lock = self.create_publisher(*endpoint(interface.LOCK_TORQUE))
        self._pub_trajectory = self.create_publisher(*endpoint(interface.ACTUATOR_TRAJECTORY))
        self._pub_diag = self.create_publisher(*endpoint(interface.DIAGNOSTICS))
        cls, name, qos = endpoint(interface.SETPOINT)
        self._sub = self.create_subscription(cls, name, self._on_setpoint, qos, raw=True)
        # the watchdog, the hold timer and the diagnostics period run on the steady clock
        # whatever the ROS clock is: under use_sim_time a stopped /clock (a crashed
        # simulator) must still time out; stamps and the input age stay on the ROS clock
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_diagnostics_timer,
                                             clock=self._steady)
        self._watchdog = None
        self._start_watchdog()
        self.get_logger().info(
            f'ready: setpoint -> actuator_forces, actuator_powers, actuator_states, '
            f'lock_torque (base_frame {self._base_frame!r}, input_timeout_s '
            f'{self._timeout_s:g}, on_timeout {self._on_timeout!r}, limits.on_violation '
            f'{self._on_violation!r}, inertia.reference '
            f'{self._model.parameters["inertia.reference"]!r})')

    # -- the hot path -------------------------------------------------------------------------

    def _on_setpoint(self, data: bytes) -> None:
        """The subscription takes the serialized setpoint, decoded by the codec
        (:class:`..codec.setpoint.SetpointCodec`: the usual layout straight from the CDR)."""
        self._received += 1
        model = self._model  # one read: a parameter swap between here and the end is not seen
        try:
            sp = self._codec.decode(data, model.h)
            if sp.state is not None:
                self._on_trajectory(sp, model)
                return
            try:
                res = inverse_dynamics_one(model, *sp.sample)
            except HybridRobotError as err:
                raise message_error(err, sp.lo, sp.up) from None
            check_result(res)
            res, violation = self._within_limits(model, res)
        except HybridRobotError as err:
            self._reject(err)
            return
        except Exception as err:  # noqa: BLE001 - never die in a callback
            self._reject(OutputError('setpoint', None, f'internal error: {err!r}'))
            return
        self._publish(sp.stamp, res)
        self._accepted(sp.stamp, sp.sample, sp.mode, res, violation)

    def _publish(self, stamp, res) -> None:
        """The per-sample outputs as CDR bytes (:class:`..codec.encoder.OutputEncoder`),
        ``actuator_forces`` first; ``stamp`` has ``sec`` and ``nanosec``."""
        enc = self._encoder
        self._pub_forces.publish(enc.array(res.force))
        self._pub_powers.publish(enc.array(res.power))
        sec, nanosec = stamp.sec, stamp.nanosec
        self._pub_states.publish(enc.joint_state(sec, nanosec, res))
        self._pub_lock.publish(enc.lock_torque(sec, nanosec, res.lock_torque))

    def _within_limits(self, model, res):
        """``(res, violation)`` after the limits of one sample: unchanged and None when no
        limit is set or none is broken; under ``limits.on_violation: clamp`` the forces
        clamped and the violation; under ``reject`` a :class:`LimitError`."""
        if not self._limited(model):
            return res, None
        violation = check_limits_one(model, res)
        if violation is None:
            return res, None
        if self._on_violation == 'reject':
            raise LimitError(violation)
        return clamped_result(res, clamp_forces(model, res.force)), violation

    def _limited(self, model) -> bool:
        """Whether ``model`` has any limit enabled (cached per model object)."""
        if model is not self._limits_model:
            self._limits_on = has_limits(model)
            self._limits_model = model
        return self._limits_on

    def _on_trajectory(self, sp, model) -> None:
        """Several points (all valid, checked by the codec): points[0] on the single-sample
        path and the whole trajectory in one batch; publish only if everything is valid."""
        try:
            res = inverse_dynamics_one(model, *sp.sample)
            batch = inverse_dynamics(model, sp.state)
        except HybridRobotError as err:
            raise message_error(err, sp.lo, sp.up) from None
        check_result(res)
        check_batch(batch)
        violation = None
        if self._limited(model):
            status = check_limits(model, batch)
            bad = ~status.ok
            if bad.any():
                i = int(np.argmax(bad))
                violation = status.violation(i)
                if self._on_violation == 'reject':
                    raise LimitError(violation, sample=i)
                batch = clamped_batch(batch, clamp_forces(model, batch.force))
                res = clamped_result(res, clamp_forces(model, res.force))
        self._publish(sp.stamp, res)
        self._pub_trajectory.publish(self._encoder.trajectory(sp.stamp.sec, sp.stamp.nanosec,
                                                              batch, sp.times))
        self._accepted(sp.stamp, sp.sample, sp.mode, res, violation)

    def _accepted(self, stamp, sample, mode, res, violation) -> None:
        now = time.monotonic()
        self._measure_period(now)
        self._last_valid_mono = now
        self._valid += 1
        self._last_pose = (sample[0], sample[3])
        self._last_stamp = stamp
        self._mode = mode
        self._condition = res.condition
        self._min_singular = res.min_singular_value
        self._lock_torque = res.lock_torque
        self._violation = violation
        self._limit_checked = True
        if violation is not None:
            self._clamped += 1
        if self._last_rejected or self._timed_out or \
                self._published_level != (OK if violation is None else WARN):
            self._last_rejected = False
            if self._timed_out:
                self._timed_out = False
                self._stop_hold()
            self._mark_diagnostics()

    def _reject(self, err: HybridRobotError) -> None:
        self._rejected += 1
        self._last_rejected = True
        # only text: the exception's traceback (and its cause's) would keep the callback's
        # frames alive, and with them the setpoint's bytes and message
        self._last_error = Rejection.of(err)
        if isinstance(err, LimitError):
            self._violation = err.violation
            self._limit_checked = True
        self.get_logger().warning(f'setpoint rejected, nothing published: {err}',
                                  throttle_duration_sec=LOG_THROTTLE_S)
        self._mark_diagnostics()

    # -- timeout ------------------------------------------------------------------------------

    def _measure_period(self, now: float) -> None:
        """Take the arrival of a valid setpoint at ``now`` (monotonic s) into the input period
        of the live stream: the mean interval over the last PERIOD_WINDOW arrivals of the
        stretch since the stream last (re)started, once it has MIN_INTERVALS and has lasted
        UNMEASURED_TIMEOUT_S; and the longest of those intervals. An interval across a
        timeout is a gap: it starts a new stretch and is not a period. The period of the last
        stretch that had one stays for the hold rate."""
        arrivals, intervals = self._arrivals, self._intervals
        if self._timed_out:
            arrivals.clear()
            intervals.clear()
            self._measured = False
        if arrivals:
            intervals.append(now - arrivals[-1])
        arrivals.append(now)
        n = len(intervals)
        if n >= MIN_INTERVALS and (self._measured
                                   or now - arrivals[0] >= UNMEASURED_TIMEOUT_S):
            self._period_s = (now - arrivals[0]) / n
            self._longest_s = max(intervals)
            self._measured = True

    def _effective_timeout_s(self) -> float:
        """The time without a valid setpoint after which the node times out:
        ``input_timeout_s``, but at least INPUT_PERIODS_PER_TIMEOUT measured input periods of
        the live stream and LONGEST_FACTOR times its longest recent interval, and at least
        UNMEASURED_TIMEOUT_S while the stream's period is not measured yet (its first 0.1 s
        and MIN_INTERVALS intervals; again after a timeout). So static forces never
        interleave with a live stream, however small ``input_timeout_s`` is."""
        if not self._measured or self._period_s is None:
            return max(self._timeout_s, UNMEASURED_TIMEOUT_S)
        return max(self._timeout_s, INPUT_PERIODS_PER_TIMEOUT * self._period_s,
                   LONGEST_FACTOR * self._longest_s)

    def _start_watchdog(self) -> None:
        if self._watchdog is not None:
            self.destroy_timer(self._watchdog)
        period = min(max(self._timeout_s / 4.0, 0.001), 0.25)
        self._last_tick_mono = None
        self._watchdog = self.create_timer(period, self._on_watchdog, clock=self._steady)

    def _on_watchdog(self) -> None:
        now = time.monotonic()
        prev, self._last_tick_mono = self._last_tick_mono, now
        if prev is not None and now - prev > STALL_FRACTION * self._effective_timeout_s():
            # this node was not running (a busy machine): its input was not silent, the
            # setpoints that arrived meanwhile are in its queue; count from now
            self._stall_end_mono = now
        last = self._last_valid_mono
        if last is not None and self._stall_end_mono is not None:
            last = max(last, self._stall_end_mono)
        overdue = not self._timed_out and last is not None and \
            now - last > self._effective_timeout_s()
        # a timeout needs two watchdog ticks in a row that see it: setpoints that arrived
        # while the process was not scheduled are taken between them, not after the timeout
        self._overdue, confirmed = overdue, overdue and self._overdue
        if confirmed:
            timeout = self._effective_timeout_s()
            self._fired_timeout_s = timeout
            self._overdue = False
            self._timed_out = True
            self._measured = False
            self.get_logger().warning(
                f'no valid setpoint for {timeout:g} s: '
                + ('publishing the static forces at the last valid pose'
                   if self._on_timeout == 'hold_static' else 'publishing nothing'))
            if self._on_timeout == 'hold_static':
                self._start_hold()
            self._mark_diagnostics()
        if self._diag_dirty and now - self._last_diag_mono >= DIAGNOSTICS_MIN_INTERVAL_S:
            self._publish_diagnostics()

    def _start_hold(self) -> None:
        if self._hold_timer is not None or self._last_pose is None:
            return
        period = self._period_s if self._period_s else self._effective_timeout_s()
        period = min(max(period, 0.001), 1.0)
        self._hold_timer = self.create_timer(period, self._on_hold, clock=self._steady)
        self._on_hold()

    def _stop_hold(self) -> None:
        if self._hold_timer is not None:
            self.destroy_timer(self._hold_timer)
            self._hold_timer = None

    def _on_hold(self) -> None:
        if self._hold_timer is None or not self._timed_out or self._on_timeout != 'hold_static':
            # a tick of a hold timer already destroyed (a valid setpoint arrived, or
            # on_timeout changed) that the executor had queued: the hold has ended
            return
        G, q = self._last_pose
        model = self._model
        try:
            res = inverse_dynamics_one(model, G, _ZERO3, _ZERO3, q, _ZERO3, _ZERO3)
            check_result(res)
            res, violation = self._within_limits(model, res)
            if violation is not None:
                self._violation = violation
        except HybridRobotError as err:
            if isinstance(err, LimitError):
                self._violation = err.violation
            if self._hold_error is None:
                self._mark_diagnostics()
            self._hold_error = str(err)
            self.get_logger().error(f'hold_static: cannot compute the static forces, '
                                    f'nothing published: {err}',
                                    throttle_duration_sec=LOG_THROTTLE_S)
            return
        if self._hold_error is not None:
            self._mark_diagnostics()
        self._hold_error = None
        self._publish(self.get_clock().now().to_msg(), res)
        self._lock_torque = res.lock_torque

    # -- diagnostics --------------------------------------------------------------------------

    def _mark_diagnostics(self) -> None:
        self._diag_dirty = True
        if time.monotonic() - self._last_diag_mono >= DIAGNOSTICS_MIN_INTERVAL_S:
            self._publish_diagnostics()

    def _level(self) -> tuple[int, str]:
        if self._last_rejected:
            e = self._last_error
            return ERROR, f'setpoint rejected: {e.field}: {e.reason}'
        if self._last_valid_mono is None:
            return WARN, 'no valid setpoint received yet: publishing nothing'
        if self._timed_out:
            timeout = self._fired_timeout_s
            if self._on_timeout == 'hold_static':
                if self._hold_error is not None:
                    return ERROR, f'input timeout; cannot hold static: {self._hold_error}'
                return WARN, (f'input timeout (no valid setpoint for {timeout:g} s): '
                              'holding the static forces at the last valid pose')
            return WARN, (f'input timeout (no valid setpoint for {timeout:g} s): '
                          'publishing nothing')
        if self._violation is not None:
            return WARN, f'forces clamped to the limits: {self._violation.describe()}'
        return OK, f'ok ({self._mode})'

    def _on_diagnostics_timer(self) -> None:
        # the executable runs with automatic collection off (see main): collect reference
        # cycles here, once a second, instead of at a random setpoint
        gc.collect()
        now = time.monotonic()
        dt = now - self._rate_mono
        if dt > 0:
            self._rate_hz = (self._received - self._rate_count) / dt
        self._rate_count = self._received
        self._rate_mono = now
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        level, message = self._level()
        e = self._last_error
        age = math.nan
        now = self.get_clock().now()
        if self._last_stamp is not None:
            s = self._last_stamp
            age = (now.nanoseconds - (s.sec * 1_000_000_000 + s.nanosec)) * 1e-9
        values = [
            ('input rate (Hz)', f'{self._rate_hz:.6g}'),
            ('mode', self._mode),
            ('setpoints received', str(self._received)),
            ('setpoints accepted', str(self._valid)),
            ('rejection count', str(self._rejected)),
            ('last rejection field', e.field if e else ''),
            ('last rejection value', e.value if e else ''),
            ('last rejection reason', e.reason if e else ''),
            ('last rejection leg', e.leg if e else ''),
            ('J_lambda condition', f'{self._condition:.6g}'),
            ('J_lambda min singular value', f'{self._min_singular:.6g}'),
            ('limits.min_singular_value', f'{self._model.min_singular_value_limit:.6g}'),
            ('limits.on_violation', self._on_violation),
            ('last limit state', (self._violation.describe() if self._violation is not None
                                  else 'ok') if self._limit_checked else 'none yet'),
            ('limit violations clamped', str(self._clamped)),
            ('tau_lock (N m)', f'{self._lock_torque:.6g}'),
            ('input age (s)', f'{age:.6g}'),
            ('timed out', str(self._timed_out).lower()),
            ('on_timeout', self._on_timeout),
            ('input_timeout_s', f'{self._timeout_s:g}'),
            ('effective input timeout (s)', f'{self._effective_timeout_s():.6g}'),
            ('live input period (s)', f'{self._period_s if self._period_s else math.nan:.6g}'),
            ('inertia.reference', self._model.parameters['inertia.reference']),
        ]
        self._pub_diag.publish(diagnostic_array(
            now.to_msg(), f'{self.get_name()}: inverse dynamics',
            level, message, 'hybrid_robot', values))
        self._published_level = level
        self._diag_dirty = False
        self._last_diag_mono = time.monotonic()

    # -- parameters ---------------------------------------------------------------------------

    def _pre_set_parameters(self, parameters):
        return integers_to_doubles(self._specs, parameters)

    def _validate_parameters(self, parameters) -> SetParametersResult:
        """Validate the whole batch and the whole new model; accept by default."""
        self._pending = None
        model_over = {}
        node_values = {}
        try:
            for p in parameters:
                spec = self._specs.get(p.name)
                if spec is None:
                    continue
                value = checked_value(spec, p)
                if p.name in MODEL_PARAMETER_NAMES:
                    model_over[p.name] = value
                else:
                    node_values[p.name] = value
            model = self._model.with_overrides(model_over) if model_over else None
        except HybridRobotError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._pending = (model, node_values)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        pending, self._pending = self._pending, None
        if pending is None:
            return
        model, node_values = pending
        if model is not None:
            self._model = model  # swapped in whole; the next output uses it
            self.get_logger().info('model updated: ' + ', '.join(
                f'{p.name}={p.value!r}' for p in parameters if p.name in MODEL_PARAMETER_NAMES))
        if 'input_timeout_s' in node_values:
            self._timeout_s = node_values['input_timeout_s']
            self._start_watchdog()
        if 'limits.on_violation' in node_values:
            self._on_violation = node_values['limits.on_violation']
        if 'max_points' in node_values:
            self._codec.max_points = node_values['max_points']
        if 'on_timeout' in node_values:
            self._on_timeout = node_values['on_timeout']
            if self._timed_out:
                if self._on_timeout == 'hold_static':
                    self._start_hold()
                else:
                    self._stop_hold()
        self._mark_diagnostics()


class Rejection(NamedTuple):
    """What diagnostics show of the last rejected setpoint: the message field, the value
    (its ``repr``, at most 200 characters), the reason and the leg ('' if none). Text only, so
    that nothing of the rejected message or of the exception stays alive."""

    field: str
    value: str
    reason: str
    leg: str

    @classmethod
    def of(cls, err: HybridRobotError) -> Rejection:
        return cls(str(err.field)[:200], shown(err.value), str(err.reason)[:1000],
                   str(err.leg or '')[:20])




def main(args=None) -> int:
    """``inverse_dynamics_node [--executor events|single] --ros-args ...``; the exit status.
    No automatic cyclic collection in the setpoint callbacks: the 1 Hz diagnostics timer
    collects instead (refcounting frees everything else at once, as always)."""
    return runtime.main(InverseDynamicsNode, NODE_NAME, args, prog='inverse_dynamics_node',
                        collect_in_node=True)


if __name__ == '__main__':
    sys.exit(main())
