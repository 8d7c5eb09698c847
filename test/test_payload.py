"""A general payload on the upper platform: its mass centre off H and its full tensor.

The dynamics with a payload are checked elsewhere by identities that do not reuse the
library's formulas (the ``payload`` case of reference_model.CASES: the reference model's
virtual power, the energy balance, the Newton-Euler statics and the 7-coordinate lock
balance). Here:

* the sign convention of the products of inertia and of the mass centre: a payload given to
  the reference model as separate point masses (each its own body) must give the forces of
  the library's one combined body whose parameters follow the documented convention (a point
  mass m at (x, y, z) adds m (y^2 + z^2) to Jxx and -m x y to Jxy);
* a hand balance: with massless legs the upper legs hold exactly the moment of the
  platform's weight about H, m c_b x (-g), and the lower legs the whole weight;
* physical consistency as a whole: every rigid body (random clouds of point masses, also flat
  ones on the triangle-inequality boundary) is accepted, and a tensor a little beyond what a
  body can have is refused naming the parameter and quoting all four.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import reference_model as rm
from helpers import assert_close
from hybrid_robot_dynamics import (ParameterError, PlatformState, build_model,
                                   inverse_dynamics)

SEEDED = settings(max_examples=60, derandomize=True, deadline=None, database=None,
                  suppress_health_check=[HealthCheck.too_slow])
POINTS = ((1.2, (0.15, -0.05, 0.08)), (0.4, (-0.1, 0.12, 0.02)), (0.6, (0.02, 0.03, -0.04)))
POSES = [[0.03, -0.02, 0.70, 0.20, -0.10, 0.30], [-0.05, 0.04, 0.90, -0.35, 0.25, -0.15]]


def _combined(base_mass, base_diag, points):
    """The package parameters of a centred platform plus point masses, by the convention."""
    m = base_mass + sum(pm for pm, _ in points)
    first = sum(pm * np.asarray(at) for pm, at in points)
    J = np.diag(base_diag).astype(float)
    for pm, at in points:
        x, y, z = at
        J += pm * np.array([[y * y + z * z, -x * y, -x * z], [-x * y, x * x + z * z, -y * z],
                            [-x * z, -y * z, x * x + y * y]])
    return {'inertia.upper_platform_mass': m,
            'inertia.upper_platform_com': (first / m).tolist(),
            'inertia.upper_platform_diagonal': [J[0, 0], J[1, 1], J[2, 2]],
            'inertia.upper_platform_products': [J[0, 1], J[0, 2], J[1, 2]]}


@pytest.mark.parametrize('scenario', ['general', 'x_roll'])
def test_point_masses_as_separate_bodies_give_the_combined_body_forces(scenario):
    robot = rm.RefRobot(payload_points=POINTS)
    model = build_model(_combined(5.0, (0.6, 0.6, 1.2), POINTS))
    times = np.array([0.3, 1.4, 2.6])
    from hybrid_robot_dynamics import trajectories as traj
    lib = inverse_dynamics(model, traj.scenario_state(scenario, times, model.h))
    x_of_t = rm.scenario_trajectory(scenario, robot.h)
    ref = [rm.inverse_dynamics(robot, x_of_t, t) for t in times]
    f = np.array([r.force for r in ref])
    peak = np.abs(f).max()
    assert_close(lib.force, f, atol=1e-8 * peak, what=f'f, point masses vs combined ({scenario})')
    assert_close(lib.lock_torque, [r.lock_moment for r in ref], atol=1e-8 * peak,
                 what='tau_lock, point masses vs combined')
    # the payload matters: without it the forces differ by far more than the tolerance
    bare = inverse_dynamics(build_model(), traj.scenario_state(scenario, times, model.h))
    assert np.abs(bare.force - f).max() > 1e5 * 1e-8 * peak


MASSLESS = {'inertia.cylinder_mass': 0.0, 'inertia.piston_mass': 0.0,
            'inertia.cylinder_diagonal': [0.0, 0.0, 0.0],
            'inertia.piston_diagonal': [0.0, 0.0, 0.0]}


@pytest.mark.parametrize('gravity', [[0.0, 0.0, -9.81], [1.5, -2.0, -9.0]])
@pytest.mark.parametrize('pose', POSES)
def test_massless_legs_hold_the_weight_moment_about_h(pose, gravity):
    over = {**MASSLESS, **rm.PAYLOAD, 'gravity': gravity}
    model = build_model(over)
    x = np.asarray(pose)
    Q = rm.orientation(x[3:])
    state = PlatformState.at_rest(x[None, :3], rm.matrix_to_quat(Q)[None])
    f = inverse_dynamics(model, state).force[0]
    S1, S4 = rm.joint_points(rm.RefRobot(), x)
    u = (S4 - S1) / np.linalg.norm(S4 - S1, axis=1)[:, None]
    H = x[:3] + np.array([0.0, 0.0, 0.8])
    g = np.array(gravity)
    m = rm.PAYLOAD['inertia.upper_platform_mass']
    c_b = Q @ np.array(rm.PAYLOAD['inertia.upper_platform_com'])
    moment = sum(f[k] * np.cross(S4[k] - H, u[k]) for k in range(3, 6))
    assert_close(moment, np.cross(c_b, -m * g), rtol=1e-12, atol=1e-12,
                 what='sum f_j (q_j x u_j) vs m c_b x (-g)')
    total = (5.0 + m) * -g
    assert_close((f[:3, None] * u[:3]).sum(axis=0), total, rtol=1e-12, atol=1e-11,
                 what='sum f_i u_i vs the whole weight')


# ------------------------------------------------------------------------------------------
# physical consistency

@st.composite
def clouds(draw):
    """A rigid body as 1..6 point masses within 0.3 m of H; ``flat``: all in one plane through
    the mass centre (the triangle inequality holds with equality)."""
    n = draw(st.integers(1, 6))
    masses = np.array(draw(st.lists(st.floats(0.05, 3.0), min_size=n, max_size=n)))
    pts = np.array(draw(st.lists(st.tuples(*[st.floats(-0.3, 0.3)] * 3), min_size=n,
                                 max_size=n)))
    if draw(st.booleans()):
        normal = rm.unit(np.array(draw(st.tuples(*[st.floats(-1, 1)] * 3))) + [0, 0, 1e-3])
        c = masses @ pts / masses.sum()
        pts = pts - np.outer((pts - c) @ normal, normal)
    return masses, pts


def _body_parameters(masses, pts):
    m = float(masses.sum())
    J = sum(mk * ((p @ p) * np.eye(3) - np.outer(p, p)) for mk, p in zip(masses, pts))
    return {'inertia.upper_platform_mass': m,
            'inertia.upper_platform_com': (masses @ pts / m).tolist(),
            'inertia.upper_platform_diagonal': [float(J[i, i]) for i in range(3)],
            'inertia.upper_platform_products': [float(J[0, 1]), float(J[0, 2]),
                                                float(J[1, 2])]}


@SEEDED
@given(clouds())
def test_every_rigid_body_is_accepted_and_one_a_little_beyond_is_refused(cloud):
    over = _body_parameters(*cloud)
    model = build_model(over)
    assert_close(model.upper_platform_tensor[0, 1], over['inertia.upper_platform_products'][0],
                 rtol=0.0, what='upper_platform_tensor Jxy')
    # about the mass centre: remove a little more than the smallest principal moment
    m, c = over['inertia.upper_platform_mass'], np.array(over['inertia.upper_platform_com'])
    J_H = model.upper_platform_tensor
    J_c = J_H - m * ((c @ c) * np.eye(3) - np.outer(c, c))
    w, V = np.linalg.eigh(J_c)
    size = max(np.abs(J_H).max(), m * (c @ c))
    if size == 0.0:  # a point mass at H: nothing to take away
        return
    J_bad = J_H - (w[0] + 1e-9 * size) * np.outer(V[:, 0], V[:, 0])
    bad = {**over, 'inertia.upper_platform_diagonal': np.diag(J_bad).tolist(),
           'inertia.upper_platform_products': [J_bad[0, 1], J_bad[0, 2], J_bad[1, 2]]}
    with pytest.raises(ParameterError) as err:
        build_model(bad)
    e = err.value
    if e.field.startswith('inertia.upper_platform_diagonal['):
        return  # a negative diagonal entry: refused by its declared range already
    expected = ('inertia.upper_platform_com' if c.any() else 'inertia.upper_platform_products'
                if any(bad['inertia.upper_platform_products']) else
                'inertia.upper_platform_diagonal')
    assert e.field == expected, str(e)
    for name in ('inertia.upper_platform_diagonal', 'inertia.upper_platform_products',
                 'inertia.upper_platform_com', 'inertia.upper_platform_mass'):
        assert name in str(e), str(e)


REFUSED = [
    ({'inertia.upper_platform_products': [0.7, 0.0, 0.0]}, 'inertia.upper_platform_products',
     'negative'),
    ({'inertia.upper_platform_com': [0.0, 0.0, 0.5]}, 'inertia.upper_platform_com', 'negative'),
    ({'inertia.upper_platform_diagonal': [1.0, 1.0, 1.0],
      'inertia.upper_platform_products': [0.9, 0.9, 0.9]}, 'inertia.upper_platform_products',
     'triangle'),
]


@pytest.mark.parametrize('over, field, why', REFUSED)
def test_a_tensor_no_body_has_is_refused(over, field, why):
    with pytest.raises(ParameterError) as err:
        build_model(over)
    e = err.value
    assert e.field == field and list(e.value) == over[field], str(e)
    assert why in str(e) and repr(over[field]) in str(e), str(e)


def test_the_defaults_are_the_centred_paper_platform():
    model = build_model()
    assert model.platform_com == (0.0, 0.0, 0.0)
    assert model.platform_products == (0.0, 0.0, 0.0)
    assert_close(model.upper_platform_tensor, np.diag([0.6, 0.6, 1.2]), what='Jp about H')
    assert math.isclose(model.mp_upper, 5.0)


def test_both_paths_agree_with_a_payload():
    """The one-sample path (Python floats) and the batch (numpy rows) run the same payload
    terms: equal to round-off."""
    from hybrid_robot_dynamics import inverse_dynamics_one, trajectories as traj
    model = build_model(rm.CASES['payload'])
    state = traj.scenario_state('general', np.linspace(0.0, 3.0, 7), model.h)
    batch = inverse_dynamics(model, state)
    for i in range(7):
        one = inverse_dynamics_one(model, *(getattr(state, f)[i].tolist()
                                             for f in state.FIELDS))
        assert_close(one.force, batch.force[i], atol=1e-12 * np.abs(batch.force).max(),
                     what=f'f, sample {i}: single vs batch')
        assert_close(one.lock_torque, batch.lock_torque[i],
                     atol=1e-12 * np.abs(batch.force).max(), what=f'tau_lock, sample {i}')
