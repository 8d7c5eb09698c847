"""Message definitions for the ``ros2msg`` MCAP schemas, type hashes and message classes.

The schema text follows ``rosbag2_storage_mcap``'s ``MessageDefinitionCache``: the root type's
``.msg`` file as installed, then for each dependency (found from the field types of each
definition, in sorted order, depth first, each once) a line of 80 ``=``, a line
``MSG: <type as written in the field>``, and that type's ``.msg`` file. Definitions are read
from ``<prefix>/share/<package>/msg/<Type>.msg`` for the prefixes in ``AMENT_PREFIX_PATH`` and
the Python environment's own prefix (where the ROS wheels install their share directories).
The RIHS01 type hash comes from the ``<Type>.json`` file next to the ``.msg`` file.
"""

from __future__ import annotations

import functools
import importlib
import json
import os
import re
import sys
from pathlib import Path

from .errors import MessageDefinitionError

DELIMITER = '=' * 80 + '\n'

_TYPE_RE = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string'))


def split_type(type_name: str) -> tuple[str, str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'msg', 'Type')``."""
    m = _TYPE_RE.match(type_name)
    if not m:
        raise MessageDefinitionError(f'message type {type_name!r} is not of the form '
                                     'package/msg/Type')
    return m.group(1), m.group(2) or 'msg', m.group(3)


def normalize_type(type_name: str) -> str:
    """The ``package/msg/Type`` spelling of a message type."""
    pkg, ns, name = split_type(type_name)
    return f'{pkg}/{ns}/{name}'


def share_prefixes() -> list[Path]:
    """Install prefixes searched for ``share/<package>``: ``AMENT_PREFIX_PATH``, then
    ``sys.prefix``."""
    out = []
    for entry in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if entry:
            out.append(Path(entry))
    out.append(Path(sys.prefix))
    return out


@functools.lru_cache(maxsize=None)
def interface_file(type_name: str, ext: str = '.msg') -> Path:
    """The installed ``.msg`` (or ``.json``) file of a type."""
    pkg, ns, name = split_type(type_name)
    for prefix in share_prefixes():
        path = prefix / 'share' / pkg / ns / (name + ext)
        if path.is_file():
            return path
    raise MessageDefinitionError(
        f'no {ext} file for {type_name} under share/{pkg}/{ns}/ of '
        + ', '.join(str(p) for p in share_prefixes()))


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
            raise MessageDefinitionError(f'message definition of {type_name} nests too deep')
        pkg = split_type(name)[0]
        text = interface_file(name).read_text(encoding='utf-8')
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
    except (MessageDefinitionError, OSError, ValueError):
        return ''
    for item in doc.get('type_hashes', ()):
        if item.get('type_name') == full:
            return str(item.get('hash_string', ''))
    return ''


@functools.lru_cache(maxsize=None)
def message_class(type_name: str):
    """The generated Python class of a message type (imports ``<package>.msg``)."""
    pkg, ns, name = split_type(type_name)
    try:
        module = importlib.import_module(f'{pkg}.{ns}')
        return getattr(module, name)
    except (ImportError, AttributeError) as err:
        raise MessageDefinitionError(f'no Python message class for {type_name}: {err}') from err
