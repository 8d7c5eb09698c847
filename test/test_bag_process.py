"""``process``: offline results equal the node's path; rejections; bad input."""

import os
import shutil
import struct

import numpy as np
import pytest
from bag_helpers import (assert_one_line_error, general_setpoints, reference_outputs,
                         run_cli, write_setpoint_bag)
from bag_helpers import FIXTURE as FIXTURE_SETPOINTS
from helpers import assert_close

from codec_helpers import cdr, setpoint

from hybrid_robot_dynamics.bag import process
from hybrid_robot_dynamics.bag.errors import (BagExistsError, BagFormatError,
                                              BagNotFoundError, TopicError)
from hybrid_robot_dynamics.bag.reader import BagReader
from hybrid_robot_dynamics.bag.writer import BagWriter
from hybrid_robot_dynamics.model import default_model
from hybrid_robot_dynamics.report import read_csv


def _outputs(bag):
    with BagReader(bag) as r:
        forces, powers, states = [], [], None
        for _, a in r.iter_chunks(['/actuator_forces']):
            forces += cdr.decode_float64_arrays(a)
        for _, a in r.iter_chunks(['/actuator_powers']):
            powers += cdr.decode_float64_arrays(a)
        parts = [cdr.decode_joint_states(a) for _, a in r.iter_chunks(['/actuator_states'])
                 if len(a)]
    states = {k: (np.concatenate([p[k] for p in parts]) if k != 'name'
                  else sum((p[k] for p in parts), [])) for k in parts[0]}
    return np.array(forces), np.array(powers), states


def _locks(bag):
    """Decoded /lock_torque messages of a bag: stamp_ns, frame_id, wrench (N, 6)."""
    with BagReader(bag) as r:
        parts = [cdr.decode_wrench_stamped(a) for _, a in r.iter_chunks(['/lock_torque'])
                 if len(a)]
    return {k: (np.concatenate([p[k] for p in parts]) if k != 'frame_id'
                else sum((p[k] for p in parts), [])) for k in parts[0]}


@pytest.fixture(scope='module')
def general_bag(tmp_path_factory):
    d = tmp_path_factory.mktemp('general')
    stamps, state = general_setpoints(301)
    # small chunks: several chunks and batches
    return write_setpoint_bag(d / 'in', stamps, state, chunk_size=20000), stamps, state


def test_process_equals_node_path(general_bag, tmp_path):
    bag, stamps, state = general_bag
    rep = process.process_bag(bag, tmp_path / 'out', default_model(), csv=tmp_path / 'o.csv')
    assert (rep.total, rep.processed, rep.rejected) == (301, 301, 0)
    ref = reference_outputs(state)
    forces, powers, states = _outputs(tmp_path / 'out')
    assert_close(forces, ref['force'], atol=1e-12, what='actuator_forces')
    assert_close(powers, ref['power'], atol=1e-12, what='actuator_powers')
    assert_close(states['position'], ref['displacement'], atol=1e-12, what='position')
    assert_close(states['velocity'], ref['velocity'], atol=1e-12, what='velocity')
    assert_close(states['effort'], ref['force'], atol=1e-12, what='effort')
    assert states['stamp_ns'].tolist() == stamps.tolist()
    assert set(states['name']) == {tuple(f'actuator_{c}' for c in 'ABCDEF')}
    with BagReader(tmp_path / 'out') as r:
        assert {i.name: i.message_count for i in r.topics} == {
            '/actuator_forces': 301, '/actuator_powers': 301, '/actuator_states': 301,
            '/lock_torque': 301}
        assert r.topic('/lock_torque').type == 'geometry_msgs/msg/WrenchStamped'
        # each output at its setpoint's log time, in the node's order per setpoint
        logs = [lt for _, lt, _, _ in r.iter_messages(['/actuator_states'])]
        assert logs == (stamps + 1_000_000).tolist()
        order = [t for t, _, _, _ in r.iter_messages()][:8]
        assert order == ['/actuator_forces', '/actuator_powers', '/actuator_states',
                         '/lock_torque'] * 2, order
    lock = _locks(tmp_path / 'out')
    assert lock['stamp_ns'].tolist() == stamps.tolist()
    assert set(lock['frame_id']) == {'base_link'}
    assert_close(lock['wrench'][:, 5], ref['lock_torque'], atol=1e-12, what='lock_torque')
    assert not lock['wrench'][:, :5].any()
    header, table = read_csv(str(tmp_path / 'o.csv'))
    assert header[0] == 't' and header[13] == 'f_A' and len(header) == 26
    assert header[25] == 'tau_lock'
    assert_close(table[:, 0], stamps / 1e9, atol=1e-6, what='t')
    assert_close(table[:, 13:19], ref['force'], atol=1e-12, what='csv forces')
    assert_close(table[:, 25], ref['lock_torque'], atol=1e-12, what='csv tau_lock')
    line = open(tmp_path / 'o.csv').read().splitlines()[5].split(',')
    assert line[0] == '%.17g' % (1_700_000_000 + 0.04)


