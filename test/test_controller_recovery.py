"""The lockstep loop over DDS (the four installed executables) when the ``inverse_dynamics``
node is SIGKILLed mid-motion and restarted: the loop keeps its rate before, during and after
the outage, the controller's diagnostics say "stale" while the reference is stale, and the
return to tracking from the held pose is bounded (no step of the stroke or the command).

The figures are measured in the run itself: commands per second of wall time in three
windows, compared with each other (a ratio, not an absolute rate: the machine may be busy);
the command step and the robot's stroke speed after the restart, compared with the bound the
controller's ``recovery_speed`` sets and with the same quantities before the kill.

The controller runs with ``input_timeout_s`` 1 s (as the lockstep demo does): on a loaded
machine the node can take longer than the default 0.1 s for one reference, which is a stale
reference too (held, then ramped back, correctly), and would add outages to the one the test
makes.
"""

from __future__ import annotations

import signal
import threading
import time

import numpy as np
import pytest
import ros_helpers as rh
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hybrid_robot_dynamics.params import CONTROLLER_PARAMETERS, defaults

WAIT_S = 30.0
WINDOW_S = 1.0
KILL_AFTER_S = 1.0
"""Sim time into the motion at which the node is killed (mid-motion: the reference moves on
while the robot holds, so that the restart finds the reference away from the held pose)."""
GAINS = defaults(CONTROLLER_PARAMETERS)
TIMEOUT_S = 1.0
SETTLE_S = 1.0


def _ns(m) -> int:
    return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec


class Recorder:
    """Raw subscriptions (bytes appended with the receive time; decoded afterwards, so that the
    test keeps up with the lockstep loop): commands, states, references, diagnostics."""

    TOPICS = (('actuator_commands', Float64MultiArray), ('joint_states', JointState),
              ('actuator_states', JointState), ('/diagnostics', DiagnosticArray))

    def __init__(self, side):
        self.side = side
        self.lock = threading.Lock()
        self.box = {name: [] for name, _ in self.TOPICS}
        self.types = dict(self.TOPICS)
        self.subs = [side.node.create_subscription(t, name, self._cb(name), 20000, raw=True)
                     for name, t in self.TOPICS]

    def _cb(self, name):
        box = self.box[name]

        def cb(raw):
            t = time.monotonic()
            with self.lock:
                box.append((t, raw))
        return cb

    def count(self, name) -> int:
        with self.lock:
            return len(self.box[name])

    def since(self, name, start=0):
        """(receive times, decoded messages) from index ``start``."""
        with self.lock:
            items = list(self.box[name][start:])
        return (np.array([t for t, _ in items]),
                [deserialize_message(r, self.types[name]) for _, r in items])

    def controller_status(self, start=0):
        """(receive time, level, message, values) of each controller status from ``start``."""
        times, arrs = self.since('/diagnostics', start)
        out = []
        for t, arr in zip(times, arrs):
            for st in arr.status:
                if st.name.endswith('actuator controller'):
                    out.append((t, st.level, st.message, {kv.key: kv.value for kv in st.values}))
        return out

    def wait_status(self, predicate, start, timeout, what):
        deadline = time.monotonic() + timeout
        seen = start
        while True:
            n = self.count('/diagnostics')
            for item in self.controller_status(seen):
                if predicate(item):
                    return item
            seen = n
            if time.monotonic() > deadline:
                last = self.controller_status(max(0, n - 3))
                pytest.fail(f'timed out after {timeout:g} s waiting for {what}; last '
                            f'controller statuses: {[s[2] for s in last]}')
            time.sleep(0.02)


def rate(rec, name, seconds):
    """Messages per second of wall time on ``name`` over the next ``seconds``."""
    c0, t0 = rec.count(name), time.monotonic()
    time.sleep(seconds)
    return (rec.count(name) - c0) / (time.monotonic() - t0)


