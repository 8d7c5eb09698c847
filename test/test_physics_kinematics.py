"""Kinematics of the library checked against finite differences and an independent geometry.

Nothing here compares against stored numbers except the derived constants the model page
states (delta, beta, L0, rounded to 7 decimals). Every derivative the library computes in
closed form is checked against a 4th-order central difference of a position-level quantity.
"""

import math

import numpy as np
import pytest

import reference_model as rm
from helpers import assert_close
from hybrid_robot_dynamics import build_model, inverse_dynamics, kinematics as kin
from hybrid_robot_dynamics import trajectories as traj

SCENARIOS = ('general', 'vertical_yaw', 'x_roll')
TIMES = np.linspace(0.1, 2.9, 9)
RNG_SEED = 20170047


def _random_angles(n, scale=0.6):
    rng = np.random.default_rng(RNG_SEED)
    return rng.uniform(-scale, scale, size=(n, 3))


# ------------------------------------------------------------------------------------------
# constants and geometry

def test_derived_constants_match_the_model_page_and_the_home_geometry():
    m = build_model()
    # model page: delta = 0.2301528 rad, beta = 1.0695345 rad, L0 = 0.9122247 m (rounded)
    assert_close(m.delta, 0.2301528, atol=5e-8, what='delta')
    assert_close(m.beta, 1.0695345, atol=5e-8, what='beta')
    assert_close(m.L0, 0.9122247, atol=5e-8, what='L0')
    # L0 measured on the home geometry (distance S1 -> S4), and l1 = L0 - l3
    assert_close(m.L0, rm.home_length(rm.RefRobot()), rtol=1e-15, what='L0 vs home geometry')
    assert_close(m.l1, m.L0 - 0.6, rtol=1e-15, what='l1')
    assert_close([m.stroke_min, m.stroke_max], [-m.l1, 1.0 - m.l1], rtol=1e-15,
                 what='stroke limits')


@pytest.mark.parametrize('case', sorted(rm.CASES))
def test_home_lengths_of_other_geometries(case):
    m = build_model(rm.CASES[case])
    robot = rm.robot_from_parameters(rm.CASES[case])
    assert_close(m.L0, rm.home_length(robot), rtol=1e-14, what=f'L0 ({case})')
    lam = kin.displacements(m, np.array([[0.0, 0.0, m.h]]), np.eye(3)[None])
    assert_close(lam, np.zeros((1, 6)), atol=1e-15, what='lambda at home')


def test_joint_positions_and_axes_match_the_independent_geometry():
    m = build_model()
    robot = rm.RefRobot()
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        x = np.concatenate([rng.uniform(-0.05, 0.05, 2), [rng.uniform(0.6, 0.95)],
                            rng.uniform(-0.4, 0.4, 3)])
        Q = kin.euler_to_matrix(x[None, 3:])
        S1, S4 = kin.joint_positions(m, x[None, :3], Q)
        R1, R4 = rm.joint_points(robot, x)
        assert_close(S1[0], R1, atol=1e-15, what='S1')
        assert_close(S4[0], R4, atol=1e-15, what='S4')
        L, u, lam = kin.leg_axes(m, x[None, :3], Q)
        assert_close(lam[0], rm.displacements(robot, x), atol=1e-15, what='lambda')
        assert_close(u[0], (R4 - R1) / np.linalg.norm(R4 - R1, axis=1)[:, None], atol=1e-15,
                     what='u')


# ------------------------------------------------------------------------------------------
# orientation

def test_euler_matrix_is_the_product_of_elementary_rotations():
    for a in _random_angles(50, scale=math.pi):
        assert_close(kin.euler_to_matrix(a[None])[0], rm.orientation(a), atol=1e-15,
                     what=f'euler_to_matrix({a})')


def test_quaternion_of_euler_angles_gives_the_same_matrix():
    a = _random_angles(200, scale=math.pi)
    q = kin.euler_to_quaternion(a)
    assert_close(np.linalg.norm(q, axis=1), np.ones(len(a)), atol=1e-15, what='|q|')
    assert_close(kin.quaternion_to_matrix(q), kin.euler_to_matrix(a), atol=2e-15,
                 what='quaternion_to_matrix(euler_to_quaternion(a))')
    # and against an independent quaternion product qx(a1) qy(a2) qz(a3)
    for ai, qi in zip(a[:20], q[:20]):
        ref = rm.quat_mul(rm.quat_mul(rm.axis_angle_quat((1, 0, 0), ai[0]),
                                      rm.axis_angle_quat((0, 1, 0), ai[1])),
                          rm.axis_angle_quat((0, 0, 1), ai[2]))
        assert_close(qi, ref, atol=1e-15, what='quaternion vs Hamilton product')


