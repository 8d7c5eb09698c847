"""The JointState decoder against rclpy's deserialization of real messages: any order of the
actuators, other joints, empty velocity / effort, mixed layouts in one batch, and every
refusal (names missing or repeated, lengths that do not match, bytes that do not parse)."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from hybrid_robot_dynamics.codec.joint_state import (MAX_JOINTS, decode_joint_states,
                                                     error_text)
from hybrid_robot_dynamics.interface import ACTUATOR_NAMES


def _msg(names, pos, vel=(), eff=(), sec=0, nanosec=0):
    m = JointState()
    m.header.stamp.sec = sec
    m.header.stamp.nanosec = nanosec
    m.header.frame_id = 'base_link'
    m.name = list(names)
    m.position = [float(x) for x in pos]
    m.velocity = [float(x) for x in vel]
    m.effort = [float(x) for x in eff]
    return m


def _batch(msgs):
    datas = [serialize_message(m) for m in msgs]
    buf = b''.join(datas)
    size = np.array([len(d) for d in datas], dtype=np.int64)
    offset = np.concatenate([[0], np.cumsum(size)[:-1]]).astype(np.int64)
    return buf, offset, size, datas


def _reference(data):
    """The six actuators of one message through rclpy (the reference path)."""
    m = deserialize_message(data, JointState)
    names = list(m.name)
    out = {}
    for f in ('position', 'velocity', 'effort'):
        vals = list(getattr(m, f))
        out[f] = (np.array([vals[names.index(a)] for a in ACTUATOR_NAMES]) if vals
                  else np.full(6, np.nan))
    stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
    return stamp, out


def test_values_equal_rclpys_for_every_layout():
    rng = np.random.default_rng(7)
    msgs = []
    for i in range(60):
        kind = i % 4
        names = list(ACTUATOR_NAMES)
        if kind >= 1:
            rng.shuffle(names)
        if kind >= 2:
            names = names[:3] + ['gripper', 'wrist_joint'] + names[3:]
        k = len(names)
        pos, vel, eff = rng.normal(size=(3, k)) * [[0.1], [0.5], [100.0]]
        msgs.append(_msg(names, pos, vel if kind != 3 else (), eff, sec=1700 + i,
                         nanosec=int(rng.integers(0, 10**9))))
    buf, offset, size, datas = _batch(msgs)
    js, rejected = decode_joint_states(buf, offset, size)
    assert rejected == []
    assert js.index.tolist() == list(range(60))
    for i, data in enumerate(datas):
        stamp, ref = _reference(data)
        assert js.stamp_ns[i] == stamp
        for f in ('position', 'velocity', 'effort'):
            got = getattr(js, f)[i]
            np.testing.assert_array_equal(got, ref[f], err_msg=f'{f} of message {i}')
        assert js.has_velocity[i] == (i % 4 != 3)
        assert js.has_effort[i]


def test_refusals_name_the_field_and_leave_the_others():
    good = _msg(ACTUATOR_NAMES, range(6), range(6), range(6))
    missing = _msg(ACTUATOR_NAMES[:5], range(5), range(5), range(5))
    twice = _msg(list(ACTUATOR_NAMES) + ['actuator_C'], range(7), range(7), range(7))
    short = _msg(ACTUATOR_NAMES, range(6), range(6), range(5))
    no_pos = _msg(ACTUATOR_NAMES, (), range(6), range(6))
    many = _msg([f'j{i}' for i in range(MAX_JOINTS + 1)], range(MAX_JOINTS + 1))
    buf, offset, size, datas = _batch([good, missing, twice, short, no_pos, many, good])
    # a message cut short does not parse
    cut = datas[0][:30]
    buf += cut
    offset = np.append(offset, len(buf) - len(cut))
    size = np.append(size, len(cut))
    js, rejected = decode_joint_states(buf, offset, size)
    assert js.index.tolist() == [0, 6]
    reasons = {i: error_text(e) for i, e in rejected}
    assert sorted(reasons) == [1, 2, 3, 4, 5, 7]
    assert reasons[1].startswith('name: missing actuator_F'), reasons[1]
    assert "'actuator_C' given twice" in reasons[2], reasons[2]
    assert reasons[3].startswith('effort: 5 values'), reasons[3]
    assert reasons[4].startswith('position: 0 values'), reasons[4]
    assert reasons[5].startswith('name:') and '257 values, more than 256' in reasons[5], reasons[5]
    assert reasons[7].startswith('message: does not parse'), reasons[7]
    for _, e in rejected:
        assert len(error_text(e)) < 400


@pytest.mark.parametrize('n', [1, 2, 1000])
def test_uniform_batches_of_any_size(n):
    msgs = [_msg(ACTUATOR_NAMES, np.arange(6) + i, np.arange(6) - i, np.arange(6) * i,
                 sec=i) for i in range(n)]
    buf, offset, size, _ = _batch(msgs)
    js, rejected = decode_joint_states(buf, offset, size)
    assert not rejected and len(js) == n
    i = np.arange(n)[:, None]
    np.testing.assert_array_equal(js.position, np.arange(6) + i)
    np.testing.assert_array_equal(js.effort, np.arange(6) * i)
    np.testing.assert_array_equal(js.stamp_ns, np.arange(n) * 10**9)
