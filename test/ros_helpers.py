"""Shared helpers for the node tests: the ROS environment of ``scripts/env.sh``, starting the
installed executables the way ``ros2 run`` finds them (ament index ->
``<prefix>/lib/hybrid_robot_dynamics/<exe>``), and an rclpy side in the test process (its own
context, an executor thread, collecting subscriptions, bounded waits).

Every test run gets a ROS_DOMAIN_ID no other run on this machine holds
(:func:`hybrid_robot_dynamics.ros.isolation.private_domain_id`) and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, set here before any rclpy context exists.
"""

from __future__ import annotations

import contextlib
import functools
import os
import pathlib
import signal
import subprocess
import tempfile
import threading
import time
from typing import Callable

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from hybrid_robot_dynamics import default_model, inverse_dynamics_one, scenario_state
from hybrid_robot_dynamics.ros.isolation import isolate
import msg_helpers as conv

PKG = 'hybrid_robot_dynamics'
ROOT = pathlib.Path(__file__).resolve().parents[1]
INSTALL = ROOT / 'install'

DOMAIN_ID = int(isolate()['ROS_DOMAIN_ID'])

START_TIMEOUT_S = 20.0
"""Bound for a node to appear (a Python start with the ROS wheels takes ~0.5-1 s; CI is slow)."""

DEPTH = 1000
"""Queue depth of the test side's subscriptions (reliable, keep last DEPTH). A subscription
keeps only the last ``depth`` messages its executor has not taken yet: with the ROS default
of 10, a test process descheduled for 0.1 s on a busy machine loses outputs of a 100 Hz
stream, by design of KEEP_LAST, and a count of outputs fails for no fault of the node. 1000
rides out 10 s at 100 Hz, 1 s at 1 kHz; a test that collects more sets its own depth."""


def load() -> str:
    """The 1, 5 and 15 minute load averages, for failure and skip messages."""
    return ' '.join(f'{x:.1f}' for x in os.getloadavg())


