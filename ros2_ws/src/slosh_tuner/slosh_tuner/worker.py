"""Tunings in a child process, so that the node's executor is never starved.

The search and the nonlinear verification call compiled kernels that hold Python's GIL for
seconds at a time (one verification round is a single batched kernel call). In a thread of
the node process they stall every other callback for that long: the parameter services, the
refusal of a second request. :class:`TuneWorker` runs :func:`slosh_tuner.design.tune` in one
spawned child process kept for the node's life (its kernels and the paper's reports stay
warm) and relays the progress entries, the log lines and the result through a queue.

The child ignores SIGINT (a Ctrl-C reaches the whole process group): the node stops it with
:meth:`TuneWorker.close`. It also ends by itself once its parent is gone, so it never
outlives the node.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable
from multiprocessing.connection import Connection

from slosh_model.parameters import ModelConfig
from slosh_tuner.design import TuneRequest, TuneResult
from slosh_tuner.search import HistoryEntry

POLL = 0.5
"""s: how often a waiting side checks that the other is still there."""


def _serve(channel: Connection, parent: int) -> None:
    """Serve requests one at a time, until ``None`` comes or the parent is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from slosh_tuner.design import tune

    def orphaned() -> bool:
        return os.getppid() != parent

    closing = False

    def should_stop() -> bool:
        """Return True once the parent closes (its None, sent during a tuning) or is gone."""
        nonlocal closing
        if not closing and channel.poll():
            channel.recv()
            closing = True
        return closing or orphaned()

    while not closing:
        if not channel.poll(POLL):
            if orphaned():
                return
            continue
        message = channel.recv()
        if message is None:
            return
        request, config = message
        try:
            result = tune(request, config,
                          progress=lambda entry: channel.send(('progress', entry)),
                          log=lambda line: channel.send(('log', line)), should_stop=should_stop)
        except Exception as error:  # reported to the caller, the child keeps serving
            channel.send(('error', repr(error)))
        else:
            channel.send(('result', result))


class TuneWorker:
    """One child process that runs tunings, one at a time (the caller serializes them)."""

    def __init__(self) -> None:
        context = multiprocessing.get_context('spawn')
        self._channel, child = context.Pipe()
        self._process = context.Process(target=_serve, args=(child, os.getpid()),
                                        name='slosh_tuner_worker', daemon=True)
        self._process.start()
        child.close()

    def run(self, request: TuneRequest, config: ModelConfig | None = None, *,
            progress: Callable[[HistoryEntry], None],
            log: Callable[[str], None]) -> TuneResult:
        """Run :func:`~slosh_tuner.design.tune` on ``request`` for ``config`` in the child.

        ``config`` is the pouring system (None: the packaged one); returns the result.

        Raises
        ------
        RuntimeError
            If ``tune`` raised (its ``repr`` is the message) or the child exited.
        """
        self._channel.send((request, config))
        while True:
            try:
                ready = self._channel.poll(POLL)
                message = self._channel.recv() if ready else None
            except (EOFError, OSError):
                message = None
            if message is None:
                if not self._process.is_alive():
                    raise RuntimeError(
                        f'the tuning process exited (code {self._process.exitcode})')
                continue
            kind, payload = message
            if kind == 'progress':
                progress(payload)
            elif kind == 'log':
                log(payload)
            elif kind == 'result':
                return payload
            else:
                raise RuntimeError(payload)

    def close(self, timeout: float = 2.0) -> None:
        """Stop a running tuning and end the child (terminated after ``timeout`` s)."""
        if self._process.is_alive():
            try:
                self._channel.send(None)
            except OSError:
                pass
            self._process.join(timeout)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(timeout)
        self._channel.close()
