"""The package's message interface, declared once: topics, types, QoS, names, tolerances.

Everything that talks to the outside -- the ``inverse_dynamics`` node, ``process``, the demo,
``setpoint_publisher``, the simulated robot and the actuator controller -- reads its topic
names, message types, QoS, joint and actuator names, the frame default and the setpoint
tolerances from here. This module is pure data (no rclpy): the ROS side turns a
:class:`QosSpec` into an ``rclpy.qos.QoSProfile`` (``ros/qos.py``), the bag side into a rosbag2
QoS dictionary.

Topic names are relative (namespaces and remapping work); a bag records them under the
node's namespace, ``/`` by default (:func:`bag_topic`).
"""

from __future__ import annotations

from dataclasses import dataclass

from .dynamics import QUATERNION_NORM_TOL  # noqa: F401 - part of the interface
from .model import LEG_NAMES

# -- names ------------------------------------------------------------------------------------

BASE_FRAME_DEFAULT = 'base_link'
"""Frame id setpoints carry and outputs are expressed in (node parameter ``base_frame``)."""

LOWER_JOINT = 'lower_platform'
UPPER_JOINT = 'upper_platform'
PLATFORM_JOINTS: tuple[str, str] = (LOWER_JOINT, UPPER_JOINT)
"""``joint_names`` of a setpoint (any order in a message; this order when we write one)."""

ACTUATOR_NAMES: tuple[str, ...] = tuple(f'actuator_{leg}' for leg in LEG_NAMES)
"""JointState / JointTrajectory names of the six prismatic actuators, order A..F."""

# -- setpoint tolerances ------------------------------------------------------------------------

TRANSLATION_TOL_M = 1e-6
"""The upper platform's translation must be the lower platform's + (0, 0, h) within this (m)."""
ROTATION_TOL = 1e-6
"""The lower platform's rotation must be the identity: |x|, |y|, |z| of its quaternion at most
this (about 2e-6 rad)."""
MATCH_TOL = 1e-6
"""The upper platform's linear velocity / acceleration must equal the lower platform's within
``MATCH_TOL * (1 + |lower|)`` per component (m/s, m/s^2); the lower platform's angular
velocity / acceleration must be zero within ``MATCH_TOL`` per component (rad/s, rad/s^2)."""
# QUATERNION_NORM_TOL (re-exported): a quaternion whose norm differs from 1 by more than this
# is rejected; within it, it is normalised. The library's rule, declared in dynamics.

MODES = ('dynamic', 'quasi_static', 'no_velocities', 'no_accelerations')
"""Feedforward mode of a setpoint: both velocities and accelerations given; neither (zero);
only accelerations; only velocities."""

# -- QoS --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as plain data (rclpy-free): reliable or best effort, keep last ``depth``,
    volatile or transient local."""

    depth: int
    reliable: bool = True
    transient_local: bool = False


OUTPUT_QOS = QosSpec(depth=10)
"""Outputs: reliable, keep last 10, volatile (what a JointGroupEffortController subscribes
with)."""
SETPOINT_QOS = QosSpec(depth=100)
"""The setpoint subscription: reliable, keeps up to 100 setpoints (0.1 s at 1 kHz), so that a
scheduling stall delays setpoints instead of dropping them."""
DIAGNOSTICS_QOS = QosSpec(depth=10)
SENSOR_QOS = QosSpec(depth=100)
"""Measured states of the (simulated) robot: reliable, keep last 100 (0.1 s at 1 kHz), so that a
subscriber stalled for a moment (a recorder, a plot) gets every state late instead of losing
some; the controller takes the newest."""
CLOCK_QOS = QosSpec(depth=10)

# -- topics -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Topic:
    """One topic: relative ``name``, ROS ``type`` (``pkg/msg/Type``), QoS, and what it holds."""

    name: str
    type: str
    qos: QosSpec
    description: str


SETPOINT = Topic('setpoint', 'trajectory_msgs/msg/MultiDOFJointTrajectory', SETPOINT_QOS,
                 'platform pose, twist and acceleration setpoints (base frame)')
ACTUATOR_FORCES = Topic('actuator_forces', 'std_msgs/msg/Float64MultiArray', OUTPUT_QOS,
                        'six actuator forces A..F, N (f > 0 pushes a leg longer)')
ACTUATOR_POWERS = Topic('actuator_powers', 'std_msgs/msg/Float64MultiArray', OUTPUT_QOS,
                        'six actuator powers A..F, W')
ACTUATOR_STATES = Topic('actuator_states', 'sensor_msgs/msg/JointState', OUTPUT_QOS,
                        'actuator_A..F: position lambda m, velocity v m/s, effort f N')
LOCK_TORQUE = Topic('lock_torque', 'geometry_msgs/msg/WrenchStamped', OUTPUT_QOS,
                    'torque.z = tau_lock, N m: the moment the translation lock exerts on the '
                    'lower platform')
ACTUATOR_TRAJECTORY = Topic('actuator_trajectory', 'trajectory_msgs/msg/JointTrajectory',
                            OUTPUT_QOS, 'one point per setpoint point (multi-point setpoints)')
DIAGNOSTICS = Topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', DIAGNOSTICS_QOS,
                    'status of every executable of the package')

# the closed loop (simulated robot and reference controller)
ACTUATOR_COMMANDS = Topic('actuator_commands', 'std_msgs/msg/Float64MultiArray', OUTPUT_QOS,
                          'six actuator force commands A..F, N (an effort controller\'s '
                          'commands)')
JOINT_STATES = Topic('joint_states', 'sensor_msgs/msg/JointState', SENSOR_QOS,
                     'measured actuator_A..F: position lambda m, velocity v m/s, effort = '
                     'applied force N')
PLATFORM_POSES = Topic('platform_poses', 'geometry_msgs/msg/PoseArray', SENSOR_QOS,
                       'measured poses in base_frame: [lower platform G, upper platform H]')
ROBOT_MARKERS = Topic('robot_markers', 'visualization_msgs/msg/MarkerArray', SENSOR_QOS,
                      'base, platforms and legs (coloured by force) for RViz / Foxglove')
CLOCK = Topic('/clock', 'rosgraph_msgs/msg/Clock', CLOCK_QOS, 'simulation time (lockstep)')

NODE_OUTPUTS: tuple[Topic, ...] = (ACTUATOR_FORCES, ACTUATOR_POWERS, ACTUATOR_STATES,
                                   LOCK_TORQUE)
"""The per-sample outputs of the inverse-dynamics node, in publishing order (forces first);
``process`` writes the same topics."""


def bag_topic(topic: Topic, namespace: str = '/') -> str:
    """The absolute name under which a node in ``namespace`` publishes ``topic`` (what a bag
    records)."""
    if topic.name.startswith('/'):
        return topic.name
    ns = namespace.rstrip('/')
    return f'{ns}/{topic.name}'
