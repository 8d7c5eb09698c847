"""Independent, slow reference model of the two-module hybrid robot (test-only helper).

Written from the binding conventions of the project (frames, joints, bodies, inertia readings)
and deliberately sharing no code with ``hybrid_robot_dynamics``: it never imports it. Where the
library works in closed form with twists, this module works at the position level only and
obtains every velocity, acceleration and partial velocity by finite differences:

* body positions and orientations are plain functions of the task coordinates
  x = (xG, yG, zG, a1, a2, a3);
* linear/angular velocity and acceleration of every body come from 4th-order central
  differences *in time* of mass-centre positions and rotation matrices along an analytic
  trajectory x(t) (omega = vee(R_dot R^T), eps = vee(skew(R_ddot R^T)));
* partial velocities come from 4th-order central differences *in x*
  (d c / d x_k and vee(dR/dx_k R^T));
* actuator forces follow from virtual power: J_lambda^T f = F_x, with J_lambda = d lambda / d x
  again by finite differences.

A separate statics solver writes force and moment balance of every body with explicit joint
reactions (Newton-Euler at rest) and solves the assembled linear system by least squares, so
static forces can be checked without virtual power at all.

Conventions (restated here in my own words):

* base frame z up; azimuths 0, +120 deg, -120 deg for legs A/D, B/E, C/F;
* lower legs run from R(cos a, sin a, 0) on the ground to G + r(cos(a+nu), sin(a+nu), 0);
  upper legs from G + R(cos a, sin a, 0) to H + Q r(cos(a+nu), sin(a+nu), 0), H = G + h z,
  Q = Rx(a1) Ry(a2) Rz(a3);
* u = unit leg axis (base joint S1 to platform joint S4), n = z x u normalised, w = u x n;
  cylinder frame columns [u, n, w], piston frame [n, w, u], cross frame [n x z, n, z];
* lambda = leg length minus the home leg length; f > 0 extends the leg;
* cylinder mass centre S1 + (l2/2) u, piston mass centre S4 - (l3/2) u, the piston's inner
  end S3 = S4 - l3 u; 'joint' reading: the given cylinder/piston tensors are about S1/S3,
  'com' reading: they are central; the cross is a point mass at S1 with its tensor about S1;
* lower platform: mass at G, never rotates; upper platform (with its payload): mass centre
  at H + Q c (c given in the platform frame), tensor about H in the platform frame given by
  its diagonal and its products of inertia as tensor entries (Jxy = -sum m x y), shifted here
  to the mass centre by the parallel-axis rule before any use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

AZ = (0.0, 2.0 * math.pi / 3.0, -2.0 * math.pi / 3.0) * 2
EZ = np.array([0.0, 0.0, 1.0])

# Amplitudes of the three reference motions (xG*, yG*, zG*, a1*, a2*, a3*), profile
# s(t) = 1 - cos(pi t / 3), zG = h - zG* s (the platform goes *down*).
SCENARIO_AMPLITUDES = {
    'general': (0.05, 0.05, 0.15, math.pi / 12, math.pi / 18, math.pi / 36),
    'vertical_yaw': (0.0, 0.0, 0.15, 0.0, 0.0, math.pi / 36),
    'x_roll': (0.05, 0.0, 0.0, math.pi / 12, 0.0, 0.0),
}


@dataclass(frozen=True)
class RefRobot:
    """Data of the robot; defaults are the paper's example."""

    R: float = 0.6
    r: float = 0.2
    h: float = 0.8
    nu: float = math.pi / 6
    l2: float = 1.0
    l3: float = 0.6
    reference: str = 'joint'
    m1: float = 0.0
    J1: tuple = (0.0, 0.0, 0.0)
    m2: float = 1.0
    J2: tuple = (0.01, 0.325, 0.325)
    m3: float = 0.75
    J3: tuple = (0.325, 0.325, 0.01)
    mp_lower: float = 5.0
    mp_upper: float = 5.0
    Jp: tuple = (0.6, 0.6, 1.2)
    # the upper platform's products of inertia about H (Jxy, Jxz, Jyz) and its mass centre
    # relative to H, both in the platform frame
    Jp_products: tuple = (0.0, 0.0, 0.0)
    com: tuple = (0.0, 0.0, 0.0)
    # extra point masses fixed to the upper platform: ((mass, (x, y, z) from H, platform
    # frame), ...), each a body of its own (a payload written as separate bodies)
    payload_points: tuple = ()
    gravity: tuple = (0.0, 0.0, -9.81)
    # first axis of the lower legs' base U joints: 'vertical' (z) or 'tangential'
    # (-sin a, cos a, 0); the upper legs' first axis is always the lower platform's z
    lower_first_axis: str = 'vertical'

    def with_(self, **kw) -> 'RefRobot':
        return replace(self, **kw)


