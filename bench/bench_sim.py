#!/usr/bin/env python3
"""Speed of the simulated robot: the MuJoCo plant alone and the library's closed loop.

Prints the figures, the command that made them, and, last, one JSON line with
``sim_realtime_factor`` (simulated seconds per wall second of the plant alone at the default
time step, one process, forces precomputed), ``closed_loop_rate_hz`` (control periods per
wall second of the library's closed loop without DDS: references, controller law and plant)
and ``dds_lockstep_rate_hz`` (the four processes over DDS in lockstep; null until that
measurement is added below). Usage: ``.venv/bin/python bench/bench_sim.py [--duration 3.0]
[--repeats 3]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from hybrid_robot_dynamics import build_model, inverse_dynamics
from hybrid_robot_dynamics.sim.controller import controller_gains
from hybrid_robot_dynamics.sim.loop import closed_loop
from hybrid_robot_dynamics.sim.plant import Plant
from hybrid_robot_dynamics.trajectories import scenario_state


def plant_alone(model, duration: float, lock: bool = True) -> tuple[float, float]:
    """(wall seconds, simulated seconds) of ``duration`` s of ``general`` open loop, the
    library's forces at every step's midpoint computed beforehand (not timed)."""
    plant = Plant(model, {'sim.translation_lock': lock, 'sim.apply_lock_torque': not lock})
    n = round(duration / plant.dt)
    res = inverse_dynamics(model, scenario_state('general', (np.arange(n) + 0.5) * plant.dt,
                                                 model.h))
    s0 = scenario_state('general', np.array([0.0]), model.h)
    plant.reset(s0.position[0], s0.quaternion[0])
    t0 = time.perf_counter()
    done = plant.run(res.force, None if lock else res.lock_torque)
    wall = time.perf_counter() - t0
    return wall, done * plant.dt


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=3.0, help='simulated seconds (3.0)')
    ap.add_argument('--repeats', type=int, default=3, help='runs of each, best kept (3)')
    args = ap.parse_args()

    import mujoco
    model = build_model()
    dt = Plant(model).dt
    plant_runs = [plant_alone(model, args.duration) for _ in range(args.repeats)]
    wall, sim_s = min(plant_runs)
    factor = sim_s / wall
    free_wall, free_sim = min(plant_alone(model, args.duration, lock=False)
                              for _ in range(max(1, args.repeats // 2)))
    gains = controller_gains()
    loops = []
    for _ in range(args.repeats):
        plant = Plant(model)
        t0 = time.perf_counter()
        r = closed_loop(model, plant, 'general', gains, 1000.0, args.duration)
        loops.append((time.perf_counter() - t0, len(r.t) - 1, r))
    loop_wall, periods, r = min(loops, key=lambda x: x[0])
    rate = periods / loop_wall

    # ---- dds_lockstep_rate_hz: the four processes over DDS in lockstep (added with the ROS
    # executables; keep None here until that measurement exists) ----
    dds_lockstep_rate_hz = None
    # ---- end of the DDS part ----

    cmd = 'python ' + ' '.join([os.path.relpath(__file__)] + sys.argv[1:])
    print(f'command: {cmd}')
    print(f'machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, '
          f'mujoco {mujoco.__version__}, numpy {np.__version__}, python '
          f'{platform.python_version()}, load {os.getloadavg()[0]:.2f}')
    print(f'plant alone (general, sim.timestep {dt:g} s, RK4, lock on): '
          f'{sim_s:.3f} s simulated in {wall:.3f} s = {factor:.2f} x real time '
          f'({wall / sim_s * dt * 1e6:.1f} us per step; best of '
          f'{args.repeats}: {", ".join(f"{s / w:.2f}" for w, s in plant_runs)})')
    print(f'plant alone, lock off with the lock torque applied: {free_sim / free_wall:.2f} x '
          'real time')
    print(f'closed loop without DDS (1 kHz control, references + controller + plant): '
          f'{periods} periods in {loop_wall:.3f} s = {rate:,.0f} Hz = {rate / 1000:.2f} x '
          f'real time (max |G - G_ref| {r.summary()["max_position_error_m"]:.2e} m)')
    print(json.dumps({
        'sim_realtime_factor': round(factor, 3),
        'sim_realtime_factor_lock_off': round(free_sim / free_wall, 3),
        'closed_loop_rate_hz': round(rate, 1),
        'dds_lockstep_rate_hz': dds_lockstep_rate_hz,
    }))
    return 0


if __name__ == '__main__':
    sys.exit(main())
