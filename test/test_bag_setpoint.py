"""The bag processor's batch decoding decides exactly as rclpy's deserialization followed by
the checks (:func:`msg_helpers.setpoint_sample`) and yields the same state."""

import math

import numpy as np
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from test_bag_cdr import _arrays, _setpoint_msg

import msg_helpers as conversions
from codec_helpers import setpoint

from hybrid_robot_dynamics.errors import HybridRobotError

H = 0.8


def _near_valid(draw_vals, names):
    """A valid setpoint (general-ish pose) with some values nudged around the tolerances."""
    G = [0.01, -0.02, 0.75]
    q = [math.sin(0.05), 0.0, 0.0, math.cos(0.05)]
    lower = G + [0.0, 0.0, 0.0, 1.0]
    upper = [G[0], G[1], G[2] + H] + q
    lv = [0.1, 0.2, -0.1, 0.0, 0.0, 0.0]
    uv = [0.1, 0.2, -0.1, 0.3, -0.2, 0.1]
    la = [0.5, -0.5, 0.2, 0.0, 0.0, 0.0]
    ua = [0.5, -0.5, 0.2, 1.0, 0.5, -0.5]
    by_name = {'lower_platform': (lower, lv, la), 'upper_platform': (upper, uv, ua)}
    vals = []
    for n in names:
        t, v, a = by_name[n]
        vals += t + v + a
    return vals


NUDGES = st.lists(st.tuples(st.integers(0, 37), st.sampled_from(
    [0.0, 5e-7, -5e-7, 2e-6, -2e-6, 1e-3, float('nan'), float('inf'), 1.0, -1.0, 0.9999])),
    min_size=0, max_size=3)


@seed(424242)
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(NUDGES, st.booleans(), st.sampled_from(['base_link', 'map']),
       st.sampled_from([('lower_platform', 'upper_platform'),
                        ('upper_platform', 'lower_platform')]), st.booleans())
def test_batch_validation_equals_the_nodes(nudges, motion, frame, names, add):
    base = _near_valid(None, names)
    vals = list(base)
    for i, d in nudges:
        vals[i] = d if not add or not math.isfinite(d) else vals[i] + d
    # the message layout is (transform, twist, accel) per joint; _setpoint_msg wants
    # transforms first per joint then twists: rebuild in its order
    per = [vals[19 * j:19 * (j + 1)] for j in range(2)]
    flat = []
    for p in per:
        flat += p[:7] + (p[7:13] + p[13:19] if motion else [])
    msg = _setpoint_msg(flat, names, frame, motion)
    try:
        sample, _, _, _ = conversions.setpoint_sample(msg, 'base_link', H)
        node_ok = True
    except HybridRobotError as err:
        node_ok = False
        node_field = err.field
    sp, rej = setpoint.decode(_arrays([serialize_message(msg)]), 0, H)
    assert (len(sp) == 1) == node_ok, (rej, nudges)
    if node_ok:
        for f, v in zip(sp.state.FIELDS, sample):
            assert getattr(sp.state, f)[0].tolist() == list(v), f
    else:
        assert rej[0][1].startswith(node_field), (rej, node_field)


def test_multi_point_setpoints_are_validated_whole():
    """The node rejects a setpoint if any of its points is bad; so does process."""
    vals = _near_valid(None, ('lower_platform', 'upper_platform'))
    flat = vals[:7] + vals[7:19] + vals[19:26] + vals[26:38]
    good = _setpoint_msg(flat)
    bad = _setpoint_msg(flat)
    bad.points.append(_setpoint_msg(flat).points[0])
    bad.points[1].transforms[1].rotation.w = 3.0
    two = _setpoint_msg(flat)
    two.points.append(_setpoint_msg(flat).points[0])
    sp, rej = setpoint.decode(_arrays([serialize_message(m) for m in (good, bad, two)]), 0, H)
    assert sp.index.tolist() == [0, 2]
    assert len(rej) == 1 and rej[0][0] == 1 and 'points[1].transforms[1].rotation' in rej[0][1]
    assert np.array_equal(sp.state.position[0], sp.state.position[1])
