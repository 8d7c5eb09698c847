"""Replay over real DDS: the fixture's setpoints through a running node, recorded with
``record``, equal the fixture's recorded outputs; ``process`` gives the same values offline;
``play``/``record`` round trip (timing, rate, remap, waiting for a late subscriber, SIGINT,
SIGKILL). Separate processes, installed executables, this run's own ROS_DOMAIN_ID."""

from __future__ import annotations

import re
import signal
import struct
import subprocess
import tempfile
import time

import numpy as np
import pytest
import ros_helpers
from bag_helpers import FIXTURE
from helpers import assert_close
from test_bag_process import _locks, _outputs

from hybrid_robot_dynamics.bag import process
from hybrid_robot_dynamics.bag.reader import BagReader
from hybrid_robot_dynamics.dynamics import inverse_dynamics_one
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


def _node_counts(link) -> tuple[int, int] | None:
    """('setpoints received', 'setpoints accepted') of the node's last diagnostics."""
    msgs = link.side.messages('/diagnostics')
    for m in reversed(msgs):
        got = ros_helpers.diag_value(m, 'setpoints received')
        if got is not None:
            return int(got), int(ros_helpers.diag_value(m, 'setpoints accepted'))
    return None


def _settled_counts(link, want: int | None = None, quiet_s: float = 2.5,
                    timeout: float = 30.0) -> tuple[int, int]:
    """The node's counts once they reach ``want`` received, or stop changing for
    ``quiet_s`` (its diagnostics come at 1 Hz)."""
    deadline = time.monotonic() + timeout
    last, since = None, time.monotonic()
    while time.monotonic() < deadline:
        counts = _node_counts(link)
        if counts is not None and want is not None and counts[0] >= want:
            return counts
        if counts != last:
            last, since = counts, time.monotonic()
        elif counts is not None and time.monotonic() - since >= quiet_s:
            return counts
        time.sleep(0.05)
    pytest.fail(f'no settled diagnostics from the node within {timeout} s (last {last})')


def _leading(rows, value) -> int:
    """How many leading rows equal ``value``."""
    k = 0
    while k < len(rows) and np.allclose(rows[k], value, rtol=0, atol=1e-12):
        k += 1
    return k


def _subsequence(rows, ref) -> bool:
    """Each row equals a row of ``ref``, in ``ref``'s order (rows may be missing)."""
    j = 0
    for r in rows:
        while j < len(ref) and not np.allclose(r, ref[j], rtol=0, atol=1e-12):
            j += 1
        if j == len(ref):
            return False
        j += 1
    return True


