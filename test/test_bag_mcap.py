"""MCAP files of every shape the format allows, odd and damaged ones, read by the bag reader and
``info`` and compared with what was written (and with the ``mcap`` library's own reading).

The files are made with the ``mcap`` library's writer (every option combination of a
conformance-style set: chunked or not, summary or not, statistics, indexes, compression none /
zstd / lz4), by hand from the library's record types (unknown records, service events, wrong
statistics), and by cutting or flipping bytes of real files.
"""

import itertools
import os
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import assert_one_line_error, general_setpoints, run_cli, write_setpoint_bag
from mcap.data_stream import RecordBuilder
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import (Channel, Chunk, DataEnd, Footer, Header, Message, Schema)
from mcap.exceptions import EndOfFile
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import MCAP0_MAGIC, CompressionType, IndexType, Writer

from hybrid_robot_dynamics.bag import info as info_mod
from hybrid_robot_dynamics.bag.errors import BagFormatError
from hybrid_robot_dynamics.bag.reader import BagReader, McapFile

UTC = {'TZ': 'UTC'}


def _messages(n=40, topics=('/a', '/b'), t0=1_000_000_000, step=1_000_000, seed=0):
    """(topic, log_time, publish_time, data) in log-time order, with varied sizes."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        topic = topics[i % len(topics)]
        data = bytes(rng.integers(0, 256, size=int(rng.integers(4, 60)), dtype=np.uint8))
        out.append((topic, t0 + i * step, t0 + i * step - 7, data))
    return out


def _write_library(path, msgs, *, chunked=True, summary=True, statistics=True, indexes=True,
                   compression=CompressionType.ZSTD, chunk_size=300, data_crc=False,
                   type_names=None, repeat_schemas=None, repeat_channels=None):
    with open(path, 'wb') as fh:
        w = Writer(fh, chunk_size=chunk_size, compression=compression,
                   index_types=IndexType.ALL if indexes else IndexType.NONE,
                   repeat_channels=summary if repeat_channels is None else repeat_channels,
                   repeat_schemas=summary if repeat_schemas is None else repeat_schemas,
                   use_chunking=chunked,
                   use_statistics=statistics and summary, use_summary_offsets=summary,
                   enable_data_crcs=data_crc)
        w.start(profile='ros2', library='test')
        ids = {}
        for topic in dict.fromkeys(t for t, _, _, _ in msgs):
            tname = (type_names or {}).get(topic, 'std_msgs/msg/String')
            sid = w.register_schema(tname, 'ros2msg', b'string data')
            ids[topic] = w.register_channel(topic, 'cdr', sid)
        for seq, (topic, lt, pt, data) in enumerate(msgs):
            w.add_message(ids[topic], lt, data, pt, seq)
        w.finish()
    return Path(path)


def _ours(path, topics=None):
    with BagReader(path) as r:
        return [(t, lt, pt, bytes(d)) for t, lt, pt, d in r.iter_messages(topics)], r


def _counts(msgs):
    out = {}
    for t, _, _, _ in msgs:
        out[t] = out.get(t, 0) + 1
    return out


VARIANTS = [v for v in itertools.product(
    (True, False), (True, False), (True, False), (True, False),
    (CompressionType.NONE, CompressionType.ZSTD, CompressionType.LZ4))
    if v[0] or v[4] == CompressionType.NONE]


@pytest.mark.parametrize('chunked,summary,statistics,indexes,compression', VARIANTS)
def test_every_writer_option_reads_back(tmp_path, chunked, summary, statistics, indexes,
                                        compression):
    msgs = _messages(60)
    f = _write_library(tmp_path / 'x.mcap', msgs, chunked=chunked, summary=summary,
                       statistics=statistics, indexes=indexes, compression=compression)
    got, r = _ours(f)
    assert got == msgs
    assert {t.name: t.message_count for t in r.topics} == _counts(msgs)
    assert {t.type for t in r.topics} == {'std_msgs/msg/String'}
    assert r.warnings == [] and r.finalised
    assert r.time_range() == (msgs[0][1], msgs[-1][1])
    with open(f, 'rb') as fh:
        lib = [(c.topic, m.log_time, m.publish_time, m.data)
               for _, c, m in NonSeekingReader(fh).iter_messages(log_time_order=True)]
    assert lib == got
    assert [(t, lt, pt, d) for t, lt, pt, d in got if t == '/b'] == _ours(f, ['/b'])[0]


def test_info_when_channels_and_schemas_are_only_inside_chunks(tmp_path):
    msgs = _messages(50)
    f = _write_library(tmp_path / 'inner.mcap', msgs, summary=False)
    with open(f, 'rb') as fh:
        summary = make_reader(fh).get_summary()
        assert summary.chunk_indexes and not summary.channels and not summary.schemas
    p = run_cli('info', f, env=UTC)
    assert p.returncode == 0 and p.stderr == '', p.stderr
    assert 'Messages:          50' in p.stdout
    assert ('Topic: /a | Type: std_msgs/msg/String | Count: 25 | Serialization Format: cdr'
            in p.stdout)
    assert 'Topic: /b | Type: std_msgs/msg/String | Count: 25' in p.stdout


@pytest.mark.parametrize('channels,schemas', [(True, False), (False, True)])
def test_info_when_the_summary_repeats_only_channels_or_only_schemas(tmp_path, channels,
                                                                     schemas):
    msgs = _messages(30)
    f = _write_library(tmp_path / 'half.mcap', msgs, repeat_channels=channels,
                       repeat_schemas=schemas)
    got, r = _ours(f)
    assert got == msgs
    assert {t.name: (t.type, t.message_count) for t in r.topics} == {
        '/a': ('std_msgs/msg/String', 15), '/b': ('std_msgs/msg/String', 15)}


def test_complete_file_without_summary_is_not_called_unfinalised(tmp_path):
    f = _write_library(tmp_path / 'nosum.mcap', _messages(10), summary=False, indexes=False)
    with McapFile(f) as m:
        assert m.finalised and not m.has_summary and m.warnings == []
    p = run_cli('info', f)
    assert p.returncode == 0 and 'not finalised' not in p.stdout + p.stderr


def _chunk_ends(path):
    """(start, end) file offsets of each Chunk record, found with the library's reader."""
    out = []
    with open(path, 'rb') as fh:
        records = StreamReader(fh, emit_chunks=True).records
        while True:
            pos = fh.tell()
            try:
                rec = next(records)
            except StopIteration:
                break
            if isinstance(rec, Chunk):
                out.append((pos, fh.tell()))
    return out


