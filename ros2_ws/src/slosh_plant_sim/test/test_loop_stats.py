"""Unit tests of the realtime loop's statistics (no ROS)."""

from __future__ import annotations

import math

from slosh_plant_sim.loop_stats import Histogram, LoopStats

MS = 1_000_000


def test_histogram_percentiles_at_one_microsecond():
    histogram = Histogram()
    for microseconds in range(1, 101):  # 1..100 µs, each once
        histogram.add(microseconds * 1000 - 500)
    summary = histogram.summary()
    assert summary.count == 100
    assert summary.p50 == 50.0
    assert summary.p99 == 99.0
    assert summary.max == 99.5


def test_histogram_overflow_keeps_the_exact_maximum():
    histogram = Histogram(limit_us=10)
    histogram.add(5_000)
    histogram.add(123_456_789)
    assert histogram.summary().max == 123456.789
    assert histogram.percentile(1.0) == 123456.789


def test_empty_histogram_is_nan():
    summary = Histogram().summary()
    assert summary.count == 0 and math.isnan(summary.p99)


def test_late_and_missed_periods():
    stats = LoopStats(MS)
    stats.record_publication(0, 0)                 # on time
    stats.record_publication(MS + 40_000, MS)      # 40 µs: within 5 %
    stats.record_publication(2 * MS + 60_000, 2 * MS)  # 60 µs: late
    stats.record_publication(5 * MS, 3 * MS)       # 2 ms: missed
    stats.record_publication(5 * MS + 10, 4 * MS)  # 1 ms: missed (catching up)
    assert (stats.late_periods, stats.missed_periods) == (1, 2)
    assert stats.period.count == 4
    assert stats.lateness.summary().max == 2000.0
    stats.record_skip(7)
    assert (stats.resyncs, stats.missed_periods) == (1, 9)
