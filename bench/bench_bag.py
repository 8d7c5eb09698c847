"""Bench of the bag subsystem, every figure as a ratio to the ``mcap`` library's own read of the
same bag, measured in the same run.

    python bench/bench_bag.py               # 60 minutes of 1 kHz setpoints = 3.6 M messages
    python bench/bench_bag.py --minutes 2   # a trial run

The baseline is the library's bare read: ``mcap.reader.make_reader(f).iter_messages()``,
every message once, no decoding. Each figure is compared with baseline reads next to it in
time, so that a change of load during the run moves both alike:

* ``BagReader.iter_messages`` (``play``'s read path: one Python tuple per message) and
  ``BagReader.iter_chunks`` (``process``'s: numpy arrays per chunk), on the first ``--sample``
  messages, each timed between two baseline reads of the same messages, ``--reps`` times
  (median and range printed);
* ``process`` end to end, as the command line runs it (a subprocess: start-up, reading,
  decoding, validation, the inverse dynamics, the output bag of 4 messages per setpoint),
  against baseline reads of the whole file before and after it (both printed, the ratio uses
  their mean); issue 14 asks for it to be at least as fast as the baseline (ratio >= 1);
* ``rclpy.serialization.deserialize_message`` per message (first 50,000), against the
  baseline's read of as many just before;
* ``record`` of 1 kHz on three topics: messages lost by its own count (gaps in the
  publishers' sequence numbers after its first message of each; of them, what DDS reported
  lost in transport) and its CPU per message; with ``--starve K`` (default 4) also with the
  recorder sharing one CPU with K busy loops (the publisher runs on the other).

The machine (CPU model, CPU count, Python and library versions) and the load average at the
start and the end are printed as data. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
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
TOPICS = ('/bench_a', '/bench_b', '/bench_c')


def machine() -> dict:
    model = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    import mcap
    return {'cpu': model or platform.processor(), 'cpus': os.cpu_count(),
            'cpus_usable': len(os.sched_getaffinity(0)), 'platform': platform.platform(),
            'python': platform.python_version(), 'numpy': np.__version__,
            'mcap': getattr(mcap, '__version__', '?')}


def load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def make_setpoint_bag(path: Path, n: int) -> Path:
    """n setpoints at 1 kHz: the general scenario's 3 s cycle, repeated."""
    model = default_model()
    cycle = 3 * RATE_HZ
    state = scenario_state('general', np.arange(cycle) / RATE_HZ, model.h)
    w = BagWriter(path, bulk=True)
    topic = w.add_topic('/setpoint', setpoint.SETPOINT_TYPE)
    mc = w.mcap
    rows_cycle = setpoint.encode_setpoints(np.zeros(cycle, dtype=np.int64), state, model.h,
                                           'base_link')
    rec = message_block_dtype(rows_cycle.shape[1])
    per = max(1, mc.chunk_size // rec.itemsize)
    for a in range(0, n, per):
        b = min(n, a + per)
        k = np.arange(a, b, dtype=np.int64)
        stamps = T0_NS + k * (10 ** 9 // RATE_HZ)
        rows = rows_cycle[k % cycle].copy()
        rows[:, 4:8] = (stamps // 10 ** 9).astype('<i4').view(np.uint8).reshape(-1, 4)
        rows[:, 8:12] = (stamps % 10 ** 9).astype('<u4').view(np.uint8).reshape(-1, 4)
        blk = np.empty(b - a, dtype=rec)
        blk['op'] = MESSAGE_OPCODE
        blk['len'] = rows_cycle.shape[1] + 22
        blk['channel'] = topic.channel_id
        blk['seq'] = mc.next_sequences(topic.channel_id, b - a)
        blk['log'] = stamps
        blk['pub'] = stamps
        blk['data'] = rows
        mc.add_block(blk, np.full(b - a, topic.channel_id), stamps,
                     np.arange(b - a, dtype=np.uint64) * rec.itemsize)
    return w.close()


def timed(fn) -> tuple[int, float]:
    t = time.perf_counter()
    n = fn()
    return n, time.perf_counter() - t


def library_read(mcap_file: Path, limit: int | None = None) -> int:
    """The baseline: the mcap library's bare read, every message of the file (or the first
    ``limit``)."""
    from mcap.reader import make_reader
    n = 0
    with open(mcap_file, 'rb') as fh:
        for _ in make_reader(fh).iter_messages():
            n += 1
            if limit is not None and n >= limit:
                break
    return n


def reader_messages(bag: Path, limit: int | None = None) -> int:
    from hybrid_robot_dynamics.bag.reader import BagReader
    n = 0
    with BagReader(bag) as r:
        for _ in r.iter_messages():
            n += 1
            if limit is not None and n >= limit:
                break
    return n


def reader_batches(bag: Path, limit: int | None = None) -> int:
    from hybrid_robot_dynamics.bag.reader import BagReader
    n = 0
    with BagReader(bag) as r:
        for _, a in r.iter_chunks():
            n += len(a)
            if limit is not None and n >= limit:
                break
    return n


def interleaved(mcap_file: Path, bag: Path, limit: int, reps: int) -> dict[str, list[float]]:
    """Each reader timed between two baseline reads of the same first ``limit`` messages:
    B, iter_messages, B, iter_chunks, B, ... Every ratio uses the baselines next to it."""
    def rate(fn):
        n, s = timed(fn)
        return n / s
    out: dict[str, list[float]] = {'reader_per_message': [], 'reader_batches': []}
    base = rate(lambda: library_read(mcap_file, limit))
    for _ in range(reps):
        for key, fn in (('reader_per_message', reader_messages),
                        ('reader_batches', reader_batches)):
            ours = rate(lambda fn=fn: fn(bag, limit))
            after = rate(lambda: library_read(mcap_file, limit))
            out[key].append(ours / ((base + after) / 2))
            base = after
    return out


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


# -- record ------------------------------------------------------------------------------------
def publish_only(seconds: float, go_file: str) -> None:
    """The publisher side of the record bench: probes every 20 ms until ``go_file`` exists
    (record has taken a message on every topic), then 1 kHz on three topics; prints counts."""
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    rclpy.init(args=[])
    node = rclpy.create_node('bench_bag_publisher')
    pubs = [node.create_publisher(Float64MultiArray, TOPICS[0], 10),
            node.create_publisher(JointState, TOPICS[1], 10),
            node.create_publisher(MultiDOFJointTrajectory, TOPICS[2], 10)]
    a = Float64MultiArray(data=[0.0] * 6)
    b = JointState(name=[f'actuator_{c}' for c in 'ABCDEF'], position=[0.0] * 6,
                   velocity=[0.0] * 6, effort=[0.0] * 6)
    c = MultiDOFJointTrajectory(joint_names=['lower_platform', 'upper_platform'])
    probes = 0
    deadline = time.monotonic() + 60
    while not os.path.exists(go_file) and time.monotonic() < deadline:
        for p, m in zip(pubs, (a, b, c)):
            p.publish(m)
        probes += 1
        time.sleep(0.02)
    n = int(seconds * RATE_HZ)
    start = time.monotonic()
    late = 0
    for i in range(n):
        delay = start + i / RATE_HZ - time.monotonic()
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
    print(json.dumps({'probes': probes, 'sent_per_topic': n, 'achieved_hz': achieved,
                      'late_ticks': late}))
    node.destroy_node()
    rclpy.try_shutdown()


_REPORT = re.compile(r'record: (\S+): (\d+) message\(s\) taken; publication sequence numbers '
                     r'(\d+)\.\.(\d+): (\d+) lost before record took them'
                     r'(?: \(DDS reported (\d+) sample)?')


def _cpu_s(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def record_bench(work: Path, seconds: float, starve: int) -> dict:
    env = isolate(dict(os.environ))
    tag = f'{starve}_{len(list(work.glob("record_bench_*")))}'
    bag = work / f'record_bench_{tag}'
    go = work / f'go_{tag}'
    pin = ['taskset', '-c', '0'] if starve and shutil.which('taskset') else []
    busy = [subprocess.Popen([*pin, sys.executable, '-c', 'while True: pass'])
            for _ in range(starve if pin else 0)]
    err = tempfile.TemporaryFile()
    try:
        rec = subprocess.Popen([*pin, sys.executable, '-m', 'hybrid_robot_dynamics', 'record',
                                '-o', str(bag), *TOPICS], env=env, cwd=ROOT, stderr=err)
        pub = subprocess.Popen([*(['taskset', '-c', '1'] if pin else []), sys.executable,
                                __file__, '--publish-only', str(seconds), '--go', str(go)],
                               env=env, cwd=ROOT, stdout=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            err.seek(0)
            if err.read().decode(errors='replace').count('record: first message on') >= 3:
                break
            time.sleep(0.02)
        cpu0, t0 = _cpu_s(rec.pid), time.monotonic()
        go.touch()
        out, _ = pub.communicate(timeout=seconds + 120)
        time.sleep(1.0)
        cpu1, t1 = _cpu_s(rec.pid), time.monotonic()
        load_during = load()
        rec.send_signal(2)
        rec.wait(timeout=60)
    finally:
        for b in busy:
            b.kill()
    err.seek(0)
    text = err.read().decode(errors='replace')
    if pub.returncode != 0:
        raise SystemExit(f'publisher failed (status {pub.returncode})')
    sent = json.loads(out.strip().splitlines()[-1])
    report = {m[1]: [int(x or 0) for x in m.groups()[1:]] for m in _REPORT.finditer(text)}
    from hybrid_robot_dynamics.bag.reader import BagReader
    with BagReader(bag) as r:
        counts = {t.name: t.message_count for t in r.topics}
    taken = sum(v[0] for v in report.values())
    return {'starve_busy_loops_on_its_cpu': len(busy), 'seconds': seconds,
            'sent_per_topic': sent['sent_per_topic'], 'publisher_hz': round(sent['achieved_hz']),
            'recorded': counts,
            'lost_by_sequence_numbers': {t: v[3] for t, v in report.items()},
            'of_them_dds_sample_lost': {t: v[4] for t, v in report.items()},
            'lost': sum(v[3] for v in report.values()) if len(report) == 3 else None,
            'recorder_cpu_us_per_message': round(1e6 * (cpu1 - cpu0) / max(taken, 1), 1),
            'recorder_cpu_share': round((cpu1 - cpu0) / (t1 - t0), 3),
            'load_during': load_during}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--minutes', type=float, default=60.0,
                    help='minutes of 1 kHz setpoints (60 = 3.6 M messages)')
    ap.add_argument('--record-seconds', type=float, default=10.0,
                    help='seconds of 1 kHz x 3 topics for the record bench (10)')
    ap.add_argument('--starve', type=int, default=4, metavar='K',
                    help='also record with the recorder sharing one CPU with K busy loops '
                         '(4; 0: skip)')
    ap.add_argument('--sample', type=int, default=200_000, metavar='N',
                    help='messages read per reader comparison (200000)')
    ap.add_argument('--reps', type=int, default=3, help='reader comparisons (3)')
    ap.add_argument('--publish-only', type=float, help=argparse.SUPPRESS)
    ap.add_argument('--go', help=argparse.SUPPRESS)
    ap.add_argument('--keep', metavar='DIR', help='work in DIR and keep the bags')
    args = ap.parse_args()
    if args.publish_only is not None:
        publish_only(args.publish_only, args.go)
        return
    print('command: ' + shlex.join([sys.executable, *sys.argv]), flush=True)
    mach, load_start = machine(), load()
    print(f'machine: {json.dumps(mach)}; load average at start {load_start}', flush=True)
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix='bench_bag-'))
    work.mkdir(parents=True, exist_ok=True)
    try:
        n = int(round(args.minutes * 60 * RATE_HZ))
        bag = make_setpoint_bag(work / 'setpoints', n)
        mcap_file = bag / f'{bag.name}_0.mcap'
        size = sum(f.stat().st_size for f in bag.iterdir())
        print(f'bag: {n} setpoints at 1 kHz, {size / 2 ** 20:.1f} MiB', flush=True)

        library_read(mcap_file, 20_000)          # warm-up: imports, first chunks
        reader_batches(bag, 20_000)
        limit = min(n, args.sample)
        pairs = interleaved(mcap_file, bag, limit, args.reps)
        base_a = timed(lambda: library_read(mcap_file))
        cmd = [sys.executable, '-m', 'hybrid_robot_dynamics', 'process', str(bag), '-o',
               str(work / 'outputs')]
        t = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
        proc_s = time.perf_counter() - t
        if proc.returncode != 0:
            raise SystemExit(f'process failed (status {proc.returncode})')
        base_b = timed(lambda: library_read(mcap_file))
        for got, _ in (base_a, base_b):
            assert got == n, (got, n)
        rate = {'base_a': n / base_a[1], 'base_b': n / base_b[1], 'process': n / proc_s}
        base = (rate['base_a'] + rate['base_b']) / 2
        spread = abs(rate['base_a'] - rate['base_b']) / base
        t = time.perf_counter()
        n_lib = library_read(mcap_file, 50_000)
        lib_50k = n_lib / (time.perf_counter() - t)
        dec, n_dec = rclpy_rate(bag, min(n, 50_000))
        med = {k: float(np.median(v)) for k, v in pairs.items()}
        ratios = {**med, 'process_end_to_end': rate['process'] / base,
                  'rclpy_deserialize_per_message': dec / lib_50k}
        for key, what in (('reader_per_message', "BagReader.iter_messages (play's read path)"),
                          ('reader_batches', "BagReader.iter_chunks (process's read path)")):
            print(f'{what}: {med[key]:.2f} x the mcap library\'s read of the same first {limit}'
                  f' messages (median of {args.reps}, each between two baseline reads; '
                  f'range {min(pairs[key]):.2f}-{max(pairs[key]):.2f})', flush=True)
        print(f'baseline, mcap library make_reader().iter_messages() of the whole file: '
              f'{rate["base_a"]:,.0f} and {rate["base_b"]:,.0f} messages/s (before and after '
              f'process; spread {100 * spread:.0f} %)', flush=True)
        print(f'process end to end ({shlex.join(cmd)}; output bag of 4 messages per setpoint):'
              f' {ratios["process_end_to_end"]:.2f} x the baseline (issue 14: >= 1)',
              flush=True)
        print(f'rclpy deserialize_message per message ({n_dec}): '
              f'{ratios["rclpy_deserialize_per_message"]:.3f} x the library\'s read of '
              f'{n_lib} messages just before', flush=True)
        records = [record_bench(work, args.record_seconds, 0)]
        if args.starve:
            records.append(record_bench(work, args.record_seconds, args.starve))
        for rb in records:
            print(f'record, 1 kHz x 3 topics for {rb["seconds"]:g} s, '
                  f'{rb["starve_busy_loops_on_its_cpu"]} busy loops on its CPU: lost '
                  f'{rb["lost"]} by its count, recorded {rb["recorded"]} of '
                  f'{rb["sent_per_topic"]} sent per topic after the probes, '
                  f'{rb["recorder_cpu_us_per_message"]} us CPU per message '
                  f'({100 * rb["recorder_cpu_share"]:.0f} % of a CPU)', flush=True)
        load_end = load()
        print(f'load average at end {load_end}', flush=True)
        print(json.dumps({
            'machine': mach, 'load_start': load_start, 'load_end': load_end,
            'setpoints': n,
            'baseline': 'mcap make_reader(f).iter_messages(), whole file, no decoding',
            'baseline_messages_per_s': [round(rate['base_a']), round(rate['base_b'])],
            'ratios_to_baseline': {k: round(v, 3) for k, v in ratios.items()},
            'reader_ratio_samples': {k: [round(x, 3) for x in v] for k, v in pairs.items()},
            'reader_sample_messages': limit,
            'process_seconds': round(proc_s, 3), 'record': records}))
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    main()
