"""Bad parameters and bad states: every one is refused with an error that names it.

Parameters: ParameterError naming the parameter and the value; an int for a double is the
equal double (dict, params YAML file, ``NAME:=VALUE`` override); a failed change applies
nothing. States: StateError / WorkspaceError naming the field, the sample index and, for
workspace errors, the leg, on both the batch and the single-sample path.
"""

import dataclasses
import math
import pathlib

import numpy as np
import pytest
import yaml

import reference_model as rm
from helpers import assert_close
from hybrid_robot_dynamics import (HybridRobotError, ParameterError, PlatformState, StateError,
                                   WorkspaceError, build_model, inverse_dynamics,
                                   inverse_dynamics_one, model_from_file)
from hybrid_robot_dynamics import params

REPO = pathlib.Path(__file__).resolve().parents[1]
NAN, INF = float('nan'), float('inf')


def _same(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


BAD_PARAMETERS = [
    ('inertia.cylinder_mass', -1.0, 'negative mass'),
    ('inertia.piston_mass', NAN, 'NaN mass'),
    ('geometry.cylinder_length', INF, 'infinite length'),
    ('geometry.module_height', 0.0, 'zero length'),
    ('geometry.platform_radius', -0.2, 'negative length'),
    ('inertia.cylinder_diagonal', [1.0, 0.1, 0.1], 'triangle inequality broken'),
    ('inertia.upper_platform_diagonal', [0.1, 0.1, 0.5], 'triangle inequality broken'),
    ('inertia.cylinder_mass', '2.0', 'string for a double'),
    ('inertia.cylinder_mass', True, 'bool for a double'),
    ('gravity', [0.0, -9.81], 'array too short'),
    ('inertia.cross_diagonal', [0.0, 0.0, 0.0, 0.0], 'array too long'),
    ('gravity', [0.0, 0.0, NAN], 'NaN element'),
    ('gravity', 9.81, 'scalar for an array'),
    ('inertia.reference', 'centre', 'unknown choice'),
    ('inertia.reference', 1, 'number for a string'),
    ('geometry.base_radiuss', 0.6, 'unknown name'),
]


@pytest.mark.parametrize('name, value, why', BAD_PARAMETERS,
                         ids=[f'{n}-{w}' for n, _, w in BAD_PARAMETERS])
def test_bad_parameter_is_refused_naming_parameter_and_value(name, value, why):
    with pytest.raises(ParameterError) as err:
        build_model({name: value})
    e = err.value
    assert isinstance(e, HybridRobotError) and isinstance(e, ValueError)
    # the parameter (or one element of it, e.g. gravity[2]) and the value as given
    assert e.field == name or e.field.startswith(name + '['), (why, e.field, str(e))
    assert name in str(e), (why, str(e))
    assert _same(e.value, value), (why, e.value, value)
    assert repr(value) in str(e), (why, str(e))


def test_negative_central_inertia_under_the_joint_reading():
    """J2 about S1 smaller than the parallel-axis term m (l2/2)^2: no valid central tensor."""
    with pytest.raises(ParameterError) as err:
        build_model({'inertia.cylinder_diagonal': [0.01, 0.2, 0.2]})
    assert err.value.field == 'inertia.cylinder_diagonal'
    # the same numbers read as central are fine
    build_model({'inertia.cylinder_diagonal': [0.01, 0.2, 0.2], 'inertia.reference': 'com'})


# a 2 kg cylinder needs a tensor about S1 of at least m (l2/2)^2 = 0.5 kg m^2 transversally
HEAVY_CYLINDER_DIAGONAL = [0.02, 0.6, 0.6]


def test_int_for_a_double_is_the_equal_double():
    assert params.coerce('inertia.cylinder_mass', 2) == 2.0
    assert type(params.coerce('inertia.cylinder_mass', 2)) is float
    m = build_model({'inertia.cylinder_mass': 2, 'gravity': [0, 0, -10],
                     'inertia.cylinder_diagonal': HEAVY_CYLINDER_DIAGONAL})
    assert m.m2 == 2.0 and type(m.m2) is float
    assert list(m.parameters['gravity']) == [0.0, 0.0, -10.0]
    assert all(type(v) is float for v in m.parameters['gravity'])


def test_int_for_a_double_in_a_params_file(tmp_path):
    path = tmp_path / 'robot.yaml'
    path.write_text('/**:\n  ros__parameters:\n    inertia:\n      cylinder_mass: 2\n'
                    '      cylinder_diagonal: [0.02, 0.6, 0.6]\n')
    p = params.load_params_file(str(path))
    assert p['inertia.cylinder_mass'] == 2.0 and type(p['inertia.cylinder_mass']) is float
    assert model_from_file(str(path)).m2 == 2.0


def test_bad_value_in_a_params_file_names_file_and_parameter(tmp_path):
    path = tmp_path / 'robot.yaml'
    path.write_text('/**:\n  ros__parameters:\n    inertia:\n      cylinder_mass: -3.0\n')
    with pytest.raises(ParameterError) as err:
        params.load_params_file(str(path))
    assert 'inertia.cylinder_mass' in str(err.value) and '-3.0' in str(err.value)


def test_int_for_a_double_as_an_override():
    name, value = params.parse_override('inertia.cylinder_mass:=2')
    assert (name, value) == ('inertia.cylinder_mass', 2)
    assert params.coerce(name, value) == 2.0
    assert build_model({name: value,
                        'inertia.cylinder_diagonal': HEAVY_CYLINDER_DIAGONAL}).m2 == 2.0
    name, value = params.parse_override('gravity:=[0, 0, -1.62]')
    assert build_model({name: value}).gravity == (0.0, 0.0, -1.62)


def test_a_failed_change_applies_nothing():
    m = build_model({'inertia.piston_mass': 1.5})
    before = {k: (list(v) if isinstance(v, list) else v) for k, v in m.parameters.items()}
    for bad in ({'inertia.cylinder_mass': 0.5, 'inertia.piston_mass': -1.0},
                {'inertia.cylinder_mass': 0.5, 'geometry.piston_length': 5.0},
                {'inertia.cylinder_mass': 0.5, 'inertia.cylinder_diagonal': [0.01, 0.1, 0.1]},
                {'inertia.cylinder_mass': 0.5, 'no.such.parameter': 1.0}):
        with pytest.raises(ParameterError):
            m.with_overrides(bad)
        assert dict(m.parameters) == before
        assert (m.m2, m.m3, m.l3) == (1.0, 1.5, 0.6)
    assert m.with_overrides({'inertia.cylinder_mass': 0.5}).m2 == 0.5
    assert m.m2 == 1.0


def test_model_is_frozen():
    """A model never changes (a change builds a new one). That includes its parameter
    mapping, which with_overrides builds on, and its arrays."""
    m = build_model()
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.m2 = 3.0
    with pytest.raises(ValueError):
        m.base_offsets[0, 0] = 1.0
    with pytest.raises(TypeError):
        m.parameters['inertia.cylinder_mass'] = 99.0
    assert m.with_overrides({}).m2 == 1.0


def test_params_file_keys_and_values_are_the_declared_defaults():
    doc = yaml.safe_load((REPO / 'config' / 'hybrid_robot.yaml').read_text())
    flat = {}

    def walk(node, prefix):
        for k, v in node.items():
            if isinstance(v, dict):
                walk(v, f'{prefix}{k}.')
            else:
                flat[prefix + k] = v
    walk(doc['/**']['ros__parameters'], '')
    declared = {p.name: p.default for p in params.MODEL_PARAMETERS}
    model_keys = {k for k in flat if k in declared}
    assert set(declared) == model_keys, (set(declared) ^ model_keys)
    assert set(flat) - set(declared) <= {p.name for p in params.NODE_PARAMETERS}
    for name, default in declared.items():
        assert flat[name] == default, (name, flat[name], default)
        assert type(flat[name]) is type(default), (name, flat[name], default)
    assert params.defaults() == declared


# ------------------------------------------------------------------------------------------
# states

FIELDS = ('position', 'velocity', 'acceleration', 'quaternion', 'angular_velocity',
          'angular_acceleration')


def _good(n=3):
    rng = np.random.default_rng(5)
    q = np.array([rm.matrix_to_quat(rm.orientation(a)) for a in rng.uniform(-0.2, 0.2, (n, 3))])
    return {'position': np.array([[0.01, -0.02, 0.8]] * n) + rng.uniform(-0.02, 0.02, (n, 3)),
            'velocity': rng.uniform(-0.1, 0.1, (n, 3)),
            'acceleration': rng.uniform(-1, 1, (n, 3)), 'quaternion': q,
            'angular_velocity': rng.uniform(-0.3, 0.3, (n, 3)),
            'angular_acceleration': rng.uniform(-1, 1, (n, 3))}


def _single(d, i=0):
    return [d[f][i].tolist() if isinstance(d[f], np.ndarray) and d[f].ndim == 2 else d[f]
            for f in FIELDS]


MODEL = build_model()


@pytest.mark.parametrize('bad', [NAN, INF, -INF], ids=['nan', 'inf', '-inf'])
@pytest.mark.parametrize('field', FIELDS)
def test_non_finite_state_names_field_and_sample(field, bad):
    d = _good()
    d[field] = d[field].copy()
    d[field][1, 1] = bad
    with pytest.raises(StateError) as err:
        inverse_dynamics(MODEL, PlatformState(**d))
    assert (err.value.field, err.value.sample) == (field, 1), str(err.value)
    assert field in str(err.value) and 'sample 1' in str(err.value)
    with pytest.raises(StateError) as err:
        inverse_dynamics_one(MODEL, *_single(d, 1))
    assert (err.value.field, err.value.sample) == (field, 0), str(err.value)
    assert field in str(err.value)


@pytest.mark.parametrize('field', FIELDS)
def test_wrong_shape_names_the_field(field):
    want = 4 if field == 'quaternion' else 3
    for shape in ((3, want - 1), (3, want + 1), (3,), (3, want, 1)):
        d = _good()
        d[field] = np.zeros(shape)
        with pytest.raises(StateError) as err:
            inverse_dynamics(MODEL, PlatformState(**d))
        assert err.value.field == field, (shape, str(err.value))
    for value in ([0.0] * (want - 1), [0.0] * (want + 1), 'abc', None, [[0.0] * want]):
        args = _single(_good())
        args[FIELDS.index(field)] = value
        with pytest.raises(StateError) as err:
            inverse_dynamics_one(MODEL, *args)
        assert err.value.field == field, (value, str(err.value))


@pytest.mark.parametrize('field', FIELDS[1:])
def test_mismatched_sample_counts(field):
    d = _good()
    d[field] = d[field][:2]
    with pytest.raises(StateError) as err:
        inverse_dynamics(MODEL, PlatformState(**d))
    assert err.value.field == field


def test_quaternion_norm_tolerance():
    d = _good()
    ref = inverse_dynamics(MODEL, PlatformState(**d))
    for scale, ok in ((1 + 1e-5, False), (1 - 1e-5, False), (1 + 1e-8, True), (1 - 1e-8, True)):
        bad = dict(d)
        bad['quaternion'] = d['quaternion'].copy()
        bad['quaternion'][2] *= scale
        if ok:
            res = inverse_dynamics(MODEL, PlatformState(**bad))
            assert_close(res.force, ref.force, rtol=1e-12, atol=1e-12, what='renormalised q')
            one = inverse_dynamics_one(MODEL, *_single(bad, 2))
            assert_close(one.force, ref.force[2], rtol=1e-12, atol=1e-12, what='single, q')
        else:
            with pytest.raises(StateError) as err:
                inverse_dynamics(MODEL, PlatformState(**bad))
            assert (err.value.field, err.value.sample) == ('quaternion', 2)
            with pytest.raises(StateError) as err:
                inverse_dynamics_one(MODEL, *_single(bad, 2))
            assert err.value.field == 'quaternion'


def _state_at(d, i, G=None, q=None):
    d = {k: v.copy() for k, v in d.items()}
    if G is not None:
        d['position'][i] = G
    if q is not None:
        d['quaternion'][i] = q
    return d


def _height_for(robot, xy, leg, lam):
    """zG at which lower leg `leg` has displacement lam (G at (xy, z))."""
    S1, S4 = rm.joint_points(robot, np.array([xy[0], xy[1], 0.0, 0.0, 0.0, 0.0]))
    d2 = ((S4[leg, :2] - S1[leg, :2]) ** 2).sum()
    return math.sqrt((rm.home_length(robot) + lam) ** 2 - d2)


def _expect_workspace_error(model, d, sample, leg, words):
    with pytest.raises(WorkspaceError) as err:
        inverse_dynamics(model, PlatformState(**d))
    e = err.value
    assert (e.sample, e.leg) == (sample, leg), str(e)
    assert f'sample {sample}' in str(e) and f'leg {leg}' in str(e) and words in str(e), str(e)
    with pytest.raises(WorkspaceError) as err:
        inverse_dynamics_one(model, *_single(d, sample))
    assert (err.value.sample, err.value.leg) == (0, leg), str(err.value)


def test_piston_leaving_its_cylinder_names_the_leg():
    robot = rm.RefRobot()
    hi = robot.l2 - (rm.home_length(robot) - robot.l3)
    # move G away from leg B's base joint and raise it until only B is over-extended
    xy = -0.05 * np.array([math.cos(2 * math.pi / 3), math.sin(2 * math.pi / 3)])
    z = _height_for(robot, xy, 1, hi + 1e-4)
    lam = rm.displacements(robot, [xy[0], xy[1], z, 0, 0, 0])
    assert lam[1] > hi and (lam[[0, 2, 3, 4, 5]] < hi).all()  # precondition
    d = _state_at(_good(), 2, G=[xy[0], xy[1], z], q=[0, 0, 0, 1])
    _expect_workspace_error(MODEL, d, 2, 'B', 'piston leaves its cylinder')
    # and retracted past the cylinder's S1 end
    lo = -(rm.home_length(robot) - robot.l3)
    z = _height_for(robot, -xy, 1, lo - 1e-4)
    lam = rm.displacements(robot, [-xy[0], -xy[1], z, 0, 0, 0])
    assert lam[1] < lo and (lam[[0, 2, 3, 4, 5]] > lo).all()
    d = _state_at(_good(), 0, G=[-xy[0], -xy[1], z], q=[0, 0, 0, 1])
    _expect_workspace_error(MODEL, d, 0, 'B', 'piston leaves its cylinder')


@pytest.mark.parametrize('leg', [3, 4, 5], ids=['D', 'E', 'F'])
def test_upper_piston_leaving_its_cylinder_names_the_leg(leg):
    """A short cylinder (l2 = 0.4 m, stroke up to ~0.088 m): tilt the platform about the
    horizontal axis that lifts this leg's platform joint until only this leg is over-extended."""
    model = build_model({'geometry.cylinder_length': 0.4})
    robot = rm.RefRobot(l2=0.4)
    hi = robot.l2 - (rm.home_length(robot) - robot.l3)
    az = rm.AZ[leg] + robot.nu
    axis = np.array([math.sin(az), -math.cos(az), 0.0])  # lifts the joint at azimuth az
    for a in np.linspace(0.0, 1.0, 1001):
        Q = rm.rotation_vector_matrix(a * axis)
        lam = rm.displacements_GQ(robot, [0, 0, 0.8], Q)
        if (lam > hi).any():
            break
    assert int(np.argmax(lam)) == leg and (lam > hi).sum() == 1, lam  # precondition
    d = _state_at(_good(), 1, G=[0, 0, 0.8], q=rm.matrix_to_quat(Q))
    _expect_workspace_error(model, d, 1, 'ABCDEF'[leg], 'piston leaves its cylinder')


@pytest.mark.parametrize('offset', [0.0, 1e-9], ids=['exactly', 'nearly'])
def test_vertical_leg_is_refused_naming_the_leg(offset):
    """Leg A's platform joint straight above its base joint: n = z x u / |z x u| undefined."""
    m = MODEL
    Gxy = m.base_offsets[0, :2] - m.platform_offsets[0, :2] + [offset, 0.0]
    d = _state_at(_good(), 1, G=[Gxy[0], Gxy[1], 0.8], q=[0, 0, 0, 1])
    _expect_workspace_error(m, d, 1, 'A', 'vertical')


def test_collapsed_leg_is_refused_naming_the_leg():
    """Leg A's platform joint on its base joint (zero length): far outside the stroke."""
    m = MODEL
    Gxy = m.base_offsets[0, :2] - m.platform_offsets[0, :2]
    d = _state_at(_good(), 0, G=[Gxy[0], Gxy[1], 0.0], q=[0, 0, 0, 1])
    _expect_workspace_error(m, d, 0, 'A', 'piston leaves its cylinder')


# ------------------------------------------------------------------------------------------
# per-sample statuses of the batch

def _yaw_q(theta):
    return [0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2)]


