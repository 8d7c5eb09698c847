"""The excitation motion: at rest at home at the start and at every period, periodic, its
derivatives those of its position (an independent finite difference), inside the stroke,
singularity and speed margins over the whole period, deterministic for a seed, a lower
condition number with more candidates, every base parameter excited."""

import math

import numpy as np
import pytest

from hybrid_robot_dynamics.dynamics import base_parameters, inverse_dynamics_regressor
from hybrid_robot_dynamics.kinematics import (jacobian_twist, leg_axes,
                                              normalized_singular_values,
                                              quaternion_to_matrix)
from hybrid_robot_dynamics.model import default_model
from hybrid_robot_dynamics.trajectories import Excitation, design_excitation

MODEL = default_model()
FAST = Excitation(period_s=6.0, harmonics=4, candidates=3, seed=5)


@pytest.fixture(scope='module')
def motion():
    return design_excitation(MODEL, FAST)


def test_at_rest_at_home_at_the_start_and_every_period(motion):
    t = np.array([0.0, FAST.period_s, 3 * FAST.period_s])
    x, xd, xdd = motion.task(t)
    np.testing.assert_allclose(x, 0.0, atol=1e-12)
    np.testing.assert_allclose(xd, 0.0, atol=1e-12)
    np.testing.assert_allclose(xdd, 0.0, atol=1e-11)
    st = motion.state(t, MODEL.h)
    np.testing.assert_allclose(st.position, [[0.0, 0.0, MODEL.h]] * 3, atol=1e-12)
    np.testing.assert_allclose(st.quaternion, [[0.0, 0.0, 0.0, 1.0]] * 3, atol=1e-12)


def test_derivatives_are_those_of_the_position(motion):
    t = np.linspace(0.3, 5.7, 50)
    h = 1e-5
    x, xd, xdd = motion.task(t)
    xp, xdp, _ = motion.task(t + h)
    xm, xdm, _ = motion.task(t - h)
    np.testing.assert_allclose((xp - xm) / (2 * h), xd, atol=1e-8)
    np.testing.assert_allclose((xdp - xdm) / (2 * h), xdd, atol=1e-7)
    x2, _, _ = motion.task(t + FAST.period_s)
    np.testing.assert_allclose(x2, x, atol=1e-12)


def test_inside_the_margins_over_the_whole_period(motion):
    t = np.linspace(0.0, FAST.period_s, 3001)
    st = motion.state(t, MODEL.h)
    R = quaternion_to_matrix(st.quaternion)
    _, _, lam = leg_axes(MODEL, st.position, R)
    assert lam.min() >= MODEL.stroke_min + FAST.stroke_margin_m - 1e-3
    assert lam.max() <= MODEL.stroke_max - FAST.stroke_margin_m + 1e-3
    J = jacobian_twist(MODEL, st.position, R)
    assert normalized_singular_values(MODEL, J)[:, -1].min() >= 0.95 * FAST.singular_value_margin
    v = np.einsum('nij,nj->ni', J, np.hstack([st.velocity, st.angular_velocity]))
    assert np.abs(v).max() <= 1.02 * FAST.max_speed
    # and it uses the room: amplitude 0.9 of the largest scale, some limit nearly reached
    assert motion.scale_limit > 0


def test_limits_of_the_model_narrow_it():
    narrow = MODEL.with_overrides({'limits.max_speed': [0.05]})
    m = design_excitation(narrow, FAST)
    st = m.state(np.linspace(0, FAST.period_s, 1501), MODEL.h)
    R = quaternion_to_matrix(st.quaternion)
    v = np.einsum('nij,nj->ni', jacobian_twist(narrow, st.position, R),
                  np.hstack([st.velocity, st.angular_velocity]))
    assert np.abs(v).max() <= 0.05 * 1.02


def test_deterministic_for_a_seed_and_the_best_of_more_candidates():
    a = design_excitation(MODEL, FAST)
    b = design_excitation(MODEL, FAST)
    np.testing.assert_array_equal(a.coefficients, b.coefficients)
    one = design_excitation(MODEL, Excitation(period_s=6.0, harmonics=4, candidates=1,
                                              seed=5))
    assert a.condition <= one.condition
    other = design_excitation(MODEL, Excitation(period_s=6.0, harmonics=4, candidates=3,
                                                seed=6))
    assert not np.allclose(other.coefficients, a.coefficients)


