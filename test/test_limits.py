"""Actuator limits and the singularity margin: statuses, priority, batch == single,
clamping, parameter validation and the wording of a violation.

The documented contract (limits.py, params.py, README):

* ``limits.stroke_min`` / ``limits.stroke_max`` / ``limits.max_speed`` / ``limits.max_force``:
  one shared value or six per leg A..F; 0 means no limit (for a stroke bound: none beyond
  the cylinder);
  ``limits.min_singular_value``: 0 means no margin. Everything is off by default.
* A sample's status is ``ok`` or the first limit it breaks, in the order stroke_min,
  stroke_max, max_speed, max_force, min_singular_value, and legs A..F within each; with the
  limit's name, the leg ('' for the margin), the value (lambda, |v|, |f| or sigma_min) and the
  bound. A value equal to its bound is allowed (the bounds are the largest/smallest *allowed*
  values).

Statuses are exercised on hand-made results (every limit kind, every leg, both parameter forms,
all pairs of kinds) and on the library's own results along the three scenarios, where the
batch statuses must equal the single-sample ones sample by sample.
"""

import math

import numpy as np
import pytest

from hybrid_robot_dynamics import (ParameterError, PlatformState, build_model,
                                   inverse_dynamics, inverse_dynamics_one)
from hybrid_robot_dynamics import limits as lim
from hybrid_robot_dynamics import params
from hybrid_robot_dynamics import trajectories as traj
from hybrid_robot_dynamics.dynamics import DynamicsResult, SampleResult

LEGS = 'ABCDEF'
KINDS = ('stroke_min', 'stroke_max', 'max_speed', 'max_force', 'min_singular_value')
ARRAY_LIMITS = ('limits.stroke_min', 'limits.stroke_max', 'limits.max_speed',
                'limits.max_force')
SCENARIOS = tuple(traj.SCENARIOS)

SHARED = {'limits.stroke_min': [-0.1], 'limits.stroke_max': [0.2], 'limits.max_speed': [0.5],
          'limits.max_force': [100.0], 'limits.min_singular_value': 0.3}
PER_LEG = {'limits.stroke_min': [-0.10, -0.11, -0.12, -0.13, -0.14, -0.15],
           'limits.stroke_max': [0.20, 0.21, 0.22, 0.23, 0.24, 0.25],
           'limits.max_speed': [0.50, 0.51, 0.52, 0.53, 0.54, 0.55],
           'limits.max_force': [100.0, 110.0, 120.0, 5.0, 6.0, 7.0],
           'limits.min_singular_value': 0.3}


# ------------------------------------------------------------------------------------------
# hand-made results

def _result(lam, v, f, smin):
    """A DynamicsResult of N hand-made samples (power, condition and tau are irrelevant)."""
    lam, v, f = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (lam, v, f))
    smin = np.atleast_1d(np.asarray(smin, dtype=float))
    n = lam.shape[0]
    return DynamicsResult(lam, v, f, f * v, smin, np.ones(n), np.zeros(n))


def _sample(lam, v, f, smin):
    return SampleResult(tuple(float(a) for a in lam), tuple(float(a) for a in v),
                        tuple(float(a) for a in f), tuple(float(a * b) for a, b in zip(f, v)),
                        float(smin), 1.0, 0.0)


def _violation(model, lam, v, f, smin):
    """The violation of one hand-made sample by both paths (asserted equal)."""
    batch = lim.check_limits(model, _result(lam, v, f, smin)).violation(0)
    one = lim.check_limits_one(model, _sample(lam, v, f, smin))
    assert batch == one, (batch, one)
    return one


def _safe():
    """A sample inside every limit of SHARED and PER_LEG."""
    return np.zeros(6), np.zeros(6), np.zeros(6), 0.5


