"""The inertial parameters as bodies: the params file's values <-> the regressor's vector, and
each body's pseudo-inertia matrix as an affine function of that vector.

The regressor's parameters (:func:`..dynamics.inverse_dynamics_regressor`) are the values of
the params file where the file has them (masses, the leg bodies' inertia diagonals in the
reading ``inertia.reference`` gives, the cross's diagonal, the upper platform's tensor about H
as diagonal and products) and the upper platform's first moment m c about H, whose params-file
form is the mass centre c = (m c) / m (``inertia.upper_platform_com``).

Pseudo-inertia (Wensing, Kim, Slotine 2017). A body of mass m, first moment h = m c and
inertia tensor J about a point O has, about O, the 4 x 4 matrix

    P = [[S, h], [h^T, m]],  S = tr(J) / 2 * I - J  (the second moments of the mass about O),

and a distribution of mass with these moments exists if and only if P is positive
semidefinite: m >= 0 and the central second moments are >= 0, which for J is the triangle
inequality of the central principal moments. P is linear in (m, h, J). For this robot:

* cross (each leg): a point mass m1 at S1 with J1 about S1 in [e_h, n, z]: h = 0;
* cylinder: J2 diagonal in [u, n, u x n]; its mass centre is fixed at S1 + (l2 / 2) u,
  h = m2 (l2 / 2, 0, 0); J2 about S1 (``joint``) or central (``com``: then P is built about
  the mass centre, h = 0; P's semidefiniteness does not depend on the point);
* piston: J3 diagonal in [n, u x n, u], mass centre S3 + (l3 / 2) u, h = m3 (0, 0, l3 / 2)
  about S3 (``joint``) or central (``com``);
* lower platform: only its mass appears (it does not rotate): m >= 0;
* upper platform: m, h = m c in the platform frame, J about H (diagonal and products).

Each P is scaled by the body's length L (``T P T``, T = diag(1/L, 1/L, 1/L, 1)), so all its
entries are in kg; a margin on that matrix is then a mass.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from .. import params as _params
from ..model import RobotModel

FIRST_MOMENT = 'upper_platform_first_moment'
"""The regressor's name stem of the upper platform's first moment m c (kg m, platform
frame): the only parameter that is not a params-file entry."""

ARRAY_PARAMETERS = ('inertia.cross_diagonal', 'inertia.cylinder_diagonal',
                    'inertia.piston_diagonal', 'inertia.upper_platform_diagonal',
                    'inertia.upper_platform_products')
SCALAR_PARAMETERS = ('inertia.cross_mass', 'inertia.cylinder_mass', 'inertia.piston_mass',
                     'inertia.lower_platform_mass', 'inertia.upper_platform_mass')


def split_name(name: str) -> tuple[str, int | None]:
    """``'inertia.cylinder_diagonal[1]'`` -> (``'inertia.cylinder_diagonal'``, 1);
    ``'inertia.piston_mass'`` -> (``'inertia.piston_mass'``, None)."""
    base, sep, rest = name.partition('[')
    if not sep:
        return name, None
    return base, int(rest.rstrip(']'))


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


def _sigma_of_diagonal(d: Sequence[float]) -> np.ndarray:
    """S = tr(J)/2 I - J for J = diag(d)."""
    d = np.asarray(d, dtype=float)
    return np.diag(0.5 * d.sum() - d)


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
        out = list(SCALAR_PARAMETERS)
        for base in ARRAY_PARAMETERS:
            out += [f'{base}[{i}]' for i in range(3)]
        out += [f'{FIRST_MOMENT}[{i}]' for i in range(3)]
        return out

    # -- values --------------------------------------------------------------------------
    def theta(self, parameters: Mapping) -> np.ndarray:
        """The vector of a (flat, validated) parameter set, e.g. ``model.parameters``."""
        th = np.zeros(len(self.names))
        m = float(parameters['inertia.upper_platform_mass'])
        com = parameters.get('inertia.upper_platform_com', (0.0, 0.0, 0.0))
        for n, i in self.index.items():
            base, k = split_name(n)
            if base == FIRST_MOMENT:
                th[i] = m * float(com[k])
            elif k is None:
                th[i] = float(parameters[base])
            else:
                th[i] = float(parameters[base][k])
        return th

    def overrides(self, theta: np.ndarray) -> dict:
        """The params-file entries of a vector: masses, diagonals, products and the upper
        platform's mass centre c = (m c) / m (``inertia.upper_platform_com``; needs m > 0)."""
        th = np.asarray(theta, dtype=float)
        out: dict = {n: float(th[self.index[n]]) for n in SCALAR_PARAMETERS}
        for base in ARRAY_PARAMETERS:
            out[base] = [float(th[self.index[f'{base}[{k}]']]) for k in range(3)]
        m = out['inertia.upper_platform_mass']
        h = [float(th[self.index[f'{FIRST_MOMENT}[{k}]']]) for k in range(3)]
        if m <= 0.0:
            if any(h):
                raise ValueError('a first moment without mass has no mass centre')
            out['inertia.upper_platform_com'] = [0.0, 0.0, 0.0]
        else:
            out['inertia.upper_platform_com'] = [x / m for x in h]
        return out

    # -- bodies --------------------------------------------------------------------------
    def _bodies(self, model: RobotModel) -> list[Body]:
        p = len(self.names)
        ref = self.reference

        def body(name, size, terms, length):
            """terms: [(parameter, 4x4 or 1x1 coefficient)] of P unscaled."""
            basis = np.zeros((p, size, size))
            T = np.diag([1.0 / length] * 3 + [1.0]) if size == 4 else np.eye(1)
            used = []
            for pname, coef in terms:
                basis[self.index[pname]] += T @ coef @ T
                used.append(pname)
            return Body(name, np.zeros((size, size)), basis, tuple(dict.fromkeys(used)))

        def unit(i, j=None):
            E = np.zeros((4, 4))
            if j is None:
                E[i, i] = 1.0
            else:
                E[i, j] = E[j, i] = 1.0
            return E

        def diag_terms(base, order):
            """Terms of S for a diagonal tensor whose entries ``base[k]`` are about the
            body's axes ``order[k]`` (0, 1, 2 = x, y, z of the body frame used for P)."""
            out = []
            for k, axis in enumerate(order):
                d = [0.0, 0.0, 0.0]
                d[axis] = 1.0
                E = np.zeros((4, 4))
                E[:3, :3] = _sigma_of_diagonal(d)
                out.append((f'{base}[{k}]', E))
            return out

        bodies = []
        # cross: a point mass at S1 (h = 0), J1 about S1 in [e_h, n, z]
        bodies.append(body('cross', 4, [('inertia.cross_mass', unit(3))]
                           + diag_terms('inertia.cross_diagonal', (0, 1, 2)), model.r))
        # cylinder, frame [u, n, w] at S1; mass centre (l2 / 2, 0, 0)
        half = model.l2 / 2
        mass = unit(3)
        if ref == 'joint':
            mass = mass + half * unit(0, 3)
        bodies.append(body('cylinder', 4, [('inertia.cylinder_mass', mass)]
                           + diag_terms('inertia.cylinder_diagonal', (0, 1, 2)), model.l2))
        # piston, frame [n, w, u] at S3; mass centre (0, 0, l3 / 2)
        half = model.l3 / 2
        mass = unit(3)
        if ref == 'joint':
            mass = mass + half * unit(2, 3)
        bodies.append(body('piston', 4, [('inertia.piston_mass', mass)]
                           + diag_terms('inertia.piston_diagonal', (0, 1, 2)), model.l3))
        # lower platform: mass only
        lower = np.zeros((p, 1, 1))
        lower[self.index['inertia.lower_platform_mass'], 0, 0] = 1.0
        bodies.append(Body('lower platform', np.zeros((1, 1)), lower,
                           ('inertia.lower_platform_mass',)))
        # upper platform about H, platform frame: J = [[d0, p0, p1], [p0, d1, p2], [p1, p2, d2]]
        terms = [('inertia.upper_platform_mass', unit(3))]
        terms += diag_terms('inertia.upper_platform_diagonal', (0, 1, 2))
        for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
            terms.append((f'inertia.upper_platform_products[{k}]', -unit(i, j)))
        for k in range(3):
            terms.append((f'{FIRST_MOMENT}[{k}]', unit(k, 3)))
        bodies.append(body('upper platform', 4, terms, model.r))
        return bodies

    def consistency(self, theta: np.ndarray) -> dict[str, float]:
        """The smallest eigenvalue of each body's scaled pseudo-inertia matrix (kg): all
        >= 0 for a physically consistent vector."""
        return {b.name: b.min_eigenvalue(theta) for b in self.bodies}


def params_document(parameters: Mapping, header: Sequence[str] = ()) -> str:
    """A ROS 2 params file (``/**: ros__parameters:``, nested by the dotted names) of a flat
    parameter set, values written so that they read back exactly (``repr`` of floats)."""
    import yaml

    tree: dict = {}
    for name in _params.MODEL_PARAMETER_NAMES:
        if name not in parameters:
            continue
        value = parameters[name]
        node = tree
        parts = name.split('.')
        for key in parts[:-1]:
            node = node.setdefault(key, {})
        node[parts[-1]] = list(value) if isinstance(value, (list, tuple)) else value
    text = yaml.safe_dump({'/**': {'ros__parameters': tree}}, default_flow_style=None,
                          sort_keys=False, width=99)
    lines = [f'# {h}' if h else '#' for h in header]
    return '\n'.join(lines + [text.rstrip('\n')]) + '\n'