# the dotted parameter names of the package, mapped to fields of RefRobot (naming only)
PARAMETER_FIELDS = {
    'geometry.base_radius': 'R', 'geometry.platform_radius': 'r',
    'geometry.module_height': 'h', 'geometry.joint_offset_angle': 'nu',
    'geometry.cylinder_length': 'l2', 'geometry.piston_length': 'l3',
    'inertia.reference': 'reference', 'inertia.cross_mass': 'm1',
    'inertia.cross_diagonal': 'J1', 'inertia.cylinder_mass': 'm2',
    'inertia.cylinder_diagonal': 'J2', 'inertia.piston_mass': 'm3',
    'inertia.piston_diagonal': 'J3', 'inertia.lower_platform_mass': 'mp_lower',
    'inertia.upper_platform_mass': 'mp_upper', 'inertia.upper_platform_diagonal': 'Jp',
    'gravity': 'gravity', 'geometry.lower_first_axis': 'lower_first_axis',
    'inertia.upper_platform_products': 'Jp_products', 'inertia.upper_platform_com': 'com',
}


def robot_from_parameters(overrides: dict | None) -> RefRobot:
    kw = {}
    for name, value in (overrides or {}).items():
        kw[PARAMETER_FIELDS[name]] = tuple(value) if isinstance(value, (list, tuple)) \
            else value
    return RefRobot(**kw)


# ------------------------------------------------------------------------------------------
# small linear-algebra helpers

def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def orientation(alpha) -> np.ndarray:
    """Q = Rx(a1) Ry(a2) Rz(a3), composed from the elementary rotations."""
    return rot_x(alpha[0]) @ rot_y(alpha[1]) @ rot_z(alpha[2])


def vee(S) -> np.ndarray:
    """Axial vector of the skew part of a 3x3 matrix."""
    A = 0.5 * (S - S.T)
    return np.array([A[2, 1], A[0, 2], A[1, 0]])


def unit(v):
    return v / math.sqrt(float(v @ v))


def quat_mul(p, q):
    """Hamilton product of quaternions in (x, y, z, w) order."""
    px, py, pz, pw = p
    qx, qy, qz, qw = q
    return np.array([pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw,
                     pw * qw - px * qx - py * qy - pz * qz])


def axis_angle_quat(axis, angle):
    s = math.sin(angle / 2.0)
    return np.array([axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle / 2.0)])


