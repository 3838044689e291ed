"""Wait until every node of the pour is really reachable, naming the ones that are not.

A node counts as up when what the scenario needs from it is discovered and matched: the
plant's ``/slosh_plant_sim/reset`` service and its first ``/joint_states``, the controller's
``/slosh_controller/tilt`` action server and its ``/slosh_controller/status`` writer, the
tuner's ``/slosh_tuner/tune_pid`` service. If a node process exits meanwhile, the wait stops at
once and says so.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from slosh_common.polling import poll_until
from slosh_common.processes import ManagedProcess
from slosh_common.ros_session import NodeFailure, RosSession, Watchdog, describe_log

__all__ = ['Requirement', 'wait_until_ready']


@dataclass(frozen=True)
class Requirement:
    """One thing a node must offer before the scenario starts."""

    node: str
    what: str
    """E.g. ``service /slosh_plant_sim/reset``."""
    ready: Callable[[], bool]


def wait_until_ready(session: RosSession, requirements: list[Requirement],
                     processes: Mapping[str, ManagedProcess], timeout: float,
                     on_ready: Callable[[Requirement, float], None] | None = None
                     ) -> dict[str, float]:
    """Poll every requirement until all hold, with one deadline for all.

    Parameters
    ----------
    session : RosSession
        Its executor must be spinning (it is, in its thread).
    requirements : list of Requirement
        What to wait for.
    processes : mapping of str to ManagedProcess
        The node processes by node name, watched for an early exit.
    timeout : float
        Seconds from the call.
    on_ready : callable, optional
        Called with each requirement and its wall time (s since the call) once it holds.

    Returns
    -------
    dict of str to float
        Per requirement (``'<node>: <what>'``), seconds until it held.

    Raises
    ------
    NodeFailure
        If a node exited (naming it, its status and its log) or, at the deadline, naming each
        node with a requirement still unmet, what it lacks, and its log.
    """
    watchdog = Watchdog(processes)
    start = time.monotonic()
    pending = list(requirements)
    ready_after: dict[str, float] = {}

    def all_ready() -> bool:
        for requirement in list(pending):
            if requirement.ready():
                elapsed = time.monotonic() - start
                ready_after[f'{requirement.node}: {requirement.what}'] = elapsed
                pending.remove(requirement)
                if on_ready is not None:
                    on_ready(requirement, elapsed)
        return not pending

    def checks() -> None:
        watchdog.check()
        session.check()

    if not poll_until(all_ready, timeout - (time.monotonic() - start), interval=0.01,
                      check=checks):
        lines = []
        for node in dict.fromkeys(r.node for r in pending):
            missing = ', '.join(r.what for r in pending if r.node == node)
            process = processes.get(node)
            log = describe_log(process) if process is not None else ''
            lines.append(f'{node} never came up within {timeout:g} s: {missing} not '
                         f'available{log}')
        raise NodeFailure('\n'.join(lines))
    return ready_after
