"""The lint (ruff: pycodestyle and pyflakes at line length 99, configured in ruff.toml) over
the package, its executables, the tests, the benches and the doc scripts. A finding fails the
test with ruff's own report."""

from __future__ import annotations

import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _ruff() -> str:
    """ruff of this environment (pinned in requirements.txt); skipped where it is not
    installed at all (an apt workspace's `colcon test` without the pip tools)."""
    here = pathlib.Path(sys.executable).parent / 'ruff'
    found = str(here) if here.is_file() else shutil.which('ruff')
    if not found:
        pytest.skip('ruff is not installed (pip install ruff)')
    return found


def test_ruff_clean():
    out = subprocess.run(
        [_ruff(), 'check', '--no-cache', '--output-format', 'concise', 'hybrid_robot_dynamics',
         'scripts', 'test', 'bench', 'doc', 'setup.py'],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr


def test_ruff_finds_a_planted_error(tmp_path):
    """The lint can fail: an unused import and an over-long line are reported."""
    bad = tmp_path / 'bad.py'
    bad.write_text('import os\n' + 'x = 1  # ' + 'y' * 100 + '\n')
    out = subprocess.run([_ruff(), 'check', '--no-cache', '--config', str(ROOT / 'ruff.toml'),
                          str(bad)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    assert 'F401' in out.stdout and 'E501' in out.stdout, out.stdout
