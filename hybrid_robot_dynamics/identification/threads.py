"""One BLAS thread for the fits: OpenBLAS's own threads, on a machine whose cores are busy,
make a pivoted QR of a tall regressor tens of times slower (measured on the 2-core
development machine under load: 0.5 s instead of 0.015 s for 15,000 x 23).

:func:`single_blas_thread` sets every OpenBLAS loaded in the process (numpy's and scipy's
copies) to one thread for the duration of a block and restores the previous counts. It calls
OpenBLAS's documented ``openblas_set_num_threads`` through ctypes, under the names the
numpy and scipy wheels export (``scipy_openblas_set_num_threads`` and the ``64_`` variants).
Where no OpenBLAS is found (another BLAS), it does nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
from typing import Iterator

_PREFIXES = ('openblas', 'scipy_openblas')
_SUFFIXES = ('', '64_')


def _openblas_handles() -> list[tuple[object, object]]:
    """(get, set) function pairs of every OpenBLAS loaded (Linux: from /proc/self/maps)."""
    try:
        with open('/proc/self/maps', encoding='utf-8', errors='replace') as fh:
            paths = sorted({line.split()[-1] for line in fh
                            if 'openblas' in line.lower() and line.split()[-1].startswith('/')})
    except OSError:
        return []
    out = []
    seen = set()
    for path in paths:
        try:
            lib = ctypes.CDLL(path, mode=ctypes.RTLD_LOCAL)
        except OSError:
            continue
        for pre in _PREFIXES:
            for suf in _SUFFIXES:
                get = getattr(lib, f'{pre}_get_num_threads{suf}', None)
                put = getattr(lib, f'{pre}_set_num_threads{suf}', None)
                if get is None or put is None:
                    continue
                key = ctypes.cast(put, ctypes.c_void_p).value
                if key in seen:
                    continue
                seen.add(key)
                get.restype = ctypes.c_int
                put.argtypes = [ctypes.c_int]
                out.append((get, put))
    return out


def blas_threads() -> list[int]:
    """The thread count of every OpenBLAS loaded (empty when none is found)."""
    return [int(get()) for get, _ in _openblas_handles()]


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Within the block, every OpenBLAS of the process uses one thread."""
    handles = _openblas_handles()
    before = [int(get()) for get, _ in handles]
    for _, put in handles:
        put(1)
    try:
        yield
    finally:
        for (_, put), n in zip(handles, before):
            put(n)
