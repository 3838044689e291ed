"""The orchestrator's own rclpy node, spun in a background thread.

The main thread stays free for signals (Ctrl-C) and waits on futures by polling with a
deadline, checking on each poll that the child processes still live (:class:`Watchdog`).
Every spin passes a timeout (rclpy 7.1's EventsExecutor hangs without one).

rclpy 7.1's ActionClient is not thread-safe: ``send_goal_async`` registers its future with the
client only after the request is out, so a server that answers at once can have its response
handled by the spin thread first, which then fails (``list.remove(x): x not in list``) and ends
the session. :meth:`RosSession.in_spin_thread` runs such a call on the spin thread itself.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from typing import Any, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from slosh_common.polling import poll_until, wait_until
from slosh_common.processes import ManagedProcess

__all__ = ['NodeFailure', 'RosSession', 'Watchdog']

T = TypeVar('T')

SPIN_TIMEOUT = 0.05
"""s: the longest one spin_once blocks."""
POLL_INTERVAL = 0.005
"""s between polls of a future or a condition."""


class NodeFailure(RuntimeError):
    """A node process exited early or never became reachable."""


class Watchdog:
    """Check that the node processes are still running, naming the first that is not.

    Parameters
    ----------
    processes : mapping of str to ManagedProcess
        By node name.
    """

    def __init__(self, processes: Mapping[str, ManagedProcess]) -> None:
        self.processes = dict(processes)

    def check(self) -> None:
        """Raise :class:`NodeFailure` if a process has exited.

        Raises
        ------
        NodeFailure
            Naming the node, its exit status, its log file and the log's last lines.
        """
        for name, process in self.processes.items():
            code = process.returncode
            if code is not None:
                raise NodeFailure(f'{name} exited early with status {code}'
                                  f'{describe_log(process)}')


def describe_log(process: ManagedProcess, lines: int = 8) -> str:
    """Return '; see <log>' plus the last lines of a process's log, for an error message."""
    if process.log_path is None:
        return ''
    tail = process.log_text().strip().splitlines()[-lines:]
    text = f'; see {process.log_path}'
    if tail:
        text += ':\n    ' + '\n    '.join(tail)
    return text


class RosSession:
    """A fresh rclpy context with one node and an executor spun in a daemon thread.

    Parameters
    ----------
    domain_id : int
        ``ROS_DOMAIN_ID`` of the context.
    node_name : str, optional
        Name of the node.
    executor : str, optional
        ``'events'`` (rclpy's EventsExecutor, the fastest for the raw recording) or
        ``'single'`` (SingleThreadedExecutor).
    """

    def __init__(self, domain_id: int, node_name: str = 'slosh_pour',
                 executor: str = 'events') -> None:
        self.context = Context()
        # No rclpy signal handler: the process owns SIGINT and SIGTERM (the pour's handlers
        # stop it cleanly); rclpy 7.1's races executor shutdown (slosh_common.spin).
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node: Node = rclpy.create_node(node_name, context=self.context)
        self.executor: Executor
        if executor == 'events':
            from rclpy.experimental import EventsExecutor
            self.executor = EventsExecutor(context=self.context)
        else:
            self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.on_close: list[Callable[[], None]] = []
        """Called after the spin thread stopped, before the node is destroyed (e.g. to
        destroy action clients, which ``destroy_node`` leaves alive)."""
        self._stop = threading.Event()
        self._calls: queue.SimpleQueue[tuple[Callable[[], Any], Future]] = queue.SimpleQueue()
        self.spin_error: BaseException | None = None
        self._thread = threading.Thread(target=self._spin, name='pour_spin', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while not self._stop.is_set() and self.context.ok():
                self.executor.spin_once(timeout_sec=SPIN_TIMEOUT)
                self._run_calls()
        except BaseException as error:  # noqa: BLE001 - reported to the main thread
            if not self._stop.is_set():
                self.spin_error = error

    def _run_calls(self) -> None:
        while not self._calls.empty():
            call, done = self._calls.get()
            try:
                done.set_result(call())
            except Exception as error:  # noqa: BLE001 - handed to the caller's thread
                done.set_exception(error)

    def in_spin_thread(self, call: Callable[[], T], timeout: float = 10.0) -> T:
        """Run ``call`` on the spin thread, between two spins, and return what it returns.

        For the action client's requests (module docstring). Raises what ``call`` raises, or
        RuntimeError if the spin thread died or did not get to it within ``timeout`` s.
        """
        done: Future = Future()
        self._calls.put((call, done))
        if not poll_until(done.done, timeout, interval=POLL_INTERVAL, check=self.check):
            raise RuntimeError(f'the spin thread did not run {call!r} within {timeout:g} s')
        return done.result()

    def check(self) -> None:
        """Raise if the spin thread died."""
        if self.spin_error is not None:
            raise RuntimeError(f'the executor thread failed: {self.spin_error!r}')

    def wait_for(self, predicate: Callable[[], Any], timeout: float, what: str,
                 check: Callable[[], None] | None = None) -> Any:
        """Poll ``predicate`` until truthy, with a deadline, calling ``check`` on each poll.

        Parameters
        ----------
        predicate : callable
            Polled without arguments (:func:`slosh_common.polling.wait_until`).
        timeout : float
            Seconds.
        what : str
            For the timeout message.
        check : callable, optional
            Called on each poll; raises to abort (e.g. :meth:`Watchdog.check`).

        Returns
        -------
        object
            The first truthy result.

        Raises
        ------
        TimeoutError
            Naming ``what``.
        """
        def checks() -> None:
            self.check()
            if check is not None:
                check()
        return wait_until(predicate, timeout, what, interval=POLL_INTERVAL, check=checks)

    def result(self, future: Any, timeout: float, what: str,
               check: Callable[[], None] | None = None) -> Any:
        """Wait for an rclpy future and return its result (see :meth:`wait_for`)."""
        self.wait_for(future.done, timeout, what, check)
        error = future.exception()
        if error is not None:
            raise RuntimeError(f'{what} failed: {error!r}') from error
        return future.result()

    def close(self) -> None:
        """Stop the spin thread, destroy the node and shut the context down."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            for callback in self.on_close:
                callback()
            self.executor.shutdown(timeout_sec=1.0)
        finally:
            self.node.destroy_node()
            self.context.try_shutdown()
