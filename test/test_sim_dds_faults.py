"""The simulated robot and the actuator controller as installed executables over DDS: bad
commands and inputs refused with diagnostics, divergence reported, the control law checked
against its formula, stale inputs, parameters validated whole, and SIGINT of one process of the
loop leaving the others running and reporting the stale input."""

from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest
import ros_helpers as rh
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from hybrid_robot_dynamics import default_model, inverse_dynamics_one
from hybrid_robot_dynamics.interface import ACTUATOR_NAMES
from hybrid_robot_dynamics.params import CONTROLLER_PARAMETERS, defaults

WAIT_S = 15.0
MODEL = default_model()
HOME = (0.0, 0.0, MODEL.h)
STATIC = np.asarray(inverse_dynamics_one(MODEL, HOME, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                         (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0),
                                         (0.0, 0.0, 0.0)).force)


def status_of(arr: DiagnosticArray, suffix: str):
    for st in arr.status:
        if st.name.endswith(suffix):
            return st
    return None


def values(st) -> dict[str, str]:
    return {kv.key: kv.value for kv in st.values}


def wait_diag(side, suffix, predicate, start, what, timeout=WAIT_S):
    """The first diagnostic status named ``...suffix`` from inbox index ``start`` for which
    ``predicate(status, values)`` holds."""
    def ok(arr):
        st = status_of(arr, suffix)
        return st is not None and predicate(st, values(st))
    arr = side.wait_message('/diagnostics', ok, start, timeout, what)
    st = status_of(arr, suffix)
    return st, values(st)


@pytest.fixture(scope='module')
def side():
    with rh.RosSide('test_sim_dds_faults') as side:
        side.subscribe(DiagnosticArray, '/diagnostics', qos=1000)
        side.subscribe(JointState, 'joint_states', qos=1000)
        side.subscribe(Float64MultiArray, 'actuator_commands', qos=1000)
        side.subscribe(PoseArray, 'platform_poses', qos=100)
        side.subscribe(MarkerArray, 'robot_markers', qos=100)
        yield side


def command(values_):
    return Float64MultiArray(data=[float(v) for v in values_])


