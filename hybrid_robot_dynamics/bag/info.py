"""``info``: what ``ros2 bag info`` prints, from ``metadata.yaml`` and the MCAP summary."""

from __future__ import annotations

import datetime
import os

from .reader import BagReader


def _size(n: int) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{n} B'
        n /= 1024
    return f'{n:.1f} GiB'  # pragma: no cover


def _time(ns: int) -> str:
    t = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.timezone.utc)
    return f'{t:%b %d %Y %H:%M:%S}.{ns % 10 ** 9:09d} ({ns // 10 ** 9}.{ns % 10 ** 9:09d})'


def info_text(path: str | os.PathLike) -> str:
    """The bag's files, size, storage, duration, start and end, message count and topics."""
    with BagReader(path) as bag:
        files = [f.path for f in bag.files]
        size = sum(os.path.getsize(f) for f in files)
        starts = [f.message_start_time for f in bag.files if f.message_counts()]
        ends = [f.message_end_time for f in bag.files if f.message_counts()]
        start = min(starts) if starts else 0
        end = max(ends) if ends else 0
        count = sum(t.message_count for t in bag.topics.values())
        width = 19
        lines = [f'{"Files:":<{width}}' + ('\n' + ' ' * width).join(f.name for f in files),
                 f'{"Bag size:":<{width}}{_size(size)}',
                 f'{"Storage id:":<{width}}mcap',
                 f'{"ROS Distro:":<{width}}'
                 + (bag.metadata.ros_distro if bag.metadata else 'unknown'),
                 f'{"Duration:":<{width}}{(end - start) / 1e9:.9f}s',
                 f'{"Start:":<{width}}{_time(start)}',
                 f'{"End:":<{width}}{_time(end)}',
                 f'{"Messages:":<{width}}{count}']
        topics = [f'Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | '
                  f'Serialization Format: {t.serialization_format}'
                  for t in bag.topics.values()]
        lines.append(f'{"Topic information:":<{width}}' + ('\n' + ' ' * width).join(topics))
        if not bag.finalised:
            lines.append('Note:              not finalised (no MCAP summary: the recorder did '
                         'not stop cleanly); counts are from reading every chunk')
        elif bag.metadata is None:
            lines.append('Note:              no metadata.yaml; read from the MCAP file')
    return '\n'.join(lines)
