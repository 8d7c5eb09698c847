#!/usr/bin/env python3
"""Speed of the simulated robot: the MuJoCo plant alone and the library's closed loop.

Prints the figures, the command that made them, and, last, one JSON line with
``sim_realtime_factor`` (simulated seconds per wall second of the plant alone at the default
time step, one process, forces precomputed), ``mj_step_us`` (the baseline: one bare
``mujoco.mj_step`` of the same compiled model along the same run, timed in the same process
in turns with the plant's run, see :func:`step_costs`), ``plant_step_us`` and
``plant_step_over_mj_step`` (the plant's cost per physics step over that baseline: its
overhead, comparable across machines where absolute figures are not), the same two for the
plant without the lock, ``closed_loop_rate_hz`` (control periods per wall second of the
library's closed loop without DDS: references, controller law and plant),
``dds_lockstep_rate_hz`` (the four installed executables over DDS in lockstep, see
:func:`dds_lockstep_rate`; null without ``make build``) and ``machine`` (processor, cores,
load averages before and after, library versions: data, not a label). Usage:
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


def _open_loop_forces(model, plant, duration: float):
    n = round(duration / plant.dt)
    return inverse_dynamics(model, scenario_state('general', (np.arange(n) + 0.5) * plant.dt,
                                                  model.h))


def _start(model, plant) -> None:
    s0 = scenario_state('general', np.array([0.0]), model.h)
    plant.reset(s0.position[0], s0.quaternion[0])


def plant_alone(model, duration: float, lock: bool = True) -> tuple[float, float]:
    """(wall seconds, simulated seconds) of ``duration`` s of ``general`` open loop, the
    library's forces at every step's midpoint computed beforehand (not timed)."""
    plant = Plant(model, {'sim.translation_lock': lock, 'sim.apply_lock_torque': not lock})
    res = _open_loop_forces(model, plant, duration)
    _start(model, plant)
    t0 = time.perf_counter()
    done = plant.run(res.force, None if lock else res.lock_torque)
    wall = time.perf_counter() - t0
    return wall, done * plant.dt


CHUNK_STEPS = 500
"""The plant and the bare mj_step take turns every this many physics steps (tens of ms), so
that a change of the machine's load falls on both alike."""


def step_costs(model, duration: float, repeats: int, lock: bool = True
               ) -> tuple[float, float, float, list[float]]:
    """The plant's cost per physics step against the baseline, a bare ``mujoco.mj_step`` of
    the same compiled model along the same run: two plants from the same start state, one
    driven by :meth:`Plant.run` (its checks, its bookkeeping), the other's ``MjData`` by
    nothing but MuJoCo -- per step the forces written into ``ctrl`` (the lock torque into
    ``xfrc_applied``) and one ``mujoco.mj_step``, what any Python program driving this model
    pays at least. They take turns every :data:`CHUNK_STEPS` steps (which goes first
    alternates). Returns (plant us per step, mj_step us per step, their ratio, the ratio of
    every repeat), the figures of the repeat with the least total time."""
    import mujoco
    sim = {'sim.translation_lock': lock, 'sim.apply_lock_torque': not lock}
    forces = _open_loop_forces(model, Plant(model, sim), duration)
    F = np.ascontiguousarray(forces.force)
    T = np.ascontiguousarray(forces.lock_torque)
    n = len(F)
    runs = []
    for _ in range(repeats):
        plant, bare = Plant(model, sim), Plant(model, sim)
        _start(model, plant)
        _start(model, bare)
        m, d = bare.mj_model, bare.mj_data
        ctrl, xfrc, body = d.ctrl, d.xfrc_applied, bare.layout.lower_body
        step = mujoco.mj_step
        t_plant = t_bare = 0.0
        for k, i0 in enumerate(range(0, n, CHUNK_STEPS)):
            i1 = min(n, i0 + CHUNK_STEPS)
            for turn in ((0, 1) if k % 2 == 0 else (1, 0)):
                t0 = time.perf_counter()
                if turn == 0:
                    plant.run(F[i0:i1], None if lock else T[i0:i1])
                    t_plant += time.perf_counter() - t0
                elif lock:
                    for i in range(i0, i1):
                        ctrl[:6] = F[i]
                        step(m, d)
                    t_bare += time.perf_counter() - t0
                else:
                    for i in range(i0, i1):
                        ctrl[:6] = F[i]
                        xfrc[body, 5] = T[i]
                        step(m, d)
                    t_bare += time.perf_counter() - t0
        if plant.steps != n or plant.diverged is not None:
            raise RuntimeError(f'the plant ran {plant.steps} of {n} steps: {plant.diverged}')
        runs.append((t_plant + t_bare, t_plant / n * 1e6, t_bare / n * 1e6))
    _, plant_us, mj_us = min(runs)
    return plant_us, mj_us, plant_us / mj_us, [p / b for _, p, b in runs]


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
    load_before = os.getloadavg()
    model = build_model()
    dt = Plant(model).dt
    plant_runs = [plant_alone(model, args.duration) for _ in range(args.repeats)]
    wall, sim_s = min(plant_runs)
    factor = sim_s / wall
    free_wall, free_sim = min(plant_alone(model, args.duration, lock=False)
                              for _ in range(max(1, args.repeats // 2)))
    plant_us, mj_us, ratio, ratios = step_costs(model, args.duration, args.repeats)
    free_plant_us, free_mj_us, free_ratio, free_ratios = step_costs(
        model, args.duration, max(1, args.repeats // 2), lock=False)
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

    load_after = os.getloadavg()
    machine = {'processor': platform.processor() or platform.machine(),
               'cpus': os.cpu_count(), 'load_before': [round(x, 2) for x in load_before],
               'load_after': [round(x, 2) for x in load_after],
               'mujoco': mujoco.__version__, 'numpy': np.__version__,
               'python': platform.python_version()}
    cmd = 'python ' + ' '.join([os.path.relpath(__file__)] + sys.argv[1:])
    print(f'command: {cmd}')
    print(f'machine: {machine["processor"]}, {machine["cpus"]} cpus, mujoco '
          f'{machine["mujoco"]}, numpy {machine["numpy"]}, python {machine["python"]}, load '
          f'(1, 5, 15 min) {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f} '
          f'before, {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f} after')
    print(f'bare mj_step of the same model along the same run, in turns with the plant (lock '
          f'on): {mj_us:.1f} us per step; the plant {plant_us:.1f} us = {ratio:.3f} x mj_step '
          f'(every repeat: {", ".join(f"{r:.3f}" for r in ratios)})')
    print(f'lock off (lock torque applied): mj_step {free_mj_us:.1f} us, the plant '
          f'{free_plant_us:.1f} us = {free_ratio:.3f} x mj_step (every repeat: '
          f'{", ".join(f"{r:.3f}" for r in free_ratios)})')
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
        'mj_step_us': round(mj_us, 2),
        'plant_step_us': round(plant_us, 2),
        'plant_step_over_mj_step': round(ratio, 4),
        'mj_step_us_lock_off': round(free_mj_us, 2),
        'plant_step_over_mj_step_lock_off': round(free_ratio, 4),
        'closed_loop_rate_hz': round(rate, 1),
        'dds_lockstep_rate_hz': None if dds_lockstep_rate_hz is None
        else round(dds_lockstep_rate_hz, 1),
        'machine': machine,
    }))
    return 0


if __name__ == '__main__':
    sys.exit(main())