def matrix_to_quat(M) -> np.ndarray:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (Shepperd's method)."""
    tr = M[0, 0] + M[1, 1] + M[2, 2]
    cands = [tr, M[0, 0], M[1, 1], M[2, 2]]
    k = int(np.argmax(cands))
    if k == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        q = np.array([(M[2, 1] - M[1, 2]) / (4 * w), (M[0, 2] - M[2, 0]) / (4 * w),
                      (M[1, 0] - M[0, 1]) / (4 * w), w])
    elif k == 1:
        x = 0.5 * math.sqrt(1.0 + 2 * M[0, 0] - tr)
        q = np.array([x, (M[0, 1] + M[1, 0]) / (4 * x), (M[0, 2] + M[2, 0]) / (4 * x),
                      (M[2, 1] - M[1, 2]) / (4 * x)])
    elif k == 2:
        y = 0.5 * math.sqrt(1.0 + 2 * M[1, 1] - tr)
        q = np.array([(M[0, 1] + M[1, 0]) / (4 * y), y, (M[1, 2] + M[2, 1]) / (4 * y),
                      (M[0, 2] - M[2, 0]) / (4 * y)])
    else:
        z = 0.5 * math.sqrt(1.0 + 2 * M[2, 2] - tr)
        q = np.array([(M[0, 2] + M[2, 0]) / (4 * z), (M[1, 2] + M[2, 1]) / (4 * z), z,
                      (M[1, 0] - M[0, 1]) / (4 * z)])
    q = q / np.linalg.norm(q)
    return q if q[3] >= 0 else -q


# 4th-order central stencils on the points -2h, -h, 0, h, 2h
D1 = np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / 12.0
D2 = np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / 12.0
OFFSETS = (-2, -1, 0, 1, 2)


def d1(values, step):
    return sum(c * v for c, v in zip(D1, values) if c != 0.0) / step


def d2(values, step):
    return sum(c * v for c, v in zip(D2, values)) / (step * step)


# ------------------------------------------------------------------------------------------
# position-level geometry

def first_axis(robot: RefRobot, k: int) -> np.ndarray:
    """First (base-side) axis of leg k's U joint, base frame."""
    if k < 3 and robot.lower_first_axis == 'tangential':
        return np.array([-math.sin(AZ[k]), math.cos(AZ[k]), 0.0])
    if robot.lower_first_axis not in ('vertical', 'tangential'):
        raise ValueError(robot.lower_first_axis)
    return EZ.copy()


def joint_points(robot: RefRobot, x, psi: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """S1 and S4 (6, 3) of all legs at task coordinates x; psi is a yaw of the lower platform
    about the vertical through G (zero for the real robot; used for the lock moment)."""
    G = np.array(x[:3], dtype=float)
    Y = rot_z(psi)
    Q = orientation(x[3:])
    H = G + robot.h * EZ
    S1 = np.zeros((6, 3))
    S4 = np.zeros((6, 3))
    for k, a in enumerate(AZ):
        base = robot.R * np.array([math.cos(a), math.sin(a), 0.0])
        plat = robot.r * np.array([math.cos(a + robot.nu), math.sin(a + robot.nu), 0.0])
        if k < 3:
            S1[k] = base
            S4[k] = G + Y @ plat
        else:
            S1[k] = G + Y @ base
            S4[k] = H + Q @ plat
    return S1, S4


def home_length(robot: RefRobot) -> float:
    """Leg length at home, measured on the home geometry (not from the angle formulas)."""
    S1, S4 = joint_points(robot, np.array([0.0, 0.0, robot.h, 0.0, 0.0, 0.0]))
    return float(np.linalg.norm(S4[0] - S1[0]))


def displacements(robot: RefRobot, x, psi: float = 0.0) -> np.ndarray:
    S1, S4 = joint_points(robot, x, psi)
    return np.linalg.norm(S4 - S1, axis=1) - home_length(robot)


def leg_frame(u, k_axis=EZ):
    n = unit(np.cross(k_axis, u))
    w = np.cross(u, n)
    return n, w


def _shift_to_centre(J_about_point, mass, c_body):
    """Central tensor from the tensor about a point; c_body = point -> mass centre."""
    c = np.asarray(c_body, dtype=float)
    return J_about_point - mass * ((c @ c) * np.eye(3) - np.outer(c, c))


def upper_platform_tensor_about_h(robot: RefRobot) -> np.ndarray:
    """The upper platform's full tensor about H in its frame (diagonal plus products)."""
    (xx, yy, zz), (xy, xz, yz) = robot.Jp, robot.Jp_products
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], dtype=float)


