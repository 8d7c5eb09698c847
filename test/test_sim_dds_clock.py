"""The installed ``hybrid_robot_sim`` in lockstep: ``/clock`` only moves forward, by exactly
the control period simulated, across live changes of ``sim.control_period_s``. Before, the
clock was ticks x the current period: after 0.2 s at 1 ms, a period of 1e-4 s sent it back to
0.02 s, and a period of 1 s forward to 207 s."""

from __future__ import annotations

import ros_helpers as rh
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

WAIT_S = 15.0
STATIC = [66.03125] * 3 + [-2.59351] * 3
# (control period s, physics step s, commands): each a whole number of steps within the bound
SEGMENTS = ((1e-3, 1e-4, 40), (1e-4, 1e-4, 40), (1e-2, 1e-4, 20), (1e-3, 1e-4, 20))


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_lockstep_clock_moves_forward_by_what_was_simulated_across_period_changes():
    from rclpy.parameter_client import AsyncParameterClient
    with rh.RosSide('test_sim_dds_clock') as side:
        side.subscribe(Clock, '/clock', qos=1000)
        side.subscribe(JointState, 'joint_states', qos=1000)
        pub = side.node.create_publisher(Float64MultiArray, 'actuator_commands', 10)
        sim = rh.Process('hybrid_robot_sim', ros_args=('-p', 'sim.lockstep:=true'))
        try:
            rh.wait_node(side, 'hybrid_robot_sim', sim)
            client = AsyncParameterClient(side.node, 'hybrid_robot_sim')
            assert client.wait_for_services(timeout_sec=WAIT_S)
            rh.wait_until(lambda: pub.get_subscription_count() >= 1, WAIT_S, 'the match')
            stepped = []  # (period ns, state stamp ns) of each command's step
            for period, dt, n in SEGMENTS:
                res = side.call(client.set_parameters_atomically(
                    [Parameter('sim.control_period_s', value=period),
                     Parameter('sim.timestep', value=dt)]), what='set the period').result
                assert res.successful, res.reason
                for _ in range(n):
                    j0 = side.count('joint_states')
                    pub.publish(Float64MultiArray(data=STATIC))
                    # one state per command (idle ticks may add states with the robot held)
                    msg = side.wait_message('joint_states', lambda m: list(m.effort) == STATIC,
                                            j0, WAIT_S, 'the state of the command')
                    stepped.append((round(period * 1e9), _ns(msg.header.stamp)))
            assert sim.alive()
        finally:
            side.node.destroy_publisher(pub)
            rc = sim.stop()
        rh.assert_clean_exit(sim, rc)
    clock = [_ns(m.clock) for m in side.messages('/clock')]
    deltas = [b - a for a, b in zip(clock, clock[1:])]
    assert all(d > 0 for d in deltas), \
        f'/clock went backwards or stood still: {[d for d in deltas if d <= 0][:5]}'
    periods = {round(p * 1e9) for p, _, _ in SEGMENTS}
    assert set(deltas) <= periods, \
        f'/clock moved by other than a control period: {sorted(set(deltas) - periods)[:5]} ns'
    # each command's state is stamped with the /clock published for its step, which is the
    # clock it was computed at plus its period (the first clock messages, published before
    # the match here, may be missing)
    where = {ns: i for i, ns in enumerate(clock)}
    for period_ns, stamp in stepped:
        assert stamp in where, f'state stamp {stamp} is not a /clock value'
        i = where[stamp]
        assert i == 0 or clock[i - 1] == stamp - period_ns, \
            f'the step to {stamp} ns moved the clock by {stamp - clock[i - 1]} ns, its ' \
            f'period is {period_ns} ns'
    assert len(stepped) == sum(n for _, _, n in SEGMENTS)
