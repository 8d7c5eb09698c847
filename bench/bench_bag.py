"""Bench of the bag subsystem: ``process`` throughput on a one-hour 1 kHz setpoint bag, next to
(a) iterating the file's raw MCAP records with the ``mcap`` library (no decoding) and (b)
decoding each message with ``rclpy.serialization``; and whether ``record`` keeps up with
1 kHz on three topics.

    python bench/bench_bag.py               # 60 minutes of setpoints = 3.6 M messages
    python bench/bench_bag.py --minutes 2   # a trial run

``process`` runs as the command line does (a subprocess; its progress bar shows when stderr is
a terminal) and its time includes reading, decoding, validation, the inverse dynamics and the
output bag. (a) and (b) are timed on the first messages of the same file (rates, in the same
run). The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hybrid_robot_dynamics.bag.writer import (MESSAGE_OPCODE, BagWriter,  # noqa: E402
                                              message_block_dtype)
from hybrid_robot_dynamics.codec import setpoint  # noqa: E402
from hybrid_robot_dynamics.model import default_model  # noqa: E402
from hybrid_robot_dynamics.ros.isolation import isolate  # noqa: E402
from hybrid_robot_dynamics.trajectories import scenario_state  # noqa: E402

RATE_HZ = 1000
T0_NS = 1_700_000_000 * 10 ** 9


def make_setpoint_bag(path: Path, n: int) -> Path:
    """n setpoints at 1 kHz: the general scenario's 3 s cycle, repeated."""
    model = default_model()
    cycle = 3 * RATE_HZ
    state = scenario_state('general', np.arange(cycle) / RATE_HZ, model.h)
    w = BagWriter(path, bulk=True)
    topic = w.add_topic('/setpoint', setpoint.SETPOINT_TYPE)
    mc = w.mcap
    probe = setpoint.encode_setpoints(np.zeros(1, dtype=np.int64), state.slice(slice(0, 1)),
                                      model.h, 'base_link')
    rec = message_block_dtype(probe.shape[1])
    per = max(1, mc.chunk_size // rec.itemsize)
    rows_cycle = None
    for a in range(0, n, per):
        b = min(n, a + per)
        k = np.arange(a, b, dtype=np.int64)
        stamps = T0_NS + k * (10 ** 9 // RATE_HZ)
        idx = k % cycle
        if rows_cycle is None:
            rows_cycle = setpoint.encode_setpoints(np.zeros(cycle, dtype=np.int64), state,
                                                   model.h, 'base_link')
        rows = rows_cycle[idx].copy()
        sec = (stamps // 10 ** 9).astype('<i4').view(np.uint8).reshape(-1, 4)
        nsec = (stamps % 10 ** 9).astype('<u4').view(np.uint8).reshape(-1, 4)
        rows[:, 4:8] = sec
        rows[:, 8:12] = nsec
        blk = np.empty(b - a, dtype=rec)
        blk['op'] = MESSAGE_OPCODE
        blk['len'] = probe.shape[1] + 22
        blk['channel'] = topic.channel_id
        blk['seq'] = mc.next_sequences(topic.channel_id, b - a)
        blk['log'] = stamps
        blk['pub'] = stamps
        blk['data'] = rows
        mc.add_block(blk, np.full(b - a, topic.channel_id), stamps,
                     np.arange(b - a, dtype=np.uint64) * rec.itemsize)
    return w.close()


def raw_rate(mcap_file: Path, limit: int) -> tuple[float, int]:
    from mcap.reader import make_reader
    n = 0
    t = time.perf_counter()
    with open(mcap_file, 'rb') as fh:
        for _ in make_reader(fh).iter_messages():
            n += 1
            if n >= limit:
                break
    return n / (time.perf_counter() - t), n


def play_read_rate(bag: Path, limit: int) -> tuple[float, int]:
    """Messages per second through ``BagReader.iter_messages`` (what ``play`` reads, in
    log-time order; no publishing)."""
    from hybrid_robot_dynamics.bag.reader import BagReader
    n = 0
    t = time.perf_counter()
    with BagReader(bag) as r:
        for _ in r.iter_messages(['/setpoint']):
            n += 1
            if n >= limit:
                break
    return n / (time.perf_counter() - t), n


def rclpy_rate(bag: Path, limit: int) -> tuple[float, int]:
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from hybrid_robot_dynamics.bag.reader import BagReader
    blobs = []
    with BagReader(bag) as r:
        for _, _, _, d in r.iter_messages(['/setpoint']):
            blobs.append(d)
            if len(blobs) >= limit:
                break
    t = time.perf_counter()
    for d in blobs:
        deserialize_message(d, MultiDOFJointTrajectory)
    return len(blobs) / (time.perf_counter() - t), len(blobs)


def publish_only(seconds: float) -> None:
    """The publisher side of the record bench: 1 kHz on three topics; prints the counts."""
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    rclpy.init(args=[])
    node = rclpy.create_node('bench_bag_publisher')
    pubs = [node.create_publisher(Float64MultiArray, '/bench_a', 10),
            node.create_publisher(JointState, '/bench_b', 10),
            node.create_publisher(MultiDOFJointTrajectory, '/bench_c', 10)]
    deadline = time.monotonic() + 20
    while any(p.get_subscription_count() == 0 for p in pubs) and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.3)
    a = Float64MultiArray(data=[0.0] * 6)
    b = JointState(name=[f'actuator_{c}' for c in 'ABCDEF'], position=[0.0] * 6,
                   velocity=[0.0] * 6, effort=[0.0] * 6)
    c = MultiDOFJointTrajectory(joint_names=['lower_platform', 'upper_platform'])
    n = int(seconds * RATE_HZ)
    start = time.monotonic()
    late = 0
    for i in range(n):
        target = start + i / RATE_HZ
        delay = target - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -0.002:
            late += 1
        a.data[0] = float(i)
        pubs[0].publish(a)
        pubs[1].publish(b)
        pubs[2].publish(c)
    achieved = n / (time.monotonic() - start)
    for p in pubs:
        p.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
    print(json.dumps({'sent_per_topic': n, 'achieved_hz': achieved, 'late_ticks': late}))
    node.destroy_node()
    rclpy.try_shutdown()


def record_bench(work: Path, seconds: float) -> dict:
    env = isolate(dict(os.environ))
    bag = work / 'record_bench'
    rec = subprocess.Popen([sys.executable, '-m', 'hybrid_robot_dynamics', 'record', '-o',
                            str(bag), '/bench_a', '/bench_b', '/bench_c'], env=env, cwd=ROOT,
                           stderr=subprocess.PIPE, text=True)
    pub = subprocess.run([sys.executable, __file__, '--publish-only', str(seconds)], env=env,
                         cwd=ROOT, capture_output=True, text=True, timeout=seconds + 60)
    time.sleep(1.0)
    rec.send_signal(2)
    rec.wait(timeout=30)
    if pub.returncode != 0:
        raise SystemExit(f'publisher failed:\n{pub.stderr}')
    sent = json.loads(pub.stdout.strip().splitlines()[-1])
    from hybrid_robot_dynamics.bag.reader import BagReader
    with BagReader(bag) as r:
        counts = {i.name: i.message_count for i in r.topics}
    drops = sum(sent['sent_per_topic'] - counts.get(t, 0)
                for t in ('/bench_a', '/bench_b', '/bench_c'))
    return {'sent_per_topic': sent['sent_per_topic'], 'recorded': counts, 'drops': drops,
            'publisher_hz': sent['achieved_hz'], 'late_ticks': sent['late_ticks']}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--minutes', type=float, default=60.0,
                    help='minutes of 1 kHz setpoints (60 = 3.6 M messages)')
    ap.add_argument('--record-seconds', type=float, default=10.0,
                    help='seconds of 1 kHz x 3 topics for the record bench (10)')
    ap.add_argument('--publish-only', type=float, help=argparse.SUPPRESS)
    ap.add_argument('--keep', metavar='DIR', help='work in DIR and keep the bags')
    args = ap.parse_args()
    if args.publish_only is not None:
        publish_only(args.publish_only)
        return
    print('command: ' + shlex.join([sys.executable, *sys.argv]), flush=True)
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix='bench_bag-'))
    work.mkdir(parents=True, exist_ok=True)
    try:
        n = int(round(args.minutes * 60 * RATE_HZ))
        t = time.perf_counter()
        bag = make_setpoint_bag(work / 'setpoints', n)
        size = sum(f.stat().st_size for f in bag.iterdir())
        print(f'generated {n} setpoints ({size / 2 ** 20:.1f} MiB) in '
              f'{time.perf_counter() - t:.1f} s', flush=True)
        cmd = [sys.executable, '-m', 'hybrid_robot_dynamics', 'process', str(bag), '-o',
               str(work / 'outputs')]
        print('process: ' + shlex.join(cmd), flush=True)
        t = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
        dt = time.perf_counter() - t
        if proc.returncode != 0:
            raise SystemExit(f'process failed (status {proc.returncode})')
        print(proc.stdout.strip(), flush=True)
        out_size = sum(f.stat().st_size for f in (work / 'outputs').iterdir())
        process_rate = n / dt
        print(f'process: {n} setpoints in {dt:.2f} s end to end = {process_rate:,.0f} '
              f'setpoints/s (output bag {out_size / 2 ** 20:.1f} MiB, 3 messages per '
              'setpoint)', flush=True)
        raw, n_raw = raw_rate(bag / f'{bag.name}_0.mcap', min(n, 1_000_000))
        print(f'raw MCAP records (mcap library iter_messages, no decoding): {raw:,.0f}/s '
              f'over {n_raw} messages', flush=True)
        play_rate, n_play = play_read_rate(bag, min(n, 1_000_000))
        print(f'play read path (BagReader.iter_messages, log-time order): {play_rate:,.0f} '
              f'messages/s over {n_play} messages', flush=True)
        dec, n_dec = rclpy_rate(bag, min(n, 50_000))
        print(f'rclpy deserialize_message per message: {dec:,.0f}/s '
              f'({1e6 / dec:.1f} us) over {n_dec} messages', flush=True)
        rb = record_bench(work, args.record_seconds)
        print(f'record: {rb["sent_per_topic"]} messages x 3 topics sent at '
              f'{rb["publisher_hz"]:.0f} Hz, recorded {rb["recorded"]}, drops {rb["drops"]}',
              flush=True)
        print(json.dumps({'setpoints': n, 'process_seconds': round(dt, 3),
                          'process_setpoints_per_s': round(process_rate),
                          'raw_records_per_s': round(raw), 'rclpy_decode_per_s': round(dec),
                          'play_read_per_s': round(play_rate),
                          'record_drops': rb['drops'],
                          'record_messages_per_topic': rb['sent_per_topic']}))
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    main()
