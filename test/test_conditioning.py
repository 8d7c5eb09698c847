"""Conditioning outputs: ``min_singular_value`` and ``condition`` of both inverse-dynamics
paths against ``np.linalg.svd`` of the normalised twist Jacobian, and the singular-pose refusal.

Reference: ``kinematics.normalized_singular_values(model, kinematics.jacobian_twist(...))``,
i.e. LAPACK's SVD of the 6 x 6 twist Jacobian with its angular columns divided by r (the
twist Jacobian itself is checked against differences in test_physics_kinematics). The library
gets the same numbers differently: the extreme eigenvalues of the two 3 x 3 Gram matrices
J J^T of the normalised blocks, in closed form, with a deflation step where two eigenvalues
(nearly) coincide. So the tests go where such a method breaks: poses of exact C3 symmetry,
where singular values repeat (the lower block's two horizontal ones always do on the axis;
the upper block's do for a pure yaw; the largest is double for a shallow geometry; a block can
be triple), poses a hair away from symmetry, and poses near a singularity.

Tolerances. Away from singularities (condition < 30) both paths must agree with the SVD, and
with each other, to 1e-12 relative plus the 8 eps kappa^2 explained next (< 1.6e-12 there;
the random poses reach kappa ~ 15, 4e-13). Near a singularity, any method that forms J J^T
perturbs its small eigenvalue by ~eps sigma_max^2, i.e. sigma_min by a relative
~eps kappa^2 / 2 (kappa = condition); the tolerance there is 1e-12 + 8 eps kappa^2 (about
1e-3 at kappa = 1.2e6, just above the refusal threshold, where the measured error is ~3e-5;
a backward-stable SVD would do ~eps kappa). Poses whose smallest singular value is below
MIN_SINGULAR_VALUE = 1e-6 are refused with SingularConfigurationError; the refusal is tested
1 % on either side of the threshold, far outside that uncertainty.
"""

import math

import numpy as np
import pytest

from helpers import assert_close
from hybrid_robot_dynamics import (PlatformState, SingularConfigurationError, build_model,
                                   inverse_dynamics, inverse_dynamics_one)
from hybrid_robot_dynamics import kinematics as kin
from hybrid_robot_dynamics import limits as lim
from hybrid_robot_dynamics.dynamics import MIN_SINGULAR_VALUE

EPS = np.finfo(float).eps
RTOL = 1e-12
RNG_SEED = 20240507
CASES = {
    'paper': {},
    'geometry': {'geometry.module_height': 0.85, 'geometry.joint_offset_angle': 0.6,
                 'geometry.base_radius': 0.55, 'geometry.platform_radius': 0.22,
                 'geometry.cylinder_length': 1.1, 'geometry.piston_length': 0.55},
    'tangential': {'geometry.lower_first_axis': 'tangential'},
}
# a shallow robot: the legs lean so far that the lower block's largest singular value is the
# double (horizontal) one and the overall largest is repeated
SHALLOW = {'geometry.module_height': 0.3, 'geometry.piston_length': 0.3,
           'geometry.cylinder_length': 0.5}


def yaw_quaternion(theta):
    return np.array([0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2)])


def svd_reference(model, G, q):
    """Singular values (N, 6), descending, of the normalised twist Jacobian, by LAPACK."""
    G = np.atleast_2d(np.asarray(G, dtype=float))
    Q = kin.quaternion_to_matrix(np.atleast_2d(np.asarray(q, dtype=float)))
    return kin.normalized_singular_values(model, kin.jacobian_twist(model, G, Q))


def block_singular_values(model, G, q):
    """(lower block, upper block) singular values, descending, one pose."""
    J = kin.jacobian_twist(model, np.atleast_2d(G), kin.quaternion_to_matrix(
        np.atleast_2d(q)))[0]
    return (np.linalg.svd(J[:3, :3], compute_uv=False),
            np.linalg.svd(J[3:, 3:] / model.r, compute_uv=False))


