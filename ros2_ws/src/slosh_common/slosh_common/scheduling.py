"""SCHED_FIFO for a 1 kHz node: one thread, or every thread of the process (ROS-free).

A thread under SCHED_FIFO runs as soon as it is runnable, ahead of every normally scheduled
thread. The slosh loops sleep or wait between periods, so FIFO makes them *wake* on time; it
does not let them hold a core (and the kernel's RT throttling caps any runaway). Whether a
node asks for it is its ``realtime_priority`` parameter, chosen by measurement
(docs/BENCHMARKS.md). Without the privilege (CAP_SYS_NICE, or an ``rtprio`` limit) the
request is refused and the node runs with normal scheduling, saying why.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path


def set_fifo_priority(priority: int, whole_process: bool = False) -> tuple[str, str]:
    """Put the calling thread (or every thread of this process) under SCHED_FIFO at ``priority``.

    ``whole_process`` takes every thread that exists now, e.g. the DDS receive threads that
    wake an executor; threads started later inherit the policy of the one that starts them.
    ``priority`` 0 leaves the scheduling alone.

    Returns
    -------
    (scheduling, problem) — ``scheduling`` names the policy now in force ('normal' or
    'SCHED_FIFO <priority>'); ``problem`` says why FIFO was refused ('' if it was not). A
    refusal changes nothing, also for ``whole_process``: the first thread is the caller.
    """
    if priority <= 0:
        return 'normal', ''
    try:
        _set_policy(os.SCHED_FIFO, priority, whole_process)
    except (OSError, AttributeError) as error:
        return 'normal', f'SCHED_FIFO {priority} not permitted ({error})'
    return f'SCHED_FIFO {priority}', ''


def set_normal_scheduling(whole_process: bool = False) -> None:
    """Put the calling thread (or every thread of this process) back under SCHED_OTHER.

    The way back from :func:`set_fifo_priority`, e.g. before a process starts work that must
    not run ahead of everything else (always permitted).
    """
    _set_policy(os.SCHED_OTHER, 0, whole_process)


def _set_policy(policy: int, priority: int, whole_process: bool) -> None:
    """Give the caller (first) and, with ``whole_process``, every other thread ``policy``."""
    threads = [0]
    if whole_process:
        own = threading.get_native_id()
        threads += [int(task.name) for task in Path('/proc/self/task').iterdir()
                    if int(task.name) != own]
    for thread in threads:
        try:
            os.sched_setscheduler(thread, policy, os.sched_param(priority))
        except ProcessLookupError:
            pass  # the thread ended meanwhile


def fifo_refusal(priority: int) -> str:
    """Return why SCHED_FIFO at ``priority`` is refused here ('' if it is permitted).

    Tried with :func:`set_fifo_priority` on a throwaway thread, which ends at once, so the
    caller's own scheduling is untouched (e.g. a test that skips without the privilege).
    """
    problem: list[str] = []
    probe = threading.Thread(target=lambda: problem.append(set_fifo_priority(priority)[1]),
                             name='fifo-probe')
    probe.start()
    probe.join()
    return problem[0]
