"""Test-only process helpers, on top of :mod:`slosh_common.processes`.

The process supervision itself (domain IDs, the ROS environment, process groups, Fast DDS
clean-up) is production code and lives in :mod:`slosh_common.processes`; what is here only
the tests use:

- :func:`worker_domain_range`: a pytest-xdist worker's share of the domain range;
- :func:`thread_scheduling`: the scheduling policy and priority of each thread of a process.
"""

from __future__ import annotations

import os

from slosh_common.processes import domain_candidates

__all__ = ['thread_scheduling', 'worker_domain_range']


def worker_domain_range(worker: int, workers: int) -> range:
    """Return one worker's share of the domain range (``SLOSH_DOMAIN_RANGE`` or the default).

    Parallel test workers (pytest-xdist) get disjoint, contiguous shares, so a domain that one
    worker's test just released is reused only by that worker's next test: a check made
    after a run's processes exit (its Fast DDS files are gone) never sees another worker's
    run in the same domain.

    Raises
    ------
    ValueError
        If the range has fewer IDs than workers.
    """
    candidates = domain_candidates()
    share = len(candidates) // workers
    if share < 1 or not 0 <= worker < workers:
        raise ValueError(f'{len(candidates)} domain IDs cannot be shared by {workers} workers')
    return candidates[worker * share:(worker + 1) * share]


def thread_scheduling(pid: int) -> set[tuple[int, int]]:
    """Return the (policy, priority) pairs of the threads of process ``pid`` (os.SCHED_*)."""
    found = set()
    for task in os.listdir(f'/proc/{pid}/task'):
        try:
            found.add((os.sched_getscheduler(int(task)),
                       os.sched_getparam(int(task)).sched_priority))
        except ProcessLookupError:
            pass  # the thread ended meanwhile
    return found