def test_quaternion_to_matrix_is_orthonormal_and_of_the_right_handedness():
    rng = np.random.default_rng(RNG_SEED)
    q = rng.normal(size=(100, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    M = kin.quaternion_to_matrix(q)
    assert_close(M @ np.transpose(M, (0, 2, 1)), np.broadcast_to(np.eye(3), M.shape),
                 atol=1e-14, what='M M^T')
    assert_close(np.linalg.det(M), np.ones(100), atol=1e-14, what='det M')
    # rotation by +90 deg about z maps x to y (active rotation, (x, y, z, w) order)
    s = math.sqrt(0.5)
    assert_close(kin.quaternion_to_matrix(np.array([[0, 0, s, s]]))[0] @ [1, 0, 0],
                 [0, 1, 0], atol=1e-15, what='Rz(90) x')


def test_euler_rate_matrix_against_differences_of_the_rotation():
    rng = np.random.default_rng(RNG_SEED)
    for a in _random_angles(30):
        ad = rng.uniform(-1, 1, 3)
        dt = 1e-3
        Rs = [rm.orientation(a + k * dt * ad) for k in rm.OFFSETS]
        omega_fd = rm.vee(rm.d1(Rs, dt) @ Rs[2].T)
        omega = kin.euler_rate_matrix(a[None])[0] @ ad
        assert_close(omega, omega_fd, atol=1e-11, what='E(alpha) alpha_dot vs vee(Q_dot Q^T)')


# ------------------------------------------------------------------------------------------
# trajectories

def test_time_grid_is_exact_multiples_of_dt():
    t = traj.time_grid(0.01, 3.0)
    assert t.shape == (301,)
    assert np.array_equal(t, np.array([i * 0.01 for i in range(301)]))
    assert t[0] == 0.0 and t[-1] == 3.0
    assert traj.time_grid(0.5, 3.0).tolist() == [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_task_coordinates_follow_the_profile_and_are_exact_derivatives(scenario):
    h = 0.8
    x, xd, xdd = traj.task_coordinates(scenario, TIMES, h)
    x_of_t = rm.scenario_trajectory(scenario, h)
    dt = 1e-3
    for i, t in enumerate(TIMES):
        xs = [x_of_t(t + k * dt) for k in rm.OFFSETS]
        assert_close(x[i], xs[2], atol=1e-15, what=f'x({t})')
        assert_close(xd[i], rm.d1(xs, dt), atol=1e-11, what=f'x_dot({t})')
        assert_close(xdd[i], rm.d2(xs, dt), atol=2e-9, what=f'x_ddot({t})')
    # start at home at rest in position, but with a nonzero acceleration
    x0, xd0, xdd0 = traj.task_coordinates(scenario, np.array([0.0]), h)
    assert_close(x0[0], [0, 0, h, 0, 0, 0], atol=0.0, what='x(0)')
    assert_close(xd0[0], np.zeros(6), atol=0.0, what='x_dot(0)')
    assert np.abs(xdd0).max() > 0.0


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_state_from_task_against_differences_of_the_motion(scenario):
    h = 0.8
    state = traj.scenario_state(scenario, TIMES, h)
    x_of_t = rm.scenario_trajectory(scenario, h)
    for i, t in enumerate(TIMES):
        G, Gd, Gdd, q, omega, eps = rm.platform_state(rm.RefRobot(), x_of_t, t)
        assert_close(state.position[i], G, atol=1e-15, what='G')
        assert_close(state.velocity[i], Gd, atol=1e-11, what='G_dot')
        assert_close(state.acceleration[i], Gdd, atol=2e-9, what='G_ddot')
        qi = state.quaternion[i] * np.sign(state.quaternion[i][3])
        assert_close(qi, q, atol=1e-15, what='quaternion')
        assert_close(state.angular_velocity[i], omega, atol=1e-11, what='omega')
        assert_close(state.angular_acceleration[i], eps, atol=2e-9, what='eps')


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_angular_acceleration_is_the_rate_of_the_angular_velocity(scenario):
    dt = 1e-3
    for t in TIMES:
        ts = t + dt * np.array(rm.OFFSETS, dtype=float)
        s = traj.scenario_state(scenario, ts, 0.8)
        assert_close(s.angular_acceleration[2], rm.d1(list(s.angular_velocity), dt),
                     atol=1e-11, what=f'eps vs d omega / dt at t = {t}')


def test_state_from_task_with_random_rates():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        x0 = np.concatenate([rng.uniform(-0.05, 0.05, 3) + [0, 0, 0.8],
                             rng.uniform(-0.5, 0.5, 3)])
        xd0 = rng.uniform(-1, 1, 6)
        xdd0 = rng.uniform(-2, 2, 6)
        s = traj.state_from_task(x0[None], xd0[None], xdd0[None])
        _, _, _, q, omega, eps = rm.platform_state(rm.RefRobot(),
                                                   rm.polynomial_trajectory(x0, xd0, xdd0), 0.0)
        assert_close(s.angular_velocity[0], omega, atol=1e-10, what='omega')
        assert_close(s.angular_acceleration[0], eps, atol=1e-8, what='eps')


# ------------------------------------------------------------------------------------------
# velocities and Jacobians

@pytest.mark.parametrize('scenario', SCENARIOS)
def test_actuator_velocity_is_the_rate_of_the_displacement(scenario):
    m = build_model()
    dt = 1e-3
    for t in TIMES:
        ts = t + dt * np.array(rm.OFFSETS, dtype=float)
        res = inverse_dynamics(m, traj.scenario_state(scenario, ts, m.h))
        assert_close(res.velocity[2], rm.d1(list(res.displacement), dt), atol=1e-11,
                     what=f'v vs d lambda / dt at t = {t}')


def test_jacobian_against_differences_of_displacements():
    m = build_model()
    robot = rm.RefRobot()
    rng = np.random.default_rng(RNG_SEED)
    hx = 1e-4
    for _ in range(15):
        x = np.concatenate([rng.uniform(-0.05, 0.05, 2), [rng.uniform(0.6, 0.95)],
                            rng.uniform(-0.4, 0.4, 3)])
        J = kin.jacobian(m, x[None, :3], x[None, 3:])[0]
        J_fd = np.zeros((6, 6))
        for k in range(6):
            vals = []
            for o in rm.OFFSETS:
                xp = x.copy()
                xp[k] += o * hx
                vals.append(kin.displacements(m, xp[None, :3],
                                              kin.euler_to_matrix(xp[None, 3:]))[0])
            J_fd[:, k] = rm.d1(vals, hx)
        assert_close(J, J_fd, atol=1e-10, what='d lambda / d x vs differences')
        _, _, Jl = rm.partials(robot, x)
        assert_close(J, Jl, atol=1e-10, what='d lambda / d x vs reference geometry')


def test_twist_jacobian_maps_the_twist_to_actuator_rates():
    m = build_model()
    robot = rm.RefRobot()
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(15):
        x0 = np.concatenate([rng.uniform(-0.05, 0.05, 2), [rng.uniform(0.6, 0.95)],
                             rng.uniform(-0.4, 0.4, 3)])
        xd0 = rng.uniform(-1, 1, 6)
        tr = rm.polynomial_trajectory(x0, xd0, np.zeros(6))
        G, Gd, _, q, omega, _ = rm.platform_state(robot, tr, 0.0)
        Q = kin.quaternion_to_matrix(q[None])
        Jt = kin.jacobian_twist(m, G[None], Q)[0]
        v_fd = rm.d1([rm.displacements(robot, tr(k * rm.DT)) for k in rm.OFFSETS], rm.DT)
        assert_close(Jt @ np.concatenate([Gd, omega]), v_fd, atol=1e-9,
                     what='J_twist (G_dot, omega) vs d lambda / dt')
        # J_lambda x_dot = J_twist (G_dot, E alpha_dot)
        J = kin.jacobian(m, x0[None, :3], x0[None, 3:])[0]
        assert_close(J @ xd0, Jt @ np.concatenate([Gd, omega]), atol=1e-11,
                     what='J_lambda x_dot vs J_twist twist')
        # and against the twist Jacobian of small base-frame rotations
        assert_close(Jt, rm.twist_jacobian(robot, G, Q[0]), atol=1e-10,
                     what='J_twist vs differences')
        # conditioning numbers: svd of the normalised twist Jacobian (angular columns / r)
        Jn = rm.twist_jacobian(robot, G, Q[0])
        Jn[:, 3:] /= robot.r
        s = np.linalg.svd(Jn, compute_uv=False)
        assert_close(kin.normalized_singular_values(m, Jt[None])[0], s, atol=1e-9,
                     what='normalised singular values')
        res = inverse_dynamics(m, rm_state(G, Gd, q, omega))
        assert_close(res.min_singular_value[0], s[-1], atol=1e-9, what='min singular value')
        assert_close(res.condition[0], s[0] / s[-1], rtol=1e-8, what='condition')


def rm_state(G, Gd, q, omega):
    from hybrid_robot_dynamics import PlatformState
    z = np.zeros((1, 3))
    return PlatformState(G[None], Gd[None], z, q[None], omega[None], z)
