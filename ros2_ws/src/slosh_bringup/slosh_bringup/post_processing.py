"""A pour's post-processing beside itself: figures, animation and offline columns in a pool.

Once the nodes are stopped, :class:`PostProcessing` runs the figures (``figures``), the
animation (``animation``) and the offline columns that miss the cache (``offline_columns``,
:mod:`slosh_bringup.offline_columns`) as tasks of a process pool (``concurrent.futures``,
:data:`WORKERS` workers, started by ``spawn``: the pour's own process has held DDS threads).
Each task is the same function the pour called in its own process before, with the same
arguments, so the outputs are the same bytes; each task's wall seconds go to the pour's
:class:`~slosh_bringup.stage_timer.StageTimer` under its stage when its result is taken.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from slosh_bringup.offline_columns import ColumnCache, OfflineColumn, compute_column
from slosh_bringup.stage_timer import StageTimer, run_timed

__all__ = ['WORKERS', 'PostProcessing', 'Task', 'animation_block']

WORKERS = 2
"""Worker processes of the post-processing pool (the machine's two cores)."""


@dataclass
class Task:
    """A submitted task; :meth:`result` returns its value and books its seconds once."""

    stage: str
    future: Future
    timer: StageTimer
    seconds: float | None = None

    def result(self, timeout: float | None = None) -> Any:
        """Return the task's value (its exception is raised), its lap added to the timer."""
        value, seconds = self.future.result(timeout)
        if self.seconds is None:
            self.seconds = seconds
            self.timer.add(self.stage, seconds)
        return value


class PostProcessing:
    """The pool of a pour's post-processing; a context manager that shuts it down.

    Parameters
    ----------
    timer : StageTimer
        The pour's timer; each taken result adds its task's seconds to its stage.
    workers : int, optional
        Worker processes (default :data:`WORKERS`).
    """

    def __init__(self, timer: StageTimer, workers: int = WORKERS) -> None:
        self.timer = timer
        self._pool = ProcessPoolExecutor(max_workers=workers,
                                         mp_context=multiprocessing.get_context('spawn'))

    def __enter__(self) -> PostProcessing:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc_info: object) -> None:
        if exc_type is not None:  # a failure or a signal: no task's result is wanted any more
            # concurrent.futures has no public way to end running tasks before Python 3.14.
            for process in list((getattr(self._pool, '_processes', None) or {}).values()):
                process.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)

    def submit(self, stage: str, function: Callable[..., Any], *args: Any) -> Task:
        """Run ``function(*args)`` in a worker as a lap of ``stage``."""
        return Task(stage, self._pool.submit(run_timed, stage, function, *args), self.timer)

    def submit_columns(self, cache: ColumnCache, columns: Sequence[OfflineColumn]
                       ) -> tuple[dict[str, dict[str, Any]], dict[OfflineColumn, Task]]:
        """Return (the columns the cache holds, by name; a task per column it misses)."""
        cached: dict[str, dict[str, Any]] = {}
        missed: dict[OfflineColumn, Task] = {}
        for column in columns:
            figures, _ = cache.load(column)
            if figures is None:
                missed[column] = self.submit('offline_columns', compute_column, column)
            else:
                cached[column.name] = figures
        return cached, missed


def animation_block(series: Any, system: Any, critical_angle: float, path: Path,
                    pour_window: tuple[float, float] | None) -> dict[str, Any] | None:
    """Write the animation (``figures/pour.gif``, an MP4 too with ffmpeg); return its summary.

    ``summary.json``'s ``animation`` but ``seconds`` (the task's lap); None when no joint
    state was recorded.
    """
    from slosh_analysis.animation import FRAME_RATE, write_animation
    from slosh_analysis.track import track_of_series
    track = track_of_series(series, FRAME_RATE)
    if len(track) == 0:
        return None
    paths = write_animation(track, system, critical_angle, path, pour_window)
    return {'files': [p.name for p in paths], 'frames': len(track), 'frame_rate': FRAME_RATE,
            'plant_start': float(track.t[0]), 'plant_end': float(track.t[-1]),
            'bytes': {p.name: p.stat().st_size for p in paths}}
