"""ROS 2 interface types: names checked, definitions and classes found only through the ament
index.

A message type named by a bag (``metadata.yaml``, an MCAP schema or channel) or seen on the
network is hostile input. It is accepted only when

1. it passes ROS 2's naming rules (:func:`split_type`): a package name of lower-case letters,
   digits and single underscores that starts with a letter and does not end with an
   underscore; the interface kind ``msg`` (``srv`` for service event types); a type name that
   starts with an upper-case letter and holds only letters and digits;
2. the package is registered in the ament index of an install prefix on
   ``AMENT_PREFIX_PATH`` (``<prefix>/share/ament_index/resource_index/packages/<pkg>``; only
   absolute prefixes count, then ``sys.prefix``, where the PyPI wheels install), and its
   ``<prefix>/share/<pkg>/<kind>/<Type>.<kind>`` file exists there.

:func:`message_class` then loads the generated Python package from that same prefix's
``lib/python3.X/site-packages`` (or ``dist-packages``), never from the current directory or
from ``sys.path`` at large: a ``this/msg/Zen`` or a package directory planted next to a bag
is refused with one line naming the type.

The ``ros2msg`` schema text follows ``rosbag2_storage_mcap``'s ``MessageDefinitionCache``: the
root type's ``.msg`` file as installed, then for each dependency (found from the field types of
each definition, in sorted order, depth first, each once) a line of 80 ``=``, a line
``MSG: <type as written in the field>``, and that type's ``.msg`` file. The RIHS01 type hash
comes from the ``<Type>.json`` file next to the ``.msg`` file.

This module imports no rclpy (the classes it loads do, when they are loaded).
"""

from __future__ import annotations

import functools
import importlib
import importlib.machinery
import importlib.util
import json
import os
import re
import sys
from pathlib import Path

DELIMITER = '=' * 80 + '\n'

_PACKAGE_RE = re.compile(r'^[a-z](?:[a-z0-9]|_(?!_))*(?<!_)$')
_NAME_RE = re.compile(r'^[A-Z][A-Za-z0-9]*$')
_KINDS = ('msg', 'srv')
_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'))
MAX_DEFINITION_BYTES = 1 << 20
"""A ``.msg`` file larger than this is refused (ours are a few hundred bytes)."""


class MessageTypeError(ValueError):
    """A message type is malformed, not installed, or has no definition or class."""


def _shown(text: str) -> str:
    r = repr(text)
    return r if len(r) <= 200 else r[:197] + '...'


def split_type(type_name: str) -> tuple[str, str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'msg', 'Type')``, checked against
    ROS 2's naming rules (see the module docstring); :class:`MessageTypeError` otherwise."""
    if not isinstance(type_name, str) or len(type_name) > 256:
        raise MessageTypeError(f'message type {_shown(str(type_name))}: not a ROS 2 type name')
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if (len(parts) != 3 or not _PACKAGE_RE.match(parts[0]) or parts[1] not in _KINDS
            or not _NAME_RE.match(parts[2])):
        raise MessageTypeError(
            f'message type {_shown(type_name)}: not a ROS 2 type name (package/msg/Type: a '
            'lower-case package name, "msg", a CamelCase type name)')
    return parts[0], parts[1], parts[2]


def normalize_type(type_name: str) -> str:
    """The ``package/msg/Type`` spelling of a message type (checked)."""
    pkg, ns, name = split_type(type_name)
    return f'{pkg}/{ns}/{name}'


def ament_prefixes() -> list[Path]:
    """The install prefixes searched: ``AMENT_PREFIX_PATH`` (absolute entries only, in order),
    then the Python environment's own prefix ``sys.prefix`` (where the ROS 2 wheels from PyPI
    install their ament index). Never the current directory."""
    out = []
    for entry in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if entry and os.path.isabs(entry):
            out.append(Path(entry))
    out.append(Path(sys.prefix))
    return out


def package_prefix(package: str) -> Path:
    """The first prefix whose ament index registers ``package``."""
    if not _PACKAGE_RE.match(package or ''):
        raise MessageTypeError(f'package {_shown(package)}: not a ROS 2 package name')
    for prefix in ament_prefixes():
        if (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package).is_file():
            return prefix
    raise MessageTypeError(
        f'package {package!r} is not an installed ROS 2 package (not in the ament index of '
        'AMENT_PREFIX_PATH: ' + (', '.join(str(p) for p in ament_prefixes()) or 'empty') + ')')