def _broken(kind, leg, model, excess=1.5):
    """A sample breaking ``kind`` at ``leg`` only (by the factor ``excess`` past the bound), and
    the expected (value, bound)."""
    lam, v, f, smin = _safe()
    if kind == 'stroke_min':
        bound = model.stroke_limits[leg, 0]
        lam[leg] = value = bound * excess
    elif kind == 'stroke_max':
        bound = model.stroke_limits[leg, 1]
        lam[leg] = value = bound * excess
    elif kind == 'max_speed':
        bound = model.speed_limits[leg]
        value = bound * excess
        v[leg] = -value          # the magnitude counts
    elif kind == 'max_force':
        bound = model.force_limits[leg]
        value = bound * excess
        f[leg] = -value
    else:
        bound = model.min_singular_value_limit
        smin = value = bound / excess
    return (lam, v, f, smin), float(value), float(bound)


@pytest.mark.parametrize('form', ['shared', 'per_leg'])
@pytest.mark.parametrize('kind', KINDS)
def test_each_limit_reports_its_name_leg_value_and_bound(kind, form):
    model = build_model(SHARED if form == 'shared' else PER_LEG)
    assert lim.has_limits(model)
    assert _violation(model, *_safe()) is None
    legs = range(6) if kind != 'min_singular_value' else [None]
    for leg in legs:
        sample, value, bound = _broken(kind, leg if leg is not None else 0, model)
        got = _violation(model, *sample)
        assert got == lim.LimitViolation(kind, LEGS[leg] if leg is not None else '', value,
                                         bound), got
        assert isinstance(got.value, float) and isinstance(got.bound, float)
    if form == 'per_leg' and kind != 'min_singular_value':
        # each leg is checked against its own bound: leg F's value would not break leg A's
        (lam, v, f, smin), _, bound = _broken(kind, 5, model, excess=1.01)
        assert _violation(model, lam, v, f, smin).bound == bound


@pytest.mark.parametrize('kind', KINDS)
def test_a_value_equal_to_its_bound_is_allowed(kind):
    model = build_model(PER_LEG)
    for leg in range(6):
        sample, value, bound = _broken(kind, leg, model, excess=1.0)
        assert value == bound
        assert _violation(model, *sample) is None, (kind, leg)


def test_the_documented_priority_between_kinds():
    """All five kinds broken at once, each at a different leg, in the reverse leg order, so that
    the kind order and not the leg order decides; then drop the winner and check the next."""
    model = build_model(SHARED)
    lam, v, f, smin = _safe()
    lam[5] = -0.5     # stroke_min at F
    lam[4] = 0.5      # stroke_max at E
    v[3] = 1.0        # max_speed at D
    f[2] = 1000.0     # max_force at C
    smin = 0.01       # min_singular_value
    expected = [('stroke_min', 'F'), ('stroke_max', 'E'), ('max_speed', 'D'),
                ('max_force', 'C'), ('min_singular_value', '')]
    for name, leg in expected:
        got = _violation(model, lam, v, f, smin)
        assert (got.limit, got.leg) == (name, leg), got
        if name == 'stroke_min':
            lam[5] = 0.0
        elif name == 'stroke_max':
            lam[4] = 0.0
        elif name == 'max_speed':
            v[3] = 0.0
        elif name == 'max_force':
            f[2] = 0.0
        else:
            smin = 0.5
    assert _violation(model, lam, v, f, smin) is None


@pytest.mark.parametrize('first, second', [(a, b) for i, a in enumerate(KINDS)
                                           for b in KINDS[i + 1:]])
def test_every_pair_of_kinds_resolves_to_the_earlier_one(first, second):
    model = build_model(PER_LEG)
    for leg_a, leg_b in ((5, 0), (0, 5), (2, 2)):
        if {first, second} == {'stroke_min', 'stroke_max'} and leg_a == leg_b:
            continue  # one displacement cannot break both
        a, value, bound = _broken(first, leg_a, model)
        b, _, _ = _broken(second, leg_b, model)
        lam, v, f = (np.where(a[i] != 0, a[i], b[i]) for i in range(3))
        smin = min(a[3], b[3])
        got = _violation(model, lam, v, f, smin)
        assert got == lim.LimitViolation(
            first, LEGS[leg_a] if first != 'min_singular_value' else '', value, bound), got


