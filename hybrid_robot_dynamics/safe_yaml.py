"""The one YAML reader of the package: bounded, no aliases, no tags beyond safe YAML.

Every YAML the package reads (params files, ``-p NAME:=VALUE`` values, a bag's
``metadata.yaml`` and the QoS strings inside it) is hostile input. A 1 KB file of nested
aliases ("billion laughs") expands to gigabytes once a check or an error message turns it
into text, so this reader refuses every alias and anchor (rosbag2, ROS 2 params files and our
own writers never use them) and refuses a document larger than ``max_bytes`` before parsing.
What is left is PyYAML's safe loader: plain mappings, sequences and scalars. The text is
scanned and parsed by libyaml (PyYAML's C parser, when PyYAML has it: a 1 MB document costs
about a second, not the pure-Python scanner's 4 to 40 s), then composed and checked here.

Plain scalars are typed one of two ways (``scalars=``):

* ``'ros'`` (params files and ``-p`` values): as ROS 2's params parser (rcl) types them, so a
  value means what it means to ``--ros-args -p``: a bool word (``true``, ``True``, ``TRUE``,
  ``yes``, ``y``, ``on`` ... and their ``false`` counterparts), else an integer as C's
  ``strtol`` reads it (decimal, ``0x`` hex, a leading ``0`` octal) if it fits in 64 bits,
  else a double as ``strtod`` reads it (``1e1``, ``1.0e9``, ``1e-6``, ``.5``, ``0x1p3``,
  ``inf``, ``nan``, ``.inf``, ``.nan``) if it is in range, else a string (``1_0``,
  ``1e999``, an integer of 5,000 digits, ``null``, ``2001-12-14``). An empty value is None.
  Quoted scalars and mapping keys are strings.
* ``'yaml'`` (the default; a bag's ``metadata.yaml``): PyYAML's safe YAML 1.1 types, with an
  integer longer than :data:`MAX_INT_DIGITS` refused (Python would refuse to convert it,
  or spend quadratic time on it).
"""

from __future__ import annotations

import math
import os
import re
from typing import Any

import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.resolver import Resolver

try:  # libyaml's scanner and parser; PyYAML's pure-Python ones otherwise
    from yaml._yaml import CParser as _Parser
except ImportError:  # pragma: no cover - PyYAML built without libyaml
    from yaml.parser import Parser as _BaseParser
    from yaml.reader import Reader
    from yaml.scanner import Scanner

    class _Parser(Reader, Scanner, _BaseParser):  # type: ignore[no-redef]
        def __init__(self, stream):
            Reader.__init__(self, stream)
            Scanner.__init__(self)
            _BaseParser.__init__(self)

MAX_BYTES = 1 << 20
"""Default bound on a YAML document read by the package (1 MiB)."""
MAX_INT_DIGITS = 100
"""Longest integer (digits) the ``'yaml'`` scalars accept (a 64-bit one has at most 20)."""
SCALARS = ('ros', 'yaml')


class YamlError(ValueError):
    """A YAML document is unreadable, too large, not valid YAML, or uses an alias/anchor."""


class _Loader(Composer, _Parser, SafeConstructor, Resolver):
    """PyYAML's safe loader (libyaml's parser) without aliases and anchors, its integers
    bounded."""

    def __init__(self, stream):
        _Parser.__init__(self, stream)
        Composer.__init__(self)
        SafeConstructor.__init__(self)
        Resolver.__init__(self)

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            raise YamlError(f'YAML alias *{_cut(event.anchor)} at {_where(event)}: aliases '
                            'are not accepted')
        anchor = getattr(event, 'anchor', None)
        if anchor is not None:
            raise YamlError(f'YAML anchor &{_cut(anchor)} at {_where(event)}: anchors are not '
                            'accepted')
        return super().compose_node(parent, index)

    def construct_yaml_int(self, node):
        digits = sum(c.isalnum() for c in node.value)
        if digits > MAX_INT_DIGITS:
            raise YamlError(f'integer of {digits} digits at {_where(node)}: more than the '
                            f'{MAX_INT_DIGITS} accepted')
        return super().construct_yaml_int(node)


_Loader.add_constructor('tag:yaml.org,2002:int', _Loader.construct_yaml_int)

_ROS_TAG = 'tag:hybrid-robot-dynamics,2024:ros-scalar'
_ROS_TRUE = frozenset('Y y yes Yes YES true True TRUE on On ON'.split())
_ROS_FALSE = frozenset('N n no No NO false False FALSE off Off OFF'.split())
_STRTOL = re.compile(r'[+-]?(?:0[xX](?P<hex>[0-9a-fA-F]+)|(?P<oct>0[0-7]*)|(?P<dec>[1-9][0-9]*))')
_STRTOD_DEC = re.compile(r'[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?')
_STRTOD_HEX = re.compile(r'[+-]?0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)'
                         r'(?:[pP][+-]?[0-9]+)?')
_STRTOD_WORD = re.compile(r'[+-]?(?:inf|infinity|nan(?:\([0-9A-Za-z_]*\))?)', re.IGNORECASE)
_ROS_SPECIAL = {f'{sign}.{word}': float(f'{sign or "+"}{word}')
                for sign in ('', '+', '-') for word in ('inf', 'Inf', 'INF')}
