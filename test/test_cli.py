"""The ``simulate`` verb as a user runs it: a separate process, real files, exit statuses."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time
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


# ------------------------------------------------------------------------------------------
# hostile params files, outputs, signals

def _laughs() -> str:
    """A 1 KB params file whose aliases expand to 6 * 9^8 (about 260 million) strings."""
    names = 'abcdefghi'
    lines = ['/**:', '  ros__parameters:', '    a: &a ["lol", "lol", "lol", "lol", "lol", "lol"]']
    for prev, name in zip(names, names[1:]):
        lines.append(f'    {name}: &{name} [' + ', '.join([f'*{prev}'] * 9) + ']')
    return '\n'.join(lines + ['    inertia:', '      cylinder_mass: *i', ''])


BILLION_LAUGHS = _laughs()


def test_billion_laughs_params_file_fails_at_once(tmp_path):
    params = tmp_path / 'laughs.yaml'
    params.write_text(BILLION_LAUGHS)
    assert len(BILLION_LAUGHS) < 1024
    out = tmp_path / 'never.csv'
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(out), '--params',
                   str(params), timeout=60)
    assert_one_line_error(proc, str(params), 'anchor')
    assert not out.exists()
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(out),
                   '-p', 'gravity:=[&g 0.0, *g, -9.81]', timeout=60)
    assert_one_line_error(proc, 'gravity', 'anchor')
    assert not out.exists()


def test_long_runs_are_refused_up_front(tmp_path):
    out = tmp_path / 'never.csv'
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(out), '--duration', '1e6')
    assert_one_line_error(proc, '--duration 1e+06', '100000001 samples', '1000000')
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(out), '--dt', '1e-320')
    assert_one_line_error(proc, 'dt', '1e-320')
    assert not out.exists()


def test_misspelled_key_names_it_and_the_closest_name(tmp_path):
    params = tmp_path / 'typo.yaml'
    params.write_text('/**:\n  ros__parameters:\n    inertia:\n      cylindre_mass: 2.0\n')
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(tmp_path / 'x.csv'),
                   '--params', str(params))
    assert_one_line_error(proc, 'inertia.cylindre_mass', "did you mean 'inertia.cylinder_mass'",
                          str(params))


def test_outputs_are_never_inputs(tmp_path):
    params = tmp_path / 'p.yaml'
    text = '/**:\n  ros__parameters:\n    inertia:\n      cylinder_mass: 1.0\n'
    params.write_text(text)
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(params), '--params',
                   str(params))
    assert_one_line_error(proc, str(params), 'input')
    assert params.read_text() == text
    out = tmp_path / 'o.csv'
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(out), '--plot', str(out))
    assert_one_line_error(proc, str(out), 'twice')
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(out), '--plot',
                   str(tmp_path / 'o.nope'))
    assert_one_line_error(proc, 'o.nope', 'png')
    assert not out.exists()


def _leftovers(directory: Path, keep=()) -> list:
    return sorted(p.name for p in directory.iterdir() if p.name not in keep)


def test_symlinks_are_never_written_through(tmp_path):
    victim = tmp_path / 'victim.txt'
    victim.write_text('precious\n')
    out = tmp_path / 'o.csv'
    (tmp_path / 'o.csv.tmp').symlink_to(victim)       # the old fixed temporary name
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(out))
    assert proc.returncode == 0, proc.stderr
    assert victim.read_text() == 'precious\n'
    assert (tmp_path / 'o.csv.tmp').is_symlink()
    assert read_csv(str(out))[1].shape == (301, 26)
    assert _leftovers(tmp_path) == ['o.csv', 'o.csv.tmp', 'victim.txt']
    # a symlink at the target itself is refused, the file it points to untouched
    link = tmp_path / 'l.csv'
    link.symlink_to(victim)
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(link))
    assert_one_line_error(proc, str(link), 'symbolic link')
    assert victim.read_text() == 'precious\n' and link.is_symlink()
    png = tmp_path / 'p.png'
    png.symlink_to(victim)
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(tmp_path / 'q.csv'),
                   '--plot', str(png))
    assert_one_line_error(proc, str(png), 'symbolic link')
    assert victim.read_text() == 'precious\n'
    assert _leftovers(tmp_path) == ['l.csv', 'o.csv', 'o.csv.tmp', 'p.png', 'victim.txt']


@pytest.mark.parametrize('signum, status', [(signal.SIGTERM, 128 + signal.SIGTERM),
                                            (signal.SIGINT, 130)], ids=['TERM', 'INT'])
def test_a_signal_during_a_long_run_leaves_no_temporary(tmp_path, signum, status):
    out = tmp_path / 'long.csv'
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, '-m', 'hybrid_robot_dynamics', 'simulate',
                             '--scenario', 'general', '--csv', str(out), '--dt', '1e-5',
                             '--duration', '9.99'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        deadline = time.monotonic() + 60.0
        while not _leftovers(tmp_path) and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.01)
        tmp = _leftovers(tmp_path)
        assert len(tmp) == 1 and tmp[0].startswith('.long.csv.'), tmp
        time.sleep(0.2)     # inside the writing loop
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == status, (proc.returncode, err)
    assert 'Traceback' not in err and len(err.strip().splitlines()) <= 1, err
    assert _leftovers(tmp_path) == []


def test_a_failing_write_leaves_no_temporary(tmp_path):
    """A file-size limit (as a full disk would) hits the CSV half-way: one line naming the
    path, status 2, no temporary and no target left."""
    out = tmp_path / 'big.csv'

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE='1')
    proc = subprocess.run([sys.executable, '-m', 'hybrid_robot_dynamics', 'simulate',
                           '--scenario', 'general', '--csv', str(out), '--dt', '0.001'],
                          capture_output=True, text=True, timeout=120, env=env, cwd=ROOT,
                          preexec_fn=limit)
    assert_one_line_error(proc, str(out), 'too large')
    assert _leftovers(tmp_path) == []


# ------------------------------------------------------------------------------------------
# values as ROS 2 reads them, huge integers, runs that compute nothing

BIG = '1' * 5000


def test_ros_style_numbers_in_p_and_params_files(tmp_path):
    """`--ros-args -p x:=1e1` gives a double in ROS 2 (rcl reads scalars with strtod), so the
    package's -p and params files read 6e0 as 6.0, not as the string '6e0'."""
    ref = tmp_path / 'ref.csv'
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(ref), '-p',
                   'inertia.upper_platform_mass:=6', '-p', 'inertia.lower_platform_mass:=5.5')
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / 'e.csv'
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(out), '-p',
                   'inertia.upper_platform_mass:=6e0', '-p', 'inertia.lower_platform_mass:=55e-1')
    assert proc.returncode == 0, proc.stderr
    assert np.array_equal(read_csv(str(out))[1], read_csv(str(ref))[1])
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    inertia:\n      upper_platform_mass: 6e0\n'
                      '      lower_platform_mass: 0.55E1\n')
    via_file = tmp_path / 'f.csv'
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(via_file), '--params',
                   str(params))
    assert proc.returncode == 0, proc.stderr
    assert np.array_equal(read_csv(str(via_file))[1], read_csv(str(ref))[1])


