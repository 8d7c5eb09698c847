#!/usr/bin/env python3
"""Speed of the simulated robot: the MuJoCo plant alone and the library's closed loop.

Prints the figures, the command that made them, and, last, one JSON line with
``sim_realtime_factor`` (simulated seconds per wall second of the plant alone at the default
time step, one process, forces precomputed), ``closed_loop_rate_hz`` (control periods per
wall second of the library's closed loop without DDS: references, controller law and plant)
and ``dds_lockstep_rate_hz`` (the four installed executables over DDS in lockstep, see
:func:`dds_lockstep_rate`; null without ``make build``). Usage:
``.venv/bin/python bench/bench_sim.py [--duration 3.0] [--repeats 3]``.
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


def dds_lockstep_rate(duration: float, repeats: int) -> tuple[float | None, str]:
    """Control periods per wall second of the closed loop over DDS in lockstep: the installed
    ``setpoint_publisher`` (1 kHz, on sim time), ``inverse_dynamics_node``,
    ``actuator_controller`` (``lockstep:=true``) and ``hybrid_robot_sim``
    (``sim.lockstep:=true``) in four processes, ``duration`` s of ``general`` with
    feedforward; the rate is the states stamped inside the motion over the wall time between
    the first and the last one's arrival here (best of ``max(1, repeats // 2)`` runs). Needs
    ``make build``; (None, reason) without it."""
    import subprocess
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
    if not os.path.isfile(os.path.join(root, 'install', 'setup.bash')):
        return None, 'DDS lockstep loop: skipped (no install/: run `make build`)'
    out = subprocess.run(['bash', '-c', f'source {root}/scripts/env.sh >/dev/null && env -0'],
                         capture_output=True, check=True, timeout=60).stdout
    os.environ.update(dict(i.split('=', 1) for i in out.decode().split('\0') if '=' in i))
    from hybrid_robot_dynamics.ros import closed_loop_demo as cl
    env = cl.isolated_env()
    exes, params = cl.executables(), cl.installed_params()
    listener = cl.Listener('bench_sim_listener', poses=False)  # states and references only
    runs = []
    try:
        for _ in range(max(1, repeats // 2)):
            run = cl.run_pass(listener, cl.loop_commands(exes, params, feedforward=True,
                                                         lockstep=True),
                              env, duration=duration, timeout=60.0 + 20.0 * duration)
            runs.append(run.steps / run.wall_s)
    finally:
        listener.close()
    best = max(runs)
    return best, (f'closed loop over DDS in lockstep (four processes, 1 kHz control periods, '
                  f'{duration:g} s of general): {best:,.0f} control periods per wall second '
                  f'(runs: {", ".join(f"{r:.0f}" for r in runs)})')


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

    # ---- dds_lockstep_rate_hz: the four processes over DDS in lockstep ----
    dds_lockstep_rate_hz, dds_text = dds_lockstep_rate(args.duration, args.repeats)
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
    print(dds_text)
    print(json.dumps({
        'sim_realtime_factor': round(factor, 3),
        'sim_realtime_factor_lock_off': round(free_sim / free_wall, 3),
        'closed_loop_rate_hz': round(rate, 1),
        'dds_lockstep_rate_hz': None if dds_lockstep_rate_hz is None
        else round(dds_lockstep_rate_hz, 1),
    }))
    return 0


if __name__ == '__main__':
    sys.exit(main())
