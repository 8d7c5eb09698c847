"""Forward kinematics against an independent inverse kinematics.

The strokes and their rates come from test/reference_model.py, which shares no code with the
library: its displacements are leg lengths of its own joint points, and its twist Jacobian is
a finite difference of them (4th order, step 1e-4: rates to ~1e-11). The library's forward
kinematics must give back the pose (and twist) the reference started from:

* random poses, one at a time, from the default seed (home), for several geometries;
* the paper's scenarios and a fast multi-sine as batches (each sample continued from the
  previous one), with the twist;
* the batch equals a sequential continuation of one-sample calls (each from the previous
  solution) also where the block seeding has to restart;
* both branches of the lower module's closed form reproduce the lower leg lengths;
* every refusal: a stroke outside the cylinder (each leg, both ends), lower strokes no
  position has, an upper leg that cannot reach, upper strokes with no common orientation (no
  convergence), a singular pose, NaN and malformed input; the first bad sample of a batch is
  named and nothing is returned.

Tolerances: the pose to 1e-12 (the leg-length residual is <= 1e-12 m and the Jacobian's
smallest singular value is >= ~0.05 on these poses), the twist to 1e-9 (the reference's rates
carry ~1e-11, times the condition number ~15).
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import reference_model as rm
from helpers import assert_close
from hybrid_robot_dynamics import (ConvergenceError, HybridRobotError, PlatformState,
                                   SingularConfigurationError, StateError, WorkspaceError,
                                   build_model, forward_kinematics, inverse_dynamics)
from hybrid_robot_dynamics import forward as fwd
from hybrid_robot_dynamics import trajectories as traj

SEEDED = settings(max_examples=60, derandomize=True, deadline=None, database=None,
                  suppress_health_check=[HealthCheck.too_slow])
CASES = {'paper': {}, 'geometry': rm.CASES['geometry'], 'tangential': rm.CASES['tangential']}


def _rotation_close(q, R, atol, what):
    x, y, z, w = q
    Rq = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                   [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                   [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    assert_close(Rq, R, atol=atol, what=what)
    assert w >= 0.0, q


def _strokes(robot, x):
    return rm.displacements(robot, x)


@SEEDED
@given(st.sampled_from(sorted(CASES)), st.tuples(*[st.floats(-0.04, 0.04)] * 2),
       st.floats(0.62, 0.95), st.tuples(*[st.floats(-0.4, 0.4)] * 3))
def test_random_poses_from_home(case, xy, z, alpha):
    model = build_model(CASES[case])
    robot = rm.robot_from_parameters(CASES[case])
    x = np.array([*xy, z + model.h - 0.8, *alpha])
    lam = _strokes(robot, x)
    fk = forward_kinematics(model, lam)
    assert fk.position.shape == (3,) and fk.quaternion.shape == (4,)
    assert fk.velocity is None and fk.angular_velocity is None
    assert_close(fk.position, x[:3], atol=1e-12, what=f'G ({case})')
    _rotation_close(fk.quaternion, rm.orientation(x[3:]), 1e-12, f'Q ({case})')
    # the independent leg lengths of the returned pose
    back = rm.displacements_GQ(robot, fk.position, rm.orientation(x[3:]))
    assert_close(back, lam, atol=1e-12, what='leg-length residual')
    assert fk.residual <= fwd.RESIDUAL_TOL


@SEEDED
@given(st.tuples(*[st.floats(-0.04, 0.04)] * 2), st.floats(0.65, 0.95),
       st.tuples(*[st.floats(-0.35, 0.35)] * 3), st.tuples(*[st.floats(-0.5, 0.5)] * 3),
       st.tuples(*[st.floats(-1.0, 1.0)] * 3))
def test_twist_from_the_stroke_rates(xy, z, alpha, G_dot, omega):
    model = build_model()
    robot = rm.RefRobot()
    x = np.array([*xy, z, *alpha])
    Q = rm.orientation(x[3:])
    rates = rm.twist_jacobian(robot, x[:3], Q) @ np.array([*G_dot, *omega])
    fk = forward_kinematics(model, _strokes(robot, x), rates)
    assert_close(fk.velocity, G_dot, atol=1e-9, what='G_dot')
    assert_close(fk.angular_velocity, omega, atol=1e-9, what='omega')


def _path_strokes(robot, x, xd=None):
    """Strokes (N, 6) and, with xd, rates by the reference's twist Jacobian (E maps alpha_dot
    to omega in the base frame)."""
    lam = np.array([_strokes(robot, xi) for xi in x])
    if xd is None:
        return lam, None
    state = traj.state_from_task(x, xd, np.zeros_like(x))
    twist = np.hstack([state.velocity, state.angular_velocity])
    rates = np.array([rm.twist_jacobian(robot, xi[:3], rm.orientation(xi[3:])) @ tw
                      for xi, tw in zip(x, twist)])
    return lam, rates, state


@pytest.mark.parametrize('scenario', sorted(traj.SCENARIOS))
def test_the_paper_scenarios_as_batches(scenario):
    model = build_model()
    robot = rm.RefRobot()
    t = traj.time_grid(0.05)
    x, xd, _ = traj.task_coordinates(scenario, t, model.h)
    lam, rates, state = _path_strokes(robot, x, xd)
    fk = forward_kinematics(model, lam, rates)
    assert fk.position.shape == (len(t), 3) and fk.residual.shape == (len(t),)
    assert_close(fk.position, state.position, atol=1e-12, what=f'G ({scenario})')
    q = state.quaternion * np.where(state.quaternion[:, 3:] < 0, -1.0, 1.0)
    assert_close(fk.quaternion, q, atol=1e-12, what=f'q ({scenario})')
    assert_close(fk.velocity, state.velocity, atol=1e-9, what=f'G_dot ({scenario})')
    assert_close(fk.angular_velocity, state.angular_velocity, atol=1e-9,
                 what=f'omega ({scenario})')
    assert fk.residual.max() <= fwd.RESIDUAL_TOL


def _fast_path(model, n, seed=1):
    """A multi-sine that keeps the normalised singular values above 0.03 (a path through a
    singularity has no unique continuation: there the strokes cannot tell whether the
    robot went on or turned back)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 4.0, n)[:, None]
    amp = np.array([0.03, 0.03, 0.08, 0.35, 0.35, 0.3])
    w = rng.uniform(1.0, 4.0, 6)
    x = amp * np.sin(w * t + rng.uniform(0, 6.28, 6))
    x[:, 2] += model.h
    return x


