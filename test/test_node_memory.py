"""A rejected setpoint leaves nothing of itself alive in the node: the stored rejection keeps
only what diagnostics show (field, shortened value, reason, leg), never the exception, its
traceback, its cause or context -- which would reference the callback's frames and so the
serialized bytes and the deserialized message.

In process, on the node class itself (its own rclpy context), calling the subscription
callback directly with serialized bytes, as the executor does.
"""

from __future__ import annotations

import gc
import math
import sys
import tracemalloc

import pytest
from rclpy.serialization import serialize_message

import ros_helpers as rh
from hybrid_robot_dynamics.ros import conversions as conv
from ros_helpers import MODEL, SAMPLES

N_POINTS = 10_000


@pytest.fixture(scope='module')
def node():
    import rclpy
    from rclpy.context import Context

    from hybrid_robot_dynamics.ros.node import InverseDynamicsNode

    context = Context()
    rclpy.init(context=context, domain_id=rh.DOMAIN_ID)
    node = InverseDynamicsNode(context=context)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def big_bad_setpoint() -> bytes:
    """N_POINTS valid points but the last, whose lower translation is NaN (so the whole
    message is deserialized and checked before it is refused)."""
    point = conv.setpoint_point(*SAMPLES[3], MODEL.h)
    msg = conv.setpoint_message([point] * N_POINTS, 'base_link')
    bad = conv.setpoint_point(*SAMPLES[3], MODEL.h)
    bad.transforms[0].translation.x = math.nan
    msg.points[-1] = bad
    return serialize_message(msg)


def test_rejected_setpoint_is_not_kept_alive(node):
    data = big_bad_setpoint()
    rejected = node._rejected
    gc.collect()
    refs = sys.getrefcount(data)
    tracemalloc.start()
    try:
        before, _ = tracemalloc.get_traced_memory()
        node._on_setpoint(data)
        gc.collect()
        after, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert node._rejected == rejected + 1, 'the setpoint was not rejected'
    assert sys.getrefcount(data) == refs, \
        'the node keeps a reference to the rejected setpoint\'s bytes'
    kept = after - before
    assert peak - before > 4 * (1 << 20), \
        f'the check did not build the message (peak {peak - before} B): the test proves nothing'
    assert kept < 256 * 1024, \
        f'{kept} bytes stay allocated after a rejected {len(data)}-byte setpoint'


def test_stored_rejection_holds_only_text(node):
    node._on_setpoint(big_bad_setpoint())
    stored = node._last_error
    assert stored is not None
    assert not isinstance(stored, BaseException), \
        f'the node stores the exception itself ({type(stored).__name__})'
    for name in ('field', 'value', 'reason', 'leg'):
        value = getattr(stored, name)
        assert value is None or isinstance(value, str), f'{name} is {type(value).__name__}'
    assert stored.field == f'points[{N_POINTS - 1}].transforms[0].translation', stored.field
    assert len(stored.value) <= 200
