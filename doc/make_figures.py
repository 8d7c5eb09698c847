#!/usr/bin/env python3
"""Figures for the README: tau_lock along the three scenarios (both lower-axis variants).

Usage: ``.venv/bin/python doc/make_figures.py`` (writes ``doc/tau_lock.png``).
"""

from __future__ import annotations

import os
import sys

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))

from hybrid_robot_dynamics import build_model, inverse_dynamics  # noqa: E402
from hybrid_robot_dynamics.trajectories import SCENARIOS, scenario_state, time_grid  # noqa: E402


def main() -> int:
    t = time_grid(0.01, 3.0)
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for ref, style in (('joint', '-'), ('com', '--')):
        model = build_model({'inertia.reference': ref})
        for name in SCENARIOS:
            res = inverse_dynamics(model, scenario_state(name, t, model.h))
            ax.plot(t, res.lock_torque, style, label=f'{name} ({ref})')
    ax.axhline(0.0, color='k', lw=0.6)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('tau_lock [N m] (about +z, on the lower platform)')
    ax.set_title('Yaw moment the translation lock must supply (vertical lower U-joint axes)')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    out = os.path.join(HERE, 'tau_lock.png')
    fig.savefig(out, dpi=100)
    print(f'wrote {os.path.relpath(out)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
