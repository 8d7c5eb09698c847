"""``python -m hybrid_robot_dynamics <verb> ...``: argument parsing and error reporting only.

Verbs: ``simulate`` (the paper's scenarios through the library, to CSV / PNG / a summary).
Every error becomes one line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from typing import Callable, Sequence

from .errors import HybridRobotError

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


def _simulate(args) -> int:
    import numpy as np

    from . import report
    from .dynamics import PlatformState, inverse_dynamics
    from .trajectories import scenario_state, time_grid

    model = load_model(args.params, args.overrides)
    try:
        t = time_grid(args.dt, args.duration)
    except ValueError as err:
        raise CliError(str(err)) from err
    state = scenario_state(args.scenario, t, model.h)
    result = inverse_dynamics(model, state)
    report.write_csv(args.csv, t, result.displacement, result.velocity, result.force,
                     result.power, extra=[('tau_lock', result.lock_torque)])
    static = inverse_dynamics(model, PlatformState.at_rest(state.position[:1],
                                                           state.quaternion[:1]))
    title = (f'scenario {args.scenario}, inertia.reference = '
             f'{model.parameters["inertia.reference"]}')
    if args.plot:
        report.plot(args.plot, t, result.force, result.power, title)
    print(report.summary_text(t, result.force, result.power, static.force[0], title))
    print(report.lock_text(t, result.lock_torque, float(static.lock_torque[0]),
                           model.parameters['geometry.lower_first_axis']))
    print(f'min normalised singular value {np.min(result.min_singular_value):.4f}, '
          f'max condition {np.max(result.condition):.3f}')
    print(f'wrote {args.csv}' + (f' and {args.plot}' if args.plot else ''))
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .trajectories import SCENARIOS

    parser = _Parser(prog='hybrid_robot_dynamics',
                     description='Inverse dynamics of the two-module hybrid parallel robot.')
    sub = parser.add_subparsers(dest='verb', metavar='VERB', parser_class=_Parser)
    sim = sub.add_parser('simulate', help='run a paper scenario through the inverse dynamics',
                         description='Run one of the paper\'s eq. 5 scenarios through the '
                                     'inverse dynamics; write the MODEL.md CSV, optionally '
                                     'a plot, and print a summary.')
    sim.add_argument('--scenario', required=True, choices=sorted(SCENARIOS))
    _model_args(sim)
    sim.add_argument('--dt', type=float, default=0.01, help='sample spacing, s (0.01)')
    sim.add_argument('--duration', type=float, default=3.0, help='duration, s (3.0)')
    sim.add_argument('--csv', required=True, metavar='OUT.csv')
    sim.add_argument('--plot', metavar='OUT.png')
    sim.set_defaults(func=_simulate)
    from .bag.cli import add_parsers as add_bag_parsers  # record, play, process, info
    from .sim.cli import add_parser as add_closed_loop_parser  # closed-loop (MuJoCo)
    add_bag_parsers(sub)
    add_closed_loop_parser(sub)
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
        print(f'error: {err.filename or ""}: {err.strerror}', file=sys.stderr)
    except KeyboardInterrupt:
        print('error: interrupted', file=sys.stderr)
        return 130
    return EXIT_USAGE


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``hybrid_robot_dynamics``."""
    return run(sys.argv[1:] if argv is None else argv)


def simulate_main(argv: Sequence[str] | None = None) -> int:
    """Console script ``simulate``: same as ``hybrid_robot_dynamics simulate``."""
    return run(['simulate'] + list(sys.argv[1:] if argv is None else argv))
