"""The ``~/pour`` action server of ``/slosh_controller`` and its load cell: ROS glue.

Like ``~/tilt``, every goal is accepted and an invalid one is aborted at once with the reason
in ``result.message``; nothing moves. Invalid: a goal while the node is not active (its
lifecycle state named), a volume <= 0, not finite, or not less than
the contents; a goal while a Tilt or Pour goal waits or runs; no valid joint state; the tank
not at rest at the lip (:func:`~slosh_controller.pour_action.design_pour`); with
``volume_feedback: load_cell``, no load-cell samples to tare with. A valid goal is designed
here (a few tens of ms, once) and handed to the supervisor as a Pour
:class:`~slosh_controller.supervisor.Job`.

With ``volume_feedback: load_cell`` the server reads ``/slosh_plant_sim/load_cell``
(``geometry_msgs/msg/WrenchStamped``, ``force.z`` the weight of tank and liquid); the mean
of the last :data:`TARE_SAMPLES` samples before the pour is its tare, and every sample during
the pour corrects the estimate. Its callback shares the control callback group, so the
estimator is never touched by two threads at once.
"""

from __future__ import annotations

import dataclasses
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.action import ActionServer, CancelResponse
from rclpy.callback_groups import CallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node

from slosh_common.qos import STREAM_READER
from slosh_controller.parameters import ControllerSettings
from slosh_controller.pour_action import (
    TARE_SAMPLES,
    PourOutcome,
    PourPhase,
    contents,
    no_pour_outcome,
    prepare_pour,
    resolve_pour_request,
    warm_up_design,
)
from slosh_controller.state_input import StateInput
from slosh_controller.supervisor import TiltSupervisor
from slosh_controller.tilt_server import run_goal
from slosh_model.liquid import at_volume
from slosh_model.parameters import ModelConfig
from slosh_msgs.action import Pour

LOAD_CELL_TOPIC = '/slosh_plant_sim/load_cell'


class PourServer:
    """The Pour action server of ``node`` and its load-cell reader, feeding ``supervisor``."""

    def __init__(self, node: Node, supervisor: TiltSupervisor,
                 settings: Callable[[], ControllerSettings], stale: Callable[[], bool],
                 state: StateInput, control_group: CallbackGroup,
                 use_model: Callable[[ModelConfig], None], inactive: Callable[[], str]
                 ) -> None:
        self._node, self._supervisor = node, supervisor
        self._settings, self._stale, self._state = settings, stale, state
        self._inactive = inactive
        # After a pour the node's model switches to the volume left (parameters, eta_c(V)).
        supervisor.on_volume = lambda volume: use_model(at_volume(self.config, volume))
        self._control_group = control_group
        self._weights: deque[float] = deque(maxlen=TARE_SAMPLES)
        self._weights_lock = threading.Lock()  # the load cell and the action may be 2 threads
        self._load_cell = None
        self._phase: PourPhase | None = None
        self._goal_count = 0
        if settings().volume_feedback == 'load_cell':
            self._subscribe()
        warm_up_design(self.config)
        self._server = ActionServer(node, Pour, '~/pour', execute_callback=self._execute,
                                    cancel_callback=self._on_cancel,
                                    callback_group=ReentrantCallbackGroup())

    @property
    def config(self) -> ModelConfig:
        """The model in force (the supervisor's): its volume is the contents."""
        return self._supervisor.config

    def destroy(self) -> None:
        """Destroy the action server and the load-cell reader (the node's cleanup)."""
        self._server.destroy()
        if self._load_cell is not None:
            self._node.destroy_subscription(self._load_cell)
            self._load_cell = None

    def _subscribe(self) -> None:
        if self._load_cell is None:
            self._load_cell = self._node.create_subscription(
                WrenchStamped, LOAD_CELL_TOPIC, self._on_load_cell, STREAM_READER,
                callback_group=self._control_group)

    def _on_load_cell(self, msg: WrenchStamped) -> None:
        """Tare between pours, correct the estimate during one."""
        phase = self._phase
        if phase is not None and self._supervisor.phase is phase:
            phase.estimator.correct(msg.wrench.force.z)
        else:
            with self._weights_lock:
                self._weights.append(msg.wrench.force.z)

    def _on_cancel(self, goal_handle: Any) -> CancelResponse:
        """Accept; the control side cuts off, and the goal ends when the flow has stopped."""
        self._supervisor.cancel(goal_handle)
        return CancelResponse.ACCEPT

    def _prepare(self, goal: Any) -> PourPhase:
        """Check and design the goal; raises ValueError with the reason."""
        refusal = self._inactive()
        if refusal:
            raise ValueError(refusal)
        settings = self._settings()
        request = resolve_pour_request(goal.volume, goal.flow_rate, goal.timeout,
                                       contents=contents(self.config),
                                       default_flow_rate=settings.pour_flow_rate,
                                       default_timeout=settings.pour_timeout)
        if self._supervisor.busy:
            raise ValueError('a Tilt or Pour goal is running: send the pour after it ends')
        if self._stale():
            raise ValueError('no valid joint state within state_timeout: cannot pour')
        if settings.volume_feedback == 'load_cell':
            self._subscribe()
        state = self._state
        with self._weights_lock:
            weights = list(self._weights)
        return prepare_pour(request, state.q_bar, state.q_bar_dot, self.config, settings,
                            state.period or settings.nominal_period, weights)

    async def _execute(self, goal_handle: Any) -> Pour.Result:
        """Check and design the goal, hand it to the supervisor and await its outcome."""
        self._goal_count += 1
        label = f'pour goal {self._goal_count}'
        try:
            phase = self._prepare(goal_handle.request)
        except ValueError as error:
            self._node.get_logger().warn(f'{label} aborted: invalid goal: {error}')
            goal_handle.abort()
            return _result(no_pour_outcome(f'invalid goal: {error}'))

        def feedback(poured: float, rate: float, tank_angle: float) -> None:
            goal_handle.publish_feedback(Pour.Feedback(
                estimated_poured_volume=poured, estimated_flow_rate=rate,
                tank_angle=tank_angle))

        self._phase = phase
        outcome = await run_goal(self._supervisor, goal_handle, phase.request, label, feedback,
                                 pour=phase)
        with self._weights_lock:
            self._weights.clear()  # the tare of the next pour is taken after this one
        return _result(outcome)


def _result(outcome: PourOutcome) -> Pour.Result:
    return Pour.Result(**dataclasses.asdict(outcome))


__all__ = ['LOAD_CELL_TOPIC', 'PourServer']
