"""The translation lock's moment tau_lock by the force-free route (doc/model.md, "The lock
moment").

With vertical first U-joint axes the lower platform has one more coordinate than the six
actuators fix: its yaw psi about the vertical through G. In the seven coordinates
q = (x, psi), x = (G, alpha1..3), the actuator Jacobian J7 = [d lambda / d x, d lambda / d psi]
is 6 x 7. Its null space is the one motion d that the six locked actuators still allow. Along
d the actuators do no work, so the only generalized force that can hold the robot against
the inertia-plus-gravity force F7 along d is the lock's: tau_lock d_psi = d . F7, i.e.

    tau_lock = (d . F7) / d_psi

No actuator force enters this route. Here J7 is built by finite differences of the reference
model's displacements (psi included), and F7 by virtual power over every body of the reference
model with finite-difference partial velocities in all seven coordinates (assembled here in
one loop, not through the reference model's force routines). The library's ``lock_torque``
must agree, and the library's forces together with it must satisfy the full 7-coordinate
balance J7^T f + (0, ..., 0, tau_lock) = F7.

What is not repeated here (already covered elsewhere):

* tau_lock against the reference model's force-based yaw balance (F_psi - f . d lambda/d psi)
  along the scenarios and at random states: test_physics_energy, test_physics_properties;
* tau_lock against a Newton-Euler statics solver with explicit joint reactions, including the
  ``tangential`` lower module: test_physics_statics;
* the energy balance sum P = dE/dt for every case, ``tangential`` included:
  test_physics_energy. The lock adds nothing to it because psi_dot = 0 on every trajectory;
  its power tau_lock psi_dot is zero, and the force-free identity below is the same balance
  taken along the one direction (d) in which the actuators do no work.

Tolerances. J7 and the partial velocities use 4th-order central differences with step
HX = 1e-4 (round-off ~eps |lambda| / HX ~ 3e-12, truncation ~HX^4 |lambda^(5)| < 1e-14); body
accelerations come from 2nd differences in time with DT = 1e-3 s (round-off ~eps |c| / DT^2
~ 2e-10 m/s^2, i.e. ~1e-9 N on generalized forces of ~200 N). Measured: tau_lock by the
null-space route agrees with the library to < 1e-9 N m and the 7-coordinate balance closes
to < 1e-8 N. The tolerances, 1e-7 of the peak |tau_lock| (~2e-6 N m) and 1e-8 of the peak
|F7| (~2e-6 N), leave two to three orders of magnitude of margin and are still far below the
smallest physical effect tested (test_the_route_is_sharp: the parallel-axis terms of the leg
inertias change tau_lock by ~9e-3 N m, over 4000 times the tolerance).
"""

import math

import numpy as np
import pytest

import reference_model as rm
from helpers import assert_close
from hybrid_robot_dynamics import (PlatformState, build_model, inverse_dynamics,
                                   inverse_dynamics_one)
from hybrid_robot_dynamics import kinematics as kin
from hybrid_robot_dynamics import trajectories as traj

SCENARIOS = ('general', 'vertical_yaw', 'x_roll')
VERTICAL_CASES = ('joint', 'cross', 'asymmetric', 'geometry', 'payload')
TIMES = np.array([0.0, 0.7, 1.5, 2.2, 3.0])
HOME = np.array([0.0, 0.0, 0.8, 0.0, 0.0, 0.0])
POSES = [  # asymmetric poses inside the workspace (x = G, alpha)
    [0.03, -0.02, 0.70, 0.20, -0.10, 0.30],
    [-0.05, 0.04, 0.90, -0.35, 0.25, -0.15],
    [0.04, 0.05, 0.62, 0.10, 0.38, 0.05],
]
TAU_RTOL_OF_PEAK = 1e-7      # of the peak |tau_lock| (see the module docstring)
BALANCE_RTOL_OF_PEAK = 1e-8  # of the peak |F7|
NULL_DIRECTION_TOL = 1e-9    # |d lambda / d epsilon| along d, m per unit of |d|
RANK_FLOOR = 0.05            # smallest singular value of J7 must clearly exceed this
HOME_TAU_NM = -13.54         # doc/model.md: the paper robot at rest at home (rounded)


# ------------------------------------------------------------------------------------------
# the force-free route, on the reference model only

