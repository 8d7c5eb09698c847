"""Writing output files safely: exclusive temporaries, atomic renames, outputs never over inputs.

Every file or directory the package writes (``simulate --csv/--plot``, ``process -o/--csv``,
``closed-loop --csv/--plot``) goes through here:

* :func:`check_outputs` refuses an output path that is, or is inside, an input (a bag
  directory, a bag file, a params file), or that is named twice;
* :func:`atomic_file` / :func:`atomic_dir` create the temporary *exclusively* in the target's
  directory under a fresh random name (``O_CREAT | O_EXCL``: a planted file or symlink is never
  followed or overwritten), and rename it over the target only when the content is complete.
  The temporary is removed on every failure path: an exception, a full disk (``ENOSPC``), and
  SIGINT / SIGTERM once :func:`exit_on_signals` is in force (both become exceptions, so every
  ``finally`` runs);
* a target that is an existing symlink is refused: the package writes only paths it created.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import tempfile
from pathlib import Path
from typing import Iterator, Sequence


class OutputError(OSError):
    """An output path is refused, or writing it failed (the message names the path)."""


def _real(path: str | os.PathLike) -> str:
    return os.path.realpath(os.path.abspath(os.fspath(path)))


def check_outputs(outputs: Sequence[str | os.PathLike | None],
                  inputs: Sequence[str | os.PathLike | None]) -> None:
    """Refuse an output that is, or is inside, an input, or that two outputs share.

    Symlinks are resolved on both sides, so a link to an input counts as the input."""
    ins = [(_real(p), os.fspath(p)) for p in inputs if p is not None]
    seen: dict[str, str] = {}
    for out in outputs:
        if out is None:
            continue
        r = _real(out)
        for real_in, shown in ins:
            if r == real_in or r.startswith(real_in.rstrip(os.sep) + os.sep):
                raise OutputError(f'{os.fspath(out)}: is, or is inside, the input {shown}; '
                                  'refusing to write over an input')
            if real_in.startswith(r.rstrip(os.sep) + os.sep):
                raise OutputError(f'{os.fspath(out)}: contains the input {shown}; refusing '
                                  'to write over an input')
        if r in seen:
            raise OutputError(f'{os.fspath(out)}: named twice as an output (also as '
                              f'{seen[r]})')
        seen[r] = os.fspath(out)


def _check_target(target: Path, directory: bool) -> None:
    if target.is_symlink():
        raise OutputError(f'{target}: is a symbolic link; refusing to write through it')
    if target.exists():
        if directory:
            raise OutputError(f'{target}: exists already, not overwriting')
        if not target.is_file():
            raise OutputError(f'{target}: exists and is not a regular file')
    parent = target.parent
    if not parent.is_dir():
        raise OutputError(f'{target}: the directory {parent} does not exist')


def _fail(target: Path, err: OSError) -> OutputError:
    return OutputError(f'{target}: cannot write: {err.strerror or err}')


@contextlib.contextmanager
def atomic_file(target: str | os.PathLike, mode: str = 'w', **open_kwargs) -> Iterator:
    """Open a fresh temporary beside ``target``; on a clean exit it is flushed, synced and
    renamed to ``target`` (replacing a regular file there), on any exception removed."""
    target = Path(target)
    _check_target(target, directory=False)
    try:
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f'.{target.name}.',
                                   suffix='.tmp')
    except OSError as err:
        raise _fail(target, err) from err
    try:
        with os.fdopen(fd, mode, **open_kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as err:
        _unlink(tmp)
        if isinstance(err, OutputError):
            raise
        raise _fail(target, err) from err
    except BaseException:
        _unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike) -> Iterator[Path]:
    """A fresh, empty temporary *file path* beside ``target`` for writers that open by name
    (matplotlib): renamed to ``target`` on a clean exit, removed on any exception. The suffix
    is ``target``'s, so format detection by extension works."""
    target = Path(target)
    _check_target(target, directory=False)
    try:
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f'.{target.stem}.',
                                   suffix=f'.tmp{target.suffix}')
        os.close(fd)
    except OSError as err:
        raise _fail(target, err) from err
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    except OSError as err:
        _unlink(tmp)
        raise _fail(target, err) from err
    except BaseException:
        _unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_dir(target: str | os.PathLike) -> Iterator[Path]:
    """A fresh temporary directory beside ``target`` (which must not exist); renamed to
    ``target`` on a clean exit, removed with its content on any exception."""
    target = Path(target)
    _check_target(target, directory=True)
    try:
        tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=f'.{target.name}.partial-'))
    except OSError as err:
        raise _fail(target, err) from err
    try:
        yield tmp
        os.rename(tmp, target)
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise _fail(target, err) from err
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _unlink(path) -> None:
    with contextlib.suppress(OSError):
        os.unlink(path)


class Terminated(SystemExit):
    """Raised in the main thread by SIGTERM (or SIGHUP) under :func:`exit_on_signals`; its
    code is 128 + the signal number, as a shell reports a process killed by it."""


@contextlib.contextmanager
def exit_on_signals() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise :class:`Terminated` and SIGINT raises
    ``KeyboardInterrupt`` in the main thread, so temporaries are removed by their ``finally``.
    The previous handlers come back afterwards. Main thread only."""
    def handler(signum, frame):  # noqa: ARG001 - signal handler signature
        raise Terminated(128 + signum)

    sigs = [signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, 'SIGHUP') else [])
    old = {s: signal.signal(s, handler) for s in sigs}
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        signal.signal(signal.SIGINT, old_int)
