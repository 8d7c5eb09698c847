"""``python -m hybrid_robot_dynamics <verb> ...``: argument parsing and error reporting only.

Verbs: ``simulate`` (the paper's scenarios through the library, to CSV / PNG / a summary);
``identify`` (:mod:`.verbs.identify`); the bag verbs and ``closed-loop``.
Every error becomes one line on stderr and exit status 2, never a traceback. ``simulate``
runs under :func:`outputs.exit_on_signals`: SIGINT gives status 130 and SIGTERM / SIGHUP
128 + the signal number, and no temporary file is left behind.
"""

from __future__ import annotations

import argparse
import sys
from typing import Callable, Sequence

from .errors import HybridRobotError
from .outputs import Terminated

EXIT_USAGE = 2


class CliError(Exception):
    """An error to report as one line (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2, like every other error
        raise CliError(f'{self.prog}: {message}')


def _model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument('--params', metavar='FILE',
                   help='ROS 2 params file (default: the paper\'s robot, '
                        'config/hybrid_robot.yaml)')
    p.add_argument('-p', dest='overrides', action='append', default=[],
                   metavar='NAME:=VALUE',
                   help='override one parameter, as --ros-args -p does (repeatable)')


def load_model(params_file: str | None, overrides: Sequence[str]):
    """The model from a params file (or the defaults) plus ``NAME:=VALUE`` overrides."""
    from . import params
    from .model import build_model

    base = params.load_params_file(params_file) if params_file else params.defaults()
    over = dict(params.parse_override(text) for text in overrides)
    return build_model(over, base=base)


def whole_periods_text(duration: float, period: float, unit: str, detail: str = '') -> str:
    """'' when ``duration`` is a whole number (>= 1) of ``period`` (to 1e-9 of it), else the
    reason (to follow ``--duration X s: ``), naming the nearest durations that are: a run
    never silently covers another span than the one asked for, nor nothing at all. ``unit``
    names one period (``'control period'``), ``detail`` follows its length (``' at --rate 2
    Hz'``)."""
    import math

    k = duration / period
    n = round(k)
    if n >= 1 and abs(n * period - duration) <= 1e-9 * duration:
        return ''
    lo = math.floor(k)
    if lo < 1:
        return (f'shorter than one {unit} ({period:g} s{detail}): nothing would be computed; '
                f'use a multiple of {period:g} s')
    choice = ' or '.join(f'{x * period:.12g}' for x in (lo, lo + 1))
    return f'not a whole number of {unit}s ({period:g} s{detail}); use {choice} s'


SIMULATE_MAX_SAMPLES = 1_000_000
"""The most samples ``simulate`` computes (round(duration / dt) + 1): 10,000 s at the default
dt. The CSV is written in blocks, so memory stays bounded below it; beyond it, the run is
refused before anything is computed."""

SIMULATE_BLOCK = 65_536
"""Samples computed and written per block."""


def _simulate(args) -> int:
    from . import outputs
    from .trajectories import EXCITATION, PERIOD_S, sample_count

    if args.duration is None:  # the motion's own: 3 s, or two periods of the excitation
        args.duration = 2 * args.period if args.scenario == EXCITATION else PERIOD_S
    try:
        n = sample_count(args.dt, args.duration)
    except ValueError as err:
        raise CliError(f'simulate: {err}') from err
    if not args.duration > 0.0:
        raise CliError(f'simulate: --duration {args.duration:g} s: must be > 0 (a run of 0 s '
                       'computes nothing)')
    whole = whole_periods_text(args.duration, args.dt, 'step', ' of --dt')
    if whole:
        raise CliError(f'simulate: --duration {args.duration:g} s: {whole}')
    if n > SIMULATE_MAX_SAMPLES:
        raise CliError(f'simulate: --duration {args.duration:g} s at --dt {args.dt:g} s is '
                       f'{n} samples, more than the {SIMULATE_MAX_SAMPLES} simulate computes '
                       f'(at this dt at most {(SIMULATE_MAX_SAMPLES - 1) * args.dt:g} s)')
    outputs.check_outputs([args.csv, args.plot], [args.params])
    if args.plot:
        from . import report
        report.check_plot_path(args.plot)
    model = load_model(args.params, args.overrides)
    with outputs.exit_on_signals():
        return _simulate_run(args, model, n)


def _simulate_run(args, model, n: int) -> int:
    """Both outputs are reserved first (exclusive temporaries, targets checked) and appear
    only when everything succeeded."""
    import contextlib

    import numpy as np

    from . import outputs, report
    from .dynamics import PlatformState, inverse_dynamics
    from .trajectories import scenario_state
    from .verbs.motion import motion_from_args

    scenario, line = motion_from_args(args, model)
    if line:
        print(line)
    t = np.arange(n) * args.dt  # exactly trajectories.time_grid(dt, duration)
    first = scenario_state(scenario, t[:1], model.h)
    static = inverse_dynamics(model, PlatformState.at_rest(first.position, first.quaternion))
    kept = {f: [] for f in ('force', 'power', 'lock_torque', 'min_singular_value',
                            'condition')}
    with contextlib.ExitStack() as stack:
        png = stack.enter_context(outputs.atomic_path(args.plot)) if args.plot else None
        fh = stack.enter_context(report.open_csv(args.csv))
        fh.write(report.csv_header(['tau_lock']))
        for start in range(0, n, SIMULATE_BLOCK):
            tb = t[start:start + SIMULATE_BLOCK]
            res = inverse_dynamics(model, scenario_state(scenario, tb, model.h))
            report.write_rows(fh, np.hstack([report.csv_table(
                tb, res.displacement, res.velocity, res.force, res.power),
                res.lock_torque[:, None]]))
            for f, parts in kept.items():
                parts.append(getattr(res, f))
        force, power, tau, smin, cond = (np.concatenate(parts) for parts in kept.values())
        title = (f'scenario {args.scenario}, inertia.reference = '
                 f'{model.parameters["inertia.reference"]}')
        if png is not None:
            report.save_plot(png, report.plot_format(args.plot), t, force, power, title)
    print(report.summary_text(t, force, power, static.force[0], title))
    print(report.lock_text(t, tau, float(static.lock_torque[0]),
                           model.parameters['geometry.lower_first_axis']))
    print(f'min normalised singular value {np.min(smin):.4f}, '
          f'max condition {np.max(cond):.3f}')
    print(f'wrote {args.csv}' + (f' and {args.plot}' if args.plot else ''))
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .verbs.motion import add_motion_args

    parser = _Parser(prog='hybrid_robot_dynamics',
                     description='Inverse dynamics of the two-module hybrid parallel robot.')
    sub = parser.add_subparsers(dest='verb', metavar='VERB', parser_class=_Parser)
    sim = sub.add_parser('simulate', help='run a paper scenario through the inverse dynamics',
                         description='Run one of the paper\'s eq. 5 scenarios (or the '
                                     'excitation motion) through the inverse dynamics; '
                                     'write the exchange CSV (see doc/model.md), optionally '
                                     'a plot, and print a summary.')
    add_motion_args(sim)
    _model_args(sim)
    sim.add_argument('--dt', type=float, default=0.01, help='sample spacing, s (0.01)')
    sim.add_argument('--duration', type=float, default=None,
                     help=f'duration, s (3.0; excitation: two periods); at most '
                          f'{SIMULATE_MAX_SAMPLES} samples')
    sim.add_argument('--csv', required=True, metavar='OUT.csv')
    sim.add_argument('--plot', metavar='OUT.png')
    sim.set_defaults(func=_simulate)
    from .bag.cli import add_parsers as add_bag_parsers  # record, play, process, info
    from .sim.cli import add_parser as add_closed_loop_parser  # closed-loop (MuJoCo)
    from .verbs.identify import add_parser as add_identify_parser
    add_bag_parsers(sub)
    add_closed_loop_parser(sub)
    add_identify_parser(sub)
    return parser


def run(argv: Sequence[str] | None, parser_factory: Callable[[], argparse.ArgumentParser]
        = build_parser) -> int:
    """Parse ``argv`` and run the verb; every error is one line on stderr, status 2."""
    try:
        parser = parser_factory()
        args = parser.parse_args(argv)
        if not getattr(args, 'func', None):
            raise CliError(f'{parser.prog}: choose a verb: '
                           + ', '.join(sorted(parser._subparsers._group_actions[0].choices)))
        return args.func(args)
    except (CliError, HybridRobotError) as err:
        print('error: ' + ' '.join(str(err).split()), file=sys.stderr)
    except OSError as err:
        text = (f'{err.filename}: {err.strerror}' if err.strerror and err.filename is not None
                else str(err))
        print('error: ' + ' '.join(text.split()), file=sys.stderr)
    except KeyboardInterrupt:
        print('error: interrupted', file=sys.stderr)
        return 130
    except Terminated as err:  # SIGTERM / SIGHUP under outputs.exit_on_signals: quietly
        return int(err.code)
    return EXIT_USAGE


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``hybrid_robot_dynamics``."""
    return run(sys.argv[1:] if argv is None else argv)


def simulate_main(argv: Sequence[str] | None = None) -> int:
    """Console script ``simulate``: same as ``hybrid_robot_dynamics simulate``."""
    return run(['simulate'] + list(sys.argv[1:] if argv is None else argv))
