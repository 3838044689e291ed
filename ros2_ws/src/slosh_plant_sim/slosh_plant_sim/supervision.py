"""The node's decisions that need no ROS: lockstep timeouts, brake events, decimation.

- :func:`lockstep_action`: when no command answered the last published state within
  ``lockstep_timeout`` of wall time, the plant steps anyway with the held command. Before the
  first command after start-up or a reset it republishes the state instead, every
  ``REPUBLISH_PERIOD`` at most (a plant waits for its controller, and one that starts later,
  or whose first state went out before discovery, still gets it soon).
- :class:`BrakeWatch`: turns the plant's brake flag into the two events worth one log line
  each (engaged, released).
- :func:`is_due`: decimated publication, every ``every`` steps of plant time.
"""

from __future__ import annotations

from enum import Enum

REPUBLISH_PERIOD = 0.5
"""s (wall): the longest a lockstep plant without any command waits before republishing."""


class LockstepAction(Enum):
    """What a lockstep plant does when its timeout timer fires."""

    WAIT = 'wait'
    """The last state was published less than ``lockstep_timeout`` ago."""
    STEP = 'step'
    """No answer in time: step with the held command."""
    REPUBLISH = 'republish'
    """No command at all yet: publish the same state again."""


def lockstep_action(idle_s: float, lockstep_timeout: float, has_command: bool) -> LockstepAction:
    """Decide, ``idle_s`` wall seconds after the last publication, what the plant does."""
    if not has_command:
        due = idle_s >= min(lockstep_timeout, REPUBLISH_PERIOD)
        return LockstepAction.REPUBLISH if due else LockstepAction.WAIT
    return LockstepAction.STEP if idle_s >= lockstep_timeout else LockstepAction.WAIT


def lockstep_check_period(lockstep_timeout: float) -> float:
    """Period of the timer that checks the lockstep timeout, s: timeout/5 in [1 ms, 50 ms]."""
    return min(max(lockstep_timeout / 5.0, 1e-3), 0.05)


class BrakeWatch:
    """Remembers the brake state last reported, so each transition is reported once."""

    def __init__(self) -> None:
        self.engaged = False

    def update(self, engaged: bool) -> str:
        """Return 'engaged' or 'released' on a transition, '' otherwise."""
        if engaged == self.engaged:
            return ''
        self.engaged = engaged
        return 'engaged' if engaged else 'released'


def is_due(steps: int, every: int) -> bool:
    """Tell whether a topic decimated to one in ``every`` steps is published at ``steps``."""
    return steps % every == 0
