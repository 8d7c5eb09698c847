"""SIGINT / SIGTERM as a plain rclpy shutdown, never a ``KeyboardInterrupt``.

rclpy's own handler shuts the context down and then raises ``KeyboardInterrupt`` in the main
thread, wherever it is. A node whose callbacks run for a while (the simulated robot steps its
plant inside one) is then often interrupted inside a callback or inside the executor's C++
code, which prints a traceback (``EventsExecutor``: "Exception in callback" or "Unable to
convert call argument"). With :func:`shutdown_on_signals` a signal only shuts the context
down: the current callback finishes (a publish after the shutdown is dropped), the spin loop
of :func:`.node.spin` sees the context ended and :func:`.node.run` cleans up, exit status 0.
"""

from __future__ import annotations

import signal

import rclpy


def shutdown_on_signals(context=None) -> None:
    """Install the handler for SIGINT and SIGTERM (call after ``rclpy.init``, in the main
    thread)."""
    def handler(signum, frame):
        rclpy.try_shutdown(context=context)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)
