"""The batch CDR codec against rclpy's (de)serialization: equal messages, bit for bit."""

import numpy as np
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from hybrid_robot_dynamics.bag import cdr, setpoint
from hybrid_robot_dynamics.bag.reader import MessageArrays

from geometry_msgs.msg import Transform, Twist, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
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


@seed(20240401)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(FLOATS, min_size=38, max_size=38), st.booleans(), st.booleans(),
       st.text(alphabet='abc_/', min_size=0, max_size=12))
def test_setpoint_layout_equals_rclpy(vals, swap, motion, frame):
    names = ('upper_platform', 'lower_platform') if swap else ('lower_platform',
                                                               'upper_platform')
    msg = _setpoint_msg(vals, names, frame, motion)
    data = serialize_message(msg)
    lay = cdr.walk(data, cdr.MULTI_DOF_JOINT_TRAJECTORY)
    assert lay.strings[('header', 'frame_id')] == frame
    assert tuple(lay.strings[('joint_names', i)] for i in range(2)) == names
    rows = np.frombuffer(data, dtype=np.uint8).reshape(1, -1)
    g = setpoint._group_from_layout(lay, rows, np.array([0]))
    ref = setpoint._group_from_message(deserialize_message(data, MultiDOFJointTrajectory), 0)
    assert g.joint_names == ref.joint_names and g.counts == ref.counts
    assert g.stamp_ns.tolist() == ref.stamp_ns.tolist()
    for f in ('transforms', 'velocities', 'accelerations'):
        assert _same_bits(getattr(g, f), getattr(ref, f)), f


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
    for size, idx in cdr.split_by_size(arrays.size):
        rows = arrays.select(idx).uniform_rows()
        layouts, fallback = cdr.group_layouts(rows, cdr.MULTI_DOF_JOINT_TRAJECTORY)
        for lay, mask in layouts:
            g = setpoint._group_from_layout(lay, rows[mask], idx[mask])
            for k, j in enumerate(idx[mask]):
                ref = setpoint._group_from_message(msgs[j], int(j))
                assert g.joint_names == ref.joint_names
                assert g.stamp_ns[k] == ref.stamp_ns[0]
                for f in ('transforms', 'velocities', 'accelerations'):
                    assert _same_bits(getattr(g, f)[k], getattr(ref, f)[0])
        if 13 in idx:
            assert fallback[list(idx).index(13)]
    sp, rejected = setpoint.decode(arrays, 100, 0.8)
    assert any(i == 113 and 'cannot deserialize' in r for i, r in rejected), rejected


def test_output_encoders_decode_with_rclpy():
    rng = np.random.default_rng(3)
    vals = rng.normal(size=(5, 6))
    enc, paths = cdr.float64_multi_array_encoder(6)
    rows = enc.encode({paths: (vals, '<f8')}, 5)
    for r, v in zip(rows, vals):
        m = deserialize_message(r.tobytes(), Float64MultiArray)
        assert _same_bits(m.data, v) and m.layout.dim == [] and m.layout.data_offset == 0
    names = [f'actuator_{c}' for c in 'ABCDEF']
    enc, p = cdr.joint_state_encoder(names)
    stamp = np.array([1_700_000_000_123_456_789, 5], dtype=np.int64)
    pos, vel, eff = (rng.normal(size=(2, 6)) for _ in range(3))
    rows = enc.encode({p['sec']: ((stamp // 10 ** 9).reshape(-1, 1), '<i4'),
                       p['nanosec']: ((stamp % 10 ** 9).reshape(-1, 1), '<u4'),
                       p['position']: (pos, '<f8'), p['velocity']: (vel, '<f8'),
                       p['effort']: (eff, '<f8')}, 2)
    for k, r in enumerate(rows):
        m = deserialize_message(r.tobytes(), JointState)
        assert m.name == names and m.header.frame_id == ''
        assert m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec == stamp[k]
        assert _same_bits(m.position, pos[k]) and _same_bits(m.velocity, vel[k])
        assert _same_bits(m.effort, eff[k])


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


def test_setpoint_encoder_round_trip():
    from bag_helpers import general_setpoints
    stamps, state = general_setpoints(50)
    rows = setpoint.encode_setpoints(stamps, state, 0.8)
    sp, rejected = setpoint.decode(_arrays([r.tobytes() for r in rows]), 0, 0.8)
    assert rejected == []
    assert sp.stamp_ns.tolist() == stamps.tolist()
    for f in state.FIELDS:
        assert _same_bits(getattr(sp.state, f), getattr(state, f)), f
    m = deserialize_message(rows[7].tobytes(), MultiDOFJointTrajectory)
    assert m.joint_names == ['lower_platform', 'upper_platform']
    assert m.points[0].transforms[1].translation.z == state.position[7][2] + 0.8


def _padding(lay: cdr.Layout) -> np.ndarray:
    """Byte positions of a layout that are CDR padding (neither fixed nor a leaf)."""
    used = np.zeros(lay.size, dtype=bool)
    used[lay.fixed] = True
    for off, kind in lay.leaves.values():
        used[off:off + cdr._SIZES[kind]] = True
    used[2:4] = True  # encapsulation options
    return np.flatnonzero(~used)


@seed(20240502)
@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 2 ** 32 - 1),
                          FLOATS), min_size=1, max_size=6),
       st.sampled_from(['base_link', '', 'a', 'abc', 'odom_frame_7']))
def test_wrench_stamped_encoder_equals_rclpy(items, frame):
    """Every byte rclpy writes (all but the padding, where rclpy leaves garbage and the
    encoder zeros) is equal; rclpy reads back the same bits; the batch decoder reads
    rclpy's own bytes like rclpy."""
    enc, p = cdr.wrench_stamped_encoder(frame)
    sec = np.array([[s] for s, _, _ in items], dtype=np.int64)
    nsec = np.array([[n] for _, n, _ in items], dtype=np.int64)
    tau = np.array([[t] for _, _, t in items])
    rows = enc.encode({p['sec']: (sec, '<i4'), p['nanosec']: (nsec, '<u4'),
                       p['torque_z']: (tau, '<f8')}, len(items))
    pad = _padding(enc.layout)
    assert not rows[:, pad].any()
    msgs = []
    for k, (s, n, t) in enumerate(items):
        m = WrenchStamped()
        m.header.frame_id = frame
        m.header.stamp.sec, m.header.stamp.nanosec = s, n
        m.wrench.torque.z = t
        msgs.append(m)
        ref = np.frombuffer(serialize_message(m), dtype=np.uint8)
        assert len(ref) == enc.size
        keep = np.setdiff1d(np.arange(enc.size), pad)
        assert np.array_equal(rows[k, keep], ref[keep])
        back = deserialize_message(rows[k].tobytes(), WrenchStamped)
        assert back.header.frame_id == frame
        assert (back.header.stamp.sec, back.header.stamp.nanosec) == (s, n)
        assert _same_bits([back.wrench.torque.z], [t])
        w = back.wrench
        assert _same_bits([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y], [0.0] * 5)
    got = cdr.decode_wrench_stamped(_arrays([serialize_message(m) for m in msgs]))
    assert got['frame_id'] == [frame] * len(items)
    assert got['stamp_ns'].tolist() == [s * 10 ** 9 + n for s, n, _ in items]
    assert _same_bits(got['wrench'][:, 5], tau[:, 0])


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
