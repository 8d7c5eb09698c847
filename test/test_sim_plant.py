"""The MuJoCo plant against the library: MuJoCo's own inverse dynamics of the plant (its mass
matrix, bias forces and loop-constraint Jacobian, no formula of ours) must give the library's
forces; the plant's closures must hold along the scenarios; bad input must be refused."""

import math

import numpy as np
import pytest

from hybrid_robot_dynamics import build_model, inverse_dynamics
from hybrid_robot_dynamics import params as P
from hybrid_robot_dynamics.errors import ParameterError, StateError
from hybrid_robot_dynamics.kinematics import euler_to_quaternion
from hybrid_robot_dynamics.sim.builder import sim_settings
from hybrid_robot_dynamics.sim.controller import (
    actuator_command,
    controller_gains,
    pd_feedback,
    stale_command,
)
from hybrid_robot_dynamics.sim.plant import Plant, plant_inverse_dynamics
from hybrid_robot_dynamics.trajectories import SCENARIOS, scenario_state, time_grid

VARIANTS = {
    'joint': {},
    'com': {'inertia.reference': 'com'},
    'tangential': {'geometry.lower_first_axis': 'tangential'},
    'cross_mass': {'inertia.cross_mass': 0.3, 'inertia.cross_diagonal': [0.004, 0.005, 0.007]},
    'cross_point_mass': {'inertia.cross_mass': 0.3, 'inertia.reference': 'com'},
    'tilted_gravity': {'gravity': [2.0, -1.0, -9.5]},
}
T = time_grid(0.1, 3.0)


def _compare(lib, plant_res):
    peak = np.max(np.abs(lib.force))
    err = np.max(np.abs(plant_res.force - lib.force))
    assert err <= 1e-8 * peak, f'plant vs library forces: {err:.3e} N (peak {peak:.3f} N)'
    # the solve is consistent: these forces balance the plant's equations of motion
    assert np.max(plant_res.unbalanced) <= 1e-9 * peak, plant_res.unbalanced.max()


@pytest.mark.parametrize('scenario', sorted(SCENARIOS))
@pytest.mark.parametrize('variant', sorted(VARIANTS))
def test_plant_inverse_dynamics_equals_library_forces(scenario, variant):
    model = build_model(VARIANTS[variant])
    state = scenario_state(scenario, T, model.h)
    lib = inverse_dynamics(model, state)
    res = plant_inverse_dynamics(model, state)
    _compare(lib, res)
    assert np.max(res.residual) < 1e-9, res.residual.max()
    assert np.max(res.constraint_rate) < 1e-9, res.constraint_rate.max()
    assert np.all(res.lock_torque == 0.0)  # the lock's slides take any yaw moment


@pytest.mark.parametrize('scenario', sorted(SCENARIOS))
@pytest.mark.parametrize('variant', ['joint', 'com', 'cross_mass'])
def test_lock_off_the_yaw_moment_the_plant_needs_is_lock_torque(scenario, variant):
    model = build_model(VARIANTS[variant])
    state = scenario_state(scenario, T, model.h)
    lib = inverse_dynamics(model, state)
    res = plant_inverse_dynamics(model, state, {'sim.translation_lock': False})
    _compare(lib, res)
    scale = max(1.0, np.max(np.abs(lib.lock_torque)))
    err = np.max(np.abs(res.lock_torque - lib.lock_torque))
    assert err <= 1e-9 * scale, f'tau_lock: plant {res.lock_torque} vs library ' \
                                f'{lib.lock_torque}'
    assert np.max(np.abs(lib.lock_torque)) > 10.0  # not a vacuous comparison
    assert np.max(res.residual) < 1e-9


def test_lock_off_tangential_needs_no_yaw_moment():
    model = build_model(VARIANTS['tangential'])
    state = scenario_state('general', T, model.h)
    res = plant_inverse_dynamics(model, state, {'sim.translation_lock': False})
    _compare(inverse_dynamics(model, state), res)
    assert np.max(np.abs(res.lock_torque)) < 1e-9


def test_home_statics_facts_in_the_plant():
    """At home at rest: 66.03125 N on each lower leg, -2.59351 N on each upper one."""
    model = build_model()
    state = scenario_state('general', np.array([0.0]), model.h)
    rest = type(state).at_rest(state.position, state.quaternion)
    f = plant_inverse_dynamics(model, rest).force[0]
    np.testing.assert_allclose(f[:3], 66.03125, atol=1e-9)
    np.testing.assert_allclose(f[3:], -2.59351, atol=1e-5)


