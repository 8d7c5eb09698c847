"""The installed ``actuator_controller`` over DDS against absurd but well-formed inputs and
hostile sizes: strokes outside the cylinder, speeds and forces beyond plausible bounds and
gains that would ask for more than 1e9 N are refused, counted and named (field, value), and
nothing but six finite, plausible values is ever published; a flood of huge ``joint_states``
costs each callback a bounded time (normal measurements keep getting their commands) and
SIGINT in the middle of it ends the controller as promptly as when idle."""

from __future__ import annotations

import math
import signal
import threading
import time

import numpy as np
import pytest
import ros_helpers as rh
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hybrid_robot_dynamics import default_model
from hybrid_robot_dynamics.interface import ACTUATOR_NAMES

WAIT_S = 15.0
MODEL = default_model()
LO, HI = -MODEL.l1, MODEL.l2 - MODEL.l1


def joint_state(stamp_ns, pos, vel, eff=None, names=ACTUATOR_NAMES):
    m = JointState()
    m.header.stamp.sec = stamp_ns // 1_000_000_000
    m.header.stamp.nanosec = stamp_ns % 1_000_000_000
    m.name = list(names)
    m.position = [float(x) for x in pos]
    m.velocity = [float(x) for x in vel]
    if eff is not None:
        m.effort = [float(x) for x in eff]
    return m


def status(arr):
    for st in arr.status:
        if st.name.endswith('actuator controller'):
            return st, {kv.key: kv.value for kv in st.values}
    return None, None


def wait_diag(side, predicate, start, what, timeout=WAIT_S):
    def ok(arr):
        st, kv = status(arr)
        return st is not None and predicate(st, kv)
    return status(side.wait_message('/diagnostics', ok, start, timeout, what))


@pytest.fixture(scope='module')
def side():
    with rh.RosSide('test_controller_dds_inputs') as side:
        side.subscribe(DiagnosticArray, '/diagnostics', qos=1000)
        side.subscribe(Float64MultiArray, 'actuator_commands', qos=1000)
        yield side


class Controller:
    """The installed controller and the test's two input publishers."""

    def __init__(self, side, *ros_args):
        # a long input_timeout_s: one reference serves the whole test (the stale reference is
        # another test's subject, and a loaded machine must not make it one here)
        self.side = side
        self.proc = rh.Process('actuator_controller', params=False,
                               ros_args=('-p', 'input_timeout_s:=60.0', *ros_args))
        self.ref = side.node.create_publisher(JointState, 'actuator_states', 10)
        self.meas = side.node.create_publisher(JointState, 'joint_states', 100)
        rh.wait_node(side, 'actuator_controller', self.proc)
        rh.wait_until(lambda: self.ref.get_subscription_count() >= 1
                      and self.meas.get_subscription_count() >= 1, WAIT_S, 'matches')
        rh.wait_until(lambda: any(p.node_name == 'actuator_controller' for p in
                                  side.node.get_publishers_info_by_topic(
                                      '/actuator_commands')), WAIT_S, 'command publisher')

    def first_command(self, ref_msg, meas_msg):
        """Publish the reference, then measurements until a command comes (the reference
        may still be on its way: bounded retries)."""
        c0 = self.side.count('actuator_commands')
        self.ref.publish(ref_msg)
        for _ in range(100):
            self.meas.publish(meas_msg)
            try:
                rh.wait_until(lambda: self.side.count('actuator_commands') > c0, 0.1, 'cmd')
                return np.array(self.side.messages('actuator_commands')[-1].data)
            except pytest.fail.Exception:
                continue
        pytest.fail('no command')

    def close(self, sig=signal.SIGINT):
        self.side.node.destroy_publisher(self.ref)
        self.side.node.destroy_publisher(self.meas)
        t0 = time.monotonic()
        rc = self.proc.stop(sig)
        took = time.monotonic() - t0
        rh.assert_clean_exit(self.proc, rc)
        assert 'internal error' not in ''.join(self.proc.output()), self.proc.output()[1]
        return took


Z = np.zeros(6)


