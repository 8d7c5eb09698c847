"""The closed loop over DDS: the four installed executables (setpoint_publisher at 1 kHz,
inverse_dynamics_node, actuator_controller, hybrid_robot_sim) in four processes, the errors
measured against the motion itself (a state stamped t against the scenario at t - t0).

* lockstep: feedforward + PD tracks at least 5x better than PD alone (same gains), and two
  feedforward runs give the same errors, stamp by stamp, within 1e-9;
* real time: the same 5x claim, when the machine holds real time (the simulated robot's own
  diagnostics say so); otherwise the test is skipped with the measured real-time factor.

One second of the ``general`` motion per run keeps the file short; the claims hold all along
the motion (the PD-only error grows with the motion's speed from the start).
"""

from __future__ import annotations

import numpy as np
import pytest
import ros_helpers as rh

from hybrid_robot_dynamics.model import model_from_file
from hybrid_robot_dynamics.ros import closed_loop_demo as cl

DURATION_S = 1.0
EXECUTABLES = ('hybrid_robot_sim', 'inverse_dynamics_node', 'actuator_controller',
               'setpoint_publisher')


@pytest.fixture(scope='module')
def loop():
    exes = {n: rh.executable(n) for n in EXECUTABLES}
    params = rh.params_file()
    listener = cl.Listener('test_sim_dds_loop')
    try:
        yield exes, params, listener, model_from_file(str(params))
    finally:
        listener.close()


def one_run(loop, *, feedforward: bool, lockstep: bool, extra=None):
    exes, params, listener, model = loop
    run = cl.run_pass(listener, cl.loop_commands(exes, params, feedforward=feedforward,
                                                 lockstep=lockstep, extra=extra),
                      rh.ros_env(), duration=DURATION_S, timeout=90.0)
    errors = run.errors(model, 'general', DURATION_S)
    return run, errors


def test_lockstep_feedforward_beats_pd_and_runs_repeat(loop):
    run_ff, ff = one_run(loop, feedforward=True, lockstep=True)
    run_pd, pd = one_run(loop, feedforward=False, lockstep=True)
    run_again, again = one_run(loop, feedforward=True, lockstep=True)
    n_expected = round(DURATION_S * cl.RATE_HZ) + 1
    for run, e, what in ((run_ff, ff, 'ff'), (run_pd, pd, 'pd'), (run_again, again, 'ff 2')):
        # lockstep: one state per control period, on the exact 1 ms grid of the sim clock
        # (this process may miss a state under load: a reliable writer keeps only the last
        # 10, so at most 1% missing is allowed here; the robot's own stamps must be exact)
        steps = np.diff(run.js_ns)
        assert np.all(steps > 0) and np.all(steps % 1_000_000 == 0), \
            f'{what}: states off the 1 ms grid: {sorted(set(steps.tolist()))[:10]}'
        assert n_expected >= len(e.t) >= 0.99 * n_expected, \
            f'{what}: {len(e.t)} states, expected {n_expected}'
    a, b = ff.summary(), pd.summary()
    text = cl.comparison_text(a, b, 'lockstep')
    for key in ('max_stroke_error_m', 'max_position_error_m', 'max_orientation_error_rad'):
        assert b[key] >= 5.0 * a[key], f'{key}: feedforward not 5x better\n{text}'
    # deterministic: the same states at the same times of the motion, run after run (the
    # motion starts when the setpoint publisher does, so stamps are compared from there)
    t1, i1, i2 = np.intersect1d(np.round(ff.t * 1e3), np.round(again.t * 1e3),
                                return_indices=True)
    assert len(t1) >= 0.98 * n_expected, f'only {len(t1)} common states'
    diff = np.max(np.abs(ff.stroke[i1] - again.stroke[i2]), axis=1)
    assert diff.max() <= 1e-9, \
        f'runs differ by {diff.max():.3g} m from t = {t1[np.argmax(diff > 1e-9)]:.0f} ms\n{text}'
    p1, j1, j2 = np.intersect1d(np.round(ff.t_pose * 1e3), np.round(again.t_pose * 1e3),
                                return_indices=True)
    assert len(p1) >= 0.98 * n_expected, f'only {len(p1)} common poses'
    assert np.max(np.abs(ff.position[j1] - again.position[j2])) <= 1e-9
    assert np.max(np.abs(ff.orientation[j1] - again.orientation[j2])) <= 1e-9