def _sequential(model, lam):
    out, near = [], None
    for row in lam:
        fk = forward_kinematics(model, row, near=near)
        out.append(fk.quaternion)
        near = fk.quaternion
    return np.array(out)


def _batch_vs_sequential(model, lam, batch):
    """Two solutions of one sample, each with a leg-length residual of a few 1e-16 m, differ
    by at most ~residual / sigma_min (m / (m/rad))."""
    sigma = inverse_dynamics(model, PlatformState.at_rest(batch.position, batch.quaternion)
                             ).min_singular_value * model.r
    assert_close(batch.quaternion, _sequential(model, lam), atol=(1e-14 / sigma)[:, None],
                 what='batch vs sequential continuation')


@pytest.mark.parametrize('first, largest', [(64, 4096), (4096, 4096), (1, 1)])
def test_a_batch_is_the_sequential_continuation(monkeypatch, first, largest):
    model = build_model()
    x = _fast_path(model, 400)
    at_rest = traj.state_from_task(x, np.zeros_like(x), np.zeros_like(x))
    assert inverse_dynamics(model, at_rest).min_singular_value.min() > 0.03
    lam, _ = _path_strokes(rm.RefRobot(), x)
    monkeypatch.setattr(fwd, '_FIRST_BLOCK', first)
    monkeypatch.setattr(fwd, '_LARGEST_BLOCK', largest)
    batch = forward_kinematics(model, lam)
    _batch_vs_sequential(model, lam, batch)
    for i, xi in enumerate(x):
        _rotation_close(batch.quaternion[i], rm.orientation(xi[3:]), 1e-11, f'Q sample {i}')