def seven_coordinate_jacobian_and_force(robot, x_of_t, t, hx=rm.HX):
    """J7 (6, 7) = d lambda / d (x, psi) and F7 (7,), the inertia-plus-gravity generalized force
    of all bodies in the seven coordinates, at psi = 0 along the trajectory x(t).

    Body motion (velocity, acceleration, angular velocity and acceleration) comes from the
    reference model's time differences; every partial velocity (d c / d q_k and
    vee(dR/dq_k R^T)) from central differences of the reference model's body poses in q_k.
    """
    g = np.array(robot.gravity, dtype=float)
    motions = rm.body_motions(robot, x_of_t, t)
    x = np.asarray(x_of_t(t), dtype=float)
    J7 = np.zeros((6, 7))
    F7 = np.zeros(7)
    loads = []
    for m in motions:
        b = m.body
        Iw = b.rot @ b.inertia @ b.rot.T
        loads.append((b.mass * (m.a - g), Iw @ m.eps + np.cross(m.omega, Iw @ m.omega)))
    for k in range(7):
        frames, lams = [], []
        for o in rm.OFFSETS:
            xq = x.copy()
            psi = 0.0
            if k < 6:
                xq[k] += o * hx
            else:
                psi = o * hx
            frames.append(rm.bodies(robot, xq, psi))
            lams.append(rm.displacements(robot, xq, psi))
        J7[:, k] = rm.d1(lams, hx)
        for i, m in enumerate(motions):
            lin = rm.d1([f[i].centre for f in frames], hx)
            ang = rm.vee(rm.d1([f[i].rot for f in frames], hx) @ m.body.rot.T)
            force, moment = loads[i]
            F7[k] += force @ lin + moment @ ang
    return J7, F7


def null_direction(J7):
    """Unit null vector d of the 6 x 7 Jacobian (sign: d_psi > 0) and J7's singular values."""
    _, s, Vt = np.linalg.svd(J7)
    d = Vt[-1]
    return (d if d[6] > 0 else -d), s


def lock_by_null_space(J7, F7):
    d, _ = null_direction(J7)
    return float(d @ F7 / d[6])


def _at_rest_state(poses):
    x = np.atleast_2d(np.asarray(poses, dtype=float))
    q = np.array([rm.matrix_to_quat(rm.orientation(a)) for a in x[:, 3:]])
    return PlatformState.at_rest(x[:, :3], q)


def _scenario(case, scenario, times=TIMES):
    m = build_model(rm.CASES[case])
    return m, inverse_dynamics(m, traj.scenario_state(scenario, times, m.h))


def _pose_for(robot, pose):
    x = np.array(pose, dtype=float)
    x[2] += robot.h - 0.8   # same clearance above the base for other module heights
    return x


# ------------------------------------------------------------------------------------------
# the null space itself

@pytest.mark.parametrize('pose', [HOME.tolist()] + POSES)
def test_locked_actuators_leave_exactly_one_motion(pose):
    """J7 has full rank 6, so its null space is one-dimensional (a 6 x 7 matrix always has a
    null vector; the point is that there is only one): all six singular values are clearly
    nonzero. The null vector is a genuine motion of the locked mechanism, to difference
    accuracy: moving along it changes no actuator length to first order (checked with the
    library's closed-form d lambda / d x for the x part and a fresh central difference of the
    reference model's displacements along d), and it has a yaw component (the lock is needed)."""
    robot = rm.RefRobot()
    x = np.array(pose, dtype=float)
    J7, _ = seven_coordinate_jacobian_and_force(robot, rm.polynomial_trajectory(
        x, np.zeros(6), np.zeros(6)), 0.0)
    d, s = null_direction(J7)
    assert s.shape == (6,) and s[-1] > RANK_FLOOR, f'J7 singular values {s}'
    assert abs(d[6]) > 0.1, f'null direction {d} has (almost) no yaw component'
    # closed-form x part (library) + difference psi part (reference)
    J_lib = kin.jacobian(build_model(), x[None, :3], x[None, 3:])[0]
    assert_close(J_lib @ d[:6] + J7[:, 6] * d[6], np.zeros(6), atol=NULL_DIRECTION_TOL,
                 what='J_lambda d_x + (d lambda / d psi) d_psi')
    # lambda along q + e d, by its own central difference in e
    e = 1e-4
    rate = rm.d1([rm.displacements(robot, x + o * e * d[:6], o * e * d[6])
                  for o in rm.OFFSETS], e)
    assert_close(rate, np.zeros(6), atol=NULL_DIRECTION_TOL, what='d lambda / d e along d')
    # and yaw alone is not such a motion: the locked legs do resist a pure psi
    assert np.abs(J7[:, 6]).max() > 1e-2