def both_paths(model, G, q, Gd=None, w=None):
    """(batch result, list of single results) for poses (N, 3), (N, 4), with optional
    velocities (which must not matter)."""
    G = np.atleast_2d(np.asarray(G, dtype=float))
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = len(G)
    z = np.zeros((n, 3))
    Gd = z if Gd is None else Gd
    w = z if w is None else w
    state = PlatformState(G, Gd, z, q, w, z)
    batch = inverse_dynamics(model, state)
    ones = [inverse_dynamics_one(model, G[i].tolist(), Gd[i].tolist(), [0.0] * 3,
                                 q[i].tolist(), w[i].tolist(), [0.0] * 3) for i in range(n)]
    return batch, ones


def gram_rtol(kappa):
    return RTOL + 8 * EPS * np.asarray(kappa) ** 2


def assert_conditioning(model, G, q, what, Gd=None, w=None, near_singular=False):
    s = svd_reference(model, G, q)
    smin, cond = s[:, -1], s[:, 0] / s[:, -1]
    if not near_singular:
        assert cond.max() < 30, f'{what}: precondition, condition {cond.max()}'
    tol = gram_rtol(cond)   # 1e-12 to 2.6e-12 for condition < 30
    batch, ones = both_paths(model, G, q, Gd, w)
    one_smin = np.array([o.min_singular_value for o in ones])
    one_cond = np.array([o.condition for o in ones])
    assert_close(batch.min_singular_value, smin, rtol=tol, what=f'{what}: batch sigma_min')
    assert_close(batch.condition, cond, rtol=tol, what=f'{what}: batch condition')
    assert_close(one_smin, smin, rtol=tol, what=f'{what}: single sigma_min')
    assert_close(one_cond, cond, rtol=tol, what=f'{what}: single condition')
    assert_close(one_smin, batch.min_singular_value, rtol=tol,
                 what=f'{what}: single vs batch sigma_min')
    assert_close(one_cond, batch.condition, rtol=tol,
                 what=f'{what}: single vs batch condition')
    return s, batch, ones


# ------------------------------------------------------------------------------------------
# random poses

def _random_poses(rng, n, h):
    G = np.column_stack([rng.uniform(-0.05, 0.05, (n, 2)), rng.uniform(h - 0.2, h + 0.15, n)])
    alpha = rng.uniform(-0.4, 0.4, (n, 3))
    return G, kin.euler_to_quaternion(alpha)


@pytest.mark.parametrize('case', sorted(CASES))
def test_random_poses_match_the_svd(case):
    model = build_model(CASES[case])
    rng = np.random.default_rng(RNG_SEED)
    G, q = _random_poses(rng, 300, model.h)
    Gd = rng.uniform(-0.5, 0.5, G.shape)
    w = rng.uniform(-1.0, 1.0, G.shape)
    s, batch, _ = assert_conditioning(model, G, q, f'random poses ({case})', Gd, w)
    # the velocities change nothing (conditioning is a property of the pose)
    rest, _ = both_paths(model, G, q)
    assert np.array_equal(rest.min_singular_value, batch.min_singular_value)
    assert np.array_equal(rest.condition, batch.condition)
    # the test reaches both blocks: each is the smaller one at some poses
    lower_min = np.array([block_singular_values(model, G[i], q[i])[0][-1] for i in range(50)])
    upper_min = np.array([block_singular_values(model, G[i], q[i])[1][-1] for i in range(50)])
    assert (lower_min < upper_min).any() and (upper_min < lower_min).any()


def test_random_poses_in_many_chunks():
    """A batch longer than one chunk of the kernel (BATCH_CHUNK samples)."""
    from hybrid_robot_dynamics.dynamics import BATCH_CHUNK
    model = build_model()
    rng = np.random.default_rng(RNG_SEED + 1)
    G, q = _random_poses(rng, 2 * BATCH_CHUNK + 17, model.h)
    s = svd_reference(model, G, q)
    batch = inverse_dynamics(model, PlatformState.at_rest(G, q))
    assert_close(batch.min_singular_value, s[:, -1], rtol=RTOL, what='sigma_min, chunks')
    assert_close(batch.condition, s[:, 0] / s[:, -1], rtol=RTOL, what='condition, chunks')