def test_bad_commands_refused_last_good_held_and_divergence_reported(side):
    pub = side.node.create_publisher(Float64MultiArray, 'actuator_commands', 10)
    sim = rh.Process('hybrid_robot_sim')
    try:
        rh.wait_node(side, 'hybrid_robot_sim', sim)
        rh.wait_until(lambda: pub.get_subscription_count() >= 1, WAIT_S, 'the sim to match')
        side.wait_count('joint_states', side.count('joint_states') + 5, WAIT_S,
                        'while the robot waits for its first command')
        d0 = side.count('/diagnostics')
        pub.publish(command(STATIC))
        js0 = side.count('joint_states')
        side.wait_message('joint_states', lambda m: np.allclose(m.effort, STATIC, rtol=0,
                                                                atol=0.0), js0, WAIT_S,
                          'the good command applied')
        wait_diag(side, 'simulated robot', lambda st, kv: kv['state'] == 'running', d0,
                  'running after the first command')
        # poses in base_link: G at home, H = G + (0, 0, h), level; markers: base, platforms
        # and six legs, the lower legs (pushing) red, the upper legs (pulling) blue
        poses = side.wait_count('platform_poses', 1, WAIT_S)[-1]
        assert poses.header.frame_id == 'base_link' and len(poses.poses) == 2
        lo, up = poses.poses
        np.testing.assert_allclose([lo.position.x, lo.position.y, lo.position.z], HOME,
                                   atol=1e-6)
        np.testing.assert_allclose([up.position.x, up.position.y, up.position.z],
                                   (0.0, 0.0, 2 * MODEL.h), atol=1e-6)
        np.testing.assert_allclose([up.orientation.x, up.orientation.y, up.orientation.z,
                                    up.orientation.w], (0.0, 0.0, 0.0, 1.0), atol=1e-6)
        markers = side.wait_message('robot_markers', lambda m: any(
            mk.ns == 'leg_A' and mk.color.r > mk.color.b for mk in m.markers), 0, WAIT_S,
            'markers with the command applied').markers
        by_ns = {mk.ns: mk for mk in markers}
        assert set(by_ns) == {'base', 'lower_platform', 'upper_platform'} | {
            f'leg_{leg}' for leg in 'ABCDEF'}
        for leg in 'ABC':
            assert by_ns[f'leg_{leg}'].color.r > by_ns[f'leg_{leg}'].color.b
        for leg in 'DEF':
            assert by_ns[f'leg_{leg}'].color.b > by_ns[f'leg_{leg}'].color.r
        assert all(len(by_ns[f'leg_{leg}'].points) == 2 for leg in 'ABCDEF')
        bad = [([math.nan] + list(STATIC[1:]), 'actuator_commands.data[0]', 'not finite'),
               (list(STATIC[:5]), 'actuator_commands.data', 'got 5 values'),
               (list(STATIC) + [1.0], 'actuator_commands.data', 'got 7 values'),
               (list(STATIC[:3]) + [math.inf] + list(STATIC[4:]), 'actuator_commands.data[3]',
                'not finite'),
               (list(STATIC[:5]) + [2e9], 'actuator_commands.data[5]', 'beyond')]
        for k, (data, field, reason) in enumerate(bad, start=1):
            d0 = side.count('/diagnostics')
            js0 = side.count('joint_states')
            pub.publish(command(data))
            st, kv = wait_diag(side, 'simulated robot',
                               lambda st, kv, k=k: kv['commands refused'] == str(k), d0,
                               f'refusal {k} counted')
            assert st.level == DiagnosticStatus.WARN, st.message
            assert kv['last refusal field'] == field, kv
            assert reason in kv['last refusal reason'], kv
            assert 'command refused' in st.message
            # the last good command is held, the state stays finite
            after = side.wait_count('joint_states', js0 + 20, WAIT_S)[js0:]
            for m in after:
                assert list(m.effort) == list(STATIC), f'held command changed: {m.effort}'
                assert np.isfinite(m.position).all() and np.isfinite(m.velocity).all()
        assert kv['commands received'] == str(1 + len(bad))
        # a command that throws the robot apart: divergence is reported, the node stays up
        d0 = side.count('/diagnostics')
        pub.publish(command([1e9, -1e9, 1e9, -1e9, 1e9, -1e9]))
        st, kv = wait_diag(side, 'simulated robot',
                           lambda st, kv: st.level == DiagnosticStatus.ERROR, d0,
                           'an ERROR after the divergence')
        assert kv['state'] == 'diverged' and kv['divergence'], kv
        assert 'diverged' in st.message
        # nothing more is published from the diverged plant; the node answers on. A state
        # published just before the divergence may be delivered after the ERROR (two topics,
        # no order between them; this side's executor takes /diagnostics first): count from
        # the next diagnostics on, a settle later
        d1 = side.count('/diagnostics')
        wait_diag(side, 'simulated robot', lambda st, kv: kv['state'] == 'diverged', d1,
                  'diagnostics after the divergence', timeout=3.0)
        time.sleep(0.2)
        n = side.count('joint_states')
        d2 = side.count('/diagnostics')
        wait_diag(side, 'simulated robot', lambda st, kv: kv['state'] == 'diverged', d2,
                  'diagnostics later', timeout=3.0)
        assert side.count('joint_states') == n
        assert sim.alive()
    finally:
        side.node.destroy_publisher(pub)
        rc = sim.stop()
    rh.assert_clean_exit(sim, rc)


def joint_state(stamp_ns, pos, vel, eff=None, names=ACTUATOR_NAMES):
    m = JointState()
    m.header.stamp.sec = stamp_ns // 1_000_000_000
    m.header.stamp.nanosec = stamp_ns % 1_000_000_000
    m.name = list(names)
    m.position = [float(x) for x in pos]
    m.velocity = [float(x) for x in vel]
    if eff is not None:
        m.effort = [float(x) for x in eff]
    return m


