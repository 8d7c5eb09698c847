"""``identify`` on recordings of a robot that is not the prior (masses and inertias 10-50 %
off, a 1.5 kg payload a few cm off H), made from the library's own forces and written as real
bags: known parameters recovered without noise and within their standard deviations with
noise, forces of other motions predicted, every written file physically consistent by a check
of its own (central tensors by the parallel-axis theorem), the report, and the file loaded
unchanged by ``simulate``, ``closed-loop``, ``process``, the node and the simulated robot."""

from __future__ import annotations

import json

import numpy as np
import pytest

import ros_helpers as rh
from bag_helpers import FIXTURE
from ident_helpers import SHORT, files, motion, recording, run, write_bag
from hybrid_robot_dynamics import inverse_dynamics_one
from hybrid_robot_dynamics.dynamics import (base_parameters, inverse_dynamics,
                                            inverse_dynamics_regressor, parameter_vector)
from hybrid_robot_dynamics.identification.pipeline import relative_rms
from hybrid_robot_dynamics.identification.synthetic import varied_robot
from hybrid_robot_dynamics.model import default_model, model_from_file
from hybrid_robot_dynamics.trajectories import (Excitation, design_excitation, scenario_state,
                                                structural_base)

PRIOR = default_model()
ROBOT = varied_robot(PRIOR)
NOISY = Excitation(candidates=2, seed=3)  # the default 12.5 s period, 5 harmonics


def other_motions():
    """The paper's three scenarios and another periodic motion (not the recorded one)."""
    t = np.arange(301) * 0.01
    out = {n: scenario_state(n, t, PRIOR.h) for n in ('general', 'vertical_yaw', 'x_roll')}
    other = design_excitation(PRIOR, Excitation(period_s=8.0, harmonics=4, seed=11,
                                                candidates=1))
    out['periodic'] = other.state(np.arange(801) * 0.01, PRIOR.h)
    return out


