"""The bodies' pseudo-inertia matrices against the model's own checks (two independent
implementations of "a body can have these values"): over random parameter vectors near the
boundary, in both readings of the leg inertias, the model is built exactly when every body's
matrix is positive semidefinite; the params-file text reads back to the same values."""

import numpy as np
import pytest

from hybrid_robot_dynamics import params, safe_yaml
from hybrid_robot_dynamics.dynamics.inertial import (PARAMETER_NAMES, parameter_vector,
                                                     parameters_from_vector)
from hybrid_robot_dynamics.errors import ParameterError
from hybrid_robot_dynamics.identification.inertial import Parameterisation, params_document
from hybrid_robot_dynamics.identification.synthetic import payload_model
from hybrid_robot_dynamics.model import build_model, default_model


def _thin(rng, s):
    """Principal second moments with one of them near 0 (a body near the boundary)."""
    s = np.array(s)
    s[rng.integers(0, 3)] *= 1e-3
    return s


def _random_theta(rng, reference, l2, l3):
    """A vector of bodies near their boundary (one principal second moment near 0), then two
    entries pushed by up to +-10 % of their size: many become inconsistent."""
    th = np.zeros(len(PARAMETER_NAMES))
    # cross: a point mass with a diagonal tensor from 3 principal second moments
    s = _thin(rng, rng.uniform(0, 1e-3, 3))
    th[0] = rng.uniform(0, 0.5)
    th[1:4] = [s[1] + s[2], s[0] + s[2], s[0] + s[1]]
    for k, (mi, di, length, axial) in enumerate(((4, 5, l2, 0), (8, 9, l3, 2))):
        m = rng.uniform(0.1, 2.0)
        s = _thin(rng, rng.uniform(0, 0.05, 3))  # central second moments
        Jc = np.array([s[1] + s[2], s[0] + s[2], s[0] + s[1]])
        if reference == 'joint':
            Jc[[i for i in range(3) if i != axial]] += m * (length / 2) ** 2
        th[mi] = m
        th[di:di + 3] = Jc
    th[12] = rng.uniform(0.1, 8)
    m = rng.uniform(1, 8)
    c = rng.uniform(-0.05, 0.05, 3)
    s = _thin(rng, rng.uniform(0, 0.5, 3))
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Jc = R @ np.diag([s[1] + s[2], s[0] + s[2], s[0] + s[1]]) @ R.T
    J = Jc + m * (c @ c * np.eye(3) - np.outer(c, c))
    th[13] = m
    th[14:17] = np.diag(J)
    th[17:20] = [J[0, 1], J[0, 2], J[1, 2]]
    th[20:23] = m * c
    for i in rng.integers(0, len(th), 2):
        th[i] += rng.uniform(-0.1, 0.1) * max(abs(th[i]), 1e-3)
    return th


@pytest.mark.parametrize('reference', ['joint', 'com'])
def test_pseudo_inertia_psd_exactly_when_the_model_accepts(reference):
    rng = np.random.default_rng(5 if reference == 'joint' else 6)
    prior = default_model().with_overrides({'inertia.reference': reference})
    par = Parameterisation(PARAMETER_NAMES, prior)
    accepted = refused = 0
    for _ in range(400):
        th = _random_theta(rng, reference, prior.l2, prior.l3)
        eig = par.consistency(th)
        over = parameters_from_vector(th, reference)
        try:
            build_model(over, base=prior.parameters)
            ok = True
        except ParameterError:
            ok = False
        worst = min(eig.values())
        if abs(worst) < 1e-9:  # on the boundary both may round either way
            continue
        assert ok == (worst > 0), (th.tolist(), eig)
        accepted += ok
        refused += not ok
    assert accepted > 50 and refused > 50, (accepted, refused)


def test_the_vector_of_a_model_round_trips_and_the_payload_is_consistent():
    prior = default_model()
    model = payload_model(prior, 1.5, [0.03, -0.02, 0.05], [0.004, 0.004, 0.006])
    par = Parameterisation(PARAMETER_NAMES, prior)
    th = par.theta(model)
    np.testing.assert_array_equal(th, parameter_vector(model))
    assert th[13] == pytest.approx(6.5) and th[20:23] == pytest.approx([0.045, -0.03, 0.075])
    assert min(par.consistency(th).values()) >= 0  # the paper's massless cross: 0
    again = build_model(par.overrides(th), base=prior.parameters)
    np.testing.assert_allclose(parameter_vector(again), th, rtol=1e-15, atol=1e-17)


def test_params_document_reads_back_exactly():
    rng = np.random.default_rng(9)
    model = payload_model(default_model().with_overrides({
        'inertia.cross_mass': 1e-6, 'inertia.cross_diagonal': [1e-7, 1e-7, 3e-300],
        'gravity': [0.0, -0.0, -9.80665], 'limits.max_speed': [0.5] * 6}),
        float(rng.uniform(0, 2)), rng.uniform(-0.1, 0.1, 3).tolist())
    values = {n: model.parameters[n] for n in params.MODEL_PARAMETER_NAMES}
    text = params_document(values, ['a comment'])
    assert text.startswith('# a comment\n/**:\n  ros__parameters:\n')
    flat = params.flatten_params_yaml(safe_yaml.loads(text, 'doc'), 'doc')
    assert set(flat) == set(values)
    for name, v in values.items():
        got = flat[name]
        assert (list(got) if isinstance(got, list) else got) == (
            list(v) if isinstance(v, tuple) else v), name
