"""The regressor f = Y theta and the base parameters.

Checks:

* the identity f = Y theta(model) (and tau_lock = Y_lock theta) for random valid models
  (both inertia readings, both lower first-axis variants, payloads off H) and random states,
  and Y of one model times theta of another with the same geometry and reading equals the
  other's forces (Y does not depend on the inertial values);
* Y against central differences of the library's forces in theta (the forces are linear, so
  the difference is exact up to round-off);
* Y column by column against the independent reference model: the generalized force of every
  body with finite-difference kinematics, for each basis vector of theta, solved with the
  reference's own J_lambda;
* on a rich motion: rank 15 of 23, the cross's two transverse inertias without any effect,
  the piston entries merged with the cylinder's, the cross's z inertia with the axial and
  b-axis sums, the two platform masses with m1 as m1 + (m_lower + m_upper)/3, the upper
  platform's six extensions identifiable on their own;
* base_parameters on matrices with known dependencies, invariance to column units;
* theta <-> parameters round trips.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import reference_model as rm
from helpers import assert_close
from hybrid_robot_dynamics import (PARAMETER_NAMES, ParameterError, base_parameters,
                                   build_model, inverse_dynamics, inverse_dynamics_regressor,
                                   parameter_vector, parameters_from_vector, pseudo_inertias)
from hybrid_robot_dynamics import trajectories as traj
from hybrid_robot_dynamics.dynamics import regressor as reg

SEEDED = settings(max_examples=40, derandomize=True, deadline=None, database=None,
                  suppress_health_check=[HealthCheck.too_slow])
IDENTITY_RTOL_OF_PEAK = 1e-12


def rich_motion(h, n=600, period=12.5, harmonics=5, seed=3):
    """A periodic multi-sine of the six task coordinates about home (exact derivatives)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, period, n, endpoint=False)[:, None]
    amp = np.array([0.03, 0.03, 0.06, 0.25, 0.25, 0.35])
    x = np.zeros((n, 6))
    x[:, 2] = h
    xd = np.zeros((n, 6))
    xdd = np.zeros((n, 6))
    for k in range(1, harmonics + 1):
        w = 2 * math.pi * k / period
        a = amp / harmonics * rng.uniform(0.3, 1.0, 6) / math.sqrt(k)
        ph = rng.uniform(0.0, 2 * math.pi, 6)
        x += a * np.sin(w * t + ph)
        xd += a * w * np.cos(w * t + ph)
        xdd -= a * w * w * np.sin(w * t + ph)
    return traj.state_from_task(x, xd, xdd)


# ------------------------------------------------------------------------------------------
# random valid models and states

@st.composite
def models(draw):
    fl = st.floats
    over = {
        'inertia.reference': draw(st.sampled_from(['joint', 'com'])),
        'geometry.lower_first_axis': draw(st.sampled_from(['vertical', 'tangential'])),
        'inertia.cross_mass': draw(fl(0.0, 1.0)),
        'inertia.cross_diagonal': [draw(fl(0.01, 0.02)), draw(fl(0.01, 0.02)),
                                   draw(fl(0.01, 0.02))],
        'inertia.cylinder_mass': draw(fl(0.2, 1.2)),
        'inertia.piston_mass': draw(fl(0.2, 1.2)),
        'inertia.lower_platform_mass': draw(fl(1.0, 8.0)),
    }
    # the joint reading needs J about the joint >= m (l/2)^2 transversally
    m2, m3 = over['inertia.cylinder_mass'], over['inertia.piston_mass']
    t2 = m2 * 0.25 + draw(fl(0.01, 0.2))
    t3 = m3 * 0.09 + draw(fl(0.01, 0.2))
    ax2, ax3 = draw(fl(0.001, 0.01)), draw(fl(0.001, 0.01))
    # unequal transverse entries, the difference within the axial one (triangle inequality)
    over['inertia.cylinder_diagonal'] = [ax2, t2, t2 + draw(fl(0.0, 1.0)) * ax2]
    over['inertia.piston_diagonal'] = [t3, t3 + draw(fl(0.0, 1.0)) * ax3, ax3]
    a, b = draw(fl(0.4, 0.8)), draw(fl(0.4, 0.8))
    over.update(rm.payload_parameters(
        draw(fl(2.0, 8.0)), [draw(fl(-0.05, 0.05)) for _ in range(3)],
        [a, b, draw(fl(max(a, b), a + b))], [draw(fl(-1.0, 1.0)) for _ in range(3)]))
    return over


