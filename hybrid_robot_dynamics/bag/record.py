"""``record``: subscribe to topics and write a rosbag2 MCAP bag, like
``ros2 bag record -s mcap -o BAG TOPIC...``.

Types are discovered from the graph (a topic is subscribed once it has a publisher); the
subscription takes serialized messages (no deserialization), with the publishers' reliability
and durability like rosbag2's QoS adaptation, and records their offered QoS. Log time is the
time DDS received the message (its reception timestamp, system clock; the time record took it
where the middleware gives none), publish time the publisher's source timestamp. A timer closes the
pending chunk every ``flush_interval_s`` (default 0.5 s) and rewrites ``metadata.yaml``, so a
SIGKILL loses at most that much and leaves a readable bag; SIGINT or SIGTERM stops cleanly with
the file finalised.

The MCAP file is written by the ``mcap`` library's writer; the timer calls its ``flush()``.
When a write fails (a full disk), recording stops: the file is cut back to its last complete
record, so every complete chunk stays readable by ``info`` and ``process``; ``metadata.yaml``
is written for what the file holds if there is room; and one line naming the file is the
error (exit status 2). Message types are the ones the graph reports, resolved only through
the ament index (:mod:`..msgtypes`); a refused type stops the recording with one line naming
it. A topic with several types on the graph is recorded with the first type the graph lists
(as ``ros2 bag record`` does).

Taking messages: each subscription is KEEP_LAST with a queue of :data:`SUBSCRIPTION_DEPTH`
messages. A callback writes its message and then takes everything else queued on its topic
(:data:`DRAIN_MAX` at most), and the loop pauses :data:`PACE_S` after each executor round, so
messages are taken in batches: one executor wake-up per message costs several times the write
itself (``bench/bench_bag.py`` measures record's CPU per message and its losses).

Stopping: on SIGINT, SIGTERM or the end of ``duration_s`` record goes on taking what is queued
or still arriving until nothing came for :data:`CLOSING_QUIET_S` (at most :data:`CLOSING_S`),
then closes the bag; a second signal closes it at once. ``max_messages`` stops at that count.

What is lost, and how it shows: a message is lost when more than the queue's depth pile up
on one topic before record takes them (record stopped, or starved of CPU for longer than the
queue lasts: 1 s at 1 kHz), or in transport, when record's DDS side did not receive it and
the publisher's own history (its QoS depth: 10 ms of messages for depth 10 at 1 kHz) no longer
held it to resend. Every loss after the first message record took from a publisher is a gap
in that publisher's sequence numbers (the number DDS gives each message a writer sends); at
the end record prints, per topic, the messages taken, the sequence numbers seen and the count
lost, and how many of them DDS reported as lost in transport (its SAMPLE_LOST status;
:class:`SequenceTally`). With several publishers on one topic (their series interleave) or a
restarted one, it says it cannot count. Not known, and not counted: messages sent before
record's first message of a publisher (before discovery completed, or before record started),
and messages DDS was still repairing when record closed the bag.
"""

from __future__ import annotations

import signal
import sys
import time
from typing import Sequence, TextIO

from .. import msgtypes as msgdefs
from . import layout
from .errors import BagError
from .writer import BagWriter, BagWriteError

SUBSCRIPTION_DEPTH = 1000
"""Queue depth (KEEP_LAST) of the recorder's subscriptions: how many messages per topic wait
for record while it is busy or starved of CPU (1 s at 1 kHz)."""
DRAIN_MAX = 1000
"""Messages a subscription callback takes from its queue after the one it was called with."""
CLOSING_S = 2.0
CLOSING_QUIET_S = 0.3
"""On SIGINT, SIGTERM or the end of ``duration_s``, record goes on taking what is still
queued or arriving until nothing came for CLOSING_QUIET_S, for at most CLOSING_S (a second
signal stops at once)."""
PACE_S = 0.005
"""Pause after each executor round, so that messages are taken in batches (at 1 kHz about 5
per topic and round, far below :data:`SUBSCRIPTION_DEPTH`)."""
DISCOVERY_PERIOD_S = 0.1
RESERVE_BYTES = 64 * 1024
"""Disk space held back while recording, given back for the final summary and
``metadata.yaml`` (also when the disk fills up)."""