@pytest.mark.parametrize('fault', ['other solution', 'no convergence'])
def test_a_block_solution_off_the_path_is_replaced(monkeypatch, fault):
    """Fault injection: the block's first solve (from the block's seed) returns, for the
    samples from 40 on, another solution of the same strokes (the upper module's other
    assembly mode, reached from a seed 1.2 rad away in yaw) or a failure, as a far seed may;
    the re-solve from each predecessor must notice, keep the sequential answer and restart
    after it."""
    model = build_model()
    x = _fast_path(model, 300, seed=4)
    lam, _ = _path_strokes(rm.RefRobot(), x)
    newton = fwd._newton
    calls = []

    def faulty(model_, L, seeds):
        q, worst = newton(model_, L, seeds)
        calls.append(len(L))
        if len(calls) == 1:  # the first block's solves from its one seed
            q = q.copy()
            worst = worst.copy()
            if fault == 'other solution':
                turn = np.zeros((3, len(q) - 40))
                turn[2] = -1.2
                other, w_other = newton(model_, L[40:], fwd._rotate(q[40:], turn))
                assert (w_other <= 1e-12).all() and (fwd._angle(other, q[40:]) > 0.1).all()
                q[40:] = other
            else:
                worst[40:] = np.inf
        return q, worst

    monkeypatch.setattr(fwd, '_newton', faulty)
    batch = forward_kinematics(model, lam)
    monkeypatch.setattr(fwd, '_newton', newton)
    assert len(calls) > 2, calls  # restarted after the fault
    _batch_vs_sequential(model, lam, batch)
    for i, xi in enumerate(x):
        _rotation_close(batch.quaternion[i], rm.orientation(xi[3:]), 1e-11, f'Q sample {i}')


def test_both_branches_of_the_lower_closed_form():
    model = build_model()
    robot = rm.RefRobot()
    rng = np.random.default_rng(5)
    x = np.column_stack([rng.uniform(-0.05, 0.05, (50, 2)), rng.uniform(0.55, 1.0, 50),
                         np.zeros((50, 3))])
    lam = np.array([_strokes(robot, xi) for xi in x])[:, :3]
    above, below = fwd.lower_platform_positions(model, lam)
    assert (above[:, 2] > 0).all() and (below[:, 2] < 0).all()
    assert_close(above, x[:, :3], atol=1e-12, what='branch above')
    for G in (above, below):
        for i in range(50):
            got = rm.displacements(robot, np.concatenate([G[i], np.zeros(3)]))[:3]
            assert_close(got, lam[i], atol=1e-12, what=f'lower legs, branch z {G[i, 2]:.3f}')
    assert_close(below, above * [1.0, 1.0, -1.0], rtol=0.0, what='mirror images')


# ------------------------------------------------------------------------------------------
# refusals

MODEL = build_model()
GOOD = _strokes(rm.RefRobot(), np.array([0.02, -0.01, 0.75, 0.1, -0.2, 0.15]))


def _batch_with(row, at=2, n=5):
    lam = np.tile(GOOD, (n, 1))
    lam[at] = row
    return lam


@pytest.mark.parametrize('leg', range(6))
@pytest.mark.parametrize('end', ['min', 'max'])
def test_a_stroke_outside_the_cylinder(leg, end):
    row = GOOD.copy()
    row[leg] = MODEL.stroke_min - 1e-9 if end == 'min' else MODEL.stroke_max + 1e-9
    with pytest.raises(WorkspaceError) as err:
        forward_kinematics(MODEL, _batch_with(row))
    e = err.value
    assert (e.sample, e.leg, e.field) == (2, 'ABCDEF'[leg], 'strokes'), str(e)
    assert 'cylinder' in str(e)


