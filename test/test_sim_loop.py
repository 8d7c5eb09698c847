"""The simulated robot in motion: open loop on the library's forces (the robot is unstable, so
only exact forces and stiff closures stay on the trajectory), forces from a CSV, the closed
loop with the default gains, a wrong model on purpose, the lower platform without its lock,
and the closed-loop CLI. Every run is shared through module-scoped fixtures."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from hybrid_robot_dynamics import build_model, inverse_dynamics
from hybrid_robot_dynamics.errors import HybridRobotError
from hybrid_robot_dynamics.sim.controller import controller_gains
from hybrid_robot_dynamics.sim.loop import (
    ForceTable,
    closed_loop,
    forces_loop,
    open_loop,
    read_forces_csv,
    rotation_angle,
)
from hybrid_robot_dynamics.sim.plant import Plant
from hybrid_robot_dynamics.trajectories import SCENARIOS, scenario_state, time_grid

SCENARIO_NAMES = sorted(SCENARIOS)


@pytest.fixture(scope='module')
def model():
    return build_model()


@pytest.fixture(scope='module')
def plant(model):
    return Plant(model)


@pytest.fixture(scope='module')
def open_runs(model, plant):
    return {s: open_loop(model, plant, s).summary() for s in SCENARIO_NAMES}


@pytest.mark.parametrize('scenario', SCENARIO_NAMES)
def test_open_loop_on_library_forces_stays_on_the_trajectory(open_runs, scenario):
    s = open_runs[scenario]
    assert s['diverged'] is None
    assert s['sim_seconds'] == pytest.approx(3.0, abs=1e-9)
    assert s['max_position_error_m'] < 1e-4, s
    assert s['max_orientation_error_rad'] < 1e-4, s


def test_open_loop_is_sensitive_to_the_forces(model):
    """The check has teeth: forces 1e-4 too large, or a hold over 1 ms, leave the tolerance
    (the open-loop robot is unstable)."""
    plant = Plant(model)
    scaled = build_model({'inertia.upper_platform_mass': 5.0 * (1 + 1e-5),
                          'inertia.lower_platform_mass': 5.0 * (1 + 1e-5)})
    s = open_loop(scaled, plant, 'general').summary()
    assert s['max_position_error_m'] > 1e-4, s
    # the exact forces held over each 1 ms (a zero-order hold, as a 1 kHz controller does)
    t = time_grid(1e-3, 3.0)
    held = inverse_dynamics(model, scenario_state('general', t, model.h))
    table = ForceTable(t=np.column_stack([t[:-1], t[1:] - 1e-9]).ravel(),
                       force=np.repeat(held.force[:-1], 2, axis=0),
                       lock_torque=np.zeros(2 * len(t) - 2))
    s = forces_loop(table, plant, 'general').summary()
    assert s['max_position_error_m'] > 1e-4, s


def _write_forces_csv(path, model, scenario, dt, extra=True):
    t = time_grid(dt, 3.0)
    res = inverse_dynamics(model, scenario_state(scenario, t, model.h))
    cols = [t[:, None], res.force]
    header = ['t'] + [f'f_{x}' for x in 'ABCDEF']
    if extra:  # other columns of the exchange CSV are ignored
        cols = [t[:, None], res.displacement, res.force, res.lock_torque[:, None]]
        header = ['t'] + [f'lambda_{x}' for x in 'ABCDEF'] + [f'f_{x}' for x in 'ABCDEF'] \
            + ['tau_lock']
    with open(path, 'w') as fh:
        fh.write(','.join(header) + '\n')
        np.savetxt(fh, np.hstack(cols), fmt='%.17g', delimiter=',')
    return path


@pytest.fixture(scope='module')
def forces_runs(model, plant, tmp_path_factory):
    out = {}
    for s in SCENARIO_NAMES:
        path = _write_forces_csv(tmp_path_factory.mktemp('forces') / f'{s}.csv', model, s, 1e-4)
        out[s] = forces_loop(read_forces_csv(str(path)), plant, s).summary()
    return out


@pytest.mark.parametrize('scenario', SCENARIO_NAMES)
def test_forces_csv_at_10khz_stays_on_the_trajectory(forces_runs, scenario):
    s = forces_runs[scenario]
    assert s['mode'] == 'forces' and s['diverged'] is None
    assert s['max_position_error_m'] < 1e-4, s
    assert s['max_orientation_error_rad'] < 1e-4, s


@pytest.fixture(scope='module')
def closed_runs(model, plant):
    payload = Plant(model, {'sim.payload_mass': 2.0})
    informed = build_model({'inertia.upper_platform_mass': 7.0})
    g = controller_gains()
    return {
        'ff': closed_loop(model, plant, 'general', g).summary(),
        'pd': closed_loop(model, plant, 'general',
                          controller_gains({'feedforward': False})).summary(),
        'payload': closed_loop(model, payload, 'general', g).summary(),
        'payload_known': closed_loop(informed, payload, 'general', g).summary(),
    }


def test_feedforward_tracks_ten_times_better_than_pd_alone(closed_runs):
    ff, pd = closed_runs['ff'], closed_runs['pd']
    for key in ('max_position_error_m', 'max_orientation_error_rad', 'max_stroke_error_m'):
        assert ff[key] * 10 <= pd[key], (key, ff[key], pd[key])
    assert ff['rms_feedback_force_N'] * 10 <= pd['rms_feedback_force_N']
    assert ff['max_position_error_m'] < 1e-5


def test_an_unknown_payload_costs_tracking_and_the_right_model_restores_it(closed_runs):
    ff, pay, known = closed_runs['ff'], closed_runs['payload'], closed_runs['payload_known']
    assert pay['max_stroke_error_m'] > 10 * ff['max_stroke_error_m'], (pay, ff)
    assert known['max_stroke_error_m'] < 2 * ff['max_stroke_error_m'], (known, ff)
    assert known['max_position_error_m'] < 2 * ff['max_position_error_m']


@pytest.fixture(scope='module')
def lock_off_runs(model):
    free = Plant(model, {'sim.translation_lock': False})
    guided = Plant(model, {'sim.translation_lock': False, 'sim.apply_lock_torque': True})
    return {
        'free': open_loop(model, free, 'general', duration=1.0),
        'guided': open_loop(model, guided, 'general').summary(),
    }


def test_without_the_lock_the_lower_platform_yaws(lock_off_runs):
    r = lock_off_runs['free']
    i = int(np.searchsorted(r.t, 1.0 - 1e-9))
    assert np.max(np.abs(r.lower_yaw[:i + 1])) > math.radians(10.0), r.lower_yaw[i]


def test_with_the_lock_torque_applied_the_yaw_stays_small(lock_off_runs):
    s = lock_off_runs['guided']
    assert s['diverged'] is None and s['sim_seconds'] == pytest.approx(3.0, abs=1e-9)
    assert s['max_lower_yaw_rad'] < 1e-3, s


def test_rotation_angle_is_accurate_near_zero():
    q = np.array([0.0, 0.0, math.sin(1e-9 / 2), math.cos(1e-9 / 2)])
    assert rotation_angle(np.array([0.0, 0.0, 0.0, 1.0]), q) == pytest.approx(1e-9, rel=1e-9)
    assert rotation_angle(q, -q) == pytest.approx(0.0, abs=1e-15)  # q and -q: one rotation


@pytest.mark.parametrize('content, words', [
    ('', 'empty'),
    ('t,f_A,f_B,f_C,f_D,f_E\n0,1,2,3,4,5\n', 'missing column(s) f_F'),
    ('t,f_A,f_B,f_C,f_D,f_E,f_F,f_A\n0,1,2,3,4,5,6,7\n', 'repeated'),
    ('t,f_A,f_B,f_C,f_D,f_E,f_F\n0,1,2,3,nan,5,6\n', 'finite'),
    ('t,f_A,f_B,f_C,f_D,f_E,f_F\n0,1,2,3,inf,5,6\n', 'finite'),
    ('t,f_A,f_B,f_C,f_D,f_E,f_F\n0,1,2,3,x,5,6\n', 'not a number'),
    ('t,f_A,f_B,f_C,f_D,f_E,f_F\n0,1,2,3,4,5\n', 'expected 7 fields'),
    ('t,f_A,f_B,f_C,f_D,f_E,f_F\n0,1,2,3,4,5,6\n0,1,2,3,4,5,6\n', 'not after'),
    ('t,f_A,f_B,f_C,f_D,f_E,f_F\n', 'no data rows'),
    ('t,f_A,f_B,f_C,f_D,f_E,f_F\n0,1,2,3,4,5,' + '1' * 200 + '\n', 'longer than'),
    ('t,f_A,f_B,f_C,f_D,f_E,f_F\n0,1,2,3,4,5,"' + '1' * 200_000 + '"\n', 'CSV'),
])
def test_hostile_forces_csv_is_refused_with_a_reason(tmp_path, content, words):
    path = tmp_path / 'f.csv'
    path.write_text(content)
    with pytest.raises(HybridRobotError) as info:
        read_forces_csv(str(path))
    assert words in str(info.value), str(info.value)
    assert len(str(info.value)) < 1000


def test_binary_and_missing_forces_files_are_refused(tmp_path):
    path = tmp_path / 'f.csv'
    path.write_bytes(b'\xff\xfe\x00garbage\x00')
    with pytest.raises(HybridRobotError):
        read_forces_csv(str(path))
    with pytest.raises(HybridRobotError, match='cannot read'):
        read_forces_csv(str(tmp_path / 'missing.csv'))


def _cli(*args, cwd):
    return subprocess.run([sys.executable, '-m', 'hybrid_robot_dynamics', 'closed-loop', *args],
                          check=False, capture_output=True, text=True, timeout=120, cwd=cwd)


def test_cli_prints_a_table_and_one_json_line(tmp_path):
    out = _cli('--scenario', 'x_roll', '--duration', '0.2', '--csv', str(tmp_path / 'o.csv'),
               '--plot', str(tmp_path / 'o.png'), '--plant-param', 'sim.payload_mass:=1.0',
               cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    s = json.loads(lines[-1])
    for key in ('max_position_error_m', 'max_orientation_error_rad', 'max_stroke_error_m',
                'max_lower_yaw_rad', 'rms_feedback_force_N', 'sim_seconds', 'wall_seconds'):
        assert isinstance(s[key], float), key
    assert s['sim_seconds'] == pytest.approx(0.2, abs=1e-9)
    assert any('payload 1 kg' in line for line in lines)
    header = (tmp_path / 'o.csv').read_text().splitlines()[0].split(',')
    assert header[:2] == ['t', 'e_lambda_A'] and len(header) == 22
    assert (tmp_path / 'o.png').read_bytes()[:4] == b'\x89PNG'


@pytest.mark.parametrize('args, words', [
    (['--rate', '3000'], 'whole number'),
    (['--duration', 'nan'], 'duration'),
    (['-p', 'sim.payload_mass:=2.0'], '--plant-param'),
    (['--plant-param', 'sim.translation_lock:=maybe'], 'sim.translation_lock'),
    (['--plant-param', 'inertia.cylinder_mass:=-1.0'], 'inertia.cylinder_mass'),
    (['--kp', '-5'], 'kp'),
    (['--forces', 'missing.csv'], 'missing.csv'),
    (['--forces', 'f.csv', '--open-loop'], 'not allowed'),
])
def test_cli_errors_are_one_line_with_status_2(tmp_path, args, words):
    out = _cli('--scenario', 'general', '--duration', '0.01', *args, cwd=tmp_path)
    assert out.returncode == 2, (out.stdout, out.stderr)
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert 'Traceback' not in out.stderr
