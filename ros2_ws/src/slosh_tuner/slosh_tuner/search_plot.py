"""One PNG of a tuning: where the box search looked, what held, and how fast it improved.

Three panels show the candidates in the (f1, f2), (f1, f3) and (f2, f3) projections: the
initial search box (dashed), the infeasible candidates (grey) and the feasible ones (coloured
by their linear settling time), the chosen gains and the paper's (1.8566, 2.4191, 0.5634). The
fourth shows the best feasible settling time against the evaluations. ``slosh-tune --plot``
draws it from a TunePID response (``return_candidates``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use('Agg')

import matplotlib.pyplot as plt  # noqa: E402 - after the backend choice
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

__all__ = ['PLOT_DPI', 'PLOT_SIZE', 'write_search_plot']

PLOT_SIZE = (12.0, 9.0)
"""Inches; with :data:`PLOT_DPI` a 1200 x 900 px PNG."""
PLOT_DPI = 100
PROJECTIONS = ((0, 1), (0, 2), (1, 2))
NAMES = ('f1 (= p)', 'f2 (= d)', 'f3 (= i)')


def write_search_plot(path: str | Path, candidates: np.ndarray, feasible: np.ndarray,
                      settling_time: np.ndarray, history_evaluations: Sequence[int],
                      history_best: Sequence[float], lower: Sequence[float],
                      upper: Sequence[float], chosen: Sequence[float] | None,
                      paper: Sequence[float], title: str = '') -> Path:
    """Write the search plot.

    Parameters
    ----------
    path : path-like
        The PNG to write (its folder is created).
    candidates : (N, 3) array
        Every candidate (f1, f2, f3) evaluated.
    feasible : (N,) bool array
        Constraints (a)-(e) held.
    settling_time : (N,) array
        Linear settling time of eta, s.
    history_evaluations, history_best : sequences
        Per search iteration: evaluations so far, best feasible settling time so far (s, inf
        before the first feasible candidate).
    lower, upper : 3 floats each
        The initial box.
    chosen : 3 floats or None
        The gains the tuning returned (None: it found none).
    paper : 3 floats
        The paper's (f1, f2, f3).
    title : str
        Figure title.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        If the arrays' lengths disagree.
    """
    candidates = np.asarray(candidates, dtype=float).reshape(-1, 3)
    feasible = np.asarray(feasible, dtype=bool)
    settling_time = np.asarray(settling_time, dtype=float)
    if not len(candidates) == len(feasible) == len(settling_time):
        raise ValueError(f'{len(candidates)} candidates, {len(feasible)} feasibility flags and '
                         f'{len(settling_time)} settling times: they must match')
    if len(history_evaluations) != len(history_best):
        raise ValueError('history_evaluations and history_best must have the same length')
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure, axes = plt.subplots(2, 2, figsize=PLOT_SIZE, layout='constrained')
    good = candidates[feasible]
    times = settling_time[feasible]
    scatter = None
    for ax, (a, b) in zip(axes.flat, PROJECTIONS):
        ax.add_patch(Rectangle((lower[a], lower[b]), upper[a] - lower[a], upper[b] - lower[b],
                               fill=False, linestyle='--', edgecolor='black',
                               label='initial search box'))
        bad = candidates[~feasible]
        ax.scatter(bad[:, a], bad[:, b], s=6, c='0.75', marker='x', linewidths=0.6,
                   label=f'infeasible ({len(bad)})')
        scatter = ax.scatter(good[:, a], good[:, b], s=9, c=times, cmap='viridis_r',
                             label=f'feasible ({len(good)})')
        if chosen is not None:
            ax.plot(chosen[a], chosen[b], '*', color='red', markersize=16,
                    markeredgecolor='black', label='chosen gains')
        ax.plot(paper[a], paper[b], 'D', color='orange', markersize=9, markeredgecolor='black',
                label="paper's gains")
        ax.set_xlabel(NAMES[a])
        ax.set_ylabel(NAMES[b])
        ax.set_title(f'candidates in ({NAMES[a][:2]}, {NAMES[b][:2]})')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=7)
    if scatter is not None and len(good):
        figure.colorbar(scatter, ax=axes[0, 1], label='linear settling time of eta [s]')
    ax = axes[1, 1]
    best = np.asarray(history_best, dtype=float)
    shown = np.isfinite(best)
    ax.step(np.asarray(history_evaluations)[shown], best[shown], where='post',
            label='best feasible so far')
    ax.set_xlabel('evaluations')
    ax.set_ylabel('settling time [s]')
    ax.set_title('best linear settling time against evaluations')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    figure.suptitle(title or 'slosh-tune: the box search')
    figure.savefig(path, dpi=PLOT_DPI)
    plt.close(figure)
    return path
