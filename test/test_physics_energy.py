"""Dynamics against the independent reference model, and the energy balance.

Two checks that do not reuse the library's formulas:

* virtual power with finite-difference partial velocities (test/reference_model.py) gives the
  actuator forces the library must reproduce;
* the same balance in one more coordinate, a yaw psi of the lower platform, gives the
  moment tau_lock of the translation lock;
* the actuators' total power equals the rate of change of the robot's mechanical energy
  (kinetic + potential of every body; the translation lock does no work because the lower
  platform never turns), with the energy built from positions and rotation matrices only and
  differentiated numerically.

Tolerances. The reference differentiates positions in time with a 4th-order stencil of step
DT = 1e-3 s and in the task coordinates with step 1e-4. Truncation error is ~DT^4 times a
5th/6th derivative of a smooth motion (< 1e-11 relative); round-off in a second difference is
~eps |c| / DT^2 ~ 2e-10 m/s^2 on accelerations of ~0.1..10 m/s^2, i.e. ~1e-9 N on forces of
~100 N. Tolerances of 1e-8 of the peak force (~1e-6 N) leave two orders of magnitude of margin
and are still far below any physical term (the smallest one tested, the cross's spin inertia,
is ~1e-3 N).
"""

import numpy as np
import pytest

import reference_model as rm
from helpers import assert_close
from hybrid_robot_dynamics import build_model, inverse_dynamics
from hybrid_robot_dynamics import trajectories as traj

SCENARIOS = ('general', 'vertical_yaw', 'x_roll')
TIMES = np.linspace(0.05, 2.95, 10)
ENERGY_STEP = 1e-3   # step of the difference of E in time, s
FORCE_RTOL_OF_PEAK = 1e-8
POWER_RTOL_OF_PEAK = 1e-8


def _library(case, scenario, times=TIMES):
    m = build_model(rm.CASES[case])
    return m, inverse_dynamics(m, traj.scenario_state(scenario, times, m.h))


@pytest.mark.parametrize('scenario', SCENARIOS)
@pytest.mark.parametrize('case', sorted(rm.CASES))
def test_forces_match_the_reference_model(case, scenario):
    m, lib = _library(case, scenario)
    robot = rm.robot_from_parameters(rm.CASES[case])
    x_of_t = rm.scenario_trajectory(scenario, robot.h)
    ref = [rm.inverse_dynamics(robot, x_of_t, t) for t in TIMES]
    lam = np.array([r.displacement for r in ref])
    v = np.array([r.velocity for r in ref])
    f = np.array([r.force for r in ref])
    assert_close(lib.displacement, lam, atol=1e-14, what=f'lambda ({case}, {scenario})')
    assert_close(lib.velocity, v, atol=1e-11, what=f'v ({case}, {scenario})')
    peak = np.abs(f).max()
    assert_close(lib.force, f, atol=FORCE_RTOL_OF_PEAK * peak,
                 what=f'f ({case}, {scenario}), peak |f| = {peak:.4g} N')
    assert_close(lib.power, lib.force * lib.velocity, rtol=1e-15, what='P = f v')
    # the translation lock's moment about +z on the lower platform (yaw balance)
    tau = np.array([r.lock_moment for r in ref])
    assert_close(lib.lock_torque, tau, atol=FORCE_RTOL_OF_PEAK * peak,
                 what=f'tau_lock ({case}, {scenario})')


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_forces_at_the_start_are_dynamic(scenario):
    """s_ddot(0) != 0: the forces at t = 0 differ from the static ones (by m a, ~0.1 N+)."""
    m = build_model()
    res = inverse_dynamics(m, traj.scenario_state(scenario, np.array([0.0]), m.h))
    x0, _, _ = traj.task_coordinates(scenario, np.array([0.0]), m.h)
    robot = rm.RefRobot()
    ref = rm.inverse_dynamics(robot, rm.scenario_trajectory(scenario, m.h), 0.0)
    stat = rm.statics_newton_euler(robot, x0[0])
    assert_close(res.force[0], ref.force, atol=FORCE_RTOL_OF_PEAK * 100, what='f(0)')
    assert np.abs(res.force[0] - stat.force).max() > 1e-2


@pytest.mark.parametrize('scenario', SCENARIOS)
@pytest.mark.parametrize('case', sorted(rm.CASES))
def test_total_power_is_the_rate_of_mechanical_energy(case, scenario):
    _, lib = _library(case, scenario)
    robot = rm.robot_from_parameters(rm.CASES[case])
    x_of_t = rm.scenario_trajectory(scenario, robot.h)
    dEdt = np.array([rm.d1([rm.energy(robot, x_of_t, t + k * ENERGY_STEP)
                            for k in rm.OFFSETS], ENERGY_STEP) for t in TIMES])
    P = lib.power.sum(axis=1)
    peak = np.abs(lib.power).max()
    assert_close(P, dEdt, atol=POWER_RTOL_OF_PEAK * peak,
                 what=f'sum P vs dE/dt ({case}, {scenario}), peak |P| = {peak:.4g} W')


def test_energy_balance_fails_for_a_wrong_model():
    """The energy check is sharp: the forces of the 'joint' reading do not balance the energy
    of the 'com' reading (the two differ by the parallel-axis terms only)."""
    _, lib = _library('joint', 'general')
    robot = rm.robot_from_parameters(rm.CASES['com'])
    x_of_t = rm.scenario_trajectory('general', robot.h)
    dEdt = np.array([rm.d1([rm.energy(robot, x_of_t, t + k * ENERGY_STEP)
                            for k in rm.OFFSETS], ENERGY_STEP) for t in TIMES])
    err = np.abs(lib.power.sum(axis=1) - dEdt).max()
    assert err > 1e3 * POWER_RTOL_OF_PEAK * np.abs(lib.power).max()
