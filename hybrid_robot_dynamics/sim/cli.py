"""``python -m hybrid_robot_dynamics closed-loop ...``: the simulated robot under the reference
controller (or open loop), argument parsing and reporting only.

``-p NAME:=VALUE`` sets the controller's model (the node's parameters), ``--plant-param
NAME:=VALUE`` the simulated robot (model parameters and ``sim.*``), both on the params file
of ``--params`` (default: the paper's robot), so a wrong model can be tried on purpose.
The output is a table and, last, one JSON line with the run's figures.

Everything is checked before any work: the outputs (``--csv``, ``--plot``: not an input, not
named twice, not a symlink, in an existing directory, a plot format matplotlib writes; their
temporaries are created at once), then the inputs and settings, then the run's size
(:func:`.loop.plan_run`: a whole number of periods, at most ``MAX_PERIODS`` periods and
``MAX_STEPS`` physics steps). Exit status: 0, 2 for anything refused (one line on stderr),
3 when the simulation diverged or the robot reached a cylinder's end stop (the table, the
JSON line and the outputs cover the run up to the divergence, or the whole run for an end
stop; stderr says why in one line), 130 on SIGINT.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

EXIT_DIVERGED = 3
"""Exit status of a run whose simulation diverged (non-finite state, loop-closure residual,
or any other divergence the plant reports) or whose robot reached a cylinder's end stop (the
run did not do what was asked, even if the simulation went on)."""

EPILOG = ('Prints a table and ends with one JSON line: max_position_error_m, '
          'max_orientation_error_rad, max_stroke_error_m, max_lower_yaw_rad, '
          'rms_feedback_force_N, sim_seconds, wall_seconds (and mode, scenario, diverged, '
          'end_stop). '
          'The duration must be a whole number of periods of --rate; a run takes at most '
          '1,000,000 periods and 6,000,000 physics steps. Exit status: 0 done, 2 refused '
          '(one line on stderr), 3 the simulation diverged (figures up to there) or a leg '
          'reached its end stop (the reason on stderr), 130 interrupted.')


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
    import contextlib

    from .. import report
    from ..outputs import atomic_file, atomic_path, check_outputs, exit_on_signals
    from .loop import series_csv_header

    # the outputs first, before any input is read: then their temporaries, which also
    # refuse a symlink, a target that is not a regular file and a missing directory
    check_outputs([args.csv, args.plot], [args.params, args.forces])
    if args.plot:
        report.check_plot_path(args.plot)
    with exit_on_signals(), contextlib.ExitStack() as stack:
        fh = stack.enter_context(atomic_file(args.csv, 'w', encoding='ascii', newline='\n')) \
            if args.csv else None
        png = stack.enter_context(atomic_path(args.plot)) if args.plot else None
        run = _prepare(args)
        if fh is not None:
            fh.write(series_csv_header())
        result, plant, title = run(keep_series=png is not None, csv=fh)
        if png is not None:
            from .loop import plot
            plot(png, result, title, report.plot_format(args.plot))
    return _report(args, result, plant, title)


def _prepare(args):
    """Read and check every input and setting, and the run's size, before any work; the run
    to do, as a function of (keep_series, csv)."""
    from .. import params
    from ..errors import ParameterError
    from ..model import build_model
    from .builder import sim_settings
    from .controller import controller_gains
    from ..trajectories import EXCITATION, PERIOD_S
    from ..verbs.motion import motion_from_args
    from .loop import closed_loop, forces_loop, open_loop, plan_run, read_forces_csv
    from .plant import Plant

    base = params.load_params_file(args.params) if args.params else params.defaults()
    ctrl_over = dict(params.parse_override(t) for t in args.overrides)
    for name, value in ctrl_over.items():
        if name in params.SIM_PARAMETER_NAMES:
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
    settings = sim_settings(sim_over)
    if args.duration is None:  # the motion's own: 3 s, or two periods of the excitation
        args.duration = 2 * args.period if args.scenario == EXCITATION else PERIOD_S
    open_loop_run = args.open_loop or args.forces
    plan_run(args.rate, args.duration, settings.timestep,
             'record period' if open_loop_run else 'control period')
    table = read_forces_csv(args.forces) if args.forces else None
    plant = Plant(plant_model, settings)
    scenario, line = motion_from_args(args, controller_model)
    if line:
        print(line)
    if args.open_loop:
        what = 'open loop on the library\'s forces (step midpoints)'
    elif args.forces:
        what = f'open loop on {args.forces} ({len(table.t)} samples, interpolated)'
    else:
        ff = 'feedforward + PD' if gains.feedforward else 'PD only'
        what = (f'closed loop, {ff}, kp {_gain_text(gains.kp)} N/m, kd '
                f'{_gain_text(gains.kd)} N s/m at {args.rate:g} Hz')
    title = f'scenario {args.scenario}: {what}'

    def run(**out):
        if args.open_loop:
            r = open_loop(controller_model, plant, scenario, args.duration, args.rate, **out)
        elif args.forces:
            r = forces_loop(table, plant, scenario, args.duration, args.rate, **out)
        else:
            r = closed_loop(controller_model, plant, scenario, gains, args.rate,
                            args.duration, **out)
        return r, plant, title
    return run


def _report(args, result, plant, title: str) -> int:
    from ..errors import cut

    s = result.summary()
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
    # a figure that is not finite (a state gone non-finite) is null, never NaN or 0.0
    print(json.dumps({k: None if isinstance(v, float) and not math.isfinite(v) else v
                      for k, v in s.items()}), flush=True)
    if result.diverged:
        reason = cut(' '.join(str(result.diverged).split()), 400)
        print(f'error: closed-loop: the simulation diverged: {reason}; the figures cover '
              f't = 0 .. {result.sim_seconds:.6g} s of the {args.duration:g} s asked for',
              file=sys.stderr)
        return EXIT_DIVERGED
    if result.end_stop:
        print(f'error: closed-loop: the robot reached an end stop: '
              f'{cut(result.end_stop, 400)}', file=sys.stderr)
        return EXIT_DIVERGED
    return 0


def _gain_text(g) -> str:
    return f'{g[0]:g}' if len(set(g.tolist())) == 1 else '[' + ', '.join(f'{x:g}' for x in g) \
        + ']'
