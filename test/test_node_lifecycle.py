"""Start-up with params files (integers converted, bad values stop the node with one line) and
clean shutdown on SIGINT / SIGTERM, idle and under a 1 kHz stream, with no traceback."""

from __future__ import annotations

import random
import signal
import time

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import parameter_value_to_python

import ros_helpers as rh
from hybrid_robot_dynamics import inverse_dynamics_one
from ros_helpers import MODEL, SAMPLES, close


@pytest.fixture(scope='module')
def side():
    with rh.RosSide('test_node_lifecycle') as side:
        yield side


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_idle_node_exits_cleanly(side, sig):
    proc = rh.Process('inverse_dynamics_node')
    rh.wait_node(side, 'inverse_dynamics', proc)
    rh.assert_clean_exit(proc, proc.stop(sig))


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_streaming_node_and_publisher_exit_cleanly(side, sig):
    from std_msgs.msg import Float64MultiArray
    key = f'forces_{sig.name}'
    sub = side.subscribe(Float64MultiArray, 'actuator_forces', key=key)
    node = rh.Process('inverse_dynamics_node', '--executor', 'single')  # default: events
    pub = rh.Process('setpoint_publisher', ros_args=('-p', 'loop:=true', '-p',
                                                     'rate_hz:=1000.0'))
    try:
        side.wait_count(key, 200, rh.START_TIMEOUT_S, 'from the 1 kHz stream')
        rh.assert_clean_exit(node, node.stop(sig))
        rh.assert_clean_exit(pub, pub.stop(sig))
    finally:
        node.kill()
        pub.kill()
        side.node.destroy_subscription(sub)


def write_params(tmp_path, body):
    path = tmp_path / 'params.yaml'
    path.write_text('/**:\n  ros__parameters:\n' + body)
    return path


def test_integers_in_params_file_are_converted(side, tmp_path):
    path = write_params(tmp_path, '    inertia:\n      lower_platform_mass: 6\n'
                                  '    gravity: [0, 0, -10]\n')
    with rh.running_node('test_node_lifecycle_ints', ros_args=('--params-file', str(path))
                         ) as link:
        client = rh.attach_parameter_client(link)
        names = ['inertia.lower_platform_mass', 'gravity']
        res = link.side.call(client.get_parameters(names))
        assert res.values[0].type == ParameterType.PARAMETER_DOUBLE
        assert res.values[1].type == ParameterType.PARAMETER_DOUBLE_ARRAY
        assert parameter_value_to_python(res.values[0]) == 6.0
        model = MODEL.with_overrides({'inertia.lower_platform_mass': 6.0,
                                      'gravity': [0.0, 0.0, -10.0]})
        link.model = model
        forces, _, _ = link.exchange(link.good(3))
        close(forces.data, inverse_dynamics_one(model, *SAMPLES[3]).force,
              what='forces with integer params-file values')
    out, err = link.proc.output()
    assert 'integer 6 taken as 6.0' in out + err


@pytest.mark.parametrize('body, words', [
    ('    inertia:\n      cylinder_mass: heavy\n', ['inertia.cylinder_mass', '2.0']),
    ('    inertia:\n      cylinder_mass: true\n', ['inertia.cylinder_mass', '2.0']),
    ('    inertia:\n      cylinder_mass: -1.0\n', ['inertia.cylinder_mass', '-1']),
    ('    geometry:\n      piston_length: 2.0\n', ['geometry.piston_length']),
    ('    gravity: [0, 0, -9.81]\n', ['decimal point']),
    ('    on_timeout: panic\n', ['on_timeout', 'panic']),
], ids=['string', 'bool', 'negative', 'piston_too_long', 'mixed_array', 'bad_choice'])
def test_bad_params_file_stops_with_one_line(tmp_path, body, words):
    path = write_params(tmp_path, body)
    proc = rh.Process('inverse_dynamics_node', ros_args=('--params-file', str(path)))
    rc = proc.wait(rh.START_TIMEOUT_S)
    out, err = proc.output()
    assert rc == 1, f'exit status {rc}\n{out}\n{err}'
    assert 'Traceback' not in out + err, out + err
    fatal = [line for line in (out + err).splitlines() if 'cannot start' in line]
    assert len(fatal) == 1, out + err
    for w in words:
        assert w in fatal[0], f'{w!r} not in {fatal[0]!r}'


def importing_numpy(pid: int) -> bool:
    """Whether process ``pid`` has loaded numpy's extension: it is past the interpreter's own
    start and importing its dependencies (before that moment no program can handle a
    signal: the system's default action applies)."""
    try:
        with open(f'/proc/{pid}/maps', encoding='utf-8', errors='replace') as fh:
            return '_multiarray_umath' in fh.read()
    except OSError:
        return False


@pytest.mark.parametrize('exe, starts', [('inverse_dynamics_node', 24),
                                         ('setpoint_publisher', 8)])
def test_signal_during_start_up_exits_cleanly(exe, starts):
    """SIGINT / SIGTERM at seeded delays over the first 0.3 s of start-up (imports of numpy
    and rclpy, rclpy.init, node construction, the first spins): every run exits 0 without a
    traceback. A signal is not sent before the process has begun importing numpy."""
    rng = random.Random(20260815)
    runs = []
    for i in range(starts):
        sig = (signal.SIGINT, signal.SIGTERM)[i % 2]
        delay = rng.uniform(0.0, 0.3)
        t0 = time.monotonic()
        proc = rh.Process(exe)
        rh.wait_until(lambda p=proc: importing_numpy(p.proc.pid) or not p.alive(),
                      rh.START_TIMEOUT_S, 'the node to begin importing numpy', poll=0.001)
        sent = max(delay, time.monotonic() - t0)
        time.sleep(max(0.0, t0 + delay - time.monotonic()))
        proc.proc.send_signal(sig)
        rc = proc.wait(rh.START_TIMEOUT_S)
        out, err = proc.output()
        runs.append((sig.name, round(sent, 3), rc))
        assert rc == 0 and 'Traceback' not in out + err, \
            f'{sig.name} after {sent:.3f} s: exit status {rc}\n{out}\n{err}\n' \
            f'(runs so far: {runs})'


def fatal_line(proc) -> str:
    rc = proc.wait(rh.START_TIMEOUT_S)
    out, err = proc.output()
    assert rc != 0, f'the node started (exit status {rc})\n{out}\n{err}'
    assert 'Traceback' not in out + err, out + err
    fatal = [line for line in (out + err).splitlines() if 'cannot start' in line]
    assert len(fatal) == 1, out + err
    return fatal[0]


@pytest.mark.parametrize('how', ['params_file', 'dash_p'])
def test_misspelled_parameter_is_refused(tmp_path, how):
    if how == 'params_file':
        path = write_params(tmp_path, '    inertia:\n      cylinder_mas: 2.0\n')
        ros_args = ('--params-file', str(path))
    else:
        ros_args = ('-p', 'inertia.cylinder_mas:=2.0')
    line = fatal_line(rh.Process('inverse_dynamics_node', ros_args=ros_args))
    assert "'inertia.cylinder_mas'" in line or 'inertia.cylinder_mas:' in line, line
    assert "did you mean 'inertia.cylinder_mass'" in line, line


def test_rclpy_parameters_are_accepted(side, tmp_path):
    path = write_params(tmp_path, '    use_sim_time: false\n'
                                  '    start_type_description_service: true\n')
    proc = rh.Process('inverse_dynamics_node', ros_args=('--params-file', str(path)))
    rh.wait_node(side, 'inverse_dynamics', proc)
    rh.assert_clean_exit(proc, proc.stop())
