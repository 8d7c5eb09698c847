"""The estimators on linear problems whose answers are known: the standard deviations of
weighted least squares against the scatter of repeated fits (white and low-pass filtered
noise); the excitation check naming the weak parameters; the semidefinite fit keeping a body
physical and leaving unseen directions at the prior."""

import numpy as np
import pytest

from hybrid_robot_dynamics.identification import signals, solve
from hybrid_robot_dynamics.identification.errors import ExcitationError
from hybrid_robot_dynamics.identification.inertial import Body

def test_standard_deviations_match_the_scatter_of_repeated_fits():
    rng = np.random.default_rng(1)
    fs, m = 1000.0, 6000
    t = np.arange(m) / fs
    # slowly varying regressor (as a motion's), 3 columns
    Y = np.stack([np.sin(2 * np.pi * 0.3 * t), np.cos(2 * np.pi * 0.5 * t), np.ones(m)],
                 axis=1)[:, None, :] * np.array([1, 2, 3, 4, 5, 6.0])[None, :, None]
    theta = np.array([2.0, -1.0, 0.5])
    sigma = np.array([0.1, 0.1, 0.1, 0.02, 0.02, 0.02])
    sos = signals.lowpass_sos(10.0, fs, 4)
    step = 10
    frac = min(1.0, 2 * signals.noise_bandwidth(sos, fs) / (fs / step))
    est, stds = [], []
    for k in range(40):
        f = Y @ theta + rng.normal(size=(m, 6)) * sigma
        Yf = signals.zero_phase(sos, Y, 300)[::step]
        ff = signals.zero_phase(sos, f, 300)[::step]
        fit = solve.weighted_least_squares(Yf, ff, frac)
        est.append(fit.theta_base)
        stds.append(fit.std)
    scatter = np.std(est, axis=0)
    predicted = np.mean(stds, axis=0)
    # 40 fits: the scatter's own uncertainty is about 11 %
    np.testing.assert_allclose(predicted, scatter, rtol=0.35)
    # without the correction for the filtered noise the prediction would be ~2x too small
    assert np.all(predicted > 0.6 * scatter)


def test_excitation_check_names_the_weak_combination():
    rng = np.random.default_rng(2)
    Y = rng.normal(size=(300, 6, 3))
    Y[:, :, 2] = Y[:, :, 0] + 1e-7 * rng.normal(size=(300, 6))
    f = Y @ np.array([1.0, 2.0, 3.0]) + 0.01 * rng.normal(size=(300, 6))
    fit = solve.weighted_least_squares(Y, f)
    names = ['p0', 'p1', 'p2']
    with pytest.raises(ExcitationError) as err:
        solve.check_excitation(fit, names, 1e5)
    assert 'made of p0, p2;' in str(err.value) or 'made of p2, p0;' in str(err.value)
    assert 'excites too little' in str(err.value)
    solve.check_excitation(fit, names, 1e9)  # accepted with a looser bound


def test_consistent_fit_keeps_a_point_mass_physical_and_the_unseen_at_the_prior():
    # one body: mass m (index 0) and first moment h (index 1) on a line; P = [[s, h], [h, m]]
    # with the second moment s (index 2) unseen by the data; prior s = 1
    names = ['x_mass', 'first_moment', 'inertia', 'other']
    basis = np.zeros((4, 2, 2))
    basis[0, 1, 1] = 1.0
    basis[1, 0, 1] = basis[1, 1, 0] = 1.0
    basis[2, 0, 0] = 1.0
    body = Body('bar', np.zeros((2, 2)), basis, tuple(names[:3]))
    rng = np.random.default_rng(3)
    W = rng.normal(size=(500, 4))
    W[:, 2] = 0.0
    truth = np.array([1.0, 3.0, 9.0, 0.5])  # h^2 = 9 = m s: on the boundary
    y = W @ truth
    prior = np.array([1.0, 0.0, 1.0, 0.0])
    ls, *_ = np.linalg.lstsq(W, y, rcond=None)
    assert ls[1] ** 2 > ls[0] * prior[2]  # least squares with the prior's s: not a body
    fit = solve.consistent_fit(W, y, prior, [body], names, 3, margin=1e-6)
    P = body.matrix(fit.theta)
    assert np.linalg.eigvalsh(P)[0] >= 0.9e-6
    # the constraint needs s >= h^2 / m: s moves off the prior only as far as it must
    assert fit.theta[2] == pytest.approx(fit.theta[1] ** 2 / fit.theta[0], rel=1e-3)
    # the seen parameters are the data's (the constraint is met through the unseen s, so the
    # best consistent residual is 0): to the solver's tolerance (1e-10 on the unit-scaled
    # problem), not bent toward the prior
    np.testing.assert_allclose(fit.theta[[0, 1, 3]], truth[[0, 1, 3]], rtol=0, atol=1e-8)
