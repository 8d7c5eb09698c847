"""``input_timeout_s`` with ``on_timeout`` = ``stop`` and = ``hold_static`` (switched live on one
node). Absence checks wait a documented bound: ABSENCE_S, several times the 0.1 s timeout and
the 25 ms watchdog period; held outputs published before a change, however late they arrive,
are told from those after it by their stamps.

The stream tests set ``input_timeout_s`` 1e-6, so the node's own rule decides (10 measured
input periods), and need a live stream at the node. A busy machine may not give one (the
test's sends stall, or its setpoints reach the node late): :class:`Stream` tells that apart
from a defect of the node, and :func:`attempts` repeats such an attempt, then skips naming
why."""

from __future__ import annotations

import itertools
import os
import re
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
    changed = link.side.wait_message('/diagnostics',
                                     lambda m: diag_value(m, 'on_timeout') == 'stop', d1, 5.0,
                                     'diagnostics with on_timeout stop')
    rh.assert_none_stamped_after(link.side, 'actuator_states', changed, ABSENCE_S,
                                 'still holding after on_timeout := stop')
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
ATTEMPTS = 5
"""A stream test repeats an attempt that did not have a live stream at the node (on a busy
machine: the test's own sends stalled, or its setpoints reached the node late); after
ATTEMPTS such attempts it is skipped, naming why and the load."""
TIMEOUT_LINE = re.compile(r'\[(\d+)\.(\d+)\] \[inverse_dynamics\]: no valid setpoint for (\S+) s')


def live_bound(rate_hz: float) -> float:
    """The largest gap between the test's sends that still makes a live stream by the rule."""
    return 0.8 * PERIODS_PER_TIMEOUT / rate_hz


def node_timeouts(link) -> list[tuple[int, float]]:
    """Every timeout the node has logged so far: (log time on the node's clock, ns; the
    effective timeout it fired with, s)."""
    return [(int(m[1]) * 1_000_000_000 + int(m[2].ljust(9, '0')[:9]), float(m[3]))
            for m in TIMEOUT_LINE.finditer(link.proc.output()[1])]


class Stream:
    """One attempt: ``lead`` published at once (a burst), then ``msgs`` at ``rate_hz`` on a
    deadline grid (``during(i)`` called before the i-th send); the outputs from that of the
    first setpoint to that of the last, the largest gap between the grid's sends, their
    times (system clock, ns) and the timeouts the node logged meanwhile."""

    def __init__(self, link, msgs, rate_hz, during=None, lead=()):
        self.link, self.rate_hz = link, rate_hz
        self.msgs = [*lead, *msgs]
        logged = len(node_timeouts(link))
        s0 = link.side.count('actuator_states')
        for msg in lead:
            link.publish(msg)
        t0 = time.monotonic()
        sent, self.sent_ns = [], []
        for i, msg in enumerate(msgs):
            time.sleep(max(0.0, t0 + i / rate_hz - time.monotonic()))
            if during is not None:
                during(i)
            sent.append(time.monotonic())
            self.sent_ns.append(time.time_ns())
            link.publish(msg)
        self.gap = max((b - a for a, b in itertools.pairwise(sent)), default=0.0)
        first, last = self.msgs[0].header.stamp, self.msgs[-1].header.stamp
        link.side.wait_message('actuator_states', lambda m: m.header.stamp == last, s0, 10.0,
                               'the output of the last setpoint of the stream')
        timed = link.side.timed('actuator_states', s0)
        begin = next(i for i, (_, m) in enumerate(timed) if m.header.stamp == first)
        end = next(i for i, (_, m) in enumerate(timed) if m.header.stamp == last)
        self.timed = timed[begin:end + 1]
        self.outputs = [m for _, m in self.timed]
        self.timeouts = node_timeouts(link)[logged:]

    @property
    def steady(self) -> bool:
        return self.gap <= live_bound(self.rate_hz)

    def verdict(self, what: str, stall_ns: tuple[int, int] | None = None) -> str | None:
        """None when the stream's outputs are one per setpoint, all a setpoint's. Fails on a
        defect: static outputs without a timeout; a timeout shorter than the rule's 10 input
        periods (a mismeasured period); a timeout right after ``stall_ns`` (the node's own
        stall, from SIGSTOP to SIGCONT, taken for silence). Returns the reason when every
        timeout is the rule's and setpoints the test had sent before it had not reached the
        node: its input was silent, the machine delivered late (by design the node judges
        by what reaches it)."""
        stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in self.msgs}
        foreign = [i for i, m in enumerate(self.outputs)
                   if (m.header.stamp.sec, m.header.stamp.nanosec) not in stamps]
        own = len(self.outputs) - len(foreign)
        assert own == len(self.msgs), f'{what}: {own} outputs for {len(self.msgs)} setpoints'
        if not foreign:
            return None
        head = f'{what}: {len(foreign)} static outputs within the live stream, at ' \
            f'{foreign[:10]} (largest gap between the sends {self.gap:.4f} s, load average ' \
            f'{rh.load()})'
        assert self.timeouts, f'{head}, and the node logged no timeout'
        rule = PERIODS_PER_TIMEOUT / self.rate_hz
        short = [x for _, x in self.timeouts if x < 0.8 * rule]
        assert not short, f'{head}: the node timed out after {short} s, under the rule\'s ' \
            f'{PERIODS_PER_TIMEOUT} input periods ({rule:g} s)'
        if stall_ns is not None:
            stop, cont = stall_ns
            at = [(t - cont) * 1e-9 for t, x in self.timeouts if stop <= t <= cont + 5e8 * x]
            assert not at, f'{head}: the node timed out {at} s after the end of its own ' \
                'stall (SIGCONT): it took its stall for silence of its input'
        late = []
        for t, x in self.timeouts:
            pending = [(t - s) * 1e-9 for s in self.sent_ns if t - x * 1e9 < s < t]
            assert pending, f'{head}: the node timed out after {x} s at a moment the test ' \
                'had sent nothing for that long'
            late.append(round(max(pending), 3))
        return f'{len(self.timeouts)} timeouts by the rule (after ' \
            f'{[round(x, 3) for _, x in self.timeouts]} s) with setpoints sent {late} s ' \
            'before them not yet taken: they reached the node late'


