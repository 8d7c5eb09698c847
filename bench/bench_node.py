#!/usr/bin/env python3
"""Latency and drops of setpoint -> actuator_forces through the installed node, over DDS.

Four processes: a publisher (this file with ``--publisher``) sends ``setpoint`` at ``--rate``
Hz (the ``general`` scenario, looping over its 3001 samples at 1 kHz) and logs each send
time; the installed ``inverse_dynamics_node`` (``--params-file`` the installed config); an
echo node (this file with ``--echo``) that receives the same setpoints and republishes one
six-value Float64MultiArray without computing; and this process, which receives both and
records receive times at callback entry. Latency = receive - send, both CLOCK_MONOTONIC (one
clock for all processes on Linux). The node's forces are matched to their setpoint by value
(the library is deterministic: each of the 3001 samples has its own forces); the echo's by the
stamp it copies. Drops = setpoints sent in the measured window without a matched reply.

    .venv/bin/python bench/bench_node.py [--duration 30] [--rate 1000] [--executor single]

Ends with one JSON line: rate_hz, drops, latency_p50_us, latency_p99_us, latency_max_us,
echo_p50_us, echo_p99_us (plus echo_drops, echo_max_us, library_one_us, load and settings).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import shlex
import signal
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
PKG = 'hybrid_robot_dynamics'


def ros_env() -> dict[str, str]:
    if not (ROOT / 'install' / 'setup.bash').is_file():
        sys.exit('bench_node: install/ not found: run `make build` first')
    out = subprocess.run(['bash', '-c', f'source {ROOT}/scripts/env.sh >/dev/null && env -0'],
                         capture_output=True, check=True, timeout=60).stdout
    return dict(i.split('=', 1) for i in out.decode().split('\0') if '=' in i)


def echo_main(executor_kind: str) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from hybrid_robot_dynamics import interface
    from hybrid_robot_dynamics.ros.qos import profile
    from hybrid_robot_dynamics.ros.runtime import make_executor, spin

    OUTPUT_QOS, SETPOINT_QOS = profile(interface.OUTPUT_QOS), profile(interface.SETPOINT_QOS)

    rclpy.init()
    node = rclpy.create_node('bench_echo')
    out = Float64MultiArray()
    pub = node.create_publisher(Float64MultiArray, 'echo', OUTPUT_QOS)

    def cb(msg):
        s = msg.header.stamp
        out.data = (float(s.sec), float(s.nanosec), 0.0, 0.0, 0.0, 0.0)
        pub.publish(out)

    node.create_subscription(MultiDOFJointTrajectory, 'setpoint', cb, SETPOINT_QOS)
    executor = make_executor(executor_kind)
    executor.add_node(node)
    try:
        spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def publisher_main(opts) -> int:
    """Publish the prebuilt setpoints at opts.rate for warmup + duration; write
    "i k send_ns" lines (CLOCK_MONOTONIC, shared by all processes) to opts.out."""
    import rclpy
    from builtin_interfaces.msg import Time
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from hybrid_robot_dynamics import interface
    from hybrid_robot_dynamics.ros.qos import profile

    OUTPUT_QOS = profile(interface.OUTPUT_QOS)

    msgs, _, _ = setpoints()
    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    pub = node.create_publisher(MultiDOFJointTrajectory, 'setpoint', OUTPUT_QOS)
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < 2:
        if time.monotonic() > deadline:
            print('bench publisher: node and echo not matched within 30 s', file=sys.stderr)
            return 1
        time.sleep(0.01)
    time.sleep(0.5)  # both ends of every match settled
    period_ns = int(round(1e9 / opts.rate))
    n_total = int((opts.warmup + opts.duration) * opts.rate)
    sends = [0] * n_total
    n_slots = len(msgs)
    start = time.monotonic_ns() + 100_000_000
    for i in range(n_total):
        target = start + i * period_ns
        delay = (target - time.monotonic_ns()) / 1e9
        if delay > 0:
            time.sleep(delay)  # no busy wait: the send time is logged, jitter is harmless
        msg = msgs[i % n_slots]
        msg.header.stamp = Time(sec=i // 1_000_000, nanosec=i % 1_000_000)
        sends[i] = time.monotonic_ns()
        pub.publish(msg)
    with open(opts.out, 'w') as fh:
        fh.write('\n'.join(str(x) for x in sends))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def setpoints():
    from hybrid_robot_dynamics import inverse_dynamics_one, model_from_file
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from hybrid_robot_dynamics.codec.setpoint import encode_setpoints
    from hybrid_robot_dynamics.trajectories import scenario_state, time_grid

    params = ROOT / 'install' / PKG / 'share' / PKG / 'config' / 'hybrid_robot.yaml'
    model = model_from_file(str(params))
    t = time_grid(0.001)
    state = scenario_state('general', t, model.h)
    rows = encode_setpoints([0] * len(t), state, model.h, 'base_link')
    msgs = [deserialize_message(r.tobytes(), MultiDOFJointTrajectory) for r in rows]
    samples = [tuple(tuple(getattr(state, f)[k].tolist()) for f in state.FIELDS)
               for k in range(len(t))]
    t0 = time.perf_counter()
    expected = [inverse_dynamics_one(model, *s).force for s in samples]
    lib_us = (time.perf_counter() - t0) / len(samples) * 1e6
    return msgs, expected, lib_us


def percentile(values, q):
    import numpy as np
    return float(np.percentile(np.asarray(values), q)) if len(values) else float('nan')


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=30.0, help='measured seconds (30)')
    ap.add_argument('--warmup', type=float, default=2.0, help='unmeasured seconds first (2)')
    ap.add_argument('--rate', type=float, default=1000.0, help='setpoint rate, Hz (1000)')
    ap.add_argument('--executor', choices=('single', 'events'), default=None,
                    help='executor of the node and the echo (default: the node\'s default)')
    ap.add_argument('--echo', action='store_true', help=argparse.SUPPRESS)
    ap.add_argument('--publisher', action='store_true', help=argparse.SUPPRESS)
    ap.add_argument('--out', help=argparse.SUPPRESS)
    opts = ap.parse_args()
    if opts.echo:
        return echo_main(opts.executor or 'single')
    if opts.publisher:
        return publisher_main(opts)

    env = ros_env()
    sys.path.insert(0, str(ROOT))
    from hybrid_robot_dynamics.ros.isolation import isolate

    isolate(env)
    os.environ.update(env)  # this process's rclpy uses the same domain

    import tempfile

    import numpy as np
    import rclpy
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64MultiArray

    from hybrid_robot_dynamics.ros.runtime import DEFAULT_EXECUTOR, BackgroundSpin, make_executor

    kind = opts.executor or DEFAULT_EXECUTOR
    prefix = None
    for p in env['AMENT_PREFIX_PATH'].split(os.pathsep):
        if pathlib.Path(p, 'share/ament_index/resource_index/packages', PKG).is_file():
            prefix = pathlib.Path(p)
            break
    if prefix is None:
        sys.exit('bench_node: package not on AMENT_PREFIX_PATH: run `make build`')
    params = prefix / 'share' / PKG / 'config' / 'hybrid_robot.yaml'
    msgs, expected, lib_us = setpoints()
    n_slots = len(msgs)
    index_of = {}
    for k, f in enumerate(expected):
        index_of.setdefault(tuple(f), k)

    rclpy.init()
    node = rclpy.create_node('bench_receiver')
    forces_rx: list[tuple[int, int]] = []   # (sample index k, receive ns)
    echo_rx: list[tuple[int, int]] = []     # (setpoint number i, receive ns)
    unmatched = [0]

    def on_forces(m):
        now = time.monotonic_ns()
        k = index_of.get(tuple(m.data))
        if k is None:
            unmatched[0] += 1
        else:
            forces_rx.append((k, now))

    def on_echo(m):
        now = time.monotonic_ns()
        echo_rx.append((int(m.data[0]) * 1_000_000 + int(m.data[1]), now))

    deep = QoSProfile(depth=100)
    s1 = node.create_subscription(Float64MultiArray, 'actuator_forces', on_forces, deep)
    s2 = node.create_subscription(Float64MultiArray, 'echo', on_echo, deep)
    executor = make_executor('events')
    executor.add_node(node)
    spinner = BackgroundSpin(executor)
    node_cmd = [str(prefix / 'lib' / PKG / 'inverse_dynamics_node'), '--executor', kind,
                '--ros-args', '--params-file', str(params), '-p', 'input_timeout_s:=1.0']
    me = str(pathlib.Path(__file__).resolve())
    echo_cmd = [sys.executable, me, '--echo', '--executor', kind]
    sends_file = tempfile.NamedTemporaryFile(prefix='bench_sends_', suffix='.txt', delete=False)
    sends_file.close()
    pub_cmd = [sys.executable, me, '--publisher', '--out', sends_file.name,
               '--rate', repr(opts.rate), '--duration', repr(opts.duration),
               '--warmup', repr(opts.warmup)]
    procs = [subprocess.Popen(c, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
             for c in (node_cmd, echo_cmd)]
    status = 0
    try:
        deadline = time.monotonic() + 30.0
        while not (s1.get_publisher_count() >= 1 and s2.get_publisher_count() >= 1):
            if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                raise RuntimeError('node / echo did not come up within 30 s')
            time.sleep(0.02)
        publisher = subprocess.Popen(pub_cmd, env=env, stdin=subprocess.DEVNULL)
        rc = publisher.wait(timeout=opts.warmup + opts.duration + 120)
        if rc != 0:
            raise RuntimeError(f'the bench publisher failed ({rc})')
        time.sleep(0.5)  # drain: replies later than 0.5 s after the last send count as drops
    except (RuntimeError, subprocess.TimeoutExpired) as err:
        print(f'bench_node: {err}', file=sys.stderr)
        status = 1
    finally:
        spinner.stop()
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    if status:
        return status
    sends = np.loadtxt(sends_file.name, dtype=np.int64)
    os.unlink(sends_file.name)
    n_warm = int(opts.warmup * opts.rate)
    sent_measured = len(sends) - n_warm
    # node: each forces reply belongs to the latest send of its sample index before it
    lat_node = []
    seen = set()
    for k, rx in forces_rx:
        i_all = np.arange(k, len(sends), n_slots)
        before = i_all[sends[i_all] <= rx]
        if len(before):
            i = int(before[-1])
            if i >= n_warm and i not in seen:
                seen.add(i)
                lat_node.append((rx - sends[i]) / 1000.0)
    lat_echo = [(rx - sends[i]) / 1000.0 for i, rx in echo_rx if n_warm <= i < len(sends)]
    load = os.getloadavg()
    result = {
        'rate_hz': opts.rate,
        'drops': sent_measured - len(lat_node),
        'latency_p50_us': round(percentile(lat_node, 50), 1),
        'latency_p99_us': round(percentile(lat_node, 99), 1),
        'latency_max_us': round(max(lat_node) if lat_node else float('nan'), 1),
        'echo_p50_us': round(percentile(lat_echo, 50), 1),
        'echo_p99_us': round(percentile(lat_echo, 99), 1),
        'echo_max_us': round(max(lat_echo) if lat_echo else float('nan'), 1),
        'echo_drops': sent_measured - len(lat_echo),
        'sent': sent_measured,
        'unmatched_outputs': unmatched[0],
        'library_one_us': round(lib_us, 1),
        'executor': kind,
        'duration_s': opts.duration,
        'loadavg_1_5_15': [round(x, 2) for x in load],
    }
    cmd = ' '.join(shlex.quote(a) for a in [os.path.relpath(sys.executable, ROOT)]
                   + [os.path.relpath(__file__, ROOT)] + sys.argv[1:])
    print(f'command: {cmd}')
    print(f'machine: {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} '
          f'{load[2]:.2f} (1/5/15 min) at the end of the run')
    print(f'node : p50 {result["latency_p50_us"]} us, p99 {result["latency_p99_us"]} us, '
          f'max {result["latency_max_us"]} us, drops {result["drops"]} of {sent_measured}')
    print(f'echo : p50 {result["echo_p50_us"]} us, p99 {result["echo_p99_us"]} us, '
          f'max {result["echo_max_us"]} us, drops {result["echo_drops"]}')
    print(f'targets: added p50 {result["latency_p50_us"] - result["echo_p50_us"]:.1f} us '
          f'(<= library {lib_us:.1f} + 100 us); p99 {result["latency_p99_us"]:.1f} us '
          f'(<= echo p99 + 300 = {result["echo_p99_us"] + 300:.1f} us)')
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
