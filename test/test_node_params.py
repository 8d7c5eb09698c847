"""``ros2 param``-style list / get / describe / dump / set on the running node through rclpy's
AsyncParameterClient (the node's parameter services), and the effect on the next output."""

from __future__ import annotations

import math

import pytest
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter, parameter_value_to_python

import ros_helpers as rh
from hybrid_robot_dynamics import build_model, inverse_dynamics_one
from hybrid_robot_dynamics.params import (MODEL_PARAMETER_NAMES, MODEL_PARAMETERS,
                                          NODE_PARAMETERS, flatten_params_yaml)
from ros_helpers import MODEL, SAMPLES, close

K = 4  # the sample used for force checks


@pytest.fixture(scope='module')
def link():
    with rh.running_node('test_node_params') as link:
        rh.attach_parameter_client(link)
        yield link


@pytest.fixture(autouse=True)
def restore(link):
    """Every test starts and ends with the declared defaults (the params file's values)."""
    yield
    rh.restore_defaults(link)


def forces(link):
    return link.exchange(link.good(K))[0].data


def get(link, names):
    res = link.side.call(link.client.get_parameters(names), what='get_parameters')
    return {n: parameter_value_to_python(v) for n, v in zip(names, res.values)}, res.values


def set_one(link, name, value, ptype=None):
    p = Parameter(name, ptype, value) if ptype else Parameter(name, value=value)
    res = link.side.call(link.client.set_parameters([p]), what=f'set {name}')
    return res.results[0]


def test_list_has_every_declared_parameter(link):
    res = link.side.call(link.client.list_parameters(), what='list_parameters')
    names = set(res.result.names)
    missing = {p.name for p in MODEL_PARAMETERS + NODE_PARAMETERS} - names
    assert not missing, f'not declared on the node: {sorted(missing)}'


def test_get_equals_params_file(link):
    with open(rh.params_file(), encoding='utf-8') as fh:
        flat = flatten_params_yaml(yaml.safe_load(fh))
    values, raw = get(link, sorted(flat))
    for (name, want), v in zip(sorted(flat.items()), raw):
        got = values[name]
        if isinstance(want, list):
            assert list(got) == pytest.approx(want, abs=0), name
            assert v.type == ParameterType.PARAMETER_DOUBLE_ARRAY, name
        else:
            assert got == want, name


def test_describe(link):
    names = ['inertia.cylinder_mass', 'geometry.joint_offset_angle', 'base_frame', 'gravity',
             'inertia.reference', 'on_timeout', 'input_timeout_s']
    res = link.side.call(link.client.describe_parameters(names), what='describe_parameters')
    d = {x.name: x for x in res.descriptors}
    m = d['inertia.cylinder_mass']
    assert m.type == ParameterType.PARAMETER_DOUBLE
    assert '[kg]' in m.description and 'cylinder' in m.description
    assert m.floating_point_range[0].from_value == 0.0
    assert not m.read_only
    nu = d['geometry.joint_offset_angle'].floating_point_range[0]
    assert nu.to_value == pytest.approx(math.pi)
    assert d['base_frame'].read_only
    assert d['gravity'].type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert "'joint'" in d['inertia.reference'].additional_constraints
    assert 'hold_static' in d['on_timeout'].additional_constraints
    assert '[s]' in d['input_timeout_s'].description


def test_dump_round_trips(link):
    """``ros2 param dump``: list + get, written as a params file, reads back as the model."""
    res = link.side.call(link.client.list_parameters(), what='list_parameters')
    names = [n for n in res.result.names if n != 'use_sim_time']
    values, _ = get(link, names)
    nested: dict = {}
    for name, value in values.items():
        *path, leaf = name.split('.')
        d = nested
        for part in path:
            d = d.setdefault(part, {})
        d[leaf] = list(value) if not isinstance(value, (str, float, int, bool)) else value
    doc = {'/inverse_dynamics': {'ros__parameters': nested}}
    flat = flatten_params_yaml(yaml.safe_load(yaml.safe_dump(doc)))
    model = build_model({n: flat[n] for n in MODEL_PARAMETER_NAMES})
    assert model.parameters == MODEL.parameters


