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

* ``scenario`` (``general`` | ``vertical_yaw`` | ``x_roll``), ``rate_hz`` (default 1000.0, at
  most 10 kHz);
* ``loop`` (default false): false publishes one pass t = 0, 1/rate_hz, ..., 3 s, logs that
  the pass is complete and then idles (keeps running, publishes nothing) until shut down;
  true plays the motion forward and backward, over and over (the time-reversed motion has
  the negated velocities and the same accelerations, so the loop is continuous in position,
  velocity and acceleration: s_dot = 0 at both ends and s_ddot matches);
* ``wait_for_subscribers`` (default 0): do not start until the ``setpoint`` publisher has
  matched this many subscriptions (for runs that must not lose the first samples);
* ``base_frame`` (the node's parameter: frame id of the setpoints);
* ``geometry.module_height`` (h, from the library's table; so the robot's params file applies).

The whole trajectory is encoded to CDR once at start
(:func:`..codec.setpoint.encode_setpoints`); a timer tick only writes the stamp into one
message's bytes and publishes them.
"""

from __future__ import annotations

import struct
import sys

import numpy as np
from rclpy.node import Node

from .. import interface
from ..codec.setpoint import encode_setpoints, setpoint_encoder
from ..dynamics import PlatformState
from ..params import PUBLISHER_PARAMETERS, coerce, spec
from ..trajectories import scenario_state, time_grid
from . import runtime
from .parameters import declare_table
from .qos import endpoint

NODE_NAME = 'setpoint_publisher'


class SetpointPublisher(Node):
    """See the module docstring."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        table = PUBLISHER_PARAMETERS + (spec('geometry.module_height'),)
        values = declare_table(self, table)
        specs = {p.name: p for p in table}
        v = {name: coerce(name, values[name], specs) for name in specs}
        self._rate_hz = v['rate_hz']
        self._scenario = v['scenario']
        self._loop = v['loop']
        self._wait_for = v['wait_for_subscribers']
        self._frame = v['base_frame']
        h = v['geometry.module_height']
        t = time_grid(1.0 / self._rate_hz)
        state = scenario_state(self._scenario, t, h)
        if self._loop and len(t) > 2:
            back = scenario_state(self._scenario, t[-2:0:-1], h)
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
