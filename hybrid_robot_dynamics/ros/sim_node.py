"""The simulated robot (executable ``hybrid_robot_sim``, node ``hybrid_robot_sim``).

The robot is the MuJoCo plant of :mod:`..sim.plant`, built at start-up from the same
parameter table and params file as the ``inverse_dynamics`` node (``MODEL_PARAMETERS``) plus
the simulation's own settings (``SIM_PARAMETERS``: ``sim.timestep``, ``sim.integrator``,
``sim.translation_lock``, ``sim.apply_lock_torque``, ``sim.payload_*``, ``sim.lockstep``,
``sim.control_period_s``, ...), all declared with descriptors from the one table.

Topics (names, types and QoS from :mod:`..interface`):

* subscribes ``actuator_commands`` (``std_msgs/Float64MultiArray``, six forces A..F in N, the
  layout of a ros2_control effort command). Each command is held until the next. A command
    that is not six finite values (or beyond the plant's +-1e9 N) is refused: counted, named in the
  diagnostics, and the last good command is held; the plant never integrates a non-finite value.
* with ``sim.apply_lock_torque`` (and ``sim.translation_lock`` false) subscribes ``lock_torque``
  (``geometry_msgs/WrenchStamped``, ``wrench.torque.z`` N m, the node's output) and applies it
  to the lower platform about +z, as the guide would; non-finite values are refused likewise.
* publishes ``joint_states`` (``sensor_msgs/JointState`` ``actuator_A..F``: position lambda m,
  velocity v m/s, effort = the force applied over the last control period N),
  ``platform_poses`` (``geometry_msgs/PoseArray`` in ``base_frame``: the lower platform at G
  with its yaw, the upper platform at H with its orientation), ``robot_markers``
  (``visualization_msgs/MarkerArray``, at most 30 Hz of wall time: base, platforms and the six
  legs coloured by their force, red = push, blue = pull, full colour at
  :data:`MARKER_FULL_FORCE_N`), ``/diagnostics`` (1 Hz and promptly on a change: real-time
  factor, loop-closure residual, commands received / refused, the last refusal, command age),
  and in lockstep ``/clock``.

Until the first valid command the plant is held at its initial pose (home, at rest) and not
integrated -- the robot does not fall while the loop starts; ``joint_states`` is published
all the same, so that a controller can compute that first command.

Timing:

* real time (default): a steady timer of period ``sim.control_period_s`` steps the plant up to
  the wall clock in whole control periods (at most :data:`MAX_CATCHUP_PERIODS` per tick; a
  larger backlog is dropped and shows as a real-time factor below 1), then publishes the
  newest state once. Stamps: the wall-clock (ROS) time of the state.
* ``sim.lockstep: true``: each valid command advances exactly one control period. ``/clock``
  is the sum of the control periods stepped, in integer nanoseconds (a control period is a
  whole number of them), so it only moves forward, by exactly what was simulated; a change of
  ``sim.control_period_s`` changes the next increments, never the time already passed. It is
  published first (the other processes compute the next instant's reference while the
  plant steps), then the state. The rest of the loop runs on
  ``use_sim_time``, so it is deterministic and as fast as the machine allows. Before the first
  command the clock ticks one control period every :data:`LOCKSTEP_IDLE_S` of wall time with
  the plant held, so that a ``setpoint_publisher`` on sim time can start. With
  ``sim.apply_lock_torque`` a step also waits (at most :data:`COMMAND_TIMEOUT_S`) for the
  ``lock_torque`` stamped at the current time.

If the simulation diverges (non-finite state, loop-closure residual above
``sim.max_residual_m``) it stops stepping and publishing states, reports ERROR with the
reason, and stays up; a parameter change rebuilds the plant.

End stops: a stroke stops at an end of its cylinder (-l1 or l2 - l1), as on the real robot
(:mod:`..sim.plant`), and the simulation goes on. While a leg is at a stop the diagnostics say
ERROR, naming each such leg, the end and the stroke; after it has left, WARN with the first
stop reached, until a parameter change rebuilds the plant.

Bounded work: a control period is at most ``builder.MAX_STEPS_PER_CONTROL`` (100) physics
steps, refused beyond at start and on a parameter set, so that no callback steps more than four
periods of them (a real-time tick catching up) and parameter requests, diagnostics and SIGINT
are served promptly.

Parameters: a change is validated whole by building the new plant from the whole new
parameter set; it is refused with the reason naming the parameter and value, or swapped in
whole -- the new plant starts at the current platform pose, at rest, held until the next
command.
"""

