"""The installed ``inverse_dynamics_node`` over real DDS: outputs equal the library's, stamps
carried, every bad input rejected (no output, a diagnostic naming the field) with the node
still serving the next good setpoint.

Absence of output is checked without sleeps: a bad setpoint is followed by a good one, and the
first output that arrives afterwards must be the good one's (one publisher, one reliable
subscription, the node processes and publishes in order).
"""

from __future__ import annotations

import copy
import math

import pytest

import ros_helpers as rh
from hybrid_robot_dynamics import inverse_dynamics, inverse_dynamics_one, scenario_state
import msg_helpers as conv
from ros_helpers import MODEL, SAMPLES, TIMES, WAIT_S, close, diag_value


@pytest.fixture(scope='module')
def link():
    with rh.running_node('test_node_io') as link:
        yield link


@pytest.mark.parametrize('k', [0, 3, 7, len(TIMES) - 1])
def test_outputs_equal_library(link, k):
    expected = inverse_dynamics_one(MODEL, *SAMPLES[k])
    msg = link.good(k)
    forces, powers, states = link.exchange(msg)
    close(forces.data, expected.force, what='actuator_forces')
    close(powers.data, expected.power, what='actuator_powers')
    assert list(states.name) == [f'actuator_{c}' for c in 'ABCDEF']
    close(states.position, expected.displacement, what='actuator_states.position')
    close(states.velocity, expected.velocity, what='actuator_states.velocity')
    close(states.effort, expected.force, what='actuator_states.effort')
    assert states.header.stamp == msg.header.stamp
    assert states.header.frame_id == 'base_link'
    assert len(forces.data) == 6 and all(math.isfinite(x) for x in forces.data)


def test_joint_order_does_not_matter(link):
    forces, _, _ = link.exchange(link.good(4, swap=True))
    close(forces.data, inverse_dynamics_one(MODEL, *SAMPLES[4]).force, what='swapped joints')


def test_quasi_static_when_no_velocities(link):
    G, _, _, q, _, _ = SAMPLES[6]
    z = (0.0, 0.0, 0.0)
    d0 = link.side.count('/diagnostics')
    forces, powers, _ = link.exchange(link.good(6, dynamic=False))
    close(forces.data, inverse_dynamics_one(MODEL, G, z, z, q, z, z).force,
          what='quasi-static forces')
    close(powers.data, [0.0] * 6, what='quasi-static powers')
    diag = link.side.wait_message('/diagnostics',
                                  lambda m: diag_value(m, 'mode') == 'quasi_static', d0,
                                  5.0, 'diagnostics reporting mode quasi_static')
    assert diag_value(diag, 'mode') == 'quasi_static'
    link.exchange(link.good(6))  # back to dynamic


def test_trajectory_batch(link):
    idx = [1, 2, 3, 4]
    sub = scenario_state('general', TIMES[idx], MODEL.h)
    points = conv.state_points(sub, MODEL.h, times=TIMES[idx] - TIMES[idx[0]])
    msg = conv.setpoint_message(points, 'base_link', link.stamp())
    t0 = link.side.count('actuator_trajectory')
    forces, _, states = link.exchange(msg)
    close(forces.data, inverse_dynamics_one(MODEL, *SAMPLES[1]).force, what='points[0]')
    assert states.header.stamp == msg.header.stamp
    traj = link.side.wait_count('actuator_trajectory', t0 + 1, WAIT_S)[t0]
    batch = inverse_dynamics(MODEL, sub)
    assert traj.header.stamp == msg.header.stamp
    assert list(traj.joint_names) == list(conv.ACTUATOR_NAMES)
    assert len(traj.points) == len(idx)
    for k, p in enumerate(traj.points):
        close(p.positions, batch.displacement[k], what=f'trajectory point {k} positions')
        close(p.velocities, batch.velocity[k], what=f'trajectory point {k} velocities')
        close(p.effort, batch.force[k], what=f'trajectory point {k} effort')
        assert p.time_from_start == msg.points[k].time_from_start


def _mutate(fn):
    def build(link):
        msg = link.good(3)
        fn(msg)
        return msg
    return build


def _set(path_fn, value):
    return _mutate(lambda m: path_fn(m, value))


def _tr(j):
    return lambda m: m.points[0].transforms[j]