def test_truncated_after_the_last_complete_chunk_is_read_up_to_there(tmp_path):
    msgs = _messages(80)
    f = _write_library(tmp_path / 'full.mcap', msgs, chunk_size=400)
    chunks = _chunk_ends(f)
    assert len(chunks) >= 4
    data = f.read_bytes()
    with open(f, 'rb') as fh:
        per_chunk = []
        for ci in make_reader(fh).get_summary().chunk_indexes:
            per_chunk.append(ci.message_end_time)
    for n, cut in [(3, chunks[2][1] + 5),        # inside the message indexes after chunk 3
                   (3, chunks[3][0] + 30),       # inside chunk 4: chunks 1-3 complete
                   (len(chunks), len(data) - 30)]:   # inside the summary
        g = tmp_path / f'cut_{cut}.mcap'
        g.write_bytes(data[:cut])
        got, r = _ours(g)
        expect = [m for m in msgs if m[1] <= per_chunk[n - 1]]
        assert got == expect, cut
        assert any('truncated MCAP' in w for w in r.warnings), r.warnings
        p = run_cli('info', g)
        assert p.returncode == 0 and f'Messages:          {len(expect)}' in p.stdout
        assert 'truncated MCAP' in p.stderr and len(p.stderr.strip().splitlines()) == 1


def _rec(record) -> bytes:
    rb = RecordBuilder()
    record.write(rb)
    return rb.end()


def _unknown(op=0x42, body=b'future record') -> bytes:
    return struct.pack('<BQ', op, len(body)) + body


def test_unknown_records_are_skipped(tmp_path):
    """Records of opcodes the format does not define (yet), at the top level and inside a
    chunk, are stepped over."""
    schema = Schema(id=1, name='std_msgs/msg/String', encoding='ros2msg', data=b'string data')
    chan = Channel(id=1, topic='/a', message_encoding='cdr', metadata={}, schema_id=1)
    msgs = [Message(channel_id=1, log_time=10 + i, publish_time=10 + i, sequence=i,
                    data=b'\x00\x01\x00\x00' + bytes([i])) for i in range(5)]
    inner = _rec(schema) + _rec(chan) + _unknown(0x90) + b''.join(_rec(m) for m in msgs[:3])
    chunk = Chunk(compression='', data=inner, message_start_time=10, message_end_time=12,
                  uncompressed_crc=0, uncompressed_size=len(inner))
    body = (MCAP0_MAGIC + _rec(Header('ros2', 'test')) + _unknown() + _rec(chunk)
            + _unknown(0x7F, b'') + b''.join(_rec(m) for m in msgs[3:]) + _rec(DataEnd(0))
            + _unknown(0x99) + _rec(Footer(0, 0, 0)) + MCAP0_MAGIC)
    f = tmp_path / 'unknown.mcap'
    f.write_bytes(body)
    got, r = _ours(f)
    assert [(lt, d) for _, lt, _, d in got] == [(m.log_time, m.data) for m in msgs]
    assert r.warnings == []
    p = run_cli('info', f)
    assert p.returncode == 0 and 'Count: 5' in p.stdout


