"""Helpers of the bag tests: setpoint bags, the reference outputs, CLI runs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from codec_helpers import setpoint
from hybrid_robot_dynamics.bag.writer import BagWriter
from hybrid_robot_dynamics.dynamics import inverse_dynamics_one
from hybrid_robot_dynamics.model import default_model
from hybrid_robot_dynamics.trajectories import scenario_state

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / 'data'
FIXTURE = DATA / 'general_100hz'
T0_NS = 1_700_000_000 * 10 ** 9


def general_setpoints(n: int = 301, dt_ns: int = 10_000_000, t0_ns: int = T0_NS):
    """Stamps (ns) and platform states of the general scenario at 1/dt (default 100 Hz)."""
    model = default_model()
    k = np.arange(n, dtype=np.int64)
    t = (k * dt_ns) / 1e9
    return t0_ns + k * dt_ns, scenario_state('general', t, model.h)


def write_setpoint_bag(path, stamps, state, *, extra: dict | None = None,
                       rows: np.ndarray | None = None, topic: str = '/setpoint',
                       chunk_size: int | None = None) -> Path:
    """A bag with the setpoints (log time = stamp + 1 ms) and optional extra raw messages
    ``{index: bytes}`` that replace the encoded ones."""
    model = default_model()
    rows = setpoint.encode_setpoints(stamps, state, model.h) if rows is None else rows
    kw = {} if chunk_size is None else {'chunk_size': chunk_size}
    w = BagWriter(path, **kw)
    t = w.add_topic(topic, setpoint.SETPOINT_TYPE)
    for i, s in enumerate(stamps):
        data = (extra or {}).get(i, rows[i].tobytes() if i < len(rows) else None)
        w.write(t, int(s) + 1_000_000, data)
    return w.close()


def reference_outputs(state, model=None) -> dict[str, np.ndarray]:
    """The node's path (inverse_dynamics_one) for every sample."""
    model = model or default_model()
    out = [inverse_dynamics_one(model, state.position[i], state.velocity[i],
                                state.acceleration[i], state.quaternion[i],
                                state.angular_velocity[i], state.angular_acceleration[i])
           for i in range(len(state))]
    return {'displacement': np.array([o.displacement for o in out]),
            'velocity': np.array([o.velocity for o in out]),
            'force': np.array([o.force for o in out]),
            'power': np.array([o.power for o in out]),
            'lock_torque': np.array([o.lock_torque for o in out])}


def run_cli(*args: str, timeout: float = 120.0, env: dict | None = None
            ) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'hybrid_robot_dynamics', *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          env={**os.environ, **(env or {})})


def assert_one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    assert proc.returncode == 2, f'status {proc.returncode}, stderr:\n{proc.stderr}'
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, f'expected one line on stderr, got:\n{proc.stderr}'
    assert lines[0].startswith('error: '), lines[0]
    for n in needles:
        assert n in lines[0], f'{n!r} not in {lines[0]!r}'
    assert 'Traceback' not in proc.stderr
