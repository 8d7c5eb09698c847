"""Fuzz: 10,000 random and malformed setpoints (seeded) into the running node. It must not
crash, every output it publishes must be six finite values, and it must still serve a good
setpoint afterwards.

Nothing may be lost, so the counts are exact: the node keeps the last 100 setpoints it has not
taken yet (reliable, keep last 100), so an unpaced stream loses setpoints by design whenever
the node falls behind (on a busy machine, about half of 10,000 sent at 2 kHz). The test sends
them in windows of WINDOW, each closed by a good setpoint of its own stamp, and sends the next
window only once that one's output has arrived: the node has then taken everything before it,
and a window never overflows its queue. Then the node must have received every setpoint sent,
and the test every output the node says it published."""

from __future__ import annotations

import copy
import math
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

import ros_helpers as rh
from hybrid_robot_dynamics import inverse_dynamics_one, scenario_state
import msg_helpers as conv
from ros_helpers import MODEL, SAMPLES, close, diag_value

N_FUZZ = 10_000
SEED = 20170613
WINDOW = 90
"""Fuzz setpoints per window; with its closing setpoint within the node's queue of 100."""
SPECIALS = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 0.0, 1e-7, 1.0)
NAMES = ('lower_platform', 'upper_platform', 'gripper', '', 'Lower_Platform')


def _valid_points(rng, n):
    t = rng.uniform(0.0, 3.0, n)
    scen = ('general', 'vertical_yaw', 'x_roll')[int(rng.integers(3))]
    state = scenario_state(scen, np.sort(t), MODEL.h)
    return conv.state_points(state, MODEL.h, dynamic=bool(rng.random() < 0.8), times=t)


def _corrupt_value(rng, point):
    """Set one random number of a point to a random special or large value."""
    arrays = [a for a in (point.transforms, point.velocities, point.accelerations) if a]
    arr = arrays[int(rng.integers(len(arrays)))]
    item = arr[int(rng.integers(len(arr)))]
    parts = ('translation', 'rotation') if hasattr(item, 'translation') else ('linear',
                                                                             'angular')
    vec = getattr(item, parts[int(rng.integers(2))])
    comps = ('x', 'y', 'z', 'w') if hasattr(vec, 'w') else ('x', 'y', 'z')
    c = comps[int(rng.integers(len(comps)))]
    if rng.random() < 0.5:
        value = SPECIALS[int(rng.integers(len(SPECIALS)))]
    else:
        value = float(rng.normal() * 10.0 ** rng.uniform(-8, 3))
    setattr(vec, c, value)


def fuzz_message(rng, k):
    n = 1 if rng.random() < 0.85 else int(rng.integers(2, 5))
    points = _valid_points(rng, n)
    msg = conv.setpoint_message(points, 'base_link', Time(sec=5000 + k // 1000,
                                                          nanosec=k % 1000))
    kind = rng.random()
    if kind < 0.25:
        return msg  # valid (or out of workspace, rarely)
    if kind < 0.40:
        # small perturbations: near the tolerances, sometimes outside the workspace
        p = msg.points[int(rng.integers(len(msg.points)))]
        for tr in p.transforms:
            tr.translation.z += float(rng.normal() * 10.0 ** rng.uniform(-9, 0))
        return msg
    if kind < 0.65:
        for _ in range(int(rng.integers(1, 4))):
            _corrupt_value(rng, msg.points[int(rng.integers(len(msg.points)))])
        return msg
    if kind < 0.75:
        msg.joint_names = [NAMES[int(rng.integers(len(NAMES)))]
                           for _ in range(int(rng.integers(0, 4)))]
        return msg
    if kind < 0.85:
        p = msg.points[int(rng.integers(len(msg.points)))]
        arr = (p.transforms, p.velocities, p.accelerations)[int(rng.integers(3))]
        if arr and rng.random() < 0.5:
            arr.pop()
        else:
            arr.append(copy.deepcopy(p.transforms[0]) if arr is p.transforms
                       else conv.Twist())
        return msg
    if kind < 0.90:
        msg.header.frame_id = ('world', '', 'base_link ', 'BASE_LINK')[int(rng.integers(4))]
        return msg
    if kind < 0.95:
        msg.points = []
        return msg
    # random quaternions (mostly non-unit) on either platform
    p = msg.points[0]
    r = p.transforms[int(rng.integers(2))].rotation
    r.x, r.y, r.z, r.w = (float(v) for v in rng.normal(size=4))
    return msg


def _finite6(values):
    return len(values) == 6 and all(math.isfinite(v) for v in values)


