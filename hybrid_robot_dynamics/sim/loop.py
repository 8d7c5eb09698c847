"""The closed loop without DDS (fast, deterministic), the open loop, and forces from a CSV.

* :func:`closed_loop` -- setpoints of a scenario at the control rate -> the library's
  ``inverse_dynamics`` (the controller's model) -> :func:`.controller.actuator_command` ->
  the plant, the command held over a control period (zero-order hold, as a real
  controller's output), measured strokes and speeds back to the controller.
* :func:`open_loop` -- the plant driven by the library's forces alone, evaluated at every
  physics step's midpoint (a hold over a 1 kHz period lags by half a period, about 1e-4 of
  the force, far more than the unstable open loop tolerates).
* :func:`forces_loop` -- the plant driven open loop by forces from any other source, sampled
  on a time grid (:func:`read_forces_csv`), linearly interpolated at every step's midpoint and
  held at the ends.

Each returns a :class:`LoopResult`: errors of the simulated robot against the scenario (the
true motion the references describe) and time series for a plot.

A run's work is bounded before it starts (:func:`plan_run`): the duration must be a whole
number (>= 1) of control (or record) periods, at most :data:`MAX_PERIODS` of them and
:data:`MAX_STEPS` physics steps. Its memory is flat in its length: references are computed
in blocks of :data:`REFERENCE_BLOCK` periods, the summary's figures are accumulated as the
run goes, rows go to an open CSV as they come, and the series are kept only when asked
(``keep_series``, for a plot: 22 doubles a period, at most 176 MB).
"""

from __future__ import annotations

import csv
import io
import math
import time
from array import array
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np

from ..dynamics import inverse_dynamics
from ..errors import HybridRobotError
from ..model import LEG_NAMES, RobotModel
from ..trajectories import scenario_state
from .controller import ControllerGains, actuator_command, pd_feedback
from .plant import MAX_FORCE, Plant

OPEN_LOOP_BLOCK = 20_000
"""Physics steps whose library forces the open loop computes in one batch."""
MAX_DURATION_S = 600.0
"""Longest run, s."""
MAX_STEPS = 6_000_000
"""Most physics steps a run may take: 600 s at the default sim.timestep (1e-4 s), about ten
minutes of wall clock on the 2-core development machine."""
MAX_PERIODS = 1_000_000
"""Most control (or record) periods a run may take, as ``simulate``'s most samples."""
REFERENCE_BLOCK = 1024
"""Periods whose references (and library forces) are computed in one batch."""
SERIES_COLUMNS: tuple[str, ...] = (
    ('t',) + tuple(f'e_lambda_{x}' for x in LEG_NAMES) + ('e_G', 'e_angle', 'lower_yaw')
    + tuple(f'fb_{x}' for x in LEG_NAMES) + tuple(f'cmd_{x}' for x in LEG_NAMES))
"""Columns of the run's CSV (:func:`write_series_csv`), one row per period."""


class LoopError(HybridRobotError):
    """A loop run cannot be set up (bad rate, duration or forces input)."""


@dataclass
class LoopResult:
    """Errors of one run, sampled every control period (closed loop) or every record period.

    Series (M samples): ``t`` (M,) s; ``stroke_error`` (M, 6) lambda - lambda_ref, m;
    ``position_error`` (M,) |G - G_ref| m; ``orientation_error`` (M,) angle of
        Q_ref^T Q, rad; ``lower_yaw`` (M,) rad (unwrapped); ``feedback`` (M, 6) the PD part of the
    command, N (zero open loop); ``command`` (M, 6) the force applied, N. ``diverged``: the
    plant's divergence, ``end_stop``: the first end stop of a cylinder the run reached (leg,
    end, stroke, time), each None when none.
    """

    mode: str
    scenario: str
    t: np.ndarray
    stroke_error: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    lower_yaw: np.ndarray
    feedback: np.ndarray
    command: np.ndarray
    sim_seconds: float
    wall_seconds: float
    diverged: str | None = None
    extra: dict = field(default_factory=dict)
    figures: dict = field(default_factory=dict)
    """The peaks and the rms of the whole run (accumulated as it ran: the series may not
    have been kept)."""
    end_stop: str | None = None

    def summary(self) -> dict:
        """The figures of the run (the CLI's JSON line)."""
        def peak(a):
            return float(np.max(np.abs(a))) if a.size else 0.0
        f = self.figures or {
            'max_position_error_m': peak(self.position_error),
            'max_orientation_error_rad': peak(self.orientation_error),
            'max_stroke_error_m': peak(self.stroke_error),
            'max_lower_yaw_rad': peak(self.lower_yaw),
            'rms_feedback_force_N': (float(np.sqrt(np.mean(self.feedback ** 2)))
                                     if self.feedback.size else 0.0)}
        return {
            **f,
            'sim_seconds': self.sim_seconds,
            'wall_seconds': self.wall_seconds,
            'mode': self.mode,
            'scenario': str(self.scenario),
            'diverged': self.diverged,
            'end_stop': self.end_stop,
        }


