"""Fixtures of the system tests in tests/ (the workspace-wide ones are the root conftest's).

first_answer : callable
    ``first_answer(executor, send, what)``: send an idempotent request until it is answered.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import pytest

from slosh_testing.spin import spin_until

ANSWER_WAIT = 2.0
"""s (wall): how long one try of an idempotent request waits for its answer."""
FIRST_ANSWER_TIMEOUT = 60.0
"""s (wall): start-up to discovery on a loaded 2-core machine."""


def send_until_answered(executor: Any, send: Callable[[], Any], what: str) -> Any:
    """Send the idempotent request ``send()`` until one is answered; return the answer.

    A service server drops its answer to a client whose reader it has not matched yet
    (rmw_fastrtps waits 100 ms for the match, then warns "client will not receive
    response"), so a client is ready for a server (a new one, or one restarted) when it got
    an answer, not when it discovered the server. Every request sent stays awaited: on a
    loaded machine an answer may come after the next try went out. ``executor`` spins the
    client's node.
    """
    deadline = time.monotonic() + FIRST_ANSWER_TIMEOUT
    sent: list[Any] = []
    while True:
        sent.append(send())
        try:
            done = spin_until(executor, lambda: next((f for f in sent if f.done()), None),
                              ANSWER_WAIT, what)
            return done.result()
        except TimeoutError:
            if time.monotonic() > deadline:
                pytest.fail(f'no answer to {what} within {FIRST_ANSWER_TIMEOUT:g} s',
                            pytrace=False)


@pytest.fixture
def first_answer() -> Callable[..., Any]:
    """``first_answer(executor, send, what)``: see :func:`send_until_answered`."""
    return send_until_answered
