"""The bag subsystem's third-party imports are declared: in setup.py's install_requires, and in
package.xml through the rosdep key that carries them (``mcap-ros2-support``, whose pip package
requires ``mcap``, which requires ``zstandard`` and ``lz4``)."""

import ast
import re
import xml.etree.ElementTree as ET
from importlib.metadata import requires
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / 'hybrid_robot_dynamics' / 'bag'
DIST = {'yaml': 'pyyaml', 'mcap': 'mcap', 'zstandard': 'zstandard', 'lz4': 'lz4',
        'numpy': 'numpy'}
ROS = {'rclpy', 'rosidl_runtime_py', 'builtin_interfaces', 'std_msgs', 'trajectory_msgs'}


def _imports() -> set[str]:
    out = set()
    for f in BAG.glob('*.py'):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                out |= {a.name.split('.')[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.add(node.module.split('.')[0])
    return out


def test_third_party_imports_are_install_requires():
    import sys
    setup = (ROOT / 'setup.py').read_text()
    reqs = set(re.findall(r"'([A-Za-z0-9_.-]+)'",
                          re.search(r'install_requires=\[(.*?)\]', setup, re.S).group(1)))
    third = {m for m in _imports() if m not in sys.stdlib_module_names and m not in ROS
             and m != 'hybrid_robot_dynamics'}
    assert third <= set(DIST), third
    assert {DIST[m] for m in third} <= reqs, (third, reqs)
    assert {'mcap', 'zstandard', 'lz4'} <= reqs


def test_package_xml_carries_mcap_through_mcap_ros2_support():
    root = ET.parse(ROOT / 'package.xml').getroot()
    exec_deps = {e.text for e in root.iter('exec_depend')}
    assert 'mcap-ros2-support' in exec_deps
    assert 'mcap_ros2' not in _imports()      # only the tests use mcap_ros2 itself
    chain = ' '.join(requires('mcap-ros2-support') + requires('mcap'))
    assert 'mcap' in chain and 'zstandard' in chain and 'lz4' in chain


def test_no_mcap_format_rules_written_by_hand():
    """Magic, opcodes and CRCs come from the mcap library (the bulk writer leaves its CRCs at
    0 and relies on the compressor's frame checksum); the only record layouts the package
    spells out are the Message and Message Index heads it packs and unpacks in bulk."""
    src = {f.name: f.read_text() for f in BAG.glob('*.py')}
    for name, text in src.items():
        assert 'MCAP0\\r\\n' not in text and "b'\\x89MCAP" not in text, name
        assert not re.search(r'^OP_[A-Z_]+\s*=', text, re.M), name
        assert not re.search(r"\['op'\]\s*=\s*\d", text), name
        assert not re.search(r'op\s*==\s*0x[0-9a-fA-F]+', text), name
    crcs = {n: t.count('crc32') for n, t in src.items() if 'crc32' in t or 'zlib' in t}
    assert crcs == {}, crcs
    assert 'validate_crcs=True' in src['reader.py'] and 'validate_crc=True' in src['reader.py']
