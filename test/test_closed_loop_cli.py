"""``closed-loop`` as a hostile or careless user runs it: inputs that are not files, forces
CSVs that cost without bound, runs that would compute nothing or too much, runs that diverge,
and outputs that can only fail at the end. Each run is a separate process under a memory
limit, and every run that is accepted is short (a refusal comes before any work)."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MEMORY_LIMIT = 3 << 30
"""Address space a run may take (the plant and numpy need about 1.5 GiB of it)."""
LEGS = 'ABCDEF'
HEADER = 't,' + ','.join(f'f_{x}' for x in LEGS)


def _limit():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def closed_loop(*args: str, cwd, timeout: float = 120.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, '-m', 'hybrid_robot_dynamics', 'closed-loop',
                           '--scenario', 'general', *args], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=cwd, preexec_fn=_limit)


def one_line_error(proc: subprocess.CompletedProcess, *needles: str, status: int = 2) -> str:
    assert proc.returncode == status, (proc.returncode, proc.stdout[-2000:], proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert 'Traceback' not in proc.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert len(lines[0]) < 1000, lines[0]
    return lines[0]


def forces_file(path: Path, rows=('0,0,0,0,0,0,0', '1,0,0,0,0,0,0'), header=HEADER,
                prefix: bytes = b'') -> Path:
    path.write_bytes(prefix + (header + '\n' + '\n'.join(rows) + '\n').encode())
    return path


# -- item 7: inputs that are not regular files, read with a bound -----------------------------

@pytest.mark.parametrize('kind', ['fifo', 'dev_zero', 'directory', 'proc'])
def test_a_forces_input_that_is_not_a_regular_file_is_refused_at_once(tmp_path, kind):
    if kind == 'fifo':
        target = tmp_path / 'forces.csv'
        os.mkfifo(target)          # no writer: a blocking open would hang forever
    elif kind == 'dev_zero':
        target = Path('/dev/zero')  # read without a bound until memory runs out
    elif kind == 'directory':
        target = tmp_path
    else:
        target = Path('/proc/self/status')
        if not target.exists():
            pytest.skip('no /proc on this system')
    proc = closed_loop('--forces', str(target), '--duration', '0.01', cwd=tmp_path,
                       timeout=60)
    one_line_error(proc, str(target), 'refusing to read it')


@pytest.mark.parametrize('kind', ['fifo', 'dev_zero', 'proc'])
def test_a_params_file_that_is_not_a_regular_file_is_refused_at_once(tmp_path, kind):
    if kind == 'fifo':
        target = tmp_path / 'params.yaml'
        os.mkfifo(target)
    elif kind == 'dev_zero':
        target = Path('/dev/zero')
    else:
        target = Path('/proc/self/environ')
    proc = closed_loop('--params', str(target), '--duration', '0.01', cwd=tmp_path,
                       timeout=60)
    one_line_error(proc, str(target), 'refusing to read it')


# -- item 11: forces CSV syntax and cost -------------------------------------------------------

def test_a_forces_csv_with_a_utf8_bom_is_read(tmp_path):
    path = forces_file(tmp_path / 'bom.csv', prefix=b'\xef\xbb\xbf')
    proc = closed_loop('--forces', str(path), '--duration', '0.01', cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1])['mode'] == 'forces'


@pytest.mark.parametrize('text', ['1_0', '١٠', ' 1 0', '0x10', '1e', '+-1', 'infinity'])
def test_a_number_is_written_as_a_csv_number(tmp_path, text):
    """Python's float() reads '1_0' as 10 and Arabic-Indic digits as digits: a forces CSV
    holds plain decimal numbers only, and the message quotes the field as written."""
    path = tmp_path / 'f.csv'
    path.write_text(HEADER + '\n0,1,2,3,4,5,6\n0.5,1,2,' + text + ',4,5,6\n',
                    encoding='utf-8')
    proc = closed_loop('--forces', str(path), '--duration', '0.01', cwd=tmp_path)
    one_line_error(proc, 'line 3', 'f_C')


def test_an_absurd_force_is_refused_with_its_line(tmp_path):
    path = forces_file(tmp_path / 'big.csv', rows=('0,0,0,0,1e300,0,0', '1,0,0,0,0,0,0'))
    one_line_error(closed_loop('--forces', str(path), '--duration', '0.01', cwd=tmp_path),
                   'line 2', 'f_D', '1e300')


def test_messages_quote_plain_numbers(tmp_path):
    path = forces_file(tmp_path / 'dup.csv', rows=('0,0,0,0,0,0,0', '0.5,0,0,0,0,0,0',
                                                   '0.5,0,0,0,0,0,0'))
    line = one_line_error(closed_loop('--forces', str(path), '--duration', '0.01',
                                      cwd=tmp_path), 'line 4', '0.5')
    assert 'np.' not in line and 'float64' not in line, line


def test_a_header_of_a_hundred_thousand_columns_is_refused_by_its_length(tmp_path):
    """A 60-million-column header took 4 GB and 80 s: a line longer than the bound is
    refused after reading the bound, whatever the rest of the file holds."""
    n = 100_000
    path = tmp_path / 'wide.csv'
    path.write_text(HEADER + ',' + ','.join(f'x{i}' for i in range(n)) + '\n'
                    + '0,0,0,0,0,0,0' + ',0' * n + '\n' + '1,0,0,0,0,0,0' + ',0' * n + '\n')
    proc = closed_loop('--forces', str(path), '--duration', '0.01', cwd=tmp_path)
    one_line_error(proc, str(path), 'line 1', 'longer than')


def test_a_huge_data_line_is_refused_by_its_length(tmp_path):
    path = tmp_path / 'long.csv'
    path.write_text(HEADER + '\n0,0,0,0,0,0,0' + ' ' * 1_000_000 + '\n')
    one_line_error(closed_loop('--forces', str(path), '--duration', '0.01', cwd=tmp_path),
                   str(path), 'line 2', 'longer than')


# -- item 8: the work is bounded up front ------------------------------------------------------

def test_a_run_of_too_many_physics_steps_is_refused_before_any_work(tmp_path):
    proc = closed_loop('--rate', '1e6', '--plant-param', 'sim.timestep:=1.0e-6',
                       '--duration', '600', cwd=tmp_path, timeout=60)
    one_line_error(proc, '600000000 physics steps', '6000000', 'sim.timestep')


def test_a_run_of_too_many_control_periods_is_refused_before_any_work(tmp_path):
    proc = closed_loop('--rate', '1e4', '--duration', '600', cwd=tmp_path, timeout=60)
    one_line_error(proc, '6000000 control periods', '1000000', '--rate')


def _peak_rss_kib(*args: str, cwd) -> int:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, '-m', 'hybrid_robot_dynamics', 'closed-loop',
                             '--scenario', 'general', *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=env, cwd=cwd, preexec_fn=_limit)
    try:
        _, status, usage = os.wait4(proc.pid, 0)
    finally:
        proc.returncode = 0
        err = proc.stderr.read().decode()
        proc.stderr.close()
    assert os.waitstatus_to_exitcode(status) == 0, err
    return usage.ru_maxrss


def test_memory_is_flat_in_the_length_of_the_run(tmp_path):
    """10 kHz control: 2,000 against 8,000 control periods. Before, every reference and
    every sample was kept (about 0.8 KB a period: 4.8 MB more for the longer run, 2.9 GB for
    600 s); now the references are computed in blocks of 1,024 periods and only the
    figures are kept."""
    short = _peak_rss_kib('--rate', '1e4', '--duration', '0.2', cwd=tmp_path)
    long = _peak_rss_kib('--rate', '1e4', '--duration', '0.8', cwd=tmp_path)
    assert long - short < 2048, (short, long)


# -- item 9: success for nothing ---------------------------------------------------------------

@pytest.mark.parametrize('args, needles', [
    (['--rate', '0.001'], ['--duration 3 s', 'shorter than one control period', '1000 s',
                           'nothing would be computed']),
    (['--rate', '2', '--duration', '3.2'], ['--duration 3.2 s', 'whole number', '0.5 s',
                                             '3 or 3.5']),
    (['--open-loop', '--rate', '0.001'], ['--duration 3 s', 'one record period']),
    (['--open-loop', '--rate', '400', '--duration', '0.011'], ['--duration 0.011 s',
                                                               'whole number of record',
                                                               '0.01 or 0.0125 s']),
])
def test_a_duration_that_is_not_whole_periods_is_refused(tmp_path, args, needles):
    one_line_error(closed_loop(*args, cwd=tmp_path, timeout=60), *needles)


def test_a_divergence_fails_with_status_3_and_keeps_its_figures(tmp_path):
    """A loop-closure bound no real step meets: the plant diverges at the first check
    (1 ms). The table and the JSON line show the run up to there, stderr says why in one
    line, the status is 3."""
    out = tmp_path / 'o.csv'
    proc = closed_loop('--plant-param', 'sim.max_residual_m:=1.0e-300', '--duration', '0.1',
                       '--csv', str(out), cwd=tmp_path)
    one_line_error(proc, 'diverged', 'loop-closure residual', status=3)
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s['diverged'] and 'loop-closure' in s['diverged']
    assert 0.0 < s['sim_seconds'] < 0.01, s
    rows = out.read_text().splitlines()
    assert float(rows[-1].split(',')[0]) == pytest.approx(s['sim_seconds'], abs=1e-12)


def test_an_unstable_loop_diverges_with_status_3(tmp_path):
    """PD held over 0.5 s periods (2 Hz) is unstable: the residual grows past
    sim.max_residual_m at 2.5 s. Any divergence the plant reports (a non-finite state, the
    residual, a stroke out of its cylinder) fails the run the same way."""
    proc = closed_loop('--rate', '2', '--duration', '3', cwd=tmp_path)
    one_line_error(proc, 'diverged', 'at t = 2.5', status=3)
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s['diverged'] and 2.5 <= s['sim_seconds'] < 2.51, s


def test_a_state_gone_non_finite_has_no_figures(tmp_path):
    """1e9 N on every leg: the state is NaN after a step, the plant sees it at its next check
    (10 steps), and the samples in between are not finite. The figures are null, never the
    0.0 of the finite samples before."""
    path = forces_file(tmp_path / 'huge.csv', rows=('0,1e9,-1e9,1e9,-1e9,1e9,-1e9',))
    proc = closed_loop('--forces', str(path), '--rate', '1e4', '--duration', '0.1',
                       cwd=tmp_path)
    one_line_error(proc, 'diverged', 'non-finite', status=3)
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s['max_position_error_m'] is None and s['max_stroke_error_m'] is None, s
    assert 0.0 < s['sim_seconds'] <= 0.0011, s


# -- item 10: outputs are checked before any work ----------------------------------------------

def test_a_symlinked_output_is_refused_before_any_input_is_read(tmp_path):
    victim = tmp_path / 'victim'
    victim.write_text('keep')
    link = tmp_path / 'o.csv'
    link.symlink_to(victim)
    proc = closed_loop('--forces', str(tmp_path / 'missing.csv'), '--csv', str(link),
                       cwd=tmp_path)
    one_line_error(proc, str(link), 'symbolic link')
    assert victim.read_text() == 'keep'


@pytest.mark.parametrize('args, needles', [
    (['--plot', 'o.nope'], ['o.nope', 'png']),
    (['--csv', 'no/such/dir/o.csv'], ['no/such/dir/o.csv', 'does not exist']),
    (['--plot', 'sub'], ['sub', 'not a regular file']),
    (['--csv', 'o.csv', '--plot', 'o.csv'], ['o.csv', 'twice']),
])
def test_outputs_are_refused_before_any_work(tmp_path, args, needles):
    (tmp_path / 'sub').mkdir()
    proc = closed_loop('--forces', 'missing.csv', *args, cwd=tmp_path)
    one_line_error(proc, *needles)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['sub']


def test_outputs_are_written_and_no_temporary_is_left(tmp_path):
    proc = closed_loop('--duration', '0.02', '--csv', 'o.csv', '--plot', 'o.png',
                       cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ['o.csv', 'o.png']
    rows = (tmp_path / 'o.csv').read_text().splitlines()
    assert len(rows) == 1 + 21     # the header, then t = 0 .. 0.02 s at 1 kHz