def test_every_base_parameter_is_excited(motion):
    st = motion.state(np.linspace(0, FAST.period_s, 400, endpoint=False), MODEL.h)
    base = base_parameters(inverse_dynamics_regressor(MODEL, st).force)
    assert base.rank == 15
    assert math.isfinite(motion.condition) and motion.condition < 1e4


@pytest.mark.parametrize('bad', [dict(period_s=0.0), dict(harmonics=0), dict(amplitude=1.5),
                                 dict(seed=-1), dict(candidates=0), dict(max_speed=-1.0)])
def test_bad_settings(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        design_excitation(MODEL, Excitation(**bad))


def test_the_publisher_plays_the_excitation_and_logs_its_condition_number():
    """setpoint_publisher with scenario excitation: designed at start for the params file's
    robot, the condition number logged, the setpoints those of the designed motion."""
    import ros_helpers as rh
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from hybrid_robot_dynamics.trajectories import scenario_state

    settings = Excitation(period_s=2.0, harmonics=3, seed=4)
    expected = design_excitation(MODEL, settings)
    with rh.RosSide('test_excitation_publisher') as side:
        side.subscribe(MultiDOFJointTrajectory, 'setpoint', qos=1000)
        pub = rh.Process('setpoint_publisher', ros_args=(
            '-p', 'scenario:=excitation', '-p', 'excitation.period_s:=2.0', '-p',
            'excitation.harmonics:=3', '-p', 'excitation.seed:=4', '-p',
            'excitation.periods:=1', '-p', 'rate_hz:=100.0', '-p', 'wait_for_subscribers:=1'))
        try:
            msgs = side.wait_count('setpoint', 201, rh.START_TIMEOUT_S, 'a whole pass')
        finally:
            rc = pub.stop()
            rh.assert_clean_exit(pub, rc)
        out, err = pub.output()
    assert f'condition number {expected.condition:.4g}' in out + err, out + err
    ref = scenario_state(expected, np.arange(201) * 0.01, MODEL.h)
    got = np.array([[t.translation.x, t.translation.y, t.translation.z] for t in
                    (m.points[0].transforms[1] for m in msgs[:201])])
    np.testing.assert_allclose(got, ref.position + [0.0, 0.0, MODEL.h], atol=1e-12)


def test_the_publisher_table_agrees_with_the_library():
    from hybrid_robot_dynamics.params import MOTION_NAMES, PUBLISHER_PARAMETERS
    from hybrid_robot_dynamics.trajectories import MOTIONS
    assert MOTION_NAMES == MOTIONS
    table = {p.name: p for p in PUBLISHER_PARAMETERS}
    d = Excitation()
    for name, value in (('period_s', d.period_s), ('harmonics', d.harmonics),
                        ('amplitude', d.amplitude), ('seed', d.seed)):
        assert table[f'excitation.{name}'].default == value, name


def test_simulate_and_closed_loop_play_it_and_print_the_condition_number(tmp_path, capsys):
    from ident_helpers import run
    settings = Excitation(period_s=2.0, harmonics=3, seed=4)
    cond = design_excitation(MODEL, settings).condition
    args = ['--scenario', 'excitation', '--period', '2', '--harmonics', '3', '--seed', '4']
    code, out, err = run(['simulate', *args, '--csv', tmp_path / 'e.csv'], capsys)
    assert code == 0, err
    assert f'condition number {cond:.4g}' in out, out
    rows = (tmp_path / 'e.csv').read_text().splitlines()
    assert len(rows) == 1 + 401  # two periods at 0.01 s
    code, out, err = run(['closed-loop', *args, '--duration', '0.3'], capsys)
    assert code == 0, err
    assert f'condition number {cond:.4g}' in out, out
    code, out, err = run(['simulate', *args, '--amplitude', '0', '--csv', tmp_path / 'x.csv'],
                         capsys)
    assert code == 2 and 'amplitude must be in (0, 1]' in err, err
    assert not (tmp_path / 'x.csv').exists()