UNKNOWN_OPS = (0x00, 0x10, 0x42, 0x7F, 0x80, 0xFF)
"""Opcodes the format does not define (0x00 reserved, 0x10-0x7F future, 0x80-0xFF private)."""


def _chunk_file(path, inner: bytes) -> Path:
    """A file of one uncompressed chunk holding the records ``inner`` (no CRC)."""
    chunk = Chunk(compression='', data=inner, message_start_time=0, message_end_time=0,
                  uncompressed_crc=0, uncompressed_size=len(inner))
    path.write_bytes(MCAP0_MAGIC + _rec(Header('ros2', 'test')) + _rec(chunk)
                     + _rec(DataEnd(0)) + _rec(Footer(0, 0, 0)) + MCAP0_MAGIC)
    return path


def _inner_records(rng, n: int, uniform: bool) -> tuple[list[bytes], list[Message]]:
    schema = Schema(id=1, name='std_msgs/msg/String', encoding='ros2msg', data=b'string data')
    chan = Channel(id=3, topic='/a', message_encoding='cdr', metadata={}, schema_id=1)
    recs, msgs = [_rec(schema), _rec(chan)], []
    for i in range(n):
        if not uniform and rng.random() < 0.3:
            op = int(rng.choice(UNKNOWN_OPS))
            recs.append(_unknown(op, bytes(rng.integers(0, 256, int(rng.integers(0, 40)),
                                                        dtype=np.uint8))))
        size = 12 if uniform else int(rng.integers(0, 50))
        m = Message(channel_id=3, log_time=100 + i, publish_time=50 + i, sequence=i,
                    data=bytes(rng.integers(0, 256, size, dtype=np.uint8)))
        recs.append(_rec(m))
        msgs.append(m)
    return recs, msgs


