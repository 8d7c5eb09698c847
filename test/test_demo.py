"""``make demo``'s node part as a user runs it: the installed node and setpoint publisher in
separate processes over DDS, the CSV and the plot, exit status 0."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import ros_helpers

from hybrid_robot_dynamics import build_model, inverse_dynamics
from hybrid_robot_dynamics.report import CSV_COLUMNS, read_csv
from hybrid_robot_dynamics.trajectories import scenario_state


def test_demo_through_the_node(tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'hybrid_robot_dynamics.ros.demo', '--out',
                           str(tmp_path)], env=ros_helpers.ros_env(), capture_output=True,
                          text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, f'stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}'
    assert 'Traceback' not in proc.stderr, proc.stderr
    assert 'peak |f|' in proc.stdout and 'tau_lock' in proc.stdout, proc.stdout
    header, data = read_csv(str(tmp_path / 'demo.csv'))
    assert header == list(CSV_COLUMNS) + ['tau_lock']
    assert data.shape == (301, 26)
    assert np.allclose(data[:, 0], np.arange(301) * 0.01, rtol=0, atol=1e-9)
    model = build_model()
    res = inverse_dynamics(model, scenario_state('general', data[:, 0], model.h))
    expected = np.hstack([res.displacement, res.velocity, res.force, res.power,
                          res.lock_torque[:, None]])
    scale = np.abs(expected).max(axis=0) + 1e-300
    assert (np.abs(data[:, 1:] - expected) / scale).max() < 1e-12
    assert (tmp_path / 'demo.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
