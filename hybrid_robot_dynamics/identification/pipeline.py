"""From a recording to identified parameters: the observation equations, then the fits.

:func:`observations` (every step on each uniform segment, :mod:`.signals`):

1. the strokes lambda (and the measured stroke rates v, when the messages have them) pass a
   zero-phase low-pass at ``stroke_cutoff_hz``; without measured rates, v is the derivative
   of the filtered strokes;
2. the forward kinematics of every sample gives the platforms' pose and twist
   (:func:`..forward_kinematics` with the stroke rates, following the path);
3. the accelerations G_ddot and eps are central differences of the twist;
4. the regressor Y of every sample (:func:`..dynamics.inverse_dynamics_regressor`);
5. parallel filtering (Gautier): Y and the measured efforts pass the same zero-phase
   low-pass at ``force_cutoff_hz`` -- f = Y theta holds for the filtered pair, since the
   filter is linear -- and both are decimated to ``decimated_rate_hz``, ``trim_s`` left out
   at both ends of each segment (the filters' end transients).

:func:`fit` then estimates (:mod:`.solve`): base parameters, weighted least squares with the
relative standard deviations, the excitation check, and the physically consistent solution
that becomes the params file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import HybridRobotError
from ..model import LEG_NAMES, RobotModel, build_model
from . import signals, solve
from .errors import KinematicsError, RecordingError, SolverError
from .inertial import Parameterisation
from .recording import Recording

Progress = Callable[[str, int, int], None]
"""``progress(stage, done, total)``: called while observations are built."""


@dataclass(frozen=True)
class Options:
    """The pipeline's settings (the defaults are the documented ones, doc/identification.md).

    ``stroke_cutoff_hz``: low-pass of the strokes (and measured stroke rates) before the
    kinematics; ``force_cutoff_hz``: the parallel low-pass of the regressor and the efforts;
    ``filter_order``: Butterworth order of both (each run forward and backward);
    ``decimated_rate_hz``: rate of the observations; ``trim_s``: left out at both ends of
    each segment; ``min_segment_s``: shorter segments are left out; ``max_condition``: the
    largest condition number of the weighted base regressor (unit columns) accepted (the
    excitation reaches 1.5e3-6e3; the paper's 3 s scenarios 3e4-5e4, and a fit from one of
    them mispredicts other motions by 4-44 %);
    ``margin_kg``: smallest eigenvalue each body's scaled pseudo-inertia matrix keeps."""

    stroke_cutoff_hz: float = 20.0
    force_cutoff_hz: float = 10.0
    filter_order: int = 4
    decimated_rate_hz: float = 100.0
    trim_s: float = 0.25
    min_segment_s: float = 1.0
    max_condition: float = 1e4
    margin_kg: float = 1e-6

    def check(self) -> None:
        """:class:`ValueError` naming the option for a value outside its range."""
        for name in ('stroke_cutoff_hz', 'force_cutoff_hz', 'decimated_rate_hz',
                     'max_condition', 'margin_kg', 'min_segment_s'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be a positive number, got {v!r}')
        if not (math.isfinite(self.trim_s) and self.trim_s >= 0):
            raise ValueError(f'trim_s must be >= 0, got {self.trim_s!r}')
        if not 1 <= self.filter_order <= 10:
            raise ValueError(f'filter_order must be 1 .. 10, got {self.filter_order!r}')
        if self.force_cutoff_hz >= self.decimated_rate_hz / 2:
            raise ValueError(f'force_cutoff_hz ({self.force_cutoff_hz:g}) must be below half '
                             f'the decimated rate ({self.decimated_rate_hz:g} Hz)')


MIN_ROWS_PER_PARAMETER = 4
"""The observations must have at least this many samples per regressor parameter."""
WINDOW = 16384
"""Samples of the regressor built and filtered at a time (bounded memory)."""


@dataclass
class Observations:
    """``t`` (m,) s; ``Y`` (m, 6, p); ``f`` (m, 6) filtered and decimated; ``names`` (p,);
    ``rate_hz`` of the recording, ``decimated_rate_hz``; ``independent_fraction`` of the rows
    (2 x the force filter's noise bandwidth / decimated rate); ``samples`` used;
    ``duration_s``; ``notes``."""

    t: np.ndarray
    Y: np.ndarray
    f: np.ndarray
    names: tuple
    rate_hz: float
    decimated_rate_hz: float
    independent_fraction: float
    samples: int
    duration_s: float
    notes: list = field(default_factory=list)


def _regressor(model: RobotModel, state):
    from ..dynamics import inverse_dynamics_regressor
    reg = inverse_dynamics_regressor(model, state)
    return reg.force, tuple(reg.names)


def _kinematics(model: RobotModel, strokes, rates, t0: float, dt: float):
    from .. import forward_kinematics
    try:
        return forward_kinematics(model, strokes, stroke_rates=rates)
    except HybridRobotError as err:
        where = ''
        if err.sample is not None:
            where = f' at t = {t0 + err.sample * dt:.4f} s'
        raise KinematicsError('strokes', None, f'the forward kinematics refuses the filtered '
                              f'strokes{where}: {err}') from None


@dataclass
class _Plan:
    """The sampling of one run: the recording's rate, the decimation step, the filters, their
    pads (samples) and the samples trimmed at each end of a segment."""

    rate_hz: float
    step: int
    sos_stroke: np.ndarray
    sos_force: np.ndarray | None
    pad_stroke: int
    pad_force: int
    trim: int

    @property
    def decimated_rate_hz(self) -> float:
        return self.rate_hz / self.step


def _plan(rate_hz: float, opt: Options) -> _Plan:
    if rate_hz < 2.5 * opt.stroke_cutoff_hz:
        raise RecordingError('sample rate', f'{rate_hz:.4g} Hz', f'too low for the stroke '
                             f'filter at {opt.stroke_cutoff_hz:g} Hz (needs at least '
                             f'{2.5 * opt.stroke_cutoff_hz:g} Hz)')
    return _Plan(
        rate_hz, max(1, int(round(rate_hz / opt.decimated_rate_hz))),
        signals.lowpass_sos(opt.stroke_cutoff_hz, rate_hz, opt.filter_order),
        (signals.lowpass_sos(opt.force_cutoff_hz, rate_hz, opt.filter_order)
         if opt.force_cutoff_hz < rate_hz / 2 else None),
        int(math.ceil(3 * rate_hz / opt.stroke_cutoff_hz)),
        int(math.ceil(3 * rate_hz / opt.force_cutoff_hz)),
        int(math.ceil(opt.trim_s * rate_hz)))


def _segment_state(model: RobotModel, seg: signals.Segment, plan: _Plan):
    """Steps 1-3 on one segment: filtered strokes, kinematics, accelerations."""
    from ..dynamics import PlatformState

    lam, rate, _ = seg.columns
    lam_f = signals.zero_phase(plan.sos_stroke, lam, plan.pad_stroke)
    rate_f = (signals.zero_phase(plan.sos_stroke, rate, plan.pad_stroke) if rate is not None
              else signals.derivative(lam_f, seg.dt))
    fk = _kinematics(model, lam_f, rate_f, float(seg.t[0]), seg.dt)
    velocity = np.asarray(fk.velocity)
    omega = np.asarray(fk.angular_velocity)
    return PlatformState(np.asarray(fk.position), velocity,
                         signals.derivative(velocity, seg.dt), np.asarray(fk.quaternion),
                         omega, signals.derivative(omega, seg.dt))


def _segment_rows(model: RobotModel, seg: signals.Segment, state, plan: _Plan, on_window):
    """Steps 4-5 on one segment, a window at a time: (t, Y, f) of the kept samples."""
    effort = seg.columns[2]
    n = len(seg)
    out_t, out_Y, out_f = [], [], []
    names = None
    for start, stop, keep0, keep1 in signals.windows(n, WINDOW, plan.pad_force):
        Y, names = _regressor(model, state.slice(slice(start, stop)))
        fw = effort[start:stop]
        if plan.sos_force is not None:
            Y = signals.zero_phase(plan.sos_force, Y, plan.pad_force)
            fw = signals.zero_phase(plan.sos_force, fw, plan.pad_force)
        lo = max(keep0, plan.trim)
        hi = min(keep1, n - plan.trim)
        first = lo + (-lo) % plan.step
        if first < hi:
            idx = np.arange(first, hi, plan.step)
            out_t.append(seg.t[idx])
            out_Y.append(Y[idx - start])
            out_f.append(fw[idx - start])
        on_window(keep1)
    return out_t, out_Y, out_f, names


def check_strokes(rec: Recording, model: RobotModel) -> None:
    """:class:`KinematicsError` for the first recorded stroke outside its cylinder
    (-l1 .. l2 - l1): no pose has it, and a filter would only smear it over its
    neighbours."""
    lo, hi = model.stroke_min, model.stroke_max
    bad = (rec.stroke < lo) | (rec.stroke > hi)
    if bad.any():
        i, k = np.argwhere(bad)[0]
        raise KinematicsError(f'{rec.source}.position', float(rec.stroke[i, k]),
                              f'actuator_{LEG_NAMES[k]} outside its cylinder ({lo:.6g} .. '
                              f'{hi:.6g} m); {int(bad.any(axis=1).sum())} sample(s) in all',
                              sample=int(i), leg=LEG_NAMES[k])


def observations(rec: Recording, model: RobotModel, opt: Options = Options(),
                 progress: Progress | None = None) -> Observations:
    """The filtered, decimated observation equations of a recording (module docstring)."""
    opt.check()
    check_strokes(rec, model)
    shortest = max(opt.min_segment_s, 2 * opt.trim_s)
    segs, dt, notes = signals.uniform_segments(
        rec.stamp_ns, [rec.stroke, rec.stroke_rate, rec.effort], shortest,
        what=f'{rec.source} header.stamp')
    notes = list(rec.notes) + notes
    if not segs:
        raise RecordingError(rec.source, f'{len(rec)} samples', f'too few samples: no stretch '
                             f'of the recording lasts {shortest:g} s without a gap')
    plan = _plan(1.0 / dt, opt)
    total = sum(len(s) for s in segs)
    done = 0
    rows: list[list] = [[], [], []]
    names = None
    for seg in segs:
        if progress:
            progress('kinematics', done, total)
        state = _segment_state(model, seg, plan)

        def on_window(k, base=done):
            if progress:
                progress('regressor', base + k, total)
        t, Y, f, names = _segment_rows(model, seg, state, plan, on_window)
        for acc, part in zip(rows, (t, Y, f)):
            acc.extend(part)
        done += len(seg)
    t = np.concatenate(rows[0]) if rows[0] else np.empty(0)
    need = MIN_ROWS_PER_PARAMETER * len(names)
    if len(t) < need:
        raise RecordingError(rec.source, f'{len(rec)} samples', f'too few samples: '
                             f'{len(t)} remain after filtering and decimation to '
                             f'{plan.decimated_rate_hz:.4g} Hz; identification needs at '
                             f'least {need} ({need / plan.decimated_rate_hz:.3g} s)')
    frac = (min(1.0, 2.0 * signals.noise_bandwidth(plan.sos_force, plan.rate_hz)
                / plan.decimated_rate_hz) if plan.sos_force is not None else 1.0)
    return Observations(t, np.concatenate(rows[1]), np.concatenate(rows[2]), names,
                        plan.rate_hz, plan.decimated_rate_hz, frac, total,
                        float(sum(s.t[-1] - s.t[0] for s in segs)), notes)


@dataclass
class Identification:
    """What :func:`fit` found.

    ``model``: the identified model (the prior's parameters with the inertial ones
    replaced); ``parameters``: its params-file entries that changed (``{name: value}``);
    ``theta`` (p,) its regressor vector, ``theta_prior``, ``theta_least_squares`` (the
    least-squares solution that keeps the prior in the directions the data cannot see);
    ``base``: the library's :class:`~..dynamics.BaseParameters`; ``least_squares``:
    :class:`~.solve.LeastSquares`;
    ``consistent``: :class:`~.solve.ConsistentFit`; ``least_squares_eigenvalues``: the bodies'
    smallest pseudo-inertia eigenvalues of the least-squares vector; ``residuals``: relative
    RMS force errors per actuator on the observations, ``{'identified' | 'least_squares' |
    'prior': (6,)}``; ``predicted``: ``{'identified' | 'prior': (m, 6)}`` forces."""

    model: RobotModel
    parameters: dict
    theta: np.ndarray
    theta_prior: np.ndarray
    theta_least_squares: np.ndarray
    base: object
    least_squares: solve.LeastSquares
    consistent: solve.ConsistentFit
    least_squares_eigenvalues: dict
    residuals: dict
    predicted: dict
    names: tuple


def base_terms(base, i: int, names) -> dict[str, float]:
    """Base parameter ``i`` of the library's :class:`~..dynamics.BaseParameters` as
    ``{parameter: coefficient}``."""
    out = {names[base.independent[i]]: 1.0}
    for j, d in enumerate(base.dependent):
        if base.K[i, j] != 0.0:
            out[names[d]] = float(base.K[i, j])
    return out


def relative_rms(f: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """RMS(f - predicted) / RMS(f) per actuator (6,)."""
    err = np.sqrt(np.mean((f - predicted) ** 2, axis=0))
    ref = np.sqrt(np.mean(f ** 2, axis=0))
    return err / np.maximum(ref, 1e-300)


def fit(obs: Observations, prior: RobotModel, opt: Options = Options()) -> Identification:
    """The estimates from the observations (module docstring); the identified model is built
    (and so checked) by :func:`..model.build_model` on the prior's parameters."""
    from ..trajectories import structural_base

    par = Parameterisation(obs.names, prior)
    names = par.names
    theta_prior = par.theta(prior)
    base = structural_base(prior)
    # Y theta = Y_I theta_I + Y_D theta_D = Y_I (theta_I + K theta_D): Y_I is the base
    # regressor of the base parameters
    Yb = base.base_regressor(obs.Y)
    ls = solve.weighted_least_squares(Yb, obs.f, obs.independent_fraction)
    solve.check_excitation(ls, base.names, opt.max_condition)
    W, y = solve.stack(obs.Y, obs.f, ls.weights)
    cf = solve.consistent_fit(W, y, theta_prior, par.bodies, names, base.rank,
                              margin=opt.margin_kg)
    theta_ls = cf.theta_least_squares
    low = {k: v for k, v in cf.min_eigenvalues.items() if v < 0.0}
    if low:
        raise SolverError('consistent fit', low, 'the solution is not physically consistent '
                          '(a body\'s pseudo-inertia matrix has a negative eigenvalue)')
    over = par.overrides(cf.theta)
    try:
        model = build_model(over, base=prior.parameters)
    except HybridRobotError as err:
        raise SolverError('consistent fit', None, f'the solution does not load as a model: '
                          f'{err}') from err
    pred = {'identified': np.einsum('mkp,p->mk', obs.Y, cf.theta),
            'least_squares': np.einsum('mkp,p->mk', obs.Y, theta_ls),
            'prior': np.einsum('mkp,p->mk', obs.Y, theta_prior)}
    residuals = {k: relative_rms(obs.f, v) for k, v in pred.items()}
    changed = {k: v for k, v in over.items()
               if list(np.atleast_1d(prior.parameters.get(k))) != list(np.atleast_1d(v))}
    return Identification(model, changed, cf.theta, theta_prior, theta_ls, base, ls, cf,
                          par.consistency(theta_ls), residuals, pred, names)


def leg_table(values: np.ndarray, fmt: str = '{:.3g}') -> dict:
    """``{'A': v_A, ...}`` of a (6,) array."""
    return {leg: float(fmt.format(v)) if fmt else float(v) for leg, v in zip(LEG_NAMES, values)}
