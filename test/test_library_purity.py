"""The library layer is plain Python + numpy: importing it never pulls in ROS."""

import ast
import pathlib
import re
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
PKG = REPO / 'hybrid_robot_dynamics'
LIBRARY_MODULES = ('params', 'model', 'errors', 'kinematics', 'forward', 'dynamics',
                   'trajectories')
ROS_IMPORT = re.compile(r'^\s*(import\s+rclpy\b|from\s+rclpy\b)', re.MULTILINE)


def _source(module: str) -> pathlib.Path:
    """A library module's source, or its package's ``__init__``; a package's other modules are
    checked as well (:func:`_package_sources`)."""
    path = PKG / f'{module}.py'
    return path if path.is_file() else PKG / module / '__init__.py'


def _package_sources(modules) -> list[pathlib.Path]:
    out = []
    for m in modules:
        if (PKG / m).is_dir():
            out.extend(sorted((PKG / m).glob('*.py')))
    return out


def test_importing_the_library_does_not_import_rclpy():
    imports = '; '.join(['import hybrid_robot_dynamics']
                        + [f'import hybrid_robot_dynamics.{m}' for m in LIBRARY_MODULES])
    code = (f'{imports}; import sys; '
            'bad = sorted(m for m in sys.modules if m == "rclpy" or m.startswith("rclpy.")); '
            'print(repr(bad)); '
            'print(sys.modules["hybrid_robot_dynamics"].__file__)')
    out = subprocess.run([sys.executable, '-c', code], cwd=str(REPO), capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert lines[0] == '[]', f'library import pulled in ROS modules: {lines[0]}'
    # the import exercised this repository's package, not some other installed copy
    assert pathlib.Path(lines[1]).resolve().parent == PKG.resolve(), lines[1]


@pytest.mark.parametrize('module', ('__init__',) + LIBRARY_MODULES)
def test_library_sources_do_not_import_rclpy(module):
    text = _source(module).read_text(encoding='utf-8')
    assert not ROS_IMPORT.search(text), f'{module}.py imports rclpy'
    assert 'importlib' not in text or 'rclpy' not in text, f'{module}.py may load rclpy'


@pytest.mark.parametrize('path', _package_sources(LIBRARY_MODULES), ids=lambda p: p.name)
def test_library_package_sources_import_neither_rclpy_nor_mujoco(path):
    text = path.read_text(encoding='utf-8')
    assert not ROS_IMPORT.search(text), f'{path} imports rclpy'
    assert not MUJOCO_IMPORT.search(text), f'{path} imports mujoco'


CORE_MODULES = LIBRARY_MODULES + ('limits', 'interface')
MUJOCO_IMPORT = re.compile(r'^\s*(import\s+mujoco\b|from\s+mujoco\b)', re.MULTILINE)
SIM_MODULES = ('builder', 'plant', 'controller', 'loop', 'cli')


def _loaded(code: str) -> list[str]:
    out = subprocess.run([sys.executable, '-c', code + '; import sys; print(repr(sorted('
                          'm for m in sys.modules if m.split(".")[0] in ("mujoco", "rclpy"))))'],
                         cwd=str(REPO), capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode == 0, out.stderr
    return ast.literal_eval(out.stdout.strip().splitlines()[-1])


def test_the_core_library_and_the_cli_never_import_mujoco():
    imports = '; '.join(['import hybrid_robot_dynamics']
                        + [f'import hybrid_robot_dynamics.{m}' for m in CORE_MODULES]
                        + ['from hybrid_robot_dynamics.cli import build_parser',
                           'build_parser()'])
    assert _loaded(imports) == []


@pytest.mark.parametrize('module', ('__init__',) + CORE_MODULES)
def test_core_sources_do_not_import_mujoco(module):
    text = _source(module).read_text(encoding='utf-8')
    assert not MUJOCO_IMPORT.search(text), f'{module}.py imports mujoco'
    assert 'importlib' not in text or 'mujoco' not in text, f'{module}.py may load mujoco'


def test_the_simulation_imports_mujoco_but_never_rclpy():
    loaded = _loaded('; '.join(f'import hybrid_robot_dynamics.sim.{m}' for m in SIM_MODULES))
    assert 'mujoco' in loaded and not [m for m in loaded if m.split('.')[0] == 'rclpy'], loaded
    for module in SIM_MODULES:
        text = (PKG / 'sim' / f'{module}.py').read_text(encoding='utf-8')
        assert not ROS_IMPORT.search(text), f'sim/{module}.py imports rclpy'
