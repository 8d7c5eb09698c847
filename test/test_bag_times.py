"""Log and publish times are unsigned 64-bit integers (MCAP's ``uint64``) everywhere: in the
reader, in the merge of chunks and files, in ``process`` (its output bag and CSV) and in
``play``'s timing. 2^64 - 1 ns is a legal log time; it must sort last, never wrap to -1."""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest
from bag_helpers import general_setpoints, run_cli
from mcap.reader import NonSeekingReader
from mcap.writer import CompressionType, IndexType, Writer

from codec_helpers import setpoint
from hybrid_robot_dynamics.bag.reader import BagReader
from hybrid_robot_dynamics.bag.writer import BagWriter
from hybrid_robot_dynamics.model import default_model
from hybrid_robot_dynamics.report import read_csv

TOP = 2 ** 64 - 1
T0 = 1_700_000_000 * 10 ** 9


def _library_file(path, times, *, chunked=True, chunk_size=64):
    with open(path, 'wb') as fh:
        w = Writer(fh, chunk_size=chunk_size, use_chunking=chunked,
                   compression=CompressionType.NONE if not chunked else CompressionType.ZSTD,
                   index_types=IndexType.ALL)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
        cid = w.register_channel('/a', 'cdr', sid)
        for i, t in enumerate(times):
            w.add_message(cid, t, bytes([i]) * 8, TOP - i, i)
        w.finish()
    return path


@pytest.mark.parametrize('chunked', [True, False])
def test_the_top_log_time_is_read_unsigned_and_sorts_last(tmp_path, chunked):
    times = [T0, T0 + 1, TOP, T0 + 2, TOP - 1]
    f = _library_file(tmp_path / 'top.mcap', times, chunked=chunked)
    with BagReader(f) as r:
        got = [(lt, pt, bytes(d)) for _, lt, pt, d in r.iter_messages()]
        assert r.time_range() == (T0, TOP)
    with open(f, 'rb') as fh:
        lib = [(m.log_time, m.publish_time, m.data)
               for _, _, m in NonSeekingReader(fh).iter_messages(log_time_order=True)]
    assert [t for t, _, _ in got] == sorted(times)
    assert got == lib
    assert all(isinstance(t, int) and t >= 0 for t, p, _ in got for t in (t, p))


def test_merge_across_files_is_unsigned(tmp_path):
    d = tmp_path / 'two'
    d.mkdir()
    _library_file(d / 'two_0.mcap', [T0, TOP])
    _library_file(d / 'two_1.mcap', [T0 + 5, 2 ** 63, TOP - 3])
    with BagReader(d) as r:
        assert [lt for _, lt, _, _ in r.iter_messages()] == [T0, T0 + 5, 2 ** 63, TOP - 3, TOP]


def test_process_keeps_a_setpoint_logged_at_the_top_time_last(tmp_path):
    """The last setpoint is logged at 2^64 - 1: its outputs come last in the output bag and
    its row last in the CSV, which runs forward."""
    n = 12
    stamps, state = general_setpoints(n)
    rows = setpoint.encode_setpoints(stamps, state, default_model().h)
    w = BagWriter(tmp_path / 'in')
    t = w.add_topic('/setpoint', setpoint.SETPOINT_TYPE)
    for i in range(n):
        w.write(t, TOP if i == n - 1 else int(stamps[i]) + 1_000_000, rows[i].tobytes())
    w.close()
    p = run_cli('process', tmp_path / 'in', '-o', tmp_path / 'out', '--csv', tmp_path / 'o.csv')
    assert p.returncode == 0, p.stderr
    _, table = read_csv(str(tmp_path / 'o.csv'))
    assert len(table) == n and np.all(np.diff(table[:, 0]) > 0), table[:, 0]
    with BagReader(tmp_path / 'out') as r:
        logs = [lt for _, lt, _, _ in r.iter_messages(['/actuator_forces'])]
    assert logs == [int(s) + 1_000_000 for s in stamps[:-1]] + [TOP]


def test_play_waits_out_a_long_gap_and_stops_on_sigint(tmp_path):
    """Two messages an hour apart: play says it waits, sleeps in the gap, and SIGINT ends it
    promptly, after the first message."""
    from test_bag_replay import Verb
    f = _library_file(tmp_path / 'gap.mcap', [T0, T0 + 3600 * 10 ** 9])
    play = Verb('play', f, '--wait-for-subscribers', '0')
    play.wait_text('next message', timeout=30)
    time.sleep(0.5)
    t = time.monotonic()
    assert play.stop(signal.SIGINT, timeout=10) == 0, play.stderr()
    assert time.monotonic() - t < 5, play.stderr()
    err = play.stderr()
    assert 'published 1 messages' in err and '3600' in err, err
