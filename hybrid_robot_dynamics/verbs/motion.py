"""The motion options shared by ``simulate`` and ``closed-loop``: ``--scenario`` (the paper's
three or ``excitation``) and the excitation's settings."""

from __future__ import annotations

import argparse


def add_motion_args(p: argparse.ArgumentParser) -> None:
    """``--scenario`` and ``--period``, ``--harmonics``, ``--amplitude``, ``--seed``."""
    from ..trajectories import MOTIONS, Excitation

    d = Excitation()
    p.add_argument('--scenario', required=True, choices=sorted(MOTIONS),
                   help='the paper\'s eq. 5 scenarios, or excitation: a periodic Fourier '
                        'motion chosen for identification (doc/identification.md)')
    g = p.add_argument_group('excitation', 'settings of --scenario excitation')
    g.add_argument('--period', type=float, default=d.period_s, metavar='S',
                   help=f'period, s ({d.period_s:g})')
    g.add_argument('--harmonics', type=int, default=d.harmonics,
                   help=f'harmonics of the Fourier series ({d.harmonics})')
    g.add_argument('--amplitude', type=float, default=d.amplitude,
                   help=f'fraction of the largest amplitude within the limits '
                        f'({d.amplitude:g})')
    g.add_argument('--seed', type=int, default=d.seed, help=f'seed of the draws ({d.seed})')


def motion_from_args(args, model):
    """The motion ``scenario_state`` takes, and the line that says what it is (None for the
    paper's scenarios). :class:`~..cli.CliError` for bad excitation settings."""
    from ..cli import CliError
    from ..trajectories import EXCITATION, Excitation, motion

    if args.scenario != EXCITATION:
        return args.scenario, None
    try:
        m = motion(EXCITATION, model, Excitation(
            period_s=args.period, harmonics=args.harmonics, amplitude=args.amplitude,
            seed=args.seed))
    except ValueError as err:
        raise CliError(f'--scenario excitation: {err}') from err
    s = m.settings
    return m, (f'excitation: period {s.period_s:g} s, {s.harmonics} harmonics, amplitude '
               f'{s.amplitude:g}, seed {s.seed}: candidate {m.candidate} of {s.candidates}, '
               f'condition number {m.condition:.4g}')
