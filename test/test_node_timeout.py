"""``input_timeout_s`` with ``on_timeout`` = ``stop`` and = ``hold_static`` (switched live on one
node). Absence checks wait a documented bound: ABSENCE_S, several times the 0.1 s timeout and
the 25 ms watchdog period."""

from __future__ import annotations

import itertools
import os
import signal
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
    # a steady input at ~40 Hz sets the "last input rate" (the node may be holding already:
    # it was timed out when on_timeout became hold_static)
    burst(link, k)
    d0 = link.side.count('/diagnostics')
    n0 = link.side.count('actuator_states')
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
    period = stamped_period(link.side.wait_count('actuator_states', n0 + 10, 5.0)[n0:n0 + 10])
    assert 0.005 < period < 0.2, f'hold period {period:.4f} s is not near the input rate'
    # switching to stop while holding ends the hold
    d1 = link.side.count('/diagnostics')
    set_param(link, 'on_timeout', 'stop')
    rh.assert_no_output_after(link, link.side.wait_message(
        '/diagnostics', lambda m: diag_value(m, 'on_timeout') == 'stop', d1, 5.0,
        'diagnostics with on_timeout stop'), ABSENCE_S, 'still holding after on_timeout := stop')
    link.flush()
    forces, _, _ = link.exchange(link.good(2))
    close(forces.data, inverse_dynamics_one(MODEL, *SAMPLES[2]).force, what='after hold')


def burst(link, k, n=15, pause_s=0.02):
    """``n`` accepted setpoints at about 1 / (pause_s + a round trip); the mean interval
    between their sends."""
    sent = []
    for _ in range(n):
        msg = link.good(k)
        s0 = link.side.count('actuator_states')
        sent.append(time.monotonic())
        link.publish(msg)  # (not link.exchange: hold outputs may come in between)
        link.side.wait_message('actuator_states',
                               lambda m, st=msg.header.stamp: m.header.stamp == st, s0,
                               rh.WAIT_S, 'the output of a setpoint of the burst')
        time.sleep(pause_s)  # input pacing
    return (sent[-1] - sent[0]) / (n - 1)


def stamped_period(states) -> float:
    """The mean interval (s) of held outputs by their stamps (the node's clock when it
    published them; the test's arrival times would add its own scheduling delays)."""
    return (rh.stamp_ns(states[-1]) - rh.stamp_ns(states[0])) * 1e-9 / (len(states) - 1)


def hold_period(link, n0, count=10):
    """The hold period from the stamps of the ``count`` held outputs from index ``n0``."""
    msgs = link.side.wait_count('actuator_states', n0 + count, 10.0, 'holding static forces')
    return stamped_period(msgs[n0:n0 + count]), msgs


def test_hold_rate_is_the_live_input_rate_after_a_gap(link):
    """The hold rate is the input rate measured while the stream was live: a gap (here 4 s of
    holding) between two bursts does not enter it."""
    set_param(link, 'on_timeout', 'hold_static')
    try:
        k = 6
        burst(link, k)
        d0 = link.side.count('/diagnostics')
        wait_timed_out(link, d0)
        time.sleep(4.0)  # the gap (holding meanwhile)
        link.flush()
        interval = burst(link, k)
        n0 = link.side.count('actuator_states')
        wait_timed_out(link, link.side.count('/diagnostics'))
        period, _ = hold_period(link, n0)
        # (2x: a loaded machine delays timer ticks; a gap in the average gives 4x and more)
        assert 0.5 * interval < period < 2.0 * interval, \
            f'hold period {period:.4f} s after a gap; the input interval was {interval:.4f} s'
    finally:
        set_param(link, 'on_timeout', 'stop')
        time.sleep(0.1)  # let an in-flight hold output arrive
        link.flush()


RATE_HZ = 100.0
PERIODS_PER_TIMEOUT = 10  # the node's rule: the timeout is at least 10 measured input periods


def stream(link, msgs, rate_hz):
    """Publish ``msgs`` at ``rate_hz`` on a deadline grid; the largest gap between two sends."""
    t0 = time.monotonic()
    sent = []
    for i, msg in enumerate(msgs):
        time.sleep(max(0.0, t0 + i / rate_hz - time.monotonic()))
        sent.append(time.monotonic())
        link.publish(msg)
    return max(b - a for a, b in itertools.pairwise(sent))


def live_stream_outputs(link, msgs, rate_hz, during=None):
    """Publish ``msgs`` at ``rate_hz`` (``during(i)`` called before the i-th send) and return
    ``(largest gap between two sends, outputs of the stream in order)``: the actuator_states
    from the output of the first setpoint to that of the last."""
    s0 = link.side.count('actuator_states')
    t0 = time.monotonic()
    sent = []
    for i, msg in enumerate(msgs):
        time.sleep(max(0.0, t0 + i / rate_hz - time.monotonic()))
        if during is not None:
            during(i)
        sent.append(time.monotonic())
        link.publish(msg)
    gap = max(b - a for a, b in itertools.pairwise(sent))
    first, last = msgs[0].header.stamp, msgs[-1].header.stamp
    link.side.wait_message('actuator_states', lambda m: m.header.stamp == last, s0, 10.0,
                           'the output of the last setpoint of the stream')
    states = link.side.messages('actuator_states', s0)
    begin = next(i for i, m in enumerate(states) if m.header.stamp == first)
    end = next(i for i, m in enumerate(states) if m.header.stamp == last)
    return gap, states[begin:end + 1]