def rotation_angle(q_ref_xyzw: np.ndarray, q_xyzw: np.ndarray) -> np.ndarray:
    """Angle (rad) of Q_ref^T Q for quaternions (..., 4) (x, y, z, w), accurate near 0."""
    a = np.asarray(q_ref_xyzw, float)
    b = np.asarray(q_xyzw, float)
    # q_ref^-1 * q: scalar part w = a.b (4-dot), vector part |.| from the rest
    w = np.sum(a * b, axis=-1)
    v = (a[..., 3:4] * b[..., :3] - b[..., 3:4] * a[..., :3]
         - np.cross(a[..., :3], b[..., :3]))
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w))


def _steps_per(period: float, dt: float, what: str, value) -> int:
    n = round(period / dt)
    if n < 1 or abs(n * dt - period) > 1e-9 * period:
        raise LoopError(what, value, f'the period {period:g} s must be a whole number of '
                        f'physics steps (sim.timestep = {dt:g} s)')
    return n


def _check_duration(duration) -> float:
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) \
            or not math.isfinite(duration) or not 0.0 < duration <= MAX_DURATION_S:
        raise LoopError('duration', duration,
                        f'must be a number of seconds in (0, {MAX_DURATION_S:g}]')
    return float(duration)


def _check_rate(rate_hz) -> float:
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) \
            or not math.isfinite(rate_hz) or not 0.0 < rate_hz <= 1e6:
        raise LoopError('rate', rate_hz, 'must be a control rate in Hz in (0, 1e6]')
    return float(rate_hz)


@dataclass(frozen=True)
class RunPlan:
    """What a run will do: ``periods`` periods of ``steps_per_period`` physics steps of
    ``dt`` s each (see :func:`plan_run`)."""

    steps_per_period: int
    periods: int
    dt: float

    @property
    def period(self) -> float:
        """One period, s."""
        return self.steps_per_period * self.dt

    @property
    def steps(self) -> int:
        """Physics steps of the whole run."""
        return self.steps_per_period * self.periods


def plan_run(rate_hz, duration, dt: float, unit: str = 'control period') -> RunPlan:
    """Check a run before any work: ``rate_hz`` in (0, 1e6] with a period of whole physics
    steps of ``dt``, ``duration`` in (0, :data:`MAX_DURATION_S`] and a whole number (>= 1) of
    periods, at most :data:`MAX_PERIODS` periods and :data:`MAX_STEPS` steps. Raises
    :class:`LoopError` naming the setting, the value and the limit (``unit`` names a period
    in the message: ``'control period'`` or ``'record period'``)."""
    from ..cli import whole_periods_text

    rate = _check_rate(rate_hz)
    duration = _check_duration(duration)
    n = _steps_per(1.0 / rate, dt, 'rate', rate_hz)
    period = n * dt
    whole = whole_periods_text(duration, period, unit, f' at --rate {rate:g} Hz')
    field_ = f'--duration {duration:g} s'
    if whole:
        raise LoopError(field_, None, whole)
    periods = round(duration / period)
    steps = periods * n
    if steps > MAX_STEPS:
        raise LoopError(field_, None, f'{steps} physics steps at sim.timestep {dt:g} s, more '
                        f'than the {MAX_STEPS} a run may take (at this timestep at most '
                        f'{MAX_STEPS * dt:g} s)')
    if periods > MAX_PERIODS:
        raise LoopError(field_, None, f'{periods} {unit}s at --rate {rate:g} Hz, more than the '
                        f'{MAX_PERIODS} a run may take (at this rate at most '
                        f'{MAX_PERIODS * period:g} s)')
    return RunPlan(steps_per_period=n, periods=periods, dt=dt)