def _bad(msg_bytes_for, n=40):
    stamps, state = general_setpoints(n)
    rows = setpoint.encode_setpoints(stamps, state, 0.8)
    return stamps, state, rows, {i: f(rows[i]) for i, f in msg_bytes_for.items()}


def _with_frame(frame, stamps, state, i):
    return setpoint.encode_setpoints(stamps[i:i + 1], state.slice(slice(i, i + 1)), 0.8,
                                     frame_id=frame)[0].tobytes()


def test_rejected_setpoints_are_counted_and_the_rest_processed(tmp_path):
    stamps, state = general_setpoints(60)
    rows = setpoint.encode_setpoints(stamps, state, 0.8)
    pos = state.position.copy()
    quat = state.quaternion.copy()
    bad_state = type(state)(pos, state.velocity, state.acceleration, quat,
                            state.angular_velocity, state.angular_acceleration)
    pos[20] = [0.0, 0.0, 5.0]          # out of the workspace (library)
    quat[30] = [0.0, 0.0, 0.0, 2.0]    # not a unit quaternion
    pos[40] = [np.nan, 0.0, 0.8]       # not finite
    rows = setpoint.encode_setpoints(stamps, bad_state, 0.8)
    extra = {10: _with_frame('map', stamps, state, 10),
             50: setpoint.encode_setpoints(stamps[50:51], state.slice(slice(50, 51)), 0.8,
                                           joint_names=('lower_platform', 'x'))[0].tobytes()}
    bag = write_setpoint_bag(tmp_path / 'in', stamps, bad_state, rows=rows, extra=extra)
    proc = run_cli('process', bag, '-o', tmp_path / 'out')
    assert proc.returncode == 0, proc.stderr
    assert 'processed 55 of 60' in proc.stdout
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('warning: rejected 5 setpoint(s)'), err
    for needle in ('#10: header.frame_id', '#20: ', 'stroke', '#30: ', 'unit quaternion',
                   '#40: ', 'not finite', '#50: joint_names', "'x'"):
        assert needle in err[0], (needle, err[0])
    assert '\r' not in proc.stderr  # no progress bar when stderr is not a terminal
    good = np.setdiff1d(np.arange(60), [10, 20, 30, 40, 50])
    ref = reference_outputs(state.slice(good))
    forces, _, states = _outputs(tmp_path / 'out')
    assert_close(forces, ref['force'], atol=1e-12, what='forces of the valid setpoints')
    assert states['stamp_ns'].tolist() == stamps[good].tolist()


