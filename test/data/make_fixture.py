"""Regenerate the fixture bag ``test/data/general_100hz``: the ``general`` scenario at 100 Hz
(301 setpoints) played through the installed ``inverse_dynamics_node`` over DDS, with the
setpoints and the node's outputs recorded by ``record``.

    make build && source scripts/env.sh && python test/data/make_fixture.py

Steps: write the setpoints to a temporary bag (stamps t0 + k * 10 ms, t0 fixed, so the
fixture does not depend on the clock); start the node the way ``ros2 run`` finds it
(``<prefix>/lib/hybrid_robot_dynamics/inverse_dynamics_node`` with the installed params file);
start ``record`` on the setpoint and the four output topics (actuator_forces, actuator_powers,
actuator_states, lock_torque); once it has subscribed to the four outputs, ``play`` the setpoints
(waiting for two subscribers on ``/setpoint``: the node and the recorder); ``record`` stops
after 5 x 301 messages. Uses its own ROS_DOMAIN_ID and LOCALHOST
discovery.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'test'))

from bag_helpers import FIXTURE, general_setpoints, write_setpoint_bag  # noqa: E402

TOPICS = ('/setpoint', '/actuator_forces', '/actuator_powers', '/actuator_states',
          '/lock_torque')
N = 301


def _exe(name: str) -> str:
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        exe = Path(prefix, 'lib', 'hybrid_robot_dynamics', name)
        if exe.is_file():
            return str(exe)
    sys.exit(f'make_fixture: {name} is not installed on AMENT_PREFIX_PATH '
             '(make build && source scripts/env.sh)')


def _share() -> Path:
    exe = Path(_exe('inverse_dynamics_node'))
    return exe.parents[2] / 'share' / 'hybrid_robot_dynamics' / 'config' / 'hybrid_robot.yaml'


def _wait_for(path: Path, text: str, count: int, timeout: float, proc) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.read_text().count(text) >= count:
            return
        if proc.poll() is not None:
            sys.exit(f'make_fixture: process exited early:\n{path.read_text()}')
        time.sleep(0.05)
    sys.exit(f'make_fixture: timed out waiting for {text!r} in {path}:\n{path.read_text()}')


def make(out: Path = FIXTURE, domain_id: int | None = None) -> Path:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id if domain_id is not None
                               else 101 + os.getpid() % 100)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    work = Path(tempfile.mkdtemp(prefix='fixture-'))
    stamps, state = general_setpoints(N)
    setpoints = write_setpoint_bag(work / 'setpoints', stamps, state)
    rec_out = work / out.name
    cli = _exe('hybrid_robot_dynamics')
    logs = {k: work / f'{k}.log' for k in ('node', 'record', 'play')}
    procs = {}
    try:
        procs['node'] = subprocess.Popen(
            [_exe('inverse_dynamics_node'), '--ros-args', '--params-file', str(_share())],
            env=env, stdout=open(logs['node'], 'w'), stderr=subprocess.STDOUT)
        procs['record'] = subprocess.Popen(
            [cli, 'record', '-o', str(rec_out), *TOPICS,
             '--max-messages', str(len(TOPICS) * N)],
            env=env, stdout=open(logs['record'], 'w'), stderr=subprocess.STDOUT)
        # the outputs (the node publishes them); /setpoint has a publisher only once play runs
        _wait_for(logs['record'], 'record: subscribed to /', len(TOPICS) - 1, 30.0,
                  procs['record'])
        play = subprocess.run([cli, 'play', str(setpoints), '--min-subscribers', '2',
                               '--wait-for-subscribers', '20'], env=env, capture_output=True,
                              text=True, timeout=60)
        if play.returncode != 0 or 'warning' in play.stderr:
            sys.exit(f'make_fixture: play failed:\n{play.stderr}')
        procs['record'].wait(timeout=30)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(2)
                p.wait(timeout=15)
    text = logs['record'].read_text()
    if f'wrote {len(TOPICS) * N} messages' not in text:
        sys.exit(f'make_fixture: the recording is incomplete:\n{text}')
    if out.exists():
        shutil.rmtree(out)
    # the MCAP file is named after the bag directory: same name in the temporary directory
    shutil.move(str(rec_out), str(out))
    shutil.rmtree(work, ignore_errors=True)
    return out


if __name__ == '__main__':
    print(f'wrote {make()}')
