"""Bags as ``ros2 bag record -s mcap`` writes them, read back by independent readers."""

import os
import re
import shutil

import numpy as np
import yaml
from bag_helpers import general_setpoints, run_cli, write_setpoint_bag
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray, String

from hybrid_robot_dynamics import msgtypes as msgdefs
from codec_helpers import setpoint
from hybrid_robot_dynamics.bag.reader import BagReader
from hybrid_robot_dynamics.bag.writer import BagWriter
from trajectory_msgs.msg import MultiDOFJointTrajectory

QOS_KEYS = {'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
            'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions'}


def _bag(tmp_path, n=250):
    stamps, state = general_setpoints(n)
    return write_setpoint_bag(tmp_path / 'my_bag', stamps, state, chunk_size=30000), stamps


def test_layout_and_metadata_version_9(tmp_path):
    bag, stamps = _bag(tmp_path)
    assert sorted(os.listdir(bag)) == ['metadata.yaml', 'my_bag_0.mcap']
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['my_bag_0.mcap']
    assert info['message_count'] == 250
    assert info['starting_time']['nanoseconds_since_epoch'] == stamps[0] + 1_000_000
    assert info['duration']['nanoseconds'] == stamps[-1] - stamps[0]
    (topic,) = info['topics_with_message_count']
    tm = topic['topic_metadata']
    assert topic['message_count'] == 250
    assert (tm['name'], tm['type'], tm['serialization_format']) == (
        '/setpoint', setpoint.SETPOINT_TYPE, 'cdr')
    assert re.fullmatch(r'RIHS01_[0-9a-f]{64}', tm['type_description_hash'])
    (qos,) = tm['offered_qos_profiles']
    assert set(qos) == QOS_KEYS and qos['reliability'] == 'reliable'
    (f,) = info['files']
    assert f['path'] == 'my_bag_0.mcap' and f['message_count'] == 250
    assert info['ros_distro'] == 'jazzy'


def test_mcap_profile_schemas_summary(tmp_path):
    bag, _ = _bag(tmp_path)
    with open(bag / 'my_bag_0.mcap', 'rb') as fh:
        r = make_reader(fh)
        assert r.get_header().profile == 'ros2'
        s = r.get_summary()
        assert s.statistics.message_count == 250 and s.statistics.channel_message_counts == {
            1: 250}
        assert len(s.chunk_indexes) == s.statistics.chunk_count > 1
        assert all(ci.message_index_length > 0 and ci.compression == 'zstd'
                   for ci in s.chunk_indexes)
        (schema,) = s.schemas.values()
        (channel,) = s.channels.values()
        assert schema.encoding == 'ros2msg' and schema.name == setpoint.SETPOINT_TYPE
        assert channel.message_encoding == 'cdr' and channel.topic == '/setpoint'
        assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
        assert yaml.safe_load(channel.metadata['offered_qos_profiles'])[0]['depth'] == 10
        text = schema.data.decode()
        assert text.startswith(msgdefs.interface_file(setpoint.SETPOINT_TYPE).read_text())
        deps = re.findall(r'\n={80}\nMSG: (\S+)\n', text)
        assert deps == ['std_msgs/Header', 'builtin_interfaces/Time',
                        'trajectory_msgs/MultiDOFJointTrajectoryPoint',
                        'builtin_interfaces/Duration', 'geometry_msgs/Transform',
                        'geometry_msgs/Quaternion', 'geometry_msgs/Vector3',
                        'geometry_msgs/Twist']
        assert 'rosbag2' in {m.name for m in r.iter_metadata()}
        times = [m.log_time for _, _, m in r.iter_messages(log_time_order=True)]
        assert times == sorted(times) and len(times) == 250