def attempts(what, make, check=lambda s, what: s.verdict(what)):
    """Run ``make()`` (a :class:`Stream`) up to ATTEMPTS times, until one has a live stream
    at the node; ``check(stream, what)`` fails on a defect. Skipped, naming why, when none
    had."""
    notes = []
    for _ in range(ATTEMPTS):
        s = make()
        if not s.steady:
            notes.append(f'the test\'s sends stalled {s.gap:.3f} s (live: at most '
                         f'{live_bound(s.rate_hz):g} s)')
            continue
        reason = check(s, what)
        if reason is None:
            return s
        notes.append(reason)
    pytest.skip(f'{what}: this machine gave no live stream at the node in {ATTEMPTS} '
                f'attempts ({"; ".join(notes)}); load average {rh.load()}')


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


STALL_S = 0.3
"""How long the node is stopped (SIGSTOP) in the middle of a 100 Hz stream: 30 input periods,
as a loaded machine may deschedule it; fewer than the 100 setpoints its queue keeps."""


def test_a_stall_of_the_node_is_not_a_gap_of_its_input(link, tiny_timeout):
    """The node is stopped for STALL_S while its input stays live at 100 Hz: afterwards it
    takes the setpoints that arrived meanwhile, and neither the stall nor that backlog (30
    setpoints at once) makes it time out or shrink its measured input period: no static
    forces within the stream."""
    pid = link.proc.proc.pid
    stall = {}

    def during(i):
        if i == 60:
            stall['stop'] = time.time_ns()
            os.kill(pid, signal.SIGSTOP)
        elif i == 60 + round(STALL_S * RATE_HZ):
            os.kill(pid, signal.SIGCONT)
            stall['cont'] = time.time_ns()

    def make():
        try:
            return Stream(link, [link.good(k % len(SAMPLES)) for k in range(200)], RATE_HZ,
                          during)
        finally:
            os.kill(pid, signal.SIGCONT)
    attempts(f'the node stopped for {STALL_S:g} s', make,
             lambda s, what: s.verdict(what, (stall['stop'], stall['cont'])))


def test_a_burst_does_not_shrink_the_measured_period(link, tiny_timeout):
    """A live stream whose first 10 setpoints come at once (a sender catching up after a
    timeout), then 50 Hz: no static forces within it (the burst is not its period)."""
    def make():
        time.sleep(0.3)  # a timeout first: the stream starts a new stretch
        msgs = [link.good(k % len(SAMPLES)) for k in range(110)]
        return Stream(link, msgs[10:], 50.0, lead=msgs[:10])
    attempts('a burst of 10, then 50 Hz', make)


def test_timeout_below_the_input_period_never_interleaves(link, tiny_timeout):
    """input_timeout_s 1e-6 under a 100 Hz stream with hold_static: every output while the
    stream is live is a setpoint's (no static forces in between) and diagnostics stay OK."""
    d0 = [0]

    def make():
        d0[0] = link.side.count('/diagnostics')
        return Stream(link, [link.good(k % len(SAMPLES)) for k in range(150)], RATE_HZ)
    s = attempts('a 100 Hz stream', make)
    # diagnostics received while the stream's outputs were arriving
    first_t, last_t = s.timed[0][0], s.timed[-1][0]
    during = [m for t, m in link.side.timed('/diagnostics', d0[0])
              if first_t + 0.05 < t < last_t]
    assert during, 'no diagnostics during the 1.5 s stream'
    bad = [(m.status[0].level, m.status[0].message) for m in during
           if m.status[0].level != b'\x00']
    assert not bad, f'diagnostics not OK while the stream was live: {bad[:3]}'