@pytest.fixture(scope='module')
def exact(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('exact')
    return _identify_quiet(tmp, 'exact', recording(ROBOT))


@pytest.fixture(scope='module')
def noisy(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('noisy')
    return _identify_quiet(tmp, 'noisy', recording(ROBOT, settings=NOISY, noise=0.01))


def _identify_quiet(tmp, name, data):
    from hybrid_robot_dynamics.verbs.identify import identify as verb
    bag = write_bag(tmp / f'{name}_bag', *data)
    out, report, plot = tmp / f'{name}.yaml', tmp / f'{name}.json', tmp / f'{name}.png'
    outcome = verb(str(bag), str(out), report=str(report), plot=str(plot), progress=False)
    return out, json.loads(report.read_text()), plot, outcome


def _base_truth(report):
    base = structural_base(PRIOR)
    truth = base.base(parameter_vector(ROBOT))
    assert [b['name'] for b in report['base_parameters']] == list(base.names)
    return base, truth


def test_exact_recording_recovers_the_base_parameters(exact):
    out, report, _, _ = exact
    assert report['rank'] == 15 and report['parameters'] == 23
    assert set(report['not_seen']) == {'inertia.cross_diagonal[0]',
                                       'inertia.cross_diagonal[1]'}
    base, truth = _base_truth(report)
    got = np.array([b['identified'] for b in report['base_parameters']])
    # the observations carry the central differences' error, about (2 pi f dt)^2 / 6 =
    # 3e-6 of the accelerations at the top harmonic (0.67 Hz), amplified at most by the
    # condition number (~4e3): 1e-2 in the weakest combination, far less in the others
    scale = np.maximum(np.abs(truth), 1e-3)
    err = np.abs(got - truth) / scale
    assert err.max() < 1e-2, dict(zip(base.names, err))
    assert np.median(err) < 1e-4, dict(zip(base.names, err))
    ident = model_from_file(str(out))
    for name, st in other_motions().items():
        f = inverse_dynamics(ROBOT, st).force
        rel = relative_rms(f, inverse_dynamics(ident, st).force)
        assert rel.max() < 1e-4, (name, rel)


def test_noisy_recording_within_its_standard_deviations_and_predicts_other_motions(noisy):
    out, report, _, _ = noisy
    base, truth = _base_truth(report)
    for b, t in zip(report['base_parameters'], truth):
        # the least-squares estimate is within 4 of its standard deviations of the truth
        assert abs(b['least_squares'] - t) < 4 * b['std'], (b, t)
    ident = model_from_file(str(out))
    for name, st in other_motions().items():
        f = inverse_dynamics(ROBOT, st).force
        rel = relative_rms(f, inverse_dynamics(ident, st).force)
        paper = relative_rms(f, inverse_dynamics(PRIOR, st).force)
        assert rel.max() < 0.03, (name, rel)
        assert np.all(rel * 10 < paper), (name, rel, paper)


def _central_check(model):
    """Each body of the model has a mass distribution: masses >= 0, central tensors PSD and
    satisfying the triangle inequality (an own parallel-axis computation, not the fit's)."""
    p = model.parameters
    tol = 1e-12
    assert all(p[n] >= 0 for n in ('inertia.cross_mass', 'inertia.cylinder_mass',
                                   'inertia.piston_mass', 'inertia.lower_platform_mass',
                                   'inertia.upper_platform_mass'))
    bodies = [('cross', p['inertia.cross_mass'], np.diag(p['inertia.cross_diagonal']),
               np.zeros(3))]
    for name, length, axis in (('cylinder', model.l2, 0), ('piston', model.l3, 2)):
        m = p[f'inertia.{name}_mass']
        c = np.zeros(3)
        c[axis] = length / 2
        J = np.diag(p[f'inertia.{name}_diagonal'])
        if p['inertia.reference'] == 'joint':  # about the joint end: shift to the centre
            J = J - m * (c @ c * np.eye(3) - np.outer(c, c))
        bodies.append((name, m, J, None))
    d, x = p['inertia.upper_platform_diagonal'], p['inertia.upper_platform_products']
    J = np.array([[d[0], x[0], x[1]], [x[0], d[1], x[2]], [x[1], x[2], d[2]]])
    m = p['inertia.upper_platform_mass']
    c = np.array(p['inertia.upper_platform_com'])
    bodies.append(('upper platform', m, J - m * (c @ c * np.eye(3) - np.outer(c, c)), None))
    for name, m, Jc, _ in bodies:
        ev = np.linalg.eigvalsh(Jc)
        assert ev[0] >= -tol, (name, ev)
        assert ev[2] <= ev[0] + ev[1] + tol, (name, ev)


def test_every_written_file_is_physically_consistent(exact, noisy):
    for out, report, _, _ in (exact, noisy):
        model = model_from_file(str(out))
        _central_check(model)
        assert min(report['pseudo_inertia_min_eigenvalue_kg']['identified'].values()) > 0
        # the geometry, gravity and limits are the prior's
        for name, value in PRIOR.parameters.items():
            if not name.startswith('inertia.') or name == 'inertia.reference':
                assert model.parameters[name] == value, name


def test_least_squares_alone_is_not_a_body_and_the_fit_is(noisy):
    _, report, _, outcome = noisy
    ls = report['pseudo_inertia_min_eigenvalue_kg']['least_squares']
    assert min(ls.values()) < 0, ls  # what the constraint is for, on this recording
    assert any('not a physical body' in line for line in outcome.lines)


def test_the_report(noisy):
    _, report, plot, _ = noisy
    assert report['recording']['samples'] == int(NOISY.period_s * 1000) + 1
    assert report['recording']['rate_hz'] == pytest.approx(1000.0)
    assert report['condition_number'] < 1e4
    for key in ('identified', 'least_squares', 'prior'):
        assert set(report['relative_rms_residual_percent'][key]) == set('ABCDEF')
    ident = report['relative_rms_residual_percent']['identified']
    prior = report['relative_rms_residual_percent']['prior']
    assert all(ident[k] < prior[k] / 10 for k in 'ABCDEF'), (ident, prior)
    first = {b['name']: b for b in report['base_parameters']}
    # the first moment m c is the best determined of all
    for k in range(3):
        assert first[f'upper_platform_first_moment[{k}]']['relative_std_percent'] < 1.0
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_velocity_free_messages_and_shuffled_names(tmp_path, capsys, exact):
    """Without velocities the rates come from the strokes (and the report says so); the
    actuators in another order, among other joints, read the same."""
    st, lam, v, f = recording(ROBOT)
    names = ['gripper', 'actuator_C', 'actuator_A', 'actuator_F', 'actuator_B', 'actuator_E',
             'actuator_D']
    bag = write_bag(tmp_path / 'bag', st, lam, None, f, names=names)
    out = tmp_path / 'p.yaml'
    report = tmp_path / 'r.json'
    code, stdout, err = run(['identify', bag, '-o', out, '--report', report], capsys)
    assert code == 0, (stdout, err)
    rep = json.loads(report.read_text())
    assert any('taken from the strokes' in n for n in rep['recording']['notes'])
    ident = model_from_file(str(out))
    st2 = other_motions()['general']
    rel = relative_rms(inverse_dynamics(ROBOT, st2).force, inverse_dynamics(ident, st2).force)
    assert rel.max() < 1e-3, rel


def test_out_of_order_and_repeated_messages_are_handled_and_said(tmp_path, capsys):
    st, lam, v, f = (a.copy() for a in recording(ROBOT))
    order = np.arange(len(st))
    order[[2000, 2001]] = order[[2001, 2000]]  # received in the other order
    order = np.insert(order, 3000, 3000)  # one message twice
    log = st[0] + np.arange(len(order)) * 1_000_000 + 300_000  # in order of arrival
    bag = write_bag(tmp_path / 'bag', st[order], lam[order], v[order], f[order],
                    log_time_ns=log)
    report = tmp_path / 'r.json'
    code, stdout, err = run(['identify', bag, '-o', tmp_path / 'p.yaml', '--report', report],
                            capsys)
    assert code == 0, (stdout, err)
    notes = json.loads(report.read_text())['recording']['notes']
    assert any('sorted by stamp' in n for n in notes), notes
    assert any('repeated sample' in n for n in notes), notes
    assert 'note: ' in stdout


# -- the file loads unchanged in every tool ------------------------------------------------

def test_simulate_and_closed_loop_load_the_file(tmp_path, capsys, noisy):
    out = noisy[0]
    code, stdout, err = run(['simulate', '--scenario', 'general', '--params', out, '--csv',
                             tmp_path / 'g.csv'], capsys)
    assert code == 0, err
    code, stdout, err = run(['closed-loop', '--scenario', 'general', '--params', out,
                             '--duration', '0.5'], capsys)
    assert code == 0, err
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary['sim_seconds'] == pytest.approx(0.5) and not summary['diverged'], summary


def test_process_loads_the_file(tmp_path, capsys, noisy):
    out = noisy[0]
    code, stdout, err = run(['process', FIXTURE, '-o', tmp_path / 'out_bag', '--params', out],
                            capsys)
    assert code == 0, err
    assert 'processed' in stdout


def test_the_node_and_the_simulated_robot_load_the_file(noisy):
    out = noisy[0]
    ident = model_from_file(str(out))
    with rh.RosSide('test_identify_node') as side:
        proc = rh.Process('inverse_dynamics_node', params=out)
        link = rh.Link(side)
        link.model = ident
        try:
            link.wait_matched()
            forces, _, _ = link.exchange(link.good(4))
            rh.close(forces.data, inverse_dynamics_one(ident, *rh.SAMPLES[4]).force,
                     tol=1e-9, what='the node\'s forces with the identified file')
            assert not np.allclose(forces.data,
                                   inverse_dynamics_one(PRIOR, *rh.SAMPLES[4]).force)
        finally:
            alive = proc.alive()
            rc = proc.stop()
            rh.assert_clean_exit(proc, rc)
            assert alive
        from sensor_msgs.msg import JointState
        side.subscribe(JointState, 'joint_states', qos=100)
        sim = rh.Process('hybrid_robot_sim', params=out)
        try:
            rh.wait_node(side, 'hybrid_robot_sim', sim)
            side.wait_count('joint_states', 3, rh.WAIT_S, 'the simulated robot\'s states')
        finally:
            rc = sim.stop()
            rh.assert_clean_exit(sim, rc)


def test_nothing_but_the_outputs_is_written(tmp_path, capsys):
    data = recording(ROBOT)
    bag = write_bag(tmp_path / 'bag', *data)
    before = files(bag)
    code, _, err = run(['identify', bag, '-o', tmp_path / 'p.yaml'], capsys)
    assert code == 0, err
    assert files(bag) == before
    assert files(tmp_path) == ['bag', 'p.yaml']


def test_structure_of_the_short_motion():
    """The tests' short excitation excites every base parameter the model has."""
    st = motion(SHORT).state(np.arange(600) * 0.01, PRIOR.h)
    Y = inverse_dynamics_regressor(PRIOR, st).force
    assert base_parameters(Y).rank == 15
