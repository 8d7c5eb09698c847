"""identify's third-party imports are declared (setup.py's install_requires; package.xml's
rosdep keys python3-scipy and python3-cvxpy-pip, whose pip cvxpy requires clarabel), and
only the tool layer imports them: the library, the CLI's parser and the excitation stay numpy
only."""

import ast
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from importlib.metadata import requires
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOOL = [ROOT / 'hybrid_robot_dynamics' / 'identification',
        ROOT / 'hybrid_robot_dynamics' / 'verbs']
DIST = {'numpy': 'numpy', 'scipy': 'scipy', 'cvxpy': 'cvxpy', 'matplotlib': None,
        'yaml': 'pyyaml', 'mcap': 'mcap'}


def _imports() -> set[str]:
    out = set()
    for d in TOOL:
        for f in d.glob('*.py'):
            for node in ast.walk(ast.parse(f.read_text())):
                if isinstance(node, ast.Import):
                    out |= {a.name.split('.')[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    out.add(node.module.split('.')[0])
    return {m for m in out if m not in sys.stdlib_module_names}


def test_imports_are_declared():
    setup = (ROOT / 'setup.py').read_text()
    reqs = set(re.findall(r"'([A-Za-z0-9_.-]+)'",
                          re.search(r'install_requires=\[(.*?)\]', setup, re.S).group(1)))
    third = _imports()
    assert third <= set(DIST), third
    assert {'scipy', 'cvxpy', 'clarabel'} <= reqs, reqs
    root = ET.parse(ROOT / 'package.xml').getroot()
    keys = {e.text for e in root.iter('exec_depend')}
    assert {'python3-scipy', 'python3-cvxpy-pip', 'python3-matplotlib'} <= keys, keys
    # the one cvxpy key brings the solver: pip's cvxpy requires clarabel
    assert any(r.split()[0].lower().startswith('clarabel') for r in requires('cvxpy'))


def test_only_the_tool_layer_imports_scipy_and_cvxpy():
    code = ('import hybrid_robot_dynamics, hybrid_robot_dynamics.trajectories; '
            'from hybrid_robot_dynamics.cli import build_parser; build_parser(); '
            'from hybrid_robot_dynamics.model import default_model; '
            'from hybrid_robot_dynamics.trajectories import Excitation, design_excitation; '
            'design_excitation(default_model(), Excitation(period_s=2.0, harmonics=2, '
            'candidates=1)); import sys; '
            'print(sorted(m for m in sys.modules if m.split(".")[0] in '
            '("scipy", "cvxpy", "clarabel")))')
    out = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == '[]', out.stdout