@pytest.mark.parametrize('kind', KINDS[:4])
def test_legs_in_order_a_to_f_within_a_kind(kind):
    """Legs C and E both break the same limit, E by far more: C is reported; then E."""
    model = build_model(PER_LEG)
    (lam, v, f, smin), value_c, bound_c = _broken(kind, 2, model, excess=1.01)
    (lam_e, v_e, f_e, _), value_e, bound_e = _broken(kind, 4, model, excess=5.0)
    lam[4], v[4], f[4] = lam_e[4], v_e[4], f_e[4]
    assert _violation(model, lam, v, f, smin) == lim.LimitViolation(kind, 'C', value_c, bound_c)
    lam[2], v[2], f[2] = 0.0, 0.0, 0.0
    assert _violation(model, lam, v, f, smin) == lim.LimitViolation(kind, 'E', value_e, bound_e)


def test_batch_statuses_of_mixed_samples_equal_the_single_ones():
    """Many hand-made samples in one batch, each breaking a random subset of limits at random
    legs (the batch resolves the priority with whole-array passes, the single path with a
    loop: they must agree sample by sample)."""
    rng = np.random.default_rng(20240505)
    model = build_model(PER_LEG)
    n = 3000
    lam = rng.uniform(-0.09, 0.19, (n, 6))
    v = rng.uniform(-0.49, 0.49, (n, 6))
    f = rng.uniform(-4.9, 4.9, (n, 6))
    smin = rng.uniform(0.31, 0.9, n)
    for arr, lo, hi in ((lam, -0.4, -0.16), (lam, 0.26, 0.5), (v, 0.56, 2.0),
                        (f, 130.0, 500.0)):
        hit = rng.random((n, 6)) < 0.08
        arr[hit] = rng.uniform(lo, hi, hit.sum()) * np.where(
            (arr is v or arr is f) & (rng.random(hit.sum()) < 0.5), -1.0, 1.0)
    smin[rng.random(n) < 0.2] = 0.1
    status = lim.check_limits(model, _result(lam, v, f, smin))
    assert status.code.dtype == np.int8 and status.leg.dtype == np.int8
    assert set(np.unique(status.code)) == set(range(6)), np.bincount(status.code)
    for i in range(n):
        one = lim.check_limits_one(model, _sample(lam[i], v[i], f[i], smin[i]))
        assert status.violation(i) == one, (i, status.violation(i), one)
        assert bool(status.ok[i]) == (one is None)
        if one is None:
            assert status.code[i] == 0 and status.leg[i] == -1
            assert math.isnan(status.value[i]) and math.isnan(status.bound[i])
        else:
            assert lim.LIMIT_NAMES[status.code[i]] == one.limit


# ------------------------------------------------------------------------------------------
# on the library's own results

SETTINGS = {
    'max_force shared': {'limits.max_force': [80.0]},
    'stroke shared': {'limits.stroke_min': [-0.2], 'limits.stroke_max': [0.03]},
    'speed and margin': {'limits.max_speed': [0.1], 'limits.min_singular_value': 0.6},
    'margin only': {'limits.min_singular_value': 0.62},
    'everything per leg': {
        'limits.stroke_min': [-0.25, -0.2, -0.1, -0.05, -0.05, -0.05],
        'limits.stroke_max': [0.1, 0.1, 0.1, 0.04, 0.1, 0.04],
        'limits.max_speed': [0.12, 0.13, 0.07, 0.02, 0.05, 0.03],
        'limits.max_force': [90.0, 95.0, 60.0, 3.0, 3.5, 2.5],
        'limits.min_singular_value': 0.55},
    'some legs unlimited': {
        'limits.stroke_min': [-0.2, 0.0, -0.1, 0.0, -0.05, 0.0],
        'limits.stroke_max': [0.1, 0.0, 0.1, 0.0, 0.1, 0.0],
        'limits.max_speed': [0.0, 0.1, 0.0, 0.02, 0.0, 0.0],
        'limits.max_force': [0.0, 0.0, 60.0, 0.0, 3.0, 0.0]},
    'tangential, per leg': {
        'geometry.lower_first_axis': 'tangential',
        'limits.max_force': [85.0, 85.0, 85.0, 3.5, 3.5, 3.5], 'limits.max_speed': [0.14]},
}


