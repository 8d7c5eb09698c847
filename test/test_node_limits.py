"""Limits and tau_lock on the running node, over real DDS: ``lock_torque`` (WrenchStamped,
torque z = tau_lock) for every published sample; actuator limits set live through the parameter
services with ``limits.on_violation`` = ``reject`` (no output, ERROR naming the limit, leg,
value and bound) and ``clamp`` (forces clamped to ``limits.max_force``, WARN); refused limit
changes leave the behaviour unchanged; diagnostics carry the margin, the configured
``limits.min_singular_value``, the last limit state and tau_lock.

Absence of output is checked as in test_node_io: a rejected setpoint is followed by an
accepted one, whose outputs must be the first to arrive (one publisher, reliable, in order).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter

import ros_helpers as rh
from hybrid_robot_dynamics import inverse_dynamics, inverse_dynamics_one, scenario_state
from hybrid_robot_dynamics.limits import check_limits, check_limits_one, clamp_forces
import msg_helpers as conv
from ros_helpers import MODEL, SAMPLES, TIMES, WAIT_S, close, diag_value

K = 3  # general scenario at t = 0.75 s: |f_A| ~ 68 N
LIMIT_N = 50.0
OK_LEVEL, WARN_LEVEL, ERROR_LEVEL = b'\x00', b'\x01', b'\x02'


@pytest.fixture(scope='module')
def link():
    with rh.running_node('test_node_limits') as link:
        rh.attach_parameter_client(link)
        yield link


@pytest.fixture(autouse=True)
def restore(link):
    yield
    rh.restore_defaults(link, node_parameters=True)  # base_frame is read-only: not set


def set_params(link, **values):
    params = [Parameter(n.replace('__', '.'), value=v) for n, v in values.items()]
    res = link.side.call(link.client.set_parameters_atomically(params), what='set')
    return res.result


def limited(link, on_violation, max_force=LIMIT_N):
    r = set_params(link, limits__max_force=[max_force], limits__on_violation=on_violation)
    assert r.successful, r.reason
    link.model = MODEL.with_overrides({'limits.max_force': [max_force]})
    return link.model


def wait_diag(link, d0, predicate, what):
    return link.side.wait_message('/diagnostics', predicate, d0, WAIT_S, what)


def expect_rejection(link, msg, violation, sample=None):
    """Publish ``msg`` (beyond a limit, reject mode): a diagnostic at ERROR names the limit,
    the leg, the value and the bound; nothing is published for it."""
    d0 = link.side.count('/diagnostics')
    link.rejections += 1
    n = link.rejections
    link.publish(msg)
    diag = wait_diag(link, d0, lambda m: diag_value(m, 'rejection count') == str(n),
                     f'diagnostics counting rejection {n}')
    st = diag.status[0]
    assert st.level == ERROR_LEVEL, st
    assert diag_value(diag, 'last rejection field') == f'limits.{violation.limit}'
    assert diag_value(diag, 'last rejection leg') == violation.leg
    assert float(diag_value(diag, 'last rejection value')) == pytest.approx(violation.value,
                                                                            rel=1e-12)
    assert diag_value(diag, 'last rejection reason') == violation.describe()
    assert f'limits.{violation.limit}' in st.message and f'leg {violation.leg}' in st.message
    assert diag_value(diag, 'last limit state') == violation.describe()
    return diag


def test_lock_torque_equals_library(link):
    for k in (0, K, 7, len(TIMES) - 1):
        expected = inverse_dynamics_one(MODEL, *SAMPLES[k])
        msg = link.good(k)
        link.exchange(msg)
        lock = link.lock
        assert lock.header.stamp == msg.header.stamp
        assert lock.header.frame_id == 'base_link'
        close([lock.wrench.torque.z], [expected.lock_torque], what=f'tau_lock at sample {k}')
        w = lock.wrench
        assert (w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y) == (0.0,) * 5
    assert abs(inverse_dynamics_one(MODEL, *SAMPLES[K]).lock_torque) > 1.0  # not trivial


def test_trajectory_publishes_lock_torque_of_points0(link):
    idx = [1, 2, 3]
    sub = scenario_state('general', TIMES[idx], MODEL.h)
    msg = conv.setpoint_message(conv.state_points(sub, MODEL.h, times=TIMES[idx]),
                                'base_link', link.stamp())
    link.exchange(msg)
    close([link.lock.wrench.torque.z], [inverse_dynamics_one(MODEL, *SAMPLES[1]).lock_torque],
          what='tau_lock of points[0]')


def test_diagnostics_report_margin_limit_state_and_tau_lock(link):
    d0 = link.side.count('/diagnostics')
    link.exchange(link.good(K))
    expected = inverse_dynamics_one(MODEL, *SAMPLES[K])
    tau = f'{expected.lock_torque:.6g}'
    # the level may be OK or (after 0.1 s without input) WARN: the values are what counts
    diag = wait_diag(link, d0, lambda m: diag_value(m, 'tau_lock (N m)') == tau,
                     f'diagnostics with tau_lock {tau}')
    assert diag_value(diag, 'last limit state') == 'ok'
    assert diag_value(diag, 'limits.min_singular_value') == '0'
    assert diag_value(diag, 'limits.on_violation') == 'reject'
    assert float(diag_value(diag, 'tau_lock (N m)')) == pytest.approx(expected.lock_torque,
                                                                      rel=1e-5)
    assert float(diag_value(diag, 'J_lambda min singular value')) == pytest.approx(
        expected.min_singular_value, rel=1e-5)
    r = set_params(link, limits__min_singular_value=0.05)
    assert r.successful, r.reason
    d1 = link.side.count('/diagnostics')
    diag = wait_diag(link, d1, lambda m: diag_value(m, 'limits.min_singular_value') == '0.05',
                     'diagnostics showing limits.min_singular_value 0.05')


def test_reject_max_force_then_clamp_live(link):
    model = limited(link, 'reject')
    res = inverse_dynamics_one(model, *SAMPLES[K])
    violation = check_limits_one(model, res)
    assert violation is not None and violation.limit == 'max_force' and violation.leg == 'A'
    assert violation.bound == LIMIT_N and violation.value > 60.0
    expect_rejection(link, link.good(K), violation)
    # switched live to clamp: the next setpoint is the first with output, clamped
    r = set_params(link, limits__on_violation='clamp')
    assert r.successful, r.reason
    d0 = link.side.count('/diagnostics')
    forces, powers, states = link.exchange(link.good(K))
    clamped = clamp_forces(model, res.force)
    assert max(abs(f) for f in clamped) == LIMIT_N
    close(forces.data, clamped, what='clamped actuator_forces')
    close(powers.data, [f * v for f, v in zip(clamped, res.velocity)], what='clamped powers')
    close(states.effort, clamped, what='clamped actuator_states.effort')
    close(states.position, res.displacement, what='positions (not clamped)')
    close([link.lock.wrench.torque.z], [res.lock_torque], what='tau_lock when clamped')
    diag = wait_diag(link, d0, lambda m: m.status[0].level == WARN_LEVEL,
                     'diagnostics at WARN after clamping')
    assert violation.describe() in diag.status[0].message
    assert diag_value(diag, 'last limit state') == violation.describe()
    assert diag_value(diag, 'limits.on_violation') == 'clamp'
    # a sample within the limit: back to OK, unclamped
    r = set_params(link, limits__max_force=[200.0])
    assert r.successful, r.reason
    d1 = link.side.count('/diagnostics')
    forces, _, _ = link.exchange(link.good(K))
    close(forces.data, res.force, what='forces within a 200 N limit')
    diag = wait_diag(link, d1, lambda m: m.status[0].level == OK_LEVEL, 'diagnostics OK')
    assert diag_value(diag, 'last limit state') == 'ok'


def test_trajectory_limits_reject_and_clamp(link):
    idx = [0, 1, 2, 3, 4]
    sub = scenario_state('general', TIMES[idx], MODEL.h)
    points = conv.state_points(sub, MODEL.h, times=TIMES[idx])
    limit = 70.0  # points 0..3 need at most ~68.5 N, point 4 ~71.9 N
    model = MODEL.with_overrides({'limits.max_force': [limit]})
    batch = inverse_dynamics(model, sub)
    status = check_limits(model, batch)
    first_bad = int(np.argmax(~status.ok))
    assert status.ok[0] and not status.ok.all(), 'points[0] within, a later point beyond'
    limited(link, 'reject', limit)
    t0 = link.side.count('actuator_trajectory')
    expect_rejection(link, conv.setpoint_message(points, 'base_link', link.stamp()),
                     status.violation(first_bad))
    assert first_bad == 4
    limited(link, 'clamp', limit)
    msg = conv.setpoint_message(points, 'base_link', link.stamp())
    forces, _, _ = link.exchange(msg)
    close(forces.data, inverse_dynamics_one(model, *SAMPLES[0]).force, what='points[0]')
    traj = link.side.wait_count('actuator_trajectory', t0 + 1, WAIT_S)
    assert len(traj) == t0 + 1, 'the rejected trajectory was published'
    want = clamp_forces(model, batch.force)
    for k, p in enumerate(traj[t0].points):
        close(p.effort, want[k], what=f'clamped trajectory effort {k}')
        close(p.positions, batch.displacement[k], what=f'trajectory positions {k}')


@pytest.mark.parametrize('values, words', [
    ({'limits.stroke_min': [0.5], 'limits.stroke_max': [0.1]},
     ['limits.stroke_min', 'limits.stroke_max', 'leg A']),
    ({'limits.max_force': [50.0, 50.0, 50.0]}, ['limits.max_force', '1 or 6 values']),
    ({'limits.max_speed': [-1.0]}, ['limits.max_speed']),
    ({'limits.on_violation': 'ignore'}, ['limits.on_violation', 'ignore']),
    ({'limits.max_force': [LIMIT_N], 'limits.on_violation': 'ignore'},
     ['limits.on_violation']),
])
def test_refused_limits_change_leaves_behaviour(link, values, words):
    res = link.side.call(link.client.set_parameters_atomically(
        [Parameter(n, value=v) for n, v in values.items()]), what='refused set')
    assert not res.result.successful, f'{values} was accepted'
    for w in words:
        assert w in res.result.reason, f'reason {res.result.reason!r} lacks {w!r}'
    forces, _, _ = link.exchange(link.good(K))
    expected = inverse_dynamics_one(MODEL, *SAMPLES[K])
    close(forces.data, expected.force, what='forces after a refused limits change')
    assert max(abs(f) for f in forces.data) > LIMIT_N
    close([link.lock.wrench.torque.z], [expected.lock_torque], what='tau_lock')
    got = link.side.call(link.client.get_parameters(['limits.on_violation']))
    assert got.values[0].string_value == 'reject'


def test_stroke_limit_reject_names_the_leg(link):
    expected = inverse_dynamics_one(MODEL, *SAMPLES[K])
    lam = expected.displacement
    k = int(np.argmax(lam))
    r = set_params(link, limits__stroke_min=[min(lam) - 1.0],
                   limits__stroke_max=[max(lam) - 1e-3])
    assert r.successful, r.reason
    model = MODEL.with_overrides({'limits.stroke_min': [min(lam) - 1.0],
                                  'limits.stroke_max': [max(lam) - 1e-3]})
    link.model = model
    violation = check_limits_one(model, expected)
    assert violation.limit == 'stroke_max' and violation.leg == 'ABCDEF'[k]
    expect_rejection(link, link.good(K), violation)
    r = set_params(link, limits__stroke_max=[max(lam) + 1e-3])
    assert r.successful, r.reason
    forces, _, _ = link.exchange(link.good(K))
    close(forces.data, expected.force, what='forces within the stroke limits')
    assert math.isfinite(link.lock.wrench.torque.z)


def test_hold_static_obeys_the_limits(link):
    """on_timeout hold_static: with clamp the held static forces are clamped (and tau_lock
    is the static one); switched to reject, nothing is held and diagnostics go to ERROR."""
    model = limited(link, 'clamp')
    r = set_params(link, on_timeout='hold_static')
    assert r.successful, r.reason
    link.exchange(link.good(K))
    G, _, _, q, _, _ = SAMPLES[K]
    z = (0.0, 0.0, 0.0)
    static = inverse_dynamics_one(MODEL, G, z, z, q, z, z)
    n0 = link.side.count('actuator_forces')
    held = link.side.wait_count('actuator_forces', n0 + 3, WAIT_S, 'held static forces')
    for m in held[n0:n0 + 3]:
        close(m.data, clamp_forces(model, static.force), what='held clamped static forces')
    locks = link.side.wait_count('lock_torque', n0 + 3, WAIT_S)
    close([locks[n0 + 2].wrench.torque.z], [static.lock_torque], what='held tau_lock')
    d0 = link.side.count('/diagnostics')
    r = set_params(link, limits__on_violation='reject')
    assert r.successful, r.reason
    diag = wait_diag(link, d0, lambda m: m.status[0].level == ERROR_LEVEL,
                     'diagnostics at ERROR: cannot hold static beyond the limit')
    assert 'limits.max_force' in diag.status[0].message
    # documented bound: several hold periods (<= the 0.1 s timeout each)
    rh.assert_none_stamped_after(link.side, 'actuator_states', diag, 0.5,
                                 'held forces beyond the limit')
    r = set_params(link, on_timeout='stop')
    assert r.successful, r.reason
    link.flush()