@pytest.mark.parametrize('topic, part, leg, value, field, needle', [
    ('joint_states', 'position', 0, 1e300, 'joint_states.position', 'outside the cylinder'),
    ('joint_states', 'position', 4, LO - 1e-6, 'joint_states.position', 'outside the cylinder'),
    ('joint_states', 'velocity', 2, -50.0, 'joint_states.velocity', 'max_input_speed'),
    ('actuator_states', 'position', 5, HI + 1e-6, 'actuator_states.position',
     'outside the cylinder'),
    ('actuator_states', 'velocity', 1, 1e300, 'actuator_states.velocity', 'max_input_speed'),
    ('actuator_states', 'effort', 3, -1e300, 'actuator_states.effort', 'plausible force'),
])
def test_absurd_inputs_are_refused_and_named(side, topic, part, leg, value, field, needle):
    ctl = Controller(side)
    c_start = side.count('actuator_commands')
    try:
        good = ctl.first_command(joint_state(1, Z, Z, np.full(6, 50.0)), joint_state(2, Z, Z))
        np.testing.assert_allclose(good, 50.0)
        vals = {'position': Z.copy(), 'velocity': Z.copy(), 'effort': np.full(6, 50.0)}
        vals[part][leg] = value
        d0 = side.count('/diagnostics')
        c0 = side.count('actuator_commands')
        if topic == 'joint_states':
            ctl.meas.publish(joint_state(3, vals['position'], vals['velocity']))
            counter = 'measurements refused'
        else:
            ctl.ref.publish(joint_state(3, vals['position'], vals['velocity'], vals['effort']))
            counter = 'references refused'
        st, kv = wait_diag(side, lambda st, kv: kv[counter] == '1', d0, 'the refusal')
        assert st.level == DiagnosticStatus.WARN and 'input refused' in st.message, st.message
        assert kv['last refusal field'] == field, kv
        assert needle in kv['last refusal reason'] and f'actuator_{"ABCDEF"[leg]}' in \
            kv['last refusal reason'], kv
        assert repr(value)[:6] in kv['last refusal value'] or f'{value:g}'[:6] in \
            kv['last refusal value'], kv
        if topic == 'joint_states':
            time.sleep(0.2)
            assert side.count('actuator_commands') == c0, 'a refused measurement was commanded'
        # the last good input stays in use
        c1 = side.count('actuator_commands')
        ctl.meas.publish(joint_state(4, Z, Z))
        again = np.array(side.wait_count('actuator_commands', c1 + 1, WAIT_S)[c1].data)
        np.testing.assert_allclose(again, good)
    finally:
        ctl.close()
    for m in side.messages('actuator_commands', c_start):
        assert len(m.data) == 6 and np.isfinite(m.data).all() and np.abs(m.data).max() <= 1e9


def test_a_command_beyond_1e9_newton_is_never_published(side):
    """kp 1e12 N/m: one centimetre of error asks for 1e10 N (the old controller published
    2e304 N for a stroke of 1e300 m). The computed command is refused (ERROR, named), the
    pd_hold command -- refused as well -- gives way to the last good one."""
    ctl = Controller(side, '-p', 'kp:=[1.0e12]', '-p', 'kd:=[0.0]')
    c_start = side.count('actuator_commands')
    try:
        f = np.full(6, 30.0)
        good = ctl.first_command(joint_state(1, Z, Z, f), joint_state(2, Z, Z))
        np.testing.assert_allclose(good, 30.0)
        d0 = side.count('/diagnostics')
        c0 = side.count('actuator_commands')
        ctl.meas.publish(joint_state(3, np.full(6, 0.01), Z))
        held = np.array(side.wait_count('actuator_commands', c0 + 1, WAIT_S)[c0].data)
        np.testing.assert_array_equal(held, good)
        st, kv = wait_diag(side, lambda st, kv: kv['commands refused'] == '1', d0, 'refusal')
        assert st.level == DiagnosticStatus.ERROR and 'computed command refused' in st.message
        assert kv['last refusal field'] == 'actuator_commands.data', kv
        assert 'beyond +-1e+09 N' in kv['last refusal reason'], kv
        assert kv['reference state'] == 'held', kv
        # back to a plausible error: tracking, OK
        d1 = side.count('/diagnostics')
        ctl.meas.publish(joint_state(4, Z, Z))
        wait_diag(side, lambda st, kv: st.level == DiagnosticStatus.OK, d1, 'OK again')
    finally:
        ctl.close()
    for m in side.messages('actuator_commands', c_start):
        assert len(m.data) == 6 and np.isfinite(m.data).all() and np.abs(m.data).max() <= 1e9