def test_validation_rules(tmp_path):
    """Each rule of the node: frame, joints, empty arrays (zero motion), consistency."""
    stamps, state = general_setpoints(3)
    h = 0.8
    enc, paths = setpoint.setpoint_encoder(with_motion=False)
    r = enc.encode({paths[('transforms', 'lower_platform')]: (
        np.hstack([state.position[:1], [[0, 0, 0, 1]]]), '<f8'),
        paths[('transforms', 'upper_platform')]: (
        np.hstack([state.position[:1] + [0, 0, h], state.quaternion[:1]]), '<f8')}, 1)
    from test_bag_cdr import _arrays
    sp, rej = setpoint.decode(_arrays([r[0].tobytes()]), 0, h)
    assert rej == [] and len(sp) == 1
    assert not sp.state.velocity.any() and not sp.state.angular_acceleration.any()
    # upper platform not above G, lower platform rotated, lower angular velocity
    bad = []
    for tweak in ('upper_z', 'lower_rot', 'lower_w', 'upper_v'):
        enc2, p2 = setpoint.setpoint_encoder()
        lt = np.hstack([state.position[:1], [[0, 0, 0, 1.0]]])
        ut = np.hstack([state.position[:1] + [0, 0, h], state.quaternion[:1]])
        lv = np.zeros((1, 6))
        uv = np.zeros((1, 6))
        if tweak == 'upper_z':
            ut[0, 2] += 1e-3
        elif tweak == 'lower_rot':
            lt[0, 3:] = [0.0, 0.0, np.sin(0.01), np.cos(0.01)]
        elif tweak == 'lower_w':
            lv[0, 5] = 0.1
        else:
            uv[0, 0] = 0.1
        bad.append(enc2.encode({p2[('transforms', 'lower_platform')]: (lt, '<f8'),
                                p2[('transforms', 'upper_platform')]: (ut, '<f8'),
                                p2[('velocities', 'lower_platform')]: (lv, '<f8'),
                                p2[('velocities', 'upper_platform')]: (uv, '<f8')},
                               1)[0].tobytes())
    sp, rej = setpoint.decode(_arrays(bad), 0, h)
    assert len(sp) == 0
    reasons = dict(rej)
    assert 'transforms[1].translation' in reasons[0] and '(0, 0, h)' in reasons[0]
    assert 'only translates' in reasons[1] and 'transforms[0].rotation' in reasons[1]
    assert 'velocities[0].angular' in reasons[2]
    assert 'velocities[1].linear' in reasons[3] and 'must equal' in reasons[3]


