"""What one setting of the simulated robot may cost: the physics steps per control period are
bounded (a ``sim.timestep`` of 1e-9 s would make one control period a million MuJoCo steps,
about a minute of one core), the control period is bounded below and a whole number of
nanoseconds (the resolution of ``/clock``), and a setting beyond a bound is refused, naming
the parameters, their values and the bound, wherever a plant is built: the library's
``sim_settings`` and ``Plant``, the ``closed-loop`` verb's ``--plant-param``."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from hybrid_robot_dynamics import build_model
from hybrid_robot_dynamics.errors import ParameterError
from hybrid_robot_dynamics.sim.builder import MAX_STEPS_PER_CONTROL, sim_settings
from hybrid_robot_dynamics.sim.plant import Plant


@pytest.mark.parametrize('overrides', [
    {'sim.timestep': 1e-9},
    {'sim.timestep': 1e-6},
    {'sim.timestep': 1e-4, 'sim.control_period_s': 0.5},
    {'sim.timestep': 1e-5, 'sim.control_period_s': 1.0},
])
def test_steps_per_control_period_beyond_the_bound_are_refused(overrides):
    dt = overrides['sim.timestep']
    period = overrides.get('sim.control_period_s', 1e-3)
    with pytest.raises(ParameterError) as info:
        sim_settings(overrides)
    text = str(info.value)
    assert 'sim.timestep' in text and 'sim.control_period_s' in text, text
    assert f'{dt:g}' in text and f'{period:g}' in text, text
    assert f'{round(period / dt)} physics steps' in text, text
    assert f'at most {MAX_STEPS_PER_CONTROL}' in text, text
    assert len(text.splitlines()) == 1
    t0 = time.perf_counter()
    with pytest.raises(ParameterError):
        Plant(build_model(), overrides)  # the plant refuses it too, before any work
    assert time.perf_counter() - t0 < 5.0


def test_the_bound_itself_is_accepted_and_the_default_is_well_inside():
    s = sim_settings({'sim.timestep': 1e-3 / MAX_STEPS_PER_CONTROL})
    assert s.steps_per_control == MAX_STEPS_PER_CONTROL
    assert sim_settings().steps_per_control == 10
    # the table's extremes are consistent with the bound: the longest control period at the
    # longest step
    s = sim_settings({'sim.timestep': 0.01, 'sim.control_period_s': 1.0,
                      'sim.constraint_time_constant_s': 0.01})
    assert s.steps_per_control == MAX_STEPS_PER_CONTROL


@pytest.mark.parametrize('overrides, words', [
    ({'sim.control_period_s': 1e-9, 'sim.timestep': 1e-9}, 'sim.control_period_s'),
    ({'sim.control_period_s': 5e-5, 'sim.timestep': 5e-5}, 'sim.control_period_s'),
    ({'sim.timestep': 1e-7, 'sim.control_period_s': 1e-4 + 1e-7}, 'sim.timestep'),
])
def test_control_periods_and_steps_below_the_table_bounds_are_refused(overrides, words):
    with pytest.raises(ParameterError) as info:
        sim_settings(overrides)
    assert words in str(info.value), str(info.value)


def test_a_control_period_must_be_a_whole_number_of_nanoseconds():
    # 1/3 ms at 1/30 ms steps: 10 steps, but not a whole number of ns (the /clock unit)
    with pytest.raises(ParameterError) as info:
        sim_settings({'sim.control_period_s': 1e-3 / 3, 'sim.timestep': 1e-3 / 30})
    assert 'sim.control_period_s' in str(info.value) and 'nanosecond' in str(info.value)


def test_closed_loop_refuses_a_plant_timestep_beyond_the_bound(tmp_path):
    """Before the bound, this run held 10^6 physics steps per control period (about 40 s
    of CPU each): it did not end within the timeout."""
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, '-m', 'hybrid_robot_dynamics', 'closed-loop',
                          '--scenario', 'general', '--duration', '0.01',
                          '--plant-param', 'sim.timestep:=1.0e-9'],
                         check=False, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert out.returncode == 2, (out.stdout, out.stderr)
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and 'sim.timestep' in err[0] and 'sim.control_period_s' in err[0] \
        and str(MAX_STEPS_PER_CONTROL) in err[0], err
    assert 'Traceback' not in out.stderr
    assert time.monotonic() - t0 < 60
