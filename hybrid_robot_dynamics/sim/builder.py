"""The robot as a MuJoCo model: a :class:`RobotModel` plus the ``sim.*`` parameters in, a
``mujoco.MjModel`` out.

Structure (every body's frame, joint and inertia below is in the base frame at the home pose,
where every joint coordinate is 0; frames and signs are the library's, see
:mod:`hybrid_robot_dynamics.kinematics`):

* **Each leg is a tree branch** from its base joint S1 (on the base for A, B, C; on the lower
  platform for D, E, F): a *cross* body with the U joint's first hinge (axis k: z, or the
  tangential axis of ``geometry.lower_first_axis``), carrying the cross's point mass m1 and
  J1 in the cross frame [n x k, n, k]; a *cylinder* body with the second hinge (about n) and
  J2 in the cylinder frame [u, n, u x n]; a *piston* body on a slide joint along u, whose
  coordinate is the actuator displacement lambda (0 at home, > 0 longer), J3 in the piston
  frame [n, u x n, u]. Its origin is S4. A motor with gear 1 drives each slide: a positive
  force pushes the leg longer, as the library's f does. The slide has the cylinder's end
  stops: a joint limit at [-l1, l2 - l1] (the piston's inner end at the cylinder's base, or
  at its open end), as stiff as the closures (``sim.constraint_time_constant_s``,
  :data:`EQ_SOLIMP`). Out of reach, a limit adds no constraint row: a motion inside the
  stroke is integrated exactly as without it. With ``inertia.reference: joint`` the
  given tensors (about S1 and S3) are moved to the mass centres first.
* **The platforms.** The lower platform (centre G) has three slide joints with
  ``sim.translation_lock`` (it only translates, the paper's ideal guide) or a free joint
  without. The upper platform hangs from it on a ball joint at H; the payload
  (``sim.payload_*``, centred at H) is added to its inertia.
* **The loops close at S4** with ``connect`` (spherical) equality constraints between a site
  on the piston and a site on the platform. With the lock, the lower legs' platform-side U
  joints can be connects too (the lock fixes the platform's orientation; only the split of
  indeterminate reaction couples changes). Without the lock, each lower piston carries its
  true platform-side U joint (a hinge about n, then one about the platform's copy of the
  first axis: its vertical, or the tangential axis) ending
  in a link body of :data:`LINK_MASS` kg of the platform's mass, welded to the platform. A
  weld's softness scales with the bodies' inverse weights, so the link must not be light;
  the platform's own mass and inertia are reduced to keep the totals.
* Equalities are made stiff: solref (``sim.constraint_time_constant_s``, critical damping),
  :data:`EQ_SOLIMP`; MuJoCo's ``refsafe`` (which would raise any time constant below two
  steps to two steps) is off, so the constant given is the one used, and
  :func:`sim_settings` refuses one an integrator does not survive
  (:data:`MIN_TIME_CONSTANT_STEPS`). Contacts (and constraint islands) are disabled, the
  Jacobian is dense, the Newton solver runs to 1e-14, and the integrator and step come from
  ``sim.integrator`` and ``sim.timestep``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from .. import params as _params
from ..errors import ParameterError
from ..kinematics import joint_positions
from ..model import LEG_NAMES, RobotModel

EQ_DAMPING_RATIO = 1.0
"""Damping ratio of every loop-closure equality's solref (critical); its time constant is
``sim.constraint_time_constant_s``."""
MIN_TIME_CONSTANT_STEPS = {'RK4': 1.0, 'implicitfast': 2.0, 'implicit': 2.0, 'Euler': 2.0}
"""Smallest ``sim.constraint_time_constant_s`` per ``sim.timestep`` for each integrator.
Measured on the closed loop of ``general``: RK4 holds the closures at 0.5 steps; Euler,
implicit and implicitfast diverge within 30 steps at 0.5 and 1 step and hold at 2 (MuJoCo's
own ``refsafe`` rule)."""
EQ_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
"""solimp of every loop-closure equality: impedance 0.9999 at any violation."""
LINK_MASS = 1.0
"""Mass (kg) of each lower leg's platform-side U-joint link without the translation lock,
taken from the lower platform's mass (at most a quarter of it each)."""
LINK_INERTIA = np.diag([0.02, 0.02, 0.04])
"""Central inertia (kg m^2, platform frame) of each such link, taken from the platform's: a
disc in the platform's plane, so that a flat platform (J_zz = J_xx + J_yy) stays flat. A
weld's softness grows with the inverse inertia too, so it must not be small."""

