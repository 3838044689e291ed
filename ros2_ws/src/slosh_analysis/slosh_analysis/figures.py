"""The paper's Figs. 3-14 and an overview, as PNG files, from a recorded pour.

Per phase (forward = Phase I plus the hold, backward = Phase III), on the phase's own time
axis: q1 and q2 against their references (Figs. 3-4), the grasp-point path (Fig. 5), q_t and
q_p (Figs. 6-7), ``q_t - (-eta_c)`` and ``eta - eta_c`` with their bounds (Figs. 8-9, 13-14),
and u1, u2, u3 with their limits (Figs. 10-12). A pour with phase II adds ``outpour.png``:
the liquid volume, the outflow rate and the head over the rim against time, with the tank
angle, over the whole run (docs/OUTPOURING.md). Matplotlib runs with the Agg backend.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use('Agg')

import matplotlib.pyplot as plt  # noqa: E402 - after the backend choice
import numpy as np  # noqa: E402

from slosh_analysis.analysis import PhaseWindow, RunSeries  # noqa: E402

__all__ = ['MAX_POINTS', 'PHASE_FIGURE_WINDOWS', 'write_figures']

MAX_POINTS = 5000
"""Samples per curve at most (decimated evenly; the extremes are in summary.json)."""
PHASE_FIGURE_WINDOWS = ('forward', 'backward')
"""The windows that get the paper's per-phase figures (phase II has outpour.png)."""


def _decimate(*arrays: np.ndarray) -> list[np.ndarray]:
    n = len(arrays[0])
    if n <= MAX_POINTS:
        return list(arrays)
    index = np.linspace(0, n - 1, MAX_POINTS).round().astype(int)
    return [a[index] for a in arrays]


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _grasp_point(q1: np.ndarray, q2: np.ndarray, link_lengths: Sequence[float]) -> np.ndarray:
    l1, l2 = link_lengths
    return np.stack([l1 * np.cos(q1) + l2 * np.cos(q1 + q2),
                     l1 * np.sin(q1) + l2 * np.sin(q1 + q2)], axis=-1)


