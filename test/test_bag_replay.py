"""Replay over real DDS: the fixture's setpoints through a running node, recorded with
``record``, equal the fixture's recorded outputs; ``process`` gives the same values offline;
``play``/``record`` round trip (timing, rate, remap, waiting for a late subscriber, SIGINT,
SIGKILL). Separate processes, installed executables, this run's own ROS_DOMAIN_ID."""

from __future__ import annotations

import signal
import subprocess
import tempfile
import time

import pytest
import ros_helpers
from bag_helpers import FIXTURE
from helpers import assert_close
from test_bag_process import _locks, _outputs

from hybrid_robot_dynamics.bag import process
from hybrid_robot_dynamics.bag.reader import BagReader
from hybrid_robot_dynamics.model import default_model

N = 301
OUTPUTS = ('/actuator_forces', '/actuator_powers', '/actuator_states', '/lock_torque')


class Verb:
    """``hybrid_robot_dynamics <verb>`` from the install (as ``ros2 run`` would find it)."""

    def __init__(self, *args):
        self.err = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [str(ros_helpers.executable('hybrid_robot_dynamics')), *map(str, args)],
            env=ros_helpers.ros_env(), stdout=subprocess.DEVNULL, stderr=self.err,
            stdin=subprocess.DEVNULL)

    def stderr(self) -> str:
        self.err.seek(0)
        return self.err.read().decode(errors='replace')

    def wait_text(self, text: str, count: int = 1, timeout: float = 20.0) -> None:
        ros_helpers.wait_until(lambda: self.stderr().count(text) >= count
                               or self.proc.poll() is not None, timeout,
                               f'{count} x {text!r} from {self.proc.args}')
        assert self.stderr().count(text) >= count, self.stderr()

    def wait(self, timeout: float = 30.0) -> int:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            pytest.fail(f'{self.proc.args} did not exit in {timeout} s:\n{self.stderr()}')

    def stop(self, sig=signal.SIGINT, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        return self.wait(timeout)


def _fixture_outputs(bag=FIXTURE):
    return _outputs(bag)


def _raw(bag, topic):
    with BagReader(bag) as r:
        return [(lt, bytes(d)) for _, lt, _, d in r.iter_messages([topic])]


def test_fixture_holds_setpoints_and_node_outputs():
    with BagReader(FIXTURE) as r:
        assert {i.name: i.message_count for i in r.topics} == {
            '/setpoint': N, '/actuator_forces': N, '/actuator_powers': N,
            '/actuator_states': N, '/lock_torque': N}
        assert r.finalised


def test_process_offline_equals_the_recorded_node(tmp_path):
    rep = process.process_bag(FIXTURE, tmp_path / 'out', default_model())
    assert (rep.total, rep.processed, rep.rejected) == (N, N, 0)
    f_rec, p_rec, s_rec = _fixture_outputs()
    f, p, s = _outputs(tmp_path / 'out')
    assert_close(f, f_rec, atol=1e-12, what='forces: process vs recorded node')
    assert_close(p, p_rec, atol=1e-12, what='powers: process vs recorded node')
    for k in ('position', 'velocity', 'effort'):
        assert_close(s[k], s_rec[k], atol=1e-12, what=f'states.{k}: process vs node')
    assert s['stamp_ns'].tolist() == s_rec['stamp_ns'].tolist()
    assert s['name'] == s_rec['name']
    lock, lock_rec = _locks(tmp_path / 'out'), _locks(FIXTURE)
    assert_close(lock['wrench'], lock_rec['wrench'], atol=1e-12,
                 what='lock_torque: process vs recorded node')
    assert lock['stamp_ns'].tolist() == lock_rec['stamp_ns'].tolist()
    assert lock['frame_id'] == lock_rec['frame_id']


def test_replay_fixture_through_the_node(tmp_path):
    """The node's publishers and the recorder's subscriptions match at their own pace, so the
    recorder is first probed with setpoints of the test's own until it has recorded output on
    every topic; only then are the fixture's setpoints played. The probes' outputs come first
    (ordered, reliable) and are dropped by their stamps."""
    bag = tmp_path / 'replay'
    with ros_helpers.running_node('replay_side') as link:
        rec = Verb('record', '-o', bag, *OUTPUTS)
        try:
            rec.wait_text('record: subscribed to /', len(OUTPUTS))
            probes = set()
            for _ in range(40):  # bounded: 40 x 0.25 s
                msg = link.good()
                probes.add((msg.header.stamp.sec, msg.header.stamp.nanosec))
                link.publish(msg)
                deadline = time.monotonic() + 0.25
                while time.monotonic() < deadline and \
                        rec.stderr().count('record: first message on') < len(OUTPUTS):
                    time.sleep(0.01)
                if rec.stderr().count('record: first message on') >= len(OUTPUTS):
                    break
            else:
                pytest.fail(f'the recorder got no output within 10 s:\n{rec.stderr()}')
            start = link.side.count('actuator_states')
            play = Verb('play', FIXTURE, '--topics', '/setpoint')
            assert play.wait(60) == 0, play.stderr()
            assert 'warning' not in play.stderr(), play.stderr()
            assert f'published {N} messages' in play.stderr()
            # every fixture output has reached the test side; wait until the recorder's
            # metadata (rewritten at every chunk flush) stops growing, then stop it
            link.side.wait_count('actuator_states', start + N, 30, 'fixture outputs')
            _wait_quiescent(bag)
        finally:
            assert rec.stop() == 0, rec.stderr()
    f_rec, p_rec, s_rec = _fixture_outputs()
    f, p, s = _outputs(bag)
    stamps = [(int(ns) // 1_000_000_000, int(ns) % 1_000_000_000) for ns in s['stamp_ns']]
    k = sum(1 for st in stamps if st in probes)
    assert all(st in probes for st in stamps[:k]), 'probe outputs must all come first'
    f, p = f[k:], p[k:]
    s = {key: (v[k:] if key != 'name' else v) for key, v in s.items()}
    assert len(f) == len(p) == len(s['stamp_ns']) == N, \
        f'{len(f)}/{len(p)}/{len(s["stamp_ns"])} of {N} outputs recorded'
    assert_close(f, f_rec, atol=1e-12, what='forces: replay vs fixture')
    assert_close(p, p_rec, atol=1e-12, what='powers: replay vs fixture')
    for key in ('position', 'velocity', 'effort'):
        assert_close(s[key], s_rec[key], atol=1e-12, what=f'states.{key}: replay vs fixture')
    assert s['stamp_ns'].tolist() == s_rec['stamp_ns'].tolist()
    lock, lock_rec = _locks(bag), _locks(FIXTURE)
    stamps = lock['stamp_ns'].tolist()
    k = sum(1 for ns in stamps if (ns // 1_000_000_000, ns % 1_000_000_000) in probes)
    assert len(stamps) - k == N, f'{len(stamps) - k} of {N} lock_torque outputs recorded'
    assert stamps[k:] == lock_rec['stamp_ns'].tolist()
    assert_close(lock['wrench'][k:], lock_rec['wrench'], atol=1e-12,
                 what='lock_torque: replay vs fixture')


def _wait_quiescent(bag, quiet_s: float = 1.5, timeout: float = 30.0) -> None:
    """Wait until the recording's metadata.yaml message count has not changed for
    ``quiet_s`` (the recorder rewrites it at every 0.5 s chunk flush)."""
    from hybrid_robot_dynamics.bag import layout

    deadline = time.monotonic() + timeout
    last, since = None, time.monotonic()
    while time.monotonic() < deadline:
        try:
            count = layout.read_metadata(bag).message_count
        except Exception:  # noqa: BLE001 - not written yet, or being rewritten
            count = None
        if count != last:
            last, since = count, time.monotonic()
        elif count is not None and time.monotonic() - since >= quiet_s:
            return
        time.sleep(0.05)
    pytest.fail(f'the recording {bag} kept growing for {timeout} s')


def test_play_waits_for_a_late_subscriber_remaps_rate_and_sigint(tmp_path):
    """play starts first and waits; the recorder comes 1.5 s later on the remapped topic and
    still gets every message, in order and byte for byte, at rate 3 (1 s for 3 s of data);
    SIGINT finalises the recording."""
    play = Verb('play', FIXTURE, '--topics', '/setpoint', '--remap', '/setpoint:=/sp_copy',
                '--rate', '3.0', '--wait-for-subscribers', '20')
    time.sleep(1.5)
    assert play.proc.poll() is None, play.stderr()
    rec = Verb('record', '-o', tmp_path / 'copy', '/sp_copy')
    try:
        assert play.wait(60) == 0, play.stderr()
        t_play = play.stderr()
    finally:
        assert rec.stop() == 0, rec.stderr()
    assert 'warning' not in t_play and f'published {N} messages' in t_play, t_play
    got = _raw(tmp_path / 'copy', '/sp_copy')
    want = _raw(FIXTURE, '/setpoint')
    assert [d for _, d in got] == [d for _, d in want]
    span = (got[-1][0] - got[0][0]) / 1e9
    want_span = (want[-1][0] - want[0][0]) / 1e9 / 3.0
    assert abs(span - want_span) < 0.25, (span, want_span)
    with BagReader(tmp_path / 'copy') as r:
        assert r.finalised
        info = r.topic('/sp_copy')
        assert info.type == 'trajectory_msgs/msg/MultiDOFJointTrajectory'
        assert info.offered_qos_profiles[0]['reliability'] == 'reliable'


def test_sigkill_loses_at_most_the_last_second(tmp_path):
    rec = Verb('record', '-o', tmp_path / 'killed', '/setpoint')
    play = Verb('play', FIXTURE, '--topics', '/setpoint', '--wait-for-subscribers', '20')
    try:
        play.wait_text('play: playing')
        time.sleep(2.0)
        rec.wait_text('record: subscribed to /setpoint')
        killed_at = time.time_ns()
        rec.proc.kill()
        rec.wait(10)
    finally:
        play.stop()
    got = _raw(tmp_path / 'killed', '/setpoint')
    want = _raw(FIXTURE, '/setpoint')
    assert len(got) > 50, len(got)
    assert [d for _, d in got] == [d for _, d in want[:len(got)]]
    lost_s = (killed_at - got[-1][0]) / 1e9
    assert lost_s <= 1.0, f'the last recorded message is {lost_s:.3f} s older than the kill'
    with BagReader(tmp_path / 'killed') as r:
        assert not r.finalised
        assert r.topic('/setpoint').message_count == len(got)


def test_rosbags_written_bag_plays(tmp_path):
    """A bag written by rosbags (rosbag2 version 9, MCAP storage) plays over DDS."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    want = _raw(FIXTURE, '/setpoint')[:60]
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / 'rb', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/setpoint', 'trajectory_msgs/msg/MultiDOFJointTrajectory',
                                typestore=ts)
        for lt, d in want:
            w.write(conn, lt, d)
    rec = Verb('record', '-o', tmp_path / 'got', '/rb_setpoint', '--max-messages', 60)
    play = Verb('play', tmp_path / 'rb', '--remap', '/setpoint:=/rb_setpoint',
                '--rate', '4.0', '--wait-for-subscribers', '20')
    try:
        assert play.wait(60) == 0, play.stderr()
        assert rec.wait(30) == 0, rec.stderr()
    finally:
        rec.stop()
        play.stop()
    assert [d for _, d in _raw(tmp_path / 'got', '/rb_setpoint')] == [d for _, d in want]