MAX_STEPS_PER_CONTROL = 100
"""Most physics steps one control period may take (``sim.control_period_s / sim.timestep``).
One command of the simulated robot (a lockstep callback, a quarter of a real-time tick's
catch-up) costs this many MuJoCo steps: at the 50-80 us an RK4 step takes on a loaded 2-core
machine, at most about 8 ms, so parameter requests, diagnostics and SIGINT are served within
a few control periods of a 1 kHz loop. It allows a step ten times finer than the default at
1 kHz, and the table's longest period (1 s) at its longest step (0.01 s)."""

_INTEGRATORS = {
    'RK4': mujoco.mjtIntegrator.mjINT_RK4,
    'implicitfast': mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    'implicit': mujoco.mjtIntegrator.mjINT_IMPLICIT,
    'Euler': mujoco.mjtIntegrator.mjINT_EULER,
}


@dataclass(frozen=True)
class SimSettings:
    """The validated ``sim.*`` parameters (see :data:`params.SIM_PARAMETERS`).

    ``steps_per_control``: physics steps per control period (``control_period_s /
    timestep``, a whole number).
    """

    timestep: float
    integrator: str
    constraint_time_constant_s: float
    translation_lock: bool
    apply_lock_torque: bool
    payload_mass: float
    payload_inertia: tuple[float, float, float]
    lower_platform_inertia: tuple[float, float, float]
    max_residual_m: float
    lockstep: bool
    control_period_s: float
    steps_per_control: int
    parameters: Mapping[str, Any]


def sim_settings(overrides: Mapping[str, Any] | None = None) -> SimSettings:
    """Validate ``sim.*`` overrides (on the declared defaults) and return the settings.

    Raises :class:`ParameterError` naming the parameter and the value; nothing is half-applied.
    """
    if isinstance(overrides, SimSettings):
        return overrides
    v = _params.table_values(_params.SIM_PARAMETERS, overrides)
    dt = v['sim.timestep']
    period = v['sim.control_period_s']
    n = round(period / dt)
    if n > MAX_STEPS_PER_CONTROL:
        raise ParameterError(
            'sim.timestep', dt,
            f'sim.control_period_s {period:g} s / sim.timestep {dt:g} s = {n} physics steps '
            f'per control period, allowed at most {MAX_STEPS_PER_CONTROL} (the work one '
            f'command costs): make sim.timestep at least {period / MAX_STEPS_PER_CONTROL:g} '
            's or sim.control_period_s shorter')
    if n < 1 or abs(n * dt - period) > 1e-9 * period:
        raise ParameterError('sim.control_period_s', period,
                             f'must be a whole number of sim.timestep ({dt:g} s)')
    tc = v['sim.constraint_time_constant_s']
    integrator = v['sim.integrator']
    ratio = MIN_TIME_CONSTANT_STEPS[integrator]
    if tc < ratio * dt * (1.0 - 1e-12):
        raise ParameterError('sim.constraint_time_constant_s', tc,
                             f'below {ratio:g} x sim.timestep ({ratio * dt:g} s at sim.timestep '
                             f'{dt:g} s): the {integrator} integrator does not hold the loop '
                             'closures that stiff; raise it, or make sim.timestep smaller')
    ns = period * 1e9
    if abs(ns - round(ns)) > 1e-3:
        raise ParameterError('sim.control_period_s', period,
                             'must be a whole number of nanoseconds (the unit of /clock and '
                             'of every stamp)')
    for name in ('sim.payload_inertia', 'sim.lower_platform_inertia'):
        d = v[name]
        for i in range(3):
            if d[i] > d[(i + 1) % 3] + d[(i + 2) % 3] + 1e-12 * max(1.0, max(d)):
                raise ParameterError(name, d, f'violates the triangle inequality: element '
                                     f'{i} ({d[i]:g}) exceeds the sum of the other two')
    return SimSettings(
        timestep=dt, integrator=integrator, constraint_time_constant_s=tc,
        translation_lock=v['sim.translation_lock'],
        apply_lock_torque=v['sim.apply_lock_torque'], payload_mass=v['sim.payload_mass'],
        payload_inertia=tuple(v['sim.payload_inertia']),
        lower_platform_inertia=tuple(v['sim.lower_platform_inertia']),
        max_residual_m=v['sim.max_residual_m'], lockstep=v['sim.lockstep'],
        control_period_s=period, steps_per_control=n, parameters=dict(v))