from __future__ import annotations

import gc
import math
import sys
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, Pose, PoseArray, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from .. import interface as itf
from ..errors import HybridRobotError, shown
from ..model import build_model
from ..params import (
    MODEL_PARAMETER_NAMES,
    MODEL_PARAMETERS,
    SIM_PARAMETERS,
    coerce,
    spec,
)
from . import runtime
from .diagnostics import diagnostic_array
from .parameters import checked_value, declare_table, integers_to_doubles
from .qos import profile

NODE_NAME = 'hybrid_robot_sim'

MAX_CATCHUP_PERIODS = 4
"""Real time: at most this many control periods are stepped per timer tick. A starved process
drops the rest of its backlog (real-time factor below 1) rather than hold one command over
many periods, which a stiff PD loop does not survive (measured: 20 periods at kd 2000 N s/m
diverged)."""
LOCKSTEP_IDLE_S = 0.5
"""Lockstep, before the first command: the clock advances one control period this often."""
COMMAND_TIMEOUT_S = 0.1
"""No valid command for this long (wall time): diagnostics report the stale input (WARN)."""
DIAGNOSTICS_PERIOD_S = 1.0
DIAGNOSTICS_MIN_INTERVAL_S = 0.02
MARKER_MIN_INTERVAL_S = 1.0 / 30.0
MARKER_FULL_FORCE_N = 150.0
"""A leg is drawn in full red (push) or blue (pull) at this |force| and above."""
LOG_THROTTLE_S = 1.0

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR

_SIM_NAMES = tuple(p.name for p in SIM_PARAMETERS)


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class CommandError(HybridRobotError):
    """A refused ``actuator_commands`` or ``lock_torque`` message."""


def command_forces(data) -> np.ndarray:
    """The six forces of an ``actuator_commands`` message's ``data`` as a fresh float array, or
    :class:`CommandError` naming the field: not six values, or a value that is not finite."""
    n = len(data)
    if n != 6:
        shown = list(data[:8]) + (['...'] if n > 8 else [])
        raise CommandError('actuator_commands.data', shown,
                           f'expected 6 forces (A..F), got {n} values')
    f = np.array(data, dtype=float)
    bad = ~np.isfinite(f)
    if bad.any():
        i = int(np.argmax(bad))
        raise CommandError(f'actuator_commands.data[{i}]', f.tolist(),
                           f'{f[i]!r} is not finite', leg='ABCDEF'[i])
    big = np.abs(f) > MAX_FORCE
    if big.any():
        i = int(np.argmax(big))
        raise CommandError(f'actuator_commands.data[{i}]', f.tolist(),
                           f'{f[i]!r} is beyond +-{MAX_FORCE:g} N', leg='ABCDEF'[i])
    return f


def _max_force() -> float:
    from ..sim.plant import MAX_FORCE as limit
    return float(limit)


MAX_FORCE = _max_force()
"""Largest |force| (N) or |lock torque| (N m) the plant integrates; a larger command is
refused like a non-finite one."""


def _build_plant(values: dict):
    """(model, plant) of a whole parameter set (model + sim); raises HybridRobotError."""
    from ..sim.plant import Plant
    model = build_model({n: values[n] for n in MODEL_PARAMETER_NAMES})
    return model, Plant(model, {n: values[n] for n in _SIM_NAMES})


