"""``play``: publish a bag's messages with their recorded timing, like ``ros2 bag play``.

Messages go out in log-time order (per chunk, chunks in time order) at the recorded spacing
divided by ``rate`` (log times are unsigned 64-bit nanoseconds; a wait longer than
:data:`LONG_WAIT_S` is announced, and SIGINT ends any wait), as serialized bytes (no
deserialization), with the recorded QoS of each topic (its first offered profile; reliable,
volatile, depth 10 when none is recorded). Before the first message the player waits, up to
``wait_for_subscribers_s``, until every topic it plays has a matched subscriber, so that a
replay loses nothing at the start; after the last one it waits for reliable subscribers to
acknowledge everything.

A topic name recorded with several types (two MCAP channels) is refused in one line naming the
types and their counts (see :func:`_one_type`); the other topics play with ``--topics``.
"""

from __future__ import annotations

import signal
import sys
import time
from typing import Sequence, TextIO

from .. import msgtypes as msgdefs
from ..errors import cut
from .errors import BagError, TopicError
from .reader import BagReader

ACK_TIMEOUT_S = 5.0
SETTLE_S = 0.2
"""Pause after the subscribers matched, so that their side of discovery completes too."""
SLEEP_SLICE_S = 0.1
"""Waits between messages are slept in slices of at most this, so SIGINT stops play
promptly whatever the gap."""
LONG_WAIT_S = 10.0
"""A wait for the next message longer than this is announced on stderr."""



def check_topic_name(name: str, what: str) -> str:
    """``name`` made absolute, if it is a valid ROS 2 topic name (rcl's rules: letters,
    digits, ``_`` and ``/`` separators; no empty token, no token starting with a digit, no
    trailing ``/``); else :class:`BagError` naming it."""
    full = name if name.startswith('/') else '/' + name
    tokens = full[1:].split('/')
    bad = None
    if full == '/' or full.endswith('/'):
        bad = 'ends with "/"'
    elif any(not t for t in tokens):
        bad = 'has an empty token ("//")'
    elif any(not all(c.isascii() and (c.isalnum() or c == '_') for c in t) for t in tokens):
        bad = 'may hold only letters, digits, "_" and "/"'
    elif any(t[0].isdigit() for t in tokens):
        bad = 'has a token starting with a digit'
    if bad:
        raise BagError(f'{what} {cut(name)!r}: not a valid ROS 2 topic name ({bad})')
    return full


def parse_remap(text: str) -> tuple[str, str]:
    """``FROM:=TO`` -> ``('/FROM', '/TO')``; both must be valid ROS 2 topic names."""
    src, sep, dst = text.partition(':=')
    if not sep or not src or not dst:
        raise BagError(f'--remap {cut(text)!r}: expected FROM:=TO')
    return (check_topic_name(src, '--remap FROM'), check_topic_name(dst, '--remap TO'))


def _qos(profiles: list):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    p = profiles[0] if profiles else {}
    rel = (ReliabilityPolicy.BEST_EFFORT if p.get('reliability') == 'best_effort'
           else ReliabilityPolicy.RELIABLE)
    dur = (DurabilityPolicy.TRANSIENT_LOCAL if p.get('durability') == 'transient_local'
           else DurabilityPolicy.VOLATILE)
    depth = int(p.get('depth') or 10)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(depth, 10), reliability=rel,
                      durability=dur)


def run_play(bag: str, *, rate: float = 1.0, loop: bool = False,
             topics: Sequence[str] | None = None, remaps: dict | None = None,
             wait_for_subscribers_s: float = 5.0, min_subscribers: int = 1,
             stderr: TextIO = sys.stderr,
             node_name: str = 'hybrid_robot_dynamics_player') -> int:
    """Play ``bag`` (see the module docstring); returns 0 (also when stopped by SIGINT)."""
    remaps = remaps or {}
    reader = BagReader(bag)
    try:
        for line in reader.warnings:
            print(f'play: warning: {line}', file=stderr, flush=True)
        if topics:
            names = list(dict.fromkeys(_one_type(reader, t).name for t in topics))
        else:
            names = list(dict.fromkeys(t.name for t in reader.declared_topics()))
            for name in names:
                _one_type(reader, name)
        resolved = {}
        for src, dst in remaps.items():
            found = reader.topics_named(src)
            if not found:
                raise TopicError(f'{bag}: --remap {src}: no such topic in the bag')
            resolved[found[0].name] = dst
        remaps = resolved
        return _play(reader, names, rate, loop, remaps, wait_for_subscribers_s,
                     max(1, min_subscribers), stderr, node_name)
    finally:
        reader.close()