class _Recorder:
    """One row a period (``SERIES_COLUMNS``), gathered in blocks: the summary's peaks and
    sums are updated per block, the block goes to ``csv`` (an open text file) and is kept
    only with ``keep``; the lower yaw is unwrapped across blocks."""

    def __init__(self, keep: bool = True, csv: TextIO | None = None,
                 block: int = REFERENCE_BLOCK):
        self.keep = keep
        self.csv = csv
        self._buf = np.zeros((block, len(SERIES_COLUMNS)))
        self._i = 0
        self._kept: list[np.ndarray] = []
        self.n = 0
        self._peaks = np.zeros(4)   # stroke, position, orientation, yaw
        self._sum_fb2 = 0.0
        self._yaw_raw = self._yaw = None

    def add(self, plant: Plant, position, quaternion, lam_ref, fb, cmd) -> None:
        row = self._buf[self._i]
        G, q, yaw = plant.platforms()
        lam, _ = plant.actuators()
        row[0] = plant.time
        row[1:7] = lam - lam_ref
        row[7] = float(np.linalg.norm(G - position))
        row[8] = float(rotation_angle(quaternion, q))
        row[9] = yaw
        row[10:16] = fb
        row[16:22] = cmd
        self._i += 1
        if self._i == len(self._buf):
            self._flush()

    def _flush(self) -> None:
        m, self._i = self._i, 0
        if not m:
            return
        b = self._buf[:m]
        # the yaw unwrapped (a platform that spins keeps counting past pi), across blocks
        raw = b[:, 9].copy()
        if self._yaw_raw is None:
            b[:, 9] = np.unwrap(raw)
        else:
            b[:, 9] = np.unwrap(np.r_[self._yaw_raw, raw])[1:] + (self._yaw - self._yaw_raw)
        self._yaw_raw, self._yaw = float(raw[-1]), float(b[-1, 9])
        # a non-finite sample (a state going non-finite between the plant's checks) makes
        # the figure NaN: never a peak of the finite samples only
        with np.errstate(invalid='ignore'):
            peaks = np.array([np.max(np.abs(b[:, 1:7])), np.max(np.abs(b[:, 7])),
                              np.max(np.abs(b[:, 8])), np.max(np.abs(b[:, 9]))])
        self._peaks = np.maximum(self._peaks, peaks)
        self._sum_fb2 += float(np.sum(b[:, 10:16] ** 2))
        self.n += m
        if self.csv is not None:
            np.savetxt(self.csv, b + 0.0, fmt='%.17g', delimiter=',')
        if self.keep:
            self._kept.append(b.copy())

    def result(self, mode, scenario, plant, wall, **extra) -> LoopResult:
        self._flush()
        rows = np.concatenate(self._kept) if self._kept else np.zeros((0, len(SERIES_COLUMNS)))
        figures = {
            'max_position_error_m': float(self._peaks[1]),
            'max_orientation_error_rad': float(self._peaks[2]),
            'max_stroke_error_m': float(self._peaks[0]),
            'max_lower_yaw_rad': float(self._peaks[3]),
            'rms_feedback_force_N': (math.sqrt(self._sum_fb2 / (6 * self.n)) if self.n
                                     else 0.0)}
        return LoopResult(mode, scenario, rows[:, 0], rows[:, 1:7], rows[:, 7], rows[:, 8],
                          rows[:, 9], rows[:, 10:16], rows[:, 16:22],
                          sim_seconds=plant.time, wall_seconds=wall,
                          diverged=plant.diverged, extra=extra, figures=figures,
                          end_stop=plant.end_stop)


