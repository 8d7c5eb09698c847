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
"""

from __future__ import annotations

import csv
import math
import os
import time
from array import array
from dataclasses import dataclass, field

import numpy as np

from ..dynamics import PlatformState, inverse_dynamics
from ..errors import HybridRobotError
from ..model import LEG_NAMES, RobotModel
from ..trajectories import scenario_state
from .controller import ControllerGains, actuator_command, pd_feedback
from .plant import Plant

OPEN_LOOP_BLOCK = 20_000
"""Physics steps whose library forces the open loop computes in one batch."""
MAX_DURATION_S = 600.0
"""Longest run, s (its references and series are kept in memory)."""


class LoopError(HybridRobotError):
    """A loop run cannot be set up (bad rate, duration or forces input)."""


@dataclass
class LoopResult:
    """Errors of one run, sampled every control period (closed loop) or every record period.

    Series (M samples): ``t`` (M,) s; ``stroke_error`` (M, 6) lambda - lambda_ref, m;
    ``position_error`` (M,) |G - G_ref| m; ``orientation_error`` (M,) angle of
        Q_ref^T Q, rad; ``lower_yaw`` (M,) rad (unwrapped); ``feedback`` (M, 6) the PD part of the
    command, N (zero open loop); ``command`` (M, 6) the force applied, N.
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

    def summary(self) -> dict:
        """The figures of the run (the CLI's JSON line)."""
        def peak(a):
            return float(np.max(np.abs(a))) if a.size else 0.0
        return {
            'max_position_error_m': peak(self.position_error),
            'max_orientation_error_rad': peak(self.orientation_error),
            'max_stroke_error_m': peak(self.stroke_error),
            'max_lower_yaw_rad': peak(self.lower_yaw),
            'rms_feedback_force_N': (float(np.sqrt(np.mean(self.feedback ** 2)))
                                     if self.feedback.size else 0.0),
            'sim_seconds': self.sim_seconds,
            'wall_seconds': self.wall_seconds,
            'mode': self.mode,
            'scenario': str(self.scenario),
            'diverged': self.diverged,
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


class _Recorder:
    def __init__(self, n: int):
        self.t = np.zeros(n)
        self.stroke = np.zeros((n, 6))
        self.pos = np.zeros(n)
        self.ang = np.zeros(n)
        self.yaw = np.zeros(n)
        self.fb = np.zeros((n, 6))
        self.cmd = np.zeros((n, 6))
        self.n = 0

    def add(self, plant: Plant, ref: PlatformState, j: int, lam_ref, fb, cmd):
        i = self.n
        G, q, yaw = plant.platforms()
        lam, _ = plant.actuators()
        self.t[i] = plant.time
        self.stroke[i] = lam - lam_ref
        self.pos[i] = float(np.linalg.norm(G - ref.position[j]))
        self.ang[i] = float(rotation_angle(ref.quaternion[j], q))
        self.yaw[i] = yaw
        self.fb[i] = fb
        self.cmd[i] = cmd
        self.n += 1

    def result(self, mode, scenario, plant, wall, **extra) -> LoopResult:
        n = self.n
        # the yaw unwrapped (a platform that spins keeps counting past pi)
        return LoopResult(mode, scenario, self.t[:n], self.stroke[:n], self.pos[:n],
                          self.ang[:n], np.unwrap(self.yaw[:n]), self.fb[:n], self.cmd[:n],
                          sim_seconds=plant.time, wall_seconds=wall,
                          diverged=plant.diverged, extra=extra)


def _start(plant: Plant, model: RobotModel, scenario: str) -> None:
    s0 = scenario_state(scenario, np.array([0.0]), model.h)
    plant.reset(s0.position[0], s0.quaternion[0], s0.velocity[0], s0.angular_velocity[0])


def closed_loop(controller_model: RobotModel, plant: Plant, scenario: str,
                gains: ControllerGains, rate_hz: float = 1000.0, duration: float = 3.0
                ) -> LoopResult:
    """Track ``scenario`` for ``duration`` s: references (lambda_ref, v_ref, f) from the
    library with ``controller_model`` at ``rate_hz``, the command of ``gains`` held over each
    control period. With the plant's lock off and ``sim.apply_lock_torque``, the library's
    tau_lock is applied the same way. The plant starts at the scenario's initial state."""
    rate = _check_rate(rate_hz)
    duration = _check_duration(duration)
    n_hold = _steps_per(1.0 / rate, plant.dt, 'rate', rate_hz)
    period = n_hold * plant.dt
    K = round(duration / period)
    tk = np.arange(K + 1) * period
    ref = scenario_state(scenario, tk, controller_model.h)
    lib = inverse_dynamics(controller_model, ref)
    truth = ref if plant.model.h == controller_model.h else \
        scenario_state(scenario, tk, plant.model.h)
    apply_tau = (not plant.settings.translation_lock) and plant.settings.apply_lock_torque
    _start(plant, plant.model, scenario)
    rec = _Recorder(K + 1)
    wall0 = time.perf_counter()
    for k in range(K + 1):
        lam, v = plant.actuators()
        fb = pd_feedback(gains, lib.displacement[k], lib.velocity[k], lam, v)
        cmd = actuator_command(gains, lib.displacement[k], lib.velocity[k], lib.force[k],
                               lam, v)
        rec.add(plant, truth, k, lib.displacement[k], fb, cmd)
        if k == K:
            break
        tau = float(lib.lock_torque[k]) if apply_tau else 0.0
        if plant.advance(cmd, n_hold, tau) < n_hold:
            break
    return rec.result('closed', scenario, plant, time.perf_counter() - wall0,
                      rate_hz=1.0 / period, feedforward=gains.feedforward)


def _drive(plant: Plant, model: RobotModel, scenario: str, duration: float, record_hz: float,
           force_at, mode: str) -> LoopResult:
    duration = _check_duration(duration)
    record_hz = _check_rate(record_hz)
    n_rec = _steps_per(1.0 / record_hz, plant.dt, 'rate', record_hz)
    dt = plant.dt
    n_total = round(duration / dt)
    K = n_total // n_rec
    tk = np.arange(K + 1) * n_rec * dt
    truth = scenario_state(scenario, tk, plant.model.h)
    lam_ref = inverse_dynamics(plant.model, truth).displacement
    apply_tau = (not plant.settings.translation_lock) and plant.settings.apply_lock_torque
    _start(plant, plant.model, scenario)
    rec = _Recorder(K + 1)
    wall0 = time.perf_counter()
    zero = np.zeros(6)
    F = T = None
    for k in range(K + 1):
        cmd = F[-1] if F is not None else zero
        rec.add(plant, truth, k, lam_ref[k], zero, cmd)
        if k == K:
            break
        F, T = force_at(k * n_rec, (k + 1) * n_rec)
        if plant.run(F, T if apply_tau else None) < n_rec:
            break
    return rec.result(mode, scenario, plant, time.perf_counter() - wall0)


def open_loop(model: RobotModel, plant: Plant, scenario: str, duration: float = 3.0,
              record_hz: float = 1000.0) -> LoopResult:
    """Drive ``plant`` with the library's forces of ``model`` for ``scenario``, evaluated at
    every physics step's midpoint (and tau_lock the same way, with the lock off and
    ``sim.apply_lock_torque``); errors recorded at ``record_hz``."""
    def forces(t_mid):
        res = inverse_dynamics(model, scenario_state(scenario, t_mid, model.h))
        return res.force, res.lock_torque
    return _drive(plant, model, scenario, duration, record_hz, _blocks(forces, plant.dt),
                  'open')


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


def read_forces_csv(path: str) -> ForceTable:
    """Read forces from a CSV with a ``t`` column (s) and ``f_A`` .. ``f_F`` (N); other columns
    are ignored except ``tau_lock`` (N m), which is used when present.

    The file is hostile input: bounded size, rows and field length; every value must parse
    as a finite number; ``t`` must be strictly increasing. Raises :class:`LoopError` naming
    the file, the line, the column and the value.
    """
    name = str(path)
    try:
        size = os.stat(path).st_size
    except OSError as err:
        raise LoopError(name, None, f'cannot read forces file: {err.strerror}') from err
    if size > MAX_FORCES_BYTES:
        raise LoopError(name, size, f'forces file larger than {MAX_FORCES_BYTES} bytes')
    want = ['t'] + [f'f_{leg}' for leg in LEG_NAMES]
    try:
        with open(path, encoding='utf-8', newline='') as fh:
            rows, taus, lines, has_tau = _parse_forces(fh, name, want)
    except OSError as err:
        raise LoopError(name, None, f'cannot read forces file: {err.strerror}') from err
    if len(rows) < 1:
        raise LoopError(name, None, 'no data rows')
    data = np.frombuffer(rows, dtype=float).reshape(-1, 7).copy()
    t = data[:, 0]
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        i = int(bad[0])
        raise LoopError(f'{name}: line {lines[i + 1]}: t', float(t[i + 1]),
                        f'not after the previous row\'s t = {t[i]!r}')
    tau = np.frombuffer(taus, dtype=float).copy() if has_tau else np.zeros(len(t))
    return ForceTable(t=t, force=data[:, 1:], lock_torque=tau)


def _parse_forces(fh, name: str, want: list[str]) -> tuple[array, array, array, bool]:
    reader = csv.reader(fh)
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
        for line_no, row in enumerate(reader, start=2):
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
        x = float(s)
    except ValueError:
        raise LoopError(f'{name}: line {line_no}: {column}', s[:200], 'not a number') \
            from None
    if not math.isfinite(x):
        raise LoopError(f'{name}: line {line_no}: {column}', s[:200],
                        'must be finite (NaN or inf refused)')
    return x


def forces_loop(table: ForceTable, plant: Plant, scenario: str, duration: float = 3.0,
                record_hz: float = 1000.0) -> LoopResult:
    """Drive ``plant`` open loop with ``table``'s forces, linearly interpolated at every
    physics step's midpoint and held at the ends; errors against ``scenario``."""
    return _drive(plant, plant.model, scenario, duration, record_hz,
                  _blocks(table.at, plant.dt), 'forces')


def write_series_csv(path: str, result: LoopResult) -> None:
    """The run's time series: ``t, e_lambda_A..F, e_G, e_angle, lower_yaw, fb_A..F,
    cmd_A..F`` (m, m, rad, rad, N, N), values with 17 significant digits."""
    legs = LEG_NAMES
    header = (['t'] + [f'e_lambda_{x}' for x in legs] + ['e_G', 'e_angle', 'lower_yaw']
              + [f'fb_{x}' for x in legs] + [f'cmd_{x}' for x in legs])
    data = np.column_stack([result.t, result.stroke_error, result.position_error,
                            result.orientation_error, result.lower_yaw, result.feedback,
                            result.command])
    from ..outputs import atomic_file  # exclusive temporary, renamed at the end
    with atomic_file(path, 'w', encoding='ascii', newline='\n') as fh:
        fh.write(','.join(header) + '\n')
        np.savetxt(fh, data, fmt='%.17g', delimiter=',')


def plot(path: str, result: LoopResult, title: str) -> None:
    """Stroke errors and platform errors over time (PNG)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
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
    from ..outputs import atomic_path
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format='png', dpi=100)
    plt.close(fig)
