"""Command-line verbs of the bag subsystem: ``record``, ``play``, ``process``, ``info``.

:func:`add_parsers` registers them on ``python -m hybrid_robot_dynamics``; the ``bag_*``
console scripts call the same verbs. Argument parsing only: the work is in the modules named
after the verbs. Errors become one line on stderr and exit status 2 (through
:func:`hybrid_robot_dynamics.cli.run`).
"""

from __future__ import annotations

import sys
from typing import Sequence

from ..msgtypes import MessageTypeError
from ..outputs import OutputError
from .errors import BagError

ERRORS = (BagError, MessageTypeError, OutputError)
"""What the verbs turn into one line on stderr and exit status 2."""


def _cli_error(err: Exception):
    from ..cli import CliError
    return CliError(str(err))


def _record(args) -> int:
    from . import record
    try:
        return record.run_record(args.output, args.topics, duration_s=args.duration,
                                 max_messages=args.max_messages,
                                 flush_interval_s=args.flush_interval,
                                 compression=args.compression, stderr=sys.stderr)
    except ERRORS as err:
        raise _cli_error(err) from err


def _play(args) -> int:
    from . import play
    try:
        remaps = dict(play.parse_remap(r) for r in args.remap)
        return play.run_play(args.bag, rate=args.rate, loop=args.loop, topics=args.topics,
                             remaps=remaps, wait_for_subscribers_s=args.wait_for_subscribers,
                             min_subscribers=args.min_subscribers, stderr=sys.stderr)
    except ERRORS as err:
        raise _cli_error(err) from err


def node_settings(params_file: str | None, overrides: Sequence[str]
                  ) -> tuple[list[str], dict]:
    """Split ``-p NAME:=VALUE`` overrides into the model's (returned as texts, for
    :func:`..cli.load_model`) and the node parameters' (``params.NODE_PARAMETERS``, e.g.
    ``limits.on_violation``, ``base_frame``), validated; node parameters set in the params
    file count too, ``-p`` wins."""
    from .. import params
    node_names = {p.name for p in params.NODE_PARAMETERS}
    node: dict = {}
    if params_file:
        from .. import safe_yaml
        from ..errors import ParameterError
        try:
            doc = safe_yaml.load_file(params_file)
        except safe_yaml.YamlError as err:
            raise ParameterError(str(params_file), None,
                                 str(err).removeprefix(f'{params_file}: ')) from None
        flat = params.flatten_params_yaml(doc, str(params_file))
        node.update({n: params.coerce(n, v) for n, v in flat.items() if n in node_names})
    model_texts = []
    for text in overrides:
        name, value = params.parse_override(text)
        if name in node_names:
            node[name] = params.coerce(name, value)
        else:
            model_texts.append(text)
    return model_texts, node


def _process(args) -> int:
    from ..cli import CliError, load_model
    from . import process
    from ..outputs import check_outputs
    try:   # before any input is read: no output may be, or be inside, an input
        check_outputs([args.output, args.csv], [args.bag, args.params])
    except ERRORS as err:
        raise _cli_error(err) from err
    model_texts, node = node_settings(None, args.overrides)
    if args.params:   # the bounded reader first: a hostile file is refused before anything
        node = {**node_settings(args.params, ())[1], **node}
    model = load_model(args.params, model_texts)  # reports a bad params file in one line
    base_frame = node.get('base_frame', setpoint_default_frame())
    if args.base_frame is not None:
        if 'base_frame' in node and node['base_frame'] != args.base_frame:
            raise CliError(f'--base-frame {args.base_frame!r} contradicts base_frame = '
                           f'{node["base_frame"]!r} (-p or params file): give one')
        base_frame = args.base_frame
    from ..outputs import exit_on_signals
    try:
        with exit_on_signals():
            rep = process.process_bag(args.bag, args.output, model,
                                      setpoint_topic=args.setpoint_topic, csv=args.csv,
                                      base_frame=base_frame, stderr=sys.stderr,
                                      on_violation=node.get('limits.on_violation', 'reject'),
                                      max_points=node.get('max_points'),
                                      inputs=(args.params,) if args.params else ())
    except ERRORS as err:
        raise _cli_error(err) from err
    lines = rep.summary().splitlines()
    print(lines[0])
    for line in lines[1:]:
        print('warning: ' + line, file=sys.stderr)
    return 0


def setpoint_default_frame() -> str:
    from ..interface import BASE_FRAME_DEFAULT as DEFAULT_BASE_FRAME
    return DEFAULT_BASE_FRAME


def _info(args) -> int:
    from . import info
    try:
        warnings: list = []
        text = info.info_text(args.bag, warnings)
        for line in warnings:
            print(f'warning: {line}', file=sys.stderr)
        sys.stdout.write(text)
    except ERRORS as err:
        raise _cli_error(err) from err
    return 0


