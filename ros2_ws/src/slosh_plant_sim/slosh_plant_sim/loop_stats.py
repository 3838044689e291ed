"""Timing statistics of the realtime loop, kept as fixed-size histograms (ROS-free).

The loop records, for every published period, the wall-clock interval since the previous
publication started (the *period*), how far after its deadline the publication started (the
*lateness*: wake-up latency plus any backlog) and the wall time the step took (the *step
cost*); in both modes, what publishing /joint_states and /clock costs. Histograms with 1 µs
bins up to :data:`HISTOGRAM_LIMIT_US` cost O(1) per sample, never allocate, and give exact
percentiles at 1 µs resolution over the whole run; the largest value is tracked exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HISTOGRAM_LIMIT_US = 20000
"""Upper end of the histograms, µs; longer samples fall into the last bin (max stays exact)."""


@dataclass(frozen=True)
class Summary:
    """Percentiles of one histogram, µs (NaN when empty)."""

    count: int
    p50: float
    p99: float
    max: float


class Histogram:
    """A 1 µs-bin histogram of durations with an exact maximum."""

    def __init__(self, limit_us: int = HISTOGRAM_LIMIT_US) -> None:
        self._bins = np.zeros(limit_us + 1, dtype=np.int64)
        self._limit = limit_us
        self._count = 0
        self._max_ns = 0

    def add(self, duration_ns: int) -> None:
        """Record one duration, ns (negative values count as 0)."""
        duration_ns = max(0, duration_ns)
        index = duration_ns // 1000
        self._bins[index if index < self._limit else self._limit] += 1
        self._count += 1
        if duration_ns > self._max_ns:
            self._max_ns = duration_ns

    @property
    def count(self) -> int:
        """Number of samples."""
        return self._count

    def percentile(self, fraction: float) -> float:
        """Return the ``fraction`` quantile (0..1), µs: the upper edge of its bin; NaN if empty."""
        if self._count == 0:
            return float('nan')
        rank = max(1, int(np.ceil(fraction * self._count)))
        index = int(np.searchsorted(np.cumsum(self._bins), rank))
        if index >= self._limit:  # the overflow bin: only the maximum is known
            return self._max_ns / 1000.0
        return min(float(index + 1), self._max_ns / 1000.0)

    def summary(self) -> Summary:
        """p50, p99 and max."""
        if self._count == 0:
            nan = float('nan')
            return Summary(0, nan, nan, nan)
        return Summary(self._count, self.percentile(0.5), self.percentile(0.99),
                       self._max_ns / 1000.0)


class LoopStats:
    """Counters and histograms of the realtime loop.

    Parameters
    ----------
    period_ns : int — the nominal period.
    late_fraction : float — a publication more than ``late_fraction * period`` after its
        deadline counts as late (default 0.05, the 1.05 ms goal at 1 kHz).
    """

    def __init__(self, period_ns: int, late_fraction: float = 0.05) -> None:
        self.period_ns = int(period_ns)
        self.late_threshold_ns = int(late_fraction * period_ns)
        self.period = Histogram()
        self.lateness = Histogram()
        self.step_cost = Histogram()
        self.joint_publish = Histogram()
        """Wall time of publishing /joint_states (both modes)."""
        self.clock_publish = Histogram()
        """Wall time of publishing /clock (lockstep)."""
        self.late_periods = 0
        """Publications later than the threshold but within one period of their deadline."""
        self.missed_periods = 0
        """Publications one period or more after their deadline, plus skipped periods."""
        self.resyncs = 0
        """Times the schedule was re-anchored after a backlog longer than ``max_catch_up``."""
        self._last_publish_ns: int | None = None

    def record_publication(self, now_ns: int, deadline_ns: int) -> None:
        """Record a publication at ``now_ns`` for the period due at ``deadline_ns``."""
        lateness = now_ns - deadline_ns
        self.lateness.add(lateness)
        if lateness >= self.period_ns:
            self.missed_periods += 1
        elif lateness > self.late_threshold_ns:
            self.late_periods += 1
        if self._last_publish_ns is not None:
            self.period.add(now_ns - self._last_publish_ns)
        self._last_publish_ns = now_ns

    def record_skip(self, periods: int) -> None:
        """Record a re-anchoring that skipped ``periods`` periods."""
        self.resyncs += 1
        self.missed_periods += periods