def _scenario_results(model, scenario):
    s = traj.scenario_state(scenario, traj.time_grid(0.01), model.h)
    batch = inverse_dynamics(model, s)
    ones = [inverse_dynamics_one(model, *[getattr(s, f)[i].tolist()
                                          for f in PlatformState.FIELDS])
            for i in range(len(s))]
    return batch, ones


def _row(res, i):
    return SampleResult(*(tuple(getattr(res, n)[i]) if getattr(res, n).ndim == 2
                          else float(getattr(res, n)[i]) for n in SampleResult._fields))


@pytest.mark.parametrize('setting', sorted(SETTINGS))
def test_batch_statuses_equal_single_statuses_along_the_scenarios(setting):
    model = build_model(SETTINGS[setting])
    seen = set()
    for scenario in SCENARIOS:
        batch, ones = _scenario_results(model, scenario)
        status = lim.check_limits(model, batch)
        for i, one in enumerate(ones):
            single = lim.check_limits_one(model, one)
            # the same function of the batch row gives exactly the batch status
            assert lim.check_limits_one(model, _row(batch, i)) == status.violation(i), i
            code = 0 if single is None else lim.LIMIT_NAMES.index(single.limit)
            leg = -1 if single is None or not single.leg else LEGS.index(single.leg)
            assert (int(status.code[i]), int(status.leg[i])) == (code, leg), \
                (setting, scenario, i, status.violation(i), single)
            if single is not None:
                assert math.isclose(status.value[i], single.value, rel_tol=1e-12), (i, single)
                assert math.isclose(status.bound[i], single.bound, rel_tol=1e-12), (i, single)
            seen.add(code)
    # the setting exercises something: at least one violation along the three scenarios
    assert seen - {0}, (setting, seen)


def test_the_settings_cover_every_kind():
    seen = set()
    for overrides in SETTINGS.values():
        model = build_model(overrides)
        for scenario in SCENARIOS:
            s = traj.scenario_state(scenario, traj.time_grid(0.01), model.h)
            seen |= set(np.unique(lim.check_limits(model, inverse_dynamics(model, s)).code))
    assert seen == set(range(6)), seen


def test_real_static_forces_against_force_limits():
    """At home at rest the lower legs push 66.031 N and the upper ones pull 2.5935 N
    (doc/model.md): a 50 N shared limit is broken first by leg A, with the value |f_A|; a
    per-leg limit of 2 N on leg D alone is broken by D, value |f_D|; and a broken force limit
    outranks a broken margin."""
    home = PlatformState.at_rest([[0.0, 0.0, 0.8]], [[0.0, 0.0, 0.0, 1.0]])
    for overrides, leg in (({'limits.max_force': [50.0], 'limits.min_singular_value': 0.9}, 0),
                           ({'limits.max_force': [100.0, 100.0, 100.0, 2.0, 100.0, 100.0]},
                            3)):
        model = build_model(overrides)
        res = inverse_dynamics(model, home)
        got = lim.check_limits(model, res).violation(0)
        bound = float(model.force_limits[leg])
        assert got == lim.LimitViolation('max_force', LEGS[leg], abs(res.force[0, leg]), bound)
        assert abs(got.value - (66.031 if leg == 0 else 2.5935)) < 1e-3
    model = build_model({'limits.min_singular_value': 0.9})
    res = inverse_dynamics(model, home)
    got = lim.check_limits(model, res).violation(0)
    assert got == lim.LimitViolation('min_singular_value', '', res.min_singular_value[0], 0.9)


# ------------------------------------------------------------------------------------------
# defaults and has_limits

