"""Errors of the bag subsystem: one base class, one line of text each.

Every message names the file (and where it applies the topic, the message index and the byte
offset) and the reason, so the command line can print it as it is.
"""

from __future__ import annotations


class BagError(Exception):
    """Base class of every error raised by :mod:`hybrid_robot_dynamics.bag`."""


class BagNotFoundError(BagError):
    """The bag path does not exist, or holds no ``metadata.yaml`` and no ``.mcap`` file."""


class BagExistsError(BagError):
    """The output path exists already (bags are never overwritten)."""


class BagFormatError(BagError):
    """The bag is truncated or corrupt: bad magic, a cut-off record, a CRC mismatch, an
    unreadable chunk, a ``metadata.yaml`` that is not a rosbag2 one."""


class TopicError(BagError):
    """A topic is missing from the bag, or has another type than the one asked for."""


class BagWriteError(BagError):
    """Writing a bag file failed (e.g. the disk is full); the message names the file. An
    MCAP file is cut back to its last complete record first."""