def _start(plant: Plant, model: RobotModel, scenario: str) -> None:
    s0 = scenario_state(scenario, np.array([0.0]), model.h)
    plant.reset(s0.position[0], s0.quaternion[0], s0.velocity[0], s0.angular_velocity[0])


def _finite_state(plant: Plant) -> bool:
    d = plant.mj_data
    return math.isfinite(float(np.sum(d.qpos))) and math.isfinite(float(np.sum(d.qvel)))


def _blocks_of(n: int):
    """(k0, k1) of the periods 0 .. n - 1 in blocks of :data:`REFERENCE_BLOCK`."""
    for k0 in range(0, n, REFERENCE_BLOCK):
        yield k0, min(n, k0 + REFERENCE_BLOCK)


def closed_loop(controller_model: RobotModel, plant: Plant, scenario: str,
                gains: ControllerGains, rate_hz: float = 1000.0, duration: float = 3.0, *,
                keep_series: bool = True, csv: TextIO | None = None) -> LoopResult:
    """Track ``scenario`` for ``duration`` s: references (lambda_ref, v_ref, f) from the
    library with ``controller_model`` at ``rate_hz``, the command of ``gains`` held over each
    control period. With the plant's lock off and ``sim.apply_lock_torque``, the library's
    tau_lock is applied the same way. The plant starts at the scenario's initial state.

    The run is checked first (:func:`plan_run`). ``csv``: an open text file the rows
    (``SERIES_COLUMNS``, without the header) are written to as they come; ``keep_series``
    false keeps none in the result (its figures are those of the whole run). On a
    divergence the run stops and its last row is the state it stopped at (when finite)."""
    plan = plan_run(rate_hz, duration, plant.dt)
    n_hold, period, K = plan.steps_per_period, plan.period, plan.periods
    same_h = plant.model.h == controller_model.h
    apply_tau = (not plant.settings.translation_lock) and plant.settings.apply_lock_torque
    _start(plant, plant.model, scenario)
    rec = _Recorder(keep_series, csv)
    wall0 = time.perf_counter()
    fb = cmd = np.zeros(6)
    for k0, k1 in _blocks_of(K + 1):
        tk = np.arange(k0, k1) * period
        ref = scenario_state(scenario, tk, controller_model.h)
        lib = inverse_dynamics(controller_model, ref)
        truth = ref if same_h else scenario_state(scenario, tk, plant.model.h)
        for j in range(k1 - k0):
            lam, v = plant.actuators()
            fb = pd_feedback(gains, lib.displacement[j], lib.velocity[j], lam, v)
            cmd = actuator_command(gains, lib.displacement[j], lib.velocity[j], lib.force[j],
                                   lam, v)
            rec.add(plant, truth.position[j], truth.quaternion[j], lib.displacement[j], fb,
                    cmd)
            if k0 + j == K:
                break
            tau = float(lib.lock_torque[j]) if apply_tau else 0.0
            if plant.advance(cmd, n_hold, tau) < n_hold:
                break
        if plant.diverged is not None:
            _record_stop(rec, plant, scenario, controller_model, fb, cmd)
            break
    return rec.result('closed', scenario, plant, time.perf_counter() - wall0,
                      rate_hz=1.0 / period, feedforward=gains.feedforward)


def _record_stop(rec: _Recorder, plant: Plant, scenario: str, ref_model: RobotModel, fb,
                 cmd) -> None:
    """The row of the state a diverged plant stopped at (between two periods), unless that
    state is not finite: its references evaluated at that time."""
    if not _finite_state(plant):
        return
    t = np.array([plant.time])
    truth = scenario_state(scenario, t, plant.model.h)
    lam_ref = inverse_dynamics(ref_model, scenario_state(scenario, t, ref_model.h)).displacement
    rec.add(plant, truth.position[0], truth.quaternion[0], lam_ref[0], fb, cmd)