def test_rosbags_written_bag_is_processed(tmp_path):
    """A bag written by rosbags (rosbag2 version 9, MCAP storage) reads and processes."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    stamps, state = general_setpoints(120)
    rows = setpoint.encode_setpoints(stamps, state, 0.8)
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / 'rb', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/setpoint', setpoint.SETPOINT_TYPE, typestore=ts)
        other = w.add_connection('/chatter', 'std_msgs/msg/String', typestore=ts)
        for i, s in enumerate(stamps):
            w.write(conn, int(s), rows[i].tobytes())
            if i % 10 == 0:
                w.write(other, int(s), ts.serialize_cdr(
                    ts.types['std_msgs/msg/String'](data=f'hi {i}'), 'std_msgs/msg/String'))
    rep = process.process_bag(tmp_path / 'rb', tmp_path / 'out', default_model())
    assert (rep.total, rep.processed) == (120, 120)
    ref = reference_outputs(state)
    forces, _, _ = _outputs(tmp_path / 'out')
    assert_close(forces, ref['force'], atol=1e-12, what='forces from a rosbags bag')


def _topics_bag(tmp_path):
    w = BagWriter(tmp_path / 'other')
    t = w.add_topic('/setpoint', 'std_msgs/msg/Float64MultiArray')
    c = w.add_topic('/chatter', 'std_msgs/msg/String')
    w.write(t, 1, cdr.serialize(cdr.FLOAT64_MULTI_ARRAY, {'layout': {'dim': [],
                                                                       'data_offset': 0},
                                                            'data': [1.0]}))
    w.write(c, 2, b'\x00\x01\x00\x00\x03\x00\x00\x00hi\x00')
    return w.close()


def test_bad_input_one_line_errors(general_bag, tmp_path):
    bag, _, _ = general_bag
    p = run_cli('process', tmp_path / 'missing', '-o', tmp_path / 'o1')
    assert_one_line_error(p, 'missing', 'no such bag')
    other = _topics_bag(tmp_path)
    p = run_cli('process', other, '-o', tmp_path / 'o2', '--setpoint-topic', '/sp')
    assert_one_line_error(p, 'no topic /sp', '/setpoint (std_msgs/msg/Float64MultiArray, 1)',
                          '/chatter (std_msgs/msg/String, 1)')
    p = run_cli('process', other, '-o', tmp_path / 'o3')
    assert_one_line_error(p, 'topic /setpoint has type std_msgs/msg/Float64MultiArray',
                          'expected trajectory_msgs/msg/MultiDOFJointTrajectory')
    p = run_cli('process', bag, '-o', bag)
    assert_one_line_error(p, 'is, or is inside, the input')
    p = run_cli('process', bag, '-o', tmp_path / 'o5')
    assert p.returncode == 0, p.stderr
    p = run_cli('process', bag, '-o', tmp_path / 'o5')
    assert_one_line_error(p, 'exists already')
    p = run_cli('process', bag, '-o', tmp_path / 'o4', '-p', 'geometry.h:=-1.0')
    assert p.returncode == 2 and 'geometry.h' in p.stderr
    p = run_cli('info', tmp_path)
    assert_one_line_error(p, 'not a bag')
    for name in ('o1', 'o2', 'o3', 'o4'):
        assert not (tmp_path / name).exists()
    assert not [x for x in os.listdir(tmp_path) if 'partial' in x]


def _copy_bag(src, dst):
    shutil.copytree(src, dst)
    os.rename(dst / f'{src.name}_0.mcap', dst / f'{dst.name}_0.mcap')
    meta = (dst / 'metadata.yaml').read_text().replace(f'{src.name}_0.mcap',
                                                        f'{dst.name}_0.mcap')
    (dst / 'metadata.yaml').write_text(meta)
    return dst, dst / f'{dst.name}_0.mcap'


@pytest.mark.parametrize('damage', ['header', 'chunk_bytes', 'magic', 'metadata'])
def test_corrupt_mcap_fails_cleanly(general_bag, tmp_path, damage):
    bag, _, _ = general_bag
    d, f = _copy_bag(bag, tmp_path / 'bad')
    data = bytearray(f.read_bytes())
    if damage == 'header':
        f.write_bytes(data[:20])
        needles = ('truncated MCAP', 'inside its header')
    elif damage == 'chunk_bytes':
        # the first chunk's compressed payload starts after its 9 + 37 + 4 + 4 + 8 byte header
        first_chunk = 8 + 9 + struct.unpack_from('<Q', data, 9)[0]
        pos = first_chunk + 9 + 8 * 3 + 4 + 4 + 4 + 8 + 40
        data[pos:pos + 16] = b'\xff' * 16
        f.write_bytes(data)
        needles = ('corrupt MCAP', 'chunk at byte')
    elif damage == 'magic':
        data[:4] = b'GARB'
        f.write_bytes(data)
        needles = ('not an MCAP file',)
    else:
        (d / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed')
        needles = ('metadata.yaml', 'not valid YAML')
    p = run_cli('process', d, '-o', tmp_path / 'out')
    assert_one_line_error(p, str(d), *needles)
    assert not (tmp_path / 'out').exists()
    assert not [x for x in os.listdir(tmp_path) if 'partial' in x]


def test_reader_errors_are_typed(general_bag, tmp_path):
    bag, _, _ = general_bag
    with pytest.raises(BagNotFoundError):
        BagReader(tmp_path / 'nope')
    with BagReader(bag) as r, pytest.raises(TopicError, match='/x'):
        r.topic('/x')
    with pytest.raises(BagExistsError):
        BagWriter(bag)
    with pytest.raises(BagFormatError):
        d, f = _copy_bag(bag, tmp_path / 'cut')
        f.write_bytes(f.read_bytes()[:20])
        BagReader(d)


def test_progress_bar_only_on_a_terminal(general_bag, tmp_path):
    import io

    class Tty(io.StringIO):
        def isatty(self):
            return True
    bag, _, _ = general_bag
    tty = Tty()
    process.process_bag(bag, tmp_path / 'a', default_model(), stderr=tty)
    assert '\r[' in tty.getvalue() and '301/301 setpoints' in tty.getvalue()
    plain = io.StringIO()
    process.process_bag(bag, tmp_path / 'b', default_model(), stderr=plain)
    assert plain.getvalue() == ''


def test_process_does_not_need_rclpy(tmp_path):
    """With the numpy codec, process never imports rclpy (nor does the CLI's parser)."""
    import subprocess
    import sys
    code = ('import sys\n'
            'from hybrid_robot_dynamics.cli import main\n'
            f'rc = main(["process", {str(FIXTURE_SETPOINTS)!r}, "-o", {str(tmp_path / "o")!r}])\n'
            'assert rc == 0, rc\n'
            'assert not [m for m in sys.modules if m.startswith("rclpy")], "rclpy imported"\n')
    p = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr


LIMITS = ('-p', 'limits.max_force:=[80.0]')  # the general scenario needs up to ~102.5 N


def test_limits_reject_like_the_node(general_bag, tmp_path):
    from hybrid_robot_dynamics.dynamics import inverse_dynamics_one
    from hybrid_robot_dynamics.limits import check_limits_one
    bag, stamps, state = general_bag
    model = default_model().with_overrides({'limits.max_force': [80.0]})
    viol = [check_limits_one(model, inverse_dynamics_one(
        model, *(getattr(state, f)[i] for f in state.FIELDS))) for i in range(len(state))]
    bad = [i for i, v in enumerate(viol) if v is not None]
    good = np.array([i for i, v in enumerate(viol) if v is None])
    assert 50 < len(bad) < 250
    p = run_cli('process', bag, '-o', tmp_path / 'out', '--csv', tmp_path / 'o.csv', *LIMITS)
    assert p.returncode == 0, p.stderr
    assert f'processed {len(good)} of 301' in p.stdout
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f'warning: rejected {len(bad)} setpoint(s)')
    assert f'#{bad[0]}: {viol[bad[0]].describe()}' in err[0], err[0]
    ref = reference_outputs(state, model)
    forces, powers, states = _outputs(tmp_path / 'out')
    assert_close(forces, ref['force'][good], atol=1e-12, what='forces within the limit')
    assert states['stamp_ns'].tolist() == stamps[good].tolist()
    assert_close(_locks(tmp_path / 'out')['wrench'][:, 5], ref['lock_torque'][good],
                 atol=1e-12, what='lock torque within the limit')
    _, table = read_csv(str(tmp_path / 'o.csv'))
    assert len(table) == len(good)


