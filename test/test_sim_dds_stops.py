"""The installed ``hybrid_robot_sim`` reports the cylinders' end stops: with zero force the
robot falls onto its lower stops and the diagnostics say ERROR, naming the legs, the end and
the stroke; pushed up, the legs reach their upper stops, reported the same way; the strokes
it publishes never leave the cylinders. Before, the plant had no stroke ends: a piston
reached 42 m, the platform fell to z = -16 m, and the diagnostics said "running"."""

from __future__ import annotations

import numpy as np
import ros_helpers as rh
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hybrid_robot_dynamics import default_model

WAIT_S = 30.0
MODEL = default_model()
LO, HI = -MODEL.l1, MODEL.l2 - MODEL.l1
STATIC = [66.03125] * 3 + [-2.59351] * 3
PENETRATION_M = 1e-3  # a stop taking a fall at about 2 m/s (measured 87 um)


def _robot_status(arr: DiagnosticArray):
    for st in arr.status:
        if st.name.endswith('simulated robot'):
            return st
    return None


def _at(message: str, end: str) -> bool:
    """Every lower leg named at the ``end`` ('lower' or 'upper') of its cylinder (they need
    not arrive at the same instant)."""
    return all(f'leg {leg} at the {end} end' in message for leg in 'ABC')


def _wait_status(side, start, predicate, what):
    def ok(arr):
        st = _robot_status(arr)
        return st is not None and predicate(st, {kv.key: kv.value for kv in st.values})
    st = _robot_status(side.wait_message('/diagnostics', ok, start, WAIT_S, what))
    return st, {kv.key: kv.value for kv in st.values}


def test_end_stops_are_reported_in_the_diagnostics():
    with rh.RosSide('test_sim_dds_stops') as side:
        side.subscribe(DiagnosticArray, '/diagnostics', qos=100)
        side.subscribe(JointState, 'joint_states', qos=100)
        side.subscribe(PoseArray, 'platform_poses', qos=100)
        pub = side.node.create_publisher(Float64MultiArray, 'actuator_commands', 10)
        sim = rh.Process('hybrid_robot_sim')
        try:
            rh.wait_node(side, 'hybrid_robot_sim', sim)
            rh.wait_until(lambda: pub.get_subscription_count() >= 1, WAIT_S, 'the match')
            d0 = side.count('/diagnostics')
            pub.publish(Float64MultiArray(data=[0.0] * 6))  # nothing holds the robot up
            st, kv = _wait_status(side, d0, lambda st, kv: st.level == DiagnosticStatus.ERROR
                                  and _at(st.message, 'lower'),
                                  'an ERROR once the robot has fallen onto its lower stops')
            assert st.message.startswith('end stop: '), st.message
            assert 'stroke' in st.message and f'{LO:.6g}' in st.message, st.message
            assert kv['state'] == 'running' and kv['divergence'] == '', kv
            assert int(kv['end stop hits']) >= 1, kv
            assert any(f'leg {leg}' in kv['first end stop'] for leg in 'ABC'), kv
            assert 'leg A' in kv['end stops now'], kv
            # pushed up, the lower legs go to their upper stops
            d1 = side.count('/diagnostics')
            pub.publish(Float64MultiArray(data=[600.0] * 3 + STATIC[3:]))
            st, kv = _wait_status(side, d1, lambda st, kv: st.level == DiagnosticStatus.ERROR
                                  and _at(st.message, 'upper'),
                                  'an ERROR with the lower legs at their upper stops')
            assert f'{HI:.6g}' in st.message, st.message
            # on the way up, off the stops: WARN, naming the first stop reached
            way_up = []
            for arr in side.messages('/diagnostics', d1):
                robot = _robot_status(arr)
                if robot is None:
                    continue
                if robot.level == DiagnosticStatus.ERROR and _at(robot.message, 'upper'):
                    break
                way_up.append(robot)
            assert any(r.level == DiagnosticStatus.WARN and 'an end stop was reached: leg'
                       in r.message for r in way_up), [r.message for r in way_up]
            assert sim.alive()
        finally:
            side.node.destroy_publisher(pub)
            rc = sim.stop()
        rh.assert_clean_exit(sim, rc)
        lam = np.array([m.position for m in side.messages('joint_states')])
        assert lam.min() >= LO - PENETRATION_M and lam.max() <= HI + PENETRATION_M, \
            (lam.min(), lam.max())
        z = [m.poses[0].position.z for m in side.messages('platform_poses')]
        assert min(z) > 0.2, min(z)
