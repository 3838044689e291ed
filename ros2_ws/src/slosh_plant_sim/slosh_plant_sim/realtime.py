"""The realtime loop's schedule and thread settings (ROS-free).

:func:`run_deadline_loop` is the loop. :class:`DeadlineSchedule` keeps absolute deadlines
``t0 + k * period`` (no drift: a late period does not push the next one back) and decides, at
each wake-up, what the loop does: run callbacks until ``spin_margin`` before the deadline (the
executor *blocks* in its wait, so the core is free for the controller and any observer),
sleep to the deadline, optionally spin the last ``busy_wait`` ns, and tick. When more than
``max_catch_up`` behind it re-anchors and counts the skipped periods.

The thread setting here is :func:`set_timer_slack` (1 µs, so a sleep ends on time instead of
up to 50 µs late); SCHED_FIFO is ``slosh_common.scheduling.set_fifo_priority``.
"""

from __future__ import annotations

import ctypes
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

_PR_SET_TIMERSLACK = 29


@dataclass(frozen=True)
class Wait:
    """What the loop does next: run callbacks for ``spin_ns``, then sleep ``sleep_ns``.

    Both 0 means the deadline is due: tick now.
    """

    spin_ns: int
    sleep_ns: int


class DeadlineSchedule:
    """Absolute deadlines for a loop of ``period_ns``.

    Parameters
    ----------
    period_ns : int — the nominal period.
    start_ns : int — the first deadline (monotonic clock).
    spin_margin_ns : int — callbacks stop this long before a deadline; the rest is a sleep.
    max_catch_up_ns : int — the longest backlog worked off by ticking without waiting.
    """

    def __init__(self, period_ns: int, start_ns: int, *, spin_margin_ns: int,
                 max_catch_up_ns: int) -> None:
        self.period_ns = int(period_ns)
        self.deadline_ns = int(start_ns)
        self.spin_margin_ns = int(spin_margin_ns)
        self.max_catch_up_ns = int(max_catch_up_ns)

    def wait(self, now_ns: int, longest_spin_ns: int) -> Wait:
        """Decide what to do at ``now_ns``: callbacks, a sleep, or the tick.

        Callbacks run for ``longest_spin_ns`` at most, so the loop notices a shutdown.
        """
        remaining = self.deadline_ns - now_ns
        if remaining > self.spin_margin_ns:
            return Wait(min(remaining - self.spin_margin_ns, longest_spin_ns), 0)
        return Wait(0, max(remaining, 0))

    def tick(self, now_ns: int) -> tuple[int, int]:
        """Account for a tick at ``now_ns``; return (the deadline it serves, periods skipped).

        A backlog longer than ``max_catch_up`` + one period re-anchors: the deadlines that
        cannot be worked off are skipped, so the tick serves the latest one already due.
        Afterwards :attr:`deadline_ns` is the next deadline.
        """
        skipped = 0
        backlog = now_ns - self.deadline_ns
        if backlog > self.max_catch_up_ns + self.period_ns:
            skipped = backlog // self.period_ns
            self.deadline_ns += skipped * self.period_ns
        served = self.deadline_ns
        self.deadline_ns += self.period_ns
        return served, skipped


def run_deadline_loop(schedule: DeadlineSchedule, spin_once: Callable[[float], Any],
                      tick: Callable[[int, int, int], None], running: Callable[[], bool], *,
                      busy_wait_ns: int = 0, longest_spin_ns: int = 100_000_000) -> None:
    """Run a loop on ``schedule`` while ``running()``: callbacks, sleep, tick.

    ``spin_once(timeout_s)`` runs callbacks, blocking at most ``timeout_s`` (an executor's
    ``spin_once``); ``tick(now_ns, deadline_ns, skipped)`` does the period's work for the
    deadline it serves. One thread does both, so no GIL hand-off delays a deadline.
    """
    while running():
        wait = schedule.wait(time.monotonic_ns(), longest_spin_ns)
        if wait.spin_ns:
            spin_once(wait.spin_ns * 1e-9)
            continue
        if wait.sleep_ns:
            sleep_until(schedule.deadline_ns, busy_wait_ns)
        now = time.monotonic_ns()
        deadline, skipped = schedule.tick(now)
        tick(now, deadline, skipped)


def sleep_until(deadline_ns: int, busy_wait_ns: int) -> None:
    """Sleep to ``deadline_ns`` (monotonic); spin only the last ``busy_wait_ns`` of it."""
    remaining = deadline_ns - time.monotonic_ns()
    if remaining > busy_wait_ns:
        time.sleep((remaining - busy_wait_ns) * 1e-9)
    while time.monotonic_ns() < deadline_ns:
        pass


def set_timer_slack(nanoseconds: int) -> None:
    """Shrink the calling thread's timer slack (Linux; no-op elsewhere) for tight sleeps."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_TIMERSLACK, nanoseconds, 0, 0, 0)
    except (OSError, AttributeError):
        pass

