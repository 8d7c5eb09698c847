"""Statics: the robot held at rest against gravity.

Checked against (a) the model page's rounded home facts, (b) an independent Newton-Euler
solver with explicit joint reactions (test/reference_model.py, no virtual power), and (c) the
force balance of massless legs, which reduces the lower module to a tripod of two-force
members carrying both platforms.
"""

import math

import numpy as np
import pytest

import reference_model as rm
from helpers import assert_close
from hybrid_robot_dynamics import PlatformState, build_model, inverse_dynamics, static_forces

HOME = np.array([0.0, 0.0, 0.8, 0.0, 0.0, 0.0])
# model page facts, rounded to the digits shown: lower legs push, upper legs pull
HOME_LOWER_N = 66.031
HOME_UPPER_N = -2.5935
POSES = [  # x = (xG, yG, zG, a1, a2, a3): asymmetric, inside the workspace
    [0.03, -0.02, 0.70, 0.20, -0.10, 0.30],
    [-0.05, 0.04, 0.90, -0.35, 0.25, -0.15],
    [0.04, 0.05, 0.62, 0.10, 0.38, 0.05],
    [0.00, -0.05, 0.85, 0.30, 0.00, -0.40],
    [0.02, 0.01, 0.78, -0.05, -0.30, 0.20],
]


def _at_rest(x):
    x = np.atleast_2d(np.asarray(x, dtype=float))
    q = np.array([rm.matrix_to_quat(rm.orientation(a)) for a in x[:, 3:]])
    return PlatformState.at_rest(x[:, :3], q)


def _lib_statics(overrides, x):
    return inverse_dynamics(build_model(overrides), _at_rest(x))


@pytest.mark.parametrize('reading', ['joint', 'com'])
def test_home_facts(reading):
    f = _lib_statics({'inertia.reference': reading}, HOME).force[0]
    assert_close(f, [HOME_LOWER_N] * 3 + [HOME_UPPER_N] * 3, atol=1e-3,
                 what=f'home static forces ({reading})')


def test_reference_solver_reproduces_the_home_facts():
    st = rm.statics_newton_euler(rm.RefRobot(), HOME)
    assert st.residual < 1e-9 and st.actuator_null < 1e-9, st
    assert_close(st.force, [HOME_LOWER_N] * 3 + [HOME_UPPER_N] * 3, atol=1e-3,
                 what='Newton-Euler home forces')


def test_reference_solver_is_sharp():
    """The Newton-Euler solver is not a tautology: double a piston mass and the home forces
    move by far more than the tolerance used below."""
    a = rm.statics_newton_euler(rm.RefRobot(), HOME).force
    b = rm.statics_newton_euler(rm.RefRobot(m3=1.5), HOME).force
    assert np.abs(a - b).min() > 1e-2


@pytest.mark.parametrize('case', ['joint', 'cross', 'asymmetric', 'geometry', 'tangential',
                                  'payload'])
@pytest.mark.parametrize('pose', range(len(POSES)))
def test_static_forces_match_newton_euler(case, pose):
    x = POSES[pose]
    robot = rm.robot_from_parameters(rm.CASES[case])
    if case == 'geometry':
        x = list(x)
        x[2] += robot.h - 0.8
    st = rm.statics_newton_euler(robot, x)
    # the balance is consistent and fixes the actuator forces uniquely
    assert st.residual < 1e-9, st
    assert st.actuator_null < 1e-9, st
    res = _lib_statics(rm.CASES[case], x)
    scale = np.abs(st.force).max()
    assert_close(res.force[0], st.force, atol=1e-9 * scale, what=f'static f ({case}, {x})')
    assert_close(res.lock_torque[0], st.lock_moment, atol=1e-9 * scale,
                 what=f'static tau_lock ({case}, {x})')
    # static_forces is the same thing
    assert_close(static_forces(build_model(rm.CASES[case]), _at_rest(x).position,
                               _at_rest(x).quaternion)[0], res.force[0], rtol=1e-15,
                 what='static_forces')