def test_controller_law_stale_reference_and_bad_inputs(side):
    """The command is f + kp (lambda_ref - lambda) + kd (v_ref - v), clipped, computed here
    from the formula; inputs in any name order; bad inputs refused; a stale reference gives
    the pd_hold command (v_ref = 0)."""
    kp = np.array([1000.0, 2000.0, 3000.0, 4000.0, 5000.0, 6000.0])
    kd = 50.0
    ctl = rh.Process('actuator_controller', params=False, ros_args=(
        '-p', f'kp:={kp.tolist()}', '-p', f'kd:=[{kd}]', '-p', 'max_effort:=[500.0]',
        '-p', 'input_timeout_s:=0.3'))
    ref_pub = side.node.create_publisher(JointState, 'actuator_states', 10)
    meas_pub = side.node.create_publisher(JointState, 'joint_states', 10)
    rng = np.random.default_rng(7)
    try:
        rh.wait_node(side, 'actuator_controller', ctl)
        rh.wait_until(lambda: ref_pub.get_subscription_count() >= 1
                      and meas_pub.get_subscription_count() >= 1, WAIT_S, 'matches')
        rh.wait_until(lambda: any(p.node_name == 'actuator_controller' for p in
                                  side.node.get_publishers_info_by_topic(
                                      '/actuator_commands')), WAIT_S, 'command publisher')
        lam_ref, v_ref = rng.normal(0, 0.01, 6), rng.normal(0, 0.05, 6)
        f = rng.normal(0, 50.0, 6)
        lam, v = rng.normal(0, 0.01, 6), rng.normal(0, 0.05, 6)
        # a measurement before any reference: nothing is commanded
        c_start = c0 = side.count('actuator_commands')
        meas_pub.publish(joint_state(1, lam, v))
        rh.wait_until(lambda: side.count('joint_states') > 0, WAIT_S, 'own echo')
        # reference with the names reversed: reordered by name
        order = list(reversed(range(6)))
        ref_pub.publish(joint_state(2, lam_ref[order], v_ref[order], f[order],
                                    names=[ACTUATOR_NAMES[i] for i in order]))
        expected = np.clip(f + kp * (lam_ref - lam) + kd * (v_ref - v), -500.0, 500.0)
        for attempt in range(100):  # the reference may still be on its way: bounded retries
            meas_pub.publish(joint_state(3 + attempt, lam, v))
            try:
                rh.wait_until(lambda: side.count('actuator_commands') > c0, 0.1, 'a command')
                break
            except pytest.fail.Exception:
                continue
        cmd = np.array(side.messages('actuator_commands')[-1].data)
        assert cmd.shape == (6,)
        np.testing.assert_allclose(cmd, expected, rtol=1e-12, atol=1e-9)
        # bad reference (NaN) refused, counted, the good one still used
        d0 = side.count('/diagnostics')
        ref_pub.publish(joint_state(4, [math.nan] * 6, v_ref, f))
        st, kv = wait_diag(side, 'actuator controller',
                           lambda st, kv: kv['references refused'] == '1', d0, 'refusal')
        assert kv['last refusal field'] == 'actuator_states.position', kv
        bad_names = joint_state(5, lam, v, names=list(ACTUATOR_NAMES[:5]) + ['other'])
        d0 = side.count('/diagnostics')
        meas_pub.publish(bad_names)
        _, kv = wait_diag(side, 'actuator controller',
                          lambda st, kv: kv['measurements refused'] == '1', d0, 'refusal')
        assert 'missing actuator_F' in kv['last refusal reason'], kv
        c1 = side.count('actuator_commands')
        meas_pub.publish(joint_state(6, lam, v))
        cmd = np.array(side.wait_count('actuator_commands', c1 + 1, WAIT_S)[c1].data)
        np.testing.assert_allclose(cmd, expected, rtol=1e-12, atol=1e-9)
        # stale reference: WARN, and pd_hold: PD to the last reference with v_ref = 0
        d0 = side.count('/diagnostics')
        st, kv = wait_diag(side, 'actuator controller',
                           lambda st, kv: 'reference' in kv['stale input'], d0,
                           'the reference reported stale')
        assert st.level == DiagnosticStatus.WARN
        c2 = side.count('actuator_commands')
        meas_pub.publish(joint_state(7, lam, v))
        cmd = np.array(side.wait_count('actuator_commands', c2 + 1, WAIT_S)[c2].data)
        hold = np.clip(f + kp * (lam_ref - lam) + kd * (0.0 - v), -500.0, 500.0)
        np.testing.assert_allclose(cmd, hold, rtol=1e-12, atol=1e-9)
        for m in side.messages('actuator_commands', c_start):
            assert len(m.data) == 6 and np.isfinite(m.data).all()
    finally:
        side.node.destroy_publisher(ref_pub)
        side.node.destroy_publisher(meas_pub)
        rc = ctl.stop()
    rh.assert_clean_exit(ctl, rc)


