"""The codec (:mod:`hybrid_robot_dynamics.codec`) against rclpy: layouts derived from the .msg
definitions read the very bits rclpy reads; mutated bytes are accepted or refused as rclpy's
deserialization followed by the checks does, with every value equal; the output encoder
writes what rclpy serializes; one message and a batch give the same answers."""

from __future__ import annotations

import math
import struct
import subprocess
import sys

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import WrenchStamped
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

import msg_helpers as mh
from hybrid_robot_dynamics import default_model, inverse_dynamics, inverse_dynamics_one
from hybrid_robot_dynamics.codec import cdr
from hybrid_robot_dynamics.codec import setpoint as sc
from hybrid_robot_dynamics.codec.encoder import OutputEncoder
from hybrid_robot_dynamics.errors import StateError
from hybrid_robot_dynamics.trajectories import scenario_state

MODEL = default_model()
H = MODEL.h
FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)
N_MUTATIONS = 6000
SEED = 20260415


def _bits(a):
    return np.asarray(a, dtype=float).tobytes()


def _base_messages():
    """Valid setpoints of several layouts: 1 point (dynamic, quasi-static, one of the two
    missing, either joint order), 2, 3 and 6 points, another frame id length."""
    state = scenario_state('general', np.linspace(0.1, 2.9, 12), H)
    out = []
    for k in range(6):
        n = 6 if k == 4 else 1 + k % 3
        pts = mh.state_points(state.slice(slice(k, k + n)), H, dynamic=k != 1,
                              times=[0.25 * j for j in range(n)])
        msg = mh.setpoint_message(pts, 'base_link', Time(sec=100 + k, nanosec=12345 * k))
        if k == 2:
            msg.joint_names.reverse()
            for p in msg.points:
                for arr in (p.transforms, p.velocities, p.accelerations):
                    arr.reverse()
        if k == 3:
            msg.points[0].accelerations = []
        if k == 5:
            msg.header.frame_id = 'base_link_longer_frame'
        out.append(msg)
    return out


def _reference(data: bytes, max_points: int):
    """rclpy's deserialization, then the checks on the message objects."""
    try:
        msg = deserialize_message(data, MultiDOFJointTrajectory)
    except Exception:  # noqa: BLE001 - rclpy raises plain exceptions on bad CDR
        return ('undecodable',)
    try:
        state, mode, lo, up = mh.setpoint_state(msg, 'base_link', H, max_points)
    except StateError as err:
        return ('rejected', str(err))
    return ('ok', msg.header.stamp.sec, msg.header.stamp.nanosec, mode, lo, up,
            [_bits(getattr(state, f)) for f in state.FIELDS],
            [(p.time_from_start.sec, p.time_from_start.nanosec) for p in msg.points]
            if len(msg.points) > 1 else None)


def _codec(codec: sc.SetpointCodec, data: bytes):
    try:
        sp = codec.decode(data, H)
    except StateError as err:
        return ('rejected', str(err), err.field)
    if sp.state is None:
        fields = [_bits([v]) for v in sp.sample]
        times = None
    else:
        fields = [_bits(getattr(sp.state, f)) for f in sp.state.FIELDS]
        times = sp.times
    return ('ok', sp.stamp.sec, sp.stamp.nanosec, sp.mode, sp.lo, sp.up, fields, times)