def _positive(text: str) -> float:
    import argparse
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not v > 0 or v != v or v == float('inf'):
        raise argparse.ArgumentTypeError(f'must be a positive number, got {text!r}')
    return v


def _non_negative(text: str) -> float:
    import argparse
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not v >= 0 or v == float('inf'):
        raise argparse.ArgumentTypeError(f'must be a number >= 0, got {text!r}')
    return v


def add_parsers(sub) -> None:
    """Register ``record``, ``play``, ``process`` and ``info`` on an argparse subparsers."""
    from ..cli import _model_args

    rec = sub.add_parser('record', help='record topics into a rosbag2 MCAP bag',
                         description='Subscribe to TOPICs (types discovered from the graph) '
                                     'and write a rosbag2 bag (metadata.yaml + BAG_0.mcap) as '
                                     '`ros2 bag record -s mcap -o BAG` does. Stop with SIGINT '
                                     '(or SIGTERM); chunks are written at least every '
                                     '--flush-interval seconds.')
    rec.add_argument('-o', '--output', required=True, metavar='BAG')
    rec.add_argument('topics', nargs='+', metavar='TOPIC')
    rec.add_argument('--duration', type=_positive, metavar='S',
                     help='stop after S seconds of recording')
    rec.add_argument('--max-messages', type=int, metavar='N',
                     help='stop after N messages in all')
    rec.add_argument('--flush-interval', type=_positive, default=0.5, metavar='S',
                     help='close the pending chunk at least every S seconds (0.5)')
    rec.add_argument('--compression', choices=('zstd', 'none'), default='zstd',
                     help='chunk compression (zstd, as rosbag2\'s MCAP default)')
    rec.set_defaults(func=_record)

    pl = sub.add_parser('play', help='publish a bag\'s messages with their recorded timing',
                        description='Publish the messages of BAG with their recorded timing, '
                                    'like `ros2 bag play`. First waits until every played '
                                    'topic has a matched subscriber.')
    pl.add_argument('bag', metavar='BAG')
    pl.add_argument('--rate', type=_positive, default=1.0, metavar='R',
                    help='playback rate factor (1.0)')
    pl.add_argument('--loop', action='store_true', help='play again and again until SIGINT')
    pl.add_argument('--topics', nargs='+', metavar='TOPIC', help='play only these topics')
    pl.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                    help='publish topic FROM on TO (repeatable)')
    pl.add_argument('--wait-for-subscribers', type=_non_negative, default=5.0, metavar='S',
                    help='wait up to S seconds for a matched subscriber on every played '
                         'topic before starting (5.0; 0: do not wait)')
    pl.add_argument('--min-subscribers', type=int, default=1, metavar='N',
                    help='subscribers each played topic must have matched before starting (1)')
    pl.set_defaults(func=_play)

    pr = sub.add_parser('process', help='a bag\'s setpoints through the inverse dynamics, '
                                        'offline',
                        description='Read the setpoints of BAG without DDS, compute the '
                                    'node\'s outputs in batches and write them to the bag '
                                    'OUT_BAG (actuator_forces, actuator_powers, '
                                    'actuator_states, lock_torque); optionally the exchange '
                                    'CSV with a tau_lock column. Limits (-p limits.*) are '
                                    'handled by -p limits.on_violation:=reject (default: '
                                    'such setpoints are rejected) or :=clamp, as the node '
                                    'does.')
    pr.add_argument('bag', metavar='BAG')
    pr.add_argument('-o', '--output', required=True, metavar='OUT_BAG')
    pr.add_argument('--csv', metavar='OUT.csv', help='also write the exchange CSV '
                                                     '(t = header.stamp in seconds)')
    _model_args(pr)
    pr.add_argument('--setpoint-topic', default='/setpoint', metavar='TOPIC',
                    help='the setpoint topic (/setpoint)')
    pr.add_argument('--base-frame', default=None, metavar='FRAME',
                    help='the frame id setpoints must carry and outputs are expressed in '
                         '(base_link; same as -p base_frame:=FRAME)')
    pr.set_defaults(func=_process)

    inf = sub.add_parser('info', help='topics, types, counts and duration of a bag',
                         description='Print what `ros2 bag info` prints for BAG.')
    inf.add_argument('bag', metavar='BAG')
    inf.set_defaults(func=_info)


def _main(verb: str, argv: Sequence[str] | None) -> int:
    from ..cli import run
    return run([verb] + list(sys.argv[1:] if argv is None else argv))


def record_main(argv: Sequence[str] | None = None) -> int:
    """Console script ``bag_record``."""
    return _main('record', argv)


def play_main(argv: Sequence[str] | None = None) -> int:
    """Console script ``bag_play``."""
    return _main('play', argv)


def process_main(argv: Sequence[str] | None = None) -> int:
    """Console script ``bag_process``."""
    return _main('process', argv)


def info_main(argv: Sequence[str] | None = None) -> int:
    """Console script ``bag_info``."""
    return _main('info', argv)
