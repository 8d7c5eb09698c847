"""``setpoint_publisher``: the paper's reference motions (eq. 5) on ``setpoint``.

Publishes ``trajectory_msgs/MultiDOFJointTrajectory`` setpoints (one point each; layout in
:mod:`.conversions`: lower_platform at G with identity rotation, upper_platform at
G + (0, 0, h) with q_base_upper; twists G_dot / (G_dot, omega); accelerations G_ddot /
(G_ddot, eps)) at ``rate_hz``, frame ``base_frame``. Stamps come from the node clock: the
k-th setpoint is stamped t_start + k / rate_hz (t_start = the clock when publishing starts),
the time of its sample on the motion, so consumers see an exact grid whatever the timer
jitter.

Parameters (read-only: they shape the precomputed trajectory):

* ``scenario`` (``general`` | ``vertical_yaw`` | ``x_roll``), ``rate_hz`` (default 1000.0);
* ``loop`` (default false): false publishes one pass t = 0, 1/rate_hz, ..., 3 s, logs that
  the pass is complete and then idles (keeps running, publishes nothing) until shut down;
  true plays the motion forward and backward, over and over (the time-reversed motion has
  the negated velocities and the same accelerations, so the loop is continuous in position,
  velocity and acceleration: s_dot = 0 at both ends and s_ddot matches);
* ``wait_for_subscribers`` (default 0): do not start until the ``setpoint`` publisher has
  matched this many subscriptions (for runs that must not lose the first samples);
* ``geometry.module_height`` (h, from the library's table; so the robot's params file applies).

The whole trajectory is converted to messages once at start; a timer tick only stamps and
publishes one message.
"""

from __future__ import annotations

import sys

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..errors import HybridRobotError
from ..params import spec
from ..trajectories import SCENARIOS, scenario_state, time_grid
from . import runtime
from .conversions import setpoint_message, state_points
from .node import OUTPUT_QOS
from .parameters import declare_table

NODE_NAME = 'setpoint_publisher'


def _ro(description: str, constraints: str = '') -> ParameterDescriptor:
    return ParameterDescriptor(description=description, additional_constraints=constraints,
                               read_only=True)


class SetpointPublisher(Node):
    """See the module docstring."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        over = getattr(self, '_parameter_overrides', {})
        given = over.get('rate_hz')
        if given is not None and given.type_ == Parameter.Type.INTEGER:
            over['rate_hz'] = Parameter('rate_hz', Parameter.Type.DOUBLE, float(given.value))
        self._rate_hz = float(self.declare_parameter(
            'rate_hz', 1000.0, _ro('publish rate [Hz]', '> 0')).value)
        self._scenario = self.declare_parameter(
            'scenario', 'general', _ro('reference motion (paper eq. 5)',
                                       'one of ' + ', '.join(SCENARIOS))).value
        self._loop = bool(self.declare_parameter(
            'loop', False, _ro('true: play forward and backward forever; false: one pass '
                               'then idle')).value)
        self._wait_for = int(self.declare_parameter(
            'wait_for_subscribers', 0, _ro('matched subscriptions to wait for before '
                                           'starting', '>= 0')).value)
        self._frame = self.declare_parameter(
            'base_frame', 'base_link', _ro('frame id of the setpoints')).value
        values = declare_table(self, [spec('geometry.module_height')])
        h = values['geometry.module_height']
        if not self._rate_hz > 0 or not np.isfinite(self._rate_hz):
            raise HybridRobotError('rate_hz', self._rate_hz, 'must be a positive number of Hz')
        if self._scenario not in SCENARIOS:
            raise HybridRobotError('scenario', self._scenario,
                                   'must be one of ' + ', '.join(SCENARIOS))
        t = time_grid(1.0 / self._rate_hz)
        state = scenario_state(self._scenario, t, h)
        forward = [setpoint_message([p], self._frame)
                   for p in state_points(state, h, times=np.zeros(len(t)))]
        self._messages = forward
        if self._loop and len(t) > 2:
            back = scenario_state(self._scenario, t[-2:0:-1], h)
            rev = type(back)(back.position, -back.velocity, back.acceleration, back.quaternion,
                             -back.angular_velocity, back.angular_acceleration)
            self._messages = forward + [setpoint_message([p], self._frame)
                                        for p in state_points(rev, h,
                                                              times=np.zeros(len(rev)))]
        self._index = 0
        self._count = 0
        self._t0_ns = None
        self._started = self._wait_for <= 0
        self._pub = self.create_publisher(MultiDOFJointTrajectory, 'setpoint', OUTPUT_QOS)
        self._timer = self.create_timer(1.0 / self._rate_hz, self._tick)
        self.get_logger().info(
            f'publishing scenario {self._scenario!r} at {self._rate_hz:g} Hz '
            f'({len(t)} samples per pass, loop {str(self._loop).lower()})')

    def _tick(self) -> None:
        if not self._started:
            if self._pub.get_subscription_count() < self._wait_for:
                return
            self._started = True
        if self._t0_ns is None:
            self._t0_ns = self.get_clock().now().nanoseconds
        msgs = self._messages
        msg = msgs[self._index]
        ns = self._t0_ns + round(self._count * 1e9 / self._rate_hz)
        stamp = msg.header.stamp
        stamp.sec = ns // 1_000_000_000
        stamp.nanosec = ns % 1_000_000_000
        self._pub.publish(msg)
        self._count += 1
        self._index += 1
        if self._index == len(msgs):
            if self._loop:
                self._index = 0
            else:
                self._timer.cancel()
                self.get_logger().info(f'one pass published ({len(msgs)} setpoints); idle')


def main(args=None) -> int:
    """``setpoint_publisher --ros-args ...``; the exit status."""
    return runtime.main(SetpointPublisher, NODE_NAME, args, executor_kind='single')


if __name__ == '__main__':
    sys.exit(main())