def _drive(plant: Plant, model: RobotModel, scenario: str, duration: float, record_hz: float,
           force_at, mode: str, keep_series: bool = True, csv: TextIO | None = None
           ) -> LoopResult:
    plan = plan_run(record_hz, duration, plant.dt, 'record period')
    n_rec, K = plan.steps_per_period, plan.periods
    dt = plant.dt
    apply_tau = (not plant.settings.translation_lock) and plant.settings.apply_lock_torque
    _start(plant, plant.model, scenario)
    rec = _Recorder(keep_series, csv)
    wall0 = time.perf_counter()
    zero = np.zeros(6)
    F = T = None
    cmd = zero
    for k0, k1 in _blocks_of(K + 1):
        truth = scenario_state(scenario, np.arange(k0, k1) * n_rec * dt, plant.model.h)
        lam_ref = inverse_dynamics(plant.model, truth).displacement
        for j in range(k1 - k0):
            k = k0 + j
            cmd = F[-1] if F is not None else zero
            rec.add(plant, truth.position[j], truth.quaternion[j], lam_ref[j], zero, cmd)
            if k == K:
                break
            F, T = force_at(k * n_rec, (k + 1) * n_rec)
            taken = plant.run(F, T if apply_tau else None)
            if taken < n_rec:
                cmd = F[max(taken - 1, 0)]
                break
        if plant.diverged is not None:
            _record_stop(rec, plant, scenario, plant.model, zero, cmd)
            break
    return rec.result(mode, scenario, plant, time.perf_counter() - wall0)


def open_loop(model: RobotModel, plant: Plant, scenario: str, duration: float = 3.0,
              record_hz: float = 1000.0, *, keep_series: bool = True,
              csv: TextIO | None = None) -> LoopResult:
    """Drive ``plant`` with the library's forces of ``model`` for ``scenario``, evaluated at
    every physics step's midpoint (and tau_lock the same way, with the lock off and
    ``sim.apply_lock_torque``); errors recorded at ``record_hz`` (``keep_series``, ``csv``:
    as :func:`closed_loop`)."""
    def forces(t_mid):
        res = inverse_dynamics(model, scenario_state(scenario, t_mid, model.h))
        return res.force, res.lock_torque
    return _drive(plant, model, scenario, duration, record_hz, _blocks(forces, plant.dt),
                  'open', keep_series, csv)


def _blocks(forces, dt: float):
    """``force_at(i0, i1)``: forces and lock torques of steps i0 .. i1 - 1 at their midpoints,
    from ``forces(t_mid)`` called once per :data:`OPEN_LOOP_BLOCK` steps."""
    block: dict = {}

    def force_at(i0, i1):
        b0 = block.get('start')
        if b0 is None or not (b0 <= i0 and i1 <= b0 + len(block['force'])):
            b0 = i0
            t_mid = (np.arange(i0, i0 + max(OPEN_LOOP_BLOCK, i1 - i0)) + 0.5) * dt
            f, tau = forces(t_mid)
            block.update(start=b0, force=f, tau=tau)
        return block['force'][i0 - b0:i1 - b0], block['tau'][i0 - b0:i1 - b0]
    return force_at


@dataclass(frozen=True)
class ForceTable:
    """Forces sampled in time: ``t`` (N,) s strictly increasing, ``force`` (N, 6) N A..F,
    ``lock_torque`` (N,) N m (zeros when the file has no ``tau_lock`` column)."""

    t: np.ndarray
    force: np.ndarray
    lock_torque: np.ndarray

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Linear interpolation at times t (held at the ends)."""
        F = np.column_stack([np.interp(t, self.t, self.force[:, j]) for j in range(6)])
        return F, np.interp(t, self.t, self.lock_torque)


MAX_FORCES_BYTES = 256 * 1024 * 1024
"""A forces CSV larger than this is refused (3 s at 100 kHz with every exchange column is
about 100 MB)."""
MAX_FORCES_ROWS = 2_000_000
MAX_FIELD_CHARS = 64
MAX_LINE_CHARS = 65_536
"""A forces CSV line (the header included) longer than this is refused once this much of it
is read: the exchange CSV's lines are about 600 characters."""


