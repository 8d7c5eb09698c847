"""The reference actuator controller: actuator-space PD plus feedforward, pure numpy.

``command = (f_ff if feedforward else 0) + kp (lambda_ref - lambda) + kd (v_ref - v)``,
then clipped to +-``max_effort`` (per leg; 0 = no clip). This is the part a ros2_control
effort controller with a PID plays on hardware. The same functions serve the closed loop of
:mod:`.loop` and the ``actuator_controller`` node, so the two cannot drift apart.

When the inputs go stale (no fresh reference or measurement for ``input_timeout_s``),
:func:`stale_command` says what to command, by ``on_stale``:

* ``pd_hold`` (default): PD to the last reference stroke with zero reference speed, and the
  last feedforward force kept. The robot brakes to the last reference pose and holds it; the
  held feedforward carries the load it carried (its inertial part fades as the motion stops,
  and the PD takes up the difference). This is what a motion controller does on a lost
  trajectory stream: hold position, never let go.
* ``hold_last``: repeat the last command unchanged (what a ``JointGroupEffortController``
  does when its command topic falls silent). With no feedback, the robot drifts.
* ``zero``: command zero force. The robot falls under gravity; only for a test bench.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import params as _params

ON_STALE = ('pd_hold', 'hold_last', 'zero')
"""Accepted ``on_stale`` behaviours (see the module docstring)."""


@dataclass(frozen=True)
class ControllerGains:
    """Validated controller settings: ``kp`` (6,) N/m, ``kd`` (6,) N s/m, ``feedforward``,
    ``max_effort`` (6,) N (inf where no clip), ``input_timeout_s``, ``on_stale``."""

    kp: np.ndarray
    kd: np.ndarray
    feedforward: bool
    max_effort: np.ndarray
    input_timeout_s: float
    on_stale: str


def _per_leg(values) -> np.ndarray:
    a = np.array(values, dtype=float)
    out = np.repeat(a, 6) if a.size == 1 else a.copy()
    out.setflags(write=False)
    return out


def controller_gains(overrides: Mapping[str, Any] | None = None) -> ControllerGains:
    """Validate controller parameters (``params.CONTROLLER_PARAMETERS``, overrides on the
    declared defaults). Raises :class:`ParameterError` naming the parameter and the value."""
    v = _params.table_values(_params.CONTROLLER_PARAMETERS, overrides)
    limit = np.array(_per_leg(v['max_effort']))
    limit[limit == 0.0] = np.inf
    limit.setflags(write=False)
    return ControllerGains(kp=_per_leg(v['kp']), kd=_per_leg(v['kd']),
                           feedforward=v['feedforward'], max_effort=limit,
                           input_timeout_s=v['input_timeout_s'], on_stale=v['on_stale'])


def pd_feedback(gains: ControllerGains, lambda_ref, v_ref, lam, v) -> np.ndarray:
    """The PD part kp (lambda_ref - lambda) + kd (v_ref - v), (6,) or (N, 6) N."""
    return gains.kp * (np.asarray(lambda_ref, float) - lam) \
        + gains.kd * (np.asarray(v_ref, float) - v)


def actuator_command(gains: ControllerGains, lambda_ref, v_ref, f_ff, lam, v) -> np.ndarray:
    """The command (6,) (or (N, 6)) N: feedforward (if enabled) + PD, clipped to
    +-max_effort. Arguments are arrays of six in the order A..F: reference stroke (m) and
    speed (m/s), feedforward force (N), measured stroke and speed."""
    cmd = pd_feedback(gains, lambda_ref, v_ref, lam, v)
    if gains.feedforward:
        cmd = cmd + np.asarray(f_ff, float)
    return np.clip(cmd, -gains.max_effort, gains.max_effort)


def stale_command(gains: ControllerGains, last_reference, last_command, lam, v
                  ) -> np.ndarray:
    """The command when the inputs are stale, by ``gains.on_stale``.

    ``last_reference`` = (lambda_ref, v_ref, f_ff) of the last valid reference (each (6,)),
    ``last_command`` the last command sent (6,), ``lam``/``v`` the newest measurement.
    """
    if gains.on_stale == 'zero':
        return np.zeros(6)
    if gains.on_stale == 'hold_last':
        return np.array(last_command, dtype=float)
    lam_ref, _, f_ff = last_reference
    return actuator_command(gains, lam_ref, np.zeros(6), f_ff, lam, v)
