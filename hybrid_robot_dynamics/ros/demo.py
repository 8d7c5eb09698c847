"""``make demo``: the node and the setpoint publisher as separate processes, one pass of the
``general`` scenario, ``out/demo.csv`` + ``out/demo.png`` + a summary.

Run it in the ROS environment (``source scripts/env.sh`` after ``make build``)::

    python -m hybrid_robot_dynamics.ros.demo [--out out] [--rate-hz 100.0]

It starts the installed ``inverse_dynamics_node`` (``--params-file`` the installed
``config/hybrid_robot.yaml``), waits until its outputs are matched, starts
``setpoint_publisher`` (scenario general, loop false, rate_hz 100.0, waiting for the node's
subscription), collects ``actuator_states``, ``actuator_powers`` and ``lock_torque`` for the
whole pass (301 samples at 100 Hz), writes the CSV of ``doc/model.md`` (t = setpoint stamp -
first stamp) with ``tau_lock`` last, the plot and the summary, checks the forces and tau_lock
against the library, and stops both with SIGINT.
Exit status 0 on success.
"""

from __future__ import annotations

import argparse
import pathlib
import signal
import subprocess
import sys
import threading
import time

import numpy as np

from .isolation import isolate

PKG = 'hybrid_robot_dynamics'


def _installed(name: str) -> tuple[pathlib.Path, pathlib.Path]:
    """(executable, params file) found through the ament index, as ``ros2 run`` does."""
    from .runtime import installed_executable
    exe = installed_executable(name, 'demo')
    return exe, exe.parents[2] / 'share' / PKG / 'config' / 'hybrid_robot.yaml'


def _wait(pred, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeout:g} s waiting for {what}')
        time.sleep(0.01)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', default='out', help='output directory (default out)')
    parser.add_argument('--rate-hz', type=float, default=100.0,
                        help='setpoint rate (default 100.0: t = 0, 0.01, ..., 3 s)')
    parser.add_argument('--timeout', type=float, default=60.0,
                        help='bound on the whole run, s (default 60)')
    opts = parser.parse_args(argv)

    env = dict(isolate(keep_user_domain=True))  # this process too; clear of other runs

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile

    from .. import interface, report
    from ..dynamics import PlatformState, inverse_dynamics
    from ..model import model_from_file
    from ..trajectories import scenario_state
    from .qos import endpoint
    from .runtime import BackgroundSpin

    node_exe, params = _installed('inverse_dynamics_node')
    pub_exe, _ = _installed('setpoint_publisher')
    n_expected = int(round(3.0 * opts.rate_hz)) + 1

    rclpy.init(args=['demo'])
    node = rclpy.create_node('demo_listener')
    qos = QoSProfile(depth=max(1000, 2 * n_expected))
    states: list = []
    powers: list = []
    locks: list = []
    lock = threading.Lock()

    def on_states(m):
        with lock:
            states.append(m)

    def on_powers(m):
        with lock:
            powers.append(m)

    def on_lock(m):
        with lock:
            locks.append(m)

    def subscribe(topic, callback):
        cls, name, profile = endpoint(topic)
        profile.depth = qos.depth  # keep the whole pass
        return node.create_subscription(cls, name, callback, profile)

    s1 = subscribe(interface.ACTUATOR_STATES, on_states)
    s2 = subscribe(interface.ACTUATOR_POWERS, on_powers)
    s3 = subscribe(interface.LOCK_TORQUE, on_lock)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = BackgroundSpin(executor)
    procs: list[subprocess.Popen] = []
    status = 1
    try:
        print(f'demo: ROS_DOMAIN_ID={env.get("ROS_DOMAIN_ID")}; starting {node_exe.name}')
        procs.append(subprocess.Popen([str(node_exe), '--ros-args', '--params-file',
                                       str(params)], env=env, stdin=subprocess.DEVNULL))
        _wait(lambda: s1.get_publisher_count() >= 1 and s2.get_publisher_count() >= 1
              and s3.get_publisher_count() >= 1,
              opts.timeout, 'inverse_dynamics_node outputs')
        time.sleep(0.3)  # let the node's side of the match complete too
        print(f'demo: starting {pub_exe.name} (general, one pass at {opts.rate_hz:g} Hz)')
        procs.append(subprocess.Popen(
            [str(pub_exe), '--ros-args', '--params-file', str(params),
             '-p', 'scenario:=general', '-p', 'loop:=false',
             '-p', f'rate_hz:={float(opts.rate_hz)!r}', '-p', 'wait_for_subscribers:=1'],
            env=env, stdin=subprocess.DEVNULL))
        _wait(lambda: len(states) >= n_expected and len(powers) >= n_expected
              and len(locks) >= n_expected or any(p.poll() is not None for p in procs),
              opts.timeout, f'{n_expected} actuator_states, actuator_powers and lock_torque')
        if any(p.poll() is not None for p in procs):
            raise RuntimeError('a demo process exited early: '
                               + ', '.join(f'{p.args[0]} -> {p.returncode}' for p in procs))
        with lock:
            st = states[:n_expected]
            pw = powers[:n_expected]
            lk = locks[:n_expected]
        if [m.header.stamp for m in lk] != [m.header.stamp for m in st]:
            raise RuntimeError('lock_torque and actuator_states are out of step')
        stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                           for m in st], dtype=np.int64)
        t = (stamps - stamps[0]) / 1e9
        lam = np.array([m.position for m in st])
        vel = np.array([m.velocity for m in st])
        force = np.array([m.effort for m in st])
        power = np.array([m.data for m in pw])
        tau = np.array([m.wrench.torque.z for m in lk])
        out = pathlib.Path(opts.out)
        out.mkdir(parents=True, exist_ok=True)
        report.write_csv(str(out / 'demo.csv'), t, lam, vel, force, power,
                         extra=[('tau_lock', tau)])
        title = 'general scenario through inverse_dynamics_node (DDS)'
        report.plot(str(out / 'demo.png'), t, force, power, title)
        model = model_from_file(str(params))
        ref_state = scenario_state('general', t, model.h)
        ref = inverse_dynamics(model, ref_state)
        static = inverse_dynamics(model, PlatformState.at_rest(ref_state.position[:1],
                                                               ref_state.quaternion[:1]))
        print(report.summary_text(t, force, power, static.force[0], title))
        print(report.lock_text(t, tau, float(static.lock_torque[0]),
                               model.parameters['geometry.lower_first_axis']))
        dev = float(np.max(np.abs(force - ref.force)))
        dev_tau = float(np.max(np.abs(tau - ref.lock_torque)))
        print(f'max |f_node - f_library| over the pass = {dev:.3g} N, max |tau_node - '
              f'tau_library| = {dev_tau:.3g} N m (library batch on the stamps\' t grid)')
        print(f'wrote {out / "demo.csv"} ({len(t)} rows) and {out / "demo.png"}')
        status = 0 if dev < 1e-9 and dev_tau < 1e-9 else 1
        if status:
            print('demo: the node\'s forces differ from the library\'s', file=sys.stderr)
    except (TimeoutError, RuntimeError) as err:
        print(f'demo: {err}', file=sys.stderr)
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in reversed(procs):
            try:
                rc = p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                rc = p.wait()
            if rc != 0:
                print(f'demo: {p.args[0]} exited with {rc}', file=sys.stderr)
                status = status or 1
        spinner.stop()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