@pytest.mark.parametrize('where', ['-p', 'params', 'max_points'])
def test_a_huge_integer_is_one_line(tmp_path, where):
    out = tmp_path / 'never.csv'
    if where == '-p':
        proc = run_cli('simulate', '--scenario', 'general', '--csv', str(out), '-p',
                       f'inertia.cylinder_mass:={BIG}')
        assert_one_line_error(proc, 'inertia.cylinder_mass', 'expected a number')
    else:
        params = tmp_path / 'p.yaml'
        key = 'inertia:\n      cylinder_mass' if where == 'params' else 'max_points'
        params.write_text(f'/**:\n  ros__parameters:\n    {key}: {BIG}\n')
        proc = run_cli('simulate', '--scenario', 'general', '--csv', str(out), '--params',
                       str(params))
        assert_one_line_error(proc, str(params), 'inertia.cylinder_mass' if where == 'params'
                              else 'max_points')
    assert not out.exists()


def test_a_huge_integer_in_a_bags_metadata_is_one_line(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    src = ROOT / 'test' / 'data' / 'general_100hz'
    (bag / 'general_100hz_0.mcap').write_bytes((src / 'general_100hz_0.mcap').read_bytes())
    meta = (src / 'metadata.yaml').read_text().replace('message_count: 1505',
                                                       f'message_count: {BIG}', 1)
    (bag / 'metadata.yaml').write_text(meta)
    assert_one_line_error(run_cli('info', str(bag)), 'metadata.yaml', '5000 digits')


@pytest.mark.parametrize('args, needles', [
    (['--dt', '0.01', '--duration', '0.016'], ['--duration 0.016', 'whole number', '0.01']),
    (['--dt', '0.01', '--duration', '0.004'], ['--duration 0.004', 'nothing would be']),
    (['--dt', '5'], ['--duration 3', 'shorter than one step', '5 s of --dt']),
    (['--duration', '0'], ['--duration', '> 0']),
    (['--duration', '-1'], ['duration']),
])
def test_simulate_refuses_a_duration_that_is_not_whole_steps(tmp_path, args, needles):
    out = tmp_path / 'never.csv'
    proc = run_cli('simulate', '--scenario', 'general', '--csv', str(out), *args)
    assert_one_line_error(proc, *needles)
    assert not out.exists()