def read_forces_csv(path: str) -> ForceTable:
    """Read forces from a CSV with a ``t`` column (s) and ``f_A`` .. ``f_F`` (N); other columns
    are ignored except ``tau_lock`` (N m), which is used when present.

    The file is hostile input: a regular file only (:func:`..inputs.open_input`), bounded
    size, rows, line and field length; UTF-8 (a leading byte-order mark is skipped); every
    value a plain decimal number (``1.5``, ``-2e-3``; not ``1_0``, not other scripts'
    digits), finite, a force or torque within the plant's +-``MAX_FORCE``; ``t`` strictly
    increasing. Raises :class:`LoopError` naming the file,
    the line, the column and the value.
    """
    from ..inputs import InputError, open_input

    name = str(path)
    want = ['t'] + [f'f_{leg}' for leg in LEG_NAMES]
    try:
        with open_input(path, MAX_FORCES_BYTES) as raw:
            fh = io.TextIOWrapper(raw, encoding='utf-8-sig', newline='')
            rows, taus, lines, has_tau = _parse_forces(fh, name, want)
    except InputError as err:
        raise LoopError(name, None, err.strerror) from None
    except OSError as err:
        raise LoopError(name, None, f'cannot read forces file: {err.strerror or err}') \
            from None
    if len(rows) < 1:
        raise LoopError(name, None, 'no data rows')
    data = np.frombuffer(rows, dtype=float).reshape(-1, 7).copy()
    t = data[:, 0]
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        i = int(bad[0])
        raise LoopError(f'{name}: line {lines[i + 1]}: t', float(t[i + 1]),
                        f'not after the previous row\'s t = {float(t[i])!r}')
    tau = np.frombuffer(taus, dtype=float).copy() if has_tau else np.zeros(len(t))
    return ForceTable(t=t, force=data[:, 1:], lock_torque=tau)


def _bounded_lines(fh, name: str):
    """The lines of ``fh``, each refused once longer than :data:`MAX_LINE_CHARS`."""
    line_no = 0
    while True:
        line = fh.readline(MAX_LINE_CHARS + 3)
        if not line:
            return
        line_no += 1
        if len(line.rstrip('\r\n')) > MAX_LINE_CHARS:
            raise LoopError(f'{name}: line {line_no}', None,
                            f'longer than {MAX_LINE_CHARS} characters (not a forces CSV)')
        yield line


def _parse_forces(fh, name: str, want: list[str]) -> tuple[array, array, array, bool]:
    reader = csv.reader(_bounded_lines(fh, name))
    try:
        header = next(reader)
    except StopIteration:
        raise LoopError(name, None, 'empty forces file (expected a header with t, '
                        'f_A..f_F)') from None
    except (csv.Error, UnicodeDecodeError) as err:
        raise LoopError(name, None, f'not a CSV file: {err}') from None
    header = [h.strip() for h in header]
    missing = [c for c in want if c not in header]
    if missing:
        raise LoopError(f'{name}: header', ','.join(header)[:200],
                        'missing column(s) ' + ', '.join(missing))
    dup = [c for c in want + ['tau_lock'] if header.count(c) > 1]
    if dup:
        raise LoopError(f'{name}: header', ','.join(header)[:200],
                        'repeated column(s) ' + ', '.join(dup))
    cols = [header.index(c) for c in want]
    tau_col = header.index('tau_lock') if 'tau_lock' in header else None
    rows = array('d')  # 8 bytes a value, not a Python float object each
    taus = array('d')
    lines = array('q')
    n_rows = 0
    try:
        for row in reader:
            line_no = reader.line_num
            if n_rows >= MAX_FORCES_ROWS:
                raise LoopError(name, None, f'more than {MAX_FORCES_ROWS} rows')
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise LoopError(f'{name}: line {line_no}', ','.join(row)[:200],
                                f'expected {len(header)} fields, got {len(row)}')
            rows.extend([_number(name, line_no, header[c], row[c]) for c in cols])
            lines.append(line_no)
            n_rows += 1
            if tau_col is not None:
                taus.append(_number(name, line_no, 'tau_lock', row[tau_col]))
    except (csv.Error, UnicodeDecodeError) as err:
        raise LoopError(name, None, f'not a CSV file: {err}') from None
    return rows, taus, lines, tau_col is not None