def test_defaults_have_no_limits_and_everything_is_ok():
    model = build_model()
    assert not lim.has_limits(model)
    assert np.all(model.stroke_limits[:, 0] == -np.inf)
    assert np.all(model.stroke_limits[:, 1] == np.inf)
    assert np.all(model.speed_limits == np.inf) and np.all(model.force_limits == np.inf)
    assert model.min_singular_value_limit == 0.0
    for scenario in SCENARIOS:
        batch, ones = _scenario_results(model, scenario)
        status = lim.check_limits(model, batch)
        assert status.ok.all() and np.all(status.code == 0) and np.all(status.leg == -1)
        assert np.isnan(status.value).all() and np.isnan(status.bound).all()
        assert all(lim.check_limits_one(model, one) is None for one in ones)
    # even absurd values break nothing when no limit is set
    big = _result(np.full(6, 5.0), np.full(6, 1e3), np.full(6, 1e9), 1e-6)
    assert lim.check_limits(model, big).ok.all()


@pytest.mark.parametrize('overrides', [
    {'limits.stroke_min': [-0.1]},                 # stroke_max stays 0: no upper bound
    {'limits.stroke_max': [0.1]},
    {'limits.stroke_min': [0.0, 0.0, 0.0, 0.0, -0.1, 0.0]},
    {'limits.max_speed': [0.3]},
    {'limits.max_speed': [0.0, 0.0, 0.3, 0.0, 0.0, 0.0]},
    {'limits.max_force': [10.0]},
    {'limits.max_force': [0.0, 0.0, 0.0, 0.0, 0.0, 10.0]},
    {'limits.min_singular_value': 0.1},
], ids=lambda o: ','.join(f'{k}={v}' for k, v in o.items()))
def test_any_one_limit_makes_has_limits_true(overrides):
    assert lim.has_limits(build_model(overrides))


def test_a_zero_stroke_bound_means_no_bound():
    """Each stroke bound is disabled by 0 on its own: setting only stroke_min leaves the
    upper end free (and per leg, a leg with both 0 has no stroke limit)."""
    model = build_model({'limits.stroke_min': [-0.1]})
    assert np.all(model.stroke_limits[:, 0] == -0.1)
    assert np.all(model.stroke_limits[:, 1] == np.inf)
    lam, v, f, smin = _safe()
    lam[:] = 0.6    # far out, but no upper bound is set
    assert _violation(model, lam, v, f, smin) is None
    model = build_model({'limits.stroke_max': [0.1]})
    assert np.all(model.stroke_limits[:, 0] == -np.inf)
    model = build_model({'limits.stroke_min': [-0.1, -0.1, 0.0, -0.1, -0.1, -0.1],
                         'limits.stroke_max': [0.1, 0.1, 0.0, 0.1, 0.1, 0.1]})
    assert tuple(model.stroke_limits[2]) == (-math.inf, math.inf)
    lam, v, f, smin = _safe()
    lam[2] = -0.3   # far beyond the others' bounds: leg C has none
    assert _violation(model, lam, v, f, smin) is None
    lam[1] = -0.3
    assert _violation(model, lam, v, f, smin) == lim.LimitViolation('stroke_min', 'B', -0.3,
                                                                    -0.1)
    # equal nonzero bounds leave no room at all: refused
    with pytest.raises(ParameterError) as err:
        build_model({'limits.stroke_min': [0.05], 'limits.stroke_max': [0.05]})
    assert err.value.field == 'limits.stroke_min' and 'leg A' in str(err.value)


def test_zero_speed_and_force_mean_no_limit_per_leg():
    model = build_model({'limits.max_speed': [0.1, 0.0, 0.1, 0.1, 0.1, 0.1],
                         'limits.max_force': [10.0, 10.0, 10.0, 10.0, 10.0, 0.0]})
    assert model.speed_limits[1] == math.inf and model.force_limits[5] == math.inf
    lam, v, f, smin = _safe()
    v[1] = 50.0
    f[5] = -1e6
    assert _violation(model, lam, v, f, smin) is None


# ------------------------------------------------------------------------------------------
# clamp_forces

