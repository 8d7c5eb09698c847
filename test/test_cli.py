"""The ``simulate`` verb as a user runs it: a separate process, real files, exit statuses."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hybrid_robot_dynamics import build_model, inverse_dynamics
from hybrid_robot_dynamics.report import CSV_COLUMNS, read_csv
from hybrid_robot_dynamics.trajectories import scenario_state

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, '-m', 'hybrid_robot_dynamics', *args],
                          capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT)


def assert_one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert 'Traceback' not in proc.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


@pytest.mark.parametrize('scenario', ['general', 'vertical_yaw', 'x_roll'])
def test_simulate_csv_matches_library(tmp_path, scenario):
    csv = tmp_path / f'{scenario}.csv'
    png = tmp_path / f'{scenario}.png'
    proc = run_cli('simulate', '--scenario', scenario, '--csv', str(csv), '--plot', str(png))
    assert proc.returncode == 0, proc.stderr
    assert 'peak |f|' in proc.stdout and 'static f' in proc.stdout
    header, data = read_csv(str(csv))
    assert header == list(CSV_COLUMNS) + ['tau_lock']
    assert data.shape == (301, 26)
    # rows at t = i dt exactly, and every digit round-trips (%.17g)
    assert np.array_equal(data[:, 0], np.arange(301) * 0.01)
    model = build_model()
    res = inverse_dynamics(model, scenario_state(scenario, data[:, 0], model.h))
    expected = np.hstack([data[:, :1], res.displacement, res.velocity, res.force, res.power,
                          res.lock_torque[:, None]])
    assert np.array_equal(data, expected + 0.0)
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_overrides_and_params_file(tmp_path):
    base = tmp_path / 'base.csv'
    assert run_cli('simulate', '--scenario', 'general', '--csv', str(base)).returncode == 0
    # an integer for a double, as users write it, is the equal double
    heavy = tmp_path / 'heavy.csv'
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(heavy),
                   '-p', 'inertia.cylinder_mass:=2', '-p', 'inertia.reference:=com')
    assert proc.returncode == 0, proc.stderr
    _, a = read_csv(str(base))
    _, b = read_csv(str(heavy))
    assert np.abs(a[:, 13:19] - b[:, 13:19]).max() > 1.0
    model = build_model({'inertia.cylinder_mass': 2.0, 'inertia.reference': 'com'})
    res = inverse_dynamics(model, scenario_state('general', b[:, 0], model.h))
    assert np.array_equal(b[:, 13:19], res.force + 0.0)
    # the same through a params file; the shipped file gives the defaults
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    inertia:\n      cylinder_mass: 2\n'
                      '      reference: com\n')
    via_file = tmp_path / 'file.csv'
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(via_file),
                   '--params', str(params))
    assert proc.returncode == 0, proc.stderr
    assert np.array_equal(read_csv(str(via_file))[1], b)
    shipped = tmp_path / 'shipped.csv'
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(shipped), '--params',
                   str(ROOT / 'config' / 'hybrid_robot.yaml'))
    assert proc.returncode == 0, proc.stderr
    assert np.array_equal(read_csv(str(shipped))[1], a)


def test_dt_and_duration(tmp_path):
    csv = tmp_path / 'fine.csv'
    proc = run_cli('simulate', '--scenario', 'x_roll', '--csv', str(csv), '--dt', '0.002',
                   '--duration', '1.0')
    assert proc.returncode == 0, proc.stderr
    _, data = read_csv(str(csv))
    assert np.array_equal(data[:, 0], np.arange(501) * 0.002)


@pytest.mark.parametrize('args, needles', [
    (['-p', 'inertia.cylinder_mass:=-1'], ['inertia.cylinder_mass', '-1']),
    (['-p', 'inertia.piston_mass:=heavy'], ['inertia.piston_mass', 'heavy']),
    (['-p', 'inertia.cylinder_diagonal:=[1.0, 0.1, 0.1]'], ['inertia.cylinder_diagonal',
                                                            'triangle']),
    (['-p', 'gravity:=[0.0, -9.81]'], ['gravity', '3 values']),
    (['-p', 'geometry.base_radius:=0.0'], ['geometry.base_radius', '0']),
    (['-p', 'no.such_parameter:=1.0'], ['no.such_parameter', 'unknown']),
    (['-p', 'inertia.reference:=middle'], ['inertia.reference', 'middle']),
    (['-p', 'justtext'], ['NAME:=VALUE']),
    (['--params', '/nonexistent/params.yaml'], ['/nonexistent/params.yaml']),
    (['--dt', '0'], ['dt']),
    (['--dt', 'fast'], ['--dt']),
])
def test_bad_input_is_one_line_status_2(tmp_path, args, needles):
    out = tmp_path / 'never.csv'
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(out), *args)
    assert_one_line_error(proc, *needles)
    assert not out.exists()


def test_bad_params_file_and_verbs(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    inertia: {piston_mass: .nan}\n')
    assert_one_line_error(run_cli('simulate', '--scenario', 'general', '--csv',
                                  str(tmp_path / 'x.csv'), '--params', str(bad)),
                          'inertia.piston_mass', 'finite')
    broken = tmp_path / 'broken.yaml'
    broken.write_text('/**: [unclosed\n')
    assert_one_line_error(run_cli('simulate', '--scenario', 'general', '--csv',
                                  str(tmp_path / 'x.csv'), '--params', str(broken)),
                          str(broken))
    assert_one_line_error(run_cli('simulate', '--scenario', 'circle', '--csv', 'x.csv'),
                          'circle')
    assert_one_line_error(run_cli(), 'verb')
    assert_one_line_error(run_cli('fly'), 'fly')


def test_installed_console_script(tmp_path):
    exe = ROOT / 'install' / 'hybrid_robot_dynamics' / 'lib' / 'hybrid_robot_dynamics' / \
        'simulate'
    assert exe.exists(), f'{exe} missing: run `make build` first'
    csv = tmp_path / 'installed.csv'
    proc = subprocess.run([str(exe), '--scenario', 'vertical_yaw', '--csv', str(csv)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert read_csv(str(csv))[1].shape == (301, 26)
