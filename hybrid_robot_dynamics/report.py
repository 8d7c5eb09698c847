"""Outputs for people and other programs: the exchange CSV, the summary table, the plots.

CSV (doc/model.md, "CSV exchange format"): header ``t,lambda_A..F,v_A..F,f_A..F,P_A..F``, one
row per sample, every value written with ``%.17g``. Arrays are (N, 6) in the order A..F, SI
units. Files are written through :mod:`.outputs`: an exclusive temporary beside the target,
renamed over it when complete, removed on any failure.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence, TextIO

import numpy as np

from . import outputs
from .model import LEG_NAMES

CSV_COLUMNS: tuple[str, ...] = ('t',) + tuple(
    f'{q}_{leg}' for q in ('lambda', 'v', 'f', 'P') for leg in LEG_NAMES)
"""Columns of the exchange CSV, in order."""


def csv_table(t, displacement, velocity, force, power) -> np.ndarray:
    """The (N, 25) table of the exchange CSV."""
    t = np.asarray(t, dtype=float).reshape(-1, 1)
    return np.hstack([t] + [np.asarray(a, dtype=float) for a in
                            (displacement, velocity, force, power)])


def csv_header(extra_names: Sequence[str] = ()) -> str:
    """The header line of the exchange CSV (with a newline), ``extra_names`` appended."""
    return ','.join(list(CSV_COLUMNS) + list(extra_names)) + '\n'


def write_rows(fh: TextIO, table: np.ndarray) -> None:
    """Rows of a (N, columns) table, each value with ``%.17g`` (no ``-0``)."""
    for row in np.asarray(table, dtype=float) + 0.0:
        fh.write(','.join('%.17g' % v for v in row) + '\n')


def open_csv(path: str):
    """A context manager: the text file to write the CSV ``path`` to (exclusive temporary,
    renamed over ``path`` on a clean exit, removed otherwise; see :mod:`.outputs`)."""
    return outputs.atomic_file(path, 'w', encoding='ascii', newline='\n')


def write_csv(path: str, t, displacement, velocity, force, power,
              extra: Sequence[tuple[str, np.ndarray]] = ()) -> None:
    """Write the exchange CSV atomically (see :func:`open_csv`). ``extra`` adds named columns
    after the exchange format's."""
    table = csv_table(t, displacement, velocity, force, power)
    for _, col in extra:
        table = np.hstack([table, np.asarray(col, dtype=float).reshape(-1, 1)])
    with open_csv(path) as fh:
        fh.write(csv_header([name for name, _ in extra]))
        write_rows(fh, table)


def read_csv(path: str) -> tuple[list[str], np.ndarray]:
    """Header and (N, columns) values of a CSV written by :func:`write_csv`."""
    with open(path, encoding='ascii') as fh:
        header = fh.readline().strip().split(',')
    data = np.loadtxt(path, delimiter=',', skiprows=1, ndmin=2)
    return header, data


def summary_text(t, force, power, static_force: Sequence[float] | None = None,
                 title: str = '') -> str:
    """A table of peak |f| and |P| per actuator (with the time of each peak) and, if given,
    the static (gravity-only) forces at the start pose."""
    t = np.asarray(t, dtype=float)
    force = np.asarray(force, dtype=float)
    power = np.asarray(power, dtype=float)
    lines = []
    if title:
        lines.append(title)
    head = f'{"actuator":>8} {"peak |f| [N]":>13} {"at t [s]":>9} {"peak |P| [W]":>13} ' \
           f'{"at t [s]":>9}'
    if static_force is not None:
        head += f' {"static f [N]":>13}'
    lines.append(head)
    for k, leg in enumerate(LEG_NAMES):
        i_f = int(np.argmax(np.abs(force[:, k])))
        i_p = int(np.argmax(np.abs(power[:, k])))
        row = (f'{leg:>8} {abs(force[i_f, k]):13.6f} {t[i_f]:9.3f} '
               f'{abs(power[i_p, k]):13.6f} {t[i_p]:9.3f}')
        if static_force is not None:
            row += f' {static_force[k]:13.6f}'
        lines.append(row)
    lines.append(f'{len(t)} samples, t = {t[0]:g} .. {t[-1]:g} s; f > 0 pushes a leg longer')
    return '\n'.join(lines)


def lock_text(t, lock_torque, static_lock_torque: float, lower_first_axis: str) -> str:
    """One line on tau_lock: its peak |tau_lock| (and when) and its static value at the start
    pose."""
    t = np.asarray(t, dtype=float)
    tau = np.asarray(lock_torque, dtype=float)
    if lower_first_axis != 'vertical':
        return (f'tau_lock = 0: the {lower_first_axis} lower U-joint axes hold the lower '
                'platform\'s yaw')
    i = int(np.argmax(np.abs(tau)))
    return (f'lock moment tau_lock (about +z, on the lower platform): peak |tau_lock| = '
            f'{abs(tau[i]):.6f} N m at t = {t[i]:.3f} s; static at the start pose '
            f'{static_lock_torque:.6f} N m')


def plot(path: str, t, force, power, title: str = '') -> None:
    """Forces and powers of the lower (A, B, C) and upper (D, E, F) module over time, as the
    paper's Figs. 4-11 show them, written to ``path`` (format from its extension, png when
    it has none) through an exclusive temporary."""
    with outputs.atomic_path(path) as tmp:
        save_plot(tmp, plot_format(path), t, force, power, title)


def save_plot(file, fmt: str, t, force, power, title: str = '') -> None:
    """The figure of :func:`plot`, saved to ``file`` (a path or a file object) in ``fmt``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t = np.asarray(t, dtype=float)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    panels = ((0, 0, force, slice(0, 3), 'force f [N]', 'lower module (A, B, C)'),
              (0, 1, force, slice(3, 6), 'force f [N]', 'upper module (D, E, F)'),
              (1, 0, power, slice(0, 3), 'power P [W]', ''),
              (1, 1, power, slice(3, 6), 'power P [W]', ''))
    styles = ('-', '--', ':')
    for row, col, data, legs, ylabel, head in panels:
        ax = axes[row][col]
        for j, k in enumerate(range(legs.start, legs.stop)):
            ax.plot(t, np.asarray(data)[:, k], styles[j], label=LEG_NAMES[k])
        ax.set_ylabel(ylabel)
        if head:
            ax.set_title(head)
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best')
    for ax in axes[1]:
        ax.set_xlabel('t [s]')
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    try:
        fig.savefig(file, dpi=110, format=fmt)
    finally:
        plt.close(fig)


def plot_format(path: str) -> str:
    """The image format of a plot path: its extension (``png`` when it has none)."""
    return Path(path).suffix[1:].lower() or 'png'


def check_plot_path(path: str) -> None:
    """Refuse a plot path whose extension matplotlib cannot write (before any work is done):
    :class:`outputs.OutputError` naming the path and the formats."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.backend_bases import FigureCanvasBase

    formats = FigureCanvasBase.get_supported_filetypes()
    if plot_format(path) not in formats:
        raise outputs.OutputError(f'{path}: cannot write a plot in format '
                                  f'{plot_format(path)!r}; use one of '
                                  + ', '.join(sorted(formats)))
