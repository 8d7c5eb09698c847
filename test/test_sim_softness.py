"""The loop closures' softness, ``sim.constraint_time_constant_s``: with its default, the
unstable open loop of ``general`` on the library's exact forces stays within 1e-4 m of the
motion over 3 s without the translation lock (the lock torque applied), for the paper's robot,
the Tsai variant and every model option at once; the parameter has teeth (the former fixed
1 ms lets the Tsai variant drift beyond 1e-4 m); values MuJoCo's integrators do not survive
are refused, naming the parameters and values."""

from __future__ import annotations

import pytest

from hybrid_robot_dynamics import build_model
from hybrid_robot_dynamics.errors import ParameterError
from hybrid_robot_dynamics.sim.builder import sim_settings
from hybrid_robot_dynamics.sim.loop import open_loop
from hybrid_robot_dynamics.sim.plant import Plant

EVERY_OPTION = {'inertia.reference': 'com', 'inertia.cross_mass': 0.3,
                'inertia.cross_diagonal': [0.004, 0.005, 0.007],
                'geometry.lower_first_axis': 'tangential', 'gravity': [2.0, -1.0, -9.5]}
"""Every model option at once: central inertias, a cross with mass and inertia, the Tsai
first axis and a tilted gravity."""
ROBOTS = {'paper': {}, 'tangential': {'geometry.lower_first_axis': 'tangential'},
          'every_option': EVERY_OPTION}
LOCK_OFF = {'sim.translation_lock': False, 'sim.apply_lock_torque': True}


def _lock_off_open_loop(robot: dict, sim: dict | None = None) -> dict:
    model = build_model(robot)
    return open_loop(model, Plant(model, {**LOCK_OFF, **(sim or {})}), 'general').summary()


@pytest.mark.parametrize('robot', sorted(ROBOTS))
def test_lock_off_open_loop_stays_within_1e_4_m_over_3_s(robot):
    s = _lock_off_open_loop(ROBOTS[robot])
    assert s['diverged'] is None and s['sim_seconds'] == pytest.approx(3.0, abs=1e-9), s
    assert s['max_position_error_m'] < 1e-4, s
    assert s['max_orientation_error_rad'] < 1e-4, s


def test_a_softer_closure_drifts_the_open_loop_away():
    """The figure has teeth: the former fixed 1 ms time constant lets the Tsai variant drift
    beyond 1e-4 m in 3 s (measured 1.6e-4 m)."""
    s = _lock_off_open_loop(ROBOTS['tangential'], {'sim.constraint_time_constant_s': 1e-3})
    assert s['diverged'] is None and s['max_position_error_m'] > 1e-4, s


@pytest.mark.parametrize('overrides, words', [
    ({'sim.constraint_time_constant_s': 5e-5}, ['sim.constraint_time_constant_s', '5e-05',
                                                 'sim.timestep', '0.0001', 'RK4']),
    ({'sim.integrator': 'Euler'}, ['sim.constraint_time_constant_s', '0.0001', '0.0002',
                                   'Euler']),
    ({'sim.timestep': 1e-3}, ['sim.constraint_time_constant_s', '0.0001', 'sim.timestep',
                              '0.001']),
    ({'sim.constraint_time_constant_s': 0.0}, ['sim.constraint_time_constant_s']),
    ({'sim.constraint_time_constant_s': 0.5}, ['sim.constraint_time_constant_s', '0.5']),
])
def test_time_constants_the_integrator_does_not_survive_are_refused(overrides, words):
    with pytest.raises(ParameterError) as info:
        sim_settings(overrides)
    for word in words:
        assert word in str(info.value), (word, str(info.value))


def test_time_constants_at_the_limits_are_accepted():
    assert sim_settings({'sim.constraint_time_constant_s': 1e-4}).constraint_time_constant_s \
        == 1e-4
    sim_settings({'sim.integrator': 'Euler', 'sim.constraint_time_constant_s': 2e-4})
    sim_settings({'sim.timestep': 1e-3, 'sim.constraint_time_constant_s': 1e-3})