def test_payload_at_h_loads_only_the_lower_legs():
    model = build_model()
    state = scenario_state('general', np.array([0.0]), model.h)
    rest = type(state).at_rest(state.position, state.quaternion)
    base = plant_inverse_dynamics(model, rest).force[0]
    loaded = plant_inverse_dynamics(model, rest, {'sim.payload_mass': 2.0}).force[0]
    np.testing.assert_allclose(loaded[3:], base[3:], atol=1e-9)
    # 2 kg of weight shared by three legs whose vertical component is sin(beta) of the force
    np.testing.assert_allclose(loaded[:3] - base[:3], 2.0 * 9.81 / 3 / math.sin(model.beta),
                               rtol=1e-9)


def test_reset_reads_back_the_pose_and_the_library_strokes():
    model = build_model()
    plant = Plant(model)
    G = np.array([0.03, -0.02, 0.72])
    q = euler_to_quaternion(np.array([0.2, -0.1, 0.15]))
    Gd = np.array([0.1, 0.05, -0.2])
    w = np.array([0.3, -0.2, 0.1])
    plant.reset(G, q, Gd, w)
    G2, q2, yaw = plant.platforms()
    np.testing.assert_allclose(G2, G, atol=1e-15)
    assert min(np.max(np.abs(q2 - q)), np.max(np.abs(q2 + q))) < 1e-15
    assert yaw == 0.0
    lib = inverse_dynamics(model, type(scenario_state('general', T[:1], model.h))(
        G[None], Gd[None], np.zeros((1, 3)), q[None], w[None], np.zeros((1, 3))))
    lam, v = plant.actuators()
    np.testing.assert_allclose(lam, lib.displacement[0], atol=1e-14)
    np.testing.assert_allclose(v, lib.velocity[0], atol=1e-13)
    assert plant.residual() < 1e-14
    S1, S4 = plant.leg_points()
    np.testing.assert_allclose(np.linalg.norm(S4 - S1, axis=1), model.L0 + lam, atol=1e-14)


def test_bad_forces_are_refused_and_the_state_is_kept():
    plant = Plant(build_model())
    for _ in range(5):
        assert plant.step([66.03125] * 3 + [-2.59351] * 3)
    before = (plant.mj_data.qpos.copy(), plant.mj_data.qvel.copy(), plant.time)
    for bad in ([math.nan] + [0.0] * 5, [0.0] * 5 + [math.inf], [0.0] * 5, [0.0] * 7,
                [2e9] + [0.0] * 5,
                'abc', [[0.0] * 6], None):
        with pytest.raises(StateError) as info:
            plant.step(bad)
        assert info.value.field == 'force'
        assert 'force' in str(info.value)
    with pytest.raises(StateError, match='lock_torque'):
        plant.step([0.0] * 6, lock_torque=math.nan)
    with pytest.raises(StateError, match='row 2'):
        plant.run(np.r_[np.zeros((2, 6)), [[0, 0, math.nan, 0, 0, 0]]])
    with pytest.raises(StateError):
        plant.advance([0.0, math.inf, 0.0, 0.0, 0.0, 0.0])
    after = (plant.mj_data.qpos, plant.mj_data.qvel, plant.time)
    np.testing.assert_array_equal(before[0], after[0])
    np.testing.assert_array_equal(before[1], after[1])
    assert before[2] == after[2]
    np.testing.assert_array_equal(plant.applied_force, [66.03125] * 3 + [-2.59351] * 3)


def test_divergence_stops_stepping_with_a_reason():
    plant = Plant(build_model(), {'sim.max_residual_m': 1e-6})
    # a huge push on one leg tears the soft closures open
    while plant.step([1e7, 0.0, 0.0, 0.0, 0.0, 0.0]):
        assert plant.steps < 10_000
    assert plant.diverged and ('residual' in plant.diverged or 'non-finite' in plant.diverged)
    t = plant.time
    assert plant.step([0.0] * 6) is False
    assert plant.time == t
    plant.reset((0.0, 0.0, 0.8), (0.0, 0.0, 0.0, 1.0))
    assert plant.diverged is None and plant.step([0.0] * 6)


def test_bad_reset_state_is_refused():
    plant = Plant(build_model())
    with pytest.raises(StateError, match='quaternion'):
        plant.reset((0.0, 0.0, 0.8), (0.0, 0.0, 0.0, 2.0))
    with pytest.raises(StateError, match='position'):
        plant.reset((0.0, math.nan, 0.8), (0.0, 0.0, 0.0, 1.0))