def _absolute(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


def run_record(output: str, topics: Sequence[str], *, duration_s: float | None = None,
               max_messages: int | None = None, flush_interval_s: float = 0.5,
               compression: str = 'zstd', stderr: TextIO = sys.stderr,
               node_name: str = 'hybrid_robot_dynamics_recorder') -> int:
    """Record until SIGINT/SIGTERM, ``duration_s`` or ``max_messages``; returns 0."""
    import rclpy
    from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
    from rclpy.signals import SignalHandlerOptions

    wanted = [_absolute(t) for t in topics]
    writer = BagWriter(output, compression='' if compression == 'none' else compression,
                       reserve_bytes=RESERVE_BYTES)
    stop = {'flag': False, 'closing': False, 'signals': 0, 'count_reached': False}
    failure: list = []

    def flush() -> None:
        if failure:
            return
        try:
            writer.flush()
        except (BagWriteError, OSError) as err:
            failure.append(err)
            stop['flag'] = True

    def on_signal(signum, frame):  # noqa: ARG001 - signal handler signature
        stop['flag'] = True
        stop['signals'] += 1

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    count = {'n': 0}
    try:
        node = rclpy.create_node(node_name, start_parameter_services=False)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        subs: dict = {}
        seqs: dict[str, SequenceTally] = {}

        def subscribe(name: str, type_name: str) -> None:
            infos = node.get_publishers_info_by_topic(name)
            if not infos:
                return
            cls = msgdefs.message_class(type_name)
            profiles = [layout.qos_from_endpoint(i.qos_profile) for i in infos]
            reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                           for i in infos)
            latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                          for i in infos)
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SUBSCRIPTION_DEPTH,
                             reliability=(ReliabilityPolicy.RELIABLE if reliable
                                          else ReliabilityPolicy.BEST_EFFORT),
                             durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                         else DurabilityPolicy.VOLATILE))
            handle = writer.add_topic(name, type_name, profiles)
            now = time.time_ns
            seen = SequenceTally(name)
            seen.publishers = len(infos)
            seqs[name] = seen
            holder: list = []

            def take(data, info) -> bool:
                """Write one message; False once recording must stop."""
                try:   # log time: when DDS received it (batches are taken later)
                    writer.write(handle, int(info.get('received_timestamp') or 0) or now(),
                                 data, int(info.get('source_timestamp', 0)) or None)
                except (BagWriteError, OSError) as err:
                    if not failure:
                        failure.append(err)
                    stop['flag'] = True
                    return False
                seen.add(info.get('publication_sequence_number'))
                count['n'] += 1
                if max_messages is not None and count['n'] >= max_messages:
                    stop['flag'] = stop['count_reached'] = True
                    return False
                return True

            def callback(data, info):
                if (stop['flag'] and not stop['closing']) or not take(data, info):
                    return
                if seen.received == 1:
                    print(f'record: first message on {name}', file=stderr, flush=True)
                # take what else is queued now: one executor wake-up per message costs
                # several times the write (see the module docstring)
                sub = holder[0]
                for _ in range(DRAIN_MAX):
                    try:
                        with sub.handle:
                            got = sub.handle.take_message(cls, True)
                    except Exception:  # noqa: BLE001 - destroyed under us at shutdown
                        return
                    if got is None or (stop['flag'] and not stop['closing']) or \
                            not take(*got):
                        return

            def on_lost(status) -> None:
                seen.dds_lost = max(seen.dds_lost or 0, int(status.total_count))

            try:
                holder.append(node.create_subscription(
                    cls, name, callback, qos, raw=True,
                    event_callbacks=SubscriptionEventCallbacks(message_lost=on_lost)))
            except UnsupportedEventTypeError:      # a middleware without SAMPLE_LOST
                holder.append(node.create_subscription(cls, name, callback, qos, raw=True))
            subs[name] = holder[0]
            print(f'record: subscribed to {name} [{type_name}]', file=stderr, flush=True)

        def discover() -> None:
            for name, seen in seqs.items():
                seen.publishers = max(seen.publishers, subs[name].get_publisher_count())
            for name, types in node.get_topic_names_and_types():
                if name in wanted and name not in subs and types:
                    try:
                        subscribe(name, msgdefs.normalize_type(types[0]))
                    except msgdefs.MessageTypeError as err:
                        if not failure:
                            failure.append(_TypeRefused(
                                f'{name}: type {types[0][:200]!r} refused: {err}'))
                        stop['flag'] = True
                        return

        discover()
        node.create_timer(DISCOVERY_PERIOD_S, discover)
        node.create_timer(flush_interval_s, flush)
        start = time.monotonic()
        print(f'record: writing {output} (waiting for {", ".join(wanted)})', file=stderr,
              flush=True)
        while not stop['flag']:
            executor.spin_once(timeout_sec=0.05)
            time.sleep(PACE_S)     # let messages queue up: taken in batches, not one by one
            if duration_s is not None and time.monotonic() - start >= duration_s:
                stop['flag'] = True
        if not failure and not stop['count_reached'] and stop['signals'] < 2:
            # what already arrived before the stop is recorded: take the queues empty
            stop['closing'] = True
            begin = quiet_since = time.monotonic()
            last = count['n']
            while stop['signals'] < 2 and not failure:
                executor.spin_once(timeout_sec=0.01)      # spin first, then judge the time
                now = time.monotonic()
                if count['n'] != last:
                    quiet_since, last = now, count['n']
                elif now - quiet_since >= CLOSING_QUIET_S or now - begin >= CLOSING_S:
                    break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:
            if executor is not None and node is not None:
                executor.remove_node(node)
            if node is not None:
                node.destroy_node()
        finally:
            rclpy.try_shutdown()
            for s, h in old.items():
                signal.signal(s, h)
            if not failure:
                try:
                    path = writer.close()
                except (BagWriteError, OSError) as err:
                    failure.append(err)
    if failure:
        raise _failed(writer, failure[0])
    meta = layout.read_metadata(path)
    print(f'record: wrote {meta.message_count} messages on '
          f'{len(meta.topics)} topic(s) to {path}', file=stderr, flush=True)
    for seen in seqs.values():
        print(f'record: {seen.name}: {seen.describe()}', file=stderr, flush=True)
    return 0


