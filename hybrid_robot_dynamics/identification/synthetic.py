"""Recordings made from the library's own forces: a robot with a payload, efforts with sensor
noise, and a rosbag2 MCAP bag of ``sensor_msgs/JointState`` as ``record`` writes one of a
robot's ``joint_states``. For tests, the bench and trying ``identify`` without a robot.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from ..interface import ACTUATOR_NAMES, BASE_FRAME_DEFAULT
from ..model import RobotModel


def payload_model(model: RobotModel, mass: float, com: Sequence[float],
                  inertia: Sequence[float] = (0.0, 0.0, 0.0)) -> RobotModel:
    """``model`` with a rigid payload fixed to its upper platform: ``mass`` (kg) with its
    mass centre at ``com`` (m, from H in the platform frame) and central inertia ``inertia``
    (kg m^2, diagonal in the platform frame). The upper platform's mass, mass centre and
    tensor about H (diagonal and products) become those of platform and payload together."""
    p = model.parameters
    m0 = float(p['inertia.upper_platform_mass'])
    c0 = np.array(p['inertia.upper_platform_com'], dtype=float)
    d0 = p['inertia.upper_platform_diagonal']
    x0 = p['inertia.upper_platform_products']
    J = np.array([[d0[0], x0[0], x0[1]], [x0[0], d0[1], x0[2]], [x0[1], x0[2], d0[2]]])
    c = np.asarray(com, dtype=float)
    J = J + np.diag(np.asarray(inertia, dtype=float)) + mass * (c @ c * np.eye(3)
                                                                 - np.outer(c, c))
    m = m0 + mass
    com_all = (m0 * c0 + mass * c) / m if m > 0 else np.zeros(3)
    return model.with_overrides({
        'inertia.upper_platform_mass': m,
        'inertia.upper_platform_com': com_all.tolist(),
        'inertia.upper_platform_diagonal': np.diag(J).tolist(),
        'inertia.upper_platform_products': [J[0, 1], J[0, 2], J[1, 2]]})


def varied_robot(prior: RobotModel) -> RobotModel:
    """A robot unlike ``prior``: every mass and inertia changed by 10 to 50 % (the cross
    given a mass), and a 1.5 kg payload on the upper platform with its mass centre 3, -2 and
    5 cm off H. The robot of the tests and the bench."""
    p = prior.parameters

    def scaled(name, factors):
        return [v * f for v, f in zip(p[name], factors)]
    robot = prior.with_overrides({
        'inertia.cross_mass': 0.2, 'inertia.cross_diagonal': [0.001, 0.001, 0.002],
        'inertia.cylinder_mass': 1.3 * p['inertia.cylinder_mass'],
        'inertia.cylinder_diagonal': scaled('inertia.cylinder_diagonal', (1.3, 1.3, 1.3)),
        'inertia.piston_mass': 0.7 * p['inertia.piston_mass'],
        'inertia.piston_diagonal': scaled('inertia.piston_diagonal', (0.75, 0.75, 0.7)),
        'inertia.lower_platform_mass': 1.3 * p['inertia.lower_platform_mass'],
        'inertia.upper_platform_mass': 0.8 * p['inertia.upper_platform_mass'],
        'inertia.upper_platform_diagonal': scaled('inertia.upper_platform_diagonal',
                                                  (1.3, 1.15, 1.2))})
    return payload_model(robot, 1.5, [0.03, -0.02, 0.05], [0.004, 0.004, 0.006])


def noisy(force: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    """``force`` (N, 6) plus white Gaussian noise whose standard deviation is ``fraction``
    of each actuator's peak |force| (deterministic for a seed)."""
    force = np.asarray(force, dtype=float)
    sigma = fraction * np.max(np.abs(force), axis=0)
    return force + np.random.default_rng(seed).standard_normal(force.shape) * sigma


def write_joint_state_bag(path: str | os.PathLike, stamp_ns: np.ndarray,
                          position: np.ndarray, velocity: np.ndarray | None,
                          effort: np.ndarray, *, topic: str = '/joint_states',
                          names: Sequence[str] = ACTUATOR_NAMES,
                          frame_id: str = BASE_FRAME_DEFAULT,
                          log_delay_ns: int = 200_000,
                          log_time_ns: np.ndarray | None = None) -> Path:
    """A new bag directory ``path`` with one JointState per sample on ``topic``, stamped
    ``stamp_ns``, logged at ``log_time_ns`` (default: stamp + ``log_delay_ns``, as a
    recorder receives them; the bag is read in log-time order). ``position``, ``velocity``,
    ``effort`` are (N, 6) in the order A..F; ``names`` is the order the messages list the
    actuators in (a permutation of actuator_A..F, possibly with other joints, whose values
    are 0); ``velocity`` None writes messages without velocities. Returns the bag
    directory."""
    from ..bag.writer import BagWriter
    from ..codec import cdr

    names = list(names)
    col = [ACTUATOR_NAMES.index(n) if n in ACTUATOR_NAMES else -1 for n in names]
    n = len(stamp_ns)

    def spread(a):
        out = np.zeros((n, len(names)))
        for j, k in enumerate(col):
            if k >= 0:
                out[:, j] = np.asarray(a)[:, k]
        return out

    k = len(names)
    value = {'header': {'frame_id': frame_id}, 'name': names, 'position': [0.0] * k,
             'velocity': [0.0] * k if velocity is not None else [], 'effort': [0.0] * k}
    enc = cdr.RowEncoder(cdr.spec('sensor_msgs/msg/JointState'), value)
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    cols = {(('header', 'stamp', 'sec'),): ((stamp_ns // 10**9).reshape(-1, 1), '<i4'),
            (('header', 'stamp', 'nanosec'),): ((stamp_ns % 10**9).reshape(-1, 1), '<u4'),
            tuple(('position', j) for j in range(k)): (spread(position), '<f8'),
            tuple(('effort', j) for j in range(k)): (spread(effort), '<f8')}
    if velocity is not None:
        cols[tuple(('velocity', j) for j in range(k))] = (spread(velocity), '<f8')
    rows = enc.encode(cols, n)
    w = BagWriter(path)
    try:
        t = w.add_topic(topic, 'sensor_msgs/msg/JointState')
        logs = (stamp_ns + log_delay_ns if log_time_ns is None
                else np.asarray(log_time_ns, dtype=np.int64))
        for i in range(n):
            w.write(t, int(logs[i]), rows[i].tobytes())
        return w.close()
    except BaseException:
        w.abort()
        raise
