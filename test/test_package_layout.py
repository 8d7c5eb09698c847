"""Checks of the real colcon install layout produced by ``make build``.

``make test`` runs ``make build`` first, so install/ is expected to exist.
"""
import os
import pathlib
import re
import subprocess
import xml.etree.ElementTree as ET

import pytest

PKG = 'hybrid_robot_dynamics'
ROOT = pathlib.Path(__file__).resolve().parents[1]
INSTALL = ROOT / 'install'
PREFIX = INSTALL / PKG
EXECUTABLES = ('simulate', 'inverse_dynamics_node', 'setpoint_publisher', 'hybrid_robot_sim',
               'actuator_controller', PKG)
EMAIL_RE = re.compile(r'^[^@\s]+@[^@\s]+\.[^@\s]+$')


@pytest.fixture(scope='module')
def prefix():
    if not PREFIX.is_dir():
        pytest.fail(f'{PREFIX} does not exist: run `make build` first '
                    '(`make test` does that for you)')
    return PREFIX


def test_ament_index_marker(prefix):
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PKG
    assert marker.is_file(), f'missing ament index marker {marker}'


@pytest.mark.parametrize('name', EXECUTABLES)
def test_executable_installed(prefix, name):
    exe = prefix / 'lib' / PKG / name
    assert exe.is_file(), f'missing executable {exe}'
    assert os.access(exe, os.X_OK), f'{exe} is not executable'


def test_config_installed(prefix):
    cfg = prefix / 'share' / PKG / 'config' / 'hybrid_robot.yaml'
    assert cfg.is_file(), f'missing {cfg}'
    assert cfg.stat().st_size > 0, f'{cfg} is empty'


def _check_manifest(path):
    root = ET.parse(path).getroot()
    assert root.tag == 'package'
    assert root.get('format') == '3'
    assert root.findtext('name') == PKG
    assert root.findtext('export/build_type') == 'ament_python'
    maintainers = root.findall('maintainer')
    assert maintainers, 'no <maintainer>'
    for m in maintainers:
        assert EMAIL_RE.match(m.get('email', '')), \
            f'invalid maintainer email {m.get("email")!r} (colcon would treat ' \
            'the package as plain python)'
    assert root.findtext('license') == 'Apache-2.0'


def test_source_package_xml():
    _check_manifest(ROOT / 'package.xml')


def test_installed_package_xml(prefix):
    installed = prefix / 'share' / PKG / 'package.xml'
    assert installed.is_file(), f'missing {installed}'
    _check_manifest(installed)
    assert installed.read_bytes() == (ROOT / 'package.xml').read_bytes(), \
        'installed package.xml is stale: run `make build`'


def test_colcon_identifies_ament_python():
    colcon = ROOT / '.venv' / 'bin' / 'colcon'
    if not colcon.exists():
        pytest.fail(f'{colcon} missing: run `make venv`')
    out = subprocess.run(
        [str(colcon), 'list', '--base-paths', '.'],
        cwd=ROOT, capture_output=True, text=True, timeout=120, check=True,
    ).stdout
    rows = [line.split() for line in out.splitlines() if line.strip()]
    assert rows == [[PKG, '.', '(ros.ament_python)']], out