def _bad_samples(model):
    """(what, {field: value}) for a sample of every kind of failure; the rest of the sample
    is a good one."""
    a = model.base_offsets[0, :2] - model.platform_offsets[0, :2]
    robot = rm.RefRobot()
    hi = robot.l2 - (rm.home_length(robot) - robot.l3)
    xy = -0.05 * np.array([math.cos(2 * math.pi / 3), math.sin(2 * math.pi / 3)])
    z = _height_for(robot, xy, 1, hi + 1e-4)
    cases = [(f'{f} {v}', {f: 'nan' if v == NAN else v}) for f, v in
             (('position', NAN), ('velocity', INF), ('acceleration', -INF),
              ('quaternion', NAN), ('angular_velocity', NAN), ('angular_acceleration', INF))]
    return cases + [
        ('two fields, the first wins', {'acceleration': 'nan', 'angular_velocity': 'nan'}),
        ('quaternion norm', {'quaternion': [0.0, 0.0, 0.0, 1.0 + 1e-5]}),
        ('zero quaternion', {'quaternion': [0.0, 0.0, 0.0, 0.0]}),
        ('stroke, leg B', {'position': [xy[0], xy[1], z], 'quaternion': [0, 0, 0, 1]}),
        ('collapsed leg A', {'position': [a[0], a[1], 0.0], 'quaternion': [0, 0, 0, 1]}),
        ('vertical leg A', {'position': [a[0], a[1], 0.8], 'quaternion': [0, 0, 0, 1]}),
        ('singular D-F', {'position': [0.0, 0.0, model.h], 'quaternion': _yaw_q(-model.nu)}),
        ('overflow', {'angular_velocity': [1e200, 0.0, 0.0]}),
        ('huge but finite', {'position': [1e308, 1e308, 0.8]}),
    ]