def test_independent_readers_decode_equal_messages(tmp_path):
    """mcap-ros2-support and rosbags decode what this package writes to the same
    messages rclpy does."""
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    bag, stamps = _bag(tmp_path, 60)
    w = BagWriter(tmp_path / 'mixed')
    ta = w.add_topic('/actuator_forces', 'std_msgs/msg/Float64MultiArray')
    ts = w.add_topic('/chatter', 'std_msgs/msg/String')
    arrays = [Float64MultiArray(data=[float(i), -1.5 * i, 2.0, 3.0, 4.0, 1e-300])
              for i in range(20)]
    for i, m in enumerate(arrays):
        w.write(ta, 10 + i, serialize_message(m))
        w.write(ts, 10 + i, serialize_message(String(data=f'msg {i} ü')))
    w.close()
    with BagReader(bag) as r:
        ours = [deserialize_message(d, MultiDOFJointTrajectory)
                for _, _, _, d in r.iter_messages()]
    dec = [m.ros_msg for m in read_ros2_messages(str(bag / 'my_bag_0.mcap'))]
    assert len(dec) == len(ours) == 60
    for a, b in zip(dec, ours):
        assert a.header.stamp.sec == b.header.stamp.sec
        assert a.header.stamp.nanosec == b.header.stamp.nanosec
        assert a.header.frame_id == b.header.frame_id and list(a.joint_names) == b.joint_names
        for ta_, tb in zip(a.points[0].transforms, b.points[0].transforms):
            assert (ta_.rotation.w, ta_.translation.z) == (tb.rotation.w, tb.translation.z)
        for va, vb in zip(a.points[0].accelerations, b.points[0].accelerations):
            assert (va.angular.x, va.linear.y) == (vb.angular.x, vb.linear.y)
    with AnyReader([tmp_path / 'mixed']) as ar:
        got = {c.topic: [] for c in ar.connections}
        assert {c.topic: c.msgcount for c in ar.connections} == {'/actuator_forces': 20,
                                                                 '/chatter': 20}
        for conn, _, raw in ar.messages():
            got[conn.topic].append(ar.deserialize(raw, conn.msgtype))
    assert [list(m.data) for m in got['/actuator_forces']] == [list(m.data) for m in arrays]
    assert [m.data for m in got['/chatter']] == [f'msg {i} ü' for i in range(20)]
    with AnyReader([bag]) as ar:
        msgs = [ar.deserialize(raw, c.msgtype) for c, _, raw in ar.messages()]
    assert [m.header.stamp.nanosec for m in msgs] == [o.header.stamp.nanosec for o in ours]


def test_flushed_chunks_survive_a_crash(tmp_path):
    """What a killed recorder leaves (chunks flushed, no summary, metadata.yaml of the
    last flush) reads back: every flushed message, and info says it was not finalised."""
    w = BagWriter(tmp_path / 'crash')
    t = w.add_topic('/chatter', 'std_msgs/msg/String')
    for i in range(30):
        w.write(t, 1000 + i, serialize_message(String(data=str(i))))
    assert w.flush()
    for i in range(30, 45):
        w.write(t, 1000 + i, serialize_message(String(data=str(i))))
    w.flush()
    w.write(t, 2000, serialize_message(String(data='lost')))   # pending, never written
    shutil.copytree(tmp_path / 'crash', tmp_path / 'snapshot')
    w.close()
    snap = tmp_path / 'snapshot'
    os.rename(snap / 'crash_0.mcap', snap / 'snapshot_0.mcap')
    meta = (snap / 'metadata.yaml').read_text().replace('crash_0', 'snapshot_0')
    (snap / 'metadata.yaml').write_text(meta)
    with BagReader(snap) as r:
        assert not r.finalised
        assert [deserialize_message(d, String).data for _, _, _, d in r.iter_messages()] == [
            str(i) for i in range(45)]
    assert yaml.safe_load(meta)['rosbag2_bagfile_information']['message_count'] == 45
    p = run_cli('info', snap)
    assert p.returncode == 0 and 'Count: 45' in p.stdout and 'not finalised' in p.stderr
    # without metadata.yaml too (the recorder died before its first flush wrote it)
    os.remove(snap / 'metadata.yaml')
    with BagReader(snap) as r:
        assert r.topic('/chatter').message_count == 45
    # the mcap library reads every message in its linear (non-seeking) mode, then reports
    # the missing end of the file
    from mcap.exceptions import EndOfFile
    from mcap.records import Message
    from mcap.stream_reader import StreamReader
    n = 0
    with open(snap / 'snapshot_0.mcap', 'rb') as fh:
        try:
            for rec in StreamReader(fh).records:
                n += isinstance(rec, Message)
        except EndOfFile:
            pass
    assert n == 45


def test_info_verb(tmp_path):
    bag, _ = _bag(tmp_path, 30)
    p = run_cli('info', bag)
    assert p.returncode == 0, p.stderr
    out = p.stdout
    for needle in ('Files:             my_bag_0.mcap', 'Storage id:        mcap',
                   'Messages:          30', 'Duration:          0.290000000s',
                   'Topic: /setpoint | Type: trajectory_msgs/msg/MultiDOFJointTrajectory | '
                   'Count: 30 | Serialization Format: cdr'):
        assert needle in out, (needle, out)


def test_batch_reader_equals_mcap_library(tmp_path):
    bag, _ = _bag(tmp_path, 200)
    with BagReader(bag) as r:
        ours = [(lt, pt, bytes(d)) for _, lt, pt, d in r.iter_messages()]
    with open(bag / 'my_bag_0.mcap', 'rb') as fh:
        theirs = [(m.log_time, m.publish_time, m.data)
                  for _, _, m in make_reader(fh).iter_messages(log_time_order=True)]
    assert ours == theirs
    assert np.all(np.diff([o[0] for o in ours]) > 0)