@functools.lru_cache(maxsize=None)
def interface_file(type_name: str, ext: str | None = None) -> Path:
    """The installed ``.msg`` file (or, with ``ext='.json'``, the type description) of a type,
    found through the ament index only."""
    pkg, ns, name = split_type(type_name)
    prefix = package_prefix(pkg)
    path = prefix / 'share' / pkg / ns / (name + (ext or '.' + ns))
    if not path.is_file():
        raise MessageTypeError(f'message type {normalize_type(type_name)}: no {path.name} in '
                               f'{prefix / "share" / pkg / ns}')
    return path


def definition_text(type_name: str) -> str:
    """The installed ``.msg`` text of one type (no dependencies)."""
    path = interface_file(type_name)
    try:
        if path.stat().st_size > MAX_DEFINITION_BYTES:
            raise MessageTypeError(f'{path}: larger than {MAX_DEFINITION_BYTES} bytes')
        return path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise MessageTypeError(f'{path}: cannot read: {err}') from err


def _dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _FIELD_TYPE_RE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if '/' in t else f'{package}/{t}')
    return sorted(deps)


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text of a type, with its dependencies (see the module doc)."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise MessageTypeError(f'message definition of {type_name} nests too deep')
        pkg = split_type(name)[0]
        text = definition_text(name)
        result = text
        for dep in _dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                result += '\n' + DELIMITER + 'MSG: ' + dep + '\n' + append(dep, depth - 1)
        return result

    return append(type_name, 50)


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """The RIHS01 type description hash of a type (``''`` when the ``.json`` is missing)."""
    full = normalize_type(type_name)
    try:
        doc = json.loads(interface_file(type_name, '.json').read_text(encoding='utf-8'))
    except (MessageTypeError, OSError, ValueError):
        return ''
    for item in doc.get('type_hashes', ()) if isinstance(doc, dict) else ():
        if isinstance(item, dict) and item.get('type_name') == full:
            return str(item.get('hash_string', ''))
    return ''


def _site_dirs(prefix: Path) -> list[Path]:
    lib = prefix / 'lib'
    ver = f'python{sys.version_info[0]}.{sys.version_info[1]}'
    return [d for d in (lib / ver / 'site-packages', lib / ver / 'dist-packages',
                        prefix / 'local' / 'lib' / ver / 'dist-packages',
                        lib / 'python3' / 'dist-packages') if d.is_dir()]


def _inside(path: str | None, dirs: list[Path]) -> bool:
    if not path:
        return False
    real = os.path.realpath(path)
    return any(real.startswith(os.path.realpath(d) + os.sep) for d in dirs)


def _load_package(package: str, dirs: list[Path]):
    """The Python package ``package`` loaded from one of ``dirs`` only."""
    mod = sys.modules.get(package)
    if mod is not None:
        if _inside(getattr(mod, '__file__', None), dirs):
            return mod
        raise MessageTypeError(
            f'package {package!r}: the loaded Python module ({getattr(mod, "__file__", None)}) '
            'is not the installed ROS 2 package')
    spec = importlib.machinery.PathFinder.find_spec(package, [str(d) for d in dirs])
    if spec is None or spec.loader is None or not _inside(spec.origin, dirs):
        raise MessageTypeError(f'package {package!r}: no Python package under '
                               + ', '.join(str(d) for d in dirs))
    mod = importlib.util.module_from_spec(spec)
    sys.modules[package] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        sys.modules.pop(package, None)
        raise
    return mod


@functools.lru_cache(maxsize=None)
def message_class(type_name: str):
    """The generated Python class of an installed message type (see the module docstring)."""
    pkg, ns, name = split_type(type_name)
    interface_file(type_name)  # installed, through the ament index
    dirs = _site_dirs(package_prefix(pkg))
    try:
        _load_package(pkg, dirs)
        module = importlib.import_module(f'{pkg}.{ns}')
        if not _inside(getattr(module, '__file__', None), dirs):
            raise MessageTypeError(f'{pkg}.{ns}: not loaded from {dirs}')
        cls = getattr(module, name)
    except (ImportError, AttributeError) as err:
        raise MessageTypeError(f'message type {normalize_type(type_name)}: no Python message '
                               f'class ({err})') from err
    if not hasattr(cls, 'get_fields_and_field_types'):
        raise MessageTypeError(f'message type {normalize_type(type_name)}: not a generated '
                               'message class')
    return cls
