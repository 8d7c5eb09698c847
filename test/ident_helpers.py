"""Helpers of the identification tests: recordings of a robot that differs from the prior,
made from the library's own forces, written as real bags; in-process runs of the CLI."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from hybrid_robot_dynamics import cli
from hybrid_robot_dynamics.dynamics import inverse_dynamics
from hybrid_robot_dynamics.identification import synthetic
from hybrid_robot_dynamics.model import default_model
from hybrid_robot_dynamics.trajectories import Excitation, design_excitation

T0_NS = 1_700_000_000 * 10**9
SHORT = Excitation(period_s=6.0, harmonics=4, candidates=2, seed=3)
"""A short excitation for the tests (one 6 s period)."""


@functools.lru_cache(maxsize=None)
def motion(settings: Excitation = SHORT):
    return design_excitation(default_model(), settings)


def recording(robot, *, settings: Excitation = SHORT, periods: float = 1.0,
              rate_hz: float = 1000.0, noise: float = 0.0, seed: int = 1):
    """(stamps ns, lambda, v, f) of ``robot`` on the excitation, efforts with white noise of
    ``noise`` times each actuator's peak."""
    mot = motion(settings)
    n = int(round(periods * settings.period_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    res = inverse_dynamics(robot, mot.state(t, robot.h))
    f = synthetic.noisy(res.force, noise, seed) if noise else res.force
    return T0_NS + np.round(t * 1e9).astype(np.int64), res.displacement, res.velocity, f


def write_bag(path: Path, stamps, lam, v, f, **kw) -> Path:
    return synthetic.write_joint_state_bag(path, stamps, lam, v, f, **kw)


def run(argv, capsys) -> tuple[int, str, str]:
    """``python -m hybrid_robot_dynamics ARGV`` in this process: (status, stdout, stderr)."""
    code = cli.run([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def files(directory: Path) -> list[str]:
    """Every entry of ``directory`` (hidden temporaries included), sorted."""
    return sorted(p.name for p in Path(directory).iterdir())