def test_with_tangential_axes_the_displacements_still_allow_the_same_motion():
    """The actuator lengths do not depend on the U joints' first axes, so J7 and its null
    direction are the same for the tangential lower module: what holds the yaw there is the
    joints' constraint (the legs cannot follow a yaw with tangential first axes), not the
    actuators, and the library reports tau_lock = 0 for it (tested below)."""
    x = np.array(POSES[0])
    tr = rm.polynomial_trajectory(x, np.zeros(6), np.zeros(6))
    Jv, _ = seven_coordinate_jacobian_and_force(rm.RefRobot(), tr, 0.0)
    Jt, _ = seven_coordinate_jacobian_and_force(
        rm.RefRobot(lower_first_axis='tangential'), tr, 0.0)
    assert_close(Jt, Jv, atol=1e-15, what='J7, tangential vs vertical')


# ------------------------------------------------------------------------------------------
# tau_lock = (d . F7) / d_psi, and the 7-coordinate balance

@pytest.mark.parametrize('scenario', SCENARIOS)
@pytest.mark.parametrize('case', VERTICAL_CASES)
def test_lock_torque_equals_the_null_space_route_along_the_scenarios(case, scenario):
    m, lib = _scenario(case, scenario)
    robot = rm.robot_from_parameters(rm.CASES[case])
    x_of_t = rm.scenario_trajectory(scenario, robot.h)
    tau, residual, peak_F = [], [], 0.0
    for i, t in enumerate(TIMES):
        J7, F7 = seven_coordinate_jacobian_and_force(robot, x_of_t, t)
        tau.append(lock_by_null_space(J7, F7))
        # J7^T f + (0, ..., 0, tau_lock) = F7 with the library's f and tau_lock
        lhs = J7.T @ lib.force[i]
        lhs[6] += lib.lock_torque[i]
        residual.append(lhs - F7)
        peak_F = max(peak_F, np.abs(F7).max())
    tau = np.array(tau)
    peak = np.abs(tau).max()
    assert_close(lib.lock_torque, tau, atol=TAU_RTOL_OF_PEAK * peak,
                 what=f'tau_lock vs (d . F7) / d_psi ({case}, {scenario}), peak {peak:.4g} N m')
    assert_close(np.array(residual), np.zeros((len(TIMES), 7)),
                 atol=BALANCE_RTOL_OF_PEAK * peak_F,
                 what=f'J7^T f + tau e_psi - F7 ({case}, {scenario}), peak |F7| {peak_F:.4g} N')
    # the single-sample path reports the same moment
    s = traj.scenario_state(scenario, TIMES, m.h)
    one = [inverse_dynamics_one(m, *[getattr(s, f)[i].tolist() for f in PlatformState.FIELDS])
           .lock_torque for i in range(len(TIMES))]
    assert_close(one, lib.lock_torque, rtol=1e-12, atol=1e-12 * peak,
                 what='tau_lock single vs batch')


@pytest.mark.parametrize('case', VERTICAL_CASES)
@pytest.mark.parametrize('pose', range(len(POSES)))
def test_lock_torque_equals_the_null_space_route_at_rest(case, pose):
    robot = rm.robot_from_parameters(rm.CASES[case])
    x = _pose_for(robot, POSES[pose])
    J7, F7 = seven_coordinate_jacobian_and_force(
        robot, rm.polynomial_trajectory(x, np.zeros(6), np.zeros(6)), 0.0)
    tau = lock_by_null_space(J7, F7)
    lib = inverse_dynamics(build_model(rm.CASES[case]), _at_rest_state(x))
    assert_close(lib.lock_torque[0], tau, atol=TAU_RTOL_OF_PEAK * abs(tau),
                 what=f'static tau_lock vs null-space route ({case}, pose {pose})')
    lhs = J7.T @ lib.force[0]
    lhs[6] += lib.lock_torque[0]
    assert_close(lhs, F7, atol=BALANCE_RTOL_OF_PEAK * np.abs(F7).max(),
                 what=f'static 7-coordinate balance ({case}, pose {pose})')
    assert abs(tau) > 1.0, f'static tau_lock {tau} N m'


def test_lock_torque_at_rest_at_home_is_not_zero():
    """doc/model.md: not zero, not even at rest. At home the paper robot's lock holds about
    -13.54 N m (derived here by the null-space route, compared with the library, and only then
    with the rounded figure)."""
    robot = rm.RefRobot()
    J7, F7 = seven_coordinate_jacobian_and_force(
        robot, rm.polynomial_trajectory(HOME, np.zeros(6), np.zeros(6)), 0.0)
    tau = lock_by_null_space(J7, F7)
    m = build_model()
    lib = inverse_dynamics(m, _at_rest_state(HOME)).lock_torque[0]
    one = inverse_dynamics_one(m, HOME[:3].tolist(), [0.0] * 3, [0.0] * 3,
                               [0.0, 0.0, 0.0, 1.0], [0.0] * 3, [0.0] * 3).lock_torque
    assert_close(lib, tau, atol=TAU_RTOL_OF_PEAK * abs(tau), what='home tau_lock vs route')
    assert_close(one, lib, rtol=1e-13, what='home tau_lock single vs batch')
    assert abs(tau - HOME_TAU_NM) < 5e-3, tau
    # the actuators' share f . d lambda / d psi is a real part of it: F_psi alone is not tau
    f = inverse_dynamics(m, _at_rest_state(HOME)).force[0]
    assert abs(f @ J7[:, 6]) > 1.0


