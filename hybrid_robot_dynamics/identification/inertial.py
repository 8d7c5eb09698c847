"""The inertial parameters as bodies: the params file's values <-> the regressor's vector, and
each body's pseudo-inertia matrix as an affine function of that vector.

The vector is the library's (:mod:`..dynamics.inertial`: masses, the leg bodies' inertia
diagonals in the reading ``inertia.reference`` gives, the cross's diagonal, the upper
platform's tensor about H as diagonal and products, and its first moment m c about H, whose
params-file form is the mass centre c = (m c) / m, ``inertia.upper_platform_com``); the
conversions both ways are the library's. This module adds the bodies.

Pseudo-inertia (Wensing, Kim, Slotine 2017). A body of mass m, first moment h = m c and
inertia tensor J about a point O has, about O, the 4 x 4 matrix

    P = [[S, h], [h^T, m]],  S = tr(J) / 2 * I - J  (the second moments of the mass about O),

and a distribution of mass with these moments exists if and only if P is positive
semidefinite: m >= 0 and the central second moments are >= 0, which for J is the triangle
inequality of the central principal moments. P is linear in (m, h, J). For this robot:

* cross (each leg): a point mass m1 at S1 with J1 about S1 in [e_h, n, z]: h = 0;
* cylinder: J2 diagonal in [u, n, u x n]; its mass centre is fixed at S1 + (l2 / 2) u,
  h = m2 (l2 / 2, 0, 0) about S1; J2 is about S1 (``joint``) or central (``com``, shifted
  to S1 first: linear in (m2, J2) too);
* piston: J3 diagonal in [n, u x n, u], mass centre S3 + (l3 / 2) u, h = m3 (0, 0, l3 / 2)
  about S3, J3 about S3 (``joint``) or central (``com``);
* lower platform: only its mass appears (it does not rotate): m >= 0;
* upper platform: m, h = m c in the platform frame, J about H (diagonal and products).

The matrices are the library's (:func:`..dynamics.inertial.pseudo_inertias`); each is scaled
here by the body's length L (``T P T``, T = diag(1/L, 1/L, 1/L, 1)), so all its entries are
in kg and a margin on it is a mass.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from .. import params as _params
from ..model import RobotModel

FIRST_MOMENT = 'upper_platform_first_moment'
"""The name stem of the upper platform's first moment m c (kg m, platform frame) in the
library's vector (:data:`..dynamics.inertial.PARAMETER_NAMES`)."""


@dataclass(frozen=True)
class Body:
    """One body's pseudo-inertia: ``P(theta) = constant + sum_i theta_i basis[i]`` (4 x 4 or
    1 x 1, already scaled by the body's length), ``name`` for messages, ``parameters`` the
    names of the parameters it depends on."""

    name: str
    constant: np.ndarray
    basis: np.ndarray
    parameters: tuple[str, ...]

    def matrix(self, theta: np.ndarray) -> np.ndarray:
        return self.constant + np.tensordot(np.asarray(theta, dtype=float), self.basis, 1)

    def min_eigenvalue(self, theta: np.ndarray) -> float:
        return float(np.linalg.eigvalsh(self.matrix(theta))[0])