# ------------------------------------------------------------------------------------------
# symmetric poses: repeated singular values

def test_home_lower_block_has_a_double_singular_value():
    model = build_model()
    G, q = np.array([0.0, 0.0, model.h]), yaw_quaternion(0.0)
    low, up = block_singular_values(model, G, q)
    assert math.isclose(low[1], low[2], rel_tol=1e-14), low     # precondition
    assert math.isclose(up[0], up[1], rel_tol=1e-14), up
    s, batch, ones = assert_conditioning(model, G, q, 'home')
    # home: sigma_min is the upper block's single value, the largest the lower's single one
    assert math.isclose(batch.min_singular_value[0], up[2], rel_tol=RTOL)
    assert math.isclose(batch.condition[0], low[0] / up[2], rel_tol=RTOL)


SYMMETRIC = [(z, th) for z in (0.62, 0.7, 0.8, 0.9, 0.95) for th in (0.0, 0.1, -0.3, 0.35)]


def test_on_axis_yaw_poses_match_the_svd():
    """G on the axis and a pure yaw of the upper platform: exact C3 symmetry, both blocks have
    a double singular value; at some of these poses the double one is the overall smallest."""
    model = build_model()
    G = np.array([[0.0, 0.0, z] for z, _ in SYMMETRIC])
    q = np.array([yaw_quaternion(th) for _, th in SYMMETRIC])
    s, _, _ = assert_conditioning(model, G, q, 'on-axis yaw poses')
    double_min = np.isclose(s[:, -1], s[:, -2], rtol=1e-13, atol=0)
    assert double_min.any() and not double_min.all(), s   # both situations are covered


def test_shallow_robot_double_largest_and_smallest():
    model = build_model(SHALLOW)
    G = np.array([[0.0, 0.0, z] for z in (0.25, 0.3, 0.35)])
    q = np.array([yaw_quaternion(0.0)] * 3)
    s, _, _ = assert_conditioning(model, G, q, 'shallow robot')
    assert np.isclose(s[1, 0], s[1, 1], rtol=1e-13), s[1]     # double largest at home
    assert np.isclose(s[:, -1], s[:, -2], rtol=1e-13).all(), s