def body_tensors(robot: RefRobot):
    """Central inertia tensors in the body frames: cross, cylinder, piston, upper platform."""
    J2 = np.diag(robot.J2)
    J3 = np.diag(robot.J3)
    if robot.reference == 'joint':
        # cylinder frame [u, n, w]: mass centre at +l2/2 along its first axis from S1
        J2 = _shift_to_centre(J2, robot.m2, (robot.l2 / 2, 0.0, 0.0))
        # piston frame [n, w, u]: mass centre at +l3/2 along its third axis from S3
        J3 = _shift_to_centre(J3, robot.m3, (0.0, 0.0, robot.l3 / 2))
    elif robot.reference != 'com':
        raise ValueError(robot.reference)
    Jp = _shift_to_centre(upper_platform_tensor_about_h(robot), robot.mp_upper, robot.com)
    return np.diag(robot.J1), J2, J3, Jp


@dataclass
class Body:
    name: str
    mass: float
    centre: np.ndarray   # mass centre, base frame
    rot: np.ndarray      # body frame -> base frame
    inertia: np.ndarray  # central tensor in the body frame


def bodies(robot: RefRobot, x, psi: float = 0.0) -> list[Body]:
    """Every body of the robot at task coordinates x (position level only); psi as in
    :func:`joint_points`."""
    G = np.array(x[:3], dtype=float)
    Q = orientation(x[3:])
    H = G + robot.h * EZ
    J1, J2, J3, Jp = body_tensors(robot)
    S1, S4 = joint_points(robot, x, psi)
    out = [Body('lower_platform', robot.mp_lower, G, rot_z(psi), np.zeros((3, 3))),
           Body('upper_platform', robot.mp_upper, H + Q @ np.asarray(robot.com, dtype=float), Q,
                Jp)]
    for i, (mass, at) in enumerate(robot.payload_points):
        out.append(Body(f'payload_{i}', mass, H + Q @ np.asarray(at, dtype=float), Q,
                        np.zeros((3, 3))))
    for k in range(6):
        u = unit(S4[k] - S1[k])
        ka = first_axis(robot, k)
        n, w = leg_frame(u, ka)
        eh = np.cross(n, ka)
        leg = 'ABCDEF'[k]
        out.append(Body('cross_' + leg, robot.m1, S1[k].copy(),
                        np.column_stack([eh, n, ka]), J1))
        out.append(Body('cylinder_' + leg, robot.m2, S1[k] + 0.5 * robot.l2 * u,
                        np.column_stack([u, n, w]), J2))
        out.append(Body('piston_' + leg, robot.m3, S4[k] - 0.5 * robot.l3 * u,
                        np.column_stack([n, w, u]), J3))
    return out


# ------------------------------------------------------------------------------------------
# trajectories

Trajectory = Callable[[float], np.ndarray]


def scenario_trajectory(name: str, h: float) -> Trajectory:
    amp = np.array(SCENARIO_AMPLITUDES[name])

    def x_of_t(t):
        s = 1.0 - math.cos(math.pi * t / 3.0)
        x = amp * s
        x[2] = h - amp[2] * s
        return x
    return x_of_t


def polynomial_trajectory(x0, xd0, xdd0) -> Trajectory:
    """x(t) = x0 + xd0 t + xdd0 t^2 / 2 (for one instant, t = 0)."""
    x0, xd0, xdd0 = (np.asarray(v, dtype=float) for v in (x0, xd0, xdd0))
    return lambda t: x0 + xd0 * t + 0.5 * xdd0 * t * t


# ------------------------------------------------------------------------------------------
# motion by finite differences in time

DT = 1e-3     # time step of the time stencils, s
HX = 1e-4     # step of the stencils in task coordinates (m or rad)


@dataclass
class BodyMotion:
    body: Body
    v: np.ndarray
    a: np.ndarray
    omega: np.ndarray
    eps: np.ndarray


