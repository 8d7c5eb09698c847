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
