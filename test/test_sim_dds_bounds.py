"""The installed ``hybrid_robot_sim`` under the heaviest settings it accepts: a step count per
control period beyond the bound is refused at start (one FATAL line, exit 1) and on a live
parameter set (the reason names both parameters, the values and the bound); at the bound,
under a flood of commands, the node still answers parameter requests promptly, and SIGINT
ends it promptly (the exit time is measured). Before the bound, ``sim.timestep: 1e-9`` froze
the node in one callback of 10^6 physics steps: parameter requests went unanswered and SIGINT
was ignored for more than 15 s."""

from __future__ import annotations

import signal
import time

import ros_helpers as rh
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from hybrid_robot_dynamics.sim.builder import MAX_STEPS_PER_CONTROL

WAIT_S = 15.0
PARAM_ANSWER_S = 3.0
"""A parameter request to the busy node must be answered within this (wall) time. A
callback takes at most four control periods of MAX_STEPS_PER_CONTROL steps (about 30 ms on
the 2-core development machine; measured up to 0.45 s at load 6 with the test side busy
publishing); before the bound no answer came at all."""
EXIT_S = 5.0
"""SIGINT to exit status of the busy node: the callback running, then the executor's and the
node's shutdown (measured 0.1-0.4 s on the loaded development machine)."""
STATIC = [66.03125] * 3 + [-2.59351] * 3


def test_start_up_beyond_the_step_bound_stops_with_one_line():
    proc = rh.Process('hybrid_robot_sim', ros_args=('-p', 'sim.timestep:=1.0e-9'))
    rc = proc.wait(rh.START_TIMEOUT_S)
    out, err = proc.output()
    assert rc == 1, f'exited with {rc}\n{out}\n{err}'
    assert 'Traceback' not in out + err, err
    fatal = [line for line in (out + err).splitlines() if 'FATAL' in line]
    assert len(fatal) == 1, err
    for word in ('sim.timestep', 'sim.control_period_s', '1e-09', '0.001', '1000000',
                 f'at most {MAX_STEPS_PER_CONTROL}'):
        assert word in fatal[0], (word, fatal[0])


def _values(arr: DiagnosticArray) -> dict[str, str]:
    for st in arr.status:
        if st.name.endswith('simulated robot'):
            return {kv.key: kv.value for kv in st.values}
    return {}


def _timed_get(side, client) -> float:
    t0 = time.monotonic()
    side.call(client.get_parameters(['sim.timestep']), timeout=WAIT_S,
              what='get_parameters of the busy node')
    return time.monotonic() - t0


def test_busy_at_the_bound_answers_parameters_and_ends_promptly_on_sigint():
    from rclpy.parameter_client import AsyncParameterClient
    with rh.RosSide('test_sim_dds_bounds') as side:
        side.subscribe(DiagnosticArray, '/diagnostics', qos=100)
        pub = side.node.create_publisher(Float64MultiArray, 'actuator_commands', 10)
        sim = rh.Process('hybrid_robot_sim')  # real time: a tick steps up to 4 periods
        try:
            rh.wait_node(side, 'hybrid_robot_sim', sim)
            client = AsyncParameterClient(side.node, 'hybrid_robot_sim')
            assert client.wait_for_services(timeout_sec=WAIT_S)
            res = side.call(client.set_parameters([Parameter('sim.timestep', value=1e-9)]),
                            what='set sim.timestep 1e-9').results[0]
            assert not res.successful, 'sim.timestep 1e-9 accepted'
            for word in ('sim.timestep', 'sim.control_period_s', '1e-09', '1000000',
                         f'at most {MAX_STEPS_PER_CONTROL}'):
                assert word in res.reason, (word, res.reason)
            # the heaviest accepted setting: MAX_STEPS_PER_CONTROL steps per 1 ms period,
            # slower than real time, so every tick catches up as far as it may
            dt = 1e-3 / MAX_STEPS_PER_CONTROL
            res = side.call(client.set_parameters([Parameter('sim.timestep', value=dt)]),
                            what='set sim.timestep at the bound').results[0]
            assert res.successful, res.reason
            rh.wait_until(lambda: pub.get_subscription_count() >= 1, WAIT_S, 'the match')
            answers = []
            t_end = time.monotonic() + 3.0
            while time.monotonic() < t_end:  # commands flood in while requests are made
                for _ in range(20):
                    pub.publish(Float64MultiArray(data=STATIC))
                answers.append(_timed_get(side, client))
            assert sim.alive()
            # it was busy: running at the bound, slower than real time
            busy = [kv for kv in (_values(a) for a in side.messages('/diagnostics'))
                    if kv.get('state') == 'running' and kv.get('sim.timestep') == f'{dt:g}'
                    and float(kv['real-time factor']) < 1.0]
            assert busy, 'the node never reported running slower than real time at the bound'
            print(f'parameter answers while busy: {len(answers)}, slowest '
                  f'{max(answers) * 1e3:.0f} ms')
            assert max(answers) < PARAM_ANSWER_S, answers
            # a rebuild of the plant (any parameter change) is bounded work too
            t0 = time.monotonic()
            res = side.call(client.set_parameters([Parameter('sim.payload_mass', value=0.5)]),
                            what='a rebuild while busy').results[0]
            rebuild = time.monotonic() - t0
            assert res.successful, res.reason
            print(f'parameter change (plant rebuilt) while busy: {rebuild * 1e3:.0f} ms')
            assert rebuild < PARAM_ANSWER_S
            for _ in range(20):
                pub.publish(Float64MultiArray(data=STATIC))
            t0 = time.monotonic()
            sim.proc.send_signal(signal.SIGINT)
            rc = sim.wait(WAIT_S + EXIT_S)
            took = time.monotonic() - t0
            print(f'SIGINT to exit while busy: {took:.3f} s')
            rh.assert_clean_exit(sim, rc)
            assert took < EXIT_S, f'SIGINT took {took:.2f} s to end the busy node'
        finally:
            side.node.destroy_publisher(pub)
            sim.kill()