def node_timeouts(link) -> list[str]:
    """The node's log lines of its timeouts so far (each names the effective timeout)."""
    return [line for line in link.proc.output()[1].splitlines() if 'no valid setpoint' in line]


def assert_only_setpoint_outputs(link, msgs, outputs, gap, what, logged=0):
    """Every output of the stream is a setpoint's; ``logged``: the node's timeouts logged
    before the stream (the failure shows those of the stream)."""
    stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in msgs}
    where = [i for i, m in enumerate(outputs)
             if (m.header.stamp.sec, m.header.stamp.nanosec) not in stamps]
    assert not where, f'{what}: {len(where)} outputs not of a setpoint (static forces) ' \
        f'within the live stream, at {where[:10]}; largest send gap {gap:.4f} s; load ' \
        f'average {rh.load()}; the node\'s timeouts: {node_timeouts(link)[logged:][:3]}'
    assert len(outputs) == len(msgs), f'{what}: {len(outputs)} outputs for {len(msgs)} setpoints'


@pytest.fixture
def tiny_timeout(link):
    """on_timeout hold_static with input_timeout_s 1e-6: the effective timeout is the
    node's rule alone (10 measured input periods; 0.1 s while unmeasured)."""
    set_param(link, 'on_timeout', 'hold_static')
    set_param(link, 'input_timeout_s', 1e-6)
    yield
    set_param(link, 'input_timeout_s', 0.1)
    set_param(link, 'on_timeout', 'stop')
    time.sleep(0.1)  # let an in-flight hold output arrive
    link.flush()


ATTEMPTS = 5
"""A stream test repeats an attempt in which the test's own sends stalled (on a busy machine);
after ATTEMPTS such attempts it is skipped, naming the gaps and the load."""


def skip_unsteady(gaps, rate_hz):
    pytest.skip(f'this machine did not let the test send a steady {rate_hz:g} Hz stream: '
                f'largest gaps between its sends {[round(g, 3) for g in gaps]} s in '
                f'{len(gaps)} attempts (a live stream has none above '
                f'{0.8 * PERIODS_PER_TIMEOUT / rate_hz:g} s), load average {rh.load()}')


STALL_S = 0.3
"""How long the node is stopped (SIGSTOP) in the middle of a 100 Hz stream: 30 input periods,
as a loaded machine may deschedule it; fewer than the 100 setpoints its queue keeps."""


def test_a_stall_of_the_node_is_not_a_gap_of_its_input(link, tiny_timeout):
    """The node is stopped for STALL_S while its input stays live at 100 Hz: afterwards it
    takes the setpoints that arrived meanwhile, and neither the stall nor that backlog (30
    setpoints at once) makes it time out or shrink its measured input period: no static
    forces within the stream. An attempt in which the test's own sends stalled is repeated."""
    pid = link.proc.proc.pid

    def stall(i):
        if i == 60:
            os.kill(pid, signal.SIGSTOP)
        elif i == 60 + round(STALL_S * RATE_HZ):
            os.kill(pid, signal.SIGCONT)
    gaps = []
    for _ in range(ATTEMPTS):
        msgs = [link.good(k % len(SAMPLES)) for k in range(200)]
        logged = len(node_timeouts(link))
        try:
            gap, outputs = live_stream_outputs(link, msgs, RATE_HZ, stall)
        finally:
            os.kill(pid, signal.SIGCONT)
        gaps.append(gap)
        if gap > 0.8 * PERIODS_PER_TIMEOUT / RATE_HZ:
            continue  # the test's sends stalled: not a live stream by the rule
        assert_only_setpoint_outputs(link, msgs, outputs, gap, 'the node stopped for '
                                     f'{STALL_S:g} s', logged)
        return
    skip_unsteady(gaps, RATE_HZ)


def test_a_burst_does_not_shrink_the_measured_period(link, tiny_timeout):
    """A live stream whose first 10 setpoints come at once (a sender catching up), then
    50 Hz: no static forces within it (the burst is not the stream's period)."""
    rate_hz = 50.0
    gaps = []
    for _ in range(ATTEMPTS):
        time.sleep(0.3)  # a timeout first: the stream starts a new stretch
        msgs = [link.good(k % len(SAMPLES)) for k in range(110)]
        logged = len(node_timeouts(link))
        burst = 10
        for msg in msgs[:burst]:
            link.publish(msg)
        gap, _ = live_stream_outputs(link, msgs[burst:], rate_hz)
        gaps.append(gap)
        if gap > 0.8 * PERIODS_PER_TIMEOUT / rate_hz:
            continue  # the test's sends stalled: not a live stream by the rule
        s0 = next(i for i, m in enumerate(link.side.messages('actuator_states'))
                  if m.header.stamp == msgs[0].header.stamp)
        everything = link.side.messages('actuator_states', s0)
        end = next(i for i, m in enumerate(everything) if m.header.stamp
                   == msgs[-1].header.stamp)
        assert_only_setpoint_outputs(link, msgs, everything[:end + 1], gap,
                                     f'a burst of {burst}, then {rate_hz:g} Hz', logged)
        return
    skip_unsteady(gaps, rate_hz)