HUGE_NAMES = 4_000_000
"""Names in one hostile ``joint_states`` (32 MB serialized): decoding it into Python strings
held the old controller's callback for about 2 s (2e6 names: 0.9 s at load 10)."""


def max_gap(times):
    return float(np.max(np.diff(times))) if len(times) > 1 else math.inf


def test_huge_messages_cost_a_bounded_callback_and_sigint_stays_prompt(side):
    ctl = Controller(side)
    try:
        huge = serialize_message(JointState(name=['x'] * HUGE_NAMES))
        # as many bytes, cheap to decode (one copy into an array): what the transport costs
        bulky = serialize_message(JointState(name=list(ACTUATOR_NAMES),
                                             position=[0.0] * (HUGE_NAMES + 1)))
        assert abs(len(bulky) - len(huge)) < 0.01 * len(huge)
        ctl.first_command(joint_state(1, Z, Z, Z), joint_state(2, Z, Z))
        stop = threading.Event()
        sent = []

        def stream():  # normal measurements at about 100 Hz, stamps on
            k = 10
            while not stop.is_set():
                k += 1
                ctl.meas.publish(joint_state(k, Z, Z))
                ctl.ref.publish(joint_state(k, Z, Z, Z))
                sent.append(time.monotonic())
                time.sleep(0.01)
        th = threading.Thread(target=stream, daemon=True)
        th.start()

        def commands_during(seconds, flood):
            """Receive times of the commands over ``seconds`` of ``flood``, with the window's
            start and end (so that a window without commands has one gap of its length)."""
            c0 = side.count('actuator_commands')
            t_start = time.monotonic()
            t_end = t_start + seconds
            n = 0
            while time.monotonic() < t_end:
                if flood is not None:
                    ctl.meas.publish(flood)
                    n += 1
                time.sleep(0.25)
            with side._lock:
                times = [t for t, _ in side.inbox['actuator_commands'][c0:]]
            return [t_start, *times, max(time.monotonic(), *times)], n
        base, _ = commands_during(3.0, bulky)
        d0 = side.count('/diagnostics')
        flooded, n_huge = commands_during(3.0, huge)
        _, kv = wait_diag(side, lambda st, kv: int(kv['measurements refused']) >= 1, d0,
                          'the huge messages refused')
        # SIGINT in the middle of the flood
        stop.set()
        th.join(timeout=5)
        for _ in range(3):
            ctl.meas.publish(huge)
        t_flood = ctl.close()
    except BaseException:
        stop.set()
        if ctl.proc.alive():
            ctl.proc.kill()
        raise
    idle = Controller(side)
    t_idle = idle.close()
    gap_base, gap_flood = max_gap(base), max_gap(flooded)
    figures = {'huge messages sent': n_huge, 'bytes each': len(huge),
               'max command gap, cheap flood (s)': gap_base,
               'max command gap, huge-name flood (s)': gap_flood,
               'SIGINT to exit, flood (s)': t_flood, 'SIGINT to exit, idle (s)': t_idle}
    print(figures)
    # each huge message costs the callback a length check: normal measurements keep getting
    # their commands as they do beside a flood of as many bytes that are cheap to decode
    # (the old controller's gap was one decode of the names: 2 s), and SIGINT ends the
    # controller as fast as when idle (no callback holds it)
    assert gap_flood <= 1.5 * gap_base + 0.1, figures
    assert t_flood <= t_idle + 0.5, figures
    assert 'longer than 65536 bytes' in kv['last refusal reason'], kv