def test_replay_fixture_through_the_node(tmp_path):
    """The fixture's setpoints played into the running node, its outputs recorded, equal the
    fixture's recorded outputs.

    The node's publishers and the recorder's subscriptions match at their own pace, so the
    recorder is first probed with setpoints of the test's own until it has recorded output on
    every topic; only then are the fixture's setpoints played. The probes' outputs come first
    (ordered, reliable) and are dropped by their stamps.

    Losses by design (KEEP_LAST queues overflowing on a starved machine: the node's setpoint
    input, record's subscriptions) are told apart from defects: the node's diagnostics count
    the setpoints it took and accepted, record's report counts what it lost on each topic (the
    publisher's sequence numbers). Always checked: every output the node published is in the
    bag or in record's count of losses, and every recorded output equals the fixture's output
    of its stamp. Only when something was lost by design does the test skip, naming where,
    the counts and the load."""
    import os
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
            received0, accepted0 = _settled_counts(link)
            play = Verb('play', FIXTURE, '--topics', '/setpoint')
            assert play.wait(60) == 0, play.stderr()
            assert 'warning' not in play.stderr(), play.stderr()
            assert f'published {N} messages' in play.stderr()
            received, accepted = _settled_counts(link, received0 + N)
            _wait_quiescent(bag)
        finally:
            assert rec.stop() == 0, rec.stderr()
    received, accepted = received - received0, accepted - accepted0
    load = os.getloadavg()
    assert accepted == received, f'the node rejected {received - accepted} fixture setpoints'
    report = record_report(rec.stderr())
    assert set(report) == set(OUTPUTS), rec.stderr()
    lost = {t: report[t][3] for t in OUTPUTS}
    f_rec, p_rec, s_rec = _fixture_outputs()
    f, p, s = _outputs(bag)
    lock, lock_rec = _locks(bag), _locks(FIXTURE)

    def fixture_part(stamps_ns):
        st = [(int(ns) // 1_000_000_000, int(ns) % 1_000_000_000) for ns in stamps_ns]
        k = sum(1 for x in st if x in probes)
        assert all(x in probes for x in st[:k]), 'probe outputs must all come first'
        return k

    k_s, k_l = fixture_part(s['stamp_ns']), fixture_part(lock['stamp_ns'])
    # forces and powers carry no stamp: the probes' rows are the probe sample's values (a
    # topic may have recorded fewer probes than another, as each matched at its own time)
    probe = inverse_dynamics_one(default_model(), *ros_helpers.SAMPLES[3])
    k_f, k_p = _leading(f, probe.force), _leading(p, probe.power)
    recorded = {'/actuator_forces': len(f) - k_f, '/actuator_powers': len(p) - k_p,
                '/actuator_states': len(s['stamp_ns']) - k_s,
                '/lock_torque': len(lock['stamp_ns']) - k_l}
    for t in OUTPUTS:   # every output the node published: in the bag or counted lost
        assert recorded[t] + lost[t] == accepted, \
            f'{t}: {recorded[t]} recorded + {lost[t]} lost by record != {accepted} published'
    # every recorded output with a stamp equals the fixture's output of that stamp
    row = {int(ns): i for i, ns in enumerate(s_rec['stamp_ns'])}
    got = [row.get(int(ns)) for ns in s['stamp_ns'][k_s:]]
    assert None not in got and got == sorted(set(got)), 'states of stamps not in the fixture'
    for key in ('position', 'velocity', 'effort'):
        assert_close(s[key][k_s:], s_rec[key][got], atol=1e-12,
                     what=f'states.{key}: replay vs fixture')
    for name, rows, ref in (('forces', f[k_f:], f_rec), ('powers', p[k_p:], p_rec)):
        assert _subsequence(rows, ref), f'{name}: recorded rows not in the fixture, in order'
    lrow = {int(ns): i for i, ns in enumerate(lock_rec['stamp_ns'])}
    lgot = [lrow.get(int(ns)) for ns in lock['stamp_ns'][k_l:]]
    assert None not in lgot and lgot == sorted(set(lgot)), 'lock_torque of unknown stamps'
    assert_close(lock['wrench'][k_l:], lock_rec['wrench'][lgot], atol=1e-12,
                 what='lock_torque: replay vs fixture')
    by_design = []
    if received < N:
        by_design.append(f'the node took {received} of the {N} setpoints play published (its '
                         'KEEP_LAST setpoint queue overflowed)')
    if any(lost.values()):
        by_design.append('record lost ' + ', '.join(f'{n} on {t}' for t, n in lost.items()
                                                    if n) + ' (its KEEP_LAST queues overflowed)')
    if by_design:
        pytest.skip('messages lost by design under load '
                    f'(load average {load[0]:.1f} on {os.cpu_count()} CPUs): '
                    + '; '.join(by_design) + '; what arrived equals the fixture')
    assert all(n == N for n in recorded.values()), recorded
    f, p = f[k_f:], p[k_p:]
    assert_close(f, f_rec, atol=1e-12, what='forces: replay vs fixture')
    assert_close(p, p_rec, atol=1e-12, what='powers: replay vs fixture')
    assert s['stamp_ns'][k_s:].tolist() == s_rec['stamp_ns'].tolist()
    assert lock['stamp_ns'][k_l:].tolist() == lock_rec['stamp_ns'].tolist()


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


_TAKEN = re.compile(r'record: (\S+): (\d+) message\(s\) taken; publication sequence numbers '
                    r'(\d+)\.\.(\d+): (\d+) lost before record took them')


def record_report(stderr: str) -> dict[str, tuple[int, int, int, int]]:
    """record's closing lines: topic -> (taken, first, last, lost) by the publication
    sequence numbers."""
    return {m[1]: tuple(map(int, m.groups()[1:])) for m in _TAKEN.finditer(stderr)}


def test_record_accounts_for_every_message_it_loses(tmp_path):
    """record is stopped (SIGSTOP) for 2.5 s while 1 kHz keeps coming: more than its
    1000-deep KEEP_LAST queue can hold, so messages are lost by design. record's report
    (the publisher's sequence numbers) must name exactly the messages missing from the bag,
    and the bag must hold every message it says it took."""
    from std_msgs.msg import String
    bag = tmp_path / 'lossy'
    rec = Verb('record', '-o', bag, '/loss_probe')
    with ros_helpers.RosSide('loss_side') as side:
        pub = side.node.create_publisher(String, '/loss_probe', 10)
        sent = 0

        def send():
            nonlocal sent
            pub.publish(String(data=str(sent)))
            sent += 1
        try:
            rec.wait_text('record: subscribed to /loss_probe')
            ros_helpers.wait_until(lambda: (send(), 'first message on' in rec.stderr())[1],
                                   20, 'record to take a first message', poll=0.01)
            t0 = time.monotonic()
            stopped = resumed = False
            while (now := time.monotonic() - t0) < 5.0:
                if now > 1.0 and not stopped:
                    rec.proc.send_signal(signal.SIGSTOP)
                    stopped = True
                if now > 3.5 and not resumed:
                    rec.proc.send_signal(signal.SIGCONT)
                    resumed = True
                send()
                time.sleep(0.001)
            if not resumed:
                rec.proc.send_signal(signal.SIGCONT)
            _wait_quiescent(bag)
        finally:
            rec.proc.send_signal(signal.SIGCONT)
            assert rec.stop() == 0, rec.stderr()
    report = record_report(rec.stderr())
    assert '/loss_probe' in report, rec.stderr()
    taken, first, last, lost = report['/loss_probe']
    got = [int(d[8:8 + struct.unpack_from('<I', d, 4)[0] - 1])          # CDR string data
           for _, d in _raw(bag, '/loss_probe')]
    assert len(got) == taken, (len(got), taken)
    assert got == sorted(got) and len(set(got)) == len(got)
    # a fresh publisher: message i has sequence number i + 1
    assert (got[0], got[-1]) == (first - 1, last - 1), (got[:3], got[-3:], first, last)
    assert last - first + 1 == taken + lost
    missing = sorted(set(range(first - 1, last)) - set(got))
    assert len(missing) == lost
    assert last <= sent


def test_record_takes_what_arrived_before_sigint(tmp_path):
    """A burst of 400 messages as fast as the test can publish them, then SIGINT at once:
    what reached record's queue before the signal is taken (or counted lost) before the bag
    is closed, up to the last message sent."""
    from std_msgs.msg import String
    bag = tmp_path / 'tail'
    rec = Verb('record', '-o', bag, '/tail_probe')
    with ros_helpers.RosSide('tail_side') as side:
        qos = 1000   # the publisher keeps the whole burst for DDS to resend
        pub = side.node.create_publisher(String, '/tail_probe', qos)
        sent = 0

        def send():
            nonlocal sent
            pub.publish(String(data=str(sent)))
            sent += 1
        try:
            rec.wait_text('record: subscribed to /tail_probe')
            ros_helpers.wait_until(lambda: (send(), 'first message on' in rec.stderr())[1],
                                   20, 'record to take a first message', poll=0.01)
            for _ in range(400):
                send()
            rec.proc.send_signal(signal.SIGINT)
        finally:
            assert rec.stop() == 0, rec.stderr()
    taken, first, last, lost = record_report(rec.stderr())['/tail_probe']
    assert last == sent, f'the last {sent - last} message(s) sent were neither taken nor ' \
                         f'counted lost:\n{rec.stderr()}'
    assert last - first + 1 == taken + lost
    assert len(_raw(bag, '/tail_probe')) == taken


def test_record_log_times_keep_the_arrival_spacing(tmp_path):
    """500 messages at 1 kHz: record takes them in batches, yet each log time is when the
    message arrived (DDS's reception time), so the recorded spacing follows the publisher's
    (the median gap of the log times is near the median gap of the publish times) and play
    would replay it."""
    from std_msgs.msg import String
    bag = tmp_path / 'spacing'
    rec = Verb('record', '-o', bag, '/spacing_probe')
    with ros_helpers.RosSide('spacing_side') as side:
        pub = side.node.create_publisher(String, '/spacing_probe', 1000)
        try:
            rec.wait_text('record: subscribed to /spacing_probe')
            ros_helpers.wait_until(
                lambda: (pub.publish(String(data='probe')), 'first message on'
                         in rec.stderr())[1], 20, 'record to take a first message', poll=0.01)
            t0 = time.monotonic()
            for i in range(500):
                delay = t0 + i / 1000 - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                pub.publish(String(data=str(i)))
            _wait_quiescent(bag)
        finally:
            assert rec.stop() == 0, rec.stderr()
    with BagReader(bag) as r:
        rows = [(lt, pt) for _, lt, pt, _ in r.iter_messages(['/spacing_probe'])][-500:]
    log_gap = np.median(np.diff([lt for lt, _ in rows]))
    pub_gap = np.median(np.diff([pt for _, pt in rows]))
    assert 0.5 * pub_gap < log_gap < 1.5 * pub_gap, (log_gap, pub_gap)
