"""``python -m hybrid_robot_dynamics identify BAG -o PARAMS.yaml``: the robot's inertial
parameters from a recorded bag of its ``joint_states``.

:func:`identify` is the verb as a typed function; :func:`add_parser` registers it on the
package's command line. The method and its defaults: doc/identification.md and
:mod:`..identification.pipeline`.

Every output (the params file, ``--report``, ``--plot``) is reserved first as an exclusive
temporary beside its target (:mod:`..outputs`) and renamed into place only when everything
succeeded: a refused input, a failed fit, SIGINT or SIGTERM leave nothing at the outputs.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import sys
import time
from dataclasses import dataclass
from typing import Sequence, TextIO

from ..identification.pipeline import Identification, Observations, Options

DEFAULT_TOPIC = '/joint_states'


@dataclass
class Outcome:
    """What :func:`identify` did: the observations, the identification, the summary lines
    and the wall time (s)."""

    observations: Observations
    identification: Identification
    lines: list
    seconds: float


class _Progress:
    """One progress line on a terminal, rewritten in place (nothing otherwise)."""

    def __init__(self, stream: TextIO, enabled: bool | None = None):
        self.stream = stream
        self.enabled = stream.isatty() if enabled is None else enabled
        self.last = 0.0
        self.shown = False

    def __call__(self, stage: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if done < total and now - self.last < 0.2:
            return
        self.last = now
        frac = min(1.0, done / max(total, 1))
        bar = '#' * int(30 * frac)
        self.stream.write(f'\ridentify: [{bar:<30}] {100 * frac:5.1f}% {stage:<10}')
        self.stream.flush()
        self.shown = True

    def line(self, text: str) -> None:
        if not self.enabled:
            return
        self.stream.write(f'\r{text:<60}' if self.shown else text)
        self.stream.write('\n')
        self.stream.flush()
        self.shown = False


def identify(bag: str, output: str, *, params: str | None = None,
             overrides: Sequence[str] = (), topic: str = DEFAULT_TOPIC,
             report: str | None = None, plot: str | None = None,
             options: Options = Options(), stderr: TextIO = sys.stderr,
             progress: bool | None = None) -> Outcome:
    """Identify the inertial parameters of the robot recorded in ``bag`` and write them, with
    the prior's other parameters, to the ROS 2 params file ``output``.

    ``params`` / ``overrides`` (``NAME:=VALUE``): the prior model (default: the paper's
    robot); its geometry, gravity and limits are kept, its inertial values fill the
    directions the data cannot see. ``topic``: the JointState topic (actuator_A..F).
    ``report``: a JSON report; ``plot``: measured and predicted forces. Raises a
    :class:`~..errors.HybridRobotError` (bad input, a motion that excites too little, a
    refused pose, a failed fit) or an :class:`~..outputs.OutputError`, leaving nothing at
    the outputs.
    """
    from .. import outputs
    from ..cli import load_model
    from ..identification import pipeline
    from ..identification import report as report_mod
    from ..identification.inertial import params_document
    from ..identification.recording import read_recording
    from ..identification.threads import single_blas_thread
    from ..model import build_model
    from ..params import MODEL_PARAMETER_NAMES

    t0 = time.perf_counter()
    options.check()
    outputs.check_outputs([output, report, plot], [bag, params])
    if plot:
        from ..report import check_plot_path
        check_plot_path(plot)
    prior = load_model(params, overrides)
    bar = _Progress(stderr, progress)
    with contextlib.ExitStack() as stack:
        out_fh = stack.enter_context(outputs.atomic_file(output, 'w', encoding='utf-8'))
        rep_fh = (stack.enter_context(outputs.atomic_file(report, 'w', encoding='utf-8'))
                  if report else None)
        png = stack.enter_context(outputs.atomic_path(plot)) if plot else None
        stack.enter_context(single_blas_thread())
        rec = read_recording(bag, topic)
        bar.line(f'identify: {len(rec)} samples of {rec.source}')
        obs = pipeline.observations(rec, prior, options, bar)
        bar.line(f'identify: {len(obs.t)} observations at {obs.decimated_rate_hz:.4g} Hz')
        ident = pipeline.fit(obs, prior, options)
        seconds = time.perf_counter() - t0
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')
        header = [f'Identified by hybrid_robot_dynamics identify on {stamp}',
                  f'from {rec.source} ({obs.samples} samples, {obs.duration_s:.4g} s)',
                  'prior: ' + (params or "the paper's robot (the declared defaults)")
                  + (' with ' + ' '.join(overrides) if overrides else ''),
                  f'rank {ident.base.rank} of {len(ident.names)}, condition number '
                  f'{ident.least_squares.condition:.4g}; inertial parameters identified, '
                  'the rest as the prior']
        values = {n: ident.model.parameters[n] for n in MODEL_PARAMETER_NAMES}
        text = params_document(values, header)
        _check_round_trip(text, values, build_model)
        out_fh.write(text)
        if rep_fh is not None:
            doc = report_mod.report_document(
                obs, ident, options, bag=str(bag), topic=topic, prior=str(params or 'defaults'),
                output=str(output), seconds=seconds)
            json.dump(doc, rep_fh, indent=1, allow_nan=False)
            rep_fh.write('\n')
        if png is not None:
            report_mod.save_plot(png, obs, ident, f'{rec.source}: measured and predicted '
                                 'forces (filtered)')
    lines = report_mod.summary_lines(obs, ident)
    lines.append('wrote ' + ', '.join(x for x in (output, report, plot) if x))
    return Outcome(obs, ident, lines, time.perf_counter() - t0)


def _check_round_trip(text: str, values: dict, build_model) -> None:
    """The written text reads back as the same parameters, and they build a model."""
    from .. import params as params_mod
    from .. import safe_yaml
    from ..identification.errors import SolverError

    flat = params_mod.flatten_params_yaml(safe_yaml.loads(text, source='output'), 'output')
    back = params_mod.merge(params_mod.defaults(), flat)
    for name, v in values.items():
        if (list(back[name]) if isinstance(back[name], (list, tuple)) else back[name]) != (
                list(v) if isinstance(v, (list, tuple)) else v):
            raise SolverError(name, v, 'does not read back from the written file')
    build_model(back)


# -- the command line ---------------------------------------------------------------------

def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``identify`` on the package's command line."""
    d = Options()
    p = subparsers.add_parser(
        'identify', help='identify the inertial parameters from a bag of joint_states',
        description='Identify the robot\'s inertial parameters (masses, inertias, the upper '
                    'platform\'s mass centre and products) from a rosbag2 MCAP bag of '
                    'sensor_msgs/JointState (actuator_A..F: position, velocity, effort), and '
                    'write a physically consistent ROS 2 params file. See '
                    'doc/identification.md.')
    p.add_argument('bag', metavar='BAG', help='the bag (directory, or one .mcap file)')
    p.add_argument('-o', '--output', required=True, metavar='PARAMS.yaml',
                   help='the params file to write (not overwritten if it is an input)')
    p.add_argument('--params', metavar='PRIOR',
                   help='params file of the prior model: geometry, gravity and limits, and '
                        'the inertial values the data cannot see (default: the paper\'s '
                        'robot)')
    p.add_argument('-p', dest='overrides', action='append', default=[], metavar='NAME:=VALUE',
                   help='override one parameter of the prior (repeatable)')
    p.add_argument('--topic', default=DEFAULT_TOPIC,
                   help=f'the JointState topic ({DEFAULT_TOPIC})')
    p.add_argument('--report', metavar='REPORT.json', help='write the report (JSON)')
    p.add_argument('--plot', metavar='FIT.png', help='plot measured and predicted forces')
    p.add_argument('--stroke-cutoff', type=float, default=d.stroke_cutoff_hz, metavar='HZ',
                   help=f'low-pass of the strokes before the kinematics '
                        f'({d.stroke_cutoff_hz:g} Hz)')
    p.add_argument('--force-cutoff', type=float, default=d.force_cutoff_hz, metavar='HZ',
                   help=f'low-pass of the efforts and the regressor ({d.force_cutoff_hz:g} Hz)')
    p.add_argument('--rate', type=float, default=d.decimated_rate_hz, metavar='HZ',
                   help=f'rate the observations are decimated to ({d.decimated_rate_hz:g} Hz)')
    p.add_argument('--max-condition', type=float, default=d.max_condition,
                   help=f'the largest condition number accepted ({d.max_condition:g})')
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """The ``identify`` verb from parsed arguments; errors propagate as the package CLI's
    one-line errors (exit status 2)."""
    from ..cli import CliError
    from ..outputs import exit_on_signals

    try:
        import cvxpy  # noqa: F401 - say so in one line when the fit's solver is missing
        import scipy  # noqa: F401
    except ImportError as err:
        raise CliError(f'identify needs scipy and cvxpy (with clarabel): {err}; they are in '
                       'requirements.txt') from err
    try:
        options = Options(stroke_cutoff_hz=args.stroke_cutoff,
                          force_cutoff_hz=args.force_cutoff,
                          decimated_rate_hz=args.rate, max_condition=args.max_condition)
        options.check()
    except ValueError as err:
        raise CliError(f'identify: {err}') from err
    with exit_on_signals():
        outcome = identify(args.bag, args.output, params=args.params, overrides=args.overrides,
                           topic=args.topic, report=args.report, plot=args.plot,
                           options=options, stderr=sys.stderr)
    for line in outcome.lines:
        print(line)
    print(f'identify took {outcome.seconds:.3g} s for {outcome.observations.duration_s:.4g} s '
          'of recording')
    return 0