def _number(name: str, line_no: int, column: str, text: str) -> float:
    s = text.strip()
    if len(s) > MAX_FIELD_CHARS:
        raise LoopError(f'{name}: line {line_no}: {column}', s[:200],
                        f'longer than {MAX_FIELD_CHARS} characters')
    try:
        # float() alone reads '1_0' as 10 and other scripts' digits as digits
        if not s.isascii() or '_' in s:
            raise ValueError(s)
        x = float(s)
    except ValueError:
        raise LoopError(f'{name}: line {line_no}: {column}', s,
                        'not a number (a plain decimal number, e.g. -1.5e-3)') from None
    if not math.isfinite(x):
        raise LoopError(f'{name}: line {line_no}: {column}', s,
                        'must be finite (NaN or inf refused)')
    if column != 't' and not abs(x) <= MAX_FORCE:
        raise LoopError(f'{name}: line {line_no}: {column}', s,
                        f'beyond +-{MAX_FORCE:g}, more than the plant accepts')
    return x


def forces_loop(table: ForceTable, plant: Plant, scenario: str, duration: float = 3.0,
                record_hz: float = 1000.0, *, keep_series: bool = True,
                csv: TextIO | None = None) -> LoopResult:
    """Drive ``plant`` open loop with ``table``'s forces, linearly interpolated at every
    physics step's midpoint and held at the ends; errors against ``scenario``
    (``keep_series``, ``csv``: as :func:`closed_loop`)."""
    return _drive(plant, plant.model, scenario, duration, record_hz,
                  _blocks(table.at, plant.dt), 'forces', keep_series, csv)


def series_csv_header() -> str:
    """The header line of the run's CSV (with a newline)."""
    return ','.join(SERIES_COLUMNS) + '\n'


def write_series_csv(path: str, result: LoopResult) -> None:
    """The kept series of ``result`` as the run's CSV: ``t, e_lambda_A..F, e_G, e_angle,
    lower_yaw, fb_A..F, cmd_A..F`` (m, m, rad, rad, N, N), values with 17 significant
    digits (what a run writes to its ``csv`` as it goes)."""
    data = np.column_stack([result.t, result.stroke_error, result.position_error,
                            result.orientation_error, result.lower_yaw, result.feedback,
                            result.command])
    from ..outputs import atomic_file  # exclusive temporary, renamed at the end
    with atomic_file(path, 'w', encoding='ascii', newline='\n') as fh:
        fh.write(series_csv_header())
        np.savetxt(fh, data + 0.0, fmt='%.17g', delimiter=',')


def plot(path: str, result: LoopResult, title: str, fmt: str | None = None) -> None:
    """Stroke errors and platform errors over time, saved to ``path`` in ``fmt`` (default:
    from ``path``'s extension). ``path`` is written as is: the CLI passes a temporary of
    :func:`..outputs.atomic_path`."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from ..report import plot_format

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    try:
        for j, leg in enumerate(LEG_NAMES):
            axes[0].plot(result.t, result.stroke_error[:, j] * 1e3, label=leg)
        axes[0].set_ylabel('stroke error (mm)')
        axes[0].legend(ncol=6, fontsize='small')
        axes[1].plot(result.t, result.position_error * 1e3, label='|G - G_ref|')
        axes[1].set_ylabel('position error (mm)')
        axes[2].plot(result.t, np.degrees(result.orientation_error), label='upper orientation')
        axes[2].plot(result.t, np.degrees(np.abs(result.lower_yaw)), label='|lower yaw|')
        axes[2].set_ylabel('angle (deg)')
        axes[2].set_xlabel('t (s)')
        axes[2].legend(fontsize='small')
        fig.suptitle(title)
        fig.tight_layout()
        fig.savefig(path, format=fmt or plot_format(str(path)), dpi=100)
    finally:
        plt.close(fig)
