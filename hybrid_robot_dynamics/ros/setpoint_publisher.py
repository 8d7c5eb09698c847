"""``setpoint_publisher``: the paper's reference motions (eq. 5) on ``setpoint``.

Publishes ``trajectory_msgs/MultiDOFJointTrajectory`` setpoints (topic, type and QoS from
:mod:`..interface`; one point each; layout in :mod:`..codec.setpoint`: lower_platform at G
with identity rotation, upper_platform at G + (0, 0, h) with q_base_upper; twists G_dot /
(G_dot, omega); accelerations G_ddot / (G_ddot, eps)) at ``rate_hz``, frame
``base_frame``. Stamps come from the node clock: the k-th setpoint is stamped
t_start + k / rate_hz (t_start = the clock when publishing starts), the time of its sample
on the motion, so consumers see an exact grid whatever the timer jitter. On sim time
(``use_sim_time``) a tick the timer skipped (the clock moved on by more than one period, as
when a lockstep loop runs on without this publisher's consumer) skips its samples too, so
that every stamp stays the sim time it is published at, on the same grid; on the wall clock
every sample is published.

Parameters (declared in ``params.PUBLISHER_PARAMETERS``; read-only: they shape the
precomputed trajectory):

* ``scenario`` (``general`` | ``vertical_yaw`` | ``x_roll`` | ``excitation``), ``rate_hz``
  (default 1000.0, at most 10 kHz);
* ``excitation.period_s``, ``excitation.harmonics``, ``excitation.amplitude``,
  ``excitation.seed``, ``excitation.periods``: the excitation motion
  (:func:`..trajectories.design_excitation`), designed at start for the robot of the model
  parameters (its geometry and ``limits.*``); the condition number it reaches is logged. A
  pass is ``excitation.periods`` periods;
* ``loop`` (default false): false publishes one pass t = 0, 1/rate_hz, ..., 3 s, logs that
  the pass is complete and then idles (keeps running, publishes nothing) until shut down;
  true plays the motion forward and backward, over and over (the time-reversed motion has
  the negated velocities and the same accelerations, so the loop is continuous in position,
  velocity and acceleration: s_dot = 0 at both ends and s_ddot matches);
* ``wait_for_subscribers`` (default 0): do not start until the ``setpoint`` publisher has
  matched this many subscriptions (for runs that must not lose the first samples);
* ``base_frame`` (the node's parameter: frame id of the setpoints);
* the model parameters (the library's table, read-only here; so the robot's params file
  applies: h for every motion, the whole robot for the excitation).

The whole trajectory is encoded to CDR once at start
(:func:`..codec.setpoint.encode_setpoints`); a timer tick only writes the stamp into one
message's bytes and publishes them.
"""

from __future__ import annotations

import dataclasses
import struct
import sys

import numpy as np
from rclpy.node import Node

from .. import interface
from ..errors import ParameterError
from ..codec.setpoint import encode_setpoints, setpoint_encoder
from ..dynamics import PlatformState
from ..params import MODEL_PARAMETER_NAMES, MODEL_PARAMETERS, PUBLISHER_PARAMETERS, coerce
from ..trajectories import (EXCITATION, Excitation, motion, motion_duration, scenario_state,
                            time_grid)
from . import runtime
from .parameters import declare_table
from .qos import endpoint

NODE_NAME = 'setpoint_publisher'
MAX_SETPOINTS = 1_000_000
"""The most setpoints one pass may have (they are encoded at start)."""