def _rot(m, j, x, y, z, w):
    r = m.points[0].transforms[j].rotation
    r.x, r.y, r.z, r.w = x, y, z, w


def _add_point_nan(m):
    bad = copy.deepcopy(m.points[0])
    bad.transforms[0].translation.x = math.nan
    m.points.append(bad)


def _extra_joint(m):
    m.joint_names.append('gripper')
    p = m.points[0]
    p.transforms.append(copy.deepcopy(p.transforms[0]))


BAD = {
    'nan_translation': (_mutate(lambda m: setattr(_tr(0)(m).translation, 'x', math.nan)),
                        'points[0].transforms[0].translation'),
    'inf_angular_velocity': (_mutate(lambda m: setattr(m.points[0].velocities[1].angular, 'z',
                                                       math.inf)),
                             'points[0].velocities[1].angular'),
    'nan_acceleration': (_mutate(lambda m: setattr(m.points[0].accelerations[0].linear, 'y',
                                                   math.nan)),
                         'points[0].accelerations[0].linear'),
    'nan_rotation': (_mutate(lambda m: setattr(_tr(1)(m).rotation, 'w', -math.inf)),
                     'points[0].transforms[1].rotation'),
    'missing_joint': (_mutate(lambda m: (m.joint_names.pop(),
                                         m.points[0].transforms.pop())), 'joint_names'),
    'extra_joint': (_mutate(_extra_joint), 'joint_names'),
    'duplicate_joint': (_mutate(lambda m: m.joint_names.__setitem__(1, 'lower_platform')),
                        'joint_names'),
    'one_transform': (_mutate(lambda m: m.points[0].transforms.pop()),
                      'points[0].transforms'),
    'one_velocity': (_mutate(lambda m: m.points[0].velocities.pop()),
                     'points[0].velocities'),
    'three_accelerations': (_mutate(lambda m: m.points[0].accelerations.append(
        copy.deepcopy(m.points[0].accelerations[0]))), 'points[0].accelerations'),
    'wrong_frame': (_mutate(lambda m: setattr(m.header, 'frame_id', 'world')),
                    'header.frame_id'),
    'empty_frame': (_mutate(lambda m: setattr(m.header, 'frame_id', '')), 'header.frame_id'),
    'non_unit_upper_quaternion': (
        _mutate(lambda m: _rot(m, 1, *(1.00001 * c for c in SAMPLES[3][3]))),
        'points[0].transforms[1].rotation'),
    'zero_upper_quaternion': (_mutate(lambda m: _rot(m, 1, 0.0, 0.0, 0.0, 0.0)),
                              'points[0].transforms[1].rotation'),
    'non_unit_lower_quaternion': (_mutate(lambda m: _rot(m, 0, 0.0, 0.0, 0.0, 1.01)),
                                  'points[0].transforms[0].rotation'),
    'rotated_lower_platform': (
        _mutate(lambda m: _rot(m, 0, 0.0, 0.0, math.sin(0.005), math.cos(0.005))),
        'points[0].transforms[0].rotation'),
    'upper_not_above_lower_z': (
        _mutate(lambda m: setattr(_tr(1)(m).translation, 'z', _tr(1)(m).translation.z + 1e-5)),
        'points[0].transforms[1].translation'),
    'upper_not_above_lower_x': (
        _mutate(lambda m: setattr(_tr(1)(m).translation, 'x', _tr(1)(m).translation.x + 2e-6)),
        'points[0].transforms[1].translation'),
    'upper_velocity_differs': (
        _mutate(lambda m: setattr(m.points[0].velocities[1].linear, 'x', 0.3)),
        'points[0].velocities[1].linear'),
    'upper_acceleration_differs': (
        _mutate(lambda m: setattr(m.points[0].accelerations[1].linear, 'z', -1.0)),
        'points[0].accelerations[1].linear'),
    'lower_angular_velocity': (
        _mutate(lambda m: setattr(m.points[0].velocities[0].angular, 'z', 0.01)),
        'points[0].velocities[0].angular'),
    'lower_angular_acceleration': (
        _mutate(lambda m: setattr(m.points[0].accelerations[0].angular, 'x', -0.2)),
        'points[0].accelerations[0].angular'),
    'out_of_workspace_low': (
        _mutate(lambda m: (setattr(_tr(0)(m).translation, 'z', 0.2),
                           setattr(_tr(1)(m).translation, 'z', 0.2 + MODEL.h))),
        'points[0].transforms[0].translation'),
    'singular_upside_down': (_mutate(lambda m: _rot(m, 1, 1.0, 0.0, 0.0, 0.0)),
                             'points[0].transforms[1].rotation'),
    'no_points': (_mutate(lambda m: m.points.clear()), 'points'),
    'bad_second_point': (_mutate(_add_point_nan), 'points[1].transforms[0].translation'),
}