def _one_type(reader, name: str):
    """The topic ``name``, which must have one type in the bag. A name recorded with several
    types is refused: ``ros2 bag play`` (Jazzy) creates one publisher per topic name, of the
    first type it lists, and publishes every message of that name on it, the other types'
    bytes included; and one DDS participant cannot offer one topic with two types."""
    try:
        return reader.topic(name)
    except TopicError as err:
        if len(reader.topics_named(name)) < 2:
            raise
        raise TopicError(f'{err}; play publishes each topic with one type (ros2 bag play '
                         'would publish them all with the first), so it refuses this topic: '
                         'leave it out with --topics') from None


def _play(reader, names, rate, loop, remaps, wait_s, min_subs, stderr, node_name) -> int:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    # the bag names the types: each resolves through the ament index or is refused here
    classes = {}
    for name in names:
        type_name = reader.topic(name).type
        try:
            classes[name] = msgdefs.message_class(type_name)
        except msgdefs.MessageTypeError as err:
            raise BagError(f'{reader.path}: topic {name}: type {cut(type_name)!r} refused: '
                           f'{err}') from None
    stop = {'flag': False}

    def on_signal(signum, frame):  # noqa: ARG001
        stop['flag'] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = None
    sent = 0
    try:
        node = rclpy.create_node(node_name, start_parameter_services=False)
        pubs = {}
        for name in names:
            info = reader.topic(name)
            cls = classes[name]
            pubs[name] = node.create_publisher(cls, remaps.get(name, name),
                                               _qos(info.offered_qos_profiles))
        deadline = time.monotonic() + wait_s
        waiting = [n for n, p in pubs.items() if p.get_subscription_count() < min_subs]
        while waiting and time.monotonic() < deadline and not stop['flag']:
            time.sleep(0.01)
            waiting = [n for n, p in pubs.items() if p.get_subscription_count() < min_subs]
        if waiting and wait_s > 0:
            print(f'play: warning: no subscriber after {wait_s:g} s on '
                  + ', '.join(remaps.get(n, n) for n in waiting) + '; playing anyway',
                  file=stderr, flush=True)
        elif wait_s > 0:
            time.sleep(SETTLE_S)
        print(f'play: playing {reader.path} ({", ".join(remaps.get(n, n) for n in names)})',
              file=stderr, flush=True)
        passes = 0
        while not stop['flag'] and (passes == 0 or loop):
            passes += 1
            t0 = prev = None
            wall0 = time.monotonic()
            for topic, log_time, _, data in reader.iter_messages(names):
                if stop['flag']:
                    break
                if t0 is None:
                    t0 = prev = log_time
                # log times are unsigned integers (ns): the differences are exact
                due = wall0 + (log_time - t0) / 1e9 / rate
                if due - time.monotonic() > LONG_WAIT_S:
                    print(f'play: next message (on {topic}, log time {log_time} ns) is '
                          f'{(log_time - prev) / 1e9:.9g} s after the previous one; waiting '
                          f'{due - time.monotonic():.9g} s at rate {rate:g} (SIGINT stops)',
                          file=stderr, flush=True)
                while not stop['flag'] and (delay := due - time.monotonic()) > 0:
                    time.sleep(min(delay, SLEEP_SLICE_S))
                if stop['flag']:
                    break
                prev = log_time
                pubs[topic].publish(data)
                sent += 1
            if t0 is None:
                break
        for p in pubs.values():
            p.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)
    print(f'play: published {sent} messages', file=stderr, flush=True)
    return 0
