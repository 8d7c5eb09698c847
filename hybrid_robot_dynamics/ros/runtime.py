"""Runtime plumbing shared by every executable of the package: executors, spin loops, start-up,
shutdown and signal handling, in one place (the nodes only build their node).

* :func:`main` -- what an executable's ``main`` calls: takes SIGINT / SIGTERM, ``rclpy.init``
  (:func:`init_or_explain`), ``--executor`` (:func:`parse_args`), then :func:`run`;
* :func:`run` -- executor, node, spin until shutdown, clean up; the exit status;
* :func:`make_executor`, :func:`spin`, :class:`BackgroundSpin` -- for tools that spin nodes
  themselves (the demo, the bench).

Signals. SIGINT and SIGTERM end an executable with status 0 and no traceback at any moment of
its life. The installed executables (``scripts/``) block both signals in their first line,
before the imports of numpy and rclpy (a quarter of a second), so that a signal during the
imports stays pending instead of killing the process or raising ``KeyboardInterrupt`` inside
an import; :func:`take_signals` then installs quiet handlers and unblocks them. After
``rclpy.init`` rclpy's own handlers shut the context down and the spin loop ends. Only the
interpreter's own start (before the executable's first line: about 20 ms, 40 ms when the ROS
wheels re-execute the interpreter) is out of reach of any program: a signal then gets the
system's default action.
"""

from __future__ import annotations

import argparse
import functools
import gc
import signal
import sys
import pathlib
import threading

import rclpy
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from ..errors import HybridRobotError

DEFAULT_EXECUTOR = 'events'
SIGNALS = (signal.SIGINT, signal.SIGTERM)

_signalled: list[int] = []


def _on_signal(signum, frame) -> None:
    # rclpy's handler (from rclpy.init on) has already begun shutting the context down and
    # calls this one after it; before rclpy.init this flag is all there is
    _signalled.append(signum)


def take_signals() -> None:
    """Install the quiet SIGINT / SIGTERM handlers (remember the signal, ask for shutdown)
    and unblock both signals, delivering one that arrived while the executable's first line
    had them blocked. Call first thing in ``main``, in the main thread."""
    for sig in SIGNALS:
        signal.signal(sig, _on_signal)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, SIGNALS)


def signalled() -> bool:
    """Whether SIGINT or SIGTERM has arrived since :func:`take_signals`."""
    return bool(_signalled)


def guarded(method):
    """Wrap a callback: an exception never leaves it. During shutdown (the context already
    invalid, e.g. a publish racing SIGINT) it is dropped silently, a SIGINT inside the
    callback shuts the context down; anything else is logged (throttled) and the node stays
    up."""
    @functools.wraps(method)
    def wrapper(self, *args):
        try:
            return method(self, *args)
        except KeyboardInterrupt:
            # SIGINT landed inside this callback: shut down as rclpy's handler does, the
            # spin loop then ends and run() cleans up (no traceback from the executor)
            rclpy.try_shutdown(context=self.context)
            return None
        except Exception as err:  # noqa: BLE001 - never die in a callback
            if not self.context.ok():
                return None
            self.get_logger().error(f'{method.__name__}: internal error: {err!r}',
                                    throttle_duration_sec=1.0)
            return None
    return wrapper


PACKAGE = 'hybrid_robot_dynamics'


def installed_executable(name: str, tool: str) -> pathlib.Path:
    """The installed executable ``name`` of this package found through the ament index, as
    ``ros2 run`` finds it (``<prefix>/lib/<package>/<name>``); exits with one line naming
    ``tool`` if the package is not built or its workspace not sourced."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        prefix = pathlib.Path(get_package_prefix(PACKAGE))
    except PackageNotFoundError:
        sys.exit(f'{tool}: package {PACKAGE} is not on AMENT_PREFIX_PATH; run `make build` '
                 'and `source scripts/env.sh` first')
    exe = prefix / 'lib' / PACKAGE / name
    if not exe.is_file():
        sys.exit(f'{tool}: {exe} not found; run `make build`')
    return exe


def make_executor(kind: str, context=None):
    """``'events'``: rclpy.experimental.EventsExecutor; ``'single'``: SingleThreadedExecutor."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin(executor, context=None) -> None:
    """Spin until shutdown or a signal. ``EventsExecutor.spin()`` does not return on a signal
    in this rclpy, so both executors are driven by ``spin_once`` with a timeout."""
    ok = (context or rclpy.get_default_context()).ok
    while ok() and not _signalled:
        executor.spin_once(timeout_sec=0.1)