def test_lower_strokes_no_position_has():
    row = GOOD.copy()
    row[:3] = [MODEL.stroke_max, MODEL.stroke_min, MODEL.stroke_min]
    with pytest.raises(WorkspaceError) as err:
        forward_kinematics(MODEL, _batch_with(row))
    assert (err.value.sample, err.value.leg) == (2, 'ABC'), str(err.value)


def test_an_upper_leg_that_cannot_reach():
    row = GOOD.copy()
    row[4] = 0.6   # leg E longer than |S1 - H| + r
    with pytest.raises(WorkspaceError) as err:
        forward_kinematics(MODEL, _batch_with(row))
    assert (err.value.sample, err.value.leg) == (2, 'E'), str(err.value)


def test_upper_strokes_without_a_common_orientation_do_not_converge():
    row = GOOD.copy()
    row[3:] = [0.28, -0.1, -0.1]   # each leg reaches its circle, not all three at once
    with pytest.raises(ConvergenceError) as err:
        forward_kinematics(MODEL, _batch_with(row))
    assert (err.value.sample, err.value.leg) == (2, 'DEF'), str(err.value)
    assert isinstance(err.value, HybridRobotError)


def test_a_singular_pose():
    """The upper block is singular at a yaw of -nu (test_conditioning)."""
    th = -MODEL.nu
    R = rm.orientation([0.0, 0.0, th])
    row = rm.displacements_GQ(rm.RefRobot(), [0.0, 0.0, MODEL.h], R)
    with pytest.raises(SingularConfigurationError) as err:
        forward_kinematics(MODEL, _batch_with(row), near=[0.0, 0.0, math.sin(th / 2),
                                                          math.cos(th / 2)])
    assert (err.value.sample, err.value.leg) == (2, 'DEF'), str(err.value)
    # a little away from it the pose is found
    R = rm.orientation([0.0, 0.0, th + 0.05])
    fk = forward_kinematics(MODEL, rm.displacements_GQ(rm.RefRobot(), [0.0, 0.0, MODEL.h], R))
    _rotation_close(fk.quaternion, R, 1e-11, 'near the singularity')


@pytest.mark.parametrize('strokes, rates, near, field', [
    (np.full(5, 0.0), None, None, 'strokes'),
    (np.zeros((3, 7)), None, None, 'strokes'),
    ('abc', None, None, 'strokes'),
    (np.zeros((3, 6)), np.zeros((2, 6)), None, 'stroke_rates'),
    (np.zeros(6), None, [0.0, 0.0, 0.0], 'near'),
    (np.zeros(6), None, [0.0, 0.0, 0.1, 1.0], 'near'),
    (np.zeros(6), None, [0.0, 0.0, np.nan, 1.0], 'near'),
])
def test_malformed_input(strokes, rates, near, field):
    with pytest.raises(StateError) as err:
        forward_kinematics(MODEL, strokes, rates, near)
    assert err.value.field == field, str(err.value)


@pytest.mark.parametrize('field', ['strokes', 'stroke_rates'])
def test_nan_input_names_the_sample(field):
    lam = np.tile(GOOD, (4, 1))
    rates = np.zeros((4, 6))
    (lam if field == 'strokes' else rates)[3, 1] = np.nan
    with pytest.raises(StateError) as err:
        forward_kinematics(MODEL, lam, rates)
    assert (err.value.field, err.value.sample) == (field, 3), str(err.value)


def test_the_first_bad_sample_is_named():
    lam = np.tile(GOOD, (6, 1))
    lam[4, 0] = 5.0           # a stroke outside the cylinder, later
    lam[1, 3:] = [0.28, -0.1, -0.1]   # no convergence, earlier
    with pytest.raises(ConvergenceError) as err:
        forward_kinematics(MODEL, lam)
    assert err.value.sample == 1


def test_an_empty_batch():
    fk = forward_kinematics(MODEL, np.zeros((0, 6)), np.zeros((0, 6)))
    assert fk.position.shape == (0, 3) and fk.quaternion.shape == (0, 4)
    assert fk.velocity.shape == (0, 3)