def _library_chunk(path):
    """The Messages of the file's chunk as the mcap library's in-chunk loop
    (``mcap.stream_reader.breakup_chunk``) reads them."""
    with open(path, 'rb') as fh:
        for rec in StreamReader(fh, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                return [(m.channel_id, m.sequence, m.log_time, m.publish_time, m.data)
                        for m in breakup_chunk(rec) if isinstance(m, Message)]


def _ours_chunk(path):
    with McapFile(path) as f:
        (ref,) = f.chunks
        a = f.read_chunk(ref)
        return [(int(a.channel[i]), int(a.sequence[i]), int(a.log_time[i]),
                 int(a.publish_time[i]), a.data(i)) for i in range(len(a))]


@pytest.mark.parametrize('seed', range(12))
def test_in_chunk_loop_equals_the_library_on_unknown_records(tmp_path, seed):
    """Inside a decompressed chunk the records are walked by the package's own loop
    (McapFile._messages), not by the library: on chunks with records of undefined opcodes
    between the messages (and on uniform chunks, its stride path) it reads what the
    library's breakup_chunk reads."""
    rng = np.random.default_rng(seed)
    recs, msgs = _inner_records(rng, int(rng.integers(1, 60)), uniform=seed % 3 == 0)
    f = _chunk_file(tmp_path / 'u.mcap', b''.join(recs))
    lib = _library_chunk(f)
    assert lib == [(m.channel_id, m.sequence, m.log_time, m.publish_time, m.data)
                   for m in msgs]
    assert _ours_chunk(f) == lib


@pytest.mark.parametrize('seed', range(12))
def test_in_chunk_loop_refuses_a_cut_record_the_library_may_read_short(tmp_path, seed):
    """A chunk whose last record is cut (its length runs past the chunk, or fewer than the 9
    bytes of a record head are left). The package refuses it, naming the chunk. The
    library's breakup_chunk fails on a cut head or fixed field, but returns a cut-off
    Message's remaining bytes as its data, and skips a cut-off unknown record, silently."""
    rng = np.random.default_rng(100 + seed)
    recs, msgs = _inner_records(rng, int(rng.integers(2, 30)), uniform=seed % 4 == 0)
    whole = b''.join(recs)
    last = len(recs[-1])
    cut = len(whole) - last + int(rng.integers(1, last))      # inside the last record
    f = _chunk_file(tmp_path / 'c.mcap', whole[:cut])
    try:
        lib = _library_chunk(f)
    except (struct.error, EndOfFile, ValueError):
        lib = None
    if lib is not None:           # the library read it: every message but the last intact
        want = [(m.channel_id, m.sequence, m.log_time, m.publish_time, m.data)
                for m in msgs]
        assert lib[:len(msgs) - 1] == want[:-1]
        assert len(lib) == len(msgs) and len(lib[-1][4]) < len(msgs[-1].data)
    with pytest.raises(BagFormatError, match=r'chunk at byte \d+'):
        _ours_chunk(f)
    assert_one_line_error(run_cli('info', f), 'c.mcap', 'chunk at byte')


def test_corrupt_unchunked_file_with_a_data_crc_is_detected(tmp_path):
    msgs = _messages(20)
    f = _write_library(tmp_path / 'crc.mcap', msgs, chunked=False, data_crc=True)
    _ours(f)     # intact: reads
    data = bytearray(f.read_bytes())
    i = data.index(msgs[5][3])
    data[i + 1] ^= 0x55
    bad = tmp_path / 'crc_bad.mcap'
    bad.write_bytes(bytes(data))
    with pytest.raises(BagFormatError, match='data section CRC mismatch'):
        BagReader(bad)
    assert_one_line_error(run_cli('info', bad), 'crc_bad.mcap', 'CRC mismatch')


def test_overlapping_chunks_and_files_come_in_log_time_order(tmp_path):
    rng = np.random.default_rng(3)
    msgs = _messages(200)
    shuffled = [msgs[i] for i in rng.permutation(len(msgs))]
    f = _write_library(tmp_path / 'shuffled.mcap', shuffled, chunk_size=500)
    got, _ = _ours(f)
    assert got == sorted(shuffled, key=lambda m: m[1])
    # two files whose time ranges interleave, in one bag directory
    d = tmp_path / 'two'
    d.mkdir()
    _write_library(d / 'two_0.mcap', msgs[0::2], chunk_size=200)
    _write_library(d / 'two_1.mcap', msgs[1::2], chunk_size=200)
    got, r = _ours(d)
    assert got == msgs and len(r.files) == 2


def test_process_rows_in_time_order_across_overlapping_files(tmp_path):
    from hybrid_robot_dynamics.report import read_csv
    stamps, state = general_setpoints(120)
    a = write_setpoint_bag(tmp_path / 'a', stamps[0::2], state.slice(slice(0, None, 2)),
                           chunk_size=3000)
    b = write_setpoint_bag(tmp_path / 'b', stamps[1::2], state.slice(slice(1, None, 2)),
                           chunk_size=3000)
    d = tmp_path / 'both'
    d.mkdir()
    shutil.copy(a / 'a_0.mcap', d / 'both_0.mcap')
    shutil.copy(b / 'b_0.mcap', d / 'both_1.mcap')
    p = run_cli('process', d, '-o', tmp_path / 'out', '--csv', tmp_path / 'out.csv')
    assert p.returncode == 0, p.stderr
    _, rows = read_csv(str(tmp_path / 'out.csv'))
    assert len(rows) == 120 and np.all(np.diff(rows[:, 0]) > 0)
    with BagReader(tmp_path / 'out') as r:
        times = [lt for _, lt, _, _ in r.iter_messages(['/actuator_forces'])]
    assert times == sorted(times) and len(times) == 120


def test_topic_recorded_without_a_leading_slash_is_selected(tmp_path):
    stamps, state = general_setpoints(30)
    bag = write_setpoint_bag(tmp_path / 'rel', stamps, state, topic='setpoint')
    p = run_cli('process', bag, '-o', tmp_path / 'out')
    assert p.returncode == 0, p.stderr
    assert 'processed 30 of 30 setpoints on setpoint' in p.stdout
    p = run_cli('process', bag, '-o', tmp_path / 'out2', '--setpoint-topic', 'setpoint')
    assert p.returncode == 0, p.stderr
    with BagReader(bag) as r:
        assert r.topic('/setpoint').name == 'setpoint' == r.topic('setpoint').name


def test_service_events_are_listed_as_services(tmp_path):
    msgs = _messages(12, topics=('/chatter', '/add_two_ints/_service_event'))
    f = _write_library(tmp_path / 'srv.mcap', msgs, type_names={
        '/add_two_ints/_service_event': 'example_interfaces/srv/AddTwoInts_Event'})
    with BagReader(f) as r:
        assert [t.name for t in r.topics] == ['/chatter'] and [t.name for t in r.services] == [
            '/add_two_ints/_service_event']
    p = run_cli('info', f, env=UTC)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert 'Messages:          6' in lines
    assert [ln for ln in lines if 'Topic:' in ln] == [
        'Topic information: Topic: /chatter | Type: std_msgs/msg/String | Count: 6 | '
        'Serialization Format: cdr']
    assert lines[-3:] == [     # and the blank line Jazzy ends with when it lists services
        'Service:           1',
        'Service information: Service: /add_two_ints | Type: '
        'example_interfaces/srv/AddTwoInts | Event Count: 6 | Serialization Format: cdr', '']
    assert p.stdout.endswith('cdr\n\n')


def test_one_file_shows_its_statistics_record_and_warns_where_the_messages_differ(tmp_path):
    """As rosbag2's MCAP plugin, info shows a file's Statistics record (here overwritten with
    start 5 and end 7); one warning line gives the messages' own start and duration."""
    msgs = _messages(30, t0=1_700_000_000_000_000_000)
    f = _write_library(tmp_path / 'stats.mcap', msgs)
    data = bytearray(f.read_bytes())
    with open(f, 'rb') as fh:
        stats = make_reader(fh).get_summary().statistics
    assert stats.message_start_time == msgs[0][1]
    # overwrite the Statistics record's start and end times (the library does not check the
    # summary CRC, and neither do we)
    i = data.index(struct.pack('<QQ', stats.message_start_time, stats.message_end_time))
    data[i:i + 16] = struct.pack('<QQ', 5, 7)
    g = tmp_path / 'wrong.mcap'
    g.write_bytes(bytes(data))
    with open(g, 'rb') as fh:
        assert make_reader(fh).get_summary().statistics.message_start_time == 5
    p = run_cli('info', g, env=UTC)
    assert p.returncode == 0, p.stderr
    dur = msgs[-1][1] - msgs[0][1]
    assert 'Duration:          0.000000002s\n' in p.stdout
    assert 'Start:             Jan  1 1970 00:00:00.000000005 (0.000000005)\n' in p.stdout
    (line,) = p.stderr.splitlines()
    assert f'starting_time 5 ns (the messages: {msgs[0][1]} ns)' in line, line
    assert f'duration 2 ns (the messages: {dur} ns)' in line, line
    with BagReader(g) as r:     # process and play read the messages themselves
        assert r.time_range() == (msgs[0][1], msgs[-1][1])


def _meta_yaml(version, files, topic='/setpoint', count=30, qos_depth=10):
    from hybrid_robot_dynamics.bag.layout import dump_yaml
    qos = [{'history': 1 if version < 9 else 'keep_last', 'depth': qos_depth,
            'reliability': 1 if version < 9 else 'reliable',
            'durability': 2 if version < 9 else 'volatile',
            'deadline': {'sec': 9223372036, 'nsec': 854775807},
            'lifespan': {'sec': 9223372036, 'nsec': 854775807},
            'liveliness': 1 if version < 9 else 'automatic',
            'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
            'avoid_ros_namespace_conventions': False}]
    tm = {'name': topic, 'type': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
          'serialization_format': 'cdr'}
    if version >= 4:
        tm['offered_qos_profiles'] = qos if version >= 9 else dump_yaml(qos)
    if version >= 7:
        tm['type_description_hash'] = 'RIHS01_' + '0' * 64
    info = {'version': version, 'storage_identifier': 'mcap',
            'duration': {'nanoseconds': 1}, 'starting_time': {'nanoseconds_since_epoch': 1},
            'message_count': count,
            'topics_with_message_count': [{'topic_metadata': tm, 'message_count': count}],
            'relative_file_paths': files}
    if version >= 3:
        info['compression_format'] = ''
        info['compression_mode'] = ''
    if version >= 5:
        info['files'] = [{'path': p, 'starting_time': {'nanoseconds_since_epoch': 1},
                          'duration': {'nanoseconds': 1}, 'message_count': count}
                         for p in files]
    if version >= 6:
        info['custom_data'] = {}
    if version >= 8:
        info['ros_distro'] = 'jazzy'
    return dump_yaml({'rosbag2_bagfile_information': info})


@pytest.mark.parametrize('version', range(1, 10))
def test_every_metadata_version(tmp_path, version):
    stamps, state = general_setpoints(30)
    src = write_setpoint_bag(tmp_path / 'src', stamps, state)
    bag = tmp_path / 'old'
    bag.mkdir()
    shutil.copy(src / 'src_0.mcap', bag / 'old_0.mcap')
    # version <= 3: the paths start with the bag directory's name (rosbag2 resolves them
    # against its parent)
    name = 'old/old_0.mcap' if version <= 3 else 'old_0.mcap'
    (bag / 'metadata.yaml').write_text(_meta_yaml(version, [name]))
    p = run_cli('info', bag, env=UTC)
    assert p.returncode == 0, p.stderr
    assert f'Files:             {name}' in p.stdout and 'Messages:          30' in p.stdout
    assert f'ROS Distro:        {"jazzy" if version >= 8 else "unknown"}' in p.stdout
    p = run_cli('process', bag, '-o', tmp_path / 'out')
    assert p.returncode == 0 and 'processed 30 of 30' in p.stdout, p.stderr


def test_info_is_ros2_bag_info_text(tmp_path):
    """The whole text, field by field as rosbag2's format_bag_metadata writes it."""
    stamps, state = general_setpoints(30)
    bag = write_setpoint_bag(tmp_path / 'b', stamps, state)
    size = sum(p.stat().st_size for p in bag.iterdir())
    p = run_cli('info', bag, env=UTC)
    assert p.returncode == 0 and p.stderr == ''
    t0, t1 = stamps[0] + 1_000_000, stamps[-1] + 1_000_000
    assert p.stdout == (
        '\n'
        'Files:             b_0.mcap\n'
        f'Bag size:          {info_mod.format_size(size)}\n'
        'Storage id:        mcap\n'
        'ROS Distro:        jazzy\n'
        'Duration:          0.290000000s\n'
        f'Start:             Nov 14 2023 22:13:20.001000000 ({t0 // 10**9}.001000000)\n'
        f'End:               Nov 14 2023 22:13:20.291000000 ({t1 // 10**9}.291000000)\n'
        'Messages:          30\n'
        'Topic information: Topic: /setpoint | Type: '
        'trajectory_msgs/msg/MultiDOFJointTrajectory | Count: 30 | Serialization Format: cdr\n'
        'Service:           0\n'
        'Service information: \n')
    assert info_mod.format_size(1023) == '1023 B' and info_mod.format_size(1536) == '1.5 KiB'
    p = run_cli('info', bag / 'b_0.mcap', env=UTC)
    assert p.returncode == 0 and 'ROS Distro:        jazzy' in p.stdout
    assert f'Files:             {bag / "b_0.mcap"}\n' in p.stdout


def test_split_bag_info(tmp_path):
    msgs = _messages(40)
    d = tmp_path / 'split'
    d.mkdir()
    _write_library(d / 'split_0.mcap', msgs[:20])
    _write_library(d / 'split_1.mcap', msgs[20:])
    p = run_cli('info', d, env=UTC)
    assert p.returncode == 0, p.stderr
    assert 'Files:             split_0.mcap\n                   split_1.mcap\n' in p.stdout
    assert 'Messages:          40' in p.stdout and 'Count: 20' in p.stdout


def test_metadata_listing_a_file_twice_reads_it_once(tmp_path):
    stamps, state = general_setpoints(30)
    bag = write_setpoint_bag(tmp_path / 'dup', stamps, state)
    (bag / 'metadata.yaml').write_text(_meta_yaml(9, ['dup_0.mcap', 'dup_0.mcap']))
    p = run_cli('process', bag, '-o', tmp_path / 'out')
    assert p.returncode == 0 and 'processed 30 of 30' in p.stdout, p.stderr
    assert 'listed twice; read once' in p.stderr
    p = run_cli('info', bag)
    assert 'Messages:          30' in p.stdout and 'listed twice' in p.stderr


def test_rosbag2_compressed_bags_are_refused_in_one_line(tmp_path):
    """process refuses a compressed bag in one line; info prints its metadata.yaml, as
    Jazzy does (it does not open the files), and says it did not check them."""
    stamps, state = general_setpoints(10)
    bag = write_setpoint_bag(tmp_path / 'z', stamps, state)
    text = _meta_yaml(9, ['z_0.mcap']).replace("compression_format: ''",
                                                'compression_format: zstd').replace(
        "compression_mode: ''", 'compression_mode: FILE')
    (bag / 'metadata.yaml').write_text(text)
    assert_one_line_error(run_cli('process', bag, '-o', tmp_path / 'o'), 'compressed bag',
                          "'zstd'", "'FILE'")
    p = run_cli('info', bag)
    assert p.returncode == 0 and 'Messages:          30\n' in p.stdout
    (line,) = p.stderr.splitlines()
    assert 'not checked' in line and 'compressed bag' in line and "'zstd'" in line


def test_metadata_paths_outside_the_bag_are_refused(tmp_path):
    stamps, state = general_setpoints(10)
    bag = write_setpoint_bag(tmp_path / 'esc', stamps, state)
    (tmp_path / 'other').mkdir()
    shutil.copy(bag / 'esc_0.mcap', tmp_path / 'other' / 'x.mcap')
    for name, needle in (('../other/x.mcap', 'outside the bag directory'),
                         (str(bag / 'esc_0.mcap'), 'absolute path')):
        (bag / 'metadata.yaml').write_text(_meta_yaml(9, [name]))
        assert_one_line_error(run_cli('info', bag), needle)


def test_hostile_metadata_yaml(tmp_path):
    stamps, state = general_setpoints(10)
    bag = write_setpoint_bag(tmp_path / 'h', stamps, state)
    laughs = 'a: &a ["x","x"]\n' + ''.join(
        f'{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)},*{chr(97 + i)}]\n' for i in range(20))
    (bag / 'metadata.yaml').write_text(laughs)
    for verb in ('info', 'process'):
        args = [verb, bag] + (['-o', tmp_path / 'o'] if verb == 'process' else [])
        assert_one_line_error(run_cli(*args, timeout=30), 'metadata.yaml',
                              'are not accepted')
    (bag / 'metadata.yaml').write_text(_meta_yaml(9, ['h_0.mcap'], qos_depth='ten' * 100))
    p = run_cli('info', bag)
    assert_one_line_error(p, 'depth must be an integer', "'tententen")
    assert len(p.stderr) < 600


def test_play_refuses_bad_remaps_and_bad_qos_in_one_line(tmp_path):
    stamps, state = general_setpoints(10)
    bag = write_setpoint_bag(tmp_path / 'pl', stamps, state)
    for remap in ('setpoint:=1bad', 'setpoint:=a//b', 'set point:=x', 'setpoint:=x/'):
        assert_one_line_error(run_cli('play', bag, '--remap', remap,
                                      '--wait-for-subscribers', '0'),
                              'not a valid ROS 2 topic name')
    (bag / 'metadata.yaml').write_text(_meta_yaml(9, ['pl_0.mcap'], qos_depth='deep'))
    assert_one_line_error(run_cli('play', bag, '--wait-for-subscribers', '0'),
                          'depth must be an integer', "'deep'")
    (bag / 'metadata.yaml').write_text(_meta_yaml(5, ['pl_0.mcap'], qos_depth=2.5))
    assert_one_line_error(run_cli('play', bag, '--wait-for-subscribers', '0'),
                          'depth must be an integer', '2.5')


def test_bag_naming_a_type_outside_the_ament_index_is_refused(tmp_path):
    """A bag's type names never import a module: a type that is not an installed interface
    is refused in one line by play; info and process need no class."""
    msgs = _messages(6, topics=('/zen',))
    f = _write_library(tmp_path / 'zen.mcap', msgs, type_names={'/zen': 'this/msg/Zen'})
    (tmp_path / 'this').mkdir()
    (tmp_path / 'this' / '__init__.py').write_text('raise SystemExit("imported")\n')
    p = run_cli('info', f)
    assert p.returncode == 0 and 'Type: this/msg/Zen | Count: 6' in p.stdout
    p = run_cli('play', f, '--wait-for-subscribers', '0')
    assert_one_line_error(p, 'this/msg/Zen')
    assert 'imported' not in p.stderr


def test_process_refuses_an_output_over_its_input(tmp_path):
    stamps, state = general_setpoints(20)
    bag = write_setpoint_bag(tmp_path / 'IN', stamps, state)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    for extra in (['--csv', bag / 'IN_0.mcap'], ['--csv', bag / 'new.csv'],
                  ['--csv', bag]):
        p = run_cli('process', bag, '-o', tmp_path / 'OUT', *extra)
        assert_one_line_error(p, 'input')
    p = run_cli('process', bag, '-o', bag / 'sub')
    assert_one_line_error(p, 'input')
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before
    assert sorted(os.listdir(tmp_path)) == ['IN']


def test_process_params_file_is_read_by_the_bounded_reader(tmp_path):
    stamps, state = general_setpoints(10)
    bag = write_setpoint_bag(tmp_path / 'pp', stamps, state)
    laughs = ('/**:\n  ros__parameters:\n    a: &a ["x","x"]\n' + ''.join(
        f'    {chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)},*{chr(97 + i)}]\n'
        for i in range(20)))
    params = tmp_path / 'laughs.yaml'
    params.write_text(laughs)
    p = run_cli('process', bag, '-o', tmp_path / 'o', '--params', params, timeout=30)
    assert_one_line_error(p, 'laughs.yaml', 'are not accepted')
    p = run_cli('process', bag, '-o', tmp_path / 'o', '--params', params, '--csv', params)
    assert_one_line_error(p, 'input')
    assert params.read_text() == laughs


def test_process_output_reads_in_mcap_ros2_support_and_rosbags(tmp_path):
    """The bulk writer's files (numpy-packed messages and message indexes, every other
    record through mcap.records) read back in both independent readers."""
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    stamps, state = general_setpoints(50)
    bag = write_setpoint_bag(tmp_path / 'in', stamps, state)
    p = run_cli('process', bag, '-o', tmp_path / 'out')
    assert p.returncode == 0, p.stderr
    with BagReader(tmp_path / 'out') as r:
        ours = {}
        for t, lt, _, d in r.iter_messages():
            ours.setdefault(t, []).append((lt, bytes(d)))
    lib = {}
    for m in read_ros2_messages(str(tmp_path / 'out' / 'out_0.mcap')):
        lib.setdefault(m.channel.topic, []).append((m.log_time_ns, m.ros_msg))
    assert {t: len(v) for t, v in lib.items()} == {t: 50 for t in ours} and len(ours) == 4
    forces = [list(m.data) for _, m in lib['/actuator_forces']]
    with AnyReader([tmp_path / 'out']) as ar:
        conns = [c for c in ar.connections if c.topic == '/actuator_forces']
        theirs = [list(ar.deserialize(raw, c.msgtype).data)
                  for c, _, raw in ar.messages(connections=conns)]
    assert theirs == forces and len(forces) == 50
    with open(tmp_path / 'out' / 'out_0.mcap', 'rb') as fh:
        s = make_reader(fh).get_summary()
        assert s.statistics.message_count == 200
        assert all(ci.message_index_offsets for ci in s.chunk_indexes)
        times = [(c.topic, m.log_time) for _, c, m in make_reader(fh).iter_messages(
            topics=['/lock_torque'])]
    assert [t for _, t in times] == [lt for lt, _ in ours['/lock_torque']]


@pytest.mark.parametrize('compression', ['zstd', 'lz4', ''])
def test_bag_writer_compressions_read_in_rosbags(tmp_path, compression):
    from rosbags.highlevel import AnyReader

    from hybrid_robot_dynamics.bag.writer import BagWriter
    for bulk in (False, True):
        d = tmp_path / f'w{int(bulk)}'
        w = BagWriter(d, compression=compression, bulk=bulk, chunk_size=200)
        t = w.add_topic('/chatter', 'std_msgs/msg/String')
        for i in range(30):
            w.write(t, 100 + i, b'\x00\x01\x00\x00' + struct.pack('<I', 3) + b'hi\x00')
        w.close()
        with AnyReader([d]) as ar:
            got = [ar.deserialize(raw, c.msgtype).data for c, _, raw in ar.messages()]
        assert got == ['hi'] * 30
        assert [lt for _, lt, _, _ in _ours(d)[0]] == list(range(100, 130))


def test_channels_first_defined_inside_later_chunks(tmp_path):
    """A summary that lists only the first channel, and no message indexes: the second
    channel is found inside its chunk, while counting and while reading."""
    msgs = _messages(40)
    f = tmp_path / 'late.mcap'
    with open(f, 'wb') as fh:
        w = Writer(fh, chunk_size=200, index_types=IndexType.CHUNK, repeat_channels=False,
                   repeat_schemas=False)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
        ids = {'/a': w.register_channel('/a', 'cdr', sid)}
        for seq, (topic, lt, pt, data) in enumerate(msgs):
            if topic not in ids:
                ids[topic] = w.register_channel(topic, 'cdr', sid)
            w.add_message(ids[topic], lt, data, pt, seq)
        w.finish()
    got, r = _ours(f)
    assert got == msgs
    assert {t.name: t.message_count for t in r.topics} == {'/a': 20, '/b': 20}
    assert _ours(f, ['/b'])[0] == [m for m in msgs if m[0] == '/b']


@pytest.mark.parametrize('compression', ['zstd', 'lz4'])
def test_bulk_writer_chunks_carry_a_checked_checksum(tmp_path, compression):
    """The bulk writer (process) leaves the MCAP chunk CRC at 0 and compresses with a frame
    checksum: one flipped bit anywhere in a chunk's data is refused, never read silently."""
    from hybrid_robot_dynamics.bag.writer import BagWriter
    d = tmp_path / 'bulk'
    w = BagWriter(d, compression=compression, bulk=True, chunk_size=4000)
    t = w.add_topic('/chatter', 'std_msgs/msg/String')
    for i in range(400):
        w.write(t, 100 + i, b'\x00\x01\x00\x00' + struct.pack('<I', 6) + f'm{i:04d}'.encode()
                + b'\x00')
    w.close()
    f = d / 'bulk_0.mcap'
    start, end = _chunk_ends(f)[1]
    data = f.read_bytes()
    flipped = 0
    for pos in range(start + 60, end, max(1, (end - start - 60) // 40)):
        bad = bytearray(data)
        bad[pos] ^= 0x10
        g = tmp_path / 'bad.mcap'
        g.write_bytes(bytes(bad))
        with pytest.raises(BagFormatError, match='chunk at byte'):
            _ours(g)
        flipped += 1
    assert flipped >= 30