def real_time_run(loop, feedforward: bool):
    """One real-time run and the simulated robot's real-time factor over it (from its
    diagnostics, published to the listener's domain at 1 Hz)."""
    from diagnostic_msgs.msg import DiagnosticArray
    listener = loop[2]
    factors = []

    def on_diag(msg):
        for st in msg.status:
            if st.name.endswith('simulated robot'):
                kv = {k.key: k.value for k in st.values}
                if kv.get('state') != 'waiting for the first command':
                    factors.append((float(kv['real-time factor']),
                                    int(kv['backlog dropped (ticks)']), kv['divergence']))
    sub = listener.node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 100)
    try:
        run, e = one_run(loop, feedforward=feedforward, lockstep=False)
    finally:
        listener.node.destroy_subscription(sub)
    return run, e, factors


def test_real_time_feedforward_beats_pd(loop):
    results = {}
    for ff in (True, False):
        _, e, factors = real_time_run(loop, ff)
        rtf = [f for f, _, _ in factors if np.isfinite(f) and f > 0]
        dropped = max([d for _, d, _ in factors], default=0)
        diverged = [x for _, _, x in factors if x]
        # real time held: no backlog dropped, the real-time factor (when reported) near 1,
        # and states at least every 2 ms on average (not a few big catch-up steps)
        held = dropped == 0 and (not rtf or min(rtf) >= 0.95) \
            and len(e.t) >= 0.5 * DURATION_S * cl.RATE_HZ
        if not held:
            then = f', then diverged: {diverged[0]}' if diverged else ''
            pytest.skip(f'this machine did not hold real time (feedforward {ff}: {len(e.t)} '
                        f'states in {DURATION_S:g} s, real-time factors {rtf}, backlog '
                        f'dropped {dropped} times{then}); the lockstep test covers the claim')
        assert not diverged, f'the loop diverged in real time: {diverged[0]}'
        results[ff] = e.summary()
        results[ff]['states'] = len(e.t)
    text = cl.comparison_text(results[True], results[False], 'real time')
    assert results[False]['max_stroke_error_m'] >= 5.0 * results[True]['max_stroke_error_m'], \
        text
    assert results[False]['max_position_error_m'] >= 5.0 * \
        results[True]['max_position_error_m'], text


def test_lockstep_lock_off_with_the_nodes_lock_torque(loop):
    """The lower platform free (``sim.translation_lock: false``): the robot applies the node's
    ``lock_torque`` of each instant (``sim.apply_lock_torque``) and the loop tracks as with the
    ideal guide; the platform's yaw stays within 1e-3 rad."""
    lock_off = ['-p', 'sim.translation_lock:=false', '-p', 'sim.apply_lock_torque:=true']
    run, e = one_run(loop, feedforward=True, lockstep=True,
                     extra={'hybrid_robot_sim': lock_off})
    t0 = run.ref_ns[0]
    inside = (run.pose_ns >= t0) & (run.pose_ns <= t0 + round(DURATION_S * 1e9))
    yaw = np.abs(run.lower_yaw[inside])
    assert len(yaw) >= 0.99 * (round(DURATION_S * cl.RATE_HZ) + 1)
    s = e.summary()
    assert yaw.max() <= 1e-3, f'lower platform yawed {yaw.max():.3g} rad'
    assert s['max_position_error_m'] <= 1e-4, s


def test_closed_loop_demo_runs(tmp_path):
    """``make demo``'s closed-loop part as a user runs it (a short motion): exit status 0,
    both runs' errors side by side, the plot written."""
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, '-m', 'hybrid_robot_dynamics.ros.closed_loop_demo',
                           '--out', str(tmp_path), '--duration', '0.3'],
                          env=rh.ros_env(), capture_output=True, text=True, timeout=150,
                          stdin=subprocess.DEVNULL, check=False)
    assert proc.returncode == 0, f'stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}'
    assert 'Traceback' not in proc.stderr, proc.stderr
    assert 'feedforward+PD' in proc.stdout and 'PD only' in proc.stdout, proc.stdout
    assert (tmp_path / 'closed_loop.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
