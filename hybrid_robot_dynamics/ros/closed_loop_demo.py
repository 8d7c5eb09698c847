"""``make demo``'s closed loop over DDS: setpoints -> ``inverse_dynamics`` -> controller ->
simulated robot -> measured states -> controller, four installed executables in four processes.

Run it in the ROS environment (``source scripts/env.sh`` after ``make build``)::

    python -m hybrid_robot_dynamics.ros.closed_loop_demo [--out out] [--real-time]
        [--duration 3.0] [--scenario general]

Two passes with the same gains (the controller's defaults): feedforward plus PD, then PD only
(``feedforward:=false``). Each pass starts ``hybrid_robot_sim``, ``inverse_dynamics_node`` and
``actuator_controller`` (all with the installed ``config/hybrid_robot.yaml``), then
``setpoint_publisher`` (one pass at 1 kHz, waiting for the node's subscription), records
``actuator_states``, ``joint_states`` and ``platform_poses`` for ``--duration`` s of the
motion, and stops the four with SIGINT. It prints both runs' errors side by side and writes
``closed_loop.png`` (stroke and platform errors over time).

The errors are measured against the motion itself, not against the controller's view: a state
stamped t is compared with the scenario at t - t0 (t0 = the first setpoint's stamp): G's
distance, the angle of Q_ref^T Q, and max |lambda - lambda_ref| with lambda_ref from the
library's kinematics at the reference pose.

By default the loop runs in **lockstep** (``sim.lockstep:=true``, the controller's
``lockstep:=true``, the setpoint publisher on ``use_sim_time``): on a small shared machine the four
Python processes cannot be relied on to hold a 1 kHz real-time loop, and lockstep makes the run
deterministic. ``--real-time`` runs
the same on the wall clock.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from .isolation import isolate

PKG = 'hybrid_robot_dynamics'
RATE_HZ = 1000.0


def installed(name: str) -> pathlib.Path:
    """The installed executable ``name``, found as ``ros2 run`` finds it."""
    from .runtime import installed_executable
    return installed_executable(name, 'closed_loop_demo')


def installed_params() -> pathlib.Path:
    from ament_index_python.packages import get_package_share_directory
    return pathlib.Path(get_package_share_directory(PKG)) / 'config' / 'hybrid_robot.yaml'


# -- errors against the motion ---------------------------------------------------------------

@dataclass
class Errors:
    """Tracking errors of one run along the motion (arrays over the recorded states)."""

    t: np.ndarray  # s since the first setpoint
    stroke: np.ndarray  # (N, 6) lambda - lambda_ref, m
    position: np.ndarray  # (M,) |G - G_ref|, m
    orientation: np.ndarray  # (M,) angle of Q_ref^T Q, rad
    t_pose: np.ndarray

    def summary(self) -> dict[str, float]:
        return {'max_stroke_error_m': float(np.max(np.abs(self.stroke))),
                'max_position_error_m': float(np.max(self.position)),
                'max_orientation_error_rad': float(np.max(self.orientation)),
                'states': len(self.t)}


def tracking_errors(model, scenario: str, t_js, lam, t_pose, G, q) -> Errors:
    """Errors of measured strokes ``lam`` (N, 6) at ``t_js`` and poses ``G`` (M, 3), ``q``
    (M, 4, x y z w) at ``t_pose`` (s since the motion's start) against the scenario."""
    from ..kinematics import displacements, quaternion_to_matrix
    from ..trajectories import scenario_state
    t_js = np.asarray(t_js, dtype=float)
    ref = scenario_state(scenario, t_js, model.h)
    lam_ref = displacements(model, ref.position, quaternion_to_matrix(ref.quaternion))
    t_pose = np.asarray(t_pose, dtype=float)
    refp = scenario_state(scenario, t_pose, model.h)
    dG = np.linalg.norm(np.asarray(G) - refp.position, axis=1)
    # angle of q_ref^-1 q: 2 atan2(|vec|, |w|) of the relative quaternion
    qr = refp.quaternion
    q = np.asarray(q, dtype=float)
    w = np.sum(qr * q, axis=1)
    vec = (qr[:, 3:4] * q[:, :3] - q[:, 3:4] * qr[:, :3]
           - np.cross(qr[:, :3], q[:, :3]))
    ang = 2.0 * np.arctan2(np.linalg.norm(vec, axis=1), np.abs(w))
    return Errors(t_js, np.asarray(lam) - lam_ref, dG, ang, t_pose)


# -- one pass ---------------------------------------------------------------------------------

@dataclass
class Run:
    """What one pass recorded (stamps in ns) and the wall time of the motion."""

    ref_ns: np.ndarray
    js_ns: np.ndarray
    lam: np.ndarray
    pose_ns: np.ndarray
    G: np.ndarray
    q: np.ndarray
    wall_s: float
    steps: int
    lower_yaw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """The lower platform's yaw (rad) at ``pose_ns``."""

    def errors(self, model, scenario: str, duration: float) -> Errors:
        t0 = self.ref_ns[0]
        tj = (self.js_ns - t0) * 1e-9
        tp = (self.pose_ns - t0) * 1e-9
        mj = (tj >= 0) & (tj <= duration + 1e-9)
        mp = (tp >= 0) & (tp <= duration + 1e-9)
        return tracking_errors(model, scenario, tj[mj], self.lam[mj], tp[mp], self.G[mp],
                               self.q[mp])


class Listener:
    """rclpy in this process: raw subscriptions to the loop's topics (bytes appended, decoded
    after the run, so that the listener keeps up with a fast lockstep loop)."""

    def __init__(self, name: str = 'closed_loop_listener', poses: bool = True):
        import rclpy
        from geometry_msgs.msg import PoseArray
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        from .. import interface as itf
        from .runtime import BackgroundSpin

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(args=[name], context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.lock = threading.Lock()
        self.data: dict[str, list] = {}
        depth = 20000
        self.subs = []
        topics = [(itf.ACTUATOR_STATES, JointState), (itf.JOINT_STATES, JointState)]
        if poses:
            topics.append((itf.PLATFORM_POSES, PoseArray))
        self.data[itf.PLATFORM_POSES.name] = []
        for topic, mtype in topics:
            self.data[topic.name] = []
            self.subs.append(self.node.create_subscription(
                mtype, topic.name, self._cb(topic.name), depth, raw=True))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.spinner = BackgroundSpin(self.executor, period_s=0.01)

    def _cb(self, key):
        box = self.data[key]
        lock = self.lock

        def cb(raw):
            t = time.monotonic()
            with lock:
                box.append((t, raw))
        return cb

    def count(self, key: str) -> int:
        with self.lock:
            return len(self.data[key])

    def reset(self) -> None:
        with self.lock:
            for v in self.data.values():
                v.clear()

    def take(self) -> dict[str, list]:
        with self.lock:
            out = {k: list(v) for k, v in self.data.items()}
        return out

    def close(self) -> None:
        self.spinner.stop()
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def decode(taken: dict[str, list]) -> dict:
    """Stamps and arrays of the recorded raw messages."""
    from geometry_msgs.msg import PoseArray
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from .. import interface as itf

    def ns(h):
        return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec
    refs = [deserialize_message(r, JointState) for _, r in taken[itf.ACTUATOR_STATES.name]]
    js = [deserialize_message(r, JointState) for _, r in taken[itf.JOINT_STATES.name]]
    poses = [deserialize_message(r, PoseArray) for _, r in taken[itf.PLATFORM_POSES.name]]
    out = {
        'ref_ns': np.array([ns(m.header) for m in refs], dtype=np.int64),
        'js_ns': np.array([ns(m.header) for m in js], dtype=np.int64),
        'lam': np.array([list(m.position) for m in js]).reshape(-1, 6),
        'pose_ns': np.array([ns(m.header) for m in poses], dtype=np.int64),
        'G': np.array([[m.poses[0].position.x, m.poses[0].position.y, m.poses[0].position.z]
                       for m in poses]).reshape(-1, 3),
        'q': np.array([[m.poses[1].orientation.x, m.poses[1].orientation.y,
                        m.poses[1].orientation.z, m.poses[1].orientation.w]
                       for m in poses]).reshape(-1, 4),
        'js_mono': np.array([t for t, _ in taken[itf.JOINT_STATES.name]]),
        'yaw': np.array([2.0 * math.atan2(m.poses[0].orientation.z, m.poses[0].orientation.w)
                         for m in poses]),
    }
    return out


def loop_commands(exes: dict[str, pathlib.Path], params: pathlib.Path, *, feedforward: bool,
                  lockstep: bool, scenario: str = 'general', rate_hz: float = RATE_HZ,
                  extra: dict[str, list[str]] | None = None) -> list[tuple[str, list[str]]]:
    """The four command lines of one pass, in start order (the setpoint publisher last)."""
    extra = extra or {}
    flag = str(lockstep).lower()

    def cmd(name, *args):
        return (name, [str(exes[name]), '--ros-args', '--params-file', str(params), *args,
                       *extra.get(name, [])])
    # only the setpoint publisher runs on sim time (its timer follows /clock); the others need
    # no clock of their own (stamps come with the messages), which saves a /clock callback
    # per step in each of them
    return [
        cmd('hybrid_robot_sim', '-p', f'sim.lockstep:={flag}',
            '-p', f'sim.control_period_s:={1.0 / rate_hz!r}'),
        cmd('inverse_dynamics_node'),
        cmd('actuator_controller', '-p', f'feedforward:={str(feedforward).lower()}',
            '-p', f'lockstep:={flag}', *(['-p', 'input_timeout_s:=1.0'] if lockstep else [])),
        cmd('setpoint_publisher', '-p', f'use_sim_time:={flag}', '-p', f'scenario:={scenario}',
            '-p', 'loop:=false', '-p', f'rate_hz:={float(rate_hz)!r}',
            '-p', 'wait_for_subscribers:=1'),
    ]


def run_pass(listener: Listener, commands, env: dict[str, str], *, duration: float,
             rate_hz: float = RATE_HZ, timeout: float = 90.0, log=print) -> Run:
    """Start the processes of ``commands``, record ``duration`` s of the motion, stop them
    with SIGINT (each must exit with 0). Raises RuntimeError / TimeoutError."""
    from .. import interface as itf
    n_ref = round(duration * rate_hz) + 1
    procs: list[tuple[str, subprocess.Popen]] = []
    logs: dict = {}
    listener.reset()
    deadline = time.monotonic() + timeout
    failed = None
    try:
        env = dict(env, PYTHONFAULTHANDLER='1')

        def start(name, cmd):
            err = tempfile.TemporaryFile()  # noqa: SIM115 - closed after the process ends
            procs.append((name, subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL,
                                                 stdout=subprocess.DEVNULL, stderr=err)))
            logs[name] = err

        for name, cmd in commands[:-1]:
            start(name, cmd)
        # the listener must see every publisher before the motion starts
        while not all(sub.get_publisher_count() >= 1 for sub in listener.subs):
            dead = [(n, p.poll()) for n, p in procs if p.poll() is not None]
            if dead:
                raise RuntimeError('a loop process exited early: '
                                   + ', '.join(f'{n} -> {rc}' for n, rc in dead))
            if time.monotonic() > deadline:
                raise TimeoutError(f'timed out after {timeout:g} s waiting for the loop\'s '
                                   'publishers')
            time.sleep(0.01)
        time.sleep(0.3)  # let the other end of each match complete too
        start(*commands[-1])
        t_first = None
        while listener.count(itf.ACTUATOR_STATES.name) < n_ref:
            dead = [(n, p.poll()) for n, p in procs if p.poll() is not None]
            if dead:
                raise RuntimeError('a loop process exited early: '
                                   + ', '.join(f'{n} -> {rc}' for n, rc in dead))
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f'timed out after {timeout:g} s: {listener.count(itf.ACTUATOR_STATES.name)}'
                    f' of {n_ref} references, {listener.count(itf.JOINT_STATES.name)} states')
            if t_first is None and listener.count(itf.ACTUATOR_STATES.name):
                t_first = time.monotonic()
            time.sleep(0.005)
        time.sleep(0.05)
    except BaseException as err:
        failed = err
        raise
    finally:
        for _, p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        errors = []
        for name, p in reversed(procs):
            try:
                rc = p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.send_signal(signal.SIGABRT)  # PYTHONFAULTHANDLER: where it hangs, on stderr
                try:
                    rc = p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    rc = p.wait()
            f = logs[name]
            f.seek(0)
            err_text = f.read().decode(errors='replace')
            f.close()
            if rc != 0 or 'Traceback' in err_text:
                errors.append(f'{name} exited with {rc}: {err_text.strip()[-4000:]}')
        if errors and failed is None:
            raise RuntimeError('; '.join(errors))
        if errors:
            log('closed_loop_demo: ' + '; '.join(errors))
    d = decode(listener.take())
    if len(d['ref_ns']) == 0 or len(d['js_ns']) == 0:
        raise RuntimeError(f"no references or no states recorded: {len(d['ref_ns'])} "
                           f"references, {len(d['js_ns'])} states")
    t0 = d['ref_ns'][0]
    end = t0 + round(duration * 1e9)
    inside = (d['js_ns'] >= t0) & (d['js_ns'] <= end)
    mono = d['js_mono'][inside]
    wall = float(mono[-1] - mono[0]) if len(mono) > 1 else math.nan
    return Run(d['ref_ns'], d['js_ns'], d['lam'], d['pose_ns'], d['G'], d['q'], wall,
               int(inside.sum()), d['yaw'])