def test_clamp_forces_on_a_tuple():
    model = build_model({'limits.max_force': [10.0, 20.0, 30.0, 0.0, 5.0, 5.0]})
    out = lim.clamp_forces(model, (15.0, -25.0, 1.0, -1000.0, -5.0, 4.99))
    assert isinstance(out, tuple) and len(out) == 6
    assert out == (10.0, -20.0, 1.0, -1000.0, -5.0, 4.99)
    assert all(isinstance(x, float) for x in out)
    # default model: unchanged
    forces = (66.0, -1e9, 0.0, 2.5, -2.5, 1e-300)
    assert lim.clamp_forces(build_model(), forces) == forces


def test_clamp_forces_on_an_array():
    model = build_model({'limits.max_force': [10.0, 20.0, 30.0, 0.0, 5.0, 5.0]})
    rng = np.random.default_rng(7)
    f = rng.uniform(-100.0, 100.0, (50, 6))
    before = f.copy()
    out = lim.clamp_forces(model, f)
    assert isinstance(out, np.ndarray) and out.shape == f.shape
    assert np.array_equal(f, before), 'the input must not be modified'
    bound = np.array([10.0, 20.0, 30.0, np.inf, 5.0, 5.0])
    assert np.array_equal(out, np.clip(before, -bound, bound))
    assert np.array_equal(out[:, 3], before[:, 3])
    assert np.all(np.sign(out) == np.sign(before))
    # one sample as a 1-D array
    assert np.array_equal(lim.clamp_forces(model, before[0]), out[0])
    # default model: unchanged
    assert np.array_equal(lim.clamp_forces(build_model(), before), before)


def test_clamped_forces_break_no_force_limit():
    """Clamping then checking again: the force limit is no longer broken (|f| = bound is
    allowed), along a real scenario, on both paths."""
    model = build_model({'limits.max_force': [80.0, 80.0, 80.0, 3.0, 3.0, 3.0]})
    batch, ones = _scenario_results(model, 'general')
    status = lim.check_limits(model, batch)
    assert (status.code == lim.MAX_FORCE).any()
    clamped = DynamicsResult(batch.displacement, batch.velocity,
                             lim.clamp_forces(model, batch.force), batch.power,
                             batch.min_singular_value, batch.condition, batch.lock_torque)
    assert lim.check_limits(model, clamped).ok.all()
    for one in ones:
        fixed = one._replace(force=lim.clamp_forces(model, one.force))
        assert lim.check_limits_one(model, fixed) is None
        assert max(abs(a) for a in fixed.force) <= 80.0


# ------------------------------------------------------------------------------------------
# parameter validation

@pytest.mark.parametrize('name', ARRAY_LIMITS)
@pytest.mark.parametrize('n', [0, 2, 5, 7])
def test_wrong_array_lengths_are_refused_naming_the_parameter(name, n):
    with pytest.raises(ParameterError) as err:
        build_model({name: [0.1] * n})
    assert err.value.field == name, err.value.field
    assert name in str(err.value) and f'got {n}' in str(err.value), str(err.value)


@pytest.mark.parametrize('name', ARRAY_LIMITS)
def test_one_or_six_values_are_accepted(name):
    low = name == 'limits.stroke_min'
    one = build_model({name: [-0.1 if low else 0.1]})
    six = build_model({name: [-0.1 if low else 0.1] * 6})
    for m in (one, six):
        assert lim.has_limits(m)
    assert np.array_equal(one.stroke_limits, six.stroke_limits)
    assert np.array_equal(one.speed_limits, six.speed_limits)
    assert np.array_equal(one.force_limits, six.force_limits)


def test_stroke_min_above_stroke_max_is_refused_naming_the_leg():
    with pytest.raises(ParameterError) as err:
        build_model({'limits.stroke_min': [0.1], 'limits.stroke_max': [0.05]})
    assert err.value.field == 'limits.stroke_min'
    assert 'leg A' in str(err.value) and 'limits.stroke_max' in str(err.value), str(err.value)
    with pytest.raises(ParameterError) as err:
        build_model({'limits.stroke_min': [-0.1, -0.1, -0.1, 0.3, -0.1, -0.1],
                     'limits.stroke_max': [0.2]})
    assert err.value.field == 'limits.stroke_min'
    assert 'leg D' in str(err.value) and '0.3 >= 0.2' in str(err.value), str(err.value)
    with pytest.raises(ParameterError) as err:
        build_model({'limits.stroke_min': [-0.1], 'limits.stroke_max': [0.2, 0.2, 0.2, 0.2,
                                                                        0.2, -0.2]})
    assert 'leg F' in str(err.value), str(err.value)


