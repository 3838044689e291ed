"""A recorded pour on a uniform grid of plant time, for the animation and the 3D scene.

Each stream keeps its own stamps in the recording (joint states, controller status, liquid
state); :func:`resample` takes at each grid time the latest sample stamped at or before it
(zero-order hold, like a recorder's last value), the first sample before a stream starts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ['Sample', 'Track', 'grid', 'resample', 'track_of_series']


@dataclass(frozen=True)
class Sample:
    """The pour at one instant of plant time; angles in rad, forces in N m."""

    t: float
    q: np.ndarray
    """(3,) q1, q2, q_t."""
    liquid_angle: float
    eta: float
    phase: int
    tank_reference: float
    generalized_force: np.ndarray
    """(3,) u."""
    volume: float = float('nan')
    """m^3 of liquid (NaN: not recorded)."""
    head: float = float('nan')
    """m above the rim."""
    outflow_rate: float = float('nan')
    """Q, m^3/s."""


@dataclass(frozen=True)
class Track:
    """A pour sampled at ``rate`` Hz of plant time; angles in rad, forces in N m."""

    rate: float
    t: np.ndarray
    """(k,) plant time, s."""
    q: np.ndarray
    """(k, 3) q1, q2, q_t."""
    liquid_angle: np.ndarray
    """(k,) q_p."""
    eta: np.ndarray
    """(k,) q_p - q_t."""
    phase: np.ndarray
    """(k,) ControllerStatus phase (0 idle, 1 forward, 2 backward)."""
    tank_reference: np.ndarray
    """(k,) reference of q_t."""
    generalized_force: np.ndarray
    """(k, 3) u after saturation."""
    volume: np.ndarray
    """(k,) m^3 of liquid in the tank (NaN where not recorded)."""
    head: np.ndarray
    """(k,) m above the rim."""
    outflow_rate: np.ndarray
    """(k,) Q, m^3/s."""

    def __len__(self) -> int:
        return len(self.t)

    def sample(self, k: int) -> Sample:
        """Return grid instant ``k``."""
        return Sample(t=float(self.t[k]), q=self.q[k], liquid_angle=float(self.liquid_angle[k]),
                      eta=float(self.eta[k]), phase=int(self.phase[k]),
                      tank_reference=float(self.tank_reference[k]),
                      generalized_force=self.generalized_force[k],
                      volume=float(self.volume[k]), head=float(self.head[k]),
                      outflow_rate=float(self.outflow_rate[k]))


def grid(start: float, end: float, rate: float) -> np.ndarray:
    """Return ``start + k / rate`` for every k >= 0 with ``start + k / rate <= end``."""
    if not rate > 0.0:
        raise ValueError(f'rate must be > 0 Hz, got {rate}')
    if not end >= start:
        return np.empty(0)
    count = int(np.floor((end - start) * rate + 1e-9)) + 1
    return start + np.arange(count) / rate


def _hold(stamps: np.ndarray, values: np.ndarray, times: np.ndarray, fill: Any) -> np.ndarray:
    values = np.asarray(values)
    if len(stamps) == 0:
        return np.full((len(times),) + values.shape[1:], fill)
    index = np.clip(np.searchsorted(stamps, times, side='right') - 1, 0, len(stamps) - 1)
    return values[index]


def resample(rate: float, t: np.ndarray, q: np.ndarray, liquid_t: np.ndarray,
             liquid_angle: np.ndarray, eta: np.ndarray, status_t: np.ndarray,
             phase: np.ndarray, tank_reference: np.ndarray, generalized_force: np.ndarray,
             start: float | None = None, end: float | None = None,
             volume: np.ndarray | None = None, head: np.ndarray | None = None,
             outflow_rate: np.ndarray | None = None) -> Track:
    """Sample every stream at ``rate`` Hz from ``start`` to ``end`` (default: the joint states').

    Stamps must be sorted ascending (the recording's are, after deduplication). A stream
    without samples reads NaN (phase 0); so do ``volume``, ``head`` and ``outflow_rate``
    (at the liquid stamps) when not given.
    """
    t = np.asarray(t, dtype=float)
    if start is None:
        start = float(t[0]) if len(t) else 0.0
    if end is None:
        end = float(t[-1]) if len(t) else start - 1.0
    times = grid(start, end, rate)
    q = np.asarray(q, dtype=float).reshape(-1, 3)
    return Track(
        rate=float(rate), t=times, q=_hold(t, q, times, np.nan),
        liquid_angle=_hold(liquid_t, liquid_angle, times, np.nan),
        eta=_hold(liquid_t, eta, times, np.nan),
        phase=_hold(status_t, np.asarray(phase, dtype=int), times, 0),
        tank_reference=_hold(status_t, tank_reference, times, np.nan),
        generalized_force=_hold(status_t, np.asarray(generalized_force, dtype=float)
                                .reshape(-1, 3), times, np.nan),
        **{name: _liquid(liquid_t, values, times) for name, values in (
            ('volume', volume), ('head', head), ('outflow_rate', outflow_rate))})


def _liquid(liquid_t: np.ndarray, values: np.ndarray | None, times: np.ndarray) -> np.ndarray:
    """Return a phase II liquid series at the grid times; NaN where it was not recorded."""
    if values is None or len(values) != len(liquid_t):
        return np.full(len(times), np.nan)
    return _hold(liquid_t, np.asarray(values, dtype=float), times, np.nan)


def track_of_series(series: Any, rate: float) -> Track:
    """Resample a recorded pour (a ``RunSeries``: the arrays of :func:`resample`) at ``rate``."""
    return resample(rate, series.t, series.q, series.liquid_t, series.liquid_angle,
                    series.eta, series.status_t, series.phase, series.tank_reference,
                    series.generalized_force, volume=series.volume, head=series.head,
                    outflow_rate=series.outflow_rate)