@pytest.fixture(scope='module')
def setup():
    with rh.RosSide('test_node_fuzz') as side:
        proc = rh.Process('inverse_dynamics_node')
        deep = QoSProfile(depth=N_FUZZ + 1000)
        subs = [side.subscribe(Float64MultiArray, 'actuator_forces', deep),
                side.subscribe(Float64MultiArray, 'actuator_powers', deep),
                side.subscribe(JointState, 'actuator_states', deep),
                side.subscribe(JointTrajectory, 'actuator_trajectory', deep),
                side.subscribe(DiagnosticArray, '/diagnostics')]
        pub = side.node.create_publisher(MultiDOFJointTrajectory, 'setpoint', 100)
        try:
            rh.wait_until(lambda: pub.get_subscription_count() >= 1
                          and all(s.get_publisher_count() >= 1 for s in subs),
                          rh.START_TIMEOUT_S, 'the node to match')
            yield side, proc, pub
        finally:
            alive = proc.alive()
            rh.assert_clean_exit(proc, proc.stop())
            assert alive, 'the node died during the fuzz test'


def _good(sec):
    return conv.setpoint_message([conv.setpoint_point(*SAMPLES[3], MODEL.h)], 'base_link',
                                 Time(sec=sec, nanosec=1))


def _served(side, msg, start, timeout=rh.WAIT_S):
    """Wait for the output of the good setpoint ``msg`` on actuator_states from ``start``."""
    return side.wait_message('actuator_states', lambda m: m.header.stamp == msg.header.stamp,
                             start, timeout, f'the output of the setpoint stamped '
                             f'{msg.header.stamp.sec} s')


def _counts(side):
    """(received, accepted, rejected) from the first diagnostics the node stamps after now
    (the node's clock is this machine's system clock): with nothing sent meanwhile, what it
    has taken so far (a diagnostics message still in flight from before is passed over)."""
    now_ns = time.time_ns()
    diag = side.wait_message(
        '/diagnostics', lambda m: m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        > now_ns, 0, 5.0, 'diagnostics stamped after the last output')
    return tuple(int(diag_value(diag, k)) for k in ('setpoints received',
                                                    'setpoints accepted', 'rejection count'))


def test_fuzz(setup):
    side, proc, pub = setup
    rng = np.random.default_rng(SEED)
    messages = [fuzz_message(rng, k) for k in range(N_FUZZ)]
    # a good setpoint gets through (the match is complete on both ends; bounded: 50 x 0.2 s)
    for i in range(50):
        first = _good(90_000 + i)
        pub.publish(first)
        try:
            _served(side, first, 0, 0.2)
            break
        except pytest.fail.Exception:
            continue
    else:
        pytest.fail(f'no good setpoint got through within 10 s (load average {rh.load()})')
    rh.wait_until(lambda: side.count('actuator_forces') == side.count('actuator_states'),
                  rh.WAIT_S, 'the outputs of the first good setpoints')
    received0, accepted0, rejected0 = _counts(side)
    n0 = side.count('actuator_forces')
    windows = 0
    for start in range(0, N_FUZZ, WINDOW):
        for msg in messages[start:start + WINDOW]:
            pub.publish(msg)
        closing = _good(100_000 + windows)
        s0 = side.count('actuator_states')
        pub.publish(closing)
        windows += 1
        assert proc.alive(), f'the node died after setpoint {start + WINDOW}'
        # still serving: the window's good setpoint is computed
        st = _served(side, closing, s0)
        close(st.effort, inverse_dynamics_one(MODEL, *SAMPLES[3]).force, what='after fuzz')
    rh.wait_until(lambda: side.count('actuator_forces') == side.count('actuator_powers')
                  == side.count('actuator_states'), rh.WAIT_S, 'output counts to agree')
    received, accepted, rejected = _counts(side)
    outputs = side.count('actuator_forces') - n0
    print(f'fuzz: {received - received0} setpoints received, {rejected - rejected0} '
          f'rejected, {outputs} outputs, load average {rh.load()}')
    assert received - received0 == N_FUZZ + windows, \
        f'the node received {received - received0} of {N_FUZZ + windows} setpoints sent ' \
        f'(windows of {WINDOW + 1}: none may be lost)'
    assert (accepted - accepted0) + (rejected - rejected0) == N_FUZZ + windows, \
        f'accepted {accepted - accepted0} + rejected {rejected - rejected0} != received'
    assert outputs == accepted - accepted0, \
        f'{outputs} outputs arrived, the node accepted {accepted - accepted0} setpoints ' \
        f'(DDS reported {side.lost["actuator_forces"]} lost)'
    assert outputs - windows > 1000, f'only {outputs - windows} outputs for {N_FUZZ} setpoints'
    assert rejected - rejected0 > N_FUZZ // 4, f'only {rejected - rejected0} rejections'
    forces = side.messages('actuator_forces')
    for key in ('actuator_forces', 'actuator_powers'):
        bad = [m.data.tolist() for m in side.messages(key) if not _finite6(m.data)]
        assert not bad, f'{key}: {len(bad)} outputs not six finite values, e.g. {bad[0]}'
    for m in side.messages('actuator_states'):
        assert len(m.name) == 6
        assert _finite6(m.position) and _finite6(m.velocity) and _finite6(m.effort), m
    for m in side.messages('actuator_trajectory'):
        for p in m.points:
            assert _finite6(p.positions) and _finite6(p.velocities) and _finite6(p.effort), m
    assert len(forces) == side.count('actuator_states')