class Parameterisation:
    """The map between a model's inertial parameters and the regressor's vector, and the
    bodies' pseudo-inertia matrices, for the regressor's parameter ``names`` and the
    geometry and ``inertia.reference`` of ``model``."""

    def __init__(self, names: Sequence[str], model: RobotModel):
        self.names = tuple(names)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.reference = model.parameters['inertia.reference']
        missing = [n for n in self._expected() if n not in self.index]
        if missing:
            raise ValueError(f'the regressor lacks parameters {missing}')
        self.bodies = self._bodies(model)

    @staticmethod
    def _expected() -> list[str]:
        from ..dynamics.inertial import PARAMETER_NAMES
        return list(PARAMETER_NAMES)

    # -- values --------------------------------------------------------------------------
    def theta(self, model: RobotModel) -> np.ndarray:
        """The vector of a model, in the order of :attr:`names`."""
        from ..dynamics.inertial import PARAMETER_NAMES, parameter_vector
        th = parameter_vector(model)
        return np.array([th[PARAMETER_NAMES.index(n)] for n in self.names])

    def overrides(self, theta: np.ndarray) -> dict:
        """The params-file entries (``inertia.*``) of a vector in the order of :attr:`names`:
        the library's :func:`..dynamics.inertial.parameters_from_vector` in the prior's
        reading of the leg inertias."""
        from ..dynamics.inertial import PARAMETER_NAMES, parameters_from_vector
        th = np.asarray(theta, dtype=float)
        full = np.array([th[self.index[n]] for n in PARAMETER_NAMES])
        return parameters_from_vector(full, self.reference)

    # -- bodies --------------------------------------------------------------------------
    def _bodies(self, model: RobotModel) -> list[Body]:
        """The library's pseudo-inertia matrices (:func:`..dynamics.inertial.pseudo_inertias`,
        linear in theta) as affine maps of this vector, scaled by each body's length; the
        lower platform's as its mass alone (1 x 1: only its mass enters the dynamics)."""
        from ..dynamics.inertial import PARAMETER_NAMES, pseudo_inertias

        p = len(self.names)
        lengths = {'cross': model.r, 'cylinder': model.l2, 'piston': model.l3,
                   'upper_platform': model.r}
        columns = []
        for n in self.names:
            e = np.zeros(len(PARAMETER_NAMES))
            e[PARAMETER_NAMES.index(n)] = 1.0
            columns.append(pseudo_inertias(e, self.reference, model.l2, model.l3))
        bodies = []
        for key in ('cross', 'cylinder', 'piston', 'lower_platform', 'upper_platform'):
            if key == 'lower_platform':
                basis = np.array([c[key][3:, 3:] for c in columns])
            else:
                T = np.diag([1.0 / lengths[key]] * 3 + [1.0])
                basis = np.array([T @ c[key] @ T for c in columns])
            used = tuple(self.names[i] for i in range(p) if np.any(basis[i]))
            k = basis.shape[1]
            bodies.append(Body(key.replace('_', ' '), np.zeros((k, k)), basis, used))
        return bodies

    def consistency(self, theta: np.ndarray) -> dict[str, float]:
        """The smallest eigenvalue of each body's scaled pseudo-inertia matrix (kg): all
        >= 0 for a physically consistent vector."""
        return {b.name: b.min_eigenvalue(theta) for b in self.bodies}


def yaml_scalar(value) -> str:
    """One value as YAML that reads back (PyYAML's and ROS 2's parsers) as the same value:
    floats with ``repr`` and a decimal point (``1e-06`` would read as a string), bools as
    ``true`` / ``false``, strings quoted unless plain words, lists in flow style."""
    import json
    import re

    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(yaml_scalar(v) for v in value) + ']'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        mant, sep, exp = text.partition('e')
        if '.' not in mant:
            mant += '.0'
        return mant + (sep + exp if sep else '')
    text = str(value)
    if re.fullmatch(r'[A-Za-z_][A-Za-z0-9_]*', text) and text.lower() not in (
            'true', 'false', 'yes', 'no', 'on', 'off', 'null', 'y', 'n'):
        return text
    return json.dumps(text)


def params_document(parameters: Mapping, header: Sequence[str] = ()) -> str:
    """A ROS 2 params file (``/**:`` / ``ros__parameters:``, nested by the dotted names, the
    order of the declaration table) of a flat parameter set; every value reads back exactly
    (:func:`yaml_scalar`). ``header`` lines become comments at the top."""
    lines = [f'# {h}' if h else '#' for h in header] + ['/**:', '  ros__parameters:']
    open_path: list[str] = []
    for name in _params.MODEL_PARAMETER_NAMES:
        if name not in parameters:
            continue
        parts = name.split('.')
        common = 0
        while (common < len(open_path) and common < len(parts) - 1
               and open_path[common] == parts[common]):
            common += 1
        open_path = open_path[:common]
        for key in parts[common:-1]:
            lines.append('    ' + '  ' * len(open_path) + f'{key}:')
            open_path.append(key)
        lines.append('    ' + '  ' * len(open_path) + f'{parts[-1]}: '
                     + yaml_scalar(parameters[name]))
    return '\n'.join(lines) + '\n'