def _plant(d, i, values):
    d = {k: v.copy() for k, v in d.items()}
    for f, v in values.items():
        if v == 'nan':
            d[f][i, 1] = NAN
        else:
            d[f][i] = v
    return d


def test_batch_statuses_are_the_single_path_errors():
    """Every kind of bad sample in one batch: each gets a status whose error is the one the
    one-sample path raises for it (class, field, value, reason, leg, message; the sample index
    is the batch's), the good samples' outputs are those of a batch without the bad ones, and
    inverse_dynamics raises the first bad sample's error."""
    from hybrid_robot_dynamics.dynamics import (STATUS_NAMES, DynamicsStatus,
                                                inverse_dynamics_status)
    cases = _bad_samples(MODEL)
    bad_at = {what: 1 + 2 * c for c, (what, _) in enumerate(cases)}  # good ones between
    rows = sorted(bad_at.values())
    d = _good(2 * len(cases) + 2)
    for what, values in cases:
        d = _plant(d, bad_at[what], values)
    n = len(d['position'])
    res, status = inverse_dynamics_status(MODEL, PlatformState(**d))
    assert isinstance(status, DynamicsStatus)
    assert status.code.shape == (n,) and status.ok.shape == (n,)
    assert sorted(np.flatnonzero(~status.ok).tolist()) == rows
    for what, i in bad_at.items():
        with pytest.raises(HybridRobotError) as err:
            inverse_dynamics_one(MODEL, *_single(d, i))
        one = err.value
        got = status.error(i)
        assert type(got) is type(one), (what, got, one)
        assert (got.field, got.reason, got.leg, got.sample) == (one.field, one.reason,
                                                                one.leg, i), (what, got, one)
        assert _same_value(got.value, one.value), (what, got.value, one.value)
        assert str(got) == str(one).replace('sample 0', f'sample {i}'), (what, got, one)
        assert STATUS_NAMES[status.code[i]] != 'ok'
        for out in (res.force[i], res.power[i], res.displacement[i], res.velocity[i]):
            assert np.isnan(out).all(), what
    # the kinds are the expected ones
    kind = {what: STATUS_NAMES[status.code[i]] for what, i in bad_at.items()}
    assert kind['two fields, the first wins'] == 'not_finite'
    assert status.error(bad_at['two fields, the first wins']).field == 'acceleration'
    assert kind['quaternion norm'] == kind['zero quaternion'] == 'not_unit_quaternion'
    assert kind['stroke, leg B'] == kind['collapsed leg A'] == kind['huge but finite'] == 'stroke'
    assert kind['vertical leg A'] == 'vertical' and kind['singular D-F'] == 'singular'
    assert kind['overflow'] == 'overflow'
    assert [e for _, e in status.errors()][0].sample == rows[0]
    # the good samples: exactly what a batch of them alone gives
    good = np.flatnonzero(status.ok)
    alone = inverse_dynamics(MODEL, PlatformState(**{f: v[good] for f, v in d.items()}))
    for f in ('displacement', 'velocity', 'force', 'power', 'min_singular_value', 'condition',
              'lock_torque'):
        assert np.array_equal(getattr(res, f)[good], getattr(alone, f)), f
    # the raising batch path: the first bad sample's error
    with pytest.raises(HybridRobotError) as err:
        inverse_dynamics(MODEL, PlatformState(**d))
    assert str(err.value) == str(status.error(rows[0]))


