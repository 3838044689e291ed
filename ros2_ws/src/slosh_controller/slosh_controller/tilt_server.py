"""The ``~/tilt`` action server of ``/slosh_controller``: ROS glue around the supervisor.

Every goal is accepted; the execute callback checks it (a goal while the node is not active
is refused with its lifecycle state named;
:func:`~slosh_controller.tilt_action.resolve_request`) and aborts an invalid one at once
with the reason in ``result.message`` (a rejected goal could not tell the client why), so
an invalid goal leaves a running one alone. A valid goal becomes a
:class:`~slosh_controller.supervisor.Job`; the execute coroutine awaits the future that the
control side completes, so nothing long runs in a callback. The server has a reentrant
callback group of its own.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from action_msgs.msg import GoalStatus
from rclpy.action import ActionServer, CancelResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.task import Future

from slosh_controller.parameters import ControllerSettings
from slosh_controller.pour_action import PourPhase
from slosh_controller.supervisor import (
    CANCELED,
    SUCCEEDED,
    Job,
    Outcome,
    TiltSupervisor,
    no_phase_outcome,
)
from slosh_controller.tilt_action import TiltOutcome, resolve_request
from slosh_model.parameters import ModelConfig
from slosh_msgs.action import Tilt


class TiltServer:
    """The Tilt action server of ``node``, feeding ``supervisor``."""

    def __init__(self, node: Node, supervisor: TiltSupervisor,
                 settings: Callable[[], ControllerSettings], stale: Callable[[], bool],
                 inactive: Callable[[], str]) -> None:
        self._node, self._supervisor = node, supervisor
        self._settings, self._stale, self._inactive = settings, stale, inactive
        self._goal_count = 0
        self._server = ActionServer(node, Tilt, '~/tilt', execute_callback=self._execute,
                                    cancel_callback=self._on_cancel,
                                    callback_group=ReentrantCallbackGroup())

    @property
    def config(self) -> ModelConfig:
        """The model in force (the supervisor's): goal defaults (-eta_c, the grasp path)."""
        return self._supervisor.config

    def destroy(self) -> None:
        """Destroy the action server (the node's cleanup)."""
        self._server.destroy()

    def _on_cancel(self, goal_handle: Any) -> CancelResponse:
        """Accept; the control side ends the goal and holds the pose at its next cycle."""
        self._supervisor.cancel(goal_handle)
        return CancelResponse.ACCEPT

    async def _execute(self, goal_handle: Any) -> Tilt.Result:
        """Check the goal, hand it to the supervisor and await its outcome."""
        goal = goal_handle.request
        self._goal_count += 1
        label = f'goal {self._goal_count}'
        refusal = self._inactive()
        if refusal:
            self._node.get_logger().warn(f'{label} refused: {refusal}')
            goal_handle.abort()
            return _result(no_phase_outcome(refusal))
        try:
            settings = self._settings()
            request = resolve_request(goal.direction, goal.target_angle, goal.grasp_start,
                                      goal.grasp_end, goal.duration, goal.timeout,
                                      config=self.config,
                                      default_timeout=settings.default_tilt_timeout,
                                      tank_reference=goal.tank_reference,
                                      default_reference=settings.tank_reference,
                                      shaping=settings.shaping)
        except ValueError as error:
            self._node.get_logger().warn(f'{label} aborted: invalid goal: {error}')
            goal_handle.abort()
            return _result(no_phase_outcome(f'invalid goal: {error}'))
        if self._supervisor.pouring:
            goal_handle.abort()
            return _result(no_phase_outcome('a Pour goal is running: tilt after it ends'))
        if self._stale():
            goal_handle.abort()
            return _result(no_phase_outcome('no valid joint state within state_timeout: '
                                            'cannot tilt'))
        def feedback(phase_time: float, tank_angle: float, tank_error: float,
                     max_abs_force: list[float]) -> None:
            goal_handle.publish_feedback(Tilt.Feedback(
                phase_time=phase_time, tank_angle=tank_angle, tank_error=tank_error,
                max_abs_generalized_force=max_abs_force))

        return _result(await run_goal(self._supervisor, goal_handle, request, label, feedback))


async def run_goal(supervisor: TiltSupervisor, goal_handle: Any, request: Any, label: str,
                   feedback: Callable[..., None], pour: PourPhase | None = None) -> Outcome:
    """Submit a goal's Job, await its end, set the goal handle's status; return the outcome.

    Shared by the Tilt and Pour servers: succeeded, canceled (if the client asked) or aborted.
    """
    future = Future()
    supervisor.submit(Job(request, label, lambda *ending: future.set_result(ending), feedback,
                          key=goal_handle, cancel_requested=goal_handle.is_cancel_requested,
                          pour=pour))
    status, outcome = await future
    if status == SUCCEEDED:
        goal_handle.succeed()
    elif status == CANCELED and goal_handle.status == GoalStatus.STATUS_CANCELING:
        goal_handle.canceled()
    else:
        goal_handle.abort()
    return outcome


def _result(outcome: TiltOutcome) -> Tilt.Result:
    fields = dataclasses.asdict(outcome)
    fields['max_abs_generalized_force'] = list(outcome.max_abs_generalized_force)
    return Tilt.Result(**fields)


__all__ = ['TiltServer', 'run_goal']