@st.composite
def states(draw, n=4):
    rows = []
    for _ in range(n):
        x = np.array([draw(st.floats(-0.04, 0.04)), draw(st.floats(-0.04, 0.04)),
                      draw(st.floats(0.65, 0.95))] + [draw(st.floats(-0.35, 0.35))
                                                      for _ in range(3)])
        xd = np.array([draw(st.floats(-0.5, 0.5)) for _ in range(6)])
        xdd = np.array([draw(st.floats(-3.0, 3.0)) for _ in range(6)])
        rows.append((x, xd, xdd))
    return traj.state_from_task(*(np.array([r[i] for r in rows]) for i in range(3)))


@SEEDED
@given(models(), models(), states())
def test_forces_are_the_regressor_times_theta(over, other, state):
    model = build_model(over)
    Y = inverse_dynamics_regressor(model, state)
    assert Y.force.shape == (4, 6, 23) and Y.lock_torque.shape == (4, 23)
    assert Y.names == PARAMETER_NAMES
    res = inverse_dynamics(model, state)
    peak = np.abs(res.force).max()
    assert_close(Y.force @ parameter_vector(model), res.force,
                 atol=IDENTITY_RTOL_OF_PEAK * peak, what='f = Y theta')
    assert_close(Y.lock_torque @ parameter_vector(model), res.lock_torque,
                 atol=IDENTITY_RTOL_OF_PEAK * peak, what='tau_lock = Y_lock theta')
    # Y does not depend on the inertial values: another model's theta, same geometry/reading
    second = build_model({**other, 'inertia.reference': over['inertia.reference'],
                          'geometry.lower_first_axis': over['geometry.lower_first_axis']})
    res2 = inverse_dynamics(second, state)
    assert_close(Y.force @ parameter_vector(second), res2.force,
                 atol=IDENTITY_RTOL_OF_PEAK * np.abs(res2.force).max(), what="f' = Y theta'")


# a model strictly inside every bound, so theta +- a step stays a valid model
INSIDE = {**rm.CASES['payload'], 'inertia.cross_mass': 0.4,
          'inertia.cross_diagonal': [0.02, 0.03, 0.04]}


@pytest.mark.parametrize('reading, axis', [('joint', 'vertical'), ('com', 'tangential')])
def test_regressor_columns_are_the_forces_differentiated_in_theta(reading, axis):
    over = {**INSIDE, 'inertia.reference': reading, 'geometry.lower_first_axis': axis}
    model = build_model(over)
    state = rich_motion(model.h, n=40)
    Y = inverse_dynamics_regressor(model, state).force
    theta = parameter_vector(model)
    peak = np.abs(inverse_dynamics(model, state).force).max()
    for i, name in enumerate(PARAMETER_NAMES):
        step = 1e-3 * max(abs(theta[i]), 1e-2)
        ends = []
        for sign in (1.0, -1.0):
            t = theta.copy()
            t[i] += sign * step
            ends.append(inverse_dynamics(build_model({**over, **parameters_from_vector(
                t, reading)}), state).force)
        # linear: the central difference is exact up to the round-off eps |f| / step
        assert_close(Y[:, :, i], (ends[0] - ends[1]) / (2 * step),
                     atol=1e-13 * peak / step, what=f'column {name} vs d f / d theta')


