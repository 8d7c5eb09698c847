"""Sampling and filtering: uniform segments from the stamps, zero-phase low-pass filters,
derivatives, and the windows the regressor is built and filtered in.

Stamps (:func:`uniform_segments`), in this order:

* stamps out of order are sorted (stable), and said;
* samples with the same stamp and the same values are dropped as repeats, and said; the same
  stamp with other values is refused (which one is right cannot be told);
* the sample period is the median spacing; a spacing above :data:`GAP_FACTOR` times it is a
  gap: the recording is split there into segments, each filtered on its own (no filter runs
  across a gap), and said;
* a segment whose spacing departs from the period by more than :data:`JITTER_TOLERANCE`
  of it is resampled by linear interpolation onto a uniform grid at that period, and said;
* a segment shorter than the filters need (``min_segment_s``) is left out, and said.

Filters are Butterworth low-passes run forward and backward (``scipy.signal.sosfiltfilt``):
no phase lag, so the strokes, their derivatives and the forces stay aligned in time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np

from .errors import RecordingError

GAP_FACTOR = 1.5
"""A spacing of more than this many sample periods is a gap."""
JITTER_TOLERANCE = 1e-3
"""Stamps whose spacing departs from the period by more than this fraction of it are
resampled onto a uniform grid."""


@dataclass
class Segment:
    """Uniformly sampled data: ``t`` (n,) s from the recording's first sample, spacing
    ``dt``; ``columns`` arrays (n, ...) sampled at ``t``."""

    t: np.ndarray
    dt: float
    columns: list[np.ndarray]

    def __len__(self) -> int:
        return len(self.t)


def uniform_segments(stamp_ns: np.ndarray, columns: Sequence[np.ndarray | None],
                     min_segment_s: float, what: str = 'stamp'
                     ) -> tuple[list[Segment], float, list[str]]:
    """Split ``(stamp_ns, columns)`` into uniformly sampled segments (see the module
    docstring). ``columns`` are (N, ...) arrays in message order (None entries pass through
    as None). Returns the segments, the sample period (s) and the notes. Raises
    :class:`RecordingError` for stamps that cannot be made into one (conflicting
    repeats, fewer than 2 distinct stamps)."""
    stamp = np.asarray(stamp_ns, dtype=np.int64)
    cols = [None if c is None else np.asarray(c, dtype=float) for c in columns]
    notes: list[str] = []
    n = len(stamp)
    if n < 2:
        raise RecordingError(what, f'{n} sample(s)', 'too few samples')
    back = np.flatnonzero(np.diff(stamp) < 0)
    if len(back):
        order = np.argsort(stamp, kind='stable')
        notes.append(f'{len(back)} sample(s) out of stamp order (first at sample '
                     f'{int(back[0]) + 1}): sorted by stamp')
        stamp = stamp[order]
        cols = [None if c is None else c[order] for c in cols]
    same = np.flatnonzero(np.diff(stamp) == 0)
    if len(same):
        for i in same:
            for c in cols:
                if c is not None and not np.array_equal(c[i], c[i + 1]):
                    raise RecordingError(what, int(stamp[i]), f'two samples share the stamp '
                                         f'{int(stamp[i])} ns with different values; which '
                                         'one holds cannot be told', sample=int(i) + 1)
        keep = np.ones(len(stamp), dtype=bool)
        keep[same + 1] = False
        stamp = stamp[keep]
        cols = [None if c is None else c[keep] for c in cols]
        notes.append(f'{len(same)} repeated sample(s) (same stamp, same values) dropped')
    if len(stamp) < 2:
        raise RecordingError(what, f'{len(stamp)} distinct stamp(s)', 'too few samples')
    t = (stamp - stamp[0]) * 1e-9
    step = np.diff(t)
    dt = float(np.median(step))
    gaps = np.flatnonzero(step > GAP_FACTOR * dt)
    if len(gaps):
        notes.append(f'{len(gaps)} gap(s) in the stamps (the longest {np.max(step[gaps]):.4g} '
                     f's, {np.max(step[gaps]) / dt:.0f} periods): the recording is split into '
                     f'{len(gaps) + 1} segments, each filtered on its own')
    bounds = np.concatenate([[0], gaps + 1, [len(t)]])
    segments: list[Segment] = []
    resampled = 0
    dropped = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        ts = t[a:b]
        span = ts[-1] - ts[0]
        if span < min_segment_s:
            dropped.append(span)
            continue
        sub = [None if c is None else c[a:b] for c in cols]
        if np.max(np.abs(np.diff(ts) - dt)) > JITTER_TOLERANCE * dt:
            resampled += 1
            grid = ts[0] + np.arange(int(np.floor(span / dt + 1e-9)) + 1) * dt
            sub = [None if c is None else _interp(grid, ts, c) for c in sub]
            ts = grid
        segments.append(Segment(ts, dt, sub))
    if resampled:
        notes.append(f'irregular stamps (spacing off the {dt * 1e3:.4g} ms period by more than '
                     f'{JITTER_TOLERANCE:.0e} of it) in {resampled} segment(s): resampled '
                     'linearly onto a uniform grid')
    if dropped and segments:
        notes.append(f'{len(dropped)} segment(s) shorter than {min_segment_s:g} s left out '
                     f'({sum(dropped):.3g} s in all)')
    return segments, dt, notes


def _interp(grid: np.ndarray, t: np.ndarray, c: np.ndarray) -> np.ndarray:
    flat = c.reshape(len(t), -1)
    out = np.empty((len(grid), flat.shape[1]))
    for j in range(flat.shape[1]):
        out[:, j] = np.interp(grid, t, flat[:, j])
    return out.reshape((len(grid),) + c.shape[1:])


def lowpass_sos(cutoff_hz: float, rate_hz: float, order: int) -> np.ndarray:
    """Second-order sections of a Butterworth low-pass of ``order`` at ``cutoff_hz`` for
    samples at ``rate_hz``."""
    from scipy.signal import butter
    return butter(order, cutoff_hz, btype='low', fs=rate_hz, output='sos')


def zero_phase(sos: np.ndarray, x: np.ndarray, pad: int) -> np.ndarray:
    """``x`` (n, ...) filtered forward and backward along its first axis (no phase lag; the
    magnitude response is the filter's squared). The ends are padded by odd reflection over
    ``pad`` samples (at most n - 1), which keeps the ends' transient small (their first and
    last samples are still trimmed by the caller)."""
    from scipy.signal import sosfiltfilt
    x = np.asarray(x, dtype=float)
    flat = x.reshape(len(x), -1)
    out = sosfiltfilt(sos, flat, axis=0, padtype='odd', padlen=min(len(x) - 1, pad))
    return out.reshape(x.shape)


def derivative(x: np.ndarray, dt: float) -> np.ndarray:
    """d x / d t along the first axis: second-order central differences inside, second-order
    one-sided ones at the two ends (``numpy.gradient``)."""
    return np.gradient(np.asarray(x, dtype=float), dt, axis=0, edge_order=2)


def noise_bandwidth(sos: np.ndarray, rate_hz: float) -> float:
    """The equivalent noise bandwidth (Hz) of the zero-phase filter: the integral of its
    power gain |H|^4 over 0 .. rate / 2. White noise of variance s^2 leaves it with variance
    s^2 * bandwidth / (rate / 2)."""
    from scipy.signal import sosfreqz
    f, h = sosfreqz(sos, worN=1 << 15, fs=rate_hz)
    g = np.abs(h) ** 4
    return float(np.sum((g[1:] + g[:-1]) * 0.5 * np.diff(f)))


def windows(n: int, size: int, pad: int) -> Iterator[tuple[int, int, int, int]]:
    """Overlapping windows over n samples for a filter whose transient lasts ``pad``
    samples: ``(start, stop, keep_start, keep_stop)``, the kept parts tiling 0 .. n."""
    if n <= size + 2 * pad:
        yield 0, n, 0, n
        return
    keep = 0
    while keep < n:
        keep_stop = min(n, keep + size)
        start = max(0, keep - pad)
        stop = min(n, keep_stop + pad)
        yield start, stop, keep, keep_stop
        keep = keep_stop