def body_motions(robot: RefRobot, traj: Trajectory, t: float, dt: float = DT
                 ) -> list[BodyMotion]:
    frames = [bodies(robot, traj(t + k * dt)) for k in OFFSETS]
    out = []
    for i, b in enumerate(frames[2]):
        cs = [f[i].centre for f in frames]
        Rs = [f[i].rot for f in frames]
        Rd = d1(Rs, dt)
        Rdd = d2(Rs, dt)
        out.append(BodyMotion(b, d1(cs, dt), d2(cs, dt), vee(Rd @ b.rot.T),
                              vee(Rdd @ b.rot.T)))
    return out


def platform_state(robot: RefRobot, traj: Trajectory, t: float, dt: float = DT):
    """(G, G_dot, G_ddot, q_xyzw, omega, eps) of the upper/lower platforms, by differences."""
    xs = [np.asarray(traj(t + k * dt), dtype=float) for k in OFFSETS]
    Rs = [orientation(x[3:]) for x in xs]
    Q = Rs[2]
    G = xs[2][:3]
    Gd = d1([x[:3] for x in xs], dt)
    Gdd = d2([x[:3] for x in xs], dt)
    omega = vee(d1(Rs, dt) @ Q.T)
    eps = vee(d2(Rs, dt) @ Q.T)
    return G, Gd, Gdd, matrix_to_quat(Q), omega, eps


def energy(robot: RefRobot, traj: Trajectory, t: float, dt: float = DT) -> float:
    """Kinetic plus potential energy of all bodies at time t."""
    g = np.array(robot.gravity, dtype=float)
    E = 0.0
    for m in body_motions(robot, traj, t, dt):
        b = m.body
        Iw = b.rot @ b.inertia @ b.rot.T
        E += 0.5 * b.mass * float(m.v @ m.v) + 0.5 * float(m.omega @ Iw @ m.omega)
        E -= b.mass * float(g @ b.centre)
    return E


# ------------------------------------------------------------------------------------------
# virtual power

def partials(robot: RefRobot, x, hx: float = HX):
    """For each body: list over k of (d c / d x_k, vee(dR/dx_k R^T)); and d lambda / d x."""
    x = np.asarray(x, dtype=float)
    base = bodies(robot, x)
    lin = [[None] * 6 for _ in base]
    ang = [[None] * 6 for _ in base]
    Jl = np.zeros((6, 6))
    for k in range(6):
        pts = []
        lams = []
        for o in OFFSETS:
            xp = x.copy()
            xp[k] += o * hx
            pts.append(bodies(robot, xp))
            lams.append(displacements(robot, xp))
        Jl[:, k] = d1(lams, hx)
        for i, b in enumerate(base):
            lin[i][k] = d1([p[i].centre for p in pts], hx)
            ang[i][k] = vee(d1([p[i].rot for p in pts], hx) @ b.rot.T)
    return lin, ang, Jl


def generalized_force(robot: RefRobot, traj: Trajectory, t: float):
    """F_x (6,): inertia-plus-gravity generalized force of all bodies; also J_lambda."""
    g = np.array(robot.gravity, dtype=float)
    motions = body_motions(robot, traj, t)
    lin, ang, Jl = partials(robot, traj(t))
    F = np.zeros(6)
    for i, m in enumerate(motions):
        b = m.body
        Iw = b.rot @ b.inertia @ b.rot.T
        force = b.mass * (m.a - g)
        moment = Iw @ m.eps + np.cross(m.omega, Iw @ m.omega)
        for k in range(6):
            F[k] += force @ lin[i][k] + moment @ ang[i][k]
    return F, Jl