class BackgroundSpin:
    """Spin ``executor`` with ``spin_once`` in a daemon thread until :meth:`stop` (for tools
    that listen while their main thread does other work: the demo, the bench)."""

    def __init__(self, executor, period_s: float = 0.05):
        self._executor = executor
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(period_s,), daemon=True)
        self._thread.start()

    def _run(self, period_s: float) -> None:
        while not self._stop.is_set():
            self._executor.spin_once(timeout_sec=period_s)

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        self._thread.join(timeout=timeout)


def init_or_explain(argv, name: str) -> bool:
    """``rclpy.init``; if rcl refuses the arguments (e.g. a params file with a mixed
    integer/double array, which rcl's YAML parser rejects), log one line and return False."""
    try:
        rclpy.init(args=argv)
    except RuntimeError as err:  # rclpy's RCLError
        text = str(err).splitlines()[0] if str(err) else repr(err)
        hint = (' -- write every number of a double array with a decimal point, e.g. '
                '[0.0, 0.0, -9.81]') if 'same type' in text else ''
        rclpy.logging.get_logger(name).fatal(f'cannot start: {text}{hint}')
        return False
    return True


def parse_args(argv, prog: str = 'inverse_dynamics_node',
               description: str = 'Inverse dynamics of the hybrid robot.'):
    """The executable's own options (the ROS arguments removed): ``--executor``."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument('--executor', choices=('events', 'single'), default=DEFAULT_EXECUTOR,
                        help=f'rclpy executor (default {DEFAULT_EXECUTOR})')
    return parser.parse_args(argv)


def run(factory, name: str, executor_kind: str = DEFAULT_EXECUTOR) -> int:
    """Create the executor, then the node (``factory()``), spin until shutdown, clean up.
    Returns the exit status: 0 after SIGINT / SIGTERM (also during start-up), 1 if the node
    refuses its parameters (one fatal log line, no traceback). Call after ``rclpy.init``."""
    executor = node = None
    status = 0
    try:
        executor = make_executor(executor_kind)  # first: a signal from here on is handled
        if not _signalled:
            node = factory()
            executor.add_node(node)
            # what exists now lives as long as the node: keep it out of the cyclic
            # collector, so that a full collection does not walk it in the middle of a
            # callback
            gc.collect()
            gc.freeze()
            spin(executor)
    except (HybridRobotError, InvalidParameterTypeException) as err:
        if not _signalled:
            rclpy.logging.get_logger(name).fatal(f'cannot start: {err}')
            status = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok() and not _signalled:
            raise
        # shut down by a signal while starting (rcl refuses to create entities then)
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def main(factory, name: str, args=None, *, prog: str | None = None,
         executor_kind: str | None = None, collect_in_node: bool = False) -> int:
    """An executable's whole ``main``: :func:`take_signals`, ``rclpy.init`` with ``args``
    (default ``sys.argv``), the ``--executor`` option (unless ``executor_kind`` fixes it),
    then :func:`run`. ``collect_in_node``: turn automatic cyclic garbage collection off (the
    node collects in a timer of its own). Returns the exit status."""
    take_signals()
    argv = list(sys.argv if args is None else args)
    if _signalled:
        return 0
    if not init_or_explain(argv, name):
        return 0 if _signalled else 1
    if executor_kind is None:
        opts = parse_args(rclpy.utilities.remove_ros_args(argv)[1:], prog=prog or name)
        executor_kind = opts.executor
    if collect_in_node:
        gc.disable()
    return run(factory, name, executor_kind)