def _reference_columns(over, x_of_t, t):
    """Y (6, 23) at time t from the reference model: for each basis vector of theta, the
    generalized force of all bodies (finite-difference kinematics) solved with J_lambda."""
    geometry = rm.robot_from_parameters({k: v for k, v in over.items()
                                         if k.startswith('geometry.')
                                         or k in ('inertia.reference', 'gravity')})
    zero = dict(m1=0.0, J1=(0.0,) * 3, m2=0.0, J2=(0.0,) * 3, m3=0.0, J3=(0.0,) * 3,
                mp_lower=0.0, mp_upper=0.0, Jp=(0.0,) * 3, Jp_products=(0.0,) * 3,
                com=(0.0,) * 3)
    fields = (['m1'] + [('J1', i) for i in range(3)] + ['m2'] + [('J2', i) for i in range(3)]
              + ['m3'] + [('J3', i) for i in range(3)] + ['mp_lower', 'mp_upper']
              + [('Jp', i) for i in range(3)] + [('Jp_products', i) for i in range(3)])
    g = np.array(geometry.gravity)
    x = x_of_t(t)

    def force(robot):
        motions = rm.body_motions(robot, x_of_t, t)
        lin, ang, Jl = rm.partials(robot, x)
        F = np.zeros(6)
        for i, m in enumerate(motions):
            b = m.body
            Iw = b.rot @ b.inertia @ b.rot.T
            for k in range(6):
                F[k] += b.mass * (m.a - g) @ lin[i][k] + (
                    Iw @ m.eps + np.cross(m.omega, Iw @ m.omega)) @ ang[i][k]
        return np.linalg.solve(Jl.T, F)

    cols = []
    for f in fields:
        kw = dict(zero)
        if isinstance(f, tuple):
            v = [0.0] * 3
            v[f[1]] = 1.0
            kw[f[0]] = tuple(v)
        else:
            kw[f] = 1.0
        cols.append(force(geometry.with_(**kw)))
    centred = force(geometry.with_(**{**zero, 'mp_upper': 1.0}))
    for k in range(3):  # the first moment: m = 1, c = e_k, minus m = 1 at H
        com = [0.0] * 3
        com[k] = 1.0
        cols.append(force(geometry.with_(**{**zero, 'mp_upper': 1.0, 'com': tuple(com)}))
                    - centred)
    return np.array(cols).T


@pytest.mark.parametrize('over', [{}, {'inertia.reference': 'com'},
                                  {'geometry.lower_first_axis': 'tangential',
                                   **rm.CASES['geometry']}],
                         ids=['joint', 'com', 'tangential-geometry'])
def test_regressor_columns_match_the_reference_model(over):
    model = build_model(over)
    x_of_t = rm.polynomial_trajectory([0.02, -0.03, model.h - 0.08, 0.2, -0.15, 0.25],
                                      [0.1, -0.2, 0.15, 0.4, 0.3, -0.5],
                                      [1.0, 0.5, -1.5, -2.0, 1.5, 1.0])
    robot = rm.robot_from_parameters(over)
    G, Gd, Gdd, q, w, e = rm.platform_state(robot, x_of_t, 0.0)
    from hybrid_robot_dynamics import PlatformState
    state = PlatformState(G[None], Gd[None], Gdd[None], q[None], w[None], e[None])
    Y = inverse_dynamics_regressor(model, state).force[0]
    ref = _reference_columns(over, x_of_t, 0.0)
    peak = np.abs(ref).max()
    assert_close(Y, ref, atol=1e-8 * peak, what=f'Y vs the reference model ({over})')


# ------------------------------------------------------------------------------------------
# base parameters on a rich motion

RICH_CASES = {'joint': {}, 'com': {'inertia.reference': 'com'},
              'tangential': {'geometry.lower_first_axis': 'tangential'}}
MASS_MERGE = ('inertia.cross_mass + (inertia.lower_platform_mass + '
              'inertia.upper_platform_mass)/3')


@pytest.mark.parametrize('case', sorted(RICH_CASES))
def test_rank_and_merges_on_a_rich_motion(case):
    model = build_model(RICH_CASES[case])
    Y = inverse_dynamics_regressor(model, rich_motion(model.h)).force
    bp = base_parameters(Y)
    print(f'{case}: rank {bp.rank} of 23, condition {bp.condition:.3g} (unit columns), '
          f'{bp.condition_unscaled:.3g} (as is)')
    for name in bp.names:
        print('   ', name)
    assert bp.rank == 15
    names = list(PARAMETER_NAMES)
    # the cross turns only about its first axis: its inertias about e_h and n do nothing
    assert [names[i] for i in bp.unidentifiable] == ['inertia.cross_diagonal[0]',
                                                     'inertia.cross_diagonal[1]']
    assert MASS_MERGE in bp.names
    M = bp.matrix()

    def row_of(name):
        rows = np.flatnonzero(M[:, names.index(name)])
        assert rows.size == 1, (name, rows)
        return M[rows[0]]

    def members(row):
        return {names[j]: row[j] for j in np.flatnonzero(row)}

    # piston and cylinder entries merge (axial, n, b), the cross's z inertia with the axial
    # and b sums, each with coefficient 1
    for cyl, pis, cross in (('[0]', '[2]', True), ('[1]', '[0]', False), ('[2]', '[1]', True)):
        got = members(row_of('inertia.cylinder_diagonal' + cyl))
        want = {'inertia.cylinder_diagonal' + cyl: 1.0, 'inertia.piston_diagonal' + pis: 1.0}
        if cross:
            want['inertia.cross_diagonal[2]'] = 1.0
        assert set(got) == set(want), got
        assert_close(list(got.values()), [want[k] for k in got], atol=1e-9, what=str(got))
    # the upper platform's diagonal, products and first moment: each one base parameter
    for name in names[14:]:
        assert members(row_of(name)) == {name: 1.0}, name
    # the two masses of the legs are identifiable on their own
    for name in ('inertia.cylinder_mass', 'inertia.piston_mass'):
        assert members(row_of(name)) == {name: 1.0}, name
    assert math.isfinite(bp.condition) and bp.condition > 1.0
    theta = parameter_vector(model)
    assert_close(bp.base_regressor(Y) @ bp.base(theta), Y @ theta,
                 atol=1e-12 * np.abs(Y @ theta).max(), what='Y_base theta_base vs Y theta')


