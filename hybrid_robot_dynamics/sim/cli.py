"""``python -m hybrid_robot_dynamics closed-loop ...``: the simulated robot under the reference
controller (or open loop), argument parsing and reporting only.

``-p NAME:=VALUE`` sets the controller's model (the node's parameters), ``--plant-param
NAME:=VALUE`` the simulated robot (model parameters and ``sim.*``), both on the params file
of ``--params`` (default: the paper's robot), so a wrong model can be tried on purpose.
The output is a table and, last, one JSON line with the run's figures.
"""

from __future__ import annotations

import argparse
import json

EPILOG = ('Prints a table and ends with one JSON line: max_position_error_m, '
          'max_orientation_error_rad, max_stroke_error_m, max_lower_yaw_rad, '
          'rms_feedback_force_N, sim_seconds, wall_seconds (and mode, scenario, diverged).')


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``closed-loop`` verb on ``subparsers`` (of the package's CLI)."""
    from ..verbs.motion import add_motion_args

    p = subparsers.add_parser(
        'closed-loop', help='the simulated robot (MuJoCo) tracking a scenario',
        description='Run a paper scenario on the simulated robot: the library\'s forces and '
                    'references into the actuator PD plus feedforward (closed loop), or the '
                    'library\'s forces alone (--open-loop), or forces from a CSV (--forces).',
        epilog=EPILOG)
    add_motion_args(p)
    p.add_argument('--params', metavar='FILE',
                   help='ROS 2 params file for both the controller\'s model and the plant '
                        '(default: the paper\'s robot)')
    p.add_argument('-p', dest='overrides', action='append', default=[], metavar='NAME:=VALUE',
                   help='override a parameter of the controller\'s model (repeatable)')
    p.add_argument('--plant-param', dest='plant_overrides', action='append', default=[],
                   metavar='NAME:=VALUE',
                   help='override a model or sim.* parameter of the simulated robot '
                        '(repeatable)')
    p.add_argument('--kp', type=float, help='stroke gain, N/m (default 2e4)')
    p.add_argument('--kd', type=float, help='stroke-rate gain, N s/m (default 2000)')
    p.add_argument('--no-feedforward', action='store_true', help='PD only')
    p.add_argument('--max-effort', type=float, help='clip the command to +-N (0: none)')
    mode = p.add_mutually_exclusive_group()
    mode.add_argument('--open-loop', action='store_true',
                      help='drive the plant with the library\'s forces alone, evaluated at '
                           'every physics step\'s midpoint')
    mode.add_argument('--forces', metavar='FORCES.csv',
                      help='drive the plant open loop with forces from a CSV (t, f_A..f_F; '
                           'other columns ignored except tau_lock), interpolated linearly')
    p.add_argument('--rate', type=float, default=1000.0,
                   help='control rate, Hz (closed loop; also the recording rate) (1000)')
    p.add_argument('--duration', type=float, default=None,
                   help='simulated time, s (3.0; excitation: two periods)')
    p.add_argument('--csv', metavar='OUT.csv', help='write the time series')
    p.add_argument('--plot', metavar='OUT.png', help='plot stroke and platform errors')
    p.set_defaults(func=run)
    return p


def _split_plant(overrides) -> tuple[dict, dict]:
    from .. import params

    model, sim = {}, {}
    for text in overrides:
        name, value = params.parse_override(text)
        (sim if name in params.SIM_PARAMETER_NAMES else model)[name] = value
    return model, sim


def run(args) -> int:
    """Run the verb; errors propagate as the package CLI's one-line errors (status 2)."""
    from ..cli import CliError
    from ..outputs import OutputError

    try:
        import mujoco  # noqa: F401 - the plant needs it; say so in one line if it is missing
    except ImportError as err:
        raise CliError('closed-loop needs the mujoco package (pip install mujoco; it is in '
                       'requirements.txt)') from err
    try:
        return _run(args)
    except OutputError as err:
        raise CliError(str(err)) from err


def _run(args) -> int:
    from .. import params
    from ..model import build_model
    from ..outputs import check_outputs
    from .controller import controller_gains
    from .loop import (
        closed_loop,
        forces_loop,
        open_loop,
        plot,
        read_forces_csv,
        write_series_csv,
    )
    from .plant import Plant

    check_outputs([args.csv, args.plot], [args.params, args.forces])
    base = params.load_params_file(args.params) if args.params else params.defaults()
    ctrl_over = dict(params.parse_override(t) for t in args.overrides)
    for name, value in ctrl_over.items():
        if name in params.SIM_PARAMETER_NAMES:
            from ..errors import ParameterError
            raise ParameterError(name, value, 'a sim.* parameter belongs to the plant: use '
                                 '--plant-param')
    controller_model = build_model(ctrl_over, base=base)
    plant_model_over, sim_over = _split_plant(args.plant_overrides)
    plant_model = build_model(plant_model_over, base=base)
    gains_over = {}
    if args.kp is not None:
        gains_over['kp'] = [args.kp]
    if args.kd is not None:
        gains_over['kd'] = [args.kd]
    if args.no_feedforward:
        gains_over['feedforward'] = False
    if args.max_effort is not None:
        gains_over['max_effort'] = [args.max_effort]
    gains = controller_gains(gains_over)
    plant = Plant(plant_model, sim_over)
    from ..trajectories import motion_duration
    from ..verbs.motion import motion_from_args
    scenario, line = motion_from_args(args, controller_model)
    if line:
        print(line)
    if args.duration is None:
        args.duration = motion_duration(scenario)
    if args.open_loop:
        result = open_loop(controller_model, plant, scenario, args.duration, args.rate)
        what = 'open loop on the library\'s forces (step midpoints)'
    elif args.forces:
        table = read_forces_csv(args.forces)
        result = forces_loop(table, plant, scenario, args.duration, args.rate)
        what = f'open loop on {args.forces} ({len(table.t)} samples, interpolated)'
    else:
        result = closed_loop(controller_model, plant, scenario, gains, args.rate,
                             args.duration)
        ff = 'feedforward + PD' if gains.feedforward else 'PD only'
        what = (f'closed loop, {ff}, kp {_gain_text(gains.kp)} N/m, kd '
                f'{_gain_text(gains.kd)} N s/m at {args.rate:g} Hz')
    s = result.summary()
    title = f'scenario {args.scenario}: {what}'
    if args.csv:
        write_series_csv(args.csv, result)
    if args.plot:
        plot(args.plot, result, title)
    print(title)
    print(f'plant: sim.timestep {plant.dt:g} s, {plant.settings.integrator}, translation '
          f'lock {"on" if plant.settings.translation_lock else "off"}'
          + (', lock torque applied' if plant.settings.apply_lock_torque
             and not plant.settings.translation_lock else '')
          + (f', payload {plant.settings.payload_mass:g} kg' if plant.settings.payload_mass
             else ''))
    rows = [('max |G - G_ref|', s['max_position_error_m'], 'm'),
            ('max orientation error', s['max_orientation_error_rad'], 'rad'),
            ('max |lambda - lambda_ref|', s['max_stroke_error_m'], 'm'),
            ('max |lower yaw|', s['max_lower_yaw_rad'], 'rad'),
            ('rms feedback force', s['rms_feedback_force_N'], 'N'),
            ('simulated', s['sim_seconds'], 's'),
            ('wall clock', s['wall_seconds'], 's')]
    for label, value, unit in rows:
        print(f'{label:>28}  {value:12.4e} {unit}')
    if result.diverged:
        print(f'diverged: {result.diverged}')
    if args.csv or args.plot:
        print('wrote ' + ' and '.join(x for x in (args.csv, args.plot) if x))
    print(json.dumps(s))
    return 0


def _gain_text(g) -> str:
    return f'{g[0]:g}' if len(set(g.tolist())) == 1 else '[' + ', '.join(f'{x:g}' for x in g) \
        + ']'