@pytest.mark.parametrize('name, value, words', [
    ('sim.timestep', 0.0, 'sim.timestep'),
    ('sim.timestep', -1e-4, 'sim.timestep'),
    ('sim.integrator', 'RK5', "'RK4'"),
    ('sim.translation_lock', 'yes', 'bool'),
    ('sim.translation_lock', 1, 'bool'),
    ('sim.payload_mass', -2.0, 'sim.payload_mass'),
    ('sim.payload_inertia', [1.0, 0.0, 0.0], 'triangle'),
    ('sim.payload_inertia', [1.0, 1.0], '3 values'),
    ('sim.control_period_s', 0.00015, 'whole number'),
    ('sim.nonsense', 1.0, 'unknown parameter'),
])
def test_sim_parameters_are_validated_naming_parameter_and_value(name, value, words):
    with pytest.raises(ParameterError) as info:
        sim_settings({name: value})
    text = str(info.value)
    assert name.split('.')[0] in text and words in text, text
    assert repr(value)[:10] in text or str(value)[:10] in text, text


@pytest.mark.parametrize('name, value', [
    ('kp', [-1.0]), ('kd', [1.0, 2.0]), ('feedforward', 'no'), ('max_effort', [math.nan]),
    ('on_stale', 'panic'), ('input_timeout_s', 0.0), ('sim.timestep', 1e-4),
])
def test_controller_parameters_are_validated(name, value):
    with pytest.raises(ParameterError) as info:
        controller_gains({name: value})
    assert name in str(info.value)


def test_parameter_tables_have_unique_names_and_valid_defaults():
    for table in (P.MODEL_PARAMETERS, P.NODE_PARAMETERS, P.SIM_PARAMETERS,
                  P.CONTROLLER_PARAMETERS):
        names = [p.name for p in table]
        assert len(names) == len(set(names)), names
        for p in table:
            assert P.coerce(p.name, p.default, table) == p.default, p.name
            assert p.description and p.unit is not None
    # the plant takes model and sim parameters together: no name in both
    assert not set(P.MODEL_PARAMETER_NAMES) & set(P.SIM_PARAMETER_NAMES)
    assert all(n.startswith('sim.') for n in P.SIM_PARAMETER_NAMES)
    assert P.spec('sim.translation_lock').type == P.BOOL


def test_controller_law():
    g = controller_gains({'kp': [100.0], 'kd': [10.0, 20.0, 30.0, 40.0, 50.0, 60.0],
                          'max_effort': [0.0, 0.0, 0.0, 0.0, 0.0, 5.0]})
    lam_ref = np.full(6, 0.01)
    v_ref = np.full(6, 0.1)
    f = np.arange(6.0)
    cmd = actuator_command(g, lam_ref, v_ref, f, np.zeros(6), np.zeros(6))
    expect = f + 100.0 * 0.01 + np.array([10.0, 20, 30, 40, 50, 60]) * 0.1
    expect[5] = 5.0  # clipped
    np.testing.assert_allclose(cmd, expect, rtol=1e-15)
    np.testing.assert_allclose(pd_feedback(g, lam_ref, v_ref, np.zeros(6), np.zeros(6)),
                               1.0 + np.array([10.0, 20, 30, 40, 50, 60]) * 0.1, rtol=1e-15)
    g_pd = controller_gains({'feedforward': False})
    np.testing.assert_allclose(actuator_command(g_pd, lam_ref, v_ref, f, lam_ref, v_ref), 0.0)


def test_stale_behaviours():
    lam = np.full(6, 0.002)
    v = np.full(6, 0.05)
    last_ref = (np.full(6, 0.001), np.full(6, 0.3), np.full(6, 7.0))
    last_cmd = np.arange(6.0)
    g = controller_gains()
    hold = stale_command(g, last_ref, last_cmd, lam, v)
    np.testing.assert_allclose(hold, 7.0 + g.kp * (0.001 - 0.002) + g.kd * (0.0 - 0.05))
    np.testing.assert_array_equal(
        stale_command(controller_gains({'on_stale': 'hold_last'}), last_ref, last_cmd, lam, v),
        last_cmd)
    np.testing.assert_array_equal(
        stale_command(controller_gains({'on_stale': 'zero'}), last_ref, last_cmd, lam, v), 0.0)


def test_run_function_evaluates_the_forces_at_step_midpoints():
    model = build_model()
    a, b = Plant(model), Plant(model)
    seen = []

    def fn(t):
        seen.append(t)
        return np.full(6, 10.0 * t) + np.array([66.0] * 3 + [-2.6] * 3), 0.0
    assert a.run_function(fn, 20) == 20
    np.testing.assert_allclose(seen, (np.arange(20) + 0.5) * a.dt, rtol=0, atol=1e-15)
    times = list(seen)  # fn appends to seen
    assert b.run(np.array([fn(t)[0] for t in times])) == 20
    np.testing.assert_array_equal(a.mj_data.qpos, b.mj_data.qpos)
