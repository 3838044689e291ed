"""The main loop of every slosh node, after ros2/examples' composed.py.

``rclpy.init``, build the nodes inside ``try``, spin with a timeout (rclpy 7.1's
EventsExecutor hangs in a bare ``spin()``), shut the executor down and destroy the nodes in
``finally``, ``rclpy.try_shutdown()`` last. A SIGINT or SIGTERM is a clean stop (exit 0):
rclpy's signal handler shuts the context down, and rclpy 7.1's executor then reports either
``KeyboardInterrupt`` or ``ExternalShutdownException``, depending on timing (both seen here),
so both are handled alike.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node

SPIN_TIMEOUT = 0.1
"""s: the longest a spin_once blocks, so shutdown is noticed promptly."""


def events_executor() -> Executor:
    """Create rclpy's EventsExecutor (3-4x faster than the single-threaded one here)."""
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


def run_nodes(make_nodes: Callable[[], Sequence[Node]], args: list[str] | None = None, *,
              make_executor: Callable[[], Executor] = events_executor,
              freeze_gc: bool = True) -> int:
    """Create the nodes, spin them until shutdown, and clean up; returns an exit code.

    With ``freeze_gc`` the objects that survive start-up are moved out of the cyclic
    collector's reach (``gc.freeze()``), which removes its 15-40 ms stalls at 1 kHz.
    """
    rclpy.init(args=args)
    try:
        nodes = list(make_nodes())
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        if freeze_gc:
            gc.collect()
            gc.freeze()
        try:
            while rclpy.ok():
                executor.spin_once(timeout_sec=SPIN_TIMEOUT)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass  # a signal: see the module docstring
        finally:
            executor.shutdown(timeout_sec=SPIN_TIMEOUT)
            for node in nodes:
                node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0


def spin_until(executor: Executor | Sequence[Executor], predicate: Callable[[], Any],
               timeout: float, what: str) -> Any:
    """Spin ``executor`` (or each of several) until ``predicate()`` is truthy; return it.

    Raises
    ------
    TimeoutError
        After ``timeout`` s, naming ``what`` never happened.
    """
    executors = executor if isinstance(executor, Sequence) else (executor,)
    deadline = time.monotonic() + timeout
    while True:
        result = predicate()
        if result:
            return result
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeout:g} s waiting for {what}')
        for each in executors:
            each.spin_once(timeout_sec=0.01)


def spin_for(executor: Executor, seconds: float) -> None:
    """Process callbacks for ``seconds`` (to show that something does NOT happen)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
