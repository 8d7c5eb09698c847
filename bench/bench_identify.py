"""Bench of ``identify``: wall time of a 25 s, 1 kHz bag against the 25 s it took to record,
and how well the identified file predicts the forces of other motions.

    python bench/bench_identify.py                 # 25 s recording (two 12.5 s periods)
    python bench/bench_identify.py --periods 1     # a trial run
    python bench/bench_identify.py --mujoco        # the recording made by the MuJoCo plant

The robot: the paper's with every mass and inertia changed by 10-50 % and a 1.5 kg payload
whose mass centre is a few cm off H; its forces are the library's own (the regressor is not
used to make them), plus white noise of 1 % of each actuator's peak, on the ``excitation``
motion. ``identify`` runs as the command line does (a subprocess, the prior = the paper's
robot) and its time includes reading the bag, the kinematics, the regressor, the filters and
both fits. Printed: the ratio wall time / recorded duration (below 1: faster than the robot
recorded it), the machine and its load, the relative RMS force errors of the identified and
of the paper's parameters on the paper's three scenarios and on another periodic motion. The
last line is one JSON object.

``--mujoco``: the recording is made instead by the simulated robot (MuJoCo, which knows none
of the library's formulas) tracking the excitation under the reference controller whose model
is the paper's robot: strokes as the plant moved, efforts = the commands applied (PD plus the
paper-model feedforward) plus the same noise, no velocities. The plant cannot carry a mass
centre off H yet, so there the payload (1.5 kg) is centred; its other masses are the varied
robot's.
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


def library_recording(robot, exc, t):
    """Strokes, rates and efforts of ``robot`` from the library's inverse dynamics."""
    res = inverse_dynamics(robot, exc.state(t, robot.h))
    return robot, res.displacement, res.velocity, synthetic.noisy(res.force, NOISE, seed=1)


def mujoco_recording(prior, robot, exc, t):
    """Strokes and applied forces of the MuJoCo plant under the closed loop (see --mujoco);
    returns the plant's robot as a model, too."""
    from hybrid_robot_dynamics.sim.controller import controller_gains
    from hybrid_robot_dynamics.sim.loop import closed_loop
    from hybrid_robot_dynamics.sim.plant import Plant

    p = robot.parameters
    m = 1.5
    centred = robot.with_overrides({  # the varied robot without its payload
        'inertia.cross_diagonal': [0.001, 0.001, 0.0015],  # MuJoCo refuses A + B = C
        'inertia.upper_platform_mass': p['inertia.upper_platform_mass'] - m,
        'inertia.upper_platform_com': [0.0, 0.0, 0.0],
        'inertia.upper_platform_products': [0.0, 0.0, 0.0],
        'inertia.upper_platform_diagonal': [0.78, 0.69, 1.44]})
    payload = [0.004, 0.004, 0.006]
    plant = Plant(centred, {'sim.payload_mass': m, 'sim.payload_inertia': payload})
    res = closed_loop(prior, plant, exc, controller_gains({}), RATE_HZ, float(t[-1]))
    lam = inverse_dynamics(prior, exc.state(res.t, prior.h)).displacement + res.stroke_error
    truth = synthetic.payload_model(centred, m, [0.0, 0.0, 0.0], payload)
    return truth, lam, None, synthetic.noisy(res.command, NOISE, seed=1)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--periods', type=int, default=2, help='periods of 12.5 s (2)')
    ap.add_argument('--mujoco', action='store_true',
                    help='record on the simulated robot (slow: about 5 s of wall per s)')
    args = ap.parse_args()
    prior, robot = true_robot()
    exc = design_excitation(prior, Excitation())
    n = int(round(args.periods * exc.settings.period_s * RATE_HZ)) + 1
    t = np.arange(n) / RATE_HZ
    if args.mujoco:
        robot, lam, rate, effort = mujoco_recording(prior, robot, exc, t)
    else:
        robot, lam, rate, effort = library_recording(robot, exc, t)
    stamps = 1_700_000_000 * 10**9 + np.round(t * 1e9).astype(np.int64)
    with tempfile.TemporaryDirectory(prefix='bench_identify_') as tmp:
        bag = Path(tmp) / 'excitation'
        synthetic.write_joint_state_bag(bag, stamps, lam, rate, effort)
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
    from hybrid_robot_dynamics.dynamics import parameter_vector
    from hybrid_robot_dynamics.trajectories import structural_base
    truth = structural_base(prior).base(parameter_vector(robot))
    print('base parameters: identified, true, relative standard deviation')
    for b, tv in zip(rep['base_parameters'], truth):
        print(f'  {b["name"][:78]:<78} {b["identified"]: .5g} {tv: .5g} '
              f'{b["relative_std_percent"]:6.2f} %')
    print('relative RMS force error on other motions, A B C D E F (%):')
    worst = 0.0
    for name, row in table.items():
        print(f'  {name:<44} identified ' + ' '.join(f'{v:6.3f}' for v in row['identified'])
              + '   paper ' + ' '.join(f'{v:5.1f}' for v in row['paper']))
        worst = max(worst, max(row['identified']))
    print(json.dumps({'source': 'mujoco' if args.mujoco else 'library',
                      'recorded_s': duration, 'wall_s': wall, 'ratio': wall / duration,
                      'cores': os.cpu_count(), 'load_before': load_before[0],
                      'load_after': load_after[0], 'rank': rep['rank'],
                      'condition_number': rep['condition_number'],
                      'worst_relative_rms_percent': worst, 'motions': table}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
