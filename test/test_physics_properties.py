"""Property tests over random reachable states (hypothesis, derandomized: fixed examples).

States: G within 4 cm of the axis at heights 0.6..0.95 m, Euler angles up to 0.4 rad, random
velocities and accelerations; plus states at the workspace edge, where the most extended (or
most retracted) lower leg is within 1 mm of its stroke limit (-l1 or l2 - l1). Identities:

* the batch path and the single-sample path agree to round-off;
* for fixed pose and velocity the forces are affine in the accelerations (G_ddot, eps);
* for fixed pose and zero acceleration the forces are quadratic in the velocities
  (G_dot, omega): f(2v) - f(0) = 4 (f(v) - f(0));
* at rest the forces are linear in gravity, and all masses and inertias scaled by c scale every
  force by c;
* on a few samples, the forces equal the independent reference model's;
* a state just outside the workspace raises WorkspaceError naming its sample and leg.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

import reference_model as rm
from helpers import assert_close
from hybrid_robot_dynamics import (PlatformState, WorkspaceError, build_model,
                                   inverse_dynamics, inverse_dynamics_one)
from hybrid_robot_dynamics import trajectories as traj

MANY = settings(max_examples=200, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
FEW = settings(max_examples=8, derandomize=True, deadline=None, database=None,
               suppress_health_check=[HealthCheck.too_slow])

MODEL = build_model()
ROBOT = rm.RefRobot()
LO, HI = -(rm.home_length(ROBOT) - ROBOT.l3), ROBOT.l2 - (rm.home_length(ROBOT) - ROBOT.l3)


def fl(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vec(lo, hi, n=3):
    return st.tuples(*[fl(lo, hi)] * n).map(np.array)


def _lower_z_for(xy, lam_target):
    """Heights at which each lower leg has displacement lam_target (G at (xy, z))."""
    L0 = rm.home_length(ROBOT)
    S1, S4 = rm.joint_points(ROBOT, np.array([xy[0], xy[1], 0.0, 0.0, 0.0, 0.0]))
    d2 = ((S4[:3, :2] - S1[:3, :2]) ** 2).sum(axis=1)
    return np.sqrt((L0 + lam_target) ** 2 - d2)


@st.composite
def poses(draw, edge=None):
    """x = (G, alpha) inside the workspace; edge 'low'/'high' puts the extreme lower leg
    within 1 mm of that stroke limit (inside), 'out_low'/'out_high' just outside it."""
    xy = draw(vec(-0.04, 0.04, 2))
    alpha = draw(vec(-0.4, 0.4))
    if edge is None:
        z = draw(fl(0.6, 0.95))
    else:
        delta = draw(fl(1e-9, 1e-3))
        if edge == 'low':
            z = _lower_z_for(xy, LO + delta).max()
        elif edge == 'high':
            z = _lower_z_for(xy, HI - delta).min()
        elif edge == 'out_low':
            z = _lower_z_for(xy, LO - delta).min()
        else:
            z = _lower_z_for(xy, HI + delta).max()
    x = np.concatenate([xy, [z], alpha])
    lam = rm.displacements(ROBOT, x)
    inside = bool(((lam >= LO) & (lam <= HI)).all())
    assume(inside == (edge is None or not edge.startswith('out')))
    return x


any_pose = st.one_of(poses(), poses(edge='low'), poses(edge='high'))


@st.composite
def states(draw, pose=any_pose):
    """(G, G_dot, G_ddot, q, omega, eps) as arrays."""
    x = draw(pose)
    q = rm.matrix_to_quat(rm.orientation(x[3:]))
    return (x[:3], draw(vec(-0.5, 0.5)), draw(vec(-3.0, 3.0)), q, draw(vec(-1.0, 1.0)),
            draw(vec(-5.0, 5.0)))


def _batch(samples):
    return PlatformState(*(np.array([s[i] for s in samples]) for i in range(6)))


def _forces(model, G, Gd, Gdd, q, w, e):
    return inverse_dynamics(model, _batch([(G, Gd, Gdd, q, w, e)])).force[0]


# ------------------------------------------------------------------------------------------

@MANY
@given(st.lists(states(), min_size=1, max_size=6))
def test_batch_equals_single_sample_path(samples):
    res = inverse_dynamics(MODEL, _batch(samples))
    for i, s in enumerate(samples):
        one = inverse_dynamics_one(MODEL, *[v.tolist() for v in s])
        for name in ('displacement', 'velocity', 'force', 'power'):
            batch = getattr(res, name)
            scale = np.abs(batch).max()
            assert_close(getattr(one, name), batch[i], rtol=1e-12, atol=1e-12 * scale,
                         what=f'{name}, sample {i}: single vs batch')
        for name in ('min_singular_value', 'condition', 'lock_torque'):
            batch = getattr(res, name)
            assert_close(getattr(one, name), batch[i], rtol=1e-12,
                         atol=1e-12 * np.abs(batch).max(), what=f'{name}, sample {i}')


@MANY
@given(states(), vec(-3.0, 3.0), vec(-5.0, 5.0))
def test_forces_are_affine_in_the_accelerations(s, Gdd2, eps2):
    G, Gd, Gdd1, q, w, eps1 = s
    z = np.zeros(3)
    f0 = _forces(MODEL, G, Gd, z, q, w, z)
    f1 = _forces(MODEL, G, Gd, Gdd1, q, w, eps1)
    f2 = _forces(MODEL, G, Gd, Gdd2, q, w, eps2)
    f12 = _forces(MODEL, G, Gd, Gdd1 + Gdd2, q, w, eps1 + eps2)
    scale = max(np.abs(f).max() for f in (f0, f1, f2, f12))
    assert_close(f1 + f2 - f0, f12, atol=1e-11 * scale, what='f(a1) + f(a2) - f(0) vs f(a1+a2)')


@MANY
@given(states())
def test_forces_are_quadratic_in_the_velocities(s):
    G, Gd, _, q, w, _ = s
    z = np.zeros(3)
    f0 = _forces(MODEL, G, z, z, q, z, z)
    f1 = _forces(MODEL, G, Gd, z, q, w, z)
    f2 = _forces(MODEL, G, 2 * Gd, z, q, 2 * w, z)
    f3 = _forces(MODEL, G, -Gd, z, q, -w, z)
    scale = max(np.abs(f).max() for f in (f0, f1, f2))
    assert_close(f2 - f0, 4 * (f1 - f0), atol=1e-11 * scale,
                 what='f(2v) - f(0) vs 4 (f(v) - f(0))')
    assert_close(f3, f1, atol=1e-11 * scale, what='f(-v) vs f(v)')


@MANY
@given(poses(), fl(0.1, 3.0), vec(-10.0, 10.0))
def test_static_forces_are_linear_in_gravity(x, k, g):
    q = rm.matrix_to_quat(rm.orientation(x[3:]))
    z = np.zeros(3)
    f = _forces(build_model({'gravity': g.tolist()}), x[:3], z, z, q, z, z)
    fk = _forces(build_model({'gravity': (k * g).tolist()}), x[:3], z, z, q, z, z)
    assert_close(fk, k * f, atol=1e-12 * max(np.abs(fk).max(), 1e-300),
                 what='f(k g) vs k f(g)')
    f0 = _forces(build_model({'gravity': [0.0, 0.0, 0.0]}), x[:3], z, z, q, z, z)
    assert_close(f0, np.zeros(6), atol=1e-15, what='no gravity, at rest')


SCALED = ('inertia.cross_mass', 'inertia.cylinder_mass', 'inertia.piston_mass',
          'inertia.lower_platform_mass', 'inertia.upper_platform_mass')
SCALED_DIAG = ('inertia.cross_diagonal', 'inertia.cylinder_diagonal', 'inertia.piston_diagonal',
               'inertia.upper_platform_diagonal', 'inertia.upper_platform_products')


@MANY
@given(states(), fl(0.2, 5.0))
def test_forces_scale_with_all_masses_and_inertias(s, c):
    base = {**rm.CASES['payload']}
    m1 = build_model(base)
    p = m1.parameters
    scaled = {n: c * p[n] for n in SCALED}
    scaled.update({n: [c * v for v in p[n]] for n in SCALED_DIAG})
    f1 = _forces(m1, *s)
    fc = _forces(build_model({**base, **scaled}), *s)
    assert_close(fc, c * f1, atol=1e-12 * c * np.abs(f1).max(), what='f(c m, c J) vs c f')


@FEW
@given(poses(), vec(-0.5, 0.5, 6), vec(-2.0, 2.0, 6))
def test_random_states_match_the_reference_model(x, xd, xdd):
    for case in ('joint', 'asymmetric', 'payload'):
        model = build_model(rm.CASES[case])
        robot = rm.robot_from_parameters(rm.CASES[case])
        tr = rm.polynomial_trajectory(x, xd, xdd)
        G, Gd, Gdd, q, w, e = rm.platform_state(robot, tr, 0.0)
        lib = inverse_dynamics(model, _batch([(G, Gd, Gdd, q, w, e)]))
        ref = rm.inverse_dynamics(robot, tr, 0.0)
        peak = np.abs(ref.force).max()
        assert_close(lib.force[0], ref.force, atol=1e-7 * peak, what=f'f vs reference ({case})')
        assert_close(lib.lock_torque[0], ref.lock_moment, atol=1e-7 * peak,
                     what=f'tau_lock vs reference ({case})')
        assert_close(lib.velocity[0], ref.velocity, atol=1e-9, what=f'v vs reference ({case})')


@MANY
@given(st.lists(states(pose=poses()), min_size=1, max_size=5),
       st.one_of(poses(edge='out_low'), poses(edge='out_high')), st.data())
def test_states_outside_the_workspace_are_refused_with_sample_and_leg(samples, bad_x, data):
    k = data.draw(st.integers(0, len(samples)), label='bad sample index')
    q = rm.matrix_to_quat(rm.orientation(bad_x[3:]))
    bad = (bad_x[:3], np.zeros(3), np.zeros(3), q, np.zeros(3), np.zeros(3))
    samples = samples[:k] + [bad] + samples[k:]
    lam = rm.displacements(ROBOT, bad_x)
    leg = 'ABCDEF'[int(np.argmax((lam < LO) | (lam > HI)))]
    with pytest.raises(WorkspaceError) as err:
        inverse_dynamics(MODEL, _batch(samples))
    assert (err.value.sample, err.value.leg) == (k, leg), str(err.value)
    assert f'sample {k}' in str(err.value) and f'leg {leg}' in str(err.value)
    with pytest.raises(WorkspaceError) as err:
        inverse_dynamics_one(MODEL, *[v.tolist() for v in bad])
    assert (err.value.sample, err.value.leg) == (0, leg), str(err.value)


# ------------------------------------------------------------------------------------------
# the two inertia readings

def test_joint_and_com_readings_give_different_dynamics():
    t = time_grid = np.linspace(0.0, 3.0, 61)
    s = traj.scenario_state('general', time_grid, 0.8)
    fj = inverse_dynamics(build_model({'inertia.reference': 'joint'}), s).force
    fc = inverse_dynamics(build_model({'inertia.reference': 'com'}), s).force
    assert np.abs(fj - fc).max() > 1e-3, (t, np.abs(fj - fc).max())
    # ... but the same statics (only masses and mass centres matter at rest)
    rest = PlatformState.at_rest(s.position, s.quaternion)
    assert_close(inverse_dynamics(build_model({'inertia.reference': 'joint'}), rest).force,
                 inverse_dynamics(build_model({'inertia.reference': 'com'}), rest).force,
                 rtol=1e-12, atol=1e-12, what='joint vs com statics along general')
    # the parallel-axis shift is what separates them: joint reading = com reading with the
    # central tensors the shift gives
    J2c = np.diag(rm.body_tensors(rm.RefRobot())[1])
    J3c = np.diag(rm.body_tensors(rm.RefRobot())[2])
    shifted = build_model({'inertia.reference': 'com', 'inertia.cylinder_diagonal': J2c.tolist(),
                           'inertia.piston_diagonal': J3c.tolist()})
    assert_close(inverse_dynamics(shifted, s).force, fj, rtol=1e-12, atol=1e-11,
                 what='joint reading vs com reading of the shifted tensors')
    assert math.isclose(J2c[1], 0.325 - 1.0 * 0.5 ** 2)