class SimNode(Node):
    """See the module docstring. Raises :class:`HybridRobotError` at construction when the
    parameter overrides are invalid or the plant cannot be built from them."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        table = MODEL_PARAMETERS + SIM_PARAMETERS + (spec('base_frame'),)
        self._specs = {p.name: p for p in table}
        declared = declare_table(self, table)
        self._values = {n: coerce(n, v) for n, v in declared.items()}
        self._base_frame = self._values['base_frame']
        known = set(self._specs) | {'use_sim_time'}
        others = sorted(set(getattr(self, '_parameter_overrides', {})) - known)
        if others:  # a shared params file (/**) carries the other nodes' parameters too
            self.get_logger().info(f'{len(others)} parameters in the overrides are not '
                                   f'this node\'s, ignored: {", ".join(others)[:300]}')
        self._model, self._plant = _build_plant(self._values)
        self._configure(self._values)
        self._pending = None
        self.add_pre_set_parameters_callback(
            lambda params: integers_to_doubles(self._specs, params))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        # state (touched only from this node's callbacks: one executor thread)
        self._command = np.zeros(6)  # the held command (never non-finite)
        self._applied = np.zeros(6)  # the force applied over the last control period
        self._lock_torque = 0.0
        self._lock_stamp_ns: int | None = None
        self._lock_received = 0
        self._lock_refused = 0
        self._received = 0
        self._refused = 0
        self._last_error: HybridRobotError | None = None
        self._last_refused = False
        self._last_command_mono: float | None = None
        self._running = False  # integrating (after the first valid command)
        self._diverged: str | None = None
        self._stops: list = []  # (leg, end, stroke) of the legs at an end stop, last step
        self._residual = math.nan
        # lockstep: the simulation time in integer ns, the sum of the control periods
        # stepped (or ticked, held, before the first command); a change of the period only
        # changes the next increment
        self._clock_ns = 0
        self._pending_step = False  # lockstep: a command waits for its lock torque
        self._pending_mono = 0.0
        self._lock_late = 0
        self._anchor = None  # real time: (monotonic, plant time, ROS ns)
        self._slips = 0
        self._tick_count = 0
        self._last_tick_mono: float | None = None
        self._max_tick_gap = 0.0  # real time: the longest wall time between two ticks
        self._published_level: int | None = None
        self._diag_dirty = True
        self._last_diag_mono = -math.inf
        self._last_marker_mono = -math.inf
        self._rtf = math.nan
        self._rtf_mark = (time.monotonic(), self._plant.time)
        self._stale = False

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._pub_js = self.create_publisher(JointState, itf.JOINT_STATES.name,
                                             profile(itf.JOINT_STATES))
        self._pub_poses = self.create_publisher(PoseArray, itf.PLATFORM_POSES.name,
                                                profile(itf.PLATFORM_POSES))
        self._pub_markers = self.create_publisher(MarkerArray, itf.ROBOT_MARKERS.name,
                                                  profile(itf.ROBOT_MARKERS))
        self._pub_diag = self.create_publisher(DiagnosticArray, itf.DIAGNOSTICS.name,
                                               profile(itf.DIAGNOSTICS))
        self._pub_clock = self.create_publisher(ClockMsg, itf.CLOCK.name, profile(itf.CLOCK))
        self._js = JointState()
        self._js.name = list(itf.ACTUATOR_NAMES)
        self._js.header.frame_id = self._base_frame
        self._poses = PoseArray()
        self._poses.header.frame_id = self._base_frame
        self._poses.poses = [Pose(), Pose()]
        self._clock_msg = ClockMsg()
        self._sub_cmd = self.create_subscription(
            Float64MultiArray, itf.ACTUATOR_COMMANDS.name, self._on_command,
            profile(itf.ACTUATOR_COMMANDS))
        self._sub_lock = None
        self._update_lock_subscription()
        self._step_timer = None
        self._start_timers()
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_diagnostics_timer,
                                             clock=self._steady)
        self._watchdog = self.create_timer(0.02, self._on_watchdog, clock=self._steady)
        self._publish_state(self._now_ns())
        if self._lockstep:
            self._publish_clock()
        self.get_logger().info(
            f'ready: {"lockstep" if self._lockstep else "real time"}, control period '
            f'{self._period:g} s, timestep {self._values["sim.timestep"]:g} s '
            f'({self._values["sim.integrator"]}), translation lock '
            f'{str(self._values["sim.translation_lock"]).lower()}, payload '
            f'{self._values["sim.payload_mass"]:g} kg; actuator_commands -> joint_states, '
            'platform_poses, robot_markers')

    # -- configuration ------------------------------------------------------------------------

    def _configure(self, values: dict) -> None:
        self._lockstep = bool(values['sim.lockstep'])
        self._period = float(values['sim.control_period_s'])
        self._period_ns = round(self._period * 1e9)  # exact: sim_settings checked it
        self._use_lock_torque = (bool(values['sim.apply_lock_torque'])
                                 and not bool(values['sim.translation_lock']))

    def _update_lock_subscription(self) -> None:
        if self._use_lock_torque and self._sub_lock is None:
            self._sub_lock = self.create_subscription(
                WrenchStamped, itf.LOCK_TORQUE.name, self._on_lock_torque,
                profile(itf.LOCK_TORQUE))
        elif not self._use_lock_torque and self._sub_lock is not None:
            self.destroy_subscription(self._sub_lock)
            self._sub_lock = None
            self._lock_torque = 0.0

    def _start_timers(self) -> None:
        if self._step_timer is not None:
            self.destroy_timer(self._step_timer)
            self._step_timer = None
        if self._lockstep:
            if not self._running:
                self._step_timer = self.create_timer(LOCKSTEP_IDLE_S, self._on_idle_tick,
                                                     clock=self._steady)
        else:
            self._step_timer = self.create_timer(self._period, self._on_real_time_tick,
                                                 clock=self._steady)

    # -- inputs -------------------------------------------------------------------------------

    @runtime.guarded
    def _on_command(self, msg: Float64MultiArray) -> None:
        self._received += 1
        try:
            f = command_forces(msg.data)
        except CommandError as err:
            self._refuse(err)
            return
        except Exception as err:  # noqa: BLE001 - never die in a callback
            self._refuse(CommandError('actuator_commands', None, f'internal error: {err!r}'))
            return
        self._command = f
        self._last_command_mono = time.monotonic()
        if self._last_refused or self._stale:
            self._last_refused = False
            self._stale = False
            self._mark_diagnostics()
        if not self._running and self._diverged is None:
            self._start_running()
        if self._lockstep:
            self._pending_step = True
            self._pending_mono = time.monotonic()
            self._try_lockstep_step()

    def _refuse(self, err: HybridRobotError) -> None:
        self._refused += 1
        self._last_refused = True
        self._last_error = err
        self.get_logger().warning(f'command refused, holding the last good command: {err}',
                                  throttle_duration_sec=LOG_THROTTLE_S)
        self._mark_diagnostics()

    @runtime.guarded
    def _on_lock_torque(self, msg: WrenchStamped) -> None:
        self._lock_received += 1
        tau = msg.wrench.torque.z
        if not (math.isfinite(tau) and abs(tau) <= MAX_FORCE):
            self._lock_refused += 1
            self._refuse(CommandError('lock_torque.wrench.torque.z', tau,
                                      f'not finite or beyond +-{MAX_FORCE:g} N m'))
            return
        self._lock_torque = float(tau)
        s = msg.header.stamp
        self._lock_stamp_ns = s.sec * 1_000_000_000 + s.nanosec
        if self._lockstep and self._pending_step:
            self._try_lockstep_step()

    # -- stepping -----------------------------------------------------------------------------

    def _start_running(self) -> None:
        self._running = True
        self._anchor = (time.monotonic(), self._plant.time, self.get_clock().now().nanoseconds)
        self._rtf_mark = (time.monotonic(), self._plant.time)
        if self._lockstep and self._step_timer is not None:
            self.destroy_timer(self._step_timer)  # no idle ticks once commands flow
            self._step_timer = None
        self._mark_diagnostics()

    def _advance(self, periods: int) -> bool:
        """Step ``periods`` control periods with the held command; False if the plant
        diverged (then nothing more is stepped)."""
        plant = self._plant
        f = self._command
        tau = self._lock_torque if self._use_lock_torque else 0.0
        for _ in range(periods):
            t_before = plant.time
            plant.advance(f, lock_torque=tau)
            self._applied = f
            if plant.at_end_stop or self._stops:
                self._update_stops()
            if plant.diverged is not None:
                self._diverge(plant.diverged)
                return False
            if plant.time < t_before:  # MuJoCo's automatic reset of an unstable state
                self._diverge(f'MuJoCo found the state unstable (NaN, inf or huge '
                              f'acceleration) after t = {t_before:.6g} s and reset it')
                return False
        return True

    def _update_stops(self) -> None:
        stops = self._plant.end_stops() if self._plant.at_end_stop else []
        changed = [s[:2] for s in stops] != [s[:2] for s in self._stops]
        self._stops = stops
        if changed:
            if stops:
                self.get_logger().error(f'end stop: {self._stops_text()}',
                                        throttle_duration_sec=LOG_THROTTLE_S)
            self._mark_diagnostics()

    def _stops_text(self) -> str:
        lo, hi = self._plant.layout.stroke_range
        return '; '.join(f'leg {leg} at the {end} end of its cylinder (stroke {lam:.6g} m, '
                         f'range [{lo:.6g}, {hi:.6g}] m)' for leg, end, lam in self._stops)

    def _diverge(self, reason: str) -> None:
        self._diverged = reason
        self.get_logger().error(f'simulation diverged at t = {self._plant.time:.6g} s: '
                                f'{reason}; stopped stepping (change a parameter to rebuild)')
        self._mark_diagnostics()

    def _try_lockstep_step(self) -> None:
        if not self._pending_step or self._diverged is not None:
            return
        now_ns = self._clock_ns
        if self._use_lock_torque and self._lock_stamp_ns != now_ns:
            if time.monotonic() - self._pending_mono < COMMAND_TIMEOUT_S:
                return  # the watchdog retries; the lock torque of this instant is on its way
            self._lock_late += 1
        self._pending_step = False
        # the clock first: the next instant's setpoint and reference (which do not depend on
        # the state) are computed by the other processes while the plant steps to it
        self._clock_ns += self._period_ns
        self._publish_clock()
        if self._advance(1):
            self._publish_state(self._clock_ns)

    @runtime.guarded
    def _on_idle_tick(self) -> None:
        """Lockstep before the first command: advance the clock, the plant held."""
        if self._running:
            return
        self._clock_ns += self._period_ns
        self._publish_state(self._clock_ns)  # first: the state of the instant
        self._publish_clock()

    @runtime.guarded
    def _on_real_time_tick(self) -> None:
        if self._diverged is not None:
            return
        if not self._running:
            self._publish_state(self.get_clock().now().nanoseconds)
            return
        mono0, plant0, ros0 = self._anchor
        now = time.monotonic()
        if self._last_tick_mono is not None:
            self._max_tick_gap = max(self._max_tick_gap, now - self._last_tick_mono)
        self._last_tick_mono = now
        self._tick_count += 1
        plant = self._plant
        behind = plant0 + (now - mono0) - plant.time
        n = int(behind / self._period + 1e-6)
        if n <= 0:
            return
        if n > MAX_CATCHUP_PERIODS:
            n = MAX_CATCHUP_PERIODS
            self._slips += 1
        if not self._advance(n):
            return
        if n == MAX_CATCHUP_PERIODS and behind > (n + 1) * self._period:
            # drop the backlog: from here the plant's time maps to the wall clock anew, so
            # that a stamp is always the wall time of the state
            self._anchor = (time.monotonic(), plant.time, self.get_clock().now().nanoseconds)
            mono0, plant0, ros0 = self._anchor
        self._publish_state(ros0 + round((plant.time - plant0) * 1e9))

    # -- outputs ------------------------------------------------------------------------------

    def _now_ns(self) -> int:
        return self._clock_ns if self._lockstep \
            else self.get_clock().now().nanoseconds

    def _publish_state(self, ns: int) -> None:
        if self._diverged is not None:
            return
        plant = self._plant
        lam, v = plant.actuators()
        G, q, yaw = plant.platforms()
        stamp = _stamp(ns)
        js = self._js
        js.header.stamp = stamp
        js.position = lam.tolist()
        js.velocity = v.tolist()
        js.effort = self._applied.tolist()
        self._pub_js.publish(js)
        if self._pub_poses.get_subscription_count() == 0 \
                and self._pub_markers.get_subscription_count() == 0:
            return  # nobody listens: no poses or markers to build (a faster lockstep)
        pa = self._poses
        pa.header.stamp = stamp
        lo, up = pa.poses
        lo.position.x, lo.position.y, lo.position.z = (float(x) for x in G)
        lo.orientation.x = lo.orientation.y = 0.0
        lo.orientation.z, lo.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        up.position.x, up.position.y = float(G[0]), float(G[1])
        up.position.z = float(G[2]) + self._model.h
        up.orientation.x, up.orientation.y, up.orientation.z, up.orientation.w = \
            (float(x) for x in q)
        self._pub_poses.publish(pa)
        mono = time.monotonic()
        if mono - self._last_marker_mono >= MARKER_MIN_INTERVAL_S:
            self._last_marker_mono = mono
            self._pub_markers.publish(self._markers(stamp, G, q, yaw))

    def _publish_clock(self) -> None:
        self._clock_msg.clock = _stamp(self._clock_ns)
        self._pub_clock.publish(self._clock_msg)

    def _markers(self, stamp, G, q, yaw) -> MarkerArray:
        m = self._model
        x, y, z, w = (float(v) for v in q)
        G = np.asarray(G, dtype=float)
        H = G + np.array([0.0, 0.0, m.h])
        S1, S4 = self._plant.leg_points()
        out = MarkerArray()

        def marker(i, kind, ns):
            mk = Marker()
            mk.header.stamp = stamp
            mk.header.frame_id = self._base_frame
            mk.ns = ns
            mk.id = i
            mk.type = kind
            mk.action = Marker.ADD
            mk.pose.orientation.w = 1.0
            out.markers.append(mk)
            return mk

        for i, (ns, centre, radius, quat, rgb) in enumerate((
                ('base', (0.0, 0.0, 0.0), m.R, (0.0, 0.0, 0.0, 1.0), (0.4, 0.4, 0.4)),
                ('lower_platform', G, m.R, (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)),
                 (0.2, 0.6, 0.2)),
                ('upper_platform', H, m.r, (x, y, z, w), (0.9, 0.7, 0.1)))):
            mk = marker(i, Marker.CYLINDER, ns)
            mk.pose.position = Point(x=float(centre[0]), y=float(centre[1]),
                                     z=float(centre[2]))
            (mk.pose.orientation.x, mk.pose.orientation.y, mk.pose.orientation.z,
             mk.pose.orientation.w) = quat
            mk.scale.x = mk.scale.y = 2.0 * radius
            mk.scale.z = 0.02
            mk.color = ColorRGBA(r=rgb[0], g=rgb[1], b=rgb[2], a=0.8)
        for k in range(6):
            mk = marker(3 + k, Marker.LINE_STRIP, f'leg_{"ABCDEF"[k]}')
            mk.points = [Point(x=float(S1[k, 0]), y=float(S1[k, 1]), z=float(S1[k, 2])),
                         Point(x=float(S4[k, 0]), y=float(S4[k, 1]), z=float(S4[k, 2]))]
            mk.scale.x = 0.03
            a = min(abs(float(self._applied[k])) / MARKER_FULL_FORCE_N, 1.0)
            grey = 0.6 * (1.0 - a)
            push = self._applied[k] >= 0
            mk.color = ColorRGBA(r=grey + (a if push else 0.0), g=grey,
                                 b=grey + (0.0 if push else a), a=1.0)
        return out

    # -- diagnostics --------------------------------------------------------------------------

    @runtime.guarded
    def _on_watchdog(self) -> None:
        now = time.monotonic()
        if self._lockstep and self._pending_step:
            self._try_lockstep_step()
        last = self._last_command_mono
        if self._running and not self._stale and last is not None \
                and now - last > COMMAND_TIMEOUT_S:
            self._stale = True
            self.get_logger().warning(
                f'no valid command for {COMMAND_TIMEOUT_S:g} s: holding the last command'
                + (' (lockstep: time stands still)' if self._lockstep else ''))
            self._mark_diagnostics()
        if self._diag_dirty and now - self._last_diag_mono >= DIAGNOSTICS_MIN_INTERVAL_S:
            self._publish_diagnostics()

    def _mark_diagnostics(self) -> None:
        self._diag_dirty = True
        if time.monotonic() - self._last_diag_mono >= DIAGNOSTICS_MIN_INTERVAL_S:
            self._publish_diagnostics()

    def _level(self) -> tuple[int, str]:
        if self._diverged is not None:
            return ERROR, f'simulation diverged, stopped: {self._diverged}'
        if self._stops:
            return ERROR, f'end stop: {self._stops_text()}'
        if self._last_refused:
            e = self._last_error
            return WARN, (f'command refused, holding the last good command: {e.field}: ' \
                f'{e.reason}')
        if not self._running:
            return WARN, 'waiting for the first command: the robot is held at its initial pose'
        if self._stale:
            age = time.monotonic() - self._last_command_mono
            return WARN, (f'stale input: no valid command for {age:.3g} s, holding the last '
                          'command' + (' (lockstep: time stands still)' if self._lockstep
                                       else ''))
        if self._plant.end_stop is not None:
            return WARN, f'an end stop was reached: {self._plant.end_stop}'
        if not self._lockstep and math.isfinite(self._rtf) and self._rtf < 0.9:
            return WARN, f'slower than real time (real-time factor {self._rtf:.3g})'
        return OK, f'running ({"lockstep" if self._lockstep else "real time"})'

    @runtime.guarded
    def _on_diagnostics_timer(self) -> None:
        gc.collect()
        now = time.monotonic()
        mono0, t0 = self._rtf_mark
        if self._running and now > mono0:
            self._rtf = (self._plant.time - t0) / (now - mono0)
        self._rtf_mark = (now, self._plant.time)
        if self._diverged is None:
            try:
                self._residual = float(self._plant.residual())
            except Exception:  # noqa: BLE001 - diagnostics never kill the node
                self._residual = math.nan
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        level, message = self._level()
        e = self._last_error
        age = (time.monotonic() - self._last_command_mono
               if self._last_command_mono is not None else math.nan)
        values = [
            ('mode', 'lockstep' if self._lockstep else 'real time'),
            ('state', 'diverged' if self._diverged is not None else
             'running' if self._running else 'waiting for the first command'),
            ('sim time (s)', f'{self._plant.time:.9g}'),
            ('clock (ns)', str(self._clock_ns) if self._lockstep else ''),
            ('real-time factor', f'{self._rtf:.6g}'),
            ('constraint residual (m)', f'{self._residual:.6g}'),
            ('commands received', str(self._received)),
            ('commands refused', str(self._refused)),
            ('last refusal field', e.field if e else ''),
            ('last refusal value', shown(e.value) if e else ''),
            ('last refusal reason', e.reason if e else ''),
            ('command age (s)', f'{age:.6g}'),
            ('stale input', str(self._stale).lower()),
            ('held command (N)', ', '.join(f'{x:.6g}' for x in self._command)),
            ('lock torque applied', str(self._use_lock_torque).lower()),
            ('lock torque (N m)', f'{self._lock_torque:.6g}'),
            ('lock torques received', str(self._lock_received)),
            ('lock torques refused', str(self._lock_refused)),
            ('lock torques late', str(self._lock_late)),
            ('backlog dropped (ticks)', str(self._slips)),
            ('real-time ticks', str(self._tick_count)),
            ('longest tick gap (s)', f'{self._max_tick_gap:.6g}'),
            ('divergence', self._diverged or ''),
            ('end stops now', self._stops_text() if self._stops else ''),
            ('end stop hits', str(self._plant.end_stop_hits)),
            ('first end stop', self._plant.end_stop or ''),
            ('sim.timestep', f'{self._values["sim.timestep"]:g}'),
            ('sim.integrator', self._values['sim.integrator']),
            ('sim.constraint_time_constant_s',
             f'{self._values["sim.constraint_time_constant_s"]:g}'),
            ('sim.control_period_s', f'{self._period:g}'),
            ('sim.translation_lock', str(self._values['sim.translation_lock']).lower()),
            ('sim.payload_mass', f'{self._values["sim.payload_mass"]:g}'),
        ]
        self._pub_diag.publish(diagnostic_array(
            self.get_clock().now().to_msg(), f'{self.get_name()}: simulated robot',
            level, message, 'hybrid_robot_sim', values))
        self._published_level = level
        self._diag_dirty = False
        self._last_diag_mono = time.monotonic()

    # -- parameters ---------------------------------------------------------------------------

    def _validate_parameters(self, parameters) -> SetParametersResult:
        """Build the plant of the whole new parameter set; accept by default."""
        self._pending = None
        values = dict(self._values)
        changed = False
        try:
            for p in parameters:
                sp = self._specs.get(p.name)
                if sp is None:
                    continue
                values[p.name] = checked_value(sp, p)
                changed = True
            if not changed:
                return SetParametersResult(successful=True)
            built = _build_plant(values)
        except HybridRobotError as err:
            return SetParametersResult(successful=False, reason=str(err))
        except Exception as err:  # noqa: BLE001 - a plant that cannot be built is refused
            return SetParametersResult(successful=False,
                                       reason=f'cannot build the simulated robot: {err}')
        self._pending = (values, built)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        pending, self._pending = self._pending, None
        if pending is None:
            return
        values, (model, plant) = pending
        old = self._plant
        G, q, _ = old.platforms()
        try:
            plant.reset(G, q, time=old.time)  # at the current pose, at rest
        except HybridRobotError:
            plant.reset((0.0, 0.0, model.h), (0.0, 0.0, 0.0, 1.0), time=old.time)
        self._values = values
        self._model, self._plant = model, plant
        self._configure(values)
        self._update_lock_subscription()
        self._diverged = None
        self._stops = []
        self._running = False  # held at the new plant's pose until the next command
        self._pending_step = False
        self._applied = np.zeros(6)
        self._start_timers()
        self.get_logger().info('simulated robot rebuilt: ' + ', '.join(
            f'{p.name}={p.value!r}' for p in parameters if p.name in self._specs))
        self._mark_diagnostics()


def _mujoco_warnings_to_log() -> None:
    """MuJoCo's warnings go to this node's log (throttled), not to a MUJOCO_LOG.TXT that
    MuJoCo would otherwise write into the current directory."""
    import mujoco
    logger = rclpy.logging.get_logger(NODE_NAME)

    def warn(text):
        logger.warning(f'MuJoCo: {str(text).strip()}', throttle_duration_sec=LOG_THROTTLE_S)
    mujoco.set_mju_user_warning(warn)


def _make_node() -> SimNode:
    _mujoco_warnings_to_log()
    return SimNode()


def main(args=None) -> int:
    """``hybrid_robot_sim [--executor events|single] --ros-args ...``; the exit status. No
    automatic cyclic collection mid-step: the 1 Hz diagnostics timer collects."""
    return runtime.main(_make_node, NODE_NAME, args, collect_in_node=True)


if __name__ == '__main__':
    sys.exit(main())