def _phase_figures(series: RunSeries, window: PhaseWindow, directory: Path,
                   critical_angle: float, torque_limits: Sequence[float],
                   link_lengths: Sequence[float]) -> list[Path]:
    name = window.name
    j = (series.t >= window.start) & (series.t < window.end)
    s = (series.status_t >= window.start) & (series.status_t < window.end)
    lq = (series.liquid_t >= window.start) & (series.liquid_t < window.end)
    tj, q = _decimate(series.t[j] - window.start, series.q[j])
    ts, error, force, tank_ref, s_abs = _decimate(
        series.status_t[s] - window.start, series.tracking_error[s],
        series.generalized_force[s], series.tank_reference[s], series.status_t[s])
    tl, q_p, eta = _decimate(series.liquid_t[lq] - window.start, series.liquid_angle[lq],
                             series.eta[lq])
    reference = series.q_at(s_abs) + error if len(s_abs) else np.empty((0, 3))
    paths = []
    label = f'{name} tilting'

    def plot(stem: str, title: str, ylabel: str, curves: list[tuple], bounds=()) -> None:
        fig, ax = plt.subplots(figsize=(7, 4))
        for t, y, style, text in curves:
            ax.plot(t, y, style, label=text, linewidth=1.2)
        for value, text in bounds:
            ax.axhline(value, color='red', linestyle='--', linewidth=1.0, label=text)
        ax.set_title(title)
        ax.set_xlabel('time since the phase started [s]')
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
        paths.append(_save(fig, directory / f'{name}_{stem}.png'))

    plot('fig03_q1', f'Fig. 3 ({label}): q1 and its reference [rad]', 'q1 [rad]',
         [(tj, q[:, 0], '-', 'q1'), (ts, reference[:, 0], '--', 'q1 reference')])
    plot('fig04_q2', f'Fig. 4 ({label}): q2 and its reference [rad]', 'q2 [rad]',
         [(tj, q[:, 1], '-', 'q2'), (ts, reference[:, 1], '--', 'q2 reference')])

    fig, ax = plt.subplots(figsize=(6, 6))
    actual = _grasp_point(q[:, 0], q[:, 1], link_lengths)
    wanted = _grasp_point(reference[:, 0], reference[:, 1], link_lengths)
    ax.plot(actual[:, 0], actual[:, 1], '-', label='grasp point')
    ax.plot(wanted[:, 0], wanted[:, 1], '--', label='reference')
    if len(actual):
        ax.plot(actual[0, 0], actual[0, 1], 'go', label='start')
        ax.plot(actual[-1, 0], actual[-1, 1], 'rs', label='end')
    ax.set_title(f'Fig. 5 ({label}): grasp-point path (x, y) [m]')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    paths.append(_save(fig, directory / f'{name}_fig05_grasp_path.png'))

    plot('fig06_tank_angle', f'Fig. 6 ({label}): tank angle q_t [rad]', 'q_t [rad]',
         [(tj, q[:, 2], '-', 'q_t'), (ts, tank_ref, '--', 'q_t reference')],
         [(-critical_angle, '-eta_c')])
    plot('fig07_liquid_angle', f'Fig. 7 ({label}): liquid angle q_p [rad]', 'q_p [rad]',
         [(tl, q_p, '-', 'q_p')])
    number = 8 if name == 'forward' else 13
    plot(f'fig{number:02d}_tank_bound', f'Fig. {number} ({label}): q_t - (-eta_c) [rad] '
         '(constraint (9): >= 0)', 'q_t + eta_c [rad]',
         [(tj, q[:, 2] + critical_angle, '-', 'q_t - (-eta_c)')], [(0.0, 'bound 0')])
    number = 9 if name == 'forward' else 14
    plot(f'fig{number:02d}_eta_bound', f'Fig. {number} ({label}): eta - eta_c [rad] '
         '(constraint (8): <= 0)', 'eta - eta_c [rad]',
         [(tl, eta - critical_angle, '-', 'eta - eta_c')],
         [(0.0, 'bound 0 (eta = eta_c)'), (-2 * critical_angle, 'eta = -eta_c')])
    for index in range(3):
        limit = torque_limits[index]
        plot(f'fig{10 + index:02d}_u{index + 1}',
             f'Fig. {10 + index} ({label}): generalized force u{index + 1} [N m]',
             f'u{index + 1} [N m]', [(ts, force[:, index], '-', f'u{index + 1}')],
             [(limit, f'+u_p,{index + 1} = {limit:g}'), (-limit, f'-u_p,{index + 1}')])
    return paths


def _overview(series: RunSeries, windows: Sequence[PhaseWindow], directory: Path,
              critical_angle: float, torque_limits: Sequence[float]) -> Path:
    origin = windows[0].start if windows else (series.t[0] if len(series.t) else 0.0)
    tj, q = _decimate(series.t - origin, series.q)
    tl, eta = _decimate(series.liquid_t - origin, series.eta)
    ts, force, tank_ref = _decimate(series.status_t - origin, series.generalized_force,
                                    series.tank_reference)
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    ax = axes[0, 0]
    ax.plot(tj, q[:, 2], label='q_t')
    ax.plot(ts, tank_ref, '--', label='q_t reference')
    ax.axhline(-critical_angle, color='red', linestyle=':', label='-eta_c')
    ax.set_ylabel('tank angle [rad]')
    ax.set_title('tank angle q_t [rad]')
    ax = axes[0, 1]
    ax.plot(tl, eta, label='eta = q_p - q_t')
    for bound in (critical_angle, -critical_angle):
        ax.axhline(bound, color='red', linestyle='--')
    ax.set_ylabel('eta [rad]')
    ax.set_title('liquid surface vs tank bottom eta [rad], bounds +-eta_c')
    ax = axes[1, 0]
    ax.plot(tj, q[:, 0], label='q1')
    ax.plot(tj, q[:, 1], label='q2')
    ax.set_ylabel('arm joints [rad]')
    ax.set_title('arm q1, q2 [rad]')
    ax = axes[1, 1]
    for index in range(3):
        ax.plot(ts, force[:, index] / torque_limits[index],
                label=f'u{index + 1} / u_p,{index + 1}')
    for bound in (1.0, -1.0):
        ax.axhline(bound, color='red', linestyle='--')
    ax.set_ylabel('u_i / u_p,i [1]')
    ax.set_title('generalized forces relative to their limits [1]')
    for ax in axes.flat:
        for window in windows:
            ax.axvline(window.start - origin, color='grey', linestyle=':', linewidth=0.8)
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel('time since the forward tilt started [s]')
    poured = any(w.name == 'pour' for w in windows)
    fig.suptitle('slosh pour overview: forward tilt, '
                 f'{"pour (phase II)" if poured else "hold at -eta_c"}, backward tilt')
    return _save(fig, directory / 'overview.png')


