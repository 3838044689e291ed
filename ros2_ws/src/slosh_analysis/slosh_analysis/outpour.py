"""Phase II's figures from the plant's truth: what was poured, how well, what was spilled.

The plant's ``~/liquid_state`` gives, per step, the outflow rate ``Q`` and the cumulative
volume that left since the reset (docs/OUTPOURING.md). :func:`outpour_metrics` turns those
series and the three phase boundaries into the ``outpour`` block of ``summary.json``
(docs/INTERFACES.md), with the definitions of docs/OUTPOURING.md, "What a pour is":

- the *flow episodes* are the maximal runs of samples with ``Q > 0`` (the weir gives exactly
  0 below the rim);
- *the pour's stream* runs from the first episode that begins at or after the start of
  phase II to the end of the last episode that began before the backward tilt: that is the
  liquid the pour let out, including what still leaves while the tank turns back. It
  *stops for good* at the end of that episode (``flow_end``);
- ``poured_volume`` is what left from the start of phase II until ``flow_end``;
- a *dribble* is any episode after the stream's first one: flow that starts again after it
  stopped (inside phase II it is still poured; in the backward tilt it is also a spill);
- ``spilled_volume_tilting`` is everything else that left: before phase II (the forward
  tilt) and in the backward tilt after ``flow_end``. The goal is 0 m^3.

Volumes come from the cumulative ``poured_volume`` field, so a sample the recorder missed
loses no liquid; the rates only decide where the episodes are. Pure numpy, no ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ['FlowEpisode', 'OUTPOUR_KEYS', 'flow_episodes', 'outpour_metrics', 'pour_error']

OUTPOUR_KEYS = ('commanded_volume', 'poured_volume', 'pour_error', 'duration',
                'peak_flow_rate', 'dribbles', 'spilled_volume_tilting')
"""The contract keys of summary.json's ``outpour`` (docs/INTERFACES.md)."""


@dataclass(frozen=True)
class FlowEpisode:
    """One run of outflow: samples ``first`` to ``last`` (inclusive) have Q > 0."""

    first: int
    last: int
    stop: int
    """Index of the first sample with Q = 0 after the run (``last`` if the data end first)."""
    start: float
    """Plant time of the first sample with Q > 0, s."""
    end: float
    """Plant time of the first sample with Q = 0 after it (the last sample's if none), s."""


def flow_episodes(t: np.ndarray, outflow_rate: np.ndarray) -> list[FlowEpisode]:
    """Return the runs of ``outflow_rate > 0`` in time order.

    Parameters
    ----------
    t : (n,) array
        Sample times, ascending, s.
    outflow_rate : (n,) array
        Q at those times, m^3/s.
    """
    t = np.asarray(t, dtype=float)
    flowing = np.asarray(outflow_rate, dtype=float) > 0.0
    if not flowing.any():
        return []
    edges = np.diff(np.concatenate([[False], flowing, [False]]).astype(np.int8))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)  # first index with Q = 0 after each run
    return [FlowEpisode(int(a), int(b - 1), int(min(b, len(t) - 1)), float(t[a]),
                        float(t[min(b, len(t) - 1)])) for a, b in zip(starts, stops)]


def pour_error(poured_volume: float, commanded_volume: float) -> float:
    """(poured - V_cmd) / V_cmd, docs/OUTPOURING.md."""
    return (poured_volume - commanded_volume) / commanded_volume


def _left_by(t: np.ndarray, cumulative: np.ndarray, time: float) -> float:
    """Return the cumulative outflow at the last sample at or before ``time`` (0 before)."""
    index = int(np.searchsorted(t, time, side='right')) - 1
    return float(cumulative[index]) if index >= 0 else 0.0


def _episode_volume(cumulative: np.ndarray, episode: FlowEpisode) -> float:
    """m^3 that left from the sample before the episode to the one that ends it."""
    before = float(cumulative[episode.first - 1]) if episode.first > 0 else 0.0
    return float(cumulative[episode.stop]) - before


def outpour_metrics(t: np.ndarray, outflow_rate: np.ndarray, poured_volume: np.ndarray,
                    commanded_volume: float, pour_start: float, backward_start: float
                    ) -> dict[str, float | int | None]:
    """Return the ``outpour`` block of ``summary.json`` (module docstring for the definitions).

    Parameters
    ----------
    t, outflow_rate, poured_volume : (n,) arrays
        The plant's liquid state from the reset on: stamps (s, ascending), Q (m^3/s) and the
        volume that left since the reset (m^3, non-decreasing).
    commanded_volume : float
        V_cmd of the Pour goal, m^3 (> 0).
    pour_start : float
        Plant time at which phase II began (the Pour goal), s.
    backward_start : float
        Plant time at which the backward tilt began, s.

    Returns
    -------
    dict
        The contract keys :data:`OUTPOUR_KEYS`, plus ``flow_start`` and ``flow_end`` (plant
        time, s; None without a stream), ``spilled_before_pour`` and
        ``spilled_after_stream`` (m^3), ``flow_episodes`` (every episode's start, end and
        volume), ``flow_stopped`` (False if the stream still ran when the data ended) and
        ``left_volume`` (everything that left, m^3). ``duration`` is
        ``flow_end - pour_start`` (s), 0 without a stream; ``pour_error`` is -1 then.

    Raises
    ------
    ValueError
        If the commanded volume is not positive and finite, or the series do not match.
    """
    if not (math.isfinite(commanded_volume) and commanded_volume > 0.0):
        raise ValueError(f'commanded_volume must be finite and > 0, got {commanded_volume!r}')
    t = np.asarray(t, dtype=float)
    rate = np.asarray(outflow_rate, dtype=float)
    cumulative = np.asarray(poured_volume, dtype=float)
    if not (t.shape == rate.shape == cumulative.shape and t.ndim == 1):
        raise ValueError(f't, outflow_rate and poured_volume must be 1-D of one length, got '
                         f'{t.shape}, {rate.shape}, {cumulative.shape}')
    episodes = flow_episodes(t, rate)
    stream = [e for e in episodes if pour_start <= e.start < backward_start]
    total = float(cumulative[-1]) if len(cumulative) else 0.0
    at_pour = _left_by(t, cumulative, pour_start)
    if stream:
        flow_start, flow_end = stream[0].start, stream[-1].end
        # The stream's end: the first sample with Q = 0 after its last episode.
        at_end = float(cumulative[stream[-1].stop])
        inside = slice(stream[0].first, stream[-1].last + 1)
        peak = float(np.max(rate[inside]))
    else:
        flow_start = flow_end = None
        at_end, peak = at_pour, 0.0
    after = [e for e in episodes if e.start >= pour_start]
    poured = at_end - at_pour
    return {
        'commanded_volume': float(commanded_volume),
        'poured_volume': poured,
        'pour_error': pour_error(poured, commanded_volume),
        'duration': (flow_end - pour_start) if flow_end is not None else 0.0,
        'peak_flow_rate': peak,
        'dribbles': max(len(after) - 1, 0),
        'spilled_volume_tilting': at_pour + (total - at_end),
        'spilled_before_pour': at_pour,
        'spilled_after_stream': total - at_end,
        'flow_start': flow_start,
        'flow_end': flow_end,
        'left_volume': total,
        'flow_stopped': bool(stream) and bool(rate[stream[-1].stop] == 0.0),
        'flow_episodes': [{'start': e.start, 'end': e.end,
                           'volume': _episode_volume(cumulative, e)} for e in episodes],
    }