def isolated_env() -> dict[str, str]:
    """This environment, with a ROS_DOMAIN_ID of its own unless one is set (keeps clear of
    other runs on the machine), applied to this process too."""
    return dict(isolate(keep_user_domain=True))


def executables() -> dict[str, pathlib.Path]:
    return {n: installed(n) for n in ('hybrid_robot_sim', 'inverse_dynamics_node',
                                      'actuator_controller', 'setpoint_publisher')}


# -- the demo ---------------------------------------------------------------------------------

def comparison_text(ff: dict, pd: dict, mode: str) -> str:
    rows = [('max |lambda - lambda_ref| (m)', 'max_stroke_error_m'),
            ('max |G - G_ref| (m)', 'max_position_error_m'),
            ('max angle(Q_ref^T Q) (rad)', 'max_orientation_error_rad')]
    lines = [f'closed loop over DDS ({mode}), errors against the motion:',
             f'{"":32s} {"feedforward+PD":>15s} {"PD only":>12s} {"PD/FF":>9s}']
    for label, key in rows:
        a, b = ff[key], pd[key]
        ratio = b / a if a > 0 else math.inf
        lines.append(f'{label:32s} {a:15.3e} {b:12.3e} {ratio:9.1f}')
    lines.append(f'{"states compared":32s} {ff["states"]:15d} {pd["states"]:12d}')
    return '\n'.join(lines)


