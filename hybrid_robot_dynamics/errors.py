"""The library's exception hierarchy.

Every error the library raises on bad input is a :class:`HybridRobotError`, so a caller (the
node, the CLI, the bag processor) can catch one type and turn it into a safe outcome. Messages
name the offending field (parameter name or state field), the value and, where it applies, the
sample index and the leg.
"""

from __future__ import annotations

import reprlib
from itertools import islice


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
        quoted = '' if value is None else f' (value: {shown(value)})'
        super().__init__(f'{cut(str(field))}{loc}: {reason}{quoted}')


MAX_QUOTED = 200
"""A value (or a field name) is quoted in a message up to this many characters."""


class _BoundedRepr(reprlib.Repr):
    """reprlib's bounded repr, also for what reprlib would still render whole: a dict or set
    is not sorted, bytes and ints are cut, and a value whose repr fails is named by type."""

    def __init__(self):
        super().__init__(maxlevel=4, maxtuple=8, maxlist=8, maxarray=8, maxdict=6, maxset=6,
                         maxfrozenset=6, maxdeque=6, maxstring=MAX_QUOTED,
                         maxlong=MAX_QUOTED, maxother=MAX_QUOTED)

    def repr_dict(self, x, level):
        if not x:
            return '{}'
        if level <= 0:
            return '{...}'
        pieces = [f'{self.repr1(k, level - 1)}: {self.repr1(v, level - 1)}'
                  for k, v in islice(x.items(), self.maxdict)]
        return '{' + ', '.join(pieces) + (', ...' if len(x) > self.maxdict else '') + '}'

    def repr_set(self, x, level):
        if not x:
            return 'set()'
        pieces = [self.repr1(v, level - 1) for v in islice(x, self.maxset)]
        return '{' + ', '.join(pieces) + (', ...' if len(x) > self.maxset else '') + '}'

    def repr_bytes(self, x, level):
        return repr(x[:MAX_QUOTED]) + ('...' if len(x) > MAX_QUOTED else '')

    def repr_int(self, x, level):
        if x.bit_length() > 4 * MAX_QUOTED:  # no decimal conversion of a huge int
            return f'<int of {x.bit_length()} bits>'
        return super().repr_int(x, level)

    def repr_instance(self, x, level):
        try:
            return super().repr_instance(x, level)
        except Exception:  # noqa: BLE001 - a message must never fail
            return f'<{type(x).__name__}>'


_REPR = _BoundedRepr()


def cut(text: str, limit: int = MAX_QUOTED) -> str:
    """``text`` up to ``limit`` characters (``...`` marks a cut)."""
    return text if len(text) <= limit else text[:limit - 3] + '...'


def shown(value) -> str:
    """``repr(value)`` up to :data:`MAX_QUOTED` characters, at a cost bounded whatever the
    value's size (a huge or deeply nested value is never rendered whole)."""
    try:
        text = _REPR.repr(value)
    except Exception:  # noqa: BLE001 - a message must never fail
        text = f'<{type(value).__name__}>'
    return cut(text)


class ParameterError(HybridRobotError):
    """A parameter is unknown, of the wrong type or length, or outside its valid range."""


class StateError(HybridRobotError):
    """A platform state is malformed: wrong shape, NaN/inf, non-unit quaternion."""


class WorkspaceError(HybridRobotError):
    """A pose is outside the workspace: a piston leaves its cylinder or a leg is vertical."""


class SingularConfigurationError(HybridRobotError):
    """The actuator Jacobian is singular (or too close to it) at this pose."""


class ConvergenceError(HybridRobotError):
    """An iterative solve found no solution: no pose of the upper platform near the path has
    these strokes (the forward kinematics' Newton method did not converge)."""