@pytest.mark.parametrize('name, value', [
    ('limits.max_force', [-1.0]),
    ('limits.max_force', [100.0, 100.0, -0.5, 100.0, 100.0, 100.0]),
    ('limits.max_speed', [-0.1]),
    ('limits.min_singular_value', -0.01),
    ('limits.max_force', [math.inf]),
    ('limits.max_speed', [math.nan]),
    ('limits.stroke_max', [math.inf]),
    ('limits.min_singular_value', math.nan),
    ('limits.max_force', ['100']),
    ('limits.max_force', [True]),
])
def test_bad_limit_values_are_refused_naming_the_parameter(name, value):
    with pytest.raises(ParameterError) as err:
        build_model({name: value})
    assert str(err.value).startswith(name), str(err.value)


def test_an_int_for_a_limit_is_the_equal_double():
    m = build_model({'limits.max_force': [100]})
    assert m.parameters['limits.max_force'] == (100.0,)
    assert all(type(x) is float for x in m.parameters['limits.max_force'])
    assert np.array_equal(m.force_limits, np.full(6, 100.0))
    assert m.force_limits.dtype == np.float64
    m6 = build_model({'limits.max_force': [100, 100, 100, 4, 4, 4],
                      'limits.min_singular_value': 0})
    assert tuple(m6.force_limits) == (100.0,) * 3 + (4.0,) * 3
    assert type(m6.min_singular_value_limit) is float and not lim.has_limits(
        build_model({'limits.min_singular_value': 0}))
    name, value = params.parse_override('limits.max_force:=[100]')
    assert build_model({name: value}).parameters['limits.max_force'] == (100.0,)
    assert build_model({'limits.max_force': [np.int64(100)]}).force_limits[0] == 100.0


def test_a_scalar_for_an_array_limit_is_refused_like_any_array_parameter():
    """The array limits are double arrays (one or six values); a bare number is not an array,
    as for ``gravity`` (test_library_errors). The message names the parameter."""
    with pytest.raises(ParameterError) as err:
        build_model({'limits.max_force': 100})
    assert str(err.value).startswith('limits.max_force') and 'array' in str(err.value)


def test_the_limits_are_read_only_arrays():
    m = build_model(PER_LEG)
    for arr in (m.stroke_limits, m.speed_limits, m.force_limits):
        with pytest.raises(ValueError):
            arr[0] = 0.0


# ------------------------------------------------------------------------------------------
# LimitViolation.describe

@pytest.mark.parametrize('kind', KINDS)
def test_describe_names_the_limit_leg_value_and_bound(kind):
    model = build_model(PER_LEG)
    leg = 4
    sample, value, bound = _broken(kind, leg, model, excess=1.37)
    v = _violation(model, *sample)
    text = v.describe()
    assert f'limits.{kind}' in text, text
    if kind == 'min_singular_value':
        assert 'leg' not in text, text
    else:
        assert f'leg {LEGS[leg]}' in text, text
    assert f'{value:.6g}' in text and f'{bound:.6g}' in text, text
    unit = {'stroke_min': ' m', 'stroke_max': ' m', 'max_speed': ' m/s', 'max_force': ' N',
            'min_singular_value': ''}[kind]
    if unit:
        assert f'{value:.6g}{unit}' in text and f'{bound:.6g}{unit}' in text, text
    # the direction of the comparison
    assert ('<' in text) == (kind in ('stroke_min', 'min_singular_value')), text


def test_describe_example_from_the_docstring():
    v = lim.LimitViolation('max_force', 'A', 120.0, 100.0)
    assert v.describe() == 'limits.max_force exceeded by leg A: |f| = 120 N > 100 N'