def test_live_inertia_reference_changes_forces(link):
    before = forces(link)
    close(before, inverse_dynamics_one(MODEL, *SAMPLES[K]).force, what='default forces')
    r = set_one(link, 'inertia.reference', 'com')
    assert r.successful, r.reason
    com = MODEL.with_overrides({'inertia.reference': 'com'})
    link.model = com
    after = forces(link)
    close(after, inverse_dynamics_one(com, *SAMPLES[K]).force, what='forces with com')
    assert max(abs(a - b) for a, b in zip(after, before)) > 1e-3, \
        'inertia.reference = com did not visibly change the forces'


@pytest.mark.parametrize('name, value, ptype, words', [
    ('inertia.cylinder_mass', -1.0, None, ['inertia.cylinder_mass', '-1']),
    ('inertia.cylinder_mass', 2.0, None, ['inertia.cylinder_diagonal', 'negative']),
    ('inertia.cylinder_mass', 'heavy', None, ['type']),
    ('inertia.cylinder_mass', True, None, ['type']),
    ('inertia.reference', 'centre', None, ['inertia.reference', 'centre']),
    ('gravity', [0.0, -9.81], None, ['gravity', '3 values']),
    ('geometry.joint_offset_angle', 4.0, None, ['out of range']),
    ('geometry.piston_length', 1.5, None, ['geometry.piston_length', '1.5']),
    ('base_frame', 'world', None, ['read-only']),
    ('on_timeout', 'panic', None, ['on_timeout', 'panic']),
    ('input_timeout_s', 0.0, None, ['input_timeout_s']),
])
def test_refused_set_leaves_model(link, name, value, ptype, words):
    before_values, _ = get(link, [name])
    r = set_one(link, name, value, ptype)
    assert not r.successful, f'{name} = {value!r} was accepted'
    for w in words:
        assert w in r.reason, f'reason {r.reason!r} lacks {w!r}'
    after_values, _ = get(link, [name])
    assert after_values == before_values
    close(forces(link), inverse_dynamics_one(MODEL, *SAMPLES[K]).force,
          what=f'forces after refused {name}')


def test_integer_for_double_is_taken_as_double(link):
    r = set_one(link, 'inertia.lower_platform_mass', 7, Parameter.Type.INTEGER)
    assert r.successful, r.reason
    values, raw = get(link, ['inertia.lower_platform_mass'])
    assert raw[0].type == ParameterType.PARAMETER_DOUBLE
    assert values['inertia.lower_platform_mass'] == 7.0
    r = set_one(link, 'gravity', [0, 0, -10], Parameter.Type.INTEGER_ARRAY)
    assert r.successful, r.reason
    values, raw = get(link, ['gravity'])
    assert raw[0].type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert list(values['gravity']) == [0.0, 0.0, -10.0]
    model = MODEL.with_overrides({'inertia.lower_platform_mass': 7.0,
                                  'gravity': [0.0, 0.0, -10.0]})
    link.model = model
    close(forces(link), inverse_dynamics_one(model, *SAMPLES[K]).force,
          what='forces with integer-set parameters')


def test_atomic_set_validates_the_whole_model(link):
    # m2 = 2.0 alone is invalid with the default J2 about the joint; with a larger J2 it is fine
    pair = [Parameter('inertia.cylinder_mass', value=2.0),
            Parameter('inertia.cylinder_diagonal', value=[0.01, 0.6, 0.6])]
    assert not set_one(link, 'inertia.cylinder_mass', 2.0).successful
    res = link.side.call(link.client.set_parameters_atomically(pair), what='atomic set')
    assert res.result.successful, res.result.reason
    model = MODEL.with_overrides({'inertia.cylinder_mass': 2.0,
                                  'inertia.cylinder_diagonal': [0.01, 0.6, 0.6]})
    link.model = model
    close(forces(link), inverse_dynamics_one(model, *SAMPLES[K]).force, what='atomic pair')


def test_atomic_set_with_one_bad_value_applies_nothing(link):
    names = ['inertia.piston_mass', 'inertia.upper_platform_mass']
    before, _ = get(link, names)
    res = link.side.call(link.client.set_parameters_atomically(
        [Parameter(names[0], value=0.5), Parameter(names[1], value=-5.0)]), what='atomic set')
    assert not res.result.successful
    assert 'inertia.upper_platform_mass' in res.result.reason
    after, _ = get(link, names)
    assert after == before
    close(forces(link), inverse_dynamics_one(MODEL, *SAMPLES[K]).force,
          what='forces after refused atomic set')
