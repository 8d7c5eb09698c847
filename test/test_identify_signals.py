"""Sampling and filtering for identification: stamps put in order or refused, gaps split, jitter
resampled; the zero-phase filter has no lag; derivatives; the filter's noise bandwidth against
the variance white noise keeps through it; BLAS threads set and restored."""

import numpy as np
import pytest

from hybrid_robot_dynamics.identification import signals
from hybrid_robot_dynamics.identification.errors import RecordingError
from hybrid_robot_dynamics.identification.threads import blas_threads, single_blas_thread

MS = 1_000_000


def _stamps(n, dt_ns=MS):
    return np.arange(n, dtype=np.int64) * dt_ns + 5 * 10**18


def test_uniform_stamps_give_one_segment_and_no_note():
    st = _stamps(3000)
    x = np.random.default_rng(0).normal(size=(3000, 6))
    segs, dt, notes = signals.uniform_segments(st, [x, None], 1.0)
    assert notes == [] and len(segs) == 1 and dt == pytest.approx(1e-3)
    np.testing.assert_array_equal(segs[0].columns[0], x)
    assert segs[0].columns[1] is None


def test_out_of_order_stamps_are_sorted_and_said():
    st = _stamps(3000)
    x = np.arange(3000.0)[:, None] * np.ones(6)
    perm = np.arange(3000)
    perm[[100, 101]] = perm[[101, 100]]
    segs, _, notes = signals.uniform_segments(st[perm], [x[perm]], 1.0)
    np.testing.assert_array_equal(segs[0].columns[0], x)
    assert any('out of stamp order' in n and 'sorted' in n for n in notes), notes


def test_repeats_dropped_and_conflicting_repeats_refused():
    st = _stamps(3000)
    x = np.arange(3000.0)[:, None] * np.ones(6)
    st2 = np.insert(st, 50, st[50])
    x2 = np.insert(x, 50, x[50], axis=0)
    segs, _, notes = signals.uniform_segments(st2, [x2], 1.0)
    np.testing.assert_array_equal(segs[0].columns[0], x)
    assert any('repeated' in n for n in notes), notes
    x2[50] += 1.0
    with pytest.raises(RecordingError, match='share the stamp') as err:
        signals.uniform_segments(st2, [x2], 1.0)
    assert err.value.sample == 51


def test_a_gap_splits_the_recording_and_short_pieces_are_left_out():
    st = np.concatenate([_stamps(3000), _stamps(500) + 4000 * MS, _stamps(2500) + 5000 * MS])
    x = np.zeros((len(st), 6))
    segs, dt, notes = signals.uniform_segments(st, [x], 1.0)
    assert dt == pytest.approx(1e-3)
    assert [len(s) for s in segs] == [3000, 2500]
    assert segs[1].t[0] == pytest.approx(5.0)
    assert any('2 gap(s)' in n and '3 segments' in n for n in notes), notes
    assert any('shorter than 1 s left out' in n for n in notes), notes


def test_jitter_is_resampled_onto_the_period():
    rng = np.random.default_rng(3)
    st = _stamps(4000) + rng.integers(-50_000, 50_000, size=4000)  # +-50 us of 1 ms
    st[0] = _stamps(1)[0]
    t = (st - st[0]) * 1e-9
    x = np.sin(2 * np.pi * 0.5 * t)[:, None] * np.ones(6)
    segs, dt, notes = signals.uniform_segments(st, [x], 1.0)
    assert any('resampled' in n for n in notes), notes
    s = segs[0]
    np.testing.assert_allclose(np.diff(s.t), dt, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.columns[0][:, 0], np.sin(2 * np.pi * 0.5 * s.t), atol=1e-5)


def test_too_few_stamps():
    with pytest.raises(RecordingError, match='too few samples'):
        signals.uniform_segments(_stamps(1), [np.zeros((1, 6))], 1.0)


def test_zero_phase_low_pass_keeps_the_phase_and_removes_the_noise():
    fs = 1000.0
    t = np.arange(20000) / fs
    slow = np.sin(2 * np.pi * 0.7 * t) + 0.3 * np.cos(2 * np.pi * 2.1 * t)
    sos = signals.lowpass_sos(10.0, fs, 4)
    out = signals.zero_phase(sos, slow, 300)
    inner = slice(500, -500)
    # a 0.7 Hz and a 2.1 Hz component pass a 10 Hz zero-phase filter unchanged (no lag)
    np.testing.assert_allclose(out[inner], slow[inner], atol=2e-6)
    d = signals.derivative(out, 1 / fs)
    exact = 2 * np.pi * (0.7 * np.cos(2 * np.pi * 0.7 * t)
                         - 0.3 * 2.1 * np.sin(2 * np.pi * 2.1 * t))
    np.testing.assert_allclose(d[inner], exact[inner], atol=2e-4)


def test_noise_bandwidth_predicts_the_filtered_variance():
    fs, fc = 1000.0, 10.0
    sos = signals.lowpass_sos(fc, fs, 4)
    bw = signals.noise_bandwidth(sos, fs)
    assert 0.8 * fc < bw < 1.1 * fc
    noise = np.random.default_rng(11).normal(size=(200_000, 4))
    out = signals.zero_phase(sos, noise, 300)[1000:-1000]
    ratio = np.var(out) / (bw / (fs / 2))
    assert ratio == pytest.approx(1.0, rel=0.05)


def test_windows_tile_the_samples():
    for n, size, pad in ((10, 100, 5), (1000, 100, 30), (1001, 100, 0), (250, 100, 200)):
        kept = []
        for start, stop, a, b in signals.windows(n, size, pad):
            assert 0 <= start <= a < b <= stop <= n
            assert a - start >= min(pad, a) and stop - b >= min(pad, n - b)
            kept.extend(range(a, b))
        assert kept == list(range(n))


def test_single_blas_thread_sets_and_restores():
    before = blas_threads()
    with single_blas_thread():
        assert all(n == 1 for n in blas_threads())
    assert blas_threads() == before