def test_limits_clamp_like_the_node(general_bag, tmp_path):
    from hybrid_robot_dynamics.limits import clamp_forces
    bag, stamps, state = general_bag
    model = default_model().with_overrides({'limits.max_force': [80.0]})
    rep = process.process_bag(bag, tmp_path / 'out', model, csv=tmp_path / 'o.csv',
                              on_violation='clamp')
    assert (rep.total, rep.processed, rep.rejected) == (301, 301, 0)
    ref = reference_outputs(state, model)
    clamped = np.array([clamp_forces(model, tuple(f)) for f in ref['force']])
    n_clamped = int((np.abs(ref['force']) > 80.0).any(axis=1).sum())
    assert rep.clamped == n_clamped > 50
    assert 'clamped the forces of' in rep.summary()
    forces, powers, states = _outputs(tmp_path / 'out')
    assert np.abs(forces).max() == 80.0
    assert_close(forces, clamped, atol=1e-12, what='clamped forces')
    assert_close(powers, clamped * ref['velocity'], atol=1e-12, what='clamped powers')
    assert_close(states['effort'], clamped, atol=1e-12, what='clamped effort')
    assert_close(states['position'], ref['displacement'], atol=1e-12, what='positions')
    assert_close(_locks(tmp_path / 'out')['wrench'][:, 5], ref['lock_torque'], atol=1e-12,
                 what='lock torque (not clamped)')
    _, table = read_csv(str(tmp_path / 'o.csv'))
    assert_close(table[:, 13:19], clamped, atol=1e-12, what='csv clamped forces')
    assert_close(table[:, 25], ref['lock_torque'], atol=1e-12, what='csv tau_lock')
    # the CLI: -p limits.on_violation:=clamp (a node parameter) is taken
    p = run_cli('process', bag, '-o', tmp_path / 'cli', *LIMITS,
                '-p', 'limits.on_violation:=clamp')
    assert p.returncode == 0, p.stderr
    assert 'processed 301 of 301' in p.stdout
    assert p.stderr.startswith(f'warning: clamped the forces of {n_clamped} setpoint(s)')
    assert_close(_outputs(tmp_path / 'cli')[0], clamped, atol=1e-12, what='CLI clamp')


