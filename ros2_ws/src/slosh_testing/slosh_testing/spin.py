"""Spin a test's own executor until something happens: waits, goals and their results.

For tests and benchmarks that spin an executor in their own thread (the nodes run as
processes; the production loop is :func:`slosh_common.spin.run_nodes`). Every spin passes a
timeout (rclpy 7.1's EventsExecutor hangs without one); the waits are
:func:`slosh_common.polling.wait_until` with a spin as the pause between polls.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.executors import Executor

from slosh_common.polling import wait_until

__all__ = ['GOAL_RESPONSE_TIMEOUT', 'goal_result', 'send_goal', 'spin_for', 'spin_until']

GOAL_RESPONSE_TIMEOUT = 10.0
"""s: the longest an action server may take to accept or reject a goal."""


def spin_until(executor: Executor | Sequence[Executor], predicate: Callable[[], Any],
               timeout: float, what: str) -> Any:
    """Spin ``executor`` (or each of several) until ``predicate()`` is truthy; return it.

    Raises
    ------
    TimeoutError
        After ``timeout`` s, naming ``what`` never happened.
    """
    executors = executor if isinstance(executor, Sequence) else (executor,)

    def spin_each() -> None:
        for each in executors:
            each.spin_once(timeout_sec=0.01)
    return wait_until(predicate, timeout, what, pause=spin_each)


def spin_for(executor: Executor, seconds: float) -> None:
    """Process callbacks for ``seconds`` (to show that something does NOT happen)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)


def send_goal(executor: Executor, client: Any, goal: Any, feedback: list | None = None,
              timeout: float = GOAL_RESPONSE_TIMEOUT) -> Any:
    """Send an action ``goal`` and spin until the server answers; return the goal handle.

    ``feedback``, when given, receives every feedback message of the goal.
    """
    future = client.send_goal_async(goal, feedback_callback=None if feedback is None else
                                    (lambda message: feedback.append(message.feedback)))
    spin_until(executor, future.done, timeout, 'the goal response')
    return future.result()


def goal_result(executor: Executor, handle: Any, timeout: float,
                what: str = 'the result') -> Any:
    """Spin until the goal of ``handle`` ends; return its wrapped result (status, result)."""
    future = handle.get_result_async()
    spin_until(executor, future.done, timeout, what)
    return future.result()