def yaw_generalized_force(robot: RefRobot, traj: Trajectory, t: float, hx: float = HX):
    """F_psi and d lambda / d psi for a yaw psi of the lower platform (at psi = 0)."""
    g = np.array(robot.gravity, dtype=float)
    motions = body_motions(robot, traj, t)
    x = traj(t)
    pts = [bodies(robot, x, o * hx) for o in OFFSETS]
    dlam = d1([displacements(robot, x, o * hx) for o in OFFSETS], hx)
    F = 0.0
    for i, m in enumerate(motions):
        b = m.body
        Iw = b.rot @ b.inertia @ b.rot.T
        lin = d1([p[i].centre for p in pts], hx)
        ang = vee(d1([p[i].rot for p in pts], hx) @ b.rot.T)
        F += b.mass * (m.a - g) @ lin + (Iw @ m.eps + np.cross(m.omega, Iw @ m.omega)) @ ang
    return F, dlam


@dataclass
class RefResult:
    displacement: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    lock_moment: float


def inverse_dynamics(robot: RefRobot, traj: Trajectory, t: float) -> RefResult:
    """lambda, v, f by virtual power; the lock moment from the balance in the yaw psi:
    sum_k f_k d lambda_k / d psi + tau_lock = F_psi (zero when the legs hold the yaw)."""
    lam = displacements(robot, traj(t))
    v = d1([displacements(robot, traj(t + k * DT)) for k in OFFSETS], DT)
    F, Jl = generalized_force(robot, traj, t)
    f = np.linalg.solve(Jl.T, F)
    tau = 0.0
    if robot.lower_first_axis == 'vertical':
        Fpsi, dlam = yaw_generalized_force(robot, traj, t)
        tau = Fpsi - f @ dlam
    return RefResult(lam, v, f, tau)


# ------------------------------------------------------------------------------------------
# statics by Newton-Euler with explicit joint reactions

@dataclass
class StaticsResult:
    force: np.ndarray        # actuator forces A..F, N
    lock_moment: float       # moment about +z of the translation lock on the lower platform
    residual: float          # |A y - b| of the least-squares solution
    actuator_null: float     # largest actuator component of a null vector of A (0: unique)
    rank: int
    unknowns: int


