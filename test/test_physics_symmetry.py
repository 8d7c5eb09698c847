"""Threefold symmetry of the robot about the vertical through O.

The legs sit at azimuths 0, +120 deg, -120 deg (A/D, B/E, C/F) and every joint axis is built
the same way at each azimuth, so turning a whole motion by +120 deg about z (positions,
velocities, accelerations, omega and eps as vectors, Q -> Rz Q Rz^T) turns the robot into
itself with every leg moved one place on: the rotated motion's leg B does what leg A did, C
what B did, and A what C did (A -> B -> C -> A, D -> E -> F -> D). In arrays:
out_rotated[:, [1, 2, 0, 4, 5, 3]] == out[:, [0, 1, 2, 3, 4, 5]]. The scalar lock moment about
z is unchanged. Gravity must turn along with the motion unless it is vertical.
"""

import math

import numpy as np
import pytest

import reference_model as rm
from helpers import assert_close
from hybrid_robot_dynamics import PlatformState, build_model, inverse_dynamics, time_grid
from hybrid_robot_dynamics import trajectories as traj

# where each leg's values go under a +120 deg turn: A->B, B->C, C->A, D->E, E->F, F->D
PLUS_120 = [1, 2, 0, 4, 5, 3]
MINUS_120 = [2, 0, 1, 5, 3, 4]
VERTICAL_GRAVITY_CASES = ['joint', 'com', 'cross', 'asymmetric legs', 'tangential']
# the platform tensor must itself be invariant under the turn (Jxx = Jyy); the leg tensors need
# not be, their frames turn with the legs
CASES = dict(rm.CASES)
CASES['asymmetric legs'] = {**rm.CASES['asymmetric'],
                            'inertia.upper_platform_diagonal': [0.6, 0.6, 1.2]}


def _rotated(state: PlatformState, angle: float) -> PlatformState:
    Rz = rm.rot_z(angle)
    qz = rm.axis_angle_quat((0.0, 0.0, 1.0), angle)
    qz_inv = qz * np.array([-1.0, -1.0, -1.0, 1.0])
    q = np.array([rm.quat_mul(rm.quat_mul(qz, qi), qz_inv) for qi in state.quaternion])
    return PlatformState(state.position @ Rz.T, state.velocity @ Rz.T,
                         state.acceleration @ Rz.T, q, state.angular_velocity @ Rz.T,
                         state.angular_acceleration @ Rz.T)


def _motion(seed=7, n=12):
    """General-scenario states at several instants plus random extra rates."""
    rng = np.random.default_rng(seed)
    s = traj.scenario_state('general', np.linspace(0.0, 2.4, n), 0.8)
    return PlatformState(s.position, s.velocity + rng.uniform(-0.2, 0.2, (n, 3)),
                         s.acceleration + rng.uniform(-1, 1, (n, 3)), s.quaternion,
                         s.angular_velocity + rng.uniform(-0.5, 0.5, (n, 3)),
                         s.angular_acceleration + rng.uniform(-2, 2, (n, 3)))


def _check_permuted(res, rot, perm, what):
    for name in ('displacement', 'velocity', 'force', 'power'):
        a = getattr(res, name)
        b = getattr(rot, name)
        scale = max(np.abs(a).max(), 1e-3)
        out = np.empty_like(b)
        out[:, perm] = a
        assert_close(b, out, atol=1e-10 * scale, what=f'{what}: {name} after the turn')
    assert_close(rot.lock_torque, res.lock_torque,
                 atol=1e-10 * max(np.abs(res.lock_torque).max(), 1e-3), what=f'{what}: tau')


@pytest.mark.parametrize('case', VERTICAL_GRAVITY_CASES)
def test_vertical_yaw_keeps_the_legs_of_each_module_equal(case):
    m = build_model(CASES[case])
    res = inverse_dynamics(m, traj.scenario_state('vertical_yaw', time_grid(0.01, 3.0), m.h))
    for name in ('displacement', 'velocity', 'force', 'power'):
        a = getattr(res, name)
        scale = np.abs(a).max()
        for legs in ((0, 1, 2), (3, 4, 5)):
            for j in legs[1:]:
                assert_close(a[:, j], a[:, legs[0]], atol=1e-10 * scale,
                             what=f'vertical_yaw {name}: leg {"ABCDEF"[j]} vs '
                                  f'{"ABCDEF"[legs[0]]} ({case})')
    # the symmetry test is not vacuous: the forces do change along the motion
    assert np.ptp(res.force[:, 0]) > 1.0 and np.ptp(res.force[:, 3]) > 0.1


@pytest.mark.parametrize('case', VERTICAL_GRAVITY_CASES)
def test_turning_the_motion_by_120_degrees_moves_every_leg_one_place_on(case):
    m = build_model(CASES[case])
    s = _motion()
    res = inverse_dynamics(m, s)
    _check_permuted(res, inverse_dynamics(m, _rotated(s, 2 * math.pi / 3)), PLUS_120,
                    f'+120 deg ({case})')
    _check_permuted(res, inverse_dynamics(m, _rotated(s, -2 * math.pi / 3)), MINUS_120,
                    f'-120 deg ({case})')


def test_a_120_degree_turn_is_not_the_identity():
    """The permutation check is sharp: without permuting, the outputs differ."""
    m = build_model()
    s = _motion()
    a = inverse_dynamics(m, s).force
    b = inverse_dynamics(m, _rotated(s, 2 * math.pi / 3)).force
    assert np.abs(a - b).max() > 1.0
    # and a turn by another angle is no symmetry at all
    c = inverse_dynamics(m, _rotated(s, 0.5)).force
    assert np.abs(np.sort(a, axis=1) - np.sort(c, axis=1)).max() > 1e-2


def test_an_anisotropic_platform_breaks_the_symmetry():
    """Jxx != Jyy: the turned motion is a different motion of the platform's inertia."""
    m = build_model(rm.CASES['asymmetric'])
    s = _motion()
    a = inverse_dynamics(m, s).force
    b = inverse_dynamics(m, _rotated(s, 2 * math.pi / 3)).force
    assert np.abs(b[:, PLUS_120] - a).max() > 1e-2


def test_off_vertical_gravity_must_turn_with_the_motion():
    g = np.array([0.8, -0.4, -9.7])
    s = _motion()
    res = inverse_dynamics(build_model({'gravity': g.tolist()}), s)
    turned = _rotated(s, 2 * math.pi / 3)
    g_turned = rm.rot_z(2 * math.pi / 3) @ g
    rot = inverse_dynamics(build_model({'gravity': g_turned.tolist()}), turned)
    _check_permuted(res, rot, PLUS_120, 'tilted gravity turned along')
    # with the gravity left as it was, the symmetry is broken
    stale = inverse_dynamics(build_model({'gravity': g.tolist()}), turned)
    assert np.abs(stale.force[:, PLUS_120] - res.force).max() > 1e-2
