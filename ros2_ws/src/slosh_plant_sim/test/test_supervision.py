"""Unit tests of the node's ROS-free decisions: lockstep timeouts, brake events, decimation."""

from __future__ import annotations

import pytest

from slosh_plant_sim.supervision import (
    BrakeWatch,
    LockstepAction,
    is_due,
    lockstep_action,
    lockstep_check_period,
)


@pytest.mark.parametrize('idle, has_command, action', [
    (0.1, True, LockstepAction.WAIT),
    (0.1, False, LockstepAction.WAIT),
    (0.5, True, LockstepAction.STEP),
    (0.6, False, LockstepAction.REPUBLISH),
    (0.3, False, LockstepAction.WAIT),
])
def test_lockstep_steps_with_the_held_command_or_republishes_before_the_first(
        idle, has_command, action):
    assert lockstep_action(idle, 0.5, has_command) is action


def test_without_a_command_the_state_is_republished_soon_whatever_the_timeout():
    assert lockstep_action(0.6, 30.0, False) is LockstepAction.REPUBLISH
    assert lockstep_action(0.4, 30.0, False) is LockstepAction.WAIT
    assert lockstep_action(0.6, 30.0, True) is LockstepAction.WAIT, 'no step before 30 s'
    assert lockstep_action(0.05, 0.02, False) is LockstepAction.REPUBLISH


def test_lockstep_check_period_is_a_fifth_of_the_timeout_within_bounds():
    assert lockstep_check_period(0.1) == pytest.approx(0.02)
    assert lockstep_check_period(1e-4) == 1e-3
    assert lockstep_check_period(10.0) == 0.05


def test_brake_watch_reports_each_transition_once():
    watch = BrakeWatch()
    assert [watch.update(e) for e in (False, True, True, False, False, True)] == [
        '', 'engaged', '', 'released', '', 'engaged']


def test_decimation_publishes_one_in_every():
    assert [k for k in range(25) if is_due(k, 10)] == [0, 10, 20]
    assert all(is_due(k, 1) for k in range(5))
