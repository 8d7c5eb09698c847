"""What ``identify`` tells: the report (a JSON document), the summary lines, the plot."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model import LEG_NAMES
from .pipeline import Identification, Observations, Options, base_terms


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _legs(values) -> dict[str, float | None]:
    return {leg: _num(v) for leg, v in zip(LEG_NAMES, values)}


def report_document(obs: Observations, ident: Identification, opt: Options, *, bag: str,
                    topic: str, prior: str, output: str, seconds: float) -> dict[str, Any]:
    """The report: the recording, the settings, rank, condition number, each base parameter
    with its value and relative standard deviation (and the prior's value), the residuals per
    actuator of the identified, least-squares and prior parameters on the data, the
    parameters written and every body's smallest pseudo-inertia eigenvalue."""
    ls = ident.least_squares
    prior_base = ident.base.base(ident.theta_prior)
    ident_base = ident.base.base(ident.theta)
    base = []
    for i, name in enumerate(ident.base.names):
        base.append({
            'name': name,
            'terms': base_terms(ident.base, i, ident.names),
            'least_squares': _num(ls.theta_base[i]),
            'identified': _num(ident_base[i]),
            'prior': _num(prior_base[i]),
            'std': _num(ls.std[i]),
            'relative_std_percent': _num(100.0 * ls.relative_std[i]),
        })
    return {
        'bag': bag,
        'topic': topic,
        'prior': prior,
        'output': output,
        'recording': {
            'samples': obs.samples,
            'duration_s': _num(obs.duration_s),
            'rate_hz': _num(obs.rate_hz),
            'observations': int(len(obs.t)),
            'decimated_rate_hz': _num(obs.decimated_rate_hz),
            'notes': list(obs.notes),
        },
        'settings': {k: getattr(opt, k) for k in opt.__dataclass_fields__},
        'parameters': len(ident.names),
        'rank': ident.base.rank,
        'condition_number': _num(ls.condition),
        'not_seen': [ident.names[j] for j in ident.base.unidentifiable],
        'noise_std_N': _legs(ls.weights),
        'base_parameters': base,
        'relative_rms_residual_percent': {
            k: _legs(100.0 * np.asarray(v)) for k, v in ident.residuals.items()},
        'identified_parameters': ident.parameters,
        'pseudo_inertia_min_eigenvalue_kg': {
            'identified': {k: _num(v) for k, v in ident.consistent.min_eigenvalues.items()},
            'least_squares': {k: _num(v) for k, v in ident.least_squares_eigenvalues.items()},
        },
        'solver': {'status': ident.consistent.status,
                   'seconds': _num(ident.consistent.solve_seconds)},
        'seconds': _num(seconds),
    }


def summary_lines(obs: Observations, ident: Identification) -> list[str]:
    """A few lines for the terminal."""
    ls = ident.least_squares
    out = [f'{obs.samples} samples ({obs.duration_s:.4g} s at {obs.rate_hz:.5g} Hz), '
           f'{len(obs.t)} observations at {obs.decimated_rate_hz:.4g} Hz',
           f'rank {ident.base.rank} of {len(ident.names)} parameters, condition number '
           f'{ls.condition:.4g} (weighted base regressor, unit columns)']
    for note in obs.notes:
        out.append(f'note: {note}')
    worst = int(np.argmax(ls.relative_std))
    out.append(f'largest relative standard deviation {100 * ls.relative_std[worst]:.3g} % '
               f'({ident.base.names[worst]})')
    for key, label in (('identified', 'identified'), ('prior', 'prior')):
        vals = ' '.join(f'{leg} {100 * v:.3g}' for leg, v in zip(LEG_NAMES,
                                                                ident.residuals[key]))
        out.append(f'relative RMS force residual, {label:>10}: {vals} %')
    bad = {k: v for k, v in ident.least_squares_eigenvalues.items() if v < 0}
    if bad:
        out.append('the plain least-squares solution is not a physical body ('
                   + ', '.join(f'{k}' for k in bad) + '); the written one is')
    return out


def save_plot(path, obs: Observations, ident: Identification, title: str) -> None:
    """Measured (filtered) and predicted forces of the six actuators over time: the
    identified parameters' and the prior's, saved to ``path`` (format from its suffix)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from ..report import plot_format

    fig, axes = plt.subplots(3, 2, figsize=(12, 9), sharex=True)
    t = obs.t
    for k in range(6):
        ax = axes[k % 3][k // 3]
        ax.plot(t, obs.f[:, k], '-', color='0.3', lw=1.6, label='measured (filtered)')
        ax.plot(t, ident.predicted['identified'][:, k], '--', color='tab:blue', lw=1.0,
                label=f'identified ({100 * ident.residuals["identified"][k]:.2g} %)')
        ax.plot(t, ident.predicted['prior'][:, k], ':', color='tab:red', lw=1.0,
                label=f'prior ({100 * ident.residuals["prior"][k]:.2g} %)')
        ax.set_ylabel(f'f_{LEG_NAMES[k]} [N]')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    for ax in axes[2]:
        ax.set_xlabel('t [s]')
    fig.suptitle(title)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=100, format=plot_format(str(path)))
    finally:
        plt.close(fig)
