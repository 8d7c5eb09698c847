"""``info``: what Jazzy's ``ros2 bag info`` prints (rosbag2_py's ``format_bag_metadata``).

The layout is rosbag2's: files, bag size, storage id, ROS distro, duration, start and end in
local time, the message count without service events, one line per topic, then the
services (the ``.../_service_event`` topics of ``pkg/srv/Name_Event`` types) with their event
counts. Types, QoS and the file list come from ``metadata.yaml`` when there is one. Counts and
times come from the messages in the MCAP files, so they are right even where
``metadata.yaml`` or a Statistics record is stale or wrong (a killed recorder). Messages need
no Python class: they are counted as raw bytes.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from .reader import SERVICE_EVENT_SUFFIX, BagReader

INDENT = 19
"""Width of the field names (rosbag2's "Topic information: ")."""


def format_size(n: int) -> str:
    """rosbag2's ``format_file_size``: B without decimals, else one decimal (KiB .. TiB)."""
    size = float(n)
    units = ('B', 'KiB', 'MiB', 'GiB', 'TiB')
    i = 0
    while size >= 1024 and i < 4:
        size /= 1024
        i += 1
    return f'{size:.0f} {units[i]}' if i == 0 else f'{size:.1f} {units[i]}'


def _duration(ns: int) -> str:
    sec, frac = divmod(int(ns), 10 ** 9)
    return f'{sec}.{frac:09d}'


def format_time(ns: int) -> str:
    """rosbag2's ``format_time_point``: ``%b %e %Y %H:%M:%S.nnnnnnnnn (sec.nnnnnnnnn)`` in
    local time."""
    sec, frac = divmod(int(ns), 10 ** 9)
    t = time.localtime(sec)
    return (f'{time.strftime("%b", t)} {t.tm_mday:2d} {t.tm_year} '
            f'{time.strftime("%H:%M:%S", t)}.{frac:09d} ({_duration(ns)})')


def _bag_size(path: Path, files) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.iterdir() if p.is_file())
    return sum(os.path.getsize(f.path) for f in files)


def info_text(path: str | os.PathLike, warnings: list | None = None) -> str:
    """The text ``ros2 bag info`` prints (leading newline included, no trailing one).
    Damage the reader stepped over is appended to ``warnings`` (one line each)."""
    path = Path(path)
    with BagReader(path) as bag:
        if warnings is not None:
            warnings.extend(bag.warnings)
        meta = bag.metadata
        if meta is not None:
            names = meta.relative_file_paths
        elif path.is_dir():
            names = [f.path.name for f in bag.files]
        else:           # one file: rosbag2's MCAP plugin shows the path as given
            names = [str(path)]
        start, end = bag.time_range()
        topics = bag.topics
        services = bag.services
        count = sum(t.message_count for t in topics)
        storage = (meta.storage_identifier if meta and meta.storage_identifier else 'mcap')
        distro = meta.ros_distro if meta else ''
        if meta is None:      # a file: the rosbag2 metadata record, as rosbag2's MCAP plugin
            for f in bag.files:
                distro = f.metadata.get('rosbag2', {}).get('ROS_DISTRO', '')
                if distro:
                    break
        pad = '\n' + ' ' * INDENT
        lines = ['',
                 'Files:             ' + pad.join(names),
                 f'Bag size:          {format_size(_bag_size(path, bag.files))}',
                 f'Storage id:        {storage}',
                 f'ROS Distro:        {distro or "unknown"}',
                 f'Duration:          {_duration(end - start)}s',
                 f'Start:             {format_time(start)}',
                 f'End:               {format_time(end)}',
                 f'Messages:          {count}',
                 'Topic information: ' + pad.join(
                     f'Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | '
                     f'Serialization Format: {t.serialization_format}' for t in topics),
                 f'Service:           {len(services)}',
                 'Service information: ' + ('\n' + ' ' * (INDENT + 2)).join(
                     f'Service: {s.name[:-len(SERVICE_EVENT_SUFFIX)]} | '
                     f'Type: {s.type[:-len("_Event")]} | Event Count: {s.message_count} | '
                     f'Serialization Format: {s.serialization_format}' for s in services)]
    return '\n'.join(lines)
