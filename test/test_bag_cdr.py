"""The batch codec on bag chunks against rclpy's (de)serialization: equal messages, bit for
bit (see also test_codec.py)."""

import numpy as np
from hypothesis import strategies as st

from codec_helpers import cdr, setpoint

from hybrid_robot_dynamics.bag.reader import MessageArrays

from geometry_msgs.msg import Transform, Twist, WrenchStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)


def _arrays(blobs: list[bytes]) -> MessageArrays:
    """MessageArrays over messages laid one after the other (with 31-byte gaps, as in a
    chunk)."""
    buf = bytearray()
    offs = []
    for b in blobs:
        buf += b'\x05' + b'\x00' * 30
        offs.append(len(buf))
        buf += b
    n = len(blobs)
    z = np.zeros(n, dtype=np.int64)
    return MessageArrays(bytes(buf), np.ones(n, dtype=np.uint16), np.zeros(n, dtype=np.uint32),
                         np.arange(n, dtype=np.int64), z, np.array(offs, dtype=np.int64),
                         np.array([len(b) for b in blobs], dtype=np.int64))


def _setpoint_msg(vals, names=('lower_platform', 'upper_platform'), frame='base_link',
                  motion=True, stamp=(12, 345)):
    m = MultiDOFJointTrajectory(joint_names=list(names))
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    p = MultiDOFJointTrajectoryPoint()
    it = iter(vals)
    for _ in names:
        t = Transform()
        t.translation.x, t.translation.y, t.translation.z = next(it), next(it), next(it)
        t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = (next(it), next(it), next(it),
                                                                  next(it))
        p.transforms.append(t)
        if motion:
            for seq in (p.velocities, p.accelerations):
                tw = Twist()
                tw.linear.x, tw.linear.y, tw.linear.z = next(it), next(it), next(it)
                tw.angular.x, tw.angular.y, tw.angular.z = next(it), next(it), next(it)
                seq.append(tw)
    m.points.append(p)
    return m


def _same_bits(a, b):
    return np.array(a, dtype=float).tobytes() == np.array(b, dtype=float).tobytes()


def test_batch_with_mixed_layouts_and_garbage_padding():
    """rclpy leaves garbage in CDR padding; layouts ignore padding. A chunk mixing sizes,
    joint orders and a malformed message decodes every good message like rclpy does."""
    rng = np.random.default_rng(7)
    msgs = []
    for i in range(40):
        names = ('upper_platform', 'lower_platform') if i % 3 == 0 else ('lower_platform',
                                                                        'upper_platform')
        msgs.append(_setpoint_msg(rng.normal(size=38).tolist(), names,
                                  'base_link' if i % 5 else 'other_frame', i % 7 != 0,
                                  (i, 1000 * i)))
    blobs = [serialize_message(m) for m in msgs]
    blobs[13] = blobs[13][:-9]  # truncated: goes to the rclpy fallback and is rejected
    arrays = _arrays(blobs)
    sp, rejected = setpoint.decode(arrays, 100, 0.8)
    assert any(i == 113 and 'cannot deserialize' in r for i, r in rejected), rejected
    for k, i in enumerate(sp.index.tolist()):
        m = msgs[i - 100]
        assert m.header.frame_id == 'base_link'
        assert sp.stamp_ns[k] == m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec


def test_output_decoders_equal_rclpy_with_fallback():
    """Messages serialized by rclpy (garbage padding), one with a non-empty layout and one
    with other names, decode like rclpy (the odd ones through the fallback)."""
    rng = np.random.default_rng(5)
    arrs = [Float64MultiArray(data=rng.normal(size=6).tolist()) for _ in range(6)]
    arrs[2].layout.dim.append(MultiArrayDimension(label='x', size=6, stride=6))
    arrs[4].data = [1.0, 2.0]
    got = cdr.decode_float64_arrays(_arrays([serialize_message(m) for m in arrs]))
    for g, m in zip(got, arrs):
        assert _same_bits(g, m.data)
    states = []
    for i in range(5):
        js = JointState(name=[f'actuator_{c}' for c in 'ABCDEF'] if i != 3 else ['q'] * 6,
                        position=rng.normal(size=6).tolist(),
                        velocity=rng.normal(size=6).tolist(), effort=rng.normal(size=6).tolist())
        js.header.stamp.sec, js.header.stamp.nanosec = 100 + i, 7 * i
        states.append(js)
    got = cdr.decode_joint_states(_arrays([serialize_message(m) for m in states]))
    for k, m in enumerate(states):
        assert got['name'][k] == tuple(m.name)
        assert got['stamp_ns'][k] == m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec
        for f in ('position', 'velocity', 'effort'):
            assert _same_bits(got[f][k], getattr(m, f))


def test_wrench_stamped_decoder_fallback():
    """rclpy's bytes (garbage padding) of mixed sizes (one longer frame id) and full wrenches
    decode like rclpy."""
    msgs = []
    for i in range(5):
        m = WrenchStamped()
        m.header.frame_id = 'base_link' if i != 2 else 'a_much_longer_frame_id'
        m.header.stamp.sec = i
        w = m.wrench
        w.force.x, w.force.y, w.force.z = 1.0 * i, -2.0, 3.5
        w.torque.x, w.torque.y, w.torque.z = 0.25, -0.5, 7.0 * i
        msgs.append(m)
    got = cdr.decode_wrench_stamped(_arrays([serialize_message(m) for m in msgs]))
    for k, m in enumerate(msgs):
        w = m.wrench
        assert got['frame_id'][k] == m.header.frame_id
        assert got['wrench'][k].tolist() == [w.force.x, w.force.y, w.force.z, w.torque.x,
                                             w.torque.y, w.torque.z]
