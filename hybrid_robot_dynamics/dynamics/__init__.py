"""Inverse dynamics: platform motion in; actuator displacements, velocities, forces and powers out.

The public names of the inverse dynamics (doc/model.md, "Inverse dynamics"). The package's
rooms, each with one job:

* :mod:`.kernel`: the algorithm, the per-leg loads and the one assembly, written once on
  plain components and run on Python floats (one sample) and numpy rows (a batch); its
  constants, derived from the model and cached per model;
* :mod:`.spectrum`: the closed-form 3x3 eigen-solver behind the conditioning outputs;
* :mod:`.status`: the checks, their thresholds, the per-sample statuses and their errors;
* :mod:`.state`: the input and output types;
* :mod:`.inverse`: the one-sample and batch drivers;
* :mod:`.inertial`: the inertial parameters as one vector theta, in which the forces are
  linear;
* :mod:`.regressor`: the regressor Y (f = Y theta) from the same kernel, and the base
  (identifiable) parameters.

Units: m, m/s, m/s^2, rad/s, rad/s^2, N, W. Arrays: sample axis N first, legs axis of 6 in the
order A..F, 3-vectors in the base frame, quaternions (x, y, z, w).
"""

from .inertial import (PARAMETER_NAMES, parameter_vector, parameters_from_vector,
                       pseudo_inertias)
from .inverse import (BATCH_CHUNK, inverse_dynamics, inverse_dynamics_one,
                      inverse_dynamics_status, static_forces)
from .regressor import BaseParameters, Regressor, base_parameters, inverse_dynamics_regressor
from .state import DynamicsResult, PlatformState, SampleResult
from .status import (MIN_SINGULAR_VALUE, QUATERNION_NORM_TOL, STATUS_NAMES, DynamicsStatus,
                     FirstFailures)

__all__ = [
    'BATCH_CHUNK', 'BaseParameters', 'DynamicsResult', 'DynamicsStatus', 'FirstFailures',
    'MIN_SINGULAR_VALUE', 'PARAMETER_NAMES', 'PlatformState', 'QUATERNION_NORM_TOL',
    'Regressor', 'STATUS_NAMES', 'SampleResult', 'base_parameters', 'inverse_dynamics',
    'inverse_dynamics_one', 'inverse_dynamics_regressor', 'inverse_dynamics_status',
    'parameter_vector', 'parameters_from_vector', 'pseudo_inertias', 'static_forces',
]