def test_no_static_forces_once_the_stream_resumes(link, tiny_timeout):
    """Holding at about 1 kHz (the rate of the stream before), a stream resumes at 100 Hz:
    from its first output on, every output is a setpoint's -- a hold tick already due when
    the first setpoint is taken publishes nothing. RESUMPTIONS resumptions (before the fix,
    about one in ten published a static output)."""
    gaps = []
    for rep in range(RESUMPTIONS):
        fast = [link.good(3) for _ in range(60)]
        live_stream_outputs(link, fast, 1000.0)
        n0 = link.side.count('actuator_states')
        link.side.wait_count('actuator_states', n0 + 20, 5.0, 'held outputs')
        msgs = [link.good(k % len(SAMPLES)) for k in range(20)]
        logged = len(node_timeouts(link))
        gap, outputs = live_stream_outputs(link, msgs, RATE_HZ)
        gaps.append(gap)
        if gap > 0.8 * PERIODS_PER_TIMEOUT / RATE_HZ:
            continue  # the test's sends stalled: not a live stream by the rule
        assert_only_setpoint_outputs(link, msgs, outputs, gap, f'resumption {rep + 1}',
                                     logged)
    live = sum(g <= 0.8 * PERIODS_PER_TIMEOUT / RATE_HZ for g in gaps)
    if live < 0.8 * RESUMPTIONS:
        skip_unsteady(gaps, RATE_HZ)


RESUMPTIONS = 30


def test_timeout_below_the_input_period_never_interleaves(link):
    """input_timeout_s 1e-6 under a 100 Hz stream with hold_static: every output while the
    stream is live is a setpoint's (no static forces in between) and diagnostics stay OK.
    An attempt in which the test's own sends stalled beyond the rule's bound is repeated."""
    set_param(link, 'on_timeout', 'hold_static')
    set_param(link, 'input_timeout_s', 1e-6)
    try:
        gaps = []
        for attempt in range(ATTEMPTS):
            msgs = [link.good(k % len(SAMPLES)) for k in range(150)]
            stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in msgs}
            s0 = link.side.count('actuator_states')
            d0 = link.side.count('/diagnostics')
            gap = stream(link, msgs, RATE_HZ)
            last = msgs[-1].header.stamp
            link.side.wait_message('actuator_states',
                                   lambda m, last=last: m.header.stamp == last,
                                   s0, 10.0, 'the output of the last setpoint of the stream')
            timed = link.side.inbox['actuator_states'][s0:]
            states = [m for _, m in timed]
            gaps.append(gap)
            if gap > 0.8 * PERIODS_PER_TIMEOUT / RATE_HZ:
                continue  # the test's sends stalled: not a live stream by the rule
            # from the first setpoint's output (the node was holding before) to the last's
            first = msgs[0].header.stamp
            begin = next(i for i, m in enumerate(states) if m.header.stamp == first)
            end = next(i for i, m in enumerate(states) if m.header.stamp == last)
            foreign = [m.header.stamp for m in states[begin:end + 1]
                       if (m.header.stamp.sec, m.header.stamp.nanosec) not in stamps]
            where = [i - begin for i in range(begin, end + 1)
                     if (states[i].header.stamp.sec, states[i].header.stamp.nanosec)
                     not in stamps]
            log = [line for line in link.proc.output()[1].splitlines()[-5:]]
            assert not foreign, f'{len(foreign)} outputs not of a setpoint (static forces) ' \
                f'within the live stream, at {where}, e.g. stamped {foreign[0]}; ' \
                f'largest send gap {gap:.4f} s; node log {log}'
            assert end + 1 - begin == len(msgs), \
                f'{end + 1 - begin} outputs for {len(msgs)} setpoints'
            # diagnostics received while the stream's outputs were arriving
            first_t, last_t = timed[begin][0], timed[end][0]
            during = [m for t, m in link.side.inbox['/diagnostics'][d0:]
                      if first_t + 0.05 < t < last_t]
            assert during, 'no diagnostics during the 1.5 s stream'
            bad = [(m.status[0].level, m.status[0].message) for m in during
                   if m.status[0].level != b'\x00']
            assert not bad, f'diagnostics not OK while the stream was live: {bad[:3]}'
            return
        skip_unsteady(gaps, RATE_HZ)
    finally:
        set_param(link, 'input_timeout_s', 0.1)
        set_param(link, 'on_timeout', 'stop')
        time.sleep(0.1)  # let an in-flight hold output arrive