def statics_newton_euler(robot: RefRobot, x) -> StaticsResult:
    """Static actuator forces holding the robot at rest at x, from force and moment balance
    of every cylinder, piston and platform with explicit joint reactions.

    Bodies: cylinder k (index 2k), piston k (2k + 1), lower platform (12), upper platform (13);
    the ground is not a body. Joints, reaction on the second body (the first gets the
    opposite); k_a is the first U axis (z, or tangential for the lower legs if so chosen):
      * U joint at S1 (ground or lower platform -> cylinder): force 3, moment about
        e_h = n x k_a (perpendicular to both U axes k_a and n);
      * cylinder -> piston: actuator force f along u, transverse force along n and w, moment 3
        (the two share their rotation);
      * lower legs, U joint at S4 (piston -> lower platform), axes n (leg side) and k_a
        (platform side, parallel to the base-side first axis): force 3, moment about e_h;
      * upper legs, spherical joint at S4 (piston -> upper platform): force 3;
      * central spherical joint at H (lower -> upper platform): force 3;
      * translation lock (ground -> lower platform): a moment about z (only with vertical
        first axes; with tangential ones the legs hold the yaw and there is no lock).
    The cross (point mass at S1) rides on the body carrying the U joint's first axis, so its
    weight is applied at S1 to the lower platform for legs D, E, F (to the ground for A, B, C).
    Moments are taken about the base origin. The system is solved by least squares; the
    residual and the actuator part of its null space are returned so a caller can check that
    the balance is consistent and that the actuator forces are determined.
    """
    x = np.asarray(x, dtype=float)
    g = np.array(robot.gravity, dtype=float)
    G = x[:3]
    H = G + robot.h * EZ
    S1, S4 = joint_points(robot, x)
    nb = 14
    cols = []          # list of (contributions: list of (body, kind, point, vector))
    act_cols = []
    lock_col = None
    rhs = np.zeros(6 * nb)

    def add(pairs):
        cols.append(pairs)
        return len(cols) - 1

    def react_force(a, b, p, d):
        pairs = [(b, 'F', p, d)]
        if a is not None:
            pairs.append((a, 'F', p, -d))
        return add(pairs)

    def react_moment(a, b, m):
        pairs = [(b, 'M', None, m)]
        if a is not None:
            pairs.append((a, 'M', None, -m))
        return add(pairs)

    def load(body, p, F):
        rhs[6 * body:6 * body + 3] -= F
        rhs[6 * body + 3:6 * body + 6] -= np.cross(p, F)

    LP, UP = 12, 13
    for k in range(6):
        cyl, pis = 2 * k, 2 * k + 1
        u = unit(S4[k] - S1[k])
        ka = first_axis(robot, k)
        n, w = leg_frame(u, ka)
        eh = np.cross(n, ka)
        S3 = S4[k] - robot.l3 * u
        first = None if k < 3 else LP
        for d in np.eye(3):
            react_force(first, cyl, S1[k], d)
        react_moment(first, cyl, eh)
        act_cols.append(add([(pis, 'F', S3, u), (cyl, 'F', S3, -u)]))
        for d in (n, w):
            react_force(cyl, pis, S3, d)
        for m in np.eye(3):
            react_moment(cyl, pis, m)
        if k < 3:
            for d in np.eye(3):
                react_force(pis, LP, S4[k], d)
            react_moment(pis, LP, eh)
        else:
            for d in np.eye(3):
                react_force(pis, UP, S4[k], d)
            load(LP, S1[k], robot.m1 * g)
        load(cyl, S1[k] + 0.5 * robot.l2 * u, robot.m2 * g)
        load(pis, S4[k] - 0.5 * robot.l3 * u, robot.m3 * g)
    for d in np.eye(3):
        react_force(LP, UP, H, d)
    if robot.lower_first_axis == 'vertical':
        lock_col = react_moment(None, LP, EZ)
    load(LP, G, robot.mp_lower * g)
    Q = orientation(x[3:])
    load(UP, H + Q @ np.asarray(robot.com, dtype=float), robot.mp_upper * g)
    for mass, at in robot.payload_points:
        load(UP, H + Q @ np.asarray(at, dtype=float), mass * g)

    A = np.zeros((6 * nb, len(cols)))
    for j, pairs in enumerate(cols):
        for body, kind, p, vec in pairs:
            if kind == 'F':
                A[6 * body:6 * body + 3, j] += vec
                A[6 * body + 3:6 * body + 6, j] += np.cross(p, vec)
            else:
                A[6 * body + 3:6 * body + 6, j] += vec
    y, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    residual = float(np.linalg.norm(A @ y - rhs))
    U, s, Vt = np.linalg.svd(A)
    tol = s[0] * max(A.shape) * np.finfo(float).eps
    rank = int((s > tol).sum())
    null = Vt[rank:]
    act_null = float(np.abs(null[:, act_cols]).max()) if null.size else 0.0
    tau = float(y[lock_col]) if lock_col is not None else 0.0
    return StaticsResult(y[act_cols], tau, residual, act_null, rank, len(cols))


# ------------------------------------------------------------------------------------------
# twist Jacobian by small rotations (for conditioning checks)

def rotation_vector_matrix(theta) -> np.ndarray:
    """Rodrigues: rotation by |theta| about theta / |theta|."""
    theta = np.asarray(theta, dtype=float)
    a = math.sqrt(float(theta @ theta))
    if a == 0.0:
        return np.eye(3)
    k = theta / a
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(a) * K + (1.0 - math.cos(a)) * (K @ K)


def displacements_GQ(robot: RefRobot, G, Q) -> np.ndarray:
    """lambda at centre G and upper-platform orientation matrix Q."""
    G = np.asarray(G, dtype=float)
    H = G + robot.h * EZ
    L = np.zeros(6)
    for k, a in enumerate(AZ):
        base = robot.R * np.array([math.cos(a), math.sin(a), 0.0])
        plat = robot.r * np.array([math.cos(a + robot.nu), math.sin(a + robot.nu), 0.0])
        s1, s4 = (base, G + plat) if k < 3 else (G + base, H + Q @ plat)
        L[k] = np.linalg.norm(s4 - s1)
    return L - home_length(robot)


