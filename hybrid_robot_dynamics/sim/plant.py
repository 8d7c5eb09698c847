"""The simulated robot: a MuJoCo plant you reset to a pose and step with six actuator forces.

Conventions are the library's (:mod:`hybrid_robot_dynamics.kinematics`): base frame z up, SI
units, legs A..F, quaternions (x, y, z, w), actuator displacement lambda = 0 at home and > 0
longer, force f > 0 pushes the leg longer, lock torque = the moment about +z applied to the
lower platform (what the translation lock would exert).

* :class:`Plant` -- ``reset`` to a platform state (the joint angles follow from the library's
  kinematics, not from a solver; the leg joint rates from the loop constraints' Jacobian),
  ``step`` one physics step with six forces held over it, ``advance`` a control period,
  ``run`` a sequence of per-step forces, ``run_function`` forces of a function evaluated at
  every step's midpoint; read-outs ``actuators``, ``platforms``,
  ``residual``, ``leg_points``. A non-finite, wrongly shaped or absurd (beyond
  :data:`MAX_FORCE`) force is refused with a
  :class:`~hybrid_robot_dynamics.errors.StateError` and the plant keeps its state; a
  divergence (non-finite state, loop-closure residual above ``sim.max_residual_m``) stops
  the stepping and sets :attr:`Plant.diverged` to the reason. A stroke that reaches an end of
  its cylinder (-l1 or l2 - l1) stops there, as on a real cylinder; the plant goes on, and
  reports it: :attr:`Plant.end_stop` (the first since the reset, naming the leg, the end,
  the stroke and the time), :meth:`Plant.end_stops` (the legs at a stop now),
  :attr:`Plant.end_stop_hits`.
* :func:`plant_inverse_dynamics` -- MuJoCo's own inverse dynamics of the plant along a
  platform trajectory: its mass matrix, bias forces and loop-constraint Jacobian ``efc_J``
  solved for the six actuator forces (and, without the translation lock, the yaw moment the
  lower platform needs). It shares no formula with the library.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from ..dynamics import PlatformState
from ..errors import StateError
from ..kinematics import joint_positions, quaternion_to_matrix
from ..model import LEG_NAMES, RobotModel
from .builder import PlantLayout, SimSettings, build, sim_settings

_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
_LIMIT_JOINT = int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)
RESET_STROKE_TOLERANCE_M = 1e-6
"""A reset pose may put a stroke this far beyond an end of its cylinder (round-off, or a
robot resting on its stop), not further."""
CHECK_EVERY = 10
"""The state's finiteness and the loop-closure residual (against ``sim.max_residual_m``) are
checked every this many steps."""


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def two_axis_angles(M: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Angles (q1, q2) with ``M = Rot(a, q1) Rot(b, q2)`` for perpendicular unit axes a, b."""
    v = M @ b
    q1 = math.atan2(float(a @ np.cross(b, v)), float(b @ v))
    N = _rot(a, -q1) @ M
    y = N @ a
    q2 = math.atan2(float(b @ np.cross(a, y)), float(a @ y))
    return q1, q2


MAX_FORCE = 1e9
"""Largest force (N) or lock torque (N m) magnitude the plant takes; beyond it MuJoCo's own
bound (1e10) would zero the control and warn."""

_WARNINGS: list[str] = []


def _collect_warning(text) -> None:
    """MuJoCo's warnings, kept (bounded) instead of written to a MUJOCO_LOG.TXT in the
    current directory; a plant's divergence reason quotes the newest."""
    _WARNINGS.append(' '.join(str(text).split())[:200])
    del _WARNINGS[:-10]


