"""``input_timeout_s`` with ``on_timeout`` = ``stop`` and = ``hold_static`` (switched live on one
node). Absence checks wait a documented bound: ABSENCE_S, several times the 0.1 s timeout and
the 25 ms watchdog period."""

from __future__ import annotations

import time

import pytest
from rclpy.parameter import Parameter

import ros_helpers as rh
from hybrid_robot_dynamics import inverse_dynamics_one
from ros_helpers import MODEL, SAMPLES, close, diag_value

ABSENCE_S = 0.4
ZERO = (0.0, 0.0, 0.0)


@pytest.fixture(scope='module')
def link():
    with rh.running_node('test_node_timeout') as link:
        rh.attach_parameter_client(link)
        yield link


def set_param(link, name, value):
    res = link.side.call(link.client.set_parameters([Parameter(name, value=value)]))
    assert res.results[0].successful, res.results[0].reason


def wait_timed_out(link, d0, value='true'):
    return link.side.wait_message(
        '/diagnostics', lambda m: diag_value(m, 'timed out') == value, d0, 5.0,
        f'diagnostics with timed out = {value}')


def test_stop_publishes_nothing_and_warns(link):
    set_param(link, 'on_timeout', 'stop')
    link.exchange(link.good(3))
    n = link.side.count('actuator_forces')
    d0 = link.side.count('/diagnostics')
    diag = wait_timed_out(link, d0)
    assert diag.status[0].level == b'\x01', 'timeout is not WARN'
    assert 'publishing nothing' in diag.status[0].message
    time.sleep(ABSENCE_S)  # documented bound: ABSENCE_S >> timeout + watchdog period
    assert link.side.count('actuator_forces') == n, 'output after the timeout in stop mode'
    d1 = link.side.count('/diagnostics')
    forces, _, _ = link.exchange(link.good(5))
    close(forces.data, inverse_dynamics_one(MODEL, *SAMPLES[5]).force, what='after timeout')
    link.side.wait_message('/diagnostics', lambda m: m.status[0].level == b'\x00', d1, 5.0,
                           'diagnostics back to OK')


def test_hold_static_publishes_gravity_forces_at_last_pose(link):
    set_param(link, 'on_timeout', 'hold_static')
    k = 6
    # a steady input at ~50 Hz sets the "last input rate"
    for _ in range(15):
        link.exchange(link.good(k))
        time.sleep(0.02)  # input pacing
    d0 = link.side.count('/diagnostics')
    n0 = link.side.count('actuator_forces')
    diag = wait_timed_out(link, d0)
    assert diag.status[0].level == b'\x01'
    assert 'holding the static forces' in diag.status[0].message
    msgs = link.side.wait_count('actuator_forces', n0 + 10, 5.0, 'holding static forces')
    G, _, _, q, _, _ = SAMPLES[k]
    static = inverse_dynamics_one(MODEL, G, ZERO, ZERO, q, ZERO, ZERO).force
    for m in msgs[n0:n0 + 10]:
        close(m.data, static, what='hold_static forces')
    powers = link.side.wait_count('actuator_powers', n0 + 10, 5.0)
    for m in powers[n0:n0 + 10]:
        close(m.data, [0.0] * 6, what='hold_static powers')
    static_lock = inverse_dynamics_one(MODEL, G, ZERO, ZERO, q, ZERO, ZERO).lock_torque
    assert abs(static_lock) > 1.0  # tau_lock is not zero at rest
    locks = link.side.wait_count('lock_torque', n0 + 10, 5.0)
    for m in locks[n0:n0 + 10]:
        close([m.wrench.torque.z], [static_lock], what='hold_static tau_lock')
        assert m.header.frame_id == 'base_link'
    times = [t for t, _ in link.side.inbox['actuator_forces'][n0:n0 + 10]]
    period = (times[-1] - times[0]) / 9
    assert 0.005 < period < 0.2, f'hold period {period:.4f} s is not near the input rate'
    # switching to stop while holding ends the hold
    set_param(link, 'on_timeout', 'stop')
    time.sleep(0.1)  # let an in-flight hold output arrive
    n1 = link.side.count('actuator_forces')
    time.sleep(ABSENCE_S)  # documented bound, as above
    assert link.side.count('actuator_forces') == n1, 'still holding after on_timeout := stop'
    link.flush()
    forces, _, _ = link.exchange(link.good(2))
    close(forces.data, inverse_dynamics_one(MODEL, *SAMPLES[2]).force, what='after hold')