def twist_jacobian(robot: RefRobot, G, Q, step: float = HX) -> np.ndarray:
    """d lambda / d (G, theta) with Q -> Rot(theta) Q (theta in the base frame)."""
    J = np.zeros((6, 6))
    for k in range(6):
        vals = []
        for o in OFFSETS:
            dG = np.zeros(3)
            th = np.zeros(3)
            if k < 3:
                dG[k] = o * step
            else:
                th[k - 3] = o * step
            vals.append(displacements_GQ(robot, np.asarray(G) + dG,
                                         rotation_vector_matrix(th) @ Q))
        J[:, k] = d1(vals, step)
    return J


# ------------------------------------------------------------------------------------------
# parameter sets the physics tests run on (package parameter names -> values)

CASES = {
    # the paper's robot, inertia about the joint ends (default reading)
    'joint': {},
    # same tensors read as central
    'com': {'inertia.reference': 'com'},
    # U-joint crosses with mass and inertia
    'cross': {'inertia.cross_mass': 0.4, 'inertia.cross_diagonal': [0.02, 0.03, 0.04]},
    # unequal transverse leg inertias, anisotropic platform: frame mix-ups show here
    'asymmetric': {'inertia.reference': 'com', 'inertia.cylinder_diagonal': [0.1, 0.3, 0.25],
                   'inertia.piston_diagonal': [0.2, 0.15, 0.08],
                   'inertia.upper_platform_diagonal': [0.5, 0.7, 1.1],
                   'inertia.cross_mass': 0.3, 'inertia.cross_diagonal': [0.01, 0.02, 0.025]},
    # other geometry and masses, gravity off the vertical (wall-ish mounting)
    'geometry': {'geometry.module_height': 0.85, 'geometry.joint_offset_angle': 0.6,
                 'geometry.base_radius': 0.55, 'geometry.platform_radius': 0.22,
                 'geometry.cylinder_length': 1.1, 'geometry.piston_length': 0.55,
                 'gravity': [0.8, -0.4, -9.7], 'inertia.lower_platform_mass': 3.0,
                 'inertia.upper_platform_mass': 4.0},
    # Tsai-style lower module: tangential first axes hold the yaw (no lock moment)
    'tangential': {'geometry.lower_first_axis': 'tangential', 'inertia.cross_mass': 0.4,
                   'inertia.cross_diagonal': [0.02, 0.03, 0.04]},
}


def payload_parameters(mass, com, central_diagonal, rotation_vector) -> dict:
    """Package parameters of an upper platform (with payload) built as a body: its central
    tensor R diag(central_diagonal) R^T (R a rotation by ``rotation_vector``) moved to H by the
    parallel-axis rule, so every such set is physically consistent."""
    R = rotation_vector_matrix(rotation_vector)
    c = np.asarray(com, dtype=float)
    J_H = R @ np.diag(central_diagonal) @ R.T + mass * ((c @ c) * np.eye(3) - np.outer(c, c))
    return {'inertia.upper_platform_mass': float(mass),
            'inertia.upper_platform_com': [float(v) for v in c],
            'inertia.upper_platform_diagonal': [float(J_H[i, i]) for i in range(3)],
            'inertia.upper_platform_products': [float(J_H[0, 1]), float(J_H[0, 2]),
                                                float(J_H[1, 2])]}


# a payload off H with a full tensor (products of inertia), on legs with crosses
PAYLOAD = payload_parameters(6.5, (0.04, -0.03, 0.06), (0.5, 0.7, 1.1), (0.3, -0.2, 0.5))
CASES['payload'] = {**PAYLOAD, 'inertia.cross_mass': 0.4,
                    'inertia.cross_diagonal': [0.02, 0.03, 0.04]}
