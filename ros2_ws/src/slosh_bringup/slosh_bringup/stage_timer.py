"""Where a pour's wall time goes: one timer, a context manager per stage.

``summary.json``'s ``timing`` (docs/INTERFACES.md) holds the wall seconds of each stage of
:data:`TIMING_STAGES` and ``total``, the seconds since the timer was made. A stage that did not
run is ``None``; a stage entered twice (the reset and the forward tilt are both ``forward``)
adds up. The post-processing stages (``figures``, ``animation``, ``offline_columns``) run in
worker processes beside each other: each is its own tasks' seconds, so their sum may exceed
the wall time they took together.

Usage::

    timer = StageTimer()
    with timer.stage('startup'):
        ...
    timer.timing()  # {'startup': 4.2, ..., 'total': 4.3}
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

__all__ = ['TIMING_STAGES', 'Lap', 'StageTimer', 'format_timing', 'run_timed']

TIMING_STAGES = ('startup', 'tuning', 'forward', 'pour', 'backward', 'recording', 'figures',
                 'animation', 'offline_columns')
"""The stages of ``summary.json``'s ``timing``, in the order a pour runs them."""


@dataclass
class Lap:
    """One pass through a stage: its wall seconds once the ``with`` block has ended."""

    stage: str
    seconds: float = 0.0


class StageTimer:
    """Wall seconds per stage of a pour, and the seconds since it was made.

    Parameters
    ----------
    clock : callable, optional
        Monotonic seconds; default :func:`time.monotonic`.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self.started = clock()
        self.seconds: dict[str, float] = {}
        """Seconds per stage that ran, summed over its laps."""

    @contextmanager
    def stage(self, name: str) -> Iterator[Lap]:
        """Time the ``with`` block as (one more lap of) stage ``name``.

        Raises
        ------
        ValueError
            If ``name`` is not one of :data:`TIMING_STAGES`.
        """
        if name not in TIMING_STAGES:
            raise ValueError(f'timing stage {name!r} is none of {", ".join(TIMING_STAGES)}')
        lap = Lap(name)
        begin = self._clock()
        try:
            yield lap
        finally:
            lap.seconds = self._clock() - begin
            self.add(name, lap.seconds)

    def add(self, name: str, seconds: float) -> None:
        """Add ``seconds`` measured elsewhere (a worker process's lap) to stage ``name``."""
        self.seconds[name] = self.seconds.get(name, 0.0) + float(seconds)

    def elapsed(self) -> float:
        """Return the wall seconds since the timer was made."""
        return self._clock() - self.started

    def timing(self) -> dict[str, float | None]:
        """Return ``summary.json``'s ``timing``: every stage (None if it did not run), total."""
        return {**{name: self.seconds.get(name) for name in TIMING_STAGES},
                'total': self.elapsed()}


def run_timed(stage: str, function: Callable[..., Any], *args: Any) -> tuple[Any, float]:
    """Return ``function(*args)`` and its wall seconds as a lap of ``stage`` (a pool's task)."""
    with StageTimer().stage(stage) as lap:
        result = function(*args)
    return result, lap.seconds


def format_timing(timing: dict[str, float | None]) -> str:
    """Return the one line ``slosh-pour`` prints: the stages that ran and the total."""
    parts = [f'{name} {seconds:.1f} s' for name, seconds in timing.items()
             if seconds is not None and name != 'total']
    return f"timing: {', '.join(parts)}; total {timing['total']:.1f} s"
