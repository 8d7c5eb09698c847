"""Pure tests of the setpoint validator (:mod:`hybrid_robot_dynamics.codec.setpoint`) on
message objects, of the output checks (:mod:`hybrid_robot_dynamics.codec.encoder`) and of
:mod:`hybrid_robot_dynamics.ros.parameters` (no DDS, no node)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Transform, Twist
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from hybrid_robot_dynamics import (HybridRobotError, SingularConfigurationError, StateError,
                                   WorkspaceError, default_model,
                                   inverse_dynamics, inverse_dynamics_one, scenario_state)
from hybrid_robot_dynamics.params import (MODEL_PARAMETERS, NODE_PARAMETERS,
                                          PUBLISHER_PARAMETERS, SCENARIO_NAMES, coerce)
import msg_helpers as conv
from hybrid_robot_dynamics.ros import parameters as rp

MODEL = default_model()
H = MODEL.h
STATE = scenario_state('general', np.array([0.0, 0.7, 1.9]), H)
SAMPLE = tuple(tuple(getattr(STATE, f)[1].tolist()) for f in STATE.FIELDS)


def manual_message(sample=SAMPLE, swap=False):
    """A setpoint built field by field, independently of msg_helpers.setpoint_point."""
    G, vG, aG, q, w, e = sample
    lower, upper = Transform(), Transform()
    lower.translation.x, lower.translation.y, lower.translation.z = G
    lower.rotation.w = 1.0
    upper.translation.x, upper.translation.y, upper.translation.z = G[0], G[1], G[2] + H
    upper.rotation.x, upper.rotation.y, upper.rotation.z, upper.rotation.w = q
    tl, tu, al, au = Twist(), Twist(), Twist(), Twist()
    tl.linear.x, tl.linear.y, tl.linear.z = vG
    tu.linear.x, tu.linear.y, tu.linear.z = vG
    tu.angular.x, tu.angular.y, tu.angular.z = w
    al.linear.x, al.linear.y, al.linear.z = aG
    au.linear.x, au.linear.y, au.linear.z = aG
    au.angular.x, au.angular.y, au.angular.z = e
    p = MultiDOFJointTrajectoryPoint(transforms=[lower, upper], velocities=[tl, tu],
                                     accelerations=[al, au])
    names = ['lower_platform', 'upper_platform']
    if swap:
        names.reverse()
        for arr in (p.transforms, p.velocities, p.accelerations):
            arr.reverse()
    msg = MultiDOFJointTrajectory(joint_names=names, points=[p])
    msg.header.frame_id = 'base_link'
    return msg


@pytest.mark.parametrize('swap', [False, True])
def test_manual_message_gives_the_sample(swap):
    sample, mode, lo, up = conv.setpoint_sample(manual_message(swap=swap), 'base_link', H)
    assert sample == SAMPLE
    assert mode == 'dynamic'
    assert (lo, up) == ((1, 0) if swap else (0, 1))


def test_setpoint_point_round_trip():
    msg = conv.setpoint_message([conv.setpoint_point(*SAMPLE, H)], 'base_link')
    sample, _, _, _ = conv.setpoint_sample(msg, 'base_link', H)
    assert sample == SAMPLE


@pytest.mark.parametrize('strip, mode', [(('velocities', 'accelerations'), 'quasi_static'),
                                         (('velocities',), 'no_velocities'),
                                         (('accelerations',), 'no_accelerations')])
def test_empty_twists_mean_zero(strip, mode):
    msg = manual_message()
    for name in strip:
        setattr(msg.points[0], name, [])
    sample, got, _, _ = conv.setpoint_sample(msg, 'base_link', H)
    assert got == mode
    z = (0.0, 0.0, 0.0)
    if 'velocities' in strip:
        assert sample[1] == z and sample[4] == z
    if 'accelerations' in strip:
        assert sample[2] == z and sample[5] == z


@pytest.mark.parametrize('names, words', [
    (['lower_platform'], 'missing joint'),
    (['lower_platform', 'upper_platform', 'x'], 'unknown joint'),
    (['upper_platform', 'upper_platform'], 'listed twice'),
    ([], 'missing joint'),
])
def test_joint_names_errors(names, words):
    with pytest.raises(StateError) as info:
        conv.joint_indices(names)
    assert info.value.field == 'joint_names' and words in info.value.reason


@pytest.mark.parametrize('path, value, field', [
    (lambda p: p.transforms[0].translation, ('x', math.nan),
     'points[0].transforms[0].translation'),
    (lambda p: p.accelerations[1].angular, ('y', -math.inf),
     'points[0].accelerations[1].angular'),
    (lambda p: p.transforms[1].rotation, ('w', 2.0), 'points[0].transforms[1].rotation'),
    (lambda p: p.transforms[0].rotation, ('z', 0.01), 'points[0].transforms[0].rotation'),
    (lambda p: p.transforms[1].translation, ('z', 2.0), 'points[0].transforms[1].translation'),
    (lambda p: p.velocities[1].linear, ('x', 9.0), 'points[0].velocities[1].linear'),
    (lambda p: p.accelerations[1].linear, ('x', 9.0), 'points[0].accelerations[1].linear'),
    (lambda p: p.velocities[0].angular, ('x', 1e-5), 'points[0].velocities[0].angular'),
    (lambda p: p.accelerations[0].angular, ('z', 1e-5), 'points[0].accelerations[0].angular'),
])
def test_bad_values_name_their_field(path, value, field):
    msg = manual_message()
    setattr(path(msg.points[0]), *value)
    with pytest.raises(StateError) as info:
        conv.setpoint_sample(msg, 'base_link', H)
    assert info.value.field == field, info.value


def test_tolerances_are_inclusive_of_round_off():
    msg = manual_message()
    msg.points[0].transforms[1].translation.z += 5e-7
    msg.points[0].velocities[0].angular.z = 5e-7
    conv.setpoint_sample(msg, 'base_link', H)


def test_frame_and_points():
    msg = manual_message()
    with pytest.raises(StateError, match='header.frame_id'):
        conv.setpoint_sample(msg, 'odom', H)
    msg.points = []
    with pytest.raises(StateError) as info:
        conv.setpoint_sample(msg, 'base_link', H)
    assert info.value.field == 'points'


def test_overflowing_sum_is_not_a_false_nonfinite():
    """The fast finiteness check sums the values; 1e308 + 1e308 overflows but is finite."""
    msg = manual_message()
    msg.points[0].velocities[1].angular.x = 1e308
    msg.points[0].accelerations[1].angular.x = 1e308
    sample, _, _, _ = conv.setpoint_sample(msg, 'base_link', H)
    assert sample[4][0] == 1e308


def test_state_of_several_points():
    points = conv.state_points(STATE, H, times=[0.0, 0.5, 1.25])
    msg = conv.setpoint_message(points, 'base_link')
    state, mode, _, _ = conv.setpoint_state(msg, 'base_link', H)
    for f in STATE.FIELDS:
        np.testing.assert_array_equal(getattr(state, f), getattr(STATE, f))
    assert points[2].time_from_start == Duration(sec=1, nanosec=250_000_000)


@pytest.mark.parametrize('err, field', [
    (WorkspaceError('position', 0.1, 'out', sample=0, leg='A'),
     'points[0].transforms[1].translation'),
    (SingularConfigurationError('quaternion', 0.0, 'singular', sample=2, leg='DEF'),
     'points[2].transforms[0].rotation'),
    (StateError('angular_acceleration', [1], 'x', sample=1), 'points[1].accelerations[0].angular'),
])
def test_library_errors_map_to_message_paths(err, field):
    new = conv.message_error(err, lo=1, up=0)
    assert type(new) is type(err)
    assert new.field == field and new.leg == err.leg and new.reason == err.reason


def test_output_checks():
    conv.check_six_finite((1.0,) * 6, 'x')
    for bad in ((1.0,) * 5, (1.0,) * 7, (1.0,) * 5 + (math.nan,)):
        with pytest.raises(conv.OutputError):
            conv.check_six_finite(bad, 'x')


@pytest.mark.parametrize('spec', MODEL_PARAMETERS + NODE_PARAMETERS + PUBLISHER_PARAMETERS[:-1],
                         ids=lambda s: s.name)
def test_descriptors(spec):
    d = rp.descriptor(spec)
    assert d.name == spec.name and d.read_only == spec.read_only
    assert d.type == {'double': ParameterType.PARAMETER_DOUBLE,
                      'double_array': ParameterType.PARAMETER_DOUBLE_ARRAY,
                      'string': ParameterType.PARAMETER_STRING,
                      'integer': ParameterType.PARAMETER_INTEGER,
                      'bool': ParameterType.PARAMETER_BOOL}[spec.type]
    assert spec.description in d.description
    if spec.unit:
        assert f'[{spec.unit}]' in d.description
    if spec.type == 'double' and spec.low is not None:
        assert d.floating_point_range[0].from_value == spec.low
    if spec.type == 'integer' and spec.low is not None:
        assert d.integer_range[0].from_value == spec.low
        assert d.integer_range[0].to_value == spec.high


def test_integers_to_doubles():
    specs = {s.name: s for s in MODEL_PARAMETERS + NODE_PARAMETERS}
    given = [Parameter('inertia.cylinder_mass', Parameter.Type.INTEGER, 2),
             Parameter('gravity', Parameter.Type.INTEGER_ARRAY, [0, 0, -10]),
             Parameter('inertia.piston_mass', Parameter.Type.STRING, '2'),
             Parameter('inertia.lower_platform_mass', Parameter.Type.BOOL, True),
             Parameter('use_sim_time', Parameter.Type.BOOL, False)]
    out = rp.integers_to_doubles(specs, given)
    assert out[0].type_ == Parameter.Type.DOUBLE and out[0].value == 2.0
    assert out[1].type_ == Parameter.Type.DOUBLE_ARRAY and list(out[1].value) == [0.0, 0.0,
                                                                                  -10.0]
    assert out[2:] == given[2:]


def test_limit_errors_and_clamped_results():
    from hybrid_robot_dynamics.limits import check_limits_one, clamp_forces
    res = inverse_dynamics_one(MODEL, *SAMPLE)
    model = MODEL.with_overrides({'limits.max_force': [50.0]})
    v = check_limits_one(model, res)
    err = conv.LimitError(v, sample=2)
    assert (err.field, err.leg, err.value, err.reason, err.sample) == (
        'limits.max_force', v.leg, v.value, v.describe(), 2)
    c = conv.clamped_result(res, clamp_forces(model, res.force))
    assert max(abs(f) for f in c.force) == 50.0
    assert all(type(f) is float for f in c.force)
    assert c.power == tuple(f * vel for f, vel in zip(c.force, res.velocity))
    assert c.displacement == res.displacement and c.lock_torque == res.lock_torque
    batch = inverse_dynamics(MODEL, STATE)
    cb = conv.clamped_batch(batch, clamp_forces(model, batch.force))
    assert np.abs(cb.force).max() == 50.0
    assert np.array_equal(cb.power, cb.force * batch.velocity)
    with pytest.raises(conv.OutputError, match='lock_torque'):
        conv.check_result(res._replace(lock_torque=math.nan))


def test_publisher_table():
    from hybrid_robot_dynamics.trajectories import SCENARIOS
    assert tuple(SCENARIOS) == SCENARIO_NAMES
    table = {p.name: p for p in PUBLISHER_PARAMETERS}
    assert coerce('loop', True, table) is True
    assert coerce('wait_for_subscribers', 3, table) == 3
    assert coerce('rate_hz', 100, table) == 100.0
    for name, bad in (('loop', 1), ('wait_for_subscribers', -1), ('wait_for_subscribers', 1.5),
                      ('rate_hz', 0.0), ('rate_hz', 1e5), ('scenario', 'circle')):
        with pytest.raises(HybridRobotError) as info:
            coerce(name, bad, table)
        assert info.value.field == name
    assert coerce('max_points', 7) == 7
    for bad in (0, True, 2.0):
        with pytest.raises(HybridRobotError):
            coerce('max_points', bad)