def _install_warning_handler() -> None:
    """Route MuJoCo's warnings to :func:`_collect_warning`, unless the process has installed
    its own handler (a node logging them, say)."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_collect_warning)


def _as_vector(name: str, value: Any, n: int, bound: float | None = None) -> np.ndarray:
    """``value`` as a finite float vector of length n (each |x| <= bound if given), else a
    StateError naming it."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise StateError(name, value, f'expected {n} numbers') from None
    if arr.shape != (n,):
        raise StateError(name, value, f'expected {n} numbers, got shape {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise StateError(name, value, 'must be finite (NaN or inf refused)')
    if bound is not None and np.any(np.abs(arr) > bound):
        raise StateError(name, value, f'beyond +-{bound:g}')
    return arr


class Plant:
    """The robot in MuJoCo (see :mod:`.builder` for its structure).

    ``Plant(model, sim=None)``: ``model`` a :class:`RobotModel`; ``sim`` the ``sim.*``
    parameters (a mapping of overrides on the declared defaults, or :class:`SimSettings`).
    After construction the plant is at rest at home (G = (0, 0, h), Q = I), time 0.
    """

    def __init__(self, model: RobotModel, sim: Mapping[str, Any] | SimSettings | None = None):
        _install_warning_handler()
        self.model = model
        self.settings: SimSettings = sim_settings(sim)
        self.mj_model, self.layout = build(model, self.settings)
        self.mj_data = mujoco.MjData(self.mj_model)
        lay: PlantLayout = self.layout
        self._act = lay.actuators
        if not np.array_equal(self._act, np.arange(6)):  # pragma: no cover - built so
            raise RuntimeError('actuators are not the first six controls')
        self._ctrl = self.mj_data.ctrl[:6]  # a view: writing it sets the motor forces
        self._slide_q = lay.slide_qpos
        self._slide_d = lay.slide_dof
        self._sites = lay.site_pairs
        self._base_joints = np.array([
            mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_JOINT, f'{leg}_k')
            for leg in LEG_NAMES])
        self._lock_torque = 0.0
        self._closure_rows = lay.closure_rows
        self._leg_of_joint = {int(j): leg for j, leg in zip(lay.slide_joints, LEG_NAMES)}
        self.diverged: str | None = None
        self.end_stop: str | None = None
        """The first end stop reached since the reset: leg, end, stroke and time (None: none).
        Reaching a stop is a fault of the motion, not of the simulation, which goes on."""
        self.end_stop_hits = 0
        """Steps since the reset that began with a leg at a stop after one that did not."""
        self.at_end_stop = False
        """A leg was at an end stop at the start of the last step."""
        self.steps = 0
        self.reset((0.0, 0.0, model.h), (0.0, 0.0, 0.0, 1.0))

    # ------------------------------------------------------------------ state
    @property
    def dt(self) -> float:
        """Physics time step, s."""
        return float(self.mj_model.opt.timestep)

    @property
    def time(self) -> float:
        """Simulated time since the last reset, s."""
        return float(self.mj_data.time)

    @property
    def applied_force(self) -> np.ndarray:
        """The six forces applied over the last step (N, A..F), a copy."""
        return self._ctrl.copy()

    @property
    def applied_lock_torque(self) -> float:
        """The lock torque applied over the last step, N m."""
        return self._lock_torque

    def reset(self, position, quaternion, velocity=(0.0, 0.0, 0.0),
              angular_velocity=(0.0, 0.0, 0.0), time: float = 0.0) -> None:
        """Put the robot at G = ``position`` (3,) m with ``q_base_upper`` = ``quaternion``
        (4,) (x, y, z, w), moving with G_dot = ``velocity`` (3,) m/s and the upper
        platform's ``angular_velocity`` omega (3,) rad/s (base frame); lower platform yaw 0.

        Joint angles come from the library's kinematics (leg axes, the U joints' frames);
        the legs' joint rates solve the loop constraints' velocity equations. Clears a
        divergence, the end stops reached, the applied forces and the time. Raises
        :class:`StateError` for a malformed state, or a pose that puts a stroke outside its
        cylinder (nothing changes then).
        """
        G = _as_vector('position', position, 3)
        q = _as_vector('quaternion', quaternion, 4)
        Gd = _as_vector('velocity', velocity, 3)
        w = _as_vector('angular_velocity', angular_velocity, 3)
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-6:
            raise StateError('quaternion', list(quaternion), f'norm {norm:.9g} is not 1')
        q = q / norm
        m, d = self.mj_model, self.mj_data
        qpos = self._pose_qpos(G, q)
        lo, hi = self.layout.stroke_range
        lam = qpos[self._slide_q]
        tol = RESET_STROKE_TOLERANCE_M
        out = np.nonzero(~((lam >= lo - tol) & (lam <= hi + tol)))[0]
        if out.size:
            i = int(out[0])
            raise StateError('position', list(position),
                             f'puts the stroke of leg {LEG_NAMES[i]} at {lam[i]:.6g} m, outside '
                             f'its cylinder [{lo:.6g}, {hi:.6g}] m', leg=LEG_NAMES[i])
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        d.time = float(time)
        self._set_qvel(Gd, w, q)
        self._lock_torque = 0.0
        d.ctrl[:] = 0.0
        d.xfrc_applied[:] = 0.0
        self.diverged = None
        self.end_stop = None
        self.end_stop_hits = 0
        self.at_end_stop = False
        self.steps = 0
        mujoco.mj_forward(m, d)

    def _pose_qpos(self, G: np.ndarray, q_xyzw: np.ndarray) -> np.ndarray:
        model, lay = self.model, self.layout
        Q = quaternion_to_matrix(q_xyzw[None])[0]
        S1, S4 = joint_positions(model, G[None], Q[None])
        S1, S4 = S1[0], S4[0]
        qpos = np.array(self.mj_model.qpos0, dtype=float)
        home = np.array([0.0, 0.0, model.h])
        if lay.translation_lock:
            qpos[lay.lower_qpos:lay.lower_qpos + 3] = G - home
        else:
            qpos[lay.lower_qpos:lay.lower_qpos + 3] = G
            qpos[lay.lower_qpos + 3:lay.lower_qpos + 7] = (1.0, 0.0, 0.0, 0.0)
        qpos[lay.upper_qpos:lay.upper_qpos + 4] = (q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2])
        ey = np.array([0.0, 1.0, 0.0])
        for i in range(6):
            d = S4[i] - S1[i]
            L = float(np.linalg.norm(d))
            u = d / L
            k = lay.first_axes[i]
            n = np.cross(k, u)
            n /= np.linalg.norm(n)
            Rc = np.column_stack([u, n, np.cross(u, n)])
            R0 = lay.home_cylinder[i]
            q1, q2 = two_axis_angles(R0.T @ Rc, R0.T @ k, ey)
            qpos[lay.base_qpos[i, 0]] = q1
            qpos[lay.base_qpos[i, 1]] = q2
            qpos[lay.slide_qpos[i]] = L - model.L0
            if lay.link_qpos is not None and i < 3:
                Rp = Rc @ (R0.T @ lay.piston_home[i])  # piston frame now
                # link = Rp Rp_home^T Rot(n0, a) Rot(k, b) must equal the platform (identity)
                M = lay.piston_home[i] @ Rp.T
                a, b = two_axis_angles(M, R0[:, 1], k)
                qpos[lay.link_qpos[i, 0]] = a
                qpos[lay.link_qpos[i, 1]] = b
        return qpos

    def _platform_dofs(self) -> np.ndarray:
        lay = self.layout
        n = 3 if lay.translation_lock else 6
        return np.r_[np.arange(lay.lower_dof, lay.lower_dof + n),
                     np.arange(lay.upper_dof, lay.upper_dof + 3)]

    def _platform_rates(self, Gd, w, q_xyzw) -> np.ndarray:
        Q = quaternion_to_matrix(np.asarray(q_xyzw)[None])[0]
        lower = Gd if self.layout.translation_lock else np.r_[Gd, 0.0, 0.0, 0.0]
        return np.r_[lower, Q.T @ w]  # ball: angular velocity in the platform frame

    def _closure_jacobian(self) -> np.ndarray:
        """Rows of the loop closures (positions of every S4 pair, orientations of welds)."""
        m, d = self.mj_model, self.mj_data
        rows = []
        jp1, jr1 = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        jp2, jr2 = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        for (s1, s2), weld in zip(self._sites, self.layout.welded):
            mujoco.mj_jacSite(m, d, jp1, jr1, int(s1))
            mujoco.mj_jacSite(m, d, jp2, jr2, int(s2))
            rows.append(jp1 - jp2)
            if weld:
                rows.append(jr1 - jr2)
        return np.vstack(rows)

    def _closure_bias(self) -> np.ndarray:
        """J_dot qdot of the closure rows: the relative accelerations at qacc = 0."""
        m, d = self.mj_model, self.mj_data
        saved = d.qacc.copy()
        d.qacc[:] = 0.0
        mujoco.mj_rnePostConstraint(m, d)
        a1, a2 = np.zeros(6), np.zeros(6)
        out = []
        for (s1, s2), weld in zip(self._sites, self.layout.welded):
            mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_SITE, int(s1), a1, 0)
            mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_SITE, int(s2), a2, 0)
            out.append(a1[3:] - a2[3:])
            if weld:
                out.append(a1[:3] - a2[:3])
        d.qacc[:] = saved
        return np.concatenate(out)

    def _set_qvel(self, Gd, w, q_xyzw) -> None:
        m, d = self.mj_model, self.mj_data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        known = self._platform_dofs()
        unknown = np.setdiff1d(np.arange(m.nv), known)
        qk = self._platform_rates(Gd, w, q_xyzw)
        J = self._closure_jacobian()
        qu = np.linalg.lstsq(J[:, unknown], -J[:, known] @ qk, rcond=None)[0]
        d.qvel[known] = qk
        d.qvel[unknown] = qu

    def set_acceleration(self, G_ddot, angular_acceleration) -> np.ndarray:
        """Generalised accelerations (nv,) consistent with the loop closures for platform
        accelerations G_ddot (3,) and eps (3,) (base frame) at the current state."""
        m, d = self.mj_model, self.mj_data
        mujoco.mj_forward(m, d)
        q_xyzw = self.platforms()[1]
        Q = quaternion_to_matrix(q_xyzw[None])[0]
        known = self._platform_dofs()
        unknown = np.setdiff1d(np.arange(m.nv), known)
        lower = np.asarray(G_ddot, float)
        if not self.layout.translation_lock:
            lower = np.r_[lower, 0.0, 0.0, 0.0]
        # the ball joint's rate is Q^T omega (lower platform not turning): its derivative is
        # Q^T eps (the omega x omega term vanishes)
        ak = np.r_[lower, Q.T @ np.asarray(angular_acceleration, float)]
        J = self._closure_jacobian()
        bias = self._closure_bias()
        au = np.linalg.lstsq(J[:, unknown], -J[:, known] @ ak - bias, rcond=None)[0]
        qacc = np.zeros(m.nv)
        qacc[known] = ak
        qacc[unknown] = au
        return qacc

    # ------------------------------------------------------------------ stepping
    def step(self, force, lock_torque: float = 0.0) -> bool:
        """One physics step with ``force`` (6,) N (A..F) and ``lock_torque`` (N m about +z on
        the lower platform) held over it. Returns False (and does nothing) once diverged.

        Raises :class:`StateError` naming the value for a force that is not six finite
        numbers or a non-finite lock torque; the plant keeps its last good state.
        """
        f = _as_vector('force', force, 6, MAX_FORCE)
        tau = _as_vector('lock_torque', [lock_torque], 1, MAX_FORCE)[0]
        return self._step_checked(f, tau)

    def _step_checked(self, f: np.ndarray, tau: float) -> bool:
        if self.diverged is not None:
            return False
        d = self.mj_data
        self._ctrl[:] = f
        if tau != self._lock_torque:
            d.xfrc_applied[self.layout.lower_body, 5] = tau
            self._lock_torque = float(tau)
        mujoco.mj_step(self.mj_model, d)
        self.steps += 1
        # rows beyond the closures' are end stops (limits add a row only when reached); the
        # rows are those of the state the step began from, so a stop reached at the end of a
        # step shows at the next
        if d.nefc != self._closure_rows:
            self._note_end_stop()
        elif self.at_end_stop:
            self.at_end_stop = False
        # every CHECK_EVERY steps: a non-finite state stays non-finite, so nothing is missed;
        # the residual is that of the positions MuJoCo computed at the start of the step
        if self.steps % CHECK_EVERY == 0:
            if not (math.isfinite(d.qvel.sum()) and math.isfinite(d.qpos.sum())) \
                    or d.warning[_BADQACC].number:
                last = f' (MuJoCo: {_WARNINGS[-1]})' if _WARNINGS else ''
                self.diverged = f'non-finite state at t = {d.time:.6g} s{last}'
                return False
            return self._check_residual()
        return True

    def _note_end_stop(self) -> None:
        if not self.at_end_stop:
            self.at_end_stop = True
            self.end_stop_hits += 1
        if self.end_stop is None:
            stops = self.end_stops()
            if stops:
                lo, hi = self.layout.stroke_range
                t = self.mj_data.time - self.dt
                self.end_stop = '; '.join(
                    f'leg {leg} at the {end} end of its cylinder (stroke {lam:.6g} m, range '
                    f'[{lo:.6g}, {hi:.6g}] m)' for leg, end, lam in stops) + f' at t = {t:.6g} s'

    def end_stops(self) -> list[tuple[str, str, float]]:
        """The legs at an end stop at the start of the last step: (leg, ``'lower'`` or
        ``'upper'``, stroke lambda m now), legs in order A..F; empty when none."""
        d = self.mj_data
        n = d.nefc
        if n == self._closure_rows:
            return []
        kinds = d.efc_type[self._closure_rows:n]
        ids = d.efc_id[self._closure_rows:n]
        legs = sorted({self._leg_of_joint[int(j)] for k, j in zip(kinds, ids)
                       if int(k) == _LIMIT_JOINT and int(j) in self._leg_of_joint})
        lo, hi = self.layout.stroke_range
        out = []
        for leg in legs:
            lam = float(d.qpos[self._slide_q[LEG_NAMES.index(leg)]])
            out.append((leg, 'lower' if lam < 0.5 * (lo + hi) else 'upper', lam))
        return out

    def _check_residual(self) -> bool:
        d = self.mj_data
        xp = d.site_xpos
        res = float(np.max(np.linalg.norm(xp[self._sites[:, 0]] - xp[self._sites[:, 1]],
                                          axis=1)))
        if not res <= self.settings.max_residual_m:
            self.diverged = (f'loop-closure residual {res:.3g} m above sim.max_residual_m '
                             f'{self.settings.max_residual_m:g} m at t = {d.time:.6g} s')
            return False
        return True

    def advance(self, force, n_steps: int | None = None, lock_torque: float = 0.0) -> int:
        """Hold ``force`` (6,) for ``n_steps`` physics steps (default: one control period,
        ``sim.control_period_s``). Returns the number of steps taken (fewer on divergence).
        """
        f = _as_vector('force', force, 6, MAX_FORCE)
        tau = _as_vector('lock_torque', [lock_torque], 1, MAX_FORCE)[0]
        n = self.settings.steps_per_control if n_steps is None else int(n_steps)
        for i in range(n):
            if not self._step_checked(f, tau):
                return i
        return n

    def run(self, forces, lock_torques=None) -> int:
        """One physics step per row of ``forces`` (N, 6), with ``lock_torques`` (N,) (default
        0). Every value is checked before the first step. Returns the steps taken."""
        F = np.asarray(forces, dtype=float)
        if F.ndim != 2 or F.shape[1] != 6:
            raise StateError('forces', f'shape {F.shape}', 'expected shape (N, 6)')
        T = np.zeros(len(F)) if lock_torques is None else np.asarray(lock_torques, float)
        if T.shape != (len(F),):
            raise StateError('lock_torques', f'shape {T.shape}', f'expected ({len(F)},)')
        with np.errstate(invalid='ignore'):
            bad = ~(np.abs(F) <= MAX_FORCE).all(axis=1) | ~(np.abs(T) <= MAX_FORCE)
        if bad.any():
            i = int(np.argmax(bad))
            raise StateError('forces', F[i].tolist() + [float(T[i])],
                             f'row {i} is not finite or beyond +-{MAX_FORCE:g} (refused)')
        for i in range(len(F)):
            if not self._step_checked(F[i], T[i]):
                return i
        return len(F)

    def run_function(self, force_fn, n_steps: int) -> int:
        """``n_steps`` physics steps, each with the force of ``force_fn(t_mid)`` at the step's
        midpoint t_mid (s): ``force_fn`` returns six forces, or (six forces, lock torque).
        Every value is checked as :meth:`step` does. Returns the steps taken."""
        dt = self.dt
        for i in range(int(n_steps)):
            out = force_fn(self.time + 0.5 * dt)
            if isinstance(out, tuple) and len(out) == 2:
                f, tau = out
            else:
                f, tau = out, 0.0
            if not self.step(f, tau):
                return i
        return int(n_steps)

    # ------------------------------------------------------------------ read-outs
    def actuators(self) -> tuple[np.ndarray, np.ndarray]:
        """(lambda (6,) m, v (6,) m/s), legs A..F, the library's convention."""
        d = self.mj_data
        return d.qpos[self._slide_q].copy(), d.qvel[self._slide_d].copy()

    def platforms(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(G (3,) m, q_base_upper (4,) x, y, z, w, lower-platform yaw rad)."""
        d, lay = self.mj_data, self.layout
        a = lay.lower_qpos
        if lay.translation_lock:
            G = d.qpos[a:a + 3] + np.array([0.0, 0.0, self.model.h])
            q_lower = np.array([1.0, 0.0, 0.0, 0.0])
        else:
            G = d.qpos[a:a + 3].copy()
            q_lower = d.qpos[a + 3:a + 7] / np.linalg.norm(d.qpos[a + 3:a + 7])
        q_rel = d.qpos[lay.upper_qpos:lay.upper_qpos + 4]
        q = np.empty(4)
        mujoco.mju_mulQuat(q, q_lower, q_rel / np.linalg.norm(q_rel))
        w, x, y, z = q_lower
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return G, np.array([q[1], q[2], q[3], q[0]]), yaw

    def residual(self) -> float:
        """Largest loop-closure position residual |S4 on the leg - S4 on the platform|, m."""
        m, d = self.mj_model, self.mj_data
        mujoco.mj_kinematics(m, d)
        xp = d.site_xpos
        return float(np.max(np.linalg.norm(xp[self._sites[:, 0]] - xp[self._sites[:, 1]],
                                           axis=1)))

    def leg_points(self) -> tuple[np.ndarray, np.ndarray]:
        """S1 (6, 3) and S4 (6, 3) of the legs as simulated (S4 on the piston), base frame, m
        (for markers). Current to the last step."""
        m, d = self.mj_model, self.mj_data
        mujoco.mj_kinematics(m, d)
        S4 = d.site_xpos[self._sites[:, 0]].copy()
        S1 = d.xanchor[self._base_joints].copy()
        return S1, S4


@dataclass(frozen=True)
class PlantInverseResult:
    """MuJoCo's inverse dynamics of the plant for N samples: ``force`` (N, 6) N (A..F),
    ``lock_torque`` (N,) N m (zero with the translation lock), ``residual`` (N,) m the
    loop-closure position residual at each sample's pose, ``constraint_rate`` (N,) m/s the
    largest closure-velocity residual, ``unbalanced`` (N,) the largest generalised force
    (N or N m) the solved forces leave unbalanced (0 to round-off: the plant can follow the
    motion with these forces). Without the lock, a lower module whose legs hold the yaw
    (``geometry.lower_first_axis: tangential``) needs no yaw moment: it is 0, not solved."""

    force: np.ndarray
    lock_torque: np.ndarray
    residual: np.ndarray
    constraint_rate: np.ndarray
    unbalanced: np.ndarray


def plant_inverse_dynamics(model: RobotModel, state: PlatformState,
                           sim: Mapping[str, Any] | SimSettings | None = None,
                           plant: Plant | None = None) -> PlantInverseResult:
    """Actuator forces (and, without the lock, the yaw moment on the lower platform) that the
    MuJoCo plant needs to follow ``state``.

    At each sample the plant is put at the pose and rates (:meth:`Plant.reset`), the legs'
    joint accelerations follow from the closures, and ``M qacc + qfrc_bias - qfrc_passive
    = B f + J_c^T lambda_c (+ e_yaw tau)`` is solved with MuJoCo's mass matrix, bias forces
    and equality rows of ``efc_J`` for f, the constraint forces lambda_c and tau.
    """
    plant = plant if plant is not None else Plant(model, sim)
    m, d, lay = plant.mj_model, plant.mj_data, plant.layout
    n = len(state)
    force = np.empty((n, 6))
    tau = np.zeros(n)
    res = np.empty(n)
    rate = np.empty(n)
    M = np.zeros((m.nv, m.nv))
    B = np.zeros((m.nv, 6))
    B[lay.slide_dof, np.arange(6)] = 1.0
    jr = np.zeros((3, m.nv))
    unbalanced = np.empty(n)
    yaw_free = None
    for i in range(n):
        plant.reset(state.position[i], state.quaternion[i], state.velocity[i],
                    state.angular_velocity[i])
        qacc = plant.set_acceleration(state.acceleration[i], state.angular_acceleration[i])
        d.qacc[:] = qacc
        mujoco.mj_forward(m, d)  # M, bias forces, efc_J at this state (qacc is ours)
        res[i] = plant.residual()
        Jc = plant._closure_jacobian()
        rate[i] = float(np.max(np.abs(Jc @ d.qvel)))
        mujoco.mj_fullM(m, d, M)
        rhs = M @ qacc + d.qfrc_bias - d.qfrc_passive
        nefc = d.nefc
        efc_J = np.array(d.efc_J).reshape(nefc, m.nv)
        cols = [B, efc_J.T]
        if not lay.translation_lock:
            mujoco.mj_jacBody(m, d, None, jr, lay.lower_body)
            cols.append(jr[2:3].T)  # moment about +z on the lower platform
        A = np.hstack(cols)
        if yaw_free is None and not lay.translation_lock:
            # is the yaw moment an unknown of its own, or do the legs hold the yaw (its
            # column already in the span of the actuator and constraint columns)?
            yaw_free = np.linalg.matrix_rank(A) > np.linalg.matrix_rank(A[:, :-1])
        if not lay.translation_lock and not yaw_free:
            A = A[:, :-1]
        x = np.linalg.lstsq(A, rhs, rcond=None)[0]
        unbalanced[i] = float(np.max(np.abs(A @ x - rhs)))
        force[i] = x[:6]
        if yaw_free:
            tau[i] = x[-1]
    return PlantInverseResult(force, tau, res, rate, unbalanced)