def set_params(side, client, params):
    return side.call(client.set_parameters_atomically(params), what='set_parameters').result


def test_parameters_validated_whole(side):
    from rclpy.parameter_client import AsyncParameterClient
    sim = rh.Process('hybrid_robot_sim')
    ctl = rh.Process('actuator_controller')
    try:
        rh.wait_node(side, 'hybrid_robot_sim', sim)
        rh.wait_node(side, 'actuator_controller', ctl)
        sc = AsyncParameterClient(side.node, 'hybrid_robot_sim')
        cc = AsyncParameterClient(side.node, 'actuator_controller')
        assert sc.wait_for_services(timeout_sec=WAIT_S)
        assert cc.wait_for_services(timeout_sec=WAIT_S)
        r = set_params(side, sc, [Parameter('sim.payload_mass', value=-1.0)])
        assert not r.successful and 'sim.payload_mass' in r.reason and '-1' in r.reason, \
            r.reason
        # a batch with one bad value changes nothing
        r = set_params(side, sc, [Parameter('geometry.module_height', value=0.9),
                                  Parameter('sim.payload_mass', value=-1.0)])
        assert not r.successful and 'sim.payload_mass' in r.reason, r.reason
        got = side.call(sc.get_parameters(['geometry.module_height'])).values[0]
        assert got.double_value == 0.8
        # the whole new plant is validated: a step that does not divide the control period
        r = set_params(side, sc, [Parameter('sim.timestep', value=3e-4)])
        assert not r.successful and 'sim.control_period_s' in r.reason, r.reason
        r = set_params(side, sc, [Parameter('sim.integrator', value='Verlet')])
        assert not r.successful and 'sim.integrator' in r.reason, r.reason
        d0 = side.count('/diagnostics')
        r = set_params(side, sc, [Parameter('sim.payload_mass', value=2.0)])
        assert r.successful, r.reason
        wait_diag(side, 'simulated robot', lambda st, kv: kv['sim.payload_mass'] == '2', d0,
                  'the payload in the diagnostics')
        # controller
        r = set_params(side, cc, [Parameter('kp', value=[1.0, 2.0, 3.0])])
        assert not r.successful and 'kp' in r.reason and '3' in r.reason, r.reason
        # a wrong type is refused by rclpy's static typing before the node sees it
        r = set_params(side, cc, [Parameter('feedforward', value='yes')])
        assert not r.successful and 'BOOL' in r.reason, r.reason
        assert side.call(cc.get_parameters(['feedforward'])).values[0].bool_value is True
        r = set_params(side, cc, [Parameter('kd', value=[100.0]),
                                  Parameter('on_stale', value='drift')])
        assert not r.successful and 'on_stale' in r.reason, r.reason
        got = side.call(cc.get_parameters(['kd'])).values[0]
        assert list(got.double_array_value) == defaults(CONTROLLER_PARAMETERS)['kd']
        d0 = side.count('/diagnostics')
        r = set_params(side, cc, [Parameter('feedforward', value=False),
                                  Parameter('kd', value=[300.0])])
        assert r.successful, r.reason
        wait_diag(side, 'actuator controller',
                  lambda st, kv: kv['feedforward'] == 'false' and kv['kd (N s/m)'] == '300',
                  d0, 'the switched feedforward and kd in the diagnostics')
        assert sim.alive() and ctl.alive()
    finally:
        rcs = sim.stop(), ctl.stop()
    rh.assert_clean_exit(sim, rcs[0])
    rh.assert_clean_exit(ctl, rcs[1])