def _mutate(rng, data: bytes) -> bytes:
    b = bytearray(data)
    kind = rng.random()
    if kind < 0.45:  # one to three random bytes
        for _ in range(int(rng.integers(1, 4))):
            b[int(rng.integers(len(b)))] = int(rng.integers(256))
    elif kind < 0.7:  # a 4-byte word (lengths, counts) set to a small or huge number
        pos = 4 + 4 * int(rng.integers((len(b) - 4) // 4))
        value = int(rng.choice([0, 1, 2, 3, 9, 10, 11, 15, 16, 100, 2 ** 31, 2 ** 32 - 1]))
        b[pos:pos + 4] = struct.pack('<I', value)
    elif kind < 0.8:  # truncated
        b = b[:int(rng.integers(len(b)))]
    elif kind < 0.87:  # bytes appended (rclpy ignores them)
        b += bytes(rng.integers(0, 256, int(rng.integers(1, 9))).tolist())
    elif kind < 0.94:  # a byte deleted or inserted
        i = int(rng.integers(len(b)))
        if rng.random() < 0.5:
            del b[i]
        else:
            b.insert(i, int(rng.integers(256)))
    else:  # the encapsulation kind
        b[1] = int(rng.integers(12))
    return bytes(b)


def test_mutated_bytes_agree_with_rclpy():
    """Seeded byte mutations of valid setpoints: the codec and "rclpy deserializes, then the
    checks" agree on accept / reject; on accept every value is the same bits, on a rejection
    by the checks the error is the same; bytes rclpy cannot read the codec refuses too. The
    batch decoder answers the same for every message."""
    rng = np.random.default_rng(SEED)
    bases = [serialize_message(m) for m in _base_messages()]
    codec = sc.SetpointCodec('base_link', 1000)
    kinds: dict = {}
    blobs, answers = [], []
    for k in range(N_MUTATIONS):
        data = _mutate(rng, bases[k % len(bases)]) if k >= len(bases) else bases[k]
        ref = _reference(data, 1000)
        got = _codec(codec, data)
        kinds[ref[0]] = kinds.get(ref[0], 0) + 1
        if ref[0] == 'undecodable':
            assert got[0] == 'rejected' and got[2] in ('setpoint', 'points'), (data.hex(), got)
        elif ref[0] == 'rejected':
            assert got[:2] == ref, data.hex()
        else:
            assert got == ref, data.hex()
        blobs.append(data)
        answers.append(got)
    assert min(kinds.values()) > 200, kinds  # every outcome is well represented
    # the batch path: same accept / reject, same errors, same values (point 0)
    offs = np.cumsum([0] + [len(b) for b in blobs[:-1]])
    dec, rejected = sc.decode_batch(b''.join(blobs), offs, [len(b) for b in blobs], H,
                                    'base_link', 1000)
    errors = dict(rejected)
    ok = set(dec.position.tolist())
    assert ok.isdisjoint(errors) and len(ok) + len(errors) == len(blobs)
    for j, got in enumerate(answers):
        if got[0] == 'rejected':
            assert j in errors and str(errors[j]) == got[1], (j, errors.get(j), got)
        else:
            assert j in ok, (j, errors.get(j))
    for r, j in enumerate(dec.position.tolist()):
        got = answers[j]
        assert dec.stamp_ns[r] == got[1] * 1_000_000_000 + got[2]
        for f, want in zip(dec.state.FIELDS, got[6]):
            row = getattr(dec.state, f)[r]
            if len(want) == row.nbytes:
                assert _bits(row) == want, f
            else:  # several points: the batch keeps point 0
                assert _bits(row) == want[:row.nbytes], f


def test_missing_nul_is_read_as_rclpy_reads_it():
    msg = _base_messages()[0]
    data = bytearray(serialize_message(msg))
    n = struct.unpack_from('<I', data, 12)[0]
    data[16 + n - 1] = ord('X')  # 'base_link' + 'X' instead of its NUL
    ref = deserialize_message(bytes(data), MultiDOFJointTrajectory)
    assert ref.header.frame_id == 'base_linkX'
    with pytest.raises(StateError) as info:
        sc.SetpointCodec('base_link', 10).decode(bytes(data), H)
    assert info.value.field == 'header.frame_id' and info.value.value == 'base_linkX'
    sp = sc.SetpointCodec('base_linkX', 10).decode(bytes(data), H)
    assert sp.sample == mh.setpoint_sample(ref, 'base_linkX', H)[0]


@pytest.mark.parametrize('n', [3, 100_000])
def test_max_points_is_checked_before_the_points(n):
    """A setpoint over max_points is refused from its CDR length of points: a 100,000-point
    message is refused in about the time of a 1-point one."""
    state = scenario_state('general', np.linspace(0.0, 3.0, 3), H)
    msg = mh.setpoint_message(mh.state_points(state, H), 'base_link')
    data = serialize_message(msg)
    if n > 3:  # only the count: the bytes for 100,000 points are not there
        pos = data.index(struct.pack('<I', 3), 40)
        data = data[:pos] + struct.pack('<I', n) + data[pos + 4:]
    codec = sc.SetpointCodec('base_link', 2)
    with pytest.raises(StateError) as info:
        codec.decode(data, H)
    assert info.value.field == 'points' and info.value.value == n
    assert f'{n} points' in info.value.reason and 'max_points = 2' in info.value.reason
    dec, rej = sc.decode_batch(data, [0], [len(data)], H, 'base_link', 2)
    assert len(dec) == 0 and str(rej[0][1]) == str(info.value)
    codec.max_points = 3
    if n == 3:
        assert codec.decode(data, H).state is not None


@seed(20240401)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(FLOATS, min_size=38, max_size=38), st.booleans(), st.booleans(),
       st.text(alphabet='abc_/é', min_size=0, max_size=12))
def test_derived_layout_reads_rclpy_bits(vals, swap, motion, frame):
    """The layout derived from the .msg files puts every leaf where rclpy reads it."""
    names = ['upper_platform', 'lower_platform'] if swap else ['lower_platform',
                                                               'upper_platform']
    msg = mh.setpoint_message([mh.setpoint_point(*([(0.0,) * 3] * 3 + [(0.0,) * 4]
                                                   + [(0.0,) * 3] * 2), 0.0, dynamic=motion)],
                              frame, Time(sec=-5, nanosec=999_999_999))
    msg.joint_names = names
    it = iter(vals)
    p = msg.points[0]
    for t in p.transforms:
        for v in (t.translation, t.rotation):
            for c in ('x', 'y', 'z', 'w') if v is t.rotation else ('x', 'y', 'z'):
                setattr(v, c, next(it))
    for arr in (p.velocities, p.accelerations):
        for tw in arr:
            for v in (tw.linear, tw.angular):
                for c in 'xyz':
                    setattr(v, c, next(it))
    data = serialize_message(msg)
    lay = cdr.walk(data, sc.setpoint_spec())
    ref = deserialize_message(data, MultiDOFJointTrajectory)
    assert lay.end == len(data)
    assert lay.strings[('header', 'frame_id')] == frame == ref.header.frame_id
    rows = np.frombuffer(data, dtype=np.uint8).reshape(1, -1)
    assert cdr.stamp_ns(rows, lay)[0] == -5 * 10 ** 9 + 999_999_999
    tr, vel, acc = sc._leaf_paths(0, 2, len(p.velocities), len(p.accelerations))
    want = [x for t in ref.points[0].transforms for x in (
        t.translation.x, t.translation.y, t.translation.z, t.rotation.x, t.rotation.y,
        t.rotation.z, t.rotation.w)]
    assert _bits(cdr.gather(rows, lay, tr)[0]) == _bits(want)
    want = [x for arr in (ref.points[0].velocities, ref.points[0].accelerations) for tw in arr
            for x in (tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y,
                      tw.angular.z)]
    assert _bits(cdr.gather(rows, lay, vel + acc)[0]) == _bits(want)


def test_specs_come_from_the_definitions():
    spec = dict(cdr.spec('geometry_msgs/msg/WrenchStamped'))
    assert [n for n, _ in spec['header']] == ['stamp', 'frame_id']
    assert dict(spec['wrench'])['torque'] == (('x', 'f8'), ('y', 'f8'), ('z', 'f8'))
    js = dict(cdr.spec('sensor_msgs/msg/JointState'))
    assert js['name'] == ('seq', 'string', None) and js['effort'] == ('seq', 'f8', None)


def _padding(lay: cdr.Layout) -> np.ndarray:
    """Byte positions that are CDR padding (neither fixed nor a leaf) or encapsulation
    options."""
    used = np.zeros(lay.size, dtype=bool)
    used[lay.fixed] = True
    for off, kind in lay.leaves.values():
        used[off:off + cdr.SIZES[kind]] = True
    used[2:4] = True
    return np.flatnonzero(~used)


def _same_as_rclpy(ours: bytes, msg) -> None:
    """Byte for byte what rclpy serializes (padding: zero in ours, as found in rclpy's; for
    some types rclpy's buffer goes on for a few bytes after the message, which nothing
    reads)."""
    ref = serialize_message(msg)
    assert cdr.walk(ref, cdr.spec(_type_name(msg))).end == len(ours) <= len(ref)
    ref = ref[:len(ours)]
    lay = cdr.walk(ours, cdr.spec(_type_name(msg)))
    pad = _padding(lay)
    keep = np.setdiff1d(np.arange(len(ours)), pad)
    a, b = np.frombuffer(ours, dtype=np.uint8), np.frombuffer(ref, dtype=np.uint8)
    assert np.array_equal(a[keep], b[keep])
    assert not a[pad].any() and ours[2:4] == b'\x00\x00'


def _type_name(msg) -> str:
    mod = type(msg).__module__.split('.')[0]
    return f'{mod}/msg/{type(msg).__name__}'


@seed(20240502)
@settings(max_examples=40, deadline=None)
@given(st.lists(FLOATS, min_size=25, max_size=25), st.integers(-2 ** 31, 2 ** 31 - 1),
       st.integers(0, 10 ** 9 - 1), st.sampled_from(['base_link', '', 'a', 'odom_frame_7']),
       st.integers(1, 4))
def test_output_encoder_equals_rclpy(vals, sec, nanosec, frame, n_points):
    enc = OutputEncoder(frame)
    res = inverse_dynamics_one(MODEL, (0.0, 0.0, 0.8), (0.0,) * 3, (0.0,) * 3,
                               (0.0, 0.0, 0.0, 1.0), (0.0,) * 3, (0.0,) * 3)
    res = res._replace(force=tuple(vals[0:6]), power=tuple(vals[6:12]),
                       displacement=tuple(vals[12:18]), velocity=tuple(vals[18:24]),
                       lock_torque=vals[24])
    _same_as_rclpy(enc.array(res.force), Float64MultiArray(data=list(res.force)))
    js = JointState(name=list(mh.ACTUATOR_NAMES), position=list(res.displacement),
                    velocity=list(res.velocity), effort=list(res.force))
    js.header.frame_id = frame
    js.header.stamp = Time(sec=sec, nanosec=nanosec)
    _same_as_rclpy(enc.joint_state(sec, nanosec, res), js)
    w = WrenchStamped()
    w.header.frame_id = frame
    w.header.stamp = Time(sec=sec, nanosec=nanosec)
    w.wrench.torque.z = res.lock_torque
    _same_as_rclpy(enc.lock_torque(sec, nanosec, res.lock_torque), w)
    # batch rows: the same bytes as one at a time
    n = 3
    stamp = np.full(n, sec * 10 ** 9 + nanosec, dtype=np.int64)
    six = np.array([res.force] * n)
    assert enc.arrays(six)[1].tobytes() == enc.array(res.force)
    assert enc.joint_states(stamp, np.array([res.displacement] * n),
                            np.array([res.velocity] * n), six)[2].tobytes() == \
        enc.joint_state(sec, nanosec, res)
    assert enc.lock_torques(stamp, np.full(n, res.lock_torque))[0].tobytes() == \
        enc.lock_torque(sec, nanosec, res.lock_torque)
    # a trajectory of n_points
    state = scenario_state('general', np.linspace(0.0, 3.0, n_points), MODEL.h)
    batch = inverse_dynamics(MODEL, state)
    times = [(k, 1000 * k) for k in range(n_points)]
    traj = JointTrajectory(joint_names=list(mh.ACTUATOR_NAMES))
    traj.header.frame_id = frame
    traj.header.stamp = Time(sec=sec, nanosec=nanosec)
    from trajectory_msgs.msg import JointTrajectoryPoint
    for k in range(n_points):
        traj.points.append(JointTrajectoryPoint(
            positions=batch.displacement[k].tolist(), velocities=batch.velocity[k].tolist(),
            effort=batch.force[k].tolist(), time_from_start=Duration(sec=k, nanosec=1000 * k)))
    _same_as_rclpy(enc.trajectory(sec, nanosec, batch, times), traj)


def test_codec_does_not_import_rclpy():
    code = ('import sys, numpy as np; from hybrid_robot_dynamics.codec import setpoint, encoder; '
            'from hybrid_robot_dynamics import default_model, scenario_state; '
            'm = default_model(); s = scenario_state("general", np.linspace(0, 3, 4), m.h); '
            'rows = setpoint.encode_setpoints(np.arange(4), s, m.h, "base_link"); '
            'c = setpoint.SetpointCodec("base_link", 10); '
            '[c.decode(r.tobytes(), m.h) for r in rows]; '
            'setpoint.decode_batch(rows.tobytes(), np.arange(4) * rows.shape[1], '
            '[rows.shape[1]] * 4, m.h, "base_link", 10); '
            'e = encoder.OutputEncoder("base_link"); e.array((1.0,) * 6); '
            'print(sorted(k for k in sys.modules if k.split(".")[0] == "rclpy"))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == '[]', out.stdout


def test_setpoint_encoder_round_trip():
    state = scenario_state('general', np.linspace(0.0, 3.0, 50), H)
    stamps = np.arange(50, dtype=np.int64) * 10_000_000 + 7
    rows = sc.encode_setpoints(stamps, state, H, 'base_link')
    offs = np.arange(50) * rows.shape[1]
    dec, rej = sc.decode_batch(rows.tobytes(), offs, [rows.shape[1]] * 50, H, 'base_link', 1)
    assert rej == [] and dec.stamp_ns.tolist() == stamps.tolist()
    for f in state.FIELDS:
        assert _bits(getattr(dec.state, f)) == _bits(getattr(state, f)), f
    m = deserialize_message(rows[7].tobytes(), MultiDOFJointTrajectory)
    assert m.joint_names == ['lower_platform', 'upper_platform']
    assert m.points[0].transforms[1].translation.z == state.position[7][2] + H
    assert math.isclose(m.points[0].transforms[1].rotation.w, state.quaternion[7][3])


def test_layers_import_one_way():
    """The codec imports no rclpy; the bag layer never imports the ROS layer."""
    import pathlib
    import re
    pkg = pathlib.Path(__file__).resolve().parents[1] / 'hybrid_robot_dynamics'
    for f in sorted((pkg / 'codec').glob('*.py')):
        assert not re.search(r'^\s*(import|from)\s+rclpy', f.read_text(), re.M), f
    for f in sorted((pkg / 'bag').glob('*.py')):
        text = f.read_text()
        assert not re.search(r'^\s*from\s+(\.\.ros|hybrid_robot_dynamics\.ros)\b', text, re.M), f
        assert not re.search(r'^\s*import\s+hybrid_robot_dynamics\.ros\b', text, re.M), f


def test_a_rejected_setpoint_keeps_no_bytes_alive():
    """The error the node stores (detached) holds no reference to the message bytes; the
    raw error, with its traceback, would."""
    from hybrid_robot_dynamics.ros.node import _detached
    msg = _base_messages()[0]
    data = bytearray(serialize_message(msg))
    data[12:16] = struct.pack('<I', 2 ** 31)  # frame id length beyond the message
    blob = bytes(data)
    before = sys.getrefcount(blob)
    import gc
    for detach in (True, False):
        try:
            sc.SetpointCodec('base_link', 10).decode(blob, H)
        except StateError as err:
            kept = _detached(err) if detach else err
        gc.collect()
        assert kept.field == 'setpoint'
        held = sys.getrefcount(blob) - before
        assert (held == 0) if detach else (held > 0), (detach, held)
        del kept
        gc.collect()


def test_nested_sequence_longer_than_the_bytes_left_is_read_as_rclpy_reads_it():
    """rclpy's generated code stops a nested message whose sequence length exceeds the bytes
    left (its fields keep their defaults) and carries on: a 2-point setpoint whose second
    point claims 2**30 transforms deserializes, with that point empty."""
    state = scenario_state('general', np.linspace(0.0, 3.0, 2), H)
    msg = mh.setpoint_message(mh.state_points(state, H, times=[0.0, 1.5]), 'base_link')
    data = bytearray(serialize_message(msg))
    lay = cdr.walk(bytes(data), sc.setpoint_spec())
    at = lay.leaves[('points', 1, 'transforms', 0, 'translation', 'x')][0]
    pos = max(q for q in range(at - 8, at) if struct.unpack_from('<I', data, q)[0] == 2)
    data[pos:pos + 4] = struct.pack('<I', 2 ** 30)
    ref = deserialize_message(bytes(data), MultiDOFJointTrajectory)
    assert len(ref.points) == 2 and len(ref.points[1].transforms) == 0
    assert ref.points[1].time_from_start.sec == 0
    lay = cdr.walk(bytes(data), sc.setpoint_spec())
    assert lay.counts[('points', 1, 'transforms')] == 0
    assert lay.counts[('points', 1, 'velocities')] == 0
    with pytest.raises(StateError) as info:
        sc.SetpointCodec('base_link', 10).decode(bytes(data), H)
    assert info.value.field == 'points[1].transforms' and info.value.value == 0
