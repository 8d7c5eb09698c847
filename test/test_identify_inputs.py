"""Every bad input of ``identify`` is one line on stderr with exit status 2, and nothing is
left at the outputs (no file, no temporary): a bag without the topic, a topic of another type,
missing actuator names, a NaN, too few samples, conflicting stamps, a motion that excites too
little (the parameters it cannot determine named), strokes no pose has, an output over an
input."""

import numpy as np
import pytest

from ident_helpers import SHORT, T0_NS, files, recording, run, write_bag
from hybrid_robot_dynamics.bag.writer import BagWriter
from hybrid_robot_dynamics.dynamics import inverse_dynamics
from hybrid_robot_dynamics.identification.synthetic import varied_robot
from hybrid_robot_dynamics.interface import ACTUATOR_NAMES
from hybrid_robot_dynamics.model import default_model
from hybrid_robot_dynamics.trajectories import scenario_state, state_from_task


@pytest.fixture(scope='module')
def data():
    return recording(varied_robot(default_model()))


def _refused(tmp_path, capsys, bag, *extra):
    out = tmp_path / 'out'
    out.mkdir()
    argv = ['identify', bag, '-o', out / 'p.yaml', '--report', out / 'r.json', '--plot',
            out / 'f.png', *extra]
    code, stdout, err = run(argv, capsys)
    assert code == 2, (stdout, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: '), err
    assert files(out) == [], files(out)
    return lines[0]


def test_a_bag_without_the_topic(tmp_path, capsys, data):
    bag = write_bag(tmp_path / 'bag', *data, topic='/other_states')
    line = _refused(tmp_path, capsys, bag)
    assert 'no topic /joint_states' in line and '/other_states' in line, line


def test_a_topic_of_another_type(tmp_path, capsys, data):
    w = BagWriter(tmp_path / 'bag')
    w.add_topic('/joint_states', 'std_msgs/msg/String')
    w.close()
    line = _refused(tmp_path, capsys, tmp_path / 'bag')
    assert 'std_msgs/msg/String' in line and 'sensor_msgs/msg/JointState' in line, line


def test_missing_actuator_names(tmp_path, capsys, data):
    names = list(ACTUATOR_NAMES[:5]) + ['gripper']
    bag = write_bag(tmp_path / 'bag', *data, names=names)
    line = _refused(tmp_path, capsys, bag)
    assert 'message 0' in line and 'missing actuator_F' in line, line


def test_a_nan_effort(tmp_path, capsys, data):
    st, lam, v, f = data
    f = f.copy()
    f[1234, 2] = np.nan
    bag = write_bag(tmp_path / 'bag', st, lam, v, f)
    line = _refused(tmp_path, capsys, bag)
    assert 'effort' in line and 'sample 1234' in line and 'leg C' in line, line
    assert 'not finite' in line, line


def test_too_few_samples(tmp_path, capsys, data):
    st, lam, v, f = (a[:400] for a in data)
    bag = write_bag(tmp_path / 'bag', st, lam, v, f)
    line = _refused(tmp_path, capsys, bag)
    assert 'too few samples' in line, line


def test_one_message(tmp_path, capsys, data):
    st, lam, v, f = (a[:1] for a in data)
    line = _refused(tmp_path, capsys, write_bag(tmp_path / 'bag', st, lam, v, f))
    assert 'too few samples' in line, line


def test_conflicting_stamps(tmp_path, capsys, data):
    st, lam, v, f = (a.copy() for a in data)
    st[501] = st[500]
    line = _refused(tmp_path, capsys, write_bag(tmp_path / 'bag', st, lam, v, f))
    assert 'share the stamp' in line and 'sample 501' in line, line


def test_a_motion_that_excites_too_little(tmp_path, capsys):
    """Up and down only: no rotation, so nothing of the upper platform's tensor, first moment
    or the legs' inertias can be told apart."""
    robot = varied_robot(default_model())
    t = np.arange(6001) * 1e-3
    w = 2 * np.pi / 3.0
    x = np.zeros((len(t), 6))
    xd, xdd = np.zeros_like(x), np.zeros_like(x)
    x[:, 2] = robot.h - 0.1 * (1 - np.cos(w * t))
    xd[:, 2] = -0.1 * w * np.sin(w * t)
    xdd[:, 2] = -0.1 * w * w * np.cos(w * t)
    res = inverse_dynamics(robot, state_from_task(x, xd, xdd))
    st = T0_NS + np.round(t * 1e9).astype(np.int64)
    bag = write_bag(tmp_path / 'bag', st, res.displacement, res.velocity, res.force)
    line = _refused(tmp_path, capsys, bag)
    assert 'excites too little' in line, line
    # no rotation: the upper platform's tensor about H cannot be seen, and is named
    for k in range(3):
        assert f'inertia.upper_platform_diagonal[{k}]' in line, line
        assert f'inertia.upper_platform_products[{k}]' in line, line


@pytest.mark.parametrize('scenario', ['general', 'vertical_yaw', 'x_roll'])
def test_the_papers_scenarios_excite_too_little(tmp_path, capsys, scenario):
    """3 s each: a fit from one of them would mispredict other motions by 4-44 %."""
    robot = varied_robot(default_model())
    t = np.arange(3001) * 1e-3
    res = inverse_dynamics(robot, scenario_state(scenario, t, robot.h))
    st = T0_NS + np.round(t * 1e9).astype(np.int64)
    bag = write_bag(tmp_path / 'bag', st, res.displacement, res.velocity, res.force)
    line = _refused(tmp_path, capsys, bag)
    assert 'excites too little' in line and 'at most 1e+04' in line, line


def test_strokes_outside_the_cylinder(tmp_path, capsys, data):
    st, lam, v, f = (a.copy() for a in data)
    lam[777, 4] = 5.0
    line = _refused(tmp_path, capsys, write_bag(tmp_path / 'bag', st, lam, v, f))
    assert 'sample 777' in line and 'leg E' in line and 'outside its cylinder' in line, line


def test_an_output_over_the_input(tmp_path, capsys, data):
    bag = write_bag(tmp_path / 'bag', *data)
    before = files(bag)
    code, _, err = run(['identify', bag, '-o', bag / 'metadata.yaml'], capsys)
    assert code == 2 and 'refusing to write over an input' in err, err
    assert files(bag) == before
    prior = tmp_path / 'prior.yaml'
    prior.write_text('/**:\n  ros__parameters:\n    inertia:\n      piston_mass: 0.8\n')
    code, _, err = run(['identify', bag, '-o', prior, '--params', prior], capsys)
    assert code == 2 and 'refusing to write over an input' in err, err
    assert 'piston_mass: 0.8' in prior.read_text()


def test_not_a_bag(tmp_path, capsys):
    line = _refused(tmp_path, capsys, tmp_path / 'nothing_here')
    assert 'no such bag' in line, line


def test_bad_settings(tmp_path, capsys, data):
    bag = write_bag(tmp_path / 'bag', *data)
    line = _refused(tmp_path, capsys, bag, '--force-cutoff', '60')
    assert 'force_cutoff_hz' in line, line
    assert SHORT.period_s == 6.0


def test_strokes_no_pose_has(tmp_path, capsys, data):
    """Inside every cylinder, but no orientation of the upper platform gives leg D this
    length: the forward kinematics refuses, and the line says when."""
    st, lam, v, f = (a.copy() for a in data)
    lam[2000:3000, 3] = 0.6
    line = _refused(tmp_path, capsys, write_bag(tmp_path / 'bag', st, lam, v, f))
    assert 'forward kinematics refuses' in line and 'leg D' in line, line
    t = float(line.split('at t = ')[1].split(' s')[0])
    assert 1.9 < t < 2.1, line