@pytest.mark.parametrize('name, args, needle', [
    ('hybrid_robot_sim', ('-p', 'sim.timestep:=-1.0'), 'sim.timestep'),
    ('hybrid_robot_sim', ('-p', 'sim.control_period_s:=0.00015'), 'sim.control_period_s'),
    ('actuator_controller', ('-p', 'kd:=[1.0, 2.0]'), 'kd'),
])
def test_bad_start_up_parameters_stop_with_one_line(name, args, needle):
    proc = rh.Process(name, ros_args=args)
    rc = proc.wait(rh.START_TIMEOUT_S)
    out, err = proc.output()
    assert rc == 1, f'{name} exited with {rc}\n{out}\n{err}'
    assert 'Traceback' not in err + out, err
    fatal = [line for line in (err + out).splitlines() if 'FATAL' in line]
    assert len(fatal) == 1 and needle in fatal[0], err


def test_sigint_of_one_process_leaves_the_others_running(side):
    """The whole loop (in lockstep, so that a loaded machine cannot break it; the setpoint
    publisher looping on sim time); Ctrl-C of the node, then of the controller: each exits
    cleanly, the rest keep running and report the stale input."""
    sim = rh.Process('hybrid_robot_sim', ros_args=('-p', 'sim.lockstep:=true'))
    node = rh.Process('inverse_dynamics_node')
    ctl = rh.Process('actuator_controller', ros_args=('-p', 'lockstep:=true'))
    pub = rh.Process('setpoint_publisher', ros_args=('-p', 'loop:=true',
                                                     '-p', 'use_sim_time:=true',
                                                     '-p', 'wait_for_subscribers:=1'))
    procs = (sim, node, ctl, pub)
    try:
        d0 = side.count('/diagnostics')
        wait_diag(side, 'actuator controller',
                  lambda st, kv: int(kv['commands published']) > 50, d0,
                  'the loop running', timeout=2 * rh.START_TIMEOUT_S)
        rh.assert_clean_exit(node, node.stop(signal.SIGINT))
        d0 = side.count('/diagnostics')
        st, _ = wait_diag(side, 'actuator controller',
                          lambda st, kv: 'reference' in kv['stale input'], d0,
                          'the controller reporting the stale reference')
        assert st.level == DiagnosticStatus.WARN and 'stale input' in st.message
        c0 = side.count('actuator_commands')
        side.wait_count('actuator_commands', c0 + 20, WAIT_S, 'pd_hold commands')
        assert sim.alive() and ctl.alive() and pub.alive()
        rh.assert_clean_exit(ctl, ctl.stop(signal.SIGINT))
        d0 = side.count('/diagnostics')
        st, _ = wait_diag(side, 'simulated robot',
                          lambda st, kv: kv['stale input'] == 'true', d0,
                          'the robot reporting the stale command')
        assert st.level == DiagnosticStatus.WARN and 'stale input' in st.message
        assert sim.alive() and pub.alive()
    finally:
        rcs = [(p, p.stop(signal.SIGINT)) for p in procs if p.returncode is None]
    for p, rc in rcs:
        rh.assert_clean_exit(p, rc)