_ROS_SPECIAL.update({'.nan': math.nan, '.NaN': math.nan, '.NAN': math.nan})
_INT64 = 1 << 63
_SMALLEST_NORMAL = 2.2250738585072014e-308


def ros_scalar(text: str) -> Any:
    """A plain scalar typed as rcl's params parser types it (see the module docstring):
    bool, int (int64), float, else the text itself; ``''`` gives None."""
    if text == '':
        return None
    if text in _ROS_TRUE:
        return True
    if text in _ROS_FALSE:
        return False
    m = _STRTOL.fullmatch(text)
    if m is not None:
        digits = (m['hex'] or m['oct'] or m['dec']).lstrip('0')
        if len(digits) <= 22:   # beyond any int64 in any base: strtol's ERANGE
            base = 16 if m['hex'] else 8 if m['oct'] else 10
            sign = -1 if text.startswith('-') else 1
            value = sign * int(digits or '0', base)
            if -_INT64 <= value < _INT64:
                return value
    if text in _ROS_SPECIAL:
        return _ROS_SPECIAL[text]
    if _STRTOD_WORD.fullmatch(text):
        return float(text.split('(')[0].replace('+', '').lower().replace('infinity', 'inf'))
    if _STRTOD_DEC.fullmatch(text):
        value = float(text)
        mantissa = text.lstrip('+-').split('e')[0].split('E')[0]
    elif _STRTOD_HEX.fullmatch(text):
        body = text.lstrip('+-')[2:]
        value = _from_hex(text)
        mantissa = body.split('p')[0].split('P')[0]
    else:
        return text
    # strtod's ERANGE: an overflow, or an underflow to zero or below the normal doubles
    if value is None or math.isinf(value) or (value == 0.0 and mantissa.strip('0.')) \
            or 0.0 < abs(value) < _SMALLEST_NORMAL:
        return text
    return value


def _from_hex(text: str) -> float | None:
    body = text.lstrip('+-')
    try:
        value = float.fromhex(body)
    except OverflowError:
        return None
    return -value if text.startswith('-') else value


class _RosLoader(_Loader):
    """:class:`_Loader` with rcl's scalar types; mapping keys stay strings."""

    def resolve(self, kind, value, implicit):
        if kind is yaml.ScalarNode and implicit[0]:
            return _ROS_TAG
        return super().resolve(kind, value, implicit)

    def construct_mapping(self, node, deep=False):
        for key_node, _ in node.value:
            if key_node.tag == _ROS_TAG:
                key_node.tag = 'tag:yaml.org,2002:str'
        return super().construct_mapping(node, deep=deep)

    def construct_ros_scalar(self, node):
        return ros_scalar(node.value)


_RosLoader.add_constructor(_ROS_TAG, _RosLoader.construct_ros_scalar)
_LOADERS = {'yaml': _Loader, 'ros': _RosLoader}


def _cut(text: str, n: int = 40) -> str:
    return text if len(text) <= n else text[:n] + '...'


def _where(event) -> str:
    m = event.start_mark
    return f'line {m.line + 1}, column {m.column + 1}'


def problem(err: yaml.YAMLError) -> str:
    """A PyYAML error in one line: what is wrong and where."""
    mark = getattr(err, 'problem_mark', None)
    text = getattr(err, 'problem', None) or (str(err).splitlines() or ['invalid YAML'])[0]
    if mark is not None:
        return f'{text} at line {mark.line + 1}, column {mark.column + 1}'
    return text


def loads(text: str | bytes, source: str = 'YAML', max_bytes: int = MAX_BYTES, *,
          scalars: str = 'yaml') -> Any:
    """Parse one YAML document (see the module docstring), its plain scalars typed as
    ``scalars`` says (``'yaml'`` or ``'ros'``); :class:`YamlError` naming ``source`` for
    anything refused."""
    loader = _LOADERS[scalars]
    if len(text) > max_bytes:
        raise YamlError(f'{source}: {len(text)} bytes, more than the {max_bytes} accepted')
    try:
        return yaml.load(text, Loader=loader)  # noqa: S506 - a SafeConstructor loader
    except YamlError as err:
        raise YamlError(f'{source}: {err}') from None
    except yaml.YAMLError as err:
        raise YamlError(f'{source}: not valid YAML: {problem(err)}') from None
    except (UnicodeDecodeError, RecursionError) as err:
        raise YamlError(f'{source}: not valid YAML: {type(err).__name__}') from None


def load_file(path: str | os.PathLike, max_bytes: int = MAX_BYTES, *,
              scalars: str = 'yaml') -> Any:
    """Read (a regular file only, at most ``max_bytes``: :func:`..inputs.read_input`) and
    parse the YAML file ``path``."""
    from .inputs import InputError, read_input

    try:
        data = read_input(path, max_bytes)
    except InputError as err:
        raise YamlError(str(err)) from None
    return loads(data, str(path), max_bytes, scalars=scalars)
