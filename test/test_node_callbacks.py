"""The node's callbacks in orders a busy executor produces, called in process as the executor
calls them (the node in its own rclpy context, not spun), its outputs taken over real DDS by a
:class:`ros_helpers.RosSide`.

A hold tick the executor had already queued when the hold ended -- a valid setpoint arrived,
or ``on_timeout`` became ``stop`` -- runs after the hold timer is destroyed. It must publish
nothing: on a loaded machine that tick came right after the first output of a resumed
stream (static forces in the middle of a live stream). Absence is checked without pauses: a
second setpoint follows, and the output right after the first must be the second's (one
node, one thread, ordered reliable topics).
"""

from __future__ import annotations

import time

import pytest
from builtin_interfaces.msg import Time
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

import msg_helpers as conv
import ros_helpers as rh
from ros_helpers import MODEL, SAMPLES


@pytest.fixture
def node_and_side():
    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import JointState

    from hybrid_robot_dynamics.ros.node import InverseDynamicsNode

    context = Context()
    rclpy.init(context=context, domain_id=rh.DOMAIN_ID)
    node = InverseDynamicsNode(context=context, parameter_overrides=[
        Parameter('on_timeout', Parameter.Type.STRING, 'hold_static'),
        Parameter('input_timeout_s', Parameter.Type.DOUBLE, 1e-6)])
    try:
        with rh.RosSide('test_node_callbacks') as side:
            sub = side.subscribe(JointState, 'actuator_states')
            rh.wait_until(lambda: sub.get_publisher_count() >= 1, rh.START_TIMEOUT_S,
                          'the in-process node\'s actuator_states')
            yield node, side
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


_seq = [0]


def setpoint(k=3) -> tuple[bytes, Time]:
    _seq[0] += 1
    stamp = Time(sec=7000 + _seq[0], nanosec=1)
    msg = conv.setpoint_message([conv.setpoint_point(*SAMPLES[k], MODEL.h)], 'base_link',
                                stamp)
    return serialize_message(msg), stamp


def output_of(side, stamp, start=0):
    return side.wait_message('actuator_states', lambda m: m.header.stamp == stamp, start,
                             rh.WAIT_S, f'the output stamped {stamp.sec} s')


def hold(node, side):
    """Setpoints until the node is measured and received, then silence until two watchdog
    ticks time it out: it holds (one static output at once)."""
    data, stamp = setpoint()
    node._on_setpoint(data)
    output_of(side, stamp)  # the subscription is matched both ways
    for _ in range(12):
        time.sleep(0.01)
        node._on_setpoint(setpoint()[0])
    deadline = time.monotonic() + 5.0
    while not node._timed_out:
        assert time.monotonic() < deadline, 'the node did not time out'
        time.sleep(0.02)
        node._on_watchdog()
    assert node._hold_timer is not None, 'not holding'


@pytest.mark.parametrize('end', ['a valid setpoint', 'on_timeout := stop'])
def test_a_hold_tick_queued_before_the_hold_ended_publishes_nothing(node_and_side, end):
    node, side = node_and_side
    hold(node, side)
    if end == 'a valid setpoint':
        node._on_setpoint(setpoint()[0])
        assert not node._timed_out, 'the setpoint did not end the timeout'
    else:
        result = node.set_parameters([Parameter('on_timeout', value='stop')])[0]
        assert result.successful, result.reason
    assert node._hold_timer is None, 'the hold did not end'
    ended_ns = time.time_ns()  # held outputs are stamped with the node's (system) clock
    node._on_hold()  # the tick the executor had queued before the hold timer was destroyed
    data, last = setpoint(5)
    node._on_setpoint(data)
    output_of(side, last)  # everything the node published before it has arrived
    late = [rh.stamp_ns(m) - ended_ns for m in side.messages('actuator_states')
            if rh.stamp_ns(m) > ended_ns]
    assert not late, f'after {end}, a queued hold tick published static forces ' \
        f'{late[0] * 1e-9:.4f} s later'
