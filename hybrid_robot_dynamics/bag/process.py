"""``process``: a bag's setpoints through the inverse dynamics, offline, in batches.

Reads the setpoint topic without DDS and without rclpy (the setpoint codec,
:mod:`..codec.setpoint`: numpy in bulk, the same decoding and checks as the node), computes
all outputs with the batch library, and writes a bag of the node's output topics
(``/actuator_forces``, ``/actuator_powers``, ``/actuator_states``, ``/lock_torque``), each
message at its setpoint's log time, the JointState and the WrenchStamped stamped with the
setpoint's ``header.stamp``. The output is written under a temporary name beside the target
and renamed at the end, so a failed run leaves nothing at the output path; a run that
computes no setpoint (none in the bag, a bag cut off inside its only chunk, every setpoint
rejected) is a failure that says why. Rejected setpoints are counted and reported; the rest
are processed. Only the setpoint type is decoded: where the setpoint topic's name was
recorded with other types too (other MCAP channels), their messages are counted and reported
as left out.

Limits (``limits.*``) are handled as the node does by ``limits.on_violation``: ``reject``
counts a sample beyond a limit as rejected (reason: the violation's ``describe()``);
``clamp`` writes its forces clamped to ``limits.max_force`` (powers = clamped f * v, effort =
clamped f) and counts it as clamped. The optional CSV is the exchange format of
``doc/model.md`` plus a ``tau_lock`` column.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, TextIO

import numpy as np

from .. import interface
from ..codec import setpoint as setpoint_codec
from ..codec.encoder import OutputEncoder as CdrEncoder
from ..dynamics import DynamicsResult, PlatformState, inverse_dynamics_status
from ..errors import HybridRobotError
from ..limits import check_limits, clamp_forces, has_limits
from ..model import RobotModel
from ..params import spec as param_spec
from .errors import BagError, BagExistsError
from .reader import BagReader
from .writer import MESSAGE_OPCODE, BagWriter, message_block_dtype

SETPOINT_TOPIC = interface.bag_topic(interface.SETPOINT)
OUTPUT_TOPICS = tuple(interface.bag_topic(t) for t in interface.NODE_OUTPUTS)
"""The bag topics of the node's per-sample outputs, in publishing order: forces, powers,
states, lock torque."""
BATCH = 32768
"""Setpoints computed per library call (several chunks are gathered to this size)."""
MAX_REPORTED = 10
"""How many rejected setpoints are listed by index and reason."""


@dataclass
class Setpoints:
    """Valid setpoints of a batch: their message ``index`` (within the topic), bag
    ``log_time`` and ``publish_time`` (ns), ``stamp_ns`` (header stamp) and the
    :class:`PlatformState` (point 0 of each)."""

    index: np.ndarray
    log_time: np.ndarray
    publish_time: np.ndarray
    stamp_ns: np.ndarray
    state: PlatformState

    def __len__(self) -> int:
        return len(self.index)

    def take(self, mask) -> 'Setpoints':
        st = self.state
        return Setpoints(self.index[mask], self.log_time[mask], self.publish_time[mask],
                         self.stamp_ns[mask],
                         PlatformState(*(getattr(st, f)[mask] for f in PlatformState.FIELDS)))


def decode_setpoints(arrays, first_index: int, h: float, base_frame: str, max_points: int
                     ) -> tuple[Setpoints, list[tuple[int, str]]]:
    """The setpoints of one chunk's messages (a :class:`~.reader.MessageArrays` of the
    setpoint channel) through the setpoint codec (:func:`..codec.setpoint.decode_batch`, the
    node's checks). ``first_index`` is the topic index of its first message. Returns the
    valid setpoints and ``[(index, reason)]`` of the rejected ones."""
    dec, rejected = setpoint_codec.decode_batch(arrays.buf, arrays.offset, arrays.size, h,
                                                base_frame, max_points)
    pos = dec.position
    sp = Setpoints(first_index + pos, arrays.log_time[pos], arrays.publish_time[pos],
                   dec.stamp_ns, dec.state)
    return sp, [(first_index + i, setpoint_codec.error_text(e)) for i, e in rejected]


@dataclass
class ProcessReport:
    """What a run did: counts, the first rejections, the output paths, time taken."""

    bag: str
    topic: str
    output: str
    total: int = 0
    processed: int = 0
    rejected: int = 0
    clamped: int = 0
    first_rejections: list = field(default_factory=list)
    first_clamped: list = field(default_factory=list)
    seconds: float = 0.0
    csv: str | None = None
    left_out: dict = field(default_factory=dict)
    """Messages of other types on the setpoint topic's name (type -> count), not decoded."""

    def summary(self) -> str:
        rate = self.total / self.seconds if self.seconds > 0 else float('inf')
        lines = [f'processed {self.processed} of {self.total} setpoints on {self.topic} of '
                 f'{self.bag} in {self.seconds:.3f} s ({rate:,.0f} setpoints/s); wrote '
                 f'{self.output}' + (f' and {self.csv}' if self.csv else '')]
        if self.rejected:
            lines.append(f'rejected {self.rejected} setpoint(s); first: ' + '; '.join(
                f'#{i}: {r}' for i, r in self.first_rejections))
        for type_name, n in self.left_out.items():
            lines.append(f'left out {n} message(s) of type {type_name} on {self.topic}: the '
                         'topic name was recorded with that type too; only '
                         f'{interface.SETPOINT.type} is decoded')
        if self.clamped:
            lines.append(f'clamped the forces of {self.clamped} setpoint(s) to the limits '
                         '(limits.on_violation: clamp); first: ' + '; '.join(
                             f'#{i}: {r}' for i, r in self.first_clamped))
        return '\n'.join(lines)


def compute(model: RobotModel, state) -> tuple[np.ndarray, DynamicsResult, list]:
    """Inverse dynamics of a batch in one pass, every sample with its own status
    (:func:`..dynamics.inverse_dynamics_status`): returns the mask of computed samples, the
    results of those, and ``[(position, reason)]`` of the others, the reason being the one the
    node gives for the same sample."""
    res, status = inverse_dynamics_status(model, state)
    ok = status.ok
    rejected = [(i, _reason(err)) for i, err in status.errors()]
    if not ok.all():
        res = DynamicsResult(*(np.asarray(getattr(res, f.name))[ok]
                               for f in dataclasses.fields(DynamicsResult)))
    return ok, res, rejected


def _reason(err: HybridRobotError) -> str:
    leg = f' (leg {err.leg})' if err.leg else ''
    return f'{err.field}{leg}: {err.reason}'


def apply_limits(model: RobotModel, res: DynamicsResult, on_violation: str
                 ) -> tuple[np.ndarray, DynamicsResult, list]:
    """The node's limit handling on a batch: returns the mask of samples to write, their
    results and ``[(position, describe())]`` of the samples beyond a limit (rejected with
    ``reject``, written with clamped forces and powers = clamped f * v with ``clamp``)."""
    n = res.force.shape[0]
    if not n or not has_limits(model):
        return np.ones(n, dtype=bool), res, []
    status = check_limits(model, res)
    bad = np.flatnonzero(~status.ok)
    if not len(bad):
        return np.ones(n, dtype=bool), res, []
    hits = [(int(i), status.violation(int(i)).describe()) for i in bad]
    if on_violation == 'clamp':
        force = clamp_forces(model, res.force)
        return np.ones(n, dtype=bool), dataclasses.replace(
            res, force=force, power=force * res.velocity), hits
    ok = status.ok
    return ok, DynamicsResult(*(getattr(res, f.name)[ok]
                                for f in dataclasses.fields(DynamicsResult))), hits


class OutputEncoder:
    """The four output messages of N setpoints (the codec's
    :class:`~..codec.encoder.OutputEncoder`) as one block of MCAP Message records (forces,
    powers, states, lock torque interleaved per setpoint, as the node publishes them)."""

    def __init__(self, writer: BagWriter, frame_id: str = interface.BASE_FRAME_DEFAULT):
        self.w = writer
        self.topics = [writer.add_topic(name, t.type)
                       for name, t in zip(OUTPUT_TOPICS, interface.NODE_OUTPUTS)]
        self.t_f, self.t_p, self.t_s, self.t_l = self.topics
        self.enc = CdrEncoder(frame_id)
        self.rec_a = message_block_dtype(self.enc.array_enc.size)
        self.rec_s = message_block_dtype(self.enc.state_enc.size)
        self.rec_l = message_block_dtype(self.enc.lock_enc.size)
        self.dtype = np.dtype([('f', self.rec_a), ('p', self.rec_a), ('s', self.rec_s),
                               ('l', self.rec_l)])
        step = self.dtype.itemsize
        self.offsets = np.array([self.dtype.fields[k][1] for k in ('f', 'p', 's', 'l')],
                                dtype=np.uint64)
        self.per_chunk = max(1, writer.mcap.chunk_size // step)
        self.channels = np.array([t.channel_id for t in self.topics], dtype=np.uint16)

    def write(self, log_time, publish_time, stamp_ns, res: DynamicsResult) -> None:
        n = len(log_time)
        for a in range(0, n, self.per_chunk):
            b = min(n, a + self.per_chunk)
            self._write(log_time[a:b], publish_time[a:b], stamp_ns[a:b],
                        res.displacement[a:b], res.velocity[a:b], res.force[a:b],
                        res.power[a:b], res.lock_torque[a:b])

    def _write(self, log, pub, stamp, lam, vel, force, power, lock) -> None:
        n = len(log)
        mc = self.w.mcap
        blk = np.empty(n, dtype=self.dtype)
        enc = self.enc
        for key, topic, rec, data in (
                ('f', self.t_f, self.rec_a, enc.arrays(force)),
                ('p', self.t_p, self.rec_a, enc.arrays(power)),
                ('s', self.t_s, self.rec_s, enc.joint_states(stamp, lam, vel, force)),
                ('l', self.t_l, self.rec_l, enc.lock_torques(stamp, lock))):
            sub = blk[key]
            sub['op'] = MESSAGE_OPCODE
            sub['len'] = rec['data'].shape[0] + 22
            sub['channel'] = topic.channel_id
            sub['seq'] = mc.next_sequences(topic.channel_id, n)
            sub['log'] = log
            sub['pub'] = pub
            sub['data'] = data
        step = np.uint64(self.dtype.itemsize)
        offs = (np.arange(n, dtype=np.uint64)[:, None] * step + self.offsets).ravel()
        mc.add_block(blk, np.tile(self.channels, n),
                     np.repeat(log.astype(np.uint64), len(self.channels)), offs)


class Progress:
    """A one-line progress bar on a terminal (nothing otherwise)."""

    def __init__(self, total: int, stream: TextIO, enabled: bool | None = None):
        self.total = max(total, 1)
        self.stream = stream
        self.enabled = stream.isatty() if enabled is None else enabled
        self.last = 0.0
        self.start = time.monotonic()

    def update(self, done: int, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self.last < 0.2:
            return
        self.last = now
        frac = min(1.0, done / self.total)
        bar = '#' * int(30 * frac)
        rate = done / max(now - self.start, 1e-9)
        self.stream.write(f'\r[{bar:<30}] {100 * frac:5.1f}% {done}/{self.total} setpoints '
                          f'{rate:,.0f}/s')
        self.stream.flush()

    def done(self) -> None:
        if self.enabled:
            self.update(self.total, force=True)
            self.stream.write('\n')
            self.stream.flush()


def process_bag(bag: str | os.PathLike, output: str | os.PathLike, model: RobotModel, *,
                setpoint_topic: str = SETPOINT_TOPIC, csv: str | None = None,
                base_frame: str = interface.BASE_FRAME_DEFAULT, stderr: TextIO = sys.stderr,
                progress: bool | None = None, compression: str = 'zstd',
                csv_writer: Callable | None = None,
                on_violation: str = 'reject', max_points: int | None = None,
                inputs: tuple = ()) -> ProcessReport:
    """Process ``bag`` into the bag ``output`` (see the module docstring); ``on_violation``
    is the node parameter ``limits.on_violation`` (``'reject'`` | ``'clamp'``), ``max_points``
    the node parameter of that name (its default if None); ``inputs`` names further input
    files (a params file) that no output may be or be inside. Raises
    :class:`~.errors.BagError`, :class:`~..outputs.OutputError` (or
    :class:`~..errors.HybridRobotError`) on failure, leaving nothing at ``output`` or
    ``csv``: the outputs are written to fresh temporaries beside them and renamed at the
    end; the temporaries go on every failure, SIGINT and SIGTERM included (under
    :func:`..outputs.exit_on_signals`)."""
    from ..outputs import atomic_dir, atomic_path, check_outputs
    from ..params import coerce
    on_violation = coerce('limits.on_violation', on_violation)
    max_points = coerce('max_points', param_spec('max_points').default
                        if max_points is None else max_points)
    t0 = time.perf_counter()
    target = Path(output)
    check_outputs([target, csv], [bag, *inputs])
    if target.exists() or target.is_symlink():
        raise BagExistsError(f'{target}: exists already, not overwriting')
    if csv is not None and Path(csv).is_dir():
        raise BagExistsError(f'{csv}: is a directory')
    with BagReader(bag) as reader, contextlib.ExitStack() as outputs:
        topic = reader.topic(setpoint_topic, interface.SETPOINT.type)
        # the reader's warnings are printed once a setpoint was computed; a run that
        # computes nothing fails with the first of them in its one line
        held = list(reader.warnings)
        report = ProcessReport(str(bag), topic.name, str(target), csv=csv)
        tmp = outputs.enter_context(atomic_dir(target))
        csv_tmp = outputs.enter_context(atomic_path(csv)) if csv is not None else None
        writer = BagWriter(tmp, name=target.name, compression=compression, bulk=True,
                           create=False)
        try:
            enc = OutputEncoder(writer, base_frame)
            bar = Progress(reader.expected_count(topic), stderr, progress)
            # the setpoint topic's name recorded with other types too: their channels are
            # read only to count what is left out (never decoded)
            others = [t for t in reader.topics_named(topic.name) if t.id != topic.id]
            table = [] if csv else None
            pending: list = []
            pending_n = 0
            index = 0

            def flush_pending() -> None:
                nonlocal pending, pending_n
                if not pending:
                    return
                sp = pending[0] if len(pending) == 1 else _concat(pending)
                pending, pending_n = [], 0
                ok, res, rej = compute(model, sp.state)
                for pos, reason in rej:
                    _reject(report, int(sp.index[pos]), reason)
                good = sp.take(ok)
                keep, res, hits = apply_limits(model, res, on_violation)
                if on_violation == 'clamp':
                    report.clamped += len(hits)
                    for pos, reason in hits[:max(0, MAX_REPORTED - len(report.first_clamped))]:
                        report.first_clamped.append((int(good.index[pos]), reason))
                else:
                    for pos, reason in hits:
                        _reject(report, int(good.index[pos]), reason)
                    if len(hits):
                        good = good.take(keep)
                report.processed += len(good)
                if report.processed and held:
                    for line in held:
                        print(f'warning: {line}', file=stderr, flush=True)
                    held.clear()
                enc.write(good.log_time, good.publish_time, good.stamp_ns, res)
                if table is not None:
                    table.append((good.stamp_ns, res))

            for _, arrays in reader.iter_chunks([topic, *others]):
                if others and len(arrays):
                    mine = arrays.channel == topic.id
                    for o in others:
                        n_other = int(np.count_nonzero(arrays.channel == o.id))
                        if n_other:
                            report.left_out[o.type] = report.left_out.get(o.type, 0) + n_other
                    arrays = arrays.select(mine)
                if not len(arrays):
                    continue
                sp, rej = decode_setpoints(arrays, index, model.h, base_frame, max_points)
                index += len(arrays)
                report.total += len(arrays)
                for i, reason in rej:
                    _reject(report, i, reason)
                if len(sp):
                    pending.append(sp)
                    pending_n += len(sp)
                if pending_n >= BATCH:
                    flush_pending()
                bar.update(index)
            flush_pending()
            bar.done()
            report.first_rejections.sort()
            report.first_rejections = report.first_rejections[:MAX_REPORTED]
            if not report.processed:
                raise _nothing_computed(bag, reader, topic, report, held)
            if table is not None:
                _write_csv(csv_tmp, table, csv_writer)
            writer.close()
        except BaseException:
            writer.mcap.abort()
            raise
    report.seconds = time.perf_counter() - t0
    return report


def _nothing_computed(bag, reader: BagReader, topic, report: ProcessReport,
                      warnings: list) -> BagError:
    """The one-line error of a run that computed no setpoint: why (no message, or every
    setpoint rejected, with the first reasons), and the first damage the reader stepped
    over."""
    if report.total == 0:
        listed = reader.expected_count(topic) if reader.metadata is not None else 0
        why = (f'0 messages on {topic.name} in the bag\'s files'
               + (f' (metadata.yaml lists {listed})' if listed else ''))
    else:
        why = (f'all {report.total} setpoints on {topic.name} were rejected; first: '
               + '; '.join(f'#{i}: {r}' for i, r in report.first_rejections[:3]))
    if warnings:
        why += f'; {warnings[0]}'
    return BagError(f'{bag}: no setpoint computed: {why}; nothing written')


def _reject(report: ProcessReport, index: int, reason: str) -> None:
    report.rejected += 1
    if len(report.first_rejections) < 4 * MAX_REPORTED:
        report.first_rejections.append((index, reason))
    else:
        report.first_rejections.sort()
        del report.first_rejections[MAX_REPORTED:]
        report.first_rejections.append((index, reason))


def _concat(parts: list) -> Setpoints:
    return Setpoints(
        *(np.concatenate([getattr(p, f) for p in parts])
          for f in ('index', 'log_time', 'publish_time', 'stamp_ns')),
        PlatformState(*(np.concatenate([getattr(p.state, f) for p in parts])
                        for f in PlatformState.FIELDS)))


def _write_csv(path, table: list, csv_writer: Callable | None) -> None:
    """The CSV (the exchange columns plus ``tau_lock``) into ``path``, a fresh temporary
    that :func:`..outputs.atomic_path` renames into place."""
    from .. import report as report_mod
    if table:
        stamp = np.concatenate([s for s, _ in table])
        res = [np.concatenate([getattr(r, f) for _, r in table])
               for f in ('displacement', 'velocity', 'force', 'power')]
        lock = np.concatenate([r.lock_torque for _, r in table])
    else:
        stamp = np.empty(0, dtype=np.int64)
        res = [np.empty((0, 6)) for _ in range(4)]
        lock = np.empty(0)
    t = (stamp // 1_000_000_000).astype(float) + (stamp % 1_000_000_000) * 1e-9
    if csv_writer is not None:
        csv_writer(str(path), t, *res, extra=[('tau_lock', lock)])
        return
    values = np.hstack([report_mod.csv_table(t, *res) + 0.0, lock.reshape(-1, 1) + 0.0])
    with open(path, 'w', encoding='ascii', newline='\n') as fh:
        fh.write(','.join(list(report_mod.CSV_COLUMNS) + ['tau_lock']) + '\n')
        for row in values:
            fh.write(','.join('%.17g' % v for v in row) + '\n')
        fh.flush()
        os.fsync(fh.fileno())
