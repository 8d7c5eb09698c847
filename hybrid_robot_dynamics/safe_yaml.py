"""The one YAML reader of the package: bounded, no aliases, no tags beyond safe YAML.

Every YAML the package reads (params files, ``-p NAME:=VALUE`` values, a bag's
``metadata.yaml`` and the QoS strings inside it) is hostile input. A 1 KB file of nested
aliases ("billion laughs") expands to gigabytes once a check or an error message turns it
into text, so this reader refuses every alias and anchor (rosbag2, ROS 2 params files and our
own writers never use them) and refuses a document larger than ``max_bytes`` before parsing.
What is left is PyYAML's safe loader: plain mappings, sequences and scalars.
"""

from __future__ import annotations

import os
from typing import Any

import yaml

MAX_BYTES = 1 << 20
"""Default bound on a YAML document read by the package (1 MiB)."""


class YamlError(ValueError):
    """A YAML document is unreadable, too large, not valid YAML, or uses an alias/anchor."""


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader without aliases and anchors."""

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


def loads(text: str | bytes, source: str = 'YAML', max_bytes: int = MAX_BYTES) -> Any:
    """Parse one YAML document (see the module docstring); :class:`YamlError` naming
    ``source`` for anything refused."""
    if len(text) > max_bytes:
        raise YamlError(f'{source}: {len(text)} bytes, more than the {max_bytes} accepted')
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - _Loader is a SafeLoader
    except YamlError as err:
        raise YamlError(f'{source}: {err}') from None
    except yaml.YAMLError as err:
        raise YamlError(f'{source}: not valid YAML: {problem(err)}') from None
    except (UnicodeDecodeError, RecursionError) as err:
        raise YamlError(f'{source}: not valid YAML: {type(err).__name__}') from None


def load_file(path: str | os.PathLike, max_bytes: int = MAX_BYTES) -> Any:
    """Read and parse the YAML file ``path`` (at most ``max_bytes``)."""
    try:
        with open(path, 'rb') as fh:
            data = fh.read(max_bytes + 1)
    except OSError as err:
        raise YamlError(f'{path}: cannot read: {err.strerror or err}') from None
    return loads(data, str(path), max_bytes)
