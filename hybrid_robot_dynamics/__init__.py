"""Inverse dynamics of the Staicu-Craifaleanu (2017) two-module hybrid parallel robot.

A 3-UPU translational module (legs A, B, C) carries a 3-UPS/S spherical module (legs D, E, F).
Platform motion in; the six actuator displacements, velocities, forces and powers out
(:mod:`.dynamics`). Also the forward kinematics, measured strokes to the platforms' pose and
twist (:mod:`.forward`), and the regressor of the forces in the robot's inertial parameters
with its identifiable combinations (:mod:`.dynamics.regressor`). The specification is
doc/model.md.

This package's library layer (everything importable from here) needs numpy only and never
imports rclpy; ``hybrid_robot_dynamics.ros`` and ``hybrid_robot_dynamics.bag`` hold the ROS
parts. Frames, signs and names: see :mod:`hybrid_robot_dynamics.kinematics`.
"""

from .dynamics import (PARAMETER_NAMES, BaseParameters, DynamicsResult, DynamicsStatus,
                       PlatformState, Regressor, SampleResult, base_parameters,
                       inverse_dynamics, inverse_dynamics_one, inverse_dynamics_regressor,
                       inverse_dynamics_status, parameter_vector, parameters_from_vector,
                       pseudo_inertias, static_forces)
from .errors import (ConvergenceError, HybridRobotError, ParameterError,
                     SingularConfigurationError, StateError, WorkspaceError)
from .forward import ForwardKinematics, forward_kinematics
from .model import LEG_NAMES, RobotModel, build_model, default_model, model_from_file
from .trajectories import SCENARIOS, scenario_state, time_grid

__all__ = [
    'base_parameters', 'BaseParameters', 'build_model', 'ConvergenceError', 'default_model',
    'DynamicsResult', 'DynamicsStatus', 'forward_kinematics', 'ForwardKinematics',
    'HybridRobotError', 'inverse_dynamics', 'inverse_dynamics_one', 'inverse_dynamics_regressor',
    'inverse_dynamics_status', 'LEG_NAMES', 'model_from_file', 'PARAMETER_NAMES',
    'parameter_vector', 'ParameterError', 'parameters_from_vector', 'PlatformState',
    'pseudo_inertias', 'Regressor', 'RobotModel', 'SampleResult', 'scenario_state', 'SCENARIOS',
    'SingularConfigurationError', 'StateError', 'static_forces', 'time_grid', 'WorkspaceError',
]

__version__ = '0.1.0'
