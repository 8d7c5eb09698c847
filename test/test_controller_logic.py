"""The actuator controller's logic without ROS (:class:`sim.controller.Controller`): pairing,
stale references, the bounded return from the held pose, and the refusal of absurd inputs and
commands. Every expected command is computed here from the law's formula, and the ramp is
read out through probe gains (kp = 1, kd = 0: the command is the applied reference stroke
minus the measured one), then checked against properties that do not reuse its formula."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybrid_robot_dynamics import default_model
from hybrid_robot_dynamics.params import CONTROLLER_PARAMETERS, spec
from hybrid_robot_dynamics.sim.controller import (
    MAX_COMMAND_N,
    Controller,
    check_command,
    check_inputs,
    controller_gains,
)

MODEL = default_model()
MS = 1_000_000
KP = np.array([1000.0, 2000.0, 3000.0, 4000.0, 5000.0, 6000.0])
KD = 50.0


def gains(**over):
    base = {'kp': KP.tolist(), 'kd': [KD]}
    base.update(over)
    return controller_gains(base)


def law(lam_ref, v_ref, f, lam, v, kp=KP, kd=KD):
    return np.asarray(f) + kp * (np.asarray(lam_ref) - lam) + kd * (np.asarray(v_ref) - v)


RNG = np.random.default_rng(3)
LAM_REF, V_REF, F = RNG.normal(0, 0.01, 6), RNG.normal(0, 0.05, 6), RNG.normal(0, 50.0, 6)
LAM, V = RNG.normal(0, 0.01, 6), RNG.normal(0, 0.05, 6)


def test_real_time_one_command_per_measurement_with_the_newest_reference():
    c = Controller(gains())
    assert c.measurement(LAM, V, 1 * MS, 0.0) is None  # no reference yet: nothing
    assert c.reference_state(0.0) == 'waiting'
    assert c.reference(LAM_REF, V_REF, F, 2 * MS, 0.001) is None  # real time: no command
    cmd = c.measurement(LAM, V, 3 * MS, 0.002)
    np.testing.assert_allclose(cmd.force, law(LAM_REF, V_REF, F, LAM, V), rtol=1e-12)
    assert cmd.kind == 'tracking' and cmd.stamp_ns == 3 * MS
    assert c.reference_state(0.002) == 'tracking'
    assert c.counts['commands published'] == 1


def test_lockstep_pairs_by_stamp_whichever_arrives_second():
    c = Controller(gains(), lockstep=True)
    assert c.measurement(LAM, V, 5 * MS, 0.0) is None
    assert c.reference(LAM_REF, V_REF, F, 4 * MS, 0.001) is None  # an earlier instant: waits
    cmd = c.reference(LAM_REF, V_REF, F, 5 * MS, 0.002)
    assert cmd.stamp_ns == 5 * MS and cmd.kind == 'tracking'
    np.testing.assert_allclose(cmd.force, law(LAM_REF, V_REF, F, LAM, V), rtol=1e-12)
    assert c.reference(LAM_REF, V_REF, F, 5 * MS, 0.003) is None  # one command per instant
    assert c.reference(LAM_REF, V_REF, F, 6 * MS, 0.004) is None  # reference first ...
    assert c.measurement(LAM, V, 6 * MS, 0.005).stamp_ns == 6 * MS  # ... then its state
    assert c.tick(0.5) is None  # nothing waits


def test_lockstep_one_command_per_instant_while_the_robot_idles():
    """Before its first command the simulated robot ticks its clock on its own: a state can
    be older than the newest reference. It gets no command (the robot is already at the next
    instant); the state of the reference's instant does, once: two commands for one instant
    would each advance the robot a period, and the run would not repeat."""
    c = Controller(gains(), lockstep=True)
    assert c.measurement(LAM, V, 10 * MS, 0.0) is None
    assert c.reference(LAM_REF, V_REF, F, 11 * MS, 0.001) is None  # ahead of the state
    assert c.tick(0.002) is None
    cmd = c.measurement(LAM, V, 11 * MS, 0.003)
    assert cmd.stamp_ns == 11 * MS and c.counts['commands published'] == 1
    assert c.reference(LAM_REF, V_REF, F, 12 * MS, 0.004) is None
    assert c.measurement(LAM, V, 11 * MS, 0.005) is None  # the same state again: nothing
    assert c.counts['commands published'] == 1
    # a reference far ahead of every state can never pair: stale at once
    c.measurement(LAM, V, 12 * MS, 0.006)
    c.reference(LAM_REF, V_REF, F, 900 * MS, 0.007)
    late = c.measurement(LAM, V, 13 * MS, 0.008)
    assert late.kind == 'stale' and 'newer than the measurement' in c.stale_reason


def pd_hold(lam_ref, f, lam, v):
    return law(lam_ref, np.zeros(6), f, lam, v)


def test_stale_reference_by_wall_time_gets_the_on_stale_command_at_once():
    c = Controller(gains(input_timeout_s=0.1))
    c.reference(LAM_REF, V_REF, F, 1 * MS, 0.0)
    c.measurement(LAM, V, 2 * MS, 0.01)
    cmd = c.measurement(LAM, V, 3 * MS, 0.2)
    assert cmd.kind == 'stale'
    np.testing.assert_allclose(cmd.force, pd_hold(LAM_REF, F, LAM, V), rtol=1e-12)
    assert c.reference_state(0.2) == 'stale' and 'no actuator_states' in c.stale_reason
    assert c.counts['stale commands'] == 1


def test_lockstep_a_reference_far_behind_in_stamps_is_stale_and_the_loop_keeps_its_rate():
    """A reference stream whose stamps fell behind the loop (a publisher that lost ticks) can
    never pair again: each measurement gets the on_stale command at once, and the state says
    stale (not tracking) although references keep arriving."""
    c = Controller(gains(input_timeout_s=0.1), lockstep=True)
    c.reference(LAM_REF, V_REF, F, 1000 * MS, 0.0)
    first = c.measurement(LAM, V, 1000 * MS, 0.001)
    assert first.kind == 'tracking'
    for k in range(1, 50):
        now = 0.001 + k * 0.001
        assert c.reference(LAM_REF, V_REF, F, (70 + k) * MS, now) is None  # 0.93 s behind
        cmd = c.measurement(LAM, V, (1000 + k) * MS, now)
        assert cmd is not None and cmd.kind == 'stale', k
        assert c.reference_state(now) == 'stale'
        assert 'older than the measurement' in c.stale_reason


def test_lockstep_a_measurement_waits_for_its_reference_at_most_the_timeout():
    c = Controller(gains(input_timeout_s=0.1), lockstep=True)
    c.reference(LAM_REF, V_REF, F, 1 * MS, 0.0)
    c.measurement(LAM, V, 1 * MS, 0.0)
    # the next instant's reference never comes, but references keep arriving (not stale by
    # wall time): the measurement waits, then the watchdog commands it
    c.measurement(LAM, V, 2 * MS, 0.01)
    for k in range(1, 10):
        assert c.reference(LAM_REF, V_REF, F, 1 * MS, 0.01 + k * 0.01) is None
        assert c.tick(0.01 + k * 0.01 + 0.001) is None
    cmd = c.tick(0.12)
    assert cmd.kind == 'stale' and cmd.stamp_ns == 2 * MS
    assert 'within 0.1 s' in c.stale_reason
    assert c.tick(0.2) is None  # commanded once


def probe(**over):
    """Gains that read the applied reference out of the command: kp 1, kd 0, no feedforward
    (command = lambda_applied - lambda; with lambda = 0 the applied stroke itself)."""
    return controller_gains({'kp': [1.0], 'kd': [0.0], 'feedforward': False, **over})


def speed_probe(**over):
    """kp 0, kd 1: command = v_applied - v (with v = 0 the applied reference speed)."""
    return controller_gains({'kp': [0.0], 'kd': [1.0], 'feedforward': False, **over})


def ramp_run(g, lam_hold, lam_ref0, v_ref, period_s=1e-3, steps=20000, outage_steps=200):
    """Lockstep run: references (lam_ref0 + v_ref t) until the outage, none for
    ``outage_steps`` (stale), then again; the measurement stays at 0. Returns (times s,
    commands, kinds, live references) of the steps after the outage."""
    c = Controller(g, lockstep=True)
    zero = np.zeros(6)
    t = 0
    # before: the reference held at lam_hold, tracked
    c.reference(lam_hold, zero, zero, t, 0.0)
    assert c.measurement(zero, zero, t, 0.0).kind == 'tracking'
    now = 0.0
    for _ in range(outage_steps):
        t += round(period_s * 1e9)
        now += 0.002
        cmd = c.measurement(zero, zero, t, now) or c.tick(now + 0.2)
        assert cmd.kind == 'stale'
    out_t, out_c, out_k, out_r = [], [], [], []
    t_back = t
    for _ in range(steps):
        t += round(period_s * 1e9)
        now += 0.002
        tau = (t - t_back) * 1e-9
        ref = lam_ref0 + v_ref * tau
        c.reference(ref, v_ref, zero, t, now)
        cmd = c.measurement(zero, zero, t, now)
        out_t.append(tau)
        out_c.append(cmd.force)
        out_k.append(cmd.kind)
        out_r.append(ref)
        if cmd.kind == 'tracking':
            break
    return np.array(out_t), np.array(out_c), out_k, np.array(out_r), c


HOLD = 0.2 + np.array([0.10, -0.05, 0.0, 0.02, 0.08, -0.1])  # mid-stroke


@pytest.mark.parametrize('v_ref', [0.0, 0.05, -0.05])
def test_the_return_from_the_held_pose_is_bounded_and_continuous(v_ref):
    """A reference that returns 0.18 m away (the outage the issue measured), still, or
    moving away from the held pose or towards it."""
    speed = 0.1
    lam_hold = HOLD
    lam_ref0 = lam_hold + np.array([-0.18, 0.10, 0.0, 0.05, -0.02, 0.15])
    vr = np.full(6, v_ref)
    t, cmd, kinds, refs, c = ramp_run(probe(recovery_speed=speed), lam_hold, lam_ref0, vr)
    # it starts exactly at the held stroke (the first command equals the held one) ...
    np.testing.assert_allclose(cmd[0], lam_hold, atol=1e-15)
    assert kinds[0] == 'recovering' and c.counts['recoveries'] == 1
    # ... ends exactly on the live reference, reported as tracking ...
    assert kinds[-1] == 'tracking' and all(k == 'recovering' for k in kinds[1:-1])
    np.testing.assert_allclose(cmd[-1], refs[-1], atol=1e-12)
    # ... in about 1.5 D / recovery_speed (D the largest distance, which moves with v_ref)
    dist = np.max(np.abs(refs - lam_hold), axis=1)
    assert t[-1] <= 1.5 * dist.max() / speed + 2e-3, (t[-1], dist.max())
    assert t[-1] >= 1.5 * dist.min() / speed - 2e-3, (t[-1], dist.min())
    # the applied stroke moves no faster than the reference plus recovery_speed (finite
    # differences of the readout, not the ramp's own speed formula)
    rate = np.abs(np.diff(cmd, axis=0)) / np.diff(t)[:, None]
    assert rate.max() <= abs(v_ref) + speed + 1e-9, rate.max()
    # and smoothly: its speed starts at zero and changes by at most a small step per period
    assert rate[0].max() <= 1e-3 * (abs(v_ref) + speed) + 1e-9
    assert np.abs(np.diff(rate, axis=0)).max() <= 0.01 * (abs(v_ref) + speed)


def test_the_ramps_reference_speed_is_the_derivative_of_its_stroke():
    """Read the applied speed (kd probe) and the applied stroke (kp probe) of the same run:
    the speed is the stroke's finite-difference derivative, so the PD is not fed a speed
    that contradicts the stroke it tracks."""
    lam_hold = HOLD
    lam_ref0 = lam_hold + np.array([-0.18, 0.10, 0.0, 0.05, -0.02, 0.15])
    vr = np.full(6, 0.05)
    t, lam_a, *_ = ramp_run(probe(), lam_hold, lam_ref0, vr)
    t2, v_a, *_ = ramp_run(speed_probe(), lam_hold, lam_ref0, vr)
    assert len(t) == len(t2)
    mid = 0.5 * (v_a[1:] + v_a[:-1])
    fd = np.diff(lam_a, axis=0) / np.diff(t)[:, None]
    # to first order in the period (the progress advances by its rate at the step's end, and
    # the rate changes as the reference moves): 1e-3 of the ramp's speed, where leaving out
    # a term (the blend's s v_ref, or its s_dot gap) would be off by 1e-2 to 1e-1 m/s
    assert np.abs(fd - mid)[:-1].max() <= 1e-3 * (0.05 + 0.1), np.abs(fd - mid).max()
    np.testing.assert_allclose(v_a[0], 0.0, atol=1e-15)  # the held pose is at rest
    np.testing.assert_allclose(v_a[-1], vr, atol=1e-12)  # and then the reference's speed


def test_the_first_command_after_an_outage_equals_the_held_one_with_real_gains():
    """With the default gains and feedforward: the command does not jump where the return
    starts (the held reference at zero speed is what pd_hold applied)."""
    g = gains(input_timeout_s=0.1)
    c = Controller(g, lockstep=True)
    f_hold = np.full(6, 40.0)
    c.reference(LAM_REF, V_REF, f_hold, 1 * MS, 0.0)
    c.measurement(LAM, V, 1 * MS, 0.0)
    stale = c.measurement(LAM, V, 2 * MS, 0.5)
    assert stale.kind == 'stale'
    # the reference returns 0.18 m away, moving, with another feedforward
    far = LAM_REF + 0.18
    c.reference(far, np.full(6, 0.13), np.full(6, 90.0), 3 * MS, 0.501)
    back = c.measurement(LAM, V, 3 * MS, 0.501)
    assert back.kind == 'recovering'
    np.testing.assert_allclose(back.force, stale.force, rtol=1e-12)
    np.testing.assert_allclose(back.force, pd_hold(LAM_REF, f_hold, LAM, V), rtol=1e-12)


def test_a_new_outage_during_the_return_holds_the_applied_reference_not_the_live_one():
    lam_hold = np.zeros(6)
    lam_ref0 = np.full(6, 0.2)
    g = probe(input_timeout_s=0.1)
    c = Controller(g, lockstep=True)
    zero = np.zeros(6)
    c.reference(lam_hold, zero, zero, 0, 0.0)
    c.measurement(zero, zero, 0, 0.0)
    assert c.measurement(zero, zero, 1 * MS, 0.5).kind == 'stale'
    now, t = 0.5, 1 * MS
    for _ in range(500):
        t += MS
        now += 0.001
        c.reference(lam_ref0, zero, zero, t, now)
        last = c.measurement(zero, zero, t, now)
    assert last.kind == 'recovering' and 0.0 < last.force[0] < 0.2
    held = c.measurement(zero, zero, t + MS, now + 0.5)  # references stop again
    assert held.kind == 'stale'
    np.testing.assert_allclose(held.force, last.force, rtol=1e-12)


# -- refusals ----------------------------------------------------------------------------------

LO, HI = -MODEL.l1, MODEL.l2 - MODEL.l1


@pytest.mark.parametrize('which, field, values, needle', [
    ('measurement', 'joint_states.position', [1e300] + [0.0] * 5, 'outside the cylinder'),
    ('measurement', 'joint_states.position', [0.0] * 3 + [HI + 1e-9] + [0.0] * 2,
     'outside the cylinder'),
    ('measurement', 'joint_states.position', [0.0] * 5 + [LO - 1e-9], 'outside the cylinder'),
    ('measurement', 'joint_states.velocity', [0.0, 11.0] + [0.0] * 4, 'max_input_speed'),
    ('measurement', 'joint_states.position', [math.nan] + [0.0] * 5, 'not finite'),
    ('reference', 'actuator_states.position', [0.0, -1e300] + [0.0] * 4,
     'outside the cylinder'),
    ('reference', 'actuator_states.velocity', [0.0] * 5 + [-1e6], 'max_input_speed'),
    ('reference', 'actuator_states.effort', [0.0, 0.0, 2e9, 0.0, 0.0, 0.0],
     'plausible force'),
    ('reference', 'actuator_states.effort', [0.0, 0.0, math.inf, 0.0, 0.0, 0.0],
     'not finite'),
])
def test_absurd_inputs_are_refused_named_and_the_last_good_input_kept(which, field, values,
                                                                      needle):
    c = Controller(gains())
    z = np.zeros(6)
    c.reference(LAM_REF, V_REF, F, 1 * MS, 0.0)
    good = c.measurement(LAM, V, 2 * MS, 0.001).force
    bad = np.array(values)
    if which == 'measurement':
        kind = 'position' if 'position' in field else 'velocity'
        got = c.measurement(bad if kind == 'position' else z, bad if kind == 'velocity' else z,
                            3 * MS, 0.002)
        counter = 'measurements refused'
    else:
        part = field.rsplit('.', 1)[1]
        args = [bad if p == part else (LAM_REF if p == 'position' else z)
                for p in ('position', 'velocity', 'effort')]
        got = c.reference(*args, 3 * MS, 0.002)
        counter = 'references refused'
    assert got is None
    assert c.counts[counter] == 1 and c.last_refused
    e = c.last_error
    assert e.field == field and needle in e.reason, (e.field, e.reason)
    assert 'np.' not in e.reason, e.reason  # a plain number, not a numpy repr
    k = int(np.argmax(~np.isfinite(bad) | (np.abs(bad) > 1e-12)))
    assert e.leg == 'ABCDEF'[k] and e.value[k] == bad[k] or math.isnan(bad[k])
    # the last good input is still in use: the next good measurement gets the same command
    again = c.measurement(LAM, V, 4 * MS, 0.003).force
    np.testing.assert_allclose(again, good, rtol=1e-12)
    assert not c.last_refused


def test_the_cylinder_ends_themselves_are_accepted():
    check_inputs(gains(), 'joint_states', np.array([LO, HI, 0.0, 0.0, LO, HI]), np.zeros(6))


def test_a_command_beyond_the_bound_is_never_returned():
    # kp 1e12 N/m: 1 cm of error asks for 1e10 N. Refused; before any good command, nothing
    g = gains(kp=[1e12])
    c = Controller(g)
    c.reference(LAM_REF, V_REF, F, 1 * MS, 0.0)
    assert c.measurement(LAM_REF + 0.01, V_REF, 2 * MS, 0.001) is None
    assert c.counts['commands refused'] == 1 and c.command_refused
    assert c.last_error.field == 'actuator_commands.data'
    assert 'beyond +-1e+09 N' in c.last_error.reason, c.last_error.reason
    # a good command (no error), then one beyond: the last good command is held
    ok = c.measurement(LAM_REF, V_REF, 3 * MS, 0.002)
    assert ok.kind == 'tracking' and not c.command_refused
    held = c.measurement(LAM_REF + 0.01, V_REF, 4 * MS, 0.003)
    assert held.kind == 'held'
    np.testing.assert_array_equal(held.force, ok.force)
    assert c.counts['commands refused'] == 2 and c.reference_state(0.003) == 'held'
    # on_stale zero: the fallback is zero force
    cz = Controller(gains(kp=[1e12], on_stale='zero'))
    cz.reference(LAM_REF, V_REF, F, 1 * MS, 0.0)
    np.testing.assert_array_equal(cz.measurement(LAM_REF + 0.01, V_REF, 2 * MS, 0.001).force,
                                  0.0)


def test_max_effort_clips_and_is_the_bound():
    g = gains(kp=[1e12], max_effort=[500.0])
    c = Controller(g)
    c.reference(LAM_REF, V_REF, F, 1 * MS, 0.0)
    cmd = c.measurement(LAM_REF + 0.01, V_REF, 2 * MS, 0.001)
    np.testing.assert_array_equal(cmd.force, -500.0)  # measured 1 cm above the reference
    with pytest.raises(Exception) as info:
        check_command(g, np.full(6, 501.0))
    assert 'beyond +-500 N' in str(info.value)


def test_check_command_refuses_anything_but_six_finite_values():
    g = gains()
    for bad, needle in ((np.zeros(5), 'shape'), (np.zeros(7), 'shape'),
                        (np.array([0, 0, np.nan, 0, 0, 0]), 'not finite'),
                        (np.array([0, 0, 0, 0, 0, -np.inf]), 'not finite'),
                        (np.array([0, 0, 0, 0, 0, 1.0000001e9]), 'beyond')):
        with pytest.raises(Exception) as info:
            check_command(g, bad)
        assert needle in str(info.value) and 'actuator_commands.data' in str(info.value)
    check_command(g, np.full(6, 1e9))


def test_the_bounds_agree_with_the_table_and_the_plant():
    from hybrid_robot_dynamics.sim.plant import MAX_FORCE
    assert MAX_COMMAND_N == MAX_FORCE
    assert spec('max_effort', CONTROLLER_PARAMETERS).high == MAX_COMMAND_N
    g = controller_gains()
    assert g.stroke_range == (MODEL.stroke_min, MODEL.stroke_max)
    assert spec('recovery_speed', CONTROLLER_PARAMETERS).unit == 'm/s'
    assert spec('max_input_speed', CONTROLLER_PARAMETERS).unit == 'm/s'


def test_real_time_the_return_ramps_too():
    """Real time (newest reference per measurement): references stop for longer than the
    timeout, then come back 0.1 m away; the first command is the held one, the applied
    stroke then moves to the live reference no faster than recovery_speed."""
    g = probe(input_timeout_s=0.1, recovery_speed=0.1)
    c = Controller(g)
    zero = np.zeros(6)
    held = np.full(6, 0.05)
    c.reference(held, zero, zero, 0, 0.0)
    assert c.measurement(zero, zero, 1 * MS, 0.001).kind == 'tracking'
    assert c.measurement(zero, zero, 2 * MS, 0.5).kind == 'stale'
    assert c.reference_state(0.5) == 'stale'
    out, t, now = [], 2 * MS, 0.5
    while True:
        t += MS
        now += 0.001
        c.reference(held + 0.1, zero, zero, t, now)
        cmd = c.measurement(zero, zero, t, now)
        out.append(cmd.force[0])
        if cmd.kind == 'tracking':
            break
        assert cmd.kind == 'recovering' and c.reference_state(now) == 'recovering'
    out = np.array(out)
    assert out[0] == pytest.approx(0.05, abs=1e-15)
    assert out[-1] == pytest.approx(0.15, abs=1e-12)
    assert np.max(np.diff(out)) <= 0.1 * 1e-3 + 1e-12
    assert len(out) == pytest.approx(1.5 * 0.1 / 0.1 / 1e-3, abs=2)


def test_after_zero_force_the_return_starts_at_the_measured_stroke():
    """With on_stale zero (or hold_last) nothing held the pose: the return starts where the
    robot is, so the first command has no stroke error to correct."""
    for on_stale in ('zero', 'hold_last'):
        g = probe(input_timeout_s=0.1, on_stale=on_stale)
        c = Controller(g, lockstep=True)
        zero = np.zeros(6)
        c.reference(zero, zero, zero, 0, 0.0)
        c.measurement(zero, zero, 0, 0.0)
        fell = np.full(6, -0.2)  # the robot sank while nothing held it
        stale = c.measurement(fell, zero, 1 * MS, 0.5)
        assert stale.kind == 'stale'
        if on_stale == 'zero':
            np.testing.assert_array_equal(stale.force, 0.0)
        c.reference(np.full(6, 0.1), zero, zero, 2 * MS, 0.501)
        back = c.measurement(fell, zero, 2 * MS, 0.501)
        assert back.kind == 'recovering', on_stale
        np.testing.assert_allclose(back.force, 0.0, atol=1e-15)  # lambda_applied = lambda


def test_the_watchdog_before_the_first_reference_does_nothing():
    c = Controller(gains(), lockstep=True)
    assert c.tick(0.0) is None
    c.measurement(LAM, V, 1 * MS, 0.0)
    assert c.tick(10.0) is None  # a state waits, no reference yet: nothing to command
    assert c.reference_state(10.0) == 'waiting' and not c.measurement_stale(0.0)