class SetpointPublisher(Node):
    """See the module docstring."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        table = PUBLISHER_PARAMETERS + tuple(dataclasses.replace(p, read_only=True)
                                             for p in MODEL_PARAMETERS)
        values = declare_table(self, table)
        specs = {p.name: p for p in table}
        v = {name: coerce(name, values[name], specs) for name in specs}
        self._rate_hz = v['rate_hz']
        self._scenario = v['scenario']
        self._loop = v['loop']
        self._wait_for = v['wait_for_subscribers']
        self._frame = v['base_frame']
        h = v['geometry.module_height']
        scenario = self._motion(v)
        t = time_grid(1.0 / self._rate_hz, motion_duration(scenario, v['excitation.periods']))
        if len(t) > MAX_SETPOINTS:
            raise ParameterError('excitation.periods', v['excitation.periods'],
                                 f'a pass of {len(t)} setpoints at rate_hz {self._rate_hz:g}, '
                                 f'more than {MAX_SETPOINTS}')
        state = scenario_state(scenario, t, h)
        if self._loop and len(t) > 2:
            back = scenario_state(scenario, t[-2:0:-1], h)
            rev = PlatformState(back.position, -back.velocity, back.acceleration,
                                back.quaternion, -back.angular_velocity,
                                back.angular_acceleration)
            state = PlatformState(*(np.concatenate([getattr(state, f), getattr(rev, f)])
                                    for f in PlatformState.FIELDS))
        self._rows = encode_setpoints(np.zeros(len(state), dtype=np.int64), state, h,
                                      self._frame)
        enc, paths = setpoint_encoder(self._frame)
        self._stamp_at = enc.layout.leaves[paths['sec'][0]][0]
        self._stamp = struct.Struct('<iI')
        self._index = 0
        self._count = 0
        self._t0_ns = None
        self._started = self._wait_for <= 0
        self._follow_clock = bool(self.get_parameter('use_sim_time').value)
        self._pub = self.create_publisher(*endpoint(interface.SETPOINT))
        self._timer = self.create_timer(1.0 / self._rate_hz, self._tick)
        self.get_logger().info(
            f'publishing scenario {self._scenario!r} at {self._rate_hz:g} Hz '
            f'({len(t)} samples per pass, loop {str(self._loop).lower()})')

    def _motion(self, v):
        """The scenario's name, or the excitation designed for the model of ``v``."""
        if self._scenario != EXCITATION:
            return self._scenario
        from ..model import build_model
        model = build_model({n: v[n] for n in MODEL_PARAMETER_NAMES})
        try:
            m = motion(EXCITATION, model, Excitation(
                period_s=v['excitation.period_s'], harmonics=v['excitation.harmonics'],
                amplitude=v['excitation.amplitude'], seed=v['excitation.seed']))
        except ValueError as err:
            raise ParameterError('scenario', EXCITATION, str(err)) from err
        self.get_logger().info(
            f'excitation: period {m.settings.period_s:g} s, {m.settings.harmonics} harmonics, '
            f'amplitude {m.settings.amplitude:g}, seed {m.settings.seed}: candidate '
            f'{m.candidate} of {m.settings.candidates}, condition number {m.condition:.4g}')
        return m

    def _tick(self) -> None:
        if not self._started:
            if self._pub.get_subscription_count() < self._wait_for:
                return
            self._started = True
        rows = self._rows
        if self._t0_ns is None:
            self._t0_ns = self.get_clock().now().nanoseconds
        elif self._follow_clock:
            # the sample of the clock's instant: rcl skips the periods a late timer missed
            k = round((self.get_clock().now().nanoseconds - self._t0_ns) * self._rate_hz
                      / 1e9)
            if k > self._count:
                self._index += k - self._count
                self._count = k
                if self._index >= len(rows):
                    if not self._loop:
                        self._finish()
                        return
                    self._index %= len(rows)
        data = bytearray(rows[self._index].tobytes())
        ns = self._t0_ns + round(self._count * 1e9 / self._rate_hz)
        self._stamp.pack_into(data, self._stamp_at, ns // 1_000_000_000, ns % 1_000_000_000)
        self._pub.publish(bytes(data))
        self._count += 1
        self._index += 1
        if self._index == len(rows):
            if self._loop:
                self._index = 0
            else:
                self._finish()

    def _finish(self) -> None:
        self._timer.cancel()
        self.get_logger().info(f'one pass published ({len(self._rows)} setpoints); idle')


def main(args=None) -> int:
    """``setpoint_publisher --ros-args ...``; the exit status."""
    return runtime.main(SetpointPublisher, NODE_NAME, args, executor_kind='single')


if __name__ == '__main__':
    sys.exit(main())
