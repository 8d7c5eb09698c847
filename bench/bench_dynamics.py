#!/usr/bin/env python3
"""Speed of the inverse-dynamics library, next to bare 6x6 solves measured in the same run.

Prints the figures, the command that made them, and, last, one JSON line with
``single_sample_us_median``, ``batch_samples_per_s`` and ``solve6_us_median`` (plus the
ratios, the rate of ``inverse_dynamics_status`` on a batch with 1 % bad samples, and the
forward kinematics of the batch's strokes and rates next to its inverse dynamics,
``forward_kinematics_over_inverse_dynamics``; the target is at most 10). Times are the
process's CPU time (``time.process_time``), with the measured call and its baseline
alternating, so that other jobs on a shared machine change neither; the one-sample ratio is
also given by the wall clock.
Usage: ``.venv/bin/python bench/bench_dynamics.py [--batch 100000] [--repeats 7]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from hybrid_robot_dynamics import (build_model, forward_kinematics,  # noqa: E402
                                   inverse_dynamics, inverse_dynamics_one,
                                   inverse_dynamics_status)
from hybrid_robot_dynamics.dynamics import PlatformState  # noqa: E402
from hybrid_robot_dynamics.trajectories import scenario_state, time_grid  # noqa: E402


def _round_us(fn, n_inner: int, clock) -> float:
    t0 = clock()
    for _ in range(n_inner):
        fn()
    return (clock() - t0) / n_inner * 1e6


def _paired_us(fn, baseline, n_inner: int, repeats: int, clock=time.process_time):
    """Medians over ``repeats`` rounds of the mean time of ``n_inner`` calls of ``fn`` and of
    ``baseline`` (us), and the median of the per-round ratios. The two alternate round by
    round, so both meet the same machine; ``clock`` is the process's CPU time by default, so
    the time the scheduler gives other jobs on a shared machine is in neither."""
    a, b = [], []
    for _ in range(repeats):
        a.append(_round_us(fn, n_inner, clock))
        b.append(_round_us(baseline, n_inner, clock))
    return (statistics.median(a), statistics.median(b),
            statistics.median(x / y for x, y in zip(a, b)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--batch', type=int, default=100_000, help='batch size (100000)')
    ap.add_argument('--repeats', type=int, default=7, help='timing rounds (7)')
    ap.add_argument('--inner', type=int, default=2000, help='single calls per round (2000)')
    args = ap.parse_args()

    model = build_model()
    t = time_grid(3.0 / (args.batch - 1), 3.0)[:args.batch]
    state = scenario_state('general', t, model.h)
    i = len(t) // 3
    one = tuple(getattr(state, f)[i].tolist() for f in state.FIELDS)

    rng = np.random.default_rng(0)
    A = rng.standard_normal((6, 6)) + 6 * np.eye(6)
    b = rng.standard_normal(6)
    single, solve6, single_ratio = _paired_us(lambda: inverse_dynamics_one(model, *one),
                                              lambda: np.linalg.solve(A, b), args.inner,
                                              args.repeats)
    wall_single, wall_solve6, wall_ratio = _paired_us(
        lambda: inverse_dynamics_one(model, *one), lambda: np.linalg.solve(A, b), args.inner,
        args.repeats, clock=time.perf_counter)

    Ab = np.broadcast_to(A, (args.batch, 6, 6)).copy()
    bb = rng.standard_normal((args.batch, 6, 1))
    inverse_dynamics(model, state)  # warm-up
    # the fastest of alternating runs, by the process's CPU time (see _paired_us)
    runs = [(_timed(lambda: inverse_dynamics(model, state)),
             _timed(lambda: np.linalg.solve(Ab, bb))) for _ in range(args.repeats)]
    batch_s = min(r[0] for r in runs)
    batch_solve_s = min(r[1] for r in runs)
    batch_rate = args.batch / batch_s
    solve_rate = args.batch / batch_solve_s
    # one sample in a hundred bad (NaN velocity): every sample still gets its status
    vel = state.velocity.copy()
    vel[::100, 0] = np.nan
    damaged = PlatformState(state.position, vel, state.acceleration, state.quaternion,
                            state.angular_velocity, state.angular_acceleration)
    status_s = min(_timed(lambda: inverse_dynamics_status(model, damaged))
                   for _ in range(args.repeats))
    status_rate = args.batch / status_s
    # forward kinematics of the same path's strokes and rates (a recorded path, followed)
    res = inverse_dynamics(model, state)
    runs = [(_timed(lambda: forward_kinematics(model, res.displacement, res.velocity)),
             _timed(lambda: inverse_dynamics(model, state))) for _ in range(3)]
    fk_s = min(r[0] for r in runs)
    fk_batch_s = min(r[1] for r in runs)

    cmd = 'python ' + ' '.join([os.path.relpath(__file__)] + sys.argv[1:])
    print(f'command: {cmd}')
    print(f'machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, '
          f'numpy {np.__version__}, python {platform.python_version()}, '
          f'load {os.getloadavg()[0]:.2f}')
    print(f'one sample (inverse_dynamics_one): median {single:8.2f} us of CPU '
          f'= {single_ratio:5.2f} x one bare 6x6 np.linalg.solve ({solve6:.2f} us), rounds '
          f'alternating; by the wall clock {wall_single:.2f} us = {wall_ratio:.2f} x '
          f'({wall_solve6:.2f} us)')
    print(f'batch of {args.batch} (inverse_dynamics): {batch_rate:12,.0f} samples/s of CPU '
          f'({1e6 / batch_rate:.3f} us/sample) = {batch_s / batch_solve_s:5.2f} x the time '
          f'of a batched 6x6 np.linalg.solve per sample ({solve_rate:,.0f} solves/s)')
    print(f'batch of {args.batch} with 1 % bad samples (inverse_dynamics_status): '
          f'{status_rate:12,.0f} samples/s')
    print(f'forward kinematics of the batch (forward_kinematics, with stroke rates): '
          f'{1e6 * fk_s / args.batch:.3f} us/sample = {fk_s / fk_batch_s:5.2f} x the batch '
          f'inverse dynamics per sample')
    print(json.dumps({
        'single_sample_us_median': round(single, 3),
        'batch_samples_per_s': round(batch_rate),
        'solve6_us_median': round(solve6, 3),
        'single_over_solve6': round(single_ratio, 3),
        'single_over_solve6_wall_clock': round(wall_ratio, 3),
        'batch_solve6_per_s': round(solve_rate),
        'batch_time_over_batched_solve': round(batch_s / batch_solve_s, 3),
        'batch_status_1pct_bad_samples_per_s': round(status_rate),
        'forward_kinematics_us_per_sample': round(1e6 * fk_s / args.batch, 3),
        'forward_kinematics_over_inverse_dynamics': round(fk_s / fk_batch_s, 3),
    }))
    return 0


def _timed(fn, clock=time.process_time) -> float:
    t0 = clock()
    fn()
    return clock() - t0


if __name__ == '__main__':
    sys.exit(main())