def wait_until(predicate: Callable[[], object], timeout: float, what: str,
               poll: float = 0.002):
    """Poll ``predicate`` until it returns a truthy value (returned) or fail after ``timeout``
    seconds with ``what`` in the message."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f'timed out after {timeout:g} s waiting for {what} (load average '
                        f'{load()})')
        time.sleep(poll)


@functools.lru_cache(maxsize=1)
def ros_env() -> dict[str, str]:
    """The environment ``source scripts/env.sh`` gives (install/setup.bash + the venv's ROS
    wheels), plus this run's ROS_DOMAIN_ID and LOCALHOST discovery."""
    if not (INSTALL / 'setup.bash').is_file():
        pytest.fail(f'{INSTALL}/setup.bash not found: run `make build` first '
                    '(`make test` does that for you)')
    out = subprocess.run(
        ['bash', '-c', f'source {ROOT}/scripts/env.sh >/dev/null && env -0'],
        capture_output=True, check=True, timeout=60, cwd=ROOT).stdout
    env = dict(item.split('=', 1) for item in out.decode().split('\0') if '=' in item)
    env['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    return env


def package_prefix(env: dict[str, str] | None = None) -> pathlib.Path:
    """The package's install prefix, found like ament_index_python.get_package_prefix."""
    env = env or ros_env()
    for prefix in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        marker = pathlib.Path(prefix, 'share', 'ament_index', 'resource_index', 'packages', PKG)
        if prefix and marker.is_file():
            return pathlib.Path(prefix)
    pytest.fail(f'package {PKG} not found on AMENT_PREFIX_PATH '
                f'{env.get("AMENT_PREFIX_PATH")!r}: run `make build`')


def executable(name: str) -> pathlib.Path:
    """``<prefix>/lib/hybrid_robot_dynamics/<name>`` (what ``ros2 run`` executes)."""
    exe = package_prefix() / 'lib' / PKG / name
    if not (exe.is_file() and os.access(exe, os.X_OK)):
        pytest.fail(f'{exe} is not an installed executable: run `make build`')
    return exe


def params_file() -> pathlib.Path:
    """The installed ``share/hybrid_robot_dynamics/config/hybrid_robot.yaml``."""
    path = package_prefix() / 'share' / PKG / 'config' / 'hybrid_robot.yaml'
    if not path.is_file():
        pytest.fail(f'{path} missing: run `make build`')
    return path


class Process:
    """An installed executable in its own process; output goes to temporary files."""

    def __init__(self, name: str, *args: str, ros_args: tuple[str, ...] = (),
                 params: pathlib.Path | str | None | bool = True):
        self.name = name
        cmd = [str(executable(name)), *args, '--ros-args']
        if params is True:
            params = params_file()
        if params:
            cmd += ['--params-file', str(params)]
        cmd += list(ros_args)
        self.cmd = cmd
        self._out = tempfile.TemporaryFile()
        self._err = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(cmd, env=ros_env(), stdout=self._out, stderr=self._err,
                                     stdin=subprocess.DEVNULL)
        self.returncode: int | None = None

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> tuple[str, str]:
        texts = []
        for f in (self._out, self._err):
            f.seek(0)
            texts.append(f.read().decode(errors='replace'))
        return texts[0], texts[1]

    def wait(self, timeout: float) -> int:
        try:
            self.returncode = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            out, err = self.output()
            self.kill()
            pytest.fail(f'{self.name} did not exit within {timeout:g} s\nstdout:\n{out}\n'
                        f'stderr:\n{err}')
        return self.returncode

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """Send ``sig`` and wait for the exit status."""
        if self.alive():
            self.proc.send_signal(sig)
        return self.wait(timeout)

    def kill(self) -> None:
        if self.alive():
            self.proc.kill()
            self.proc.wait(timeout=10)


class RosSide:
    """rclpy in the test process: its own context and node, an executor thread, collecting
    subscriptions and a setpoint publisher. Use as a context manager."""

    def __init__(self, name: str = 'test_side'):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Condition()
        self.inbox: dict[str, list] = {}
        self.lost: dict[str, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.02)
            except Exception:  # noqa: BLE001 - context shut down under us
                if not self.context.ok():
                    return
                raise

    def subscribe(self, msg_type, topic: str, qos=None, key: str | None = None):
        """Collect every message on ``topic`` into ``inbox[key or topic]`` as
        ``(monotonic receive time, message)``. ``qos`` (a depth or a profile) defaults to
        reliable, keep last :data:`DEPTH`. Messages DDS reports lost on this subscription
        (a sample the publisher no longer holds when it is asked to resend it) are counted in
        ``lost[key]``."""
        from rclpy.event_handler import SubscriptionEventCallbacks

        key = key or topic
        with self._lock:
            self.inbox.setdefault(key, [])
            self.lost.setdefault(key, 0)

        def cb(msg, key=key):
            t = time.monotonic()
            with self._lock:
                self.inbox[key].append((t, msg))
                self._lock.notify_all()

        def on_lost(info, key=key):
            with self._lock:
                self.lost[key] += info.total_count_change
        events = SubscriptionEventCallbacks(message_lost=on_lost)
        return self.node.create_subscription(msg_type, topic, cb,
                                             DEPTH if qos is None else qos,
                                             event_callbacks=events)

    def count(self, key: str) -> int:
        with self._lock:
            return len(self.inbox.get(key, ()))

    def messages(self, key: str, start: int = 0) -> list:
        with self._lock:
            return [m for _, m in self.inbox.get(key, ())[start:]]

    def timed(self, key: str, start: int = 0) -> list:
        """``(monotonic receive time, message)`` from index ``start``."""
        with self._lock:
            return list(self.inbox.get(key, ())[start:])

    def wait_count(self, key: str, n: int, timeout: float, what: str = '') -> list:
        """Wait until ``inbox[key]`` holds at least ``n`` messages; return them all."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while len(self.inbox.get(key, ())) < n:
                left = deadline - time.monotonic()
                if left <= 0:
                    got = len(self.inbox.get(key, ()))
                    pytest.fail(f'timed out after {timeout:g} s waiting for {n} messages on '
                                f'{key} (got {got}; DDS reported {self.lost.get(key, 0)} '
                                f'lost; load average {load()}) {what}')
                self._lock.wait(left)
            return [m for _, m in self.inbox[key]]

    def wait_message(self, key: str, predicate, start: int, timeout: float, what: str):
        """The first message on ``key`` from index ``start`` that satisfies ``predicate``."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while True:
                for _, m in self.inbox.get(key, ())[start:]:
                    if predicate(m):
                        return m
                left = deadline - time.monotonic()
                if left <= 0:
                    pytest.fail(f'timed out after {timeout:g} s waiting for {what} on {key} '
                                f'({len(self.inbox.get(key, ()))} messages from index {start}; '
                                f'load average {load()})')
                self._lock.wait(left)

    def call(self, future, timeout: float = 10.0, what: str = 'a service response'):
        """Wait (bounded) for a future completed by the executor thread."""
        wait_until(future.done, timeout, what)
        return future.result()

    def close(self):
        self._stop.set()
        self._thread.join(timeout=5)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def assert_clean_exit(proc: Process, rc: int, allowed=(0,)) -> None:
    """Exit status in ``allowed`` and no Python traceback on stderr."""
    out, err = proc.output()
    assert rc in allowed, f'{proc.name} exited with {rc}\nstdout:\n{out}\nstderr:\n{err}'
    assert 'Traceback' not in err and 'Traceback' not in out, \
        f'{proc.name} printed a traceback\nstdout:\n{out}\nstderr:\n{err}'


# ---------------------------------------------------------------------------------------------
# The test side of one running node

MODEL = default_model()
TIMES = np.round(np.arange(0.0, 3.0001, 0.25), 10)
STATE = scenario_state('general', TIMES, MODEL.h)
SAMPLES = [tuple(tuple(getattr(STATE, f)[k].tolist()) for f in STATE.FIELDS)
           for k in range(len(TIMES))]
WAIT_S = 10.0


def close(actual, expected, tol=1e-12, what=''):
    a = np.asarray(actual, dtype=float)
    e = np.asarray(expected, dtype=float)
    assert a.shape == e.shape and np.allclose(a, e, rtol=0, atol=tol), \
        f'{what}: got {a.tolist()}\nexpected {e.tolist()}\n(tolerance {tol:g})'


class Link:
    """The test side of one running node: publish setpoints, match outputs by stamp."""

    def __init__(self, side):
        self.side = side
        # as deep as the node's setpoint subscription (keep last 100)
        self.pub = side.node.create_publisher(MultiDOFJointTrajectory, 'setpoint', 100)
        self.subs = [side.subscribe(Float64MultiArray, 'actuator_forces'),
                     side.subscribe(Float64MultiArray, 'actuator_powers'),
                     side.subscribe(JointState, 'actuator_states'),
                     side.subscribe(WrenchStamped, 'lock_torque'),
                     side.subscribe(JointTrajectory, 'actuator_trajectory'),
                     side.subscribe(DiagnosticArray, '/diagnostics')]
        self.seq = 0
        self.rejections = 0
        self.model = MODEL  # the model the node is expected to use
        self.lock = None  # the lock_torque message of the last exchange

    def wait_matched(self):
        wait_until(lambda: self.pub.get_subscription_count() >= 1
                      and all(s.get_publisher_count() >= 1 for s in self.subs),
                      START_TIMEOUT_S, 'the node to match setpoint and its outputs')
        # both ends of a match need not be ready at the same instant: exchange until a
        # setpoint gets through, then let the counts settle
        # a setpoint sent before the match completed on both ends may be lost: send until one
        # gets through; outputs of earlier ones (if any) arrive before it (ordered, reliable)
        for _ in range(40):  # bounded: 40 x 0.25 s
            msg = self.good()
            self.publish(msg)
            deadline = time.monotonic() + 0.25
            while time.monotonic() < deadline:
                if any(m.header.stamp == msg.header.stamp
                       for m in self.side.messages('actuator_states')):
                    break
                time.sleep(0.005)
            else:
                continue
            break
        else:
            pytest.fail('no setpoint got through to actuator_states within 10 s')
        self.flush()

    def flush(self):
        """Wait until every output topic has the same number of messages (one per setpoint)."""
        wait_until(lambda: self.side.count('actuator_forces')
                      == self.side.count('actuator_powers')
                      == self.side.count('actuator_states')
                      == self.side.count('lock_torque') > 0,
                      WAIT_S, 'output counts to agree')

    def stamp(self):
        self.seq += 1
        return Time(sec=1000 + self.seq, nanosec=self.seq)

    def good(self, k=3, dynamic=True, swap=False):
        msg = conv.setpoint_message([conv.setpoint_point(*SAMPLES[k], MODEL.h,
                                                         dynamic=dynamic)],
                                    'base_link', self.stamp())
        if swap:
            msg.joint_names.reverse()
            p = msg.points[0]
            p.transforms.reverse()
            p.velocities.reverse()
            p.accelerations.reverse()
        return msg

    def publish(self, msg):
        self.pub.publish(msg)

    def exchange(self, msg):
        """Publish a setpoint that must be accepted; return (forces, powers, states) for it
        (its lock_torque message is left in ``self.lock``)."""
        start = self.side.count('actuator_states')
        f0 = self.side.count('actuator_forces')
        p0 = self.side.count('actuator_powers')
        l0 = self.side.count('lock_torque')
        assert f0 == start == p0 == l0, 'output topics out of step before the exchange'
        self.publish(msg)
        st = self.side.wait_message(
            'actuator_states', lambda m: m.header.stamp == msg.header.stamp, start, WAIT_S,
            f'actuator_states with stamp {msg.header.stamp}')
        states = self.side.messages('actuator_states', start)
        assert states[0] is st, \
            f'an earlier setpoint produced output: first state stamp {states[0].header.stamp}'
        forces = self.side.wait_count('actuator_forces', start + 1, WAIT_S)[start]
        powers = self.side.wait_count('actuator_powers', start + 1, WAIT_S)[start]
        self.lock = self.side.wait_count('lock_torque', start + 1, WAIT_S)[start]
        assert self.lock.header.stamp == msg.header.stamp, 'lock_torque of another setpoint'
        return forces, powers, st

    def reject(self, msg, field):
        """Publish a bad setpoint: a diagnostic names ``field``; a following good setpoint is
        the first to produce output."""
        d0 = self.side.count('/diagnostics')
        self.rejections += 1
        n = self.rejections
        self.publish(msg)
        diag = self.side.wait_message(
            '/diagnostics', lambda m: diag_value(m, 'rejection count') == str(n), d0, WAIT_S,
            f'diagnostics counting rejection {n} ({field})')
        assert diag_value(diag, 'last rejection field') == field, \
            f'diagnostic names {diag_value(diag, "last rejection field")!r}, expected ' \
            f'{field!r}: {diag_value(diag, "last rejection reason")}'
        good = self.good(k=5)
        forces, _, _ = self.exchange(good)
        close(forces.data, inverse_dynamics_one(self.model, *SAMPLES[5]).force,
              what='forces after a rejected setpoint')
        return diag


def stamp_ns(msg) -> int:
    """``msg.header.stamp`` in ns."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def assert_none_stamped_after(side: RosSide, key: str, diag, absence_s: float,
                              what: str) -> None:
    """No message on ``key`` stamped after ``diag`` -- a diagnostics message the node
    published once a change had taken effect -- within ``absence_s``. Messages published
    before it may still arrive meanwhile (a busy machine delays them, and the test's executor
    may take the diagnostics before an older message of another topic): they are told apart
    by their stamps (the node's clock), not by a pause that hopes they have arrived."""
    since = stamp_ns(diag)
    time.sleep(absence_s)  # the caller's documented bound: several output periods
    late = [stamp_ns(m) - since for m in side.messages(key) if stamp_ns(m) > since]
    assert not late, f'{what}: {len(late)} messages on {key} stamped up to ' \
        f'{max(late) * 1e-9:.3f} s after the change'


def diag_value(arr, key):
    for status in arr.status:
        for kv in status.values:
            if kv.key == key:
                return kv.value
    return None




@contextlib.contextmanager
def running_node(test_name: str, *args: str, ros_args: tuple[str, ...] = ()):
    """Start the installed node, match it, yield a :class:`Link`; at the end stop it with
    SIGINT and check it was alive and exits cleanly."""
    with RosSide(test_name) as side:
        proc = Process('inverse_dynamics_node', *args, ros_args=ros_args)
        link = Link(side)
        link.proc = proc
        try:
            link.wait_matched()
            yield link
        finally:
            alive = proc.alive()
            rc = proc.stop()
            assert_clean_exit(proc, rc)
            assert alive, 'the node died during the tests'


def attach_parameter_client(link: Link):
    """Give ``link`` an ``AsyncParameterClient`` of the running node (``link.client``), with
    its services available -- what ``ros2 param`` talks to."""
    from rclpy.parameter_client import AsyncParameterClient

    link.client = AsyncParameterClient(link.side.node, 'inverse_dynamics')
    assert link.client.wait_for_services(timeout_sec=START_TIMEOUT_S), \
        'parameter services of /inverse_dynamics not available'
    return link.client


def restore_defaults(link: Link, node_parameters: bool = False) -> None:
    """Set the declared defaults of every model parameter (and, with ``node_parameters``, of
    every writable node parameter) in one atomic set; ``link.model`` back to the default."""
    from rclpy.parameter import Parameter

    from hybrid_robot_dynamics.params import NODE_PARAMETERS, defaults

    values = defaults()
    if node_parameters:
        values.update({p.name: p.default for p in NODE_PARAMETERS if not p.read_only})
    res = link.side.call(link.client.set_parameters_atomically(
        [Parameter(n, value=v) for n, v in values.items()]), what='restoring defaults')
    assert res.result.successful, res.result.reason
    link.model = MODEL


def wait_node(side, name, proc):
    """Wait until the node ``name`` of the process ``proc`` is in the graph ``side`` sees;
    fail at once, with its output, if the process has exited."""
    def up():
        if not proc.alive():
            out, err = proc.output()
            pytest.fail(f'{proc.name} exited early ({proc.proc.returncode})\n{out}\n{err}')
        return name in side.node.get_node_names()
    wait_until(up, START_TIMEOUT_S, f'node {name} in the graph', poll=0.02)