def plot(path: pathlib.Path, errs: dict[str, Errors], title: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from ..outputs import atomic_path

    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for label, e in errs.items():
        style = '-' if 'feedforward' in label else '--'
        axes[0].semilogy(e.t, np.maximum(np.max(np.abs(e.stroke), axis=1), 1e-12), style,
                         label=label)
        axes[1].semilogy(e.t_pose, np.maximum(e.position, 1e-12), style, label=label)
        axes[2].semilogy(e.t_pose, np.maximum(e.orientation, 1e-12), style, label=label)
    axes[0].set_ylabel('max |lambda - lambda_ref| (m)')
    axes[1].set_ylabel('|G - G_ref| (m)')
    axes[2].set_ylabel('angle(Q_ref^T Q) (rad)')
    axes[2].set_xlabel('t (s)')
    for ax in axes:
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(loc='best', fontsize='small')
    axes[0].set_title(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', default='out', help='output directory (default out)')
    parser.add_argument('--real-time', action='store_true',
                        help='run on the wall clock instead of lockstep')
    parser.add_argument('--duration', type=float, default=3.0,
                        help='seconds of the motion to record, at most 3.0 (default 3.0)')
    parser.add_argument('--scenario', default='general',
                        choices=('general', 'vertical_yaw', 'x_roll'))
    parser.add_argument('--timeout', type=float, default=120.0,
                        help='bound on each pass, s (default 120)')
    opts = parser.parse_args(argv)
    if not 0.0 < opts.duration <= 3.0:
        parser.error(f'--duration must be in (0, 3.0], got {opts.duration!r}')

    env = isolated_env()
    from ..model import model_from_file
    exes = executables()
    params = installed_params()
    model = model_from_file(str(params))
    lockstep = not opts.real_time
    mode = 'lockstep' if lockstep else 'real time'
    listener = Listener()
    results: dict[str, Errors] = {}
    summaries = {}
    try:
        for label, ff in (('feedforward + PD', True), ('PD only', False)):
            print(f'closed_loop_demo: ROS_DOMAIN_ID={env.get("ROS_DOMAIN_ID")}; pass '
                  f'{label!r} ({mode}, {opts.scenario}, {opts.duration:g} s)', flush=True)
            run = run_pass(listener, loop_commands(exes, params, feedforward=ff,
                                                   lockstep=lockstep,
                                                   scenario=opts.scenario),
                           env, duration=opts.duration, timeout=opts.timeout)
            e = run.errors(model, opts.scenario, opts.duration)
            results[label] = e
            summaries[label] = e.summary()
            print(f'  {run.steps} states in {run.wall_s:.2f} s of wall time '
                  f'({run.steps / run.wall_s:.0f} Hz)', flush=True)
    except (RuntimeError, TimeoutError) as err:
        print(f'closed_loop_demo: {err}', file=sys.stderr)
        return 1
    finally:
        listener.close()
    ff, pd = summaries['feedforward + PD'], summaries['PD only']
    from ..params import CONTROLLER_PARAMETERS, defaults
    gains = defaults(CONTROLLER_PARAMETERS)
    print(comparison_text(ff, pd, mode))
    print(f'gains in both passes (the controller\'s defaults): kp {gains["kp"]} N/m, '
          f'kd {gains["kd"]} N s/m')
    out = pathlib.Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    plot(out / 'closed_loop.png', results,
         f'{opts.scenario} through the four processes over DDS ({mode})')
    print(f'wrote {out / "closed_loop.png"}')
    if not ff['max_stroke_error_m'] * 5 <= pd['max_stroke_error_m']:
        print('closed_loop_demo: feedforward did not track 5x better than PD only',
              file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
