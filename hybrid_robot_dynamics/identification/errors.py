"""Errors of identification: one base class, one line each, naming the field and the value.

They are :class:`~hybrid_robot_dynamics.errors.HybridRobotError` s, so the command line prints
them as one line with exit status 2 like every other bad input.
"""

from __future__ import annotations

from ..errors import HybridRobotError


class IdentificationError(HybridRobotError):
    """Base class of the errors of :mod:`hybrid_robot_dynamics.identification`."""


class RecordingError(IdentificationError):
    """The recording cannot be used: a missing topic or actuator, a refused message, a value
    that is not finite, stamps that cannot be put in order, too few samples."""


class ExcitationError(IdentificationError):
    """The motion does not excite every identifiable parameter: the message names the base
    parameters (or combinations) the data cannot determine."""


class KinematicsError(IdentificationError):
    """The forward kinematics refuses a recorded sample (the wrapped library error says which
    sample and which legs)."""


class SolverError(IdentificationError):
    """The physically consistent fit did not reach an optimal, consistent solution."""