def test_a_motion_without_rotation_cannot_see_the_platform_tensor():
    """Sharpness: a motion without rotation cannot see the upper platform's tensor."""
    model = build_model()
    n = 200
    t = np.linspace(0.0, 4.0, n)[:, None]
    x = np.zeros((n, 6))
    x[:, :3] = [0.0, 0.0, model.h] + 0.03 * np.sin(np.array([1.0, 1.7, 2.3]) * t)
    xd = np.zeros((n, 6))
    xd[:, :3] = 0.03 * np.array([1.0, 1.7, 2.3]) * np.cos(np.array([1.0, 1.7, 2.3]) * t)
    xdd = np.zeros((n, 6))
    xdd[:, :3] = -0.03 * np.array([1.0, 1.7, 2.3]) ** 2 * np.sin(np.array([1.0, 1.7, 2.3]) * t)
    bp = base_parameters(inverse_dynamics_regressor(model, traj.state_from_task(x, xd, xdd))
                         .force)
    # the tensor about H (6) needs rotation; the first moment still shows through gravity and
    # the translation
    assert bp.rank == 15 - 6, bp.names


def test_base_parameters_of_known_dependencies():
    rng = np.random.default_rng(7)
    A = rng.standard_normal((300, 4))
    cols = [A[:, 0], A[:, 1], 2.0 * A[:, 0] - A[:, 1], A[:, 2], np.zeros(300), A[:, 3],
            (A[:, 2] + A[:, 3]) / 3]
    Y = np.column_stack(cols)
    names = [f'p{i}' for i in range(7)]
    bp = base_parameters(Y, names)
    assert bp.rank == 4 and bp.unidentifiable == (4,)
    theta = rng.standard_normal(7)
    assert_close(bp.base_regressor(Y) @ bp.base(theta), Y @ theta, atol=1e-12,
                 what='Y theta vs Y_base theta_base')
    assert 'p0 + 2 p2' in bp.names and 'p1 - p2' in bp.names
    assert 'p3 + p6/3' in bp.names and 'p5 + p6/3' in bp.names
    # units do not matter: a column in other units gives the same rank and structure
    Y2 = Y * np.array([1.0, 1e6, 1.0, 1.0, 1.0, 1e-4, 1.0])
    bp2 = base_parameters(Y2, names)
    assert bp2.rank == 4 and bp2.independent == bp.independent
    assert_close(bp2.condition, bp.condition, rtol=1e-9, what='condition with unit columns')
    # per-row weights and per-actuator weights
    assert base_parameters(Y, names, weights=np.linspace(1.0, 2.0, 300)).rank == 4
    with pytest.raises(Exception):
        base_parameters(Y, names[:3])


def test_weights_per_actuator():
    model = build_model()
    Y = inverse_dynamics_regressor(model, rich_motion(model.h, n=200)).force
    w = np.array([1.0, 1.0, 1.0, 5.0, 5.0, 5.0])
    a = base_parameters(Y, weights=w)
    b = base_parameters(Y * w[None, :, None])
    assert a.rank == b.rank == 15 and a.names == b.names
    assert_close(a.condition, b.condition, rtol=1e-12, what='weighted condition')


# ------------------------------------------------------------------------------------------
# theta <-> parameters

