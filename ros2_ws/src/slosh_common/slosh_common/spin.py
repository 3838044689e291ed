"""The main loop of every slosh node, after ros2/examples' composed.py.

``rclpy.init``, build the nodes inside ``try``, spin with a timeout (rclpy 7.1's
EventsExecutor hangs in a bare ``spin()``), shut the executor down and destroy the nodes in
``finally``, ``rclpy.try_shutdown()`` last. A spin hook lets a node own its loop, and a
:class:`~slosh_common.gc_policy.GcPolicy` decides when the garbage collector runs.

A SIGINT or SIGTERM is a clean stop (exit 0). The process owns its signals: rclpy's signal
handlers are not installed (``SignalHandlerOptions.NO``). While the nodes are built, both
signals raise ``KeyboardInterrupt``; once they spin, a signal only sets a flag and the spin hook
ends at its next look at :func:`spinning` (within one spin timeout). A signal never raises
inside a callback, where rclpy's executors would log the exception as FATAL with its traceback
(at every Ctrl-C of a busy lockstep loop). rclpy 7.1's
own handler is unsafe here: it wakes a helper thread that walks a global, unlocked list of the
executors' SIGINT guard conditions and triggers each one, while the main thread, interrupted
by the same signal, runs ``executor.shutdown``, which unregisters (frees that list) and
destroys its guard condition; the helper thread then dereferences freed memory and the process
dies with SIGSEGV in ``rcl_trigger_guard_condition`` (the tuner's -11 at Ctrl-C under load).
An ``ExternalShutdownException`` (the context shut down by other code) is a clean stop too; so
is an ``RCLError`` from a publish that raced such a shutdown.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from slosh_common.gc_policy import GcPolicy

SPIN_TIMEOUT = 0.1
"""s: the longest a spin_once blocks, so shutdown is noticed promptly."""


def events_executor() -> Executor:
    """Create rclpy's EventsExecutor (3-4x faster than the single-threaded one here)."""
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""The signals that stop a node cleanly (exit 0)."""


def stop_on_signals() -> None:
    """Make SIGINT and SIGTERM raise ``KeyboardInterrupt`` in the main thread.

    In place of rclpy's signal handlers (see the module docstring); call it from the main
    thread.
    """
    for number in STOP_SIGNALS:
        signal.signal(number, signal.default_int_handler)


_stop_requested = threading.Event()
"""Set by SIGINT/SIGTERM and by the shutdown of rclpy's default context (run_nodes)."""


def _request_stop(number: int, frame: Any) -> None:
    _stop_requested.set()


def spinning() -> bool:
    """Tell whether the nodes keep spinning: rclpy is up and no SIGINT/SIGTERM arrived.

    A flag, read once per callback by the spin loops: ``rclpy.ok()`` costs ~5 us (a lock and
    a call into rcl), half the controller's whole cycle, so the context's shutdown sets the
    flag instead (``Context.on_shutdown``).
    """
    return not _stop_requested.is_set()


SpinHook = Callable[[Executor, Sequence[Node]], None]
"""Runs the nodes on the executor while :func:`spinning`, then returns."""


def spin_until_shutdown(executor: Executor, nodes: Sequence[Node] = ()) -> None:
    """Spin ``executor`` with a timeout while :func:`spinning` (the default spin hook)."""
    while spinning():
        executor.spin_once(timeout_sec=SPIN_TIMEOUT)


def run_nodes(make_nodes: Callable[[], Sequence[Node]], args: list[str] | None = None, *,
              make_executor: Callable[[], Executor] = events_executor,
              spin: SpinHook = spin_until_shutdown,
              gc_policy: GcPolicy | None = None) -> int:
    """Create the nodes, spin them until shutdown, and clean up; returns an exit code.

    Parameters
    ----------
    make_nodes : called after ``rclpy.init``; a ``ValueError`` or ``ParameterException`` from
        it (invalid parameters) is printed and gives exit code 2.
    make_executor : builds the executor the nodes are added to.
    spin : the spin hook, ``spin(executor, nodes)``; it returns once :func:`spinning` is
        False (a signal, or shutdown). A node that owns its loop (the plant's realtime
        deadlines) passes its own; the default is :func:`spin_until_shutdown`.
    gc_policy : started after the nodes are built, stopped when they are destroyed
        (default: :meth:`GcPolicy.automatic`, i.e. the start-up heap frozen).

    Returns
    -------
    int — 0 after a signal or shutdown, 2 on invalid parameters.
    """
    policy = GcPolicy.automatic() if gc_policy is None else gc_policy
    stop_on_signals()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        try:
            nodes = list(make_nodes())
            executor = make_executor()
            for node in nodes:
                executor.add_node(node)
        except (ValueError, ParameterException) as error:
            print(f'invalid parameters: {error}', file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            return 0  # a signal before the nodes were up
        try:
            _stop_requested.clear()
            rclpy.get_default_context().on_shutdown(_stop_requested.set)  # at once if down
            for number in STOP_SIGNALS:
                signal.signal(number, _request_stop)
            policy.start()
            spin(executor, nodes)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass  # a signal before the flag's handler, or an external shutdown (docstring)
        except _rclpy.RCLError:
            if rclpy.ok():
                raise
            # The context was shut down while a callback was publishing: a clean stop.
        finally:
            policy.stop()
            executor.shutdown(timeout_sec=SPIN_TIMEOUT)
            for node in nodes:
                node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0
