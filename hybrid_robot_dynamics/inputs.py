"""Opening an input file safely, with a byte bound: the one way the package's CLI reads a file.

Every input file (a forces CSV, a params file, a bag's ``metadata.yaml``) is hostile until
checked. :func:`open_input` opens it without blocking (``O_NONBLOCK``: a FIFO with no writer
does not hang the open) and checks what was opened (``fstat``, so a symlink counts as its
target and nothing can be swapped in between): only a regular file on a real file system is
read. A FIFO, a socket, a device (``/dev/zero``), a directory, or a file on ``/proc`` or
``/sys`` (whose sizes say nothing about what a read returns) is refused in one line. The file
object it returns refuses, with :class:`InputError`, to deliver more than ``max_bytes``, so a
file that grows while it is read costs no more than the bound.
"""

from __future__ import annotations

import io
import os
import stat
from typing import BinaryIO

PSEUDO_FILE_SYSTEMS = ('/proc', '/sys')
"""Mount points whose files are refused (their sizes are not their contents)."""


class InputError(OSError):
    """An input file is refused or cannot be read; ``str()`` is ``'<path>: <reason>'``."""

    def __init__(self, path, reason: str):
        super().__init__(reason)
        self.filename = os.fspath(path)
        self.strerror = reason

    def __str__(self) -> str:
        return f'{self.filename}: {self.strerror}'


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, 'a directory'), (stat.S_ISFIFO, 'a FIFO'),
                       (stat.S_ISSOCK, 'a socket'), (stat.S_ISCHR, 'a character device'),
                       (stat.S_ISBLK, 'a block device')):
        if test(mode):
            return name
    return 'not a regular file'


def _pseudo_devices() -> dict[int, str]:
    out = {}
    for root in PSEUDO_FILE_SYSTEMS:
        try:
            out[os.stat(root).st_dev] = root
        except OSError:
            pass
    return out


class _Bounded(io.RawIOBase):
    """A raw reader over ``fd`` that raises :class:`InputError` past ``max_bytes``."""

    def __init__(self, fd: int, path: str, max_bytes: int):
        self._file = io.FileIO(fd, 'rb', closefd=True)
        self._path = path
        self._left = max_bytes
        self._max = max_bytes

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        view = memoryview(buffer)
        # ask for one byte more than allowed at most, so a file just over the bound is seen
        n = self._file.readinto(view[:max(0, min(len(view), self._left + 1))])
        if n is None:  # pragma: no cover - a regular file never blocks
            return None
        self._left -= n
        if self._left < 0:
            raise InputError(self._path, f'more than the {self._max} bytes accepted')
        return n

    def close(self) -> None:
        self._file.close()
        super().close()

    def fileno(self) -> int:
        return self._file.fileno()


def open_input(path: str | os.PathLike, max_bytes: int) -> BinaryIO:
    """Open ``path`` for reading as a buffered binary file that delivers at most
    ``max_bytes`` (see the module docstring). Raises :class:`InputError` naming the path and
    the reason (missing, unreadable, not a regular file, on /proc or /sys, larger than
    ``max_bytes``)."""
    name = os.fspath(path)
    flags = os.O_RDONLY | getattr(os, 'O_NONBLOCK', 0) | getattr(os, 'O_NOCTTY', 0) \
        | getattr(os, 'O_CLOEXEC', 0)
    try:
        fd = os.open(name, flags)
    except OSError as err:
        raise InputError(name, f'cannot read: {err.strerror or err}') from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise InputError(name, f'is {_kind(st.st_mode)}, not a regular file; refusing '
                             'to read it')
        pseudo = _pseudo_devices().get(st.st_dev)
        if pseudo is not None:
            raise InputError(name, f'is on {pseudo}, not a regular file on disk; refusing '
                             'to read it')
        if st.st_size > max_bytes:
            raise InputError(name, f'{st.st_size} bytes, more than the {max_bytes} accepted')
        if hasattr(os, 'set_blocking'):
            os.set_blocking(fd, True)
        raw = _Bounded(fd, name, max_bytes)
    except BaseException:
        os.close(fd)
        raise
    return io.BufferedReader(raw)


def read_input(path: str | os.PathLike, max_bytes: int) -> bytes:
    """The whole content of ``path`` (at most ``max_bytes``; see :func:`open_input`)."""
    with open_input(path, max_bytes) as fh:
        try:
            return fh.read()
        except InputError:
            raise
        except OSError as err:
            raise InputError(path, f'cannot read: {err.strerror or err}') from None