def test_the_route_is_sharp():
    """The tolerance separates physically different answers: the null-space moment of the
    'joint' reading differs from the library's moment of the 'com' reading (the two differ
    only by the parallel-axis terms of the leg inertias) by far more than the tolerance, and
    so does the moment of the 'cross' case (U-joint crosses of 0.4 kg) from the 'joint' one."""
    robot = rm.robot_from_parameters(rm.CASES['joint'])
    x_of_t = rm.scenario_trajectory('general', robot.h)
    tau = np.array([lock_by_null_space(*seven_coordinate_jacobian_and_force(robot, x_of_t, t))
                    for t in TIMES[1:4]])
    tol = TAU_RTOL_OF_PEAK * np.abs(tau).max()
    for other in ('com', 'cross'):
        _, lib = _scenario(other, 'general', TIMES[1:4])
        assert np.abs(lib.lock_torque - tau).max() > 1e3 * tol, (other, lib.lock_torque, tau)


# ------------------------------------------------------------------------------------------
# the Tsai-style lower module: the legs hold the yaw

TANGENTIAL = rm.CASES['tangential']
AS_VERTICAL = {k: v for k, v in TANGENTIAL.items() if k != 'geometry.lower_first_axis'}


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_tangential_lock_torque_is_identically_zero(scenario):
    m = build_model(TANGENTIAL)
    assert m.lower_yaw_free is False
    s = traj.scenario_state(scenario, traj.time_grid(0.05), m.h)
    res = inverse_dynamics(m, s)
    assert np.all(res.lock_torque == 0.0), res.lock_torque
    for i in (0, 17, len(s) - 1):
        one = inverse_dynamics_one(m, *[getattr(s, f)[i].tolist() for f in PlatformState.FIELDS])
        assert one.lock_torque == 0.0
    rest = inverse_dynamics(m, _at_rest_state([HOME.tolist()] + POSES))
    assert np.all(rest.lock_torque == 0.0)
    # the same motion with vertical axes does need the lock
    assert np.abs(inverse_dynamics(build_model(AS_VERTICAL), s).lock_torque).min() > 1.0


def test_tangential_statics_equal_the_vertical_ones():
    """At rest only gravity loads the bodies, and no body's mass centre depends on the U
    joints' first axes (the lower crosses sit at fixed S1): F_x and J_lambda, hence the
    actuator forces, are the same for both lower modules."""
    poses = [HOME.tolist()] + POSES
    ft = inverse_dynamics(build_model(TANGENTIAL), _at_rest_state(poses)).force
    fv = inverse_dynamics(build_model(AS_VERTICAL), _at_rest_state(poses)).force
    assert_close(ft, fv, rtol=1e-12, atol=1e-12 * np.abs(fv).max(),
                 what='static forces, tangential vs vertical')
    # and with the default (paper) inertias as well
    ft0 = inverse_dynamics(build_model({'geometry.lower_first_axis': 'tangential'}),
                           _at_rest_state(poses)).force
    fv0 = inverse_dynamics(build_model(), _at_rest_state(poses)).force
    assert_close(ft0, fv0, rtol=1e-12, atol=1e-12 * np.abs(fv0).max(),
                 what='static forces, tangential vs vertical (paper inertias)')


@pytest.mark.parametrize('overrides', [{}, AS_VERTICAL], ids=['paper', 'cross'])
def test_tangential_dynamics_differ_from_the_vertical_ones(overrides):
    """In motion the lower legs turn differently (a tangential U joint forces a different spin
    about the leg, and the cross turns about another axis), so the forces change; both sets are
    checked against the reference model and the energy balance in test_physics_energy."""
    s = traj.scenario_state('general', traj.time_grid(0.05), 0.8)
    ft = inverse_dynamics(build_model({**overrides, 'geometry.lower_first_axis': 'tangential'}),
                          s).force
    fv = inverse_dynamics(build_model(overrides), s).force
    diff = np.abs(ft - fv).max()
    assert diff > 1e-6, f'max |f_tangential - f_vertical| along general = {diff:.3g} N'
    assert math.isfinite(diff)
