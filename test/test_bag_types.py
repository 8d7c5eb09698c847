"""One topic name recorded with two types: ``/setpoint`` as MultiDOFJointTrajectory (301
messages) and as std_msgs/msg/String (101 messages), on two MCAP channels. The channels stay
apart by type: ``info`` lists both, as rosbag2 lists channels; ``process`` decodes only the
setpoint type and says what it left; ``play`` refuses to publish two types on one topic."""

from __future__ import annotations

import struct

import pytest
from bag_helpers import (assert_one_line_error, general_setpoints, reference_outputs,
                         run_cli)
from helpers import assert_close
from mcap.writer import IndexType, Writer

from codec_helpers import setpoint
from hybrid_robot_dynamics import msgtypes
from hybrid_robot_dynamics.bag import layout
from hybrid_robot_dynamics.bag.errors import TopicError
from hybrid_robot_dynamics.bag.reader import BagReader
from hybrid_robot_dynamics.bag.writer import BagWriter
from hybrid_robot_dynamics.model import default_model

STRING = 'std_msgs/msg/String'
N_SP, N_STR = 301, 101


def _string(i: int) -> bytes:
    text = f'not a setpoint {i}'.encode() + b'\x00'
    return b'\x00\x01\x00\x00' + struct.pack('<I', len(text)) + text


def _two_type_file(path):
    """The library's writer: the setpoint channel first, the String channel second; the
    String messages interleave with the setpoints in time."""
    stamps, state = general_setpoints(N_SP)
    rows = setpoint.encode_setpoints(stamps, state, default_model().h)
    with open(path, 'wb') as fh:
        w = Writer(fh, chunk_size=20000, index_types=IndexType.ALL)
        w.start(profile='ros2', library='test')
        s1 = w.register_schema(setpoint.SETPOINT_TYPE, 'ros2msg',
                               msgtypes.message_definition(setpoint.SETPOINT_TYPE).encode())
        s2 = w.register_schema(STRING, 'ros2msg', b'string data')
        c1 = w.register_channel('/setpoint', 'cdr', s1)
        c2 = w.register_channel('/setpoint', 'cdr', s2)
        seq = 0
        for i in range(N_SP):
            t = int(stamps[i]) + 1_000_000
            w.add_message(c1, t, rows[i].tobytes(), t, seq)
            seq += 1
            if i < N_STR:
                w.add_message(c2, t + 500_000, _string(i), t + 500_000, seq)
                seq += 1
        w.finish()
    return path, state


@pytest.fixture(scope='module')
def two_types(tmp_path_factory):
    d = tmp_path_factory.mktemp('types')
    f, state = _two_type_file(d / 'two_types.mcap')
    return f, state


def test_reader_keeps_the_channels_apart_by_type(two_types):
    f, _ = two_types
    with BagReader(f) as r:
        got = [(t.name, t.type, t.message_count) for t in r.topics]
        assert got == [('/setpoint', setpoint.SETPOINT_TYPE, N_SP), ('/setpoint', STRING, N_STR)]
        with pytest.raises(TopicError, match='2 types'):
            r.topic('/setpoint')
        sp = r.topic('/setpoint', setpoint.SETPOINT_TYPE)
        assert sp.message_count == N_SP
        data = [d for _, a in r.iter_chunks([sp]) for d in (a.data(i) for i in range(len(a)))]
        assert len(data) == N_SP and not any(b'not a setpoint' in d for d in data)


def test_info_lists_one_line_per_type(two_types):
    f, _ = two_types
    p = run_cli('info', f, env={'TZ': 'UTC'})
    assert p.returncode == 0, p.stderr
    lines = [ln.split(': ', 1)[1] if ln.startswith('Topic information') else ln.strip()
             for ln in p.stdout.splitlines() if 'Topic: ' in ln]
    assert sorted(lines) == sorted([
        f'Topic: /setpoint | Type: {setpoint.SETPOINT_TYPE} | Count: {N_SP} | '
        'Serialization Format: cdr',
        f'Topic: /setpoint | Type: {STRING} | Count: {N_STR} | Serialization Format: cdr'])
    assert f'Messages:          {N_SP + N_STR}\n' in p.stdout


def test_process_decodes_only_the_setpoint_type(two_types, tmp_path):
    f, state = two_types
    p = run_cli('process', f, '-o', tmp_path / 'out', '--csv', tmp_path / 'o.csv')
    assert p.returncode == 0, p.stderr
    assert f'processed {N_SP} of {N_SP} setpoints on /setpoint' in p.stdout, p.stdout
    assert 'rejected' not in p.stdout + p.stderr, p.stderr
    assert f'{N_STR} message(s) of type {STRING}' in p.stderr, p.stderr
    from hybrid_robot_dynamics.report import read_csv
    _, rows = read_csv(str(tmp_path / 'o.csv'))
    ref = reference_outputs(state)
    assert len(rows) == N_SP
    assert_close(rows[:, 13:19], ref['force'], atol=1e-9, what='forces of the setpoint type')


def test_play_refuses_two_types_on_one_topic(two_types):
    f, _ = two_types
    p = run_cli('play', f, '--wait-for-subscribers', '0')
    assert_one_line_error(p, '/setpoint', setpoint.SETPOINT_TYPE, STRING, f'{N_SP}',
                          f'{N_STR}')


def test_writer_gives_each_type_its_own_channel(tmp_path):
    w = BagWriter(tmp_path / 'w')
    a = w.add_topic('/x', STRING)
    b = w.add_topic('/x', 'std_msgs/msg/Float64MultiArray')
    assert a.channel_id != b.channel_id and w.add_topic('/x', STRING) is a
    for i in range(3):
        w.write(a, 10 + i, _string(i))
    w.write(b, 20, b'\x00\x01\x00\x00' + struct.pack('<I', 0) + struct.pack('<I', 0)
            + struct.pack('<I', 0))
    w.close()
    meta = layout.read_metadata(tmp_path / 'w')
    assert [(t.name, t.type, t.message_count) for t in meta.topics] == [
        ('/x', STRING, 3), ('/x', 'std_msgs/msg/Float64MultiArray', 1)]
    with BagReader(tmp_path / 'w') as r:
        assert [(t.type, t.message_count) for t in r.topics] == [
            (STRING, 3), ('std_msgs/msg/Float64MultiArray', 1)]
