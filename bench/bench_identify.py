"""Bench of ``identify``: wall time of a 25 s, 1 kHz bag against the 25 s it took to record,
and how well the identified file predicts the forces of other motions.

    python bench/bench_identify.py                 # 25 s recording (two 12.5 s periods)
    python bench/bench_identify.py --periods 1     # a trial run

The robot: the paper's with every mass and inertia changed by 10-50 % and a 1.5 kg payload
whose mass centre is a few cm off H; its forces are the library's own (the regressor is not
used to make them), plus white noise of 1 % of each actuator's peak, on the ``excitation``
motion. ``identify`` runs as the command line does (a subprocess, the prior = the paper's
robot) and its time includes reading the bag, the kinematics, the regressor, the filters and
both fits. Printed: the ratio wall time / recorded duration (below 1: faster than the robot
recorded it), the machine and its load, the relative RMS force errors of the identified and
of the paper's parameters on the paper's three scenarios and on another periodic motion. The
last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hybrid_robot_dynamics.dynamics import inverse_dynamics  # noqa: E402
from hybrid_robot_dynamics.identification import synthetic  # noqa: E402
from hybrid_robot_dynamics.identification.pipeline import relative_rms  # noqa: E402
from hybrid_robot_dynamics.model import default_model, model_from_file  # noqa: E402
from hybrid_robot_dynamics.trajectories import (Excitation, design_excitation,  # noqa: E402
                                                scenario_state)

RATE_HZ = 1000.0
NOISE = 0.01


def true_robot():
    """The prior (the paper's robot) and the robot the bag is recorded on."""
    prior = default_model()
    return prior, synthetic.varied_robot(prior)


def other_motions(h: float):
    t = np.arange(301) * 0.01
    out = {name: scenario_state(name, t, h) for name in ('general', 'vertical_yaw', 'x_roll')}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--periods', type=int, default=2, help='periods of 12.5 s (2)')
    args = ap.parse_args()
    prior, robot = true_robot()
    exc = design_excitation(prior, Excitation())
    n = int(round(args.periods * exc.settings.period_s * RATE_HZ)) + 1
    t = np.arange(n) / RATE_HZ
    res = inverse_dynamics(robot, exc.state(t, robot.h))
    effort = synthetic.noisy(res.force, NOISE, seed=1)
    stamps = 1_700_000_000 * 10**9 + np.round(t * 1e9).astype(np.int64)
    with tempfile.TemporaryDirectory(prefix='bench_identify_') as tmp:
        bag = Path(tmp) / 'excitation'
        synthetic.write_joint_state_bag(bag, stamps, res.displacement, res.velocity, effort)
        out = Path(tmp) / 'identified.yaml'
        report = Path(tmp) / 'report.json'
        cmd = [sys.executable, '-m', 'hybrid_robot_dynamics', 'identify', str(bag), '-o',
               str(out), '--report', str(report)]
        load_before = os.getloadavg()
        t0 = time.perf_counter()
        run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
        load_after = os.getloadavg()
        if run.returncode != 0:
            print(run.stdout + run.stderr)
            return 1
        print(run.stdout.rstrip())
        ident = model_from_file(str(out))
        rep = json.loads(report.read_text())
    duration = t[-1]
    table = {}
    other = other_motions(prior.h)
    other2 = design_excitation(prior, Excitation(period_s=8.0, harmonics=4, seed=7,
                                                 candidates=1))
    other['periodic (another seed, 8 s, 4 harmonics)'] = other2.state(
        np.arange(801) * 0.01, prior.h)
    for name, st in other.items():
        f = inverse_dynamics(robot, st).force
        table[name] = {
            'identified': (100 * relative_rms(f, inverse_dynamics(ident, st).force)).tolist(),
            'paper': (100 * relative_rms(f, inverse_dynamics(prior, st).force)).tolist()}
    print(f'\nrecorded {duration:g} s at {RATE_HZ:g} Hz ({n} samples), excitation condition '
          f'number {exc.condition:.4g}; identify took {wall:.3f} s: ratio wall / recorded '
          f'{wall / duration:.3f}')
    print(f'machine: {os.cpu_count()} cores, {platform.processor() or platform.machine()}; '
          f'load average {load_before[0]:.2f} before, {load_after[0]:.2f} after')
    print('relative RMS force error on other motions, A B C D E F (%):')
    worst = 0.0
    for name, row in table.items():
        print(f'  {name:<44} identified ' + ' '.join(f'{v:6.3f}' for v in row['identified'])
              + '   paper ' + ' '.join(f'{v:5.1f}' for v in row['paper']))
        worst = max(worst, max(row['identified']))
    print(json.dumps({'recorded_s': duration, 'wall_s': wall, 'ratio': wall / duration,
                      'cores': os.cpu_count(), 'load_before': load_before[0],
                      'load_after': load_after[0], 'rank': rep['rank'],
                      'condition_number': rep['condition_number'],
                      'worst_relative_rms_percent': worst, 'motions': table}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