@dataclass(frozen=True)
class PlantLayout:
    """Where the plant's quantities live in the compiled model (indices into qpos, qvel,
    site and body arrays), and the home-pose frames the reset needs.

    ``lower_qpos``/``lower_dof``: first address of the lower platform's joints (3 slides
    with the lock, else a free joint: position then quaternion w, x, y, z). ``upper_qpos``
    (4, ball quaternion w, x, y, z relative to the lower platform) and ``upper_dof`` (3).
    ``base_qpos``/``base_dof`` (6, 2): the U joint's hinges (k, then n); ``slide_qpos`` /
    ``slide_dof`` (6,); ``link_qpos``/``link_dof`` (3, 2) the lower legs' platform-side
    hinges (n, then the platform's vertical), or None with the lock. ``site_pairs`` (6, 2):
    the leg's and the platform's S4 site of each loop; ``welded`` (6,) bool: that loop is a
    weld (orientation closed too); ``closure_rows``: the constraint rows of the closures
    (3 a connect, 6 a weld), so that any more rows are end stops. ``slide_joints`` (6,) the
    slides' joint ids; ``stroke_range`` (min, max) m their end stops. ``home_cylinder``
    (6, 3, 3): cylinder frames [u, n, w] at home (base frame); ``first_axes`` (6, 3);
    ``link_home`` (6, 3, 3): the piston frame at home (the link's frame relative to the
    piston is its transpose).
    """

    translation_lock: bool
    lower_body: int
    upper_body: int
    lower_qpos: int
    lower_dof: int
    upper_qpos: int
    upper_dof: int
    base_qpos: np.ndarray
    base_dof: np.ndarray
    slide_qpos: np.ndarray
    slide_dof: np.ndarray
    link_qpos: np.ndarray | None
    link_dof: np.ndarray | None
    site_pairs: np.ndarray
    welded: np.ndarray
    home_cylinder: np.ndarray
    first_axes: np.ndarray
    piston_home: np.ndarray
    actuators: np.ndarray
    slide_joints: np.ndarray
    stroke_range: tuple[float, float]
    closure_rows: int


def central_inertia(tensor: np.ndarray, mass: float, c: np.ndarray) -> np.ndarray:
    """Inertia about the mass centre from ``tensor`` about a point P, where ``c`` is the
    vector from P to the mass centre: J_c = J_P - m (|c|^2 I - c c^T)."""
    c = np.asarray(c, dtype=float)
    return np.asarray(tensor, dtype=float) - mass * (np.dot(c, c) * np.eye(3) - np.outer(c, c))


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    return q


def _set_inertial(body, mass: float, ipos, J: np.ndarray) -> None:
    """Mass, mass centre (body frame) and central inertia tensor J (body frame) of a body,
    given to MuJoCo as principal moments and their frame."""
    J = 0.5 * (np.asarray(J, dtype=float) + np.asarray(J, dtype=float).T)
    w, V = np.linalg.eigh(J)
    if np.linalg.det(V) < 0:
        V[:, 0] = -V[:, 0]
    body.explicitinertial = True
    body.mass = float(mass)
    body.ipos = np.asarray(ipos, dtype=float)
    body.iquat = _quat(V)
    body.inertia = np.maximum(w, 0.0)


def _add_point_at_origin(mass: float, com: np.ndarray, Jc: np.ndarray, dm: float
                         ) -> tuple[float, np.ndarray, np.ndarray]:
    """A body (mass, mass centre, central inertia, in its frame) with a point mass ``dm``
    added at its frame origin (``dm`` < 0 removes one): the new mass, centre and central
    inertia. The tensor about the origin is unchanged, since a point there adds none."""
    J_origin = Jc + mass * (np.dot(com, com) * np.eye(3) - np.outer(com, com))
    new_mass = mass + dm
    new_com = com * (mass / new_mass)
    return new_mass, new_com, central_inertia(J_origin, new_mass, new_com)