class SequenceTally:
    """What the publication sequence numbers of one topic's messages show (the number DDS
    gives each message its writer sends, one series per publisher): gaps between the numbers
    are messages the publisher sent that record never took. Exact with one publisher; with
    several (their series interleave) or a restarted one, the losses are not counted."""

    def __init__(self, name: str):
        self.name = name
        self.received = 0
        self.first: int | None = None
        self.last: int | None = None
        self.skipped = 0
        self.mixed = False
        self.publishers = 0
        self.dds_lost: int | None = None
        """DDS's SAMPLE_LOST count of the subscription (None: not reported)."""

    def add(self, seq) -> None:
        self.received += 1
        if seq is None or isinstance(seq, bool) or not isinstance(seq, int) or seq <= 0:
            self.mixed = True      # the middleware gives none
            return
        if self.last is None:
            self.first = seq
        elif seq > self.last:
            self.skipped += seq - self.last - 1
        else:
            self.mixed = True
        self.last = seq

    def describe(self) -> str:
        text = f'{self.received} message(s) taken'
        if self.mixed or self.publishers > 1:
            return (text + f'; {max(self.publishers, 1)} publisher(s) or a restarted one: '
                    'lost messages not counted')
        if self.first is None:
            return text
        text += (f'; publication sequence numbers {self.first}..{self.last}: '
                 f'{self.skipped} lost before record took them')
        if self.dds_lost:
            text += (f' (DDS reported {self.dds_lost} sample(s) lost: gone from the '
                     "publisher's history before they reached record)")
        return text


class _TypeRefused(BagError):
    """A topic's type (as the graph reports it) is not an installed interface."""


def _failed(writer: BagWriter, err: Exception) -> BagError:
    """The one-line error of a recording that stopped on ``err``, after keeping what the
    file holds (complete chunks) and writing ``metadata.yaml`` for it if there is room."""
    if isinstance(err, _TypeRefused):
        try:
            writer.close()
        except (BagWriteError, OSError):
            pass
        return BagError(f'record: {err}; stopped, the bag {writer.bag_dir} holds what came '
                        'before')
    reason = (str(err) if isinstance(err, BagError) else
              f'{writer.path}: cannot write: {getattr(err, "strerror", None) or err}')
    try:
        meta = writer.salvage()
        kept = (f'kept {meta.message_count} messages in complete chunks; wrote '
                f'{writer.bag_dir / layout.METADATA_NAME}')
    except (BagError, OSError) as err2:
        kept = f'kept the complete chunks; {err2}'
    return BagError(f'{reason}; recording stopped, {kept}')
