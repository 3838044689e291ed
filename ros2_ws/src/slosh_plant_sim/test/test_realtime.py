"""Unit tests of the realtime loop's schedule and thread settings (no ROS)."""

from __future__ import annotations

import time

from slosh_plant_sim.realtime import (
    DeadlineSchedule,
    Wait,
    run_deadline_loop,
    sleep_until,
)

MS = 1_000_000


def schedule(start: int = 10 * MS) -> DeadlineSchedule:
    return DeadlineSchedule(MS, start, spin_margin_ns=150_000, max_catch_up_ns=100 * MS)


def test_callbacks_run_until_the_margin_then_the_loop_sleeps_then_ticks():
    s = schedule()
    assert s.wait(9 * MS, longest_spin_ns=100 * MS) == Wait(850_000, 0)
    assert s.wait(9 * MS, longest_spin_ns=200_000) == Wait(200_000, 0), 'spin is bounded'
    assert s.wait(10 * MS - 100_000, 100 * MS) == Wait(0, 100_000)
    assert s.wait(10 * MS, 100 * MS) == Wait(0, 0)
    assert s.wait(10 * MS + 5, 100 * MS) == Wait(0, 0), 'late: tick at once'


def test_deadlines_are_absolute_a_late_tick_does_not_shift_the_next():
    s = schedule()
    assert s.tick(10 * MS + 400_000) == (10 * MS, 0)
    assert s.deadline_ns == 11 * MS
    assert s.tick(11 * MS + 3 * MS) == (11 * MS, 0), 'a backlog is worked off'
    assert s.deadline_ns == 12 * MS


def test_a_backlog_beyond_max_catch_up_re_anchors_and_counts_the_skipped_periods():
    s = schedule()
    served, skipped = s.tick(10 * MS + 250 * MS + 300_000)
    assert skipped == 250
    assert served == 260 * MS
    assert s.deadline_ns == 261 * MS
    # Exactly max_catch_up + one period behind still catches up.
    s = schedule()
    assert s.tick(10 * MS + 101 * MS) == (10 * MS, 0)


def test_sleep_until_ends_at_the_deadline_not_before():
    for busy in (0, 200_000):
        deadline = time.monotonic_ns() + 2 * MS
        sleep_until(deadline, busy)
        assert time.monotonic_ns() >= deadline
    sleep_until(time.monotonic_ns() - MS, 0)  # a past deadline returns at once


def test_the_loop_runs_callbacks_between_deadlines_and_ticks_each_one_in_order():
    period = 2 * MS
    # A catch-up far beyond any stall of a loaded machine: every deadline is served in turn.
    s = DeadlineSchedule(period, time.monotonic_ns() + period, spin_margin_ns=500_000,
                         max_catch_up_ns=3_600_000 * MS)
    ticks: list[tuple[int, int, int]] = []
    spins: list[float] = []

    def spin_once(timeout: float) -> None:
        spins.append(timeout)
        time.sleep(timeout)

    run_deadline_loop(s, spin_once, lambda *tick: ticks.append(tick), lambda: len(ticks) < 5)
    deadlines = [deadline for _, deadline, _ in ticks]
    assert deadlines == [deadlines[0] + k * period for k in range(5)]
    assert all(now >= deadline for now, deadline, _ in ticks), 'never early'
    assert all(skipped == 0 for *_, skipped in ticks)
    assert spins and max(spins) <= (period - 500_000) * 1e-9
