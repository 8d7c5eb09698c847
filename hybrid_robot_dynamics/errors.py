"""The library's exception hierarchy.

Every error the library raises on bad input is a :class:`HybridRobotError`, so a caller (the
node, the CLI, the bag processor) can catch one type and turn it into a safe outcome. Messages
name the offending field (parameter name or state field), the value and, where it applies, the
sample index and the leg.
"""

from __future__ import annotations


class HybridRobotError(ValueError):
    """Base class of every error raised by :mod:`hybrid_robot_dynamics` on bad input.

    Attributes mirror what the message says, so a node can report them in diagnostics:
    ``field`` (parameter or state field name), ``value`` (the offending value, as given),
    ``reason`` (a short phrase), and optionally ``sample`` (index along the sample axis)
    and ``leg`` (one of ``'A'`` .. ``'F'``).
    """

    def __init__(self, field: str, value, reason: str, *, sample: int | None = None,
                 leg: str | None = None):
        self.field = field
        self.value = value
        self.reason = reason
        self.sample = sample
        self.leg = leg
        where = []
        if sample is not None:
            where.append(f'sample {sample}')
        if leg is not None:
            where.append(f'leg {leg}')
        loc = f' ({", ".join(where)})' if where else ''
        shown = '' if value is None else f' (value: {_short(value)})'
        super().__init__(f'{field}{loc}: {reason}{shown}')


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 120 else text[:117] + '...'


class ParameterError(HybridRobotError):
    """A parameter is unknown, of the wrong type or length, or outside its valid range."""


class StateError(HybridRobotError):
    """A platform state is malformed: wrong shape, NaN/inf, non-unit quaternion."""


class WorkspaceError(HybridRobotError):
    """A pose is outside the workspace: a piston leaves its cylinder or a leg is vertical."""


class SingularConfigurationError(HybridRobotError):
    """The actuator Jacobian is singular (or too close to it) at this pose."""