def _triple_upper_yaw(model):
    """Yaw of the upper platform at which the upper block's single (axial) singular value
    crosses its double (transverse) one: with C3 symmetry the block's M^T M is
    diag(c, c, d), c = sum |a_h|^2 / 2, d = sum a_z^2 over its rows a; at c = d it is a multiple
    of the identity (a triple value)."""
    def gap(th):
        J = kin.jacobian_twist(model, np.array([[0.0, 0.0, model.h]]),
                               kin.quaternion_to_matrix(yaw_quaternion(th)[None]))[0]
        A = J[3:, 3:] / model.r
        return float((A[:, 2] ** 2).sum() - 0.5 * (A[:, :2] ** 2).sum())
    lo, hi = 0.6, 0.8
    assert gap(lo) < 0 < gap(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(mid) < 0 else (lo, mid)
    return 0.5 * (lo + hi)


def test_triple_and_nearly_triple_blocks():
    """Both blocks (nearly) triple: the lower one on the axis at the height where its legs make
    the angle arctan(sqrt 2) with the vertical (sum u u^T = I), the upper one at the yaw where
    its axial and transverse values cross. Then all six singular values are within a few
    per cent of each other, which is where a closed-form eigen solver is least accurate."""
    model = build_model({'geometry.piston_length': 0.5})   # the low pose needs a long stroke
    S1x, S4 = model.base_offsets[0], model.platform_offsets[0]
    horiz = math.hypot(S4[0] - S1x[0], S4[1] - S1x[1])
    z3 = horiz / math.sqrt(2.0)
    th3 = _triple_upper_yaw(model)
    poses = [(z3, th3), (z3, th3 + 1e-9), (z3 * (1 + 1e-9), th3), (z3, th3 + 1e-5),
             (z3 * (1 + 1e-4), th3 - 1e-4), (z3, 0.0), (0.8, th3)]
    G = np.array([[0.0, 0.0, z] for z, _ in poses])
    q = np.array([yaw_quaternion(th) for _, th in poses])
    low, up = block_singular_values(model, G[0], q[0])
    assert np.ptp(low) < 1e-12 and np.ptp(up) < 1e-12, (low, up)   # precondition
    assert_conditioning(model, G, q, 'triple blocks')


@pytest.mark.parametrize('offset', [1e-12, 1e-9, 1e-7, 1e-5, 1e-3])
def test_a_hair_away_from_symmetry(offset):
    """Nearly repeated singular values (split by ~offset): the closed form's acos argument is
    within ~offset^2 of +-1 here."""
    model = build_model()
    G, q = [], []
    for z, th in SYMMETRIC:
        G.append([offset, -0.5 * offset, z])
        qq = yaw_quaternion(th) + np.array([offset, -offset, 0.0, 0.0])
        q.append(qq / np.linalg.norm(qq))
    assert_conditioning(model, np.array(G), np.array(q), f'offset {offset:g}')


# ------------------------------------------------------------------------------------------
# near a singularity

def upper_singular_yaw(model):
    """At the yaw alpha3 = -nu every upper leg's platform joint lies above its base joint's
    azimuth: the legs' lines meet the vertical through H, so a further yaw changes no upper leg
    length to first order and the upper block is singular."""
    return -model.nu


def test_the_constructed_upper_singularity_is_one():
    model = build_model()
    G, q = np.array([0.0, 0.0, model.h]), yaw_quaternion(upper_singular_yaw(model))
    _, up = block_singular_values(model, G, q)
    assert up[-1] < 1e-15 and up[1] > 0.5, up
    # and it is inside the workspace: only the singularity stops it
    lam = kin.displacements(model, G[None], kin.quaternion_to_matrix(q[None]))[0]
    assert (lam > model.stroke_min).all() and (lam < model.stroke_max).all()
    for call in (lambda: inverse_dynamics(model, PlatformState.at_rest(G[None], q[None])),
                 lambda: inverse_dynamics_one(model, G.tolist(), [0.0] * 3, [0.0] * 3,
                                              q.tolist(), [0.0] * 3, [0.0] * 3)):
        with pytest.raises(SingularConfigurationError) as err:
            call()
        assert (err.value.field, err.value.leg, err.value.sample) == ('quaternion', 'DEF', 0)


def _upper_pose_with_sigma(model, sigma):
    """Yaw -nu + delta with sigma_min (by SVD) = sigma, delta found by secant steps (sigma is
    proportional to delta near the singularity)."""
    G = np.array([0.0, 0.0, model.h])
    th0 = upper_singular_yaw(model)
    delta = 1e-3
    for _ in range(6):
        s = svd_reference(model, G, yaw_quaternion(th0 + delta))[0, -1]
        delta *= sigma / s
    q = yaw_quaternion(th0 + delta)
    assert math.isclose(svd_reference(model, G, q)[0, -1], sigma, rel_tol=1e-6)
    return G, q


def _lower_pose_with_sigma(model, sigma):
    """G on the axis low enough that the lower legs are almost horizontal (their axes almost
    coplanar): sigma_min ~ z."""
    z = 1e-3
    for _ in range(6):
        s = svd_reference(model, [0.0, 0.0, z], yaw_quaternion(0.0))[0, -1]
        z *= sigma / s
    G = np.array([0.0, 0.0, z])
    assert math.isclose(svd_reference(model, G, yaw_quaternion(0.0))[0, -1], sigma,
                        rel_tol=1e-6)
    return G, yaw_quaternion(0.0)


LOW_STROKE = {'geometry.piston_length': 0.1}   # l1 = 0.81 m: the lower legs can lie down
MARGINS = [1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 3e-6, 1.05 * MIN_SINGULAR_VALUE]


@pytest.mark.parametrize('module', ['upper', 'lower'])
def test_small_margins_are_reported_correctly(module):
    model = build_model(LOW_STROKE if module == 'lower' else {})
    make = _upper_pose_with_sigma if module == 'upper' else _lower_pose_with_sigma
    poses = [make(model, sigma) for sigma in MARGINS]
    G = np.array([p[0] for p in poses])
    q = np.array([p[1] for p in poses])
    low, up = zip(*(block_singular_values(model, G[i], q[i]) for i in range(len(G))))
    small = np.array([b[-1] for b in (up if module == 'upper' else low)])
    assert_close(small, MARGINS, rtol=1e-6, what='precondition: the intended block is small')
    s, batch, ones = assert_conditioning(model, G, q, f'{module} near-singular',
                                         near_singular=True)
    # the margins well above the threshold are accurate to far better than the worst case
    good = np.array(MARGINS) >= 1e-3
    assert_close(batch.min_singular_value[good], s[good, -1], rtol=1e-9,
                 what='sigma_min >= 1e-3')
    # a margin limit flags them with the reported value and the bound
    lm = build_model({**(LOW_STROKE if module == 'lower' else {}),
                      'limits.min_singular_value': 2e-3})
    status = lim.check_limits(lm, inverse_dynamics(lm, PlatformState.at_rest(G, q)))
    for i, sigma in enumerate(MARGINS):
        if sigma < 2e-3:
            assert status.violation(i) == lim.LimitViolation(
                'min_singular_value', '', batch.min_singular_value[i], 2e-3), i
            assert lim.check_limits_one(lm, ones[i]) == lim.LimitViolation(
                'min_singular_value', '', ones[i].min_singular_value, 2e-3)
        else:
            assert status.violation(i) is None


@pytest.mark.parametrize('module', ['upper', 'lower'])
def test_poses_below_the_threshold_are_refused(module):
    model = build_model(LOW_STROKE if module == 'lower' else {})
    make = _upper_pose_with_sigma if module == 'upper' else _lower_pose_with_sigma
    field, legs = ('quaternion', 'DEF') if module == 'upper' else ('position', 'ABC')
    above = make(model, 1.01 * MIN_SINGULAR_VALUE)
    below = make(model, 0.99 * MIN_SINGULAR_VALUE)
    far_below = make(model, 1e-9)
    ok_G = np.array([[0.01, 0.0, model.h], [0.0, -0.02, model.h - 0.05]])
    ok_q = np.array([yaw_quaternion(0.1), yaw_quaternion(-0.2)])
    # just above: accepted by both paths
    b, ones = both_paths(model, above[0], above[1])
    assert b.min_singular_value[0] >= MIN_SINGULAR_VALUE
    assert ones[0].min_singular_value >= MIN_SINGULAR_VALUE
    for G, q in (below, far_below):
        # single path
        with pytest.raises(SingularConfigurationError) as err:
            inverse_dynamics_one(model, G.tolist(), [0.0] * 3, [0.0] * 3, q.tolist(),
                                 [0.0] * 3, [0.0] * 3)
        assert (err.value.field, err.value.leg, err.value.sample) == (field, legs, 0)
        assert err.value.value < MIN_SINGULAR_VALUE
        # batch path, the bad pose third among good ones: its index is reported
        Gs = np.vstack([ok_G, G, above[0], ok_G[:1]])
        qs = np.vstack([ok_q, q, above[1], ok_q[:1]])
        with pytest.raises(SingularConfigurationError) as err:
            inverse_dynamics(model, PlatformState.at_rest(Gs, qs))
        assert (err.value.field, err.value.leg, err.value.sample) == (field, legs, 2)
        text = str(err.value)
        assert 'sample 2' in text and ', '.join(legs) in text and '1e-06' in text, text
        # the reported value is the smallest singular value, to the method's accuracy
        s = svd_reference(model, G, q)[0]
        assert abs(err.value.value - s[-1]) <= gram_rtol(s[0] / s[-1]) * s[-1] + 1e-15, \
            (err.value.value, s[-1])
    # without the bad pose the same batch goes through
    Gs = np.vstack([ok_G, above[0], ok_G[:1]])
    qs = np.vstack([ok_q, above[1], ok_q[:1]])
    assert inverse_dynamics(model, PlatformState.at_rest(Gs, qs)).min_singular_value.min() \
        >= MIN_SINGULAR_VALUE