@pytest.mark.parametrize('case', sorted(BAD))
def test_bad_setpoint_rejected(link, case):
    build, field = BAD[case]
    link.reject(build(link), field)


def test_diagnostics_content(link):
    d0 = link.side.count('/diagnostics')
    link.exchange(link.good(2))
    diag = link.side.wait_message('/diagnostics', lambda m: m.status[0].level == b'\x00', d0,
                                  5.0, 'diagnostics at level OK')
    keys = {kv.key for kv in diag.status[0].values}
    for key in ('input rate (Hz)', 'mode', 'last rejection field', 'last rejection value',
                'last rejection reason', 'rejection count', 'J_lambda condition',
                'J_lambda min singular value', 'input age (s)'):
        assert key in keys, f'diagnostics lack {key!r}: {sorted(keys)}'
    cond = float(diag_value(diag, 'J_lambda condition'))
    assert math.isfinite(cond) and cond >= 1.0
    # the test stamps are ~1000 s after the epoch: old stamps are reported, not rejected
    assert float(diag_value(diag, 'input age (s)')) > 1e8
    assert diag.status[0].name.startswith('inverse_dynamics')


def test_max_points_rejected_from_the_count(link):
    """A setpoint with more points than max_points (its default) is rejected, naming points
    and the count; one with max_points points is computed; a parameter set changes the
    bound."""
    import numpy as np

    from hybrid_robot_dynamics.params import spec
    limit = spec('max_points').default
    t = np.linspace(0.0, 3.0, limit + 1)
    state = scenario_state('general', t, MODEL.h)
    msg = conv.setpoint_message(conv.state_points(state, MODEL.h, times=t), 'base_link',
                                link.stamp())
    diag = link.reject(msg, 'points')
    assert f'{limit + 1} points' in diag_value(diag, 'last rejection reason')
    assert diag_value(diag, 'last rejection value') == str(limit + 1)
    ok = conv.setpoint_message(conv.state_points(state.slice(slice(0, limit)), MODEL.h,
                                                 times=t[:limit]), 'base_link', link.stamp())
    forces, _, _ = link.exchange(ok)
    close(forces.data, inverse_dynamics_one(MODEL, *(getattr(state, f)[0] for f in
                                                     state.FIELDS)).force, what='point 0')


def test_max_points_is_a_live_parameter(link):
    """``ros2 param set /inverse_dynamics max_points 2``: a 3-point setpoint is then rejected;
    0 is refused naming the parameter, a double by the parameter's static type."""
    import numpy as np
    from rclpy.parameter import Parameter

    client = rh.attach_parameter_client(link)

    def set_(value):
        res = link.side.call(client.set_parameters([Parameter('max_points', value=value)]),
                             what='set max_points')
        return res.results[0]

    t = np.linspace(0.0, 3.0, 3)
    state = scenario_state('general', t, MODEL.h)
    try:
        assert set_(2).successful
        r = set_(0)
        assert not r.successful and 'max_points' in r.reason, r.reason
        assert not set_(2.5).successful  # rclpy's static typing
        msg = conv.setpoint_message(conv.state_points(state, MODEL.h, times=t), 'base_link',
                                    link.stamp())
        diag = link.reject(msg, 'points')
        assert 'max_points = 2' in diag_value(diag, 'last rejection reason')
    finally:
        from hybrid_robot_dynamics.params import spec
        assert set_(spec('max_points').default).successful
    forces, _, _ = link.exchange(conv.setpoint_message(
        conv.state_points(state, MODEL.h, times=t), 'base_link', link.stamp()))
    close(forces.data, inverse_dynamics_one(MODEL, *(getattr(state, f)[0] for f in
                                                     state.FIELDS)).force, what='point 0')