def _outpour(series: RunSeries, windows: Sequence[PhaseWindow], directory: Path,
             commanded_volume: float | None) -> Path:
    """Volume, outflow rate, head and tank angle against time, the phases marked."""
    origin = windows[0].start if windows else float(series.liquid_t[0])
    tl, volume, rate, head, left = _decimate(series.liquid_t - origin, series.volume,
                                             series.outflow_rate, series.head,
                                             series.poured_volume)
    tj, q = _decimate(series.t - origin, series.q)
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    ax = axes[0]
    ax.plot(tl, volume * 1e3, label='volume in the tank')
    ax.plot(tl, left * 1e3, '--', label='volume that left (cumulative)')
    if commanded_volume:
        ax.axhline(commanded_volume * 1e3, color='green', linestyle=':',
                   label=f'commanded {commanded_volume * 1e3:.4g} L')
    ax.set_ylabel('volume [L]')
    ax.set_title('liquid volume [L = 1e-3 m^3]')
    ax = axes[1]
    ax.plot(tl, rate * 1e3, label='outflow rate Q')
    ax.set_ylabel('Q [L/s]')
    ax.set_title('outflow rate over the rim [L/s]')
    ax = axes[2]
    ax.plot(tl, head * 1e3, label='head over the rim')
    ax.set_ylabel('h [mm]')
    ax.set_title('head above the rim, normal to the surface [mm]')
    ax = axes[3]
    ax.plot(tj, q[:, 2], label='q_t')
    ax.set_ylabel('q_t [rad]')
    ax.set_title('tank angle q_t [rad]')
    ax.set_xlabel('time since the forward tilt started [s]')
    for ax in axes:
        for window in windows:
            ax.axvline(window.start - origin, color='grey', linestyle=':', linewidth=0.8)
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    fig.suptitle('phase II: forward tilt, pour, backward tilt (dotted: phase starts)')
    return _save(fig, directory / 'outpour.png')


def write_figures(series: RunSeries, windows: Sequence[PhaseWindow], directory: str | Path,
                  critical_angle: float, torque_limits: Sequence[float],
                  link_lengths: Sequence[float], commanded_volume: float | None = None
                  ) -> list[Path]:
    """Write every figure of a pour.

    Parameters
    ----------
    series : RunSeries
        The recorded run.
    windows : sequence of PhaseWindow
        Forward and backward (:data:`PHASE_FIGURE_WINDOWS` get the per-phase figures), and
        ``pour`` between them with phase II.
    directory : path-like
        Created if missing.
    critical_angle : float
        eta_c, rad.
    torque_limits : sequence of 3 float
        u_p,i, N m.
    link_lengths : sequence of 2 float
        l1, l2, m (Table I), for the grasp point.
    commanded_volume : float, optional
        V_cmd of phase II, m^3, drawn in ``outpour.png``.

    Returns
    -------
    list of pathlib.Path
        The PNG files: the per-phase ones, then ``outpour.png`` (with a ``pour`` window and
        the volume recorded), the overview last.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for window in windows:
        if window.name in PHASE_FIGURE_WINDOWS:
            paths += _phase_figures(series, window, directory, critical_angle, torque_limits,
                                    link_lengths)
    if (any(w.name == 'pour' for w in windows) and len(series.volume)
            and len(series.volume) == len(series.liquid_t)):
        paths.append(_outpour(series, windows, directory, commanded_volume))
    paths.append(_overview(series, windows, directory, critical_angle, torque_limits))
    return paths