@pytest.mark.parametrize('case', sorted(rm.CASES))
def test_theta_round_trip(case):
    model = build_model(rm.CASES[case])
    ref = model.parameters['inertia.reference']
    back = build_model({**rm.CASES[case], **parameters_from_vector(parameter_vector(model),
                                                                   ref)})
    for name, value in model.parameters.items():
        if name.startswith('inertia.'):
            assert_close(np.atleast_1d(back.parameters[name]) if name != 'inertia.reference'
                         else 0.0, np.atleast_1d(value) if name != 'inertia.reference'
                         else 0.0, rtol=1e-15, atol=1e-15, what=name)
    assert back.parameters['inertia.reference'] == ref


def test_theta_refusals():
    with pytest.raises(ParameterError):
        parameters_from_vector(np.zeros(22))
    with pytest.raises(ParameterError):
        parameters_from_vector(np.full(23, np.nan))
    t = np.zeros(23)
    t[20] = 0.1  # a first moment without mass
    with pytest.raises(ParameterError) as err:
        parameters_from_vector(t)
    assert 'upper_platform_first_moment' in str(err.value)
    with pytest.raises(ParameterError):
        parameters_from_vector(np.zeros(23), 'centre')


def test_a_bad_sample_is_refused_like_the_dynamics():
    model = build_model()
    state = rich_motion(model.h, n=10)
    pos = state.position.copy()
    pos[7, 2] = 5.0  # far outside the stroke
    from hybrid_robot_dynamics import PlatformState, WorkspaceError
    bad = PlatformState(pos, *(getattr(state, f) for f in state.FIELDS[1:]))
    with pytest.raises(WorkspaceError) as e1:
        inverse_dynamics(model, bad)
    with pytest.raises(WorkspaceError) as e2:
        inverse_dynamics_regressor(model, bad)
    assert str(e1.value) == str(e2.value) and e2.value.sample == 7


def test_written_combinations():
    assert reg._written('a', [(1 / 3, 'b'), (1 / 3, 'c')]) == 'a + (b + c)/3'
    assert reg._written('a', [(-1.0, 'b')]) == 'a - b'
    assert reg._written('a', [(0.123456789, 'b'), (0.0, 'c')]) == 'a + 0.123457 b'
    assert reg._written('a', [(2.0, 'b'), (1.0, 'c'), (1.0, 'd')]) == 'a + 2 b + c + d'


@SEEDED
@given(models())
def test_pseudo_inertias_of_valid_models_are_positive_semidefinite(over):
    model = build_model(over)
    P = pseudo_inertias(parameter_vector(model), over['inertia.reference'], model.l2,
                        model.l3)
    for name, m in P.items():
        w = np.linalg.eigvalsh(m)
        assert w[0] >= -1e-12 * max(1.0, w[-1]), (name, w)


def test_pseudo_inertia_of_point_masses():
    """P = sum m_k [p_k; 1][p_k; 1]^T for a body of point masses (the definition)."""
    masses = np.array([0.5, 1.5, 2.0])
    pts = np.array([[0.1, -0.05, 0.2], [-0.1, 0.02, 0.05], [0.03, 0.08, -0.1]])
    m = masses.sum()
    J = sum(mk * ((p @ p) * np.eye(3) - np.outer(p, p)) for mk, p in zip(masses, pts))
    model = build_model({'inertia.upper_platform_mass': m,
                         'inertia.upper_platform_com': (masses @ pts / m).tolist(),
                         'inertia.upper_platform_diagonal': np.diag(J).tolist(),
                         'inertia.upper_platform_products': [J[0, 1], J[0, 2], J[1, 2]]})
    P = pseudo_inertias(parameter_vector(model), 'joint', model.l2, model.l3)
    want = sum(mk * np.outer(np.append(p, 1.0), np.append(p, 1.0))
               for mk, p in zip(masses, pts))
    assert_close(P['upper_platform'], want, atol=1e-15, what='P of point masses')
    # a cylinder as a thin rod of mass m2 from S1 to l2 (com reading): Sigma_xx = m l2^2 / 3
    rod = build_model({'inertia.reference': 'com', 'inertia.cylinder_mass': 1.2,
                       'inertia.cylinder_diagonal': [0.0, 1.2 / 12, 1.2 / 12]})
    Pc = pseudo_inertias(parameter_vector(rod), 'com', 1.0, 0.6)['cylinder']
    assert_close(Pc, np.diag([1.2 / 3, 0.0, 0.0, 1.2]) + 0.6 * (np.eye(4)[3:].T @ np.eye(4)[:1]
                                                                + np.eye(4)[:1].T @ np.eye(4)[3:]),
                 atol=1e-15, what='P of a rod along u')
