"""Simulated time (``use_sim_time`` true) and a simulator that crashes: ``/clock`` and the
setpoints stop together. The input watchdog, the hold timer and the diagnostics period run on
the steady clock, so the node still times out, holds the static forces and publishes
diagnostics; stamps and the reported input age stay on the ROS clock (frozen at the last
``/clock``)."""

from __future__ import annotations

import threading
import time

import pytest
from builtin_interfaces.msg import Time
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

import ros_helpers as rh
from hybrid_robot_dynamics import inverse_dynamics_one
from ros_helpers import MODEL, SAMPLES, close, diag_value

ZERO = (0.0, 0.0, 0.0)
SIM_START_NS = 500 * 1_000_000_000
TICK_NS = 10_000_000  # /clock at 100 Hz of wall time, 1x real time
WINDOW_S = 3.0  # diagnostics are counted over this long with /clock stopped


def ns_to_time(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_ns(t) -> int:
    return t.sec * 1_000_000_000 + t.nanosec


class SimClock:
    """A test-side simulator clock: publishes ``/clock`` every TICK_NS of wall time until
    :meth:`stop` (the crash)."""

    def __init__(self, node):
        self.pub = node.create_publisher(Clock, '/clock', 10)
        self.now_ns = SIM_START_NS
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            with self._lock:
                self.now_ns += TICK_NS
                self.pub.publish(Clock(clock=ns_to_time(self.now_ns)))
            time.sleep(TICK_NS * 1e-9)

    def now(self) -> int:
        with self._lock:
            return self.now_ns

    def stop(self) -> int:
        """Stop publishing; the last published time (ns)."""
        self._stop.set()
        self._thread.join(timeout=5)
        return self.now_ns


@pytest.fixture(scope='module', params=['events', 'single'])
def link(request):
    with rh.running_node('test_node_simtime', '--executor', request.param,
                         ros_args=('-p', 'use_sim_time:=true')) as link:
        rh.attach_parameter_client(link)
        res = link.side.call(link.client.set_parameters(
            [Parameter('on_timeout', value='hold_static')]))
        assert res.results[0].successful, res.results[0].reason
        yield link


def test_crashed_simulator_times_out_holds_and_reports(link):
    side = link.side
    clock = SimClock(side.node)
    try:
        k = 6
        # the node has seen /clock advance, then a steady input at ~50 Hz, stamped with
        # simulated time
        side.wait_message('/diagnostics', lambda m: time_ns(m.header.stamp) > SIM_START_NS,
                          0, 10.0,
                          'diagnostics stamped with simulated time')
        last = None
        for _ in range(20):
            msg = link.good(k)
            msg.header.stamp = ns_to_time(clock.now())
            s0 = side.count('actuator_states')
            link.publish(msg)  # (not link.exchange: hold outputs may come in between)
            side.wait_message('actuator_states',
                              lambda m, st=msg.header.stamp: m.header.stamp == st, s0, 5.0,
                              'the output of a setpoint stamped with simulated time')
            last = msg.header.stamp
            time.sleep(0.02)  # input pacing
        d0 = side.count('/diagnostics')
        n0 = side.count('actuator_forces')
        frozen = clock.stop()  # the simulator crashes: no /clock, no setpoints
    finally:
        clock.stop()
    diag = side.wait_message('/diagnostics', lambda m: diag_value(m, 'timed out') == 'true',
                             d0, 5.0, 'a timeout with /clock stopped')
    assert 'holding the static forces' in diag.status[0].message, diag.status[0].message
    G, _, _, q, _, _ = SAMPLES[k]
    static = inverse_dynamics_one(MODEL, G, ZERO, ZERO, q, ZERO, ZERO).force
    forces = side.wait_count('actuator_forces', n0 + 10, 5.0, 'hold_static with /clock stopped')
    for m in forces[n0:n0 + 10]:
        close(m.data, static, what='hold_static forces under a stopped /clock')
    # stamps and the input age on the ROS clock, which stays at the last /clock
    s0 = side.count('actuator_states')
    state = side.wait_count('actuator_states', s0 + 1, 5.0)[s0]
    assert time_ns(state.header.stamp) == frozen, \
        f'hold stamp {time_ns(state.header.stamp)} is not the last /clock {frozen}'
    # diagnostics keep their period (1 s) with the clock stopped: over WINDOW_S, at least
    # two and at most WINDOW_S + 2 (one tick more, and one delivered late from before), not a
    # burst; counted, not timed between two arrivals (a busy machine delays one of them)
    d1 = side.count('/diagnostics')
    t1 = time.monotonic()
    side.wait_count('/diagnostics', d1 + 2, WINDOW_S, 'periodic diagnostics with /clock '
                    'stopped')
    time.sleep(max(0.0, t1 + WINDOW_S - time.monotonic()))
    diags = [m for t, m in side.timed('/diagnostics', d1) if t <= t1 + WINDOW_S]
    assert len(diags) <= WINDOW_S + 2, \
        f'{len(diags)} diagnostics in {WINDOW_S:g} s: not the 1 s period'
    for m in diags:
        assert time_ns(m.header.stamp) == frozen, 'diagnostics not stamped on the ROS clock'
        age = float(diag_value(m, 'input age (s)'))
        assert age == pytest.approx((frozen - time_ns(last)) * 1e-9, abs=1e-6), \
            f'input age {age} is not last /clock - last setpoint stamp'
        assert diag_value(m, 'timed out') == 'true'