def test_lock_moment_is_not_zero_at_rest():
    """Model page: the lock's moment is not zero, not even at rest at home."""
    st = rm.statics_newton_euler(rm.RefRobot(), HOME)
    res = _lib_statics({}, HOME)
    assert abs(st.lock_moment) > 1.0
    assert_close(res.lock_torque[0], st.lock_moment, atol=1e-9 * 100, what='home tau_lock')


@pytest.mark.parametrize('pose', range(len(POSES)))
def test_statics_do_not_depend_on_the_inertia_reading(pose):
    """Only masses and mass centres enter statics; the reading changes tensors only."""
    for extra in ({}, {'inertia.cross_mass': 0.4, 'inertia.cross_diagonal': [0.1, 0.1, 0.1]}):
        fj = _lib_statics({**extra, 'inertia.reference': 'joint'}, POSES[pose])
        fc = _lib_statics({**extra, 'inertia.reference': 'com'}, POSES[pose])
        assert_close(fj.force, fc.force, rtol=1e-12, atol=1e-12, what='joint vs com statics')
        assert_close(fj.lock_torque, fc.lock_torque, rtol=1e-12, atol=1e-12,
                     what='joint vs com tau_lock')


MASSLESS = {'inertia.cylinder_mass': 0.0, 'inertia.piston_mass': 0.0,
            'inertia.cylinder_diagonal': [0.0, 0.0, 0.0],
            'inertia.piston_diagonal': [0.0, 0.0, 0.0]}


@pytest.mark.parametrize('pose', [HOME.tolist()] + POSES)
def test_massless_legs(pose):
    m = build_model(MASSLESS)
    f = inverse_dynamics(m, _at_rest(pose)).force[0]
    # nothing loads the upper legs: the central spherical joint carries the upper platform
    assert_close(f[3:], np.zeros(3), atol=1e-12, what='upper forces with massless legs')
    # lower legs are two-force members: their vertical components carry both platforms
    S1, S4 = rm.joint_points(rm.RefRobot(), pose)
    u = (S4 - S1) / np.linalg.norm(S4 - S1, axis=1)[:, None]
    weight = (m.mp_lower + m.mp_upper) * 9.81
    assert_close((f[:3] * u[:3, 2]).sum(), weight, rtol=1e-12, what='sum f_i u_i,z')
    # and horizontally they balance each other (gravity is vertical)
    assert_close((f[:3, None] * u[:3, :2]).sum(axis=0), np.zeros(2), atol=1e-11,
                 what='sum f_i u_i,xy')


def test_massless_legs_tilted_gravity():
    g = [1.5, -2.0, -9.0]
    m = build_model({**MASSLESS, 'gravity': g})
    x = POSES[0]
    f = inverse_dynamics(m, _at_rest(x)).force[0]
    S1, S4 = rm.joint_points(rm.RefRobot(), x)
    u = (S4 - S1) / np.linalg.norm(S4 - S1, axis=1)[:, None]
    # the upper platform's weight acts at H, the spherical joint: still no upper force
    assert_close(f[3:], np.zeros(3), atol=1e-12, what='upper forces, tilted gravity')
    assert_close((f[:3, None] * u[:3]).sum(axis=0), -(m.mp_lower + m.mp_upper) * np.array(g),
                 rtol=1e-12, atol=1e-12, what='sum f_i u_i vs total weight')


def test_upside_down_gravity_reverses_static_forces():
    for x in POSES:
        up = _lib_statics({'gravity': [0.0, 0.0, 9.81]}, x)
        down = _lib_statics({}, x)
        assert_close(up.force, -down.force, rtol=1e-13, atol=1e-13, what='f(-g) = -f(g)')


def test_home_forces_follow_from_a_hand_balance():
    """At home, massless legs: 3 f cos(angle to vertical) = 2 mp g, the leg's angle to the
    vertical from the home geometry (sin beta = h / L0)."""
    m = build_model(MASSLESS)
    f = inverse_dynamics(m, _at_rest(HOME)).force[0]
    L0 = rm.home_length(rm.RefRobot())
    assert_close(f[:3], [2 * 5.0 * 9.81 / (3 * 0.8 / L0)] * 3, rtol=1e-13,
                 what='massless home lower forces')
    assert math.isclose(m.beta, math.asin(0.8 / L0), rel_tol=1e-14)
