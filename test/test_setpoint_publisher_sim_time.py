"""The installed ``setpoint_publisher`` on sim time, driven by a ``/clock`` this test publishes:
each setpoint is stamped with the clock's instant and carries the motion's sample of that
instant, also after the clock jumped by several periods at once (rcl's timer then fires once
and skips the missed periods). A lockstep loop does that to the publisher whenever it runs
without the publisher's consumer (an ``inverse_dynamics`` node restarting): with stamps that
fell behind the clock, the controller could never pair a reference with a state again."""

from __future__ import annotations

import time

import numpy as np
import ros_helpers as rh
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import MultiDOFJointTrajectory

from hybrid_robot_dynamics import default_model, scenario_state

WAIT_S = 15.0
H = default_model().h
PERIOD_NS = 1_000_000  # rate_hz 1000


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_stamps_follow_the_sim_clock_across_skipped_ticks():
    with rh.RosSide('test_setpoint_publisher_sim_time') as side:
        side.subscribe(MultiDOFJointTrajectory, 'setpoint', qos=1000)
        clock = side.node.create_publisher(Clock, '/clock', 10)
        pub = rh.Process('setpoint_publisher', ros_args=(
            '-p', 'use_sim_time:=true', '-p', 'loop:=true', '-p', 'wait_for_subscribers:=1'))
        now = [1_000_000_000]

        def tick(ns):
            now[0] = ns
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
            clock.publish(msg)

        try:
            rh.wait_node(side, 'setpoint_publisher', pub)
            rh.wait_until(lambda: clock.get_subscription_count() >= 1, WAIT_S, '/clock match')
            # until the first setpoint, keep the clock ticking (the publisher starts on a tick
            # once its subscription matched)
            rh.wait_until(lambda: (tick(now[0] + PERIOD_NS), side.count('setpoint') > 0)[1],
                          WAIT_S, 'the first setpoint', poll=0.05)
            t0 = _ns(side.messages('setpoint')[0].header.stamp)
            # let the setpoints of ticks still in flight arrive: from here one tick at a time
            time.sleep(0.5)
            base = now[0]
            assert _ns(side.messages('setpoint')[-1].header.stamp) == base
            # steps of one period, then jumps of 7 and 50 periods, then steps again
            plan = [1] * 5 + [7] + [1] * 3 + [50] + [1] * 3
            expected = []
            for n in plan:
                base += n * PERIOD_NS
                c0 = side.count('setpoint')
                tick(base)
                got = side.wait_count('setpoint', c0 + 1, WAIT_S, f'a setpoint at {base}')
                expected.append(base)
                time.sleep(0.05)  # a second setpoint for the tick would show here
                assert side.count('setpoint') == c0 + 1, 'more than one setpoint per tick'
                last = got[-1]
                assert _ns(last.header.stamp) == base, \
                    (f'after a clock step of {n} periods the setpoint is stamped '
                     f'{_ns(last.header.stamp)}, the clock is at {base}')
                # and it is the motion's sample of that instant
                t = (base - t0) * 1e-9
                ref = scenario_state('general', np.array([t]), H).position[0]
                tr = last.points[0].transforms[0].translation
                np.testing.assert_allclose([tr.x, tr.y, tr.z], ref, rtol=0, atol=1e-12)
            assert pub.alive()
        finally:
            rc = pub.stop()
            side.node.destroy_publisher(clock)
        rh.assert_clean_exit(pub, rc)