def home_frames(model: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """S1 (6, 3), S4 (6, 3) and the cylinder frames [u, n, w] (6, 3, 3) at home."""
    S1, S4 = joint_positions(model, np.array([[0.0, 0.0, model.h]]), np.eye(3)[None])
    S1, S4 = S1[0], S4[0]
    frames = np.empty((6, 3, 3))
    for i in range(6):
        u = (S4[i] - S1[i]) / np.linalg.norm(S4[i] - S1[i])
        k = model.first_axes[i]
        n = np.cross(k, u)
        n /= np.linalg.norm(n)
        frames[i] = np.column_stack([u, n, np.cross(u, n)])
    return S1, S4, frames


# piston frame [n, w, u] in cylinder coordinates [u, n, w]
_PISTON_IN_CYLINDER = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def build(model: RobotModel, sim: SimSettings | Mapping[str, Any] | None = None
          ) -> tuple[mujoco.MjModel, PlantLayout]:
    """Compile the robot of ``model`` with the settings ``sim`` into a MuJoCo model.

    Returns the model and its :class:`PlantLayout`. Raises :class:`ParameterError` for
    parameters the simulation cannot take (for example a massless free lower platform).
    """
    sim = sim_settings(sim)
    lock = sim.translation_lock
    spec = mujoco.MjSpec()
    spec.modelname = 'hybrid_robot'
    opt = spec.option
    opt.timestep = sim.timestep
    opt.integrator = int(_INTEGRATORS[sim.integrator])
    opt.gravity = np.array(model.gravity, dtype=float)
    # no contacts; no constraint islands (one island of 18-27 rows: discovering it only
    # costs time)
    # never an automatic reset to the home pose on a bad state: the plant reports divergence;
    # no refsafe: the closures' time constant is the one given (sim_settings bounds it)
    opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) \
        | int(mujoco.mjtDisableBit.mjDSBL_ISLAND) | int(mujoco.mjtDisableBit.mjDSBL_AUTORESET) \
        | int(mujoco.mjtDisableBit.mjDSBL_REFSAFE)
    opt.jacobian = int(mujoco.mjtJacobian.mjJAC_DENSE)
    opt.solver = int(mujoco.mjtSolver.mjSOL_NEWTON)
    opt.iterations = 50
    opt.tolerance = 1e-14
    opt.ls_tolerance = 1e-6

    h = model.h
    S1, S4, R0 = home_frames(model)
    p = model.parameters
    ref = p['inertia.reference']
    J2 = np.diag(p['inertia.cylinder_diagonal'])
    J3 = np.diag(p['inertia.piston_diagonal'])
    m1, m2, m3 = model.m1, model.m2, model.m3
    J1 = np.diag(p['inertia.cross_diagonal'])
    if ref == 'joint':  # about S1 (cylinder) and S3 = S4 - l3 u (piston): to the mass centres
        J2c = central_inertia(J2, m2, [model.l2 / 2, 0.0, 0.0])
        J3c = central_inertia(J3, m3, [0.0, 0.0, model.l3 / 2])
    else:
        J2c, J3c = J2, J3

    world = spec.worldbody
    lower = world.add_body(name='lower_platform', pos=[0.0, 0.0, h])
    mp = model.mp_lower
    J_lower = np.diag(sim.lower_platform_inertia)
    if lock:
        for axis, name in zip(np.eye(3), ('x', 'y', 'z')):
            lower.add_joint(name=f'lower_{name}', type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis)
        _set_inertial(lower, mp, [0.0, 0.0, 0.0], J_lower)
        link_mass = 0.0
    else:
        if mp <= 0.0:
            raise ParameterError('inertia.lower_platform_mass', mp,
                                 'must be > 0 with sim.translation_lock false (the '
                                 'platform-side U joints are welded to the platform)')
        lower.add_freejoint(name='lower_free')
        link_mass = min(LINK_MASS, mp / 4)
        rest = J_lower.copy()
        for i in range(3):
            c = S4[i] - np.array([0.0, 0.0, h])
            rest -= link_mass * (np.dot(c, c) * np.eye(3) - np.outer(c, c)) \
                + LINK_INERTIA
        if np.min(np.linalg.eigvalsh(rest)) <= 0.0:
            raise ParameterError('sim.lower_platform_inertia', list(sim.lower_platform_inertia),
                                 'too small to carry the three platform-side U-joint links '
                                 f'({link_mass:g} kg each at the joints)')
        _set_inertial(lower, mp - 3 * link_mass, [0.0, 0.0, 0.0], rest)

    upper = lower.add_body(name='upper_platform', pos=[0.0, 0.0, h])
    upper.add_joint(name='upper_ball', type=mujoco.mjtJoint.mjJNT_BALL)
    _set_inertial(upper, model.mp_upper + sim.payload_mass, [0.0, 0.0, 0.0],
                  np.diag(model.platform_inertia) + np.diag(sim.payload_inertia))

    for i, leg in enumerate(LEG_NAMES):
        k = model.first_axes[i]
        R = R0[i]
        if i < 3:
            parent, pos = world, S1[i]
            plat_body, plat_pos = lower, S4[i] - np.array([0.0, 0.0, h])
        else:
            parent, pos = lower, S1[i] - np.array([0.0, 0.0, h])
            plat_body, plat_pos = upper, S4[i] - np.array([0.0, 0.0, 2 * h])
        n0 = R[:, 1]
        # A point mass at S1 moves with S1 whichever of cross, cylinder or parent carries
        # it, so m1 (or a sliver of the cylinder's mass, for MuJoCo's positive-mass rule)
        # can go on either side of the hinge at S1 without changing the dynamics.
        cyl_mass, cyl_com, cyl_J = m2, np.array([model.l2 / 2, 0.0, 0.0]), J2c
        if np.any(J1):
            cross_mass = m1
            if cross_mass == 0.0:
                cross_mass = 1e-6 * m2
                cyl_mass, cyl_com, cyl_J = _add_point_at_origin(cyl_mass, cyl_com, cyl_J,
                                                                -cross_mass)
            cross = parent.add_body(name=f'cross_{leg}', pos=pos, quat=_quat(R))
            cross.add_joint(name=f'{leg}_k', type=mujoco.mjtJoint.mjJNT_HINGE, axis=R.T @ k)
            C = np.column_stack([np.cross(n0, k), n0, k])  # cross frame [e_h, n, k]
            Rc = R.T @ C
            _set_inertial(cross, cross_mass, [0.0, 0.0, 0.0], Rc @ J1 @ Rc.T)
            cyl = cross.add_body(name=f'cylinder_{leg}')
        else:  # no cross inertia: both hinges on the cylinder, k first (the same joint)
            if m1 > 0.0:
                cyl_mass, cyl_com, cyl_J = _add_point_at_origin(cyl_mass, cyl_com, cyl_J, m1)
            cyl = parent.add_body(name=f'cylinder_{leg}', pos=pos, quat=_quat(R))
            cyl.add_joint(name=f'{leg}_k', type=mujoco.mjtJoint.mjJNT_HINGE, axis=R.T @ k)
        cyl.add_joint(name=f'{leg}_n', type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 1.0, 0.0])
        _set_inertial(cyl, cyl_mass, cyl_com, cyl_J)
        pis = cyl.add_body(name=f'piston_{leg}', pos=[model.L0, 0.0, 0.0],
                           quat=_quat(_PISTON_IN_CYLINDER))
        slide = pis.add_joint(name=f'{leg}_slide', type=mujoco.mjtJoint.mjJNT_SLIDE,
                              axis=[0.0, 0.0, 1.0])
        # the cylinder's end stops (lambda = -l1: the piston's inner end at S1; l2 - l1: at
        # the cylinder's open end)
        slide.limited = int(mujoco.mjtLimited.mjLIMITED_TRUE)
        slide.range = np.array([model.stroke_min, model.stroke_max])
        slide.margin = 0.0
        slide.solref_limit = np.array([sim.constraint_time_constant_s, EQ_DAMPING_RATIO])
        slide.solimp_limit = np.array(EQ_SOLIMP)
        _set_inertial(pis, m3, [0.0, 0.0, -model.l3 / 2], J3c)
        plat_site = plat_body.add_site(name=f'{leg}_S4_platform', pos=plat_pos)
        if i < 3 and not lock:
            Rp = R @ _PISTON_IN_CYLINDER  # piston frame at home, base frame
            link = pis.add_body(name=f'link_{leg}', quat=_quat(Rp.T))
            link.add_joint(name=f'{leg}_link_n', type=mujoco.mjtJoint.mjJNT_HINGE, axis=n0)
            link.add_joint(name=f'{leg}_link_z', type=mujoco.mjtJoint.mjJNT_HINGE,
                           axis=k)  # the platform's copy of the first axis (z: vertical)
            _set_inertial(link, link_mass, [0.0, 0.0, 0.0], LINK_INERTIA)
            leg_site = link.add_site(name=f'{leg}_S4_leg')
            eq_type = mujoco.mjtEq.mjEQ_WELD
        else:
            leg_site = pis.add_site(name=f'{leg}_S4_leg')
            eq_type = mujoco.mjtEq.mjEQ_CONNECT
        del plat_site, leg_site
        eq = spec.add_equality(name=f'loop_{leg}', type=eq_type,
                               objtype=mujoco.mjtObj.mjOBJ_SITE,
                               name1=f'{leg}_S4_leg', name2=f'{leg}_S4_platform')
        eq.solref = np.array([sim.constraint_time_constant_s, EQ_DAMPING_RATIO])
        eq.solimp = np.array(EQ_SOLIMP)
        # site-based: the two sites' frames coincide when closed; torquescale stays 1
        act = spec.add_actuator(name=f'actuator_{leg}', target=f'{leg}_slide',
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gear = np.array([1.0, 0, 0, 0, 0, 0])
        act.gainprm = np.array([1.0] + [0.0] * 9)
        act.biasprm = np.zeros(10)
        act.ctrllimited = int(mujoco.mjtLimited.mjLIMITED_FALSE)

    try:
        mj = spec.compile()
    except Exception as err:  # mujoco raises ValueError with the compiler's message
        raise ParameterError('model', None, 'MuJoCo cannot build this robot: '
                             + ' '.join(str(err).split())) from err
    return mj, _layout(mj, model, lock, R0)


def _layout(mj: mujoco.MjModel, model: RobotModel, lock: bool, R0: np.ndarray) -> PlantLayout:
    def jid(name):
        return mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, name)

    def qadr(name):
        return int(mj.jnt_qposadr[jid(name)])

    def dadr(name):
        return int(mj.jnt_dofadr[jid(name)])

    def site(name):
        return mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, name)

    first = 'lower_x' if lock else 'lower_free'
    base_q = np.array([[qadr(f'{leg}_k'), qadr(f'{leg}_n')] for leg in LEG_NAMES])
    base_d = np.array([[dadr(f'{leg}_k'), dadr(f'{leg}_n')] for leg in LEG_NAMES])
    link_q = link_d = None
    if not lock:
        link_q = np.array([[qadr(f'{leg}_link_n'), qadr(f'{leg}_link_z')]
                           for leg in LEG_NAMES[:3]])
        link_d = np.array([[dadr(f'{leg}_link_n'), dadr(f'{leg}_link_z')]
                           for leg in LEG_NAMES[:3]])
    return PlantLayout(
        translation_lock=lock,
        lower_body=mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, 'lower_platform'),
        upper_body=mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, 'upper_platform'),
        lower_qpos=qadr(first), lower_dof=dadr(first),
        upper_qpos=qadr('upper_ball'), upper_dof=dadr('upper_ball'),
        base_qpos=base_q, base_dof=base_d,
        slide_qpos=np.array([qadr(f'{leg}_slide') for leg in LEG_NAMES]),
        slide_dof=np.array([dadr(f'{leg}_slide') for leg in LEG_NAMES]),
        link_qpos=link_q, link_dof=link_d,
        site_pairs=np.array([[site(f'{leg}_S4_leg'), site(f'{leg}_S4_platform')]
                             for leg in LEG_NAMES]),
        welded=np.array([not lock and i < 3 for i in range(6)]),
        home_cylinder=R0, first_axes=np.array(model.first_axes),
        piston_home=np.einsum('kij,jl->kil', R0, _PISTON_IN_CYLINDER),
        actuators=np.array([mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_ACTUATOR,
                                              f'actuator_{leg}') for leg in LEG_NAMES]),
        slide_joints=np.array([jid(f'{leg}_slide') for leg in LEG_NAMES]),
        stroke_range=(float(model.stroke_min), float(model.stroke_max)),
        closure_rows=sum(6 if not lock and i < 3 else 3 for i in range(6)))


def integrator_names() -> tuple[str, ...]:
    """The accepted ``sim.integrator`` values."""
    return tuple(_INTEGRATORS)