def _same_value(a, b):
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return _same(a, b)


def test_statuses_across_chunks():
    """A bad sample in every chunk of a long batch: each is found, with its own index."""
    from hybrid_robot_dynamics.dynamics import BATCH_CHUNK, inverse_dynamics_status
    n = 2 * BATCH_CHUNK + 5
    d = _good(n)
    bad = [3, BATCH_CHUNK - 1, BATCH_CHUNK, 2 * BATCH_CHUNK + 4]
    for i in bad:
        d['velocity'][i, 2] = NAN
    res, status = inverse_dynamics_status(MODEL, PlatformState(**d))
    assert np.flatnonzero(~status.ok).tolist() == bad
    assert [status.error(i).sample for i in bad] == bad
    assert all(status.error(i).field == 'velocity' for i in bad)
    assert status.error(0) is None and np.isfinite(res.force[~np.isin(np.arange(n), bad)]).all()


# ------------------------------------------------------------------------------------------
# hostile values in messages

class _Counted:
    """An element that counts how often it is rendered."""

    calls = 0

    def __repr__(self):
        _Counted.calls += 1
        return 'x'


def test_a_huge_nested_value_is_quoted_at_a_bounded_cost():
    """The message quotes the value up to about 200 characters and renders only what it
    quotes: a list of a million elements renders a few, a list nested deeper than the
    recursion limit does not recurse, and the whole stays one short line."""
    _Counted.calls = 0
    wide = [_Counted() for _ in range(1_000_000)]
    deep = []
    inner = deep
    for _ in range(100_000):
        inner.append([])
        inner = inner[0]
    shared = [1.5]
    for _ in range(64):         # 2^64 leaves if rendered whole
        shared = [shared, shared]
    for value in (wide, deep, shared, {'k' * 10**6: wide}, 'v' * 10**7, b'b' * 10**7,
                  10 ** 5000):
        err = ParameterError('gravity', value, 'expected 3 values')
        text = str(err)
        assert text.startswith('gravity: expected 3 values (value: '), text[:300]
        assert len(text) <= 300 and '\n' not in text, text[:400]
        assert err.value is value
    assert _Counted.calls < 100, _Counted.calls
    with pytest.raises(ParameterError) as info:
        params.coerce('gravity', wide)
    assert 'expected 3 values, got 1000000' in str(info.value) and len(str(info.value)) < 400
    # a long field name is cut as well
    assert len(str(ParameterError('n' * 10**6, 1.0, 'unknown parameter'))) < 300


def test_a_billion_laughs_params_file_is_refused(tmp_path):
    import test_cli
    path = tmp_path / 'laughs.yaml'
    path.write_text(test_cli.BILLION_LAUGHS)
    with pytest.raises(ParameterError) as info:
        params.load_params_file(str(path))
    assert str(path) in str(info.value) and 'anchor' in str(info.value)
    with pytest.raises(ParameterError) as info:
        params.parse_override('gravity:=[*g, 0.0, -9.81]')
    assert info.value.field == 'gravity' and 'alias' in str(info.value)


def test_nothing_is_patched_onto_a_model():
    """Every derived constant exists when the model is built: computing with a model adds
    nothing to it (its attributes are its dataclass fields, before and after)."""
    from hybrid_robot_dynamics import limits
    for overrides in ({}, {'geometry.lower_first_axis': 'tangential',
                           'limits.max_force': [100.0]}):
        model = build_model(overrides)
        fields = {f.name for f in dataclasses.fields(model)}
        assert set(vars(model)) == fields
        d = _good()
        res = inverse_dynamics(model, PlatformState(**d))
        one = inverse_dynamics_one(model, *_single(d))
        limits.check_limits(model, res)
        limits.check_limits_one(model, one)
        assert set(vars(model)) == fields
