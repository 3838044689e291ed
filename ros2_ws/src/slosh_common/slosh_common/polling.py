"""Poll a condition until it holds, with a deadline: the project's one "poll until" loop.

Standard library only, no ROS import. :func:`poll_until` polls and says whether the condition
came true in time; :func:`wait_until` does the same and raises a :class:`TimeoutError` naming
what was awaited. Each poll runs, in this order: the predicate (done once truthy), ``check``
(raises to give up: a process died), the deadline, then the pause (sleep ``interval`` s, or a
``pause`` callable such as one ``executor.spin_once``). The predicate is polled once even with
a deadline already past.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

__all__ = ['poll_until', 'wait_until']

T = TypeVar('T')


def poll_until(
    predicate: Callable[[], T],
    timeout: float,
    *,
    interval: float = 0.02,
    check: Callable[[], None] | None = None,
    pause: Callable[[], None] | None = None,
) -> T:
    """Poll ``predicate`` until it returns a truthy value or ``timeout`` s have passed.

    Parameters
    ----------
    predicate : callable
        Called without arguments; polled until its result is truthy.
    timeout : float
        Seconds from the call until giving up (<= 0: one poll).
    interval : float, optional
        Seconds slept between polls (without ``pause``).
    check : callable, optional
        Called after each falsy poll; raises to give up (e.g. ``Watchdog.check``).
    pause : callable, optional
        Called between polls instead of sleeping, e.g.
        ``lambda: executor.spin_once(timeout_sec=0.01)``.

    Returns
    -------
    object
        The first truthy result of ``predicate``, or its last (falsy) one at the deadline.

    Raises
    ------
    Exception
        Whatever ``predicate``, ``check`` or ``pause`` raises.
    """
    deadline = time.monotonic() + timeout
    while True:
        result = predicate()
        if result:
            return result
        if check is not None:
            check()
        if time.monotonic() >= deadline:
            return result
        if pause is None:
            time.sleep(interval)
        else:
            pause()


def wait_until(
    predicate: Callable[[], T],
    timeout: float,
    what: str,
    *,
    interval: float = 0.02,
    check: Callable[[], None] | None = None,
    pause: Callable[[], None] | None = None,
) -> T:
    """Poll ``predicate`` until truthy (see :func:`poll_until`); raise if it never is.

    Parameters
    ----------
    predicate, timeout, interval, check, pause
        As for :func:`poll_until`.
    what : str
        What is awaited, for the error message ("the talker's topic to appear").

    Returns
    -------
    object
        The first truthy result of ``predicate``.

    Raises
    ------
    TimeoutError
        If ``predicate`` stayed falsy for ``timeout`` seconds; the message names ``what``.
    """
    result = poll_until(predicate, timeout, interval=interval, check=check, pause=pause)
    if not result:
        raise TimeoutError(f'timed out after {timeout:g} s waiting for {what}')
    return result