def start_loop(ros_args_ctl=()):
    sim = rh.Process('hybrid_robot_sim', ros_args=('-p', 'sim.lockstep:=true'))
    node = rh.Process('inverse_dynamics_node')
    ctl = rh.Process('actuator_controller', ros_args=('-p', 'lockstep:=true', *ros_args_ctl))
    pub = rh.Process('setpoint_publisher', ros_args=('-p', 'loop:=true',
                                                     '-p', 'use_sim_time:=true',
                                                     '-p', 'wait_for_subscribers:=1'))
    return {'sim': sim, 'node': node, 'ctl': ctl, 'pub': pub}


def test_lockstep_loop_recovers_after_the_node_is_killed_and_restarted():
    kd = float(GAINS['kd'][0])
    speed = float(GAINS['recovery_speed']) if 'recovery_speed' in GAINS else 0.1  # m/s
    with rh.RosSide('test_controller_recovery') as side:
        rec = Recorder(side)
        procs = start_loop(('-p', f'input_timeout_s:={TIMEOUT_S}'))
        try:
            # 1. the loop runs: wait until the motion is KILL_AFTER_S in (sim time)
            rh.wait_until(lambda: rec.count('actuator_states') > 0, 2 * rh.START_TIMEOUT_S,
                          'the first reference')
            t_ref0 = _ns(rec.since('actuator_states', 0)[1][0])

            def motion_time():
                n = rec.count('joint_states')
                m = rec.since('joint_states', max(0, n - 1))[1]
                return (_ns(m[-1]) - t_ref0) * 1e-9 if m else 0.0
            # the rate once the loop runs (its start waits for the robot's idle ticks)
            rh.wait_until(lambda: motion_time() >= 0.1, 120.0, '0.1 s of the motion')
            before = rate(rec, 'actuator_commands', WINDOW_S)
            rh.wait_until(lambda: motion_time() >= KILL_AFTER_S, 120.0,
                          f'{KILL_AFTER_S} s of the motion')
            c_kill = rec.count('actuator_commands')
            js_kill = rec.count('joint_states')
            d_kill = rec.count('/diagnostics')
            procs['node'].proc.kill()  # SIGKILL: no goodbye, its outputs just stop
            procs['node'].proc.wait(timeout=10)
            # 2. the outage: stale commands at the loop's rate, diagnostics "stale"
            rec.wait_status(lambda s: 'reference' in s[3]['stale input'], d_kill, WAIT_S,
                            'the reference reported stale')
            during = rate(rec, 'actuator_commands', WINDOW_S)
            # 3. restart; the controller returns to tracking, the loop to its rate
            d_restart = rec.count('/diagnostics')
            c_restart = rec.count('actuator_commands')
            procs['node'] = rh.Process('inverse_dynamics_node')
            rh.wait_node(side, 'inverse_dynamics', procs['node'])
            rh.wait_until(lambda: rec.count('actuator_states') > 0, WAIT_S, 'references')
            tracking = rec.wait_status(
                lambda s: s[2].startswith('tracking') and int(s[3]['stale commands']) > 0,
                d_restart, 120.0, 'tracking again after the restart')
            outage = [st for st in rec.controller_status(d_kill)
                      if int(st[3]['stale commands']) > 0 and st[0] <= tracking[0]]
            after = rate(rec, 'actuator_commands', WINDOW_S)
            # tracking settles at >= 10 /s (the gains' design): 1 s of motion later, measure
            t_back = motion_time()
            rh.wait_until(lambda: motion_time() >= t_back + SETTLE_S, 120.0, 'settling')
            final = rec.controller_status(max(0, rec.count('/diagnostics') - 20))
            # 4. what the robot and the commands did
            _, cmds = rec.since('actuator_commands', 0)
            cmd = np.array([m.data for m in cmds])
            _, js = rec.since('joint_states', 0)
            js_t = np.array([_ns(m) for m in js]) * 1e-9
            lam = np.array([m.position for m in js])
            _, refs = rec.since('actuator_states', 0)
            ref_t = {_ns(m): np.array(m.position) for m in refs}
            ref_v = np.array([np.max(np.abs(m.velocity)) for m in refs])
            step = np.max(np.abs(np.diff(cmd, axis=0)), axis=1)
            dt = np.diff(js_t)
            ok = dt > 0
            speed_js = np.max(np.abs(np.diff(lam, axis=0)), axis=1)[ok] / dt[ok]
            idx_js = np.arange(1, len(js))[ok]
            err = np.array([np.max(np.abs(lam[k] - ref_t[round(js_t[k] * 1e9)]))
                            if round(js_t[k] * 1e9) in ref_t else np.nan
                            for k in range(len(js))])
            figures = {
                'commands/s before': before, 'during': during, 'after': after,
                'max command step before kill (N)': float(step[:c_kill - 1].max()),
                'max command step after restart (N)': float(step[c_restart:].max()),
                'max |command| before kill (N)': float(np.abs(cmd[:c_kill]).max()),
                'max |command| after restart (N)': float(np.abs(cmd[c_restart:]).max()),
                'max stroke speed before kill (m/s)':
                    float(speed_js[idx_js < js_kill].max()),
                'max stroke speed after the kill (m/s)':
                    float(speed_js[idx_js >= js_kill].max()),
                'max reference speed (m/s)': float(ref_v.max()),
                'max stroke error before kill (m)': float(np.nanmax(err[:js_kill])),
                'max stroke error at the end (m)':
                    float(np.nanmax(err[-100:])) if np.isfinite(err[-100:]).any() else None,
                'diagnostics at the end': final[-1][2] if final else None,
                'peak stroke error since the return (m)':
                    float(final[-1][3]['peak stroke error since the last return (m)'])
                    if final else None,
                'tracking reported': tracking[2],
            }
            print(figures)
        finally:
            rcs = {k: p.stop(signal.SIGINT) for k, p in procs.items() if p.alive()}
        for k, rc in rcs.items():
            rh.assert_clean_exit(procs[k], rc)
        assert 'internal error' not in ''.join(procs['ctl'].output()), \
            procs['ctl'].output()[1]
    # the loop's rate, before, during and after: the fault was about one command per
    # input_timeout_s after the restart (13 /s against 104 before, at 0.1 s), so many per
    # timeout; and the same order as before (a ratio with a margin: the other work on a
    # shared machine changes between windows by a factor 2 or more)
    for what, r in (('during', during), ('after', after)):
        assert r >= 20.0 / TIMEOUT_S, (what, figures)
        assert r >= 0.2 * before, (what, figures)
    # from the first stale command to tracking again, the diagnostics never said tracking:
    # stale while no reference paired, then recovering on the ramp
    said = [st[3]['reference state'] if 'reference state' in st[3] else st[2]
            for st in outage[:-1]]
    assert 'stale' in said and 'recovering' in said, said
    assert all(w in ('stale', 'recovering') for w in said), said
    assert int(tracking[3]['recoveries']) >= 1, tracking[3]
    # the return is bounded: the robot's strokes move no faster than the reference plus the
    # ramp; the command is continuous: it steps per control period by less than a tenth of
    # what a step of recovery_speed in the reference speed would add through kd (the old
    # controller applied the returning reference as a step: 0.18 m, ~3,500 N); its peak
    # exceeds that of normal tracking by less than what the ramp's speed adds through kd
    v_bound = figures['max reference speed (m/s)'] + speed
    assert figures['max stroke speed after the kill (m/s)'] <= 1.2 * v_bound, figures
    assert figures['max command step after restart (N)'] <= 0.1 * kd * speed, figures
    assert figures['max |command| after restart (N)'] <= \
        figures['max |command| before kill (N)'] + kd * speed, figures
    # the PD's stroke error on the way back (against the ramp's reference, the controller's
    # own figure) stays at the millimetre scale, where the old controller's first command
    # after the restart saw the whole 0.18 m
    assert figures['peak stroke error since the return (m)'] <= 2e-3, figures
    # and SETTLE_S after the ramp the robot tracks as before (the ramp's transient, 0.3 mm,
    # decays at >= 10 /s: e^-10 of it is left)
    err_end = figures['max stroke error at the end (m)']
    assert err_end is not None and err_end <= 10 * figures['max stroke error before kill (m)'] \
        + 1e-5, figures
