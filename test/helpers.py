"""The one comparison helper of the physics tests."""

import numpy as np


def assert_close(actual, expected, atol=0.0, rtol=0.0, what='value'):
    """Assert |actual - expected| <= atol + rtol * |expected| elementwise.

    On failure the message shows both arrays, their difference, the worst element and the
    tolerance, so a failing physics check can be read without a debugger.
    """
    a = np.asarray(actual, dtype=float)
    e = np.asarray(expected, dtype=float)
    assert a.shape == e.shape, f'{what}: shape {a.shape} != expected shape {e.shape}'
    diff = np.abs(a - e)
    allowed = atol + rtol * np.abs(e)
    bad = ~(diff <= allowed)  # NaN counts as bad
    if bad.any():
        excess = np.where(bad, np.nan_to_num(diff - allowed, nan=np.inf), -np.inf)
        worst = np.unravel_index(int(np.argmax(excess)), a.shape) if a.ndim else ()
        with np.printoptions(precision=17, linewidth=120, threshold=200):
            raise AssertionError(
                f'{what}: {int(bad.sum())} of {a.size} elements differ beyond '
                f'atol={atol:.3g}, rtol={rtol:.3g}; worst at {worst}: actual '
                f'{a[worst]!r}, expected {e[worst]!r}, |diff| {diff[worst]:.3g}, allowed '
                f'{allowed[worst]:.3g}\nactual:\n{a}\nexpected:\n{e}\ndiff:\n{a - e}')