def test_node_parameters_on_the_command_line(general_bag, tmp_path):
    bag, _, _ = general_bag
    p = run_cli('process', bag, '-o', tmp_path / 'o1', '-p', 'limits.on_violation:=ignore')
    assert_one_line_error(p, 'limits.on_violation', 'ignore')
    p = run_cli('process', bag, '-o', tmp_path / 'o2', '-p', 'base_frame:=map',
                '--base-frame', 'odom')
    assert_one_line_error(p, '--base-frame', 'base_frame')
    p = run_cli('process', bag, '-o', tmp_path / 'o3', '-p', 'base_frame:=map')
    assert_one_line_error(p, 'all 301 setpoints', "header.frame_id: expected 'map'")
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    limits:\n      max_force: [80.0]\n'
                      '      on_violation: clamp\n')
    p = run_cli('process', bag, '-o', tmp_path / 'o4', '--params', params)
    assert p.returncode == 0 and 'processed 301 of 301' in p.stdout, p.stderr
    assert 'clamped the forces' in p.stderr
    p = run_cli('process', bag, '-o', tmp_path / 'o5', '--params', params,
                '-p', 'limits.on_violation:=reject')
    assert p.returncode == 0 and 'warning: rejected' in p.stderr, p.stderr
    for name in ('o1', 'o2', 'o3'):
        assert not (tmp_path / name).exists()


@pytest.mark.parametrize('case', ['only_chunk_cut', 'no_messages', 'all_rejected'])
def test_a_run_that_computes_nothing_fails_in_one_line(tmp_path, case):
    """Nothing to compute is a failure: one line that says why, exit status 2, nothing at
    the outputs (no empty bag, no header-only CSV)."""
    stamps, state = general_setpoints(30)
    if case == 'no_messages':
        w = BagWriter(tmp_path / 'in')
        w.add_topic('/setpoint', setpoint.SETPOINT_TYPE)
        bag = w.close()
        needles = ('no setpoint computed', '0 messages on /setpoint')
    else:
        bag = write_setpoint_bag(tmp_path / 'in', stamps, state)
        needles = ('no setpoint computed',)
        if case == 'only_chunk_cut':
            f = bag / 'in_0.mcap'
            data = f.read_bytes()
            with BagReader(bag) as r:
                (ref,) = r.files[0].chunks
            f.write_bytes(data[:ref.offset + 200])        # inside its only chunk
            needles += ('0 messages on /setpoint', 'metadata.yaml lists 30',
                        'truncated MCAP')
        else:
            needles += ('all 30 setpoints on /setpoint were rejected', '#0: header.frame_id')
    args = ['-p', 'base_frame:=map'] if case == 'all_rejected' else []
    p = run_cli('process', bag, '-o', tmp_path / 'out', '--csv', tmp_path / 'o.csv', *args)
    assert_one_line_error(p, str(bag), *needles)
    assert sorted(os.listdir(tmp_path)) == ['in'], os.listdir(tmp_path)
