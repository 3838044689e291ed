"""``/slosh_controller``: the law of eqs. (3)-(4) as an event-driven node with the Tilt action.

A thin adapter around :class:`~slosh_controller.law.TiltLaw` (the same object the offline
closed loop runs) and :mod:`slosh_controller.tilt_action`. Interfaces (docs/INTERFACES.md):

- sub ``/joint_states`` (sensor_msgs/JointState, ``STREAM_READER`` with depth
  ``state_queue_depth``, default 1: best
  effort, so it matches reliable and best-effort drivers; when a cycle is late the next one
  answers the newest state instead of working off a queue of stale ones). Joints are
  mapped by the ``joint_names`` parameter, in any order; other joints are ignored. The
  liquid is never read.
- pub ``/effort_controller/commands`` (std_msgs/Float64MultiArray, ``STREAM_WRITER``):
  ``[tau1, tau2, tau3]`` N m, exactly one per valid joint state, computed and published in
  that state's callback (no control timer).
- pub ``~/status`` (slosh_msgs/ControllerStatus, ``STREAM_WRITER``) every
  ``status_decimation`` cycles, stamped with the state's stamp, and from the watchdog while
  the state is stale.
- action ``~/tilt`` (slosh_msgs/action/Tilt); pub ``/diagnostics`` at 1 Hz (cycle cost).

Timing
------
Phase time is the JointState stamp (plant time) minus the stamp of the phase's first state,
and the PID integral advances by the interval between the last two valid stamps (the plant's
period; ``nominal_period`` before two states were seen). A lockstep run therefore repeats
the offline closed loop ``closed_loop.simulate_tilt`` started from the phase's first state.

Holding
-------
With no goal running the law holds the pose captured when the hold began
(``law.hold_reference``: gravity compensation plus the inverse-dynamics PD, no PID): at the
first valid state after start-up, after a goal ends without success (timeout, cancel,
preemption) and after a stale period. A restarted controller thus holds where the robot is,
without a torque jump. After a goal succeeds, the phase's law runs on instead (same
references and integral): the tank keeps converging to the goal's target, as offline.

Tilt goals
----------
- Every goal is accepted; :func:`~slosh_controller.tilt_action.resolve_request` checks it in
  the execute callback, and an invalid one is aborted at once with the reason in
  ``result.message`` (a rejected goal could not tell the client why). An invalid goal does not
  disturb a running one.
- The phase starts at the first valid state after the goal was accepted, with the integral
  reset (``law.reset()``), and ends by the settle rule or the timeout of
  :class:`~slosh_controller.tilt_action.TiltPhase` (phase time, plant s).
- A new valid goal preempts the running one: the old goal is aborted with
  ``'preempted by goal ...'`` and the new phase starts from the current state.
- Cancel: the goal ends as canceled and the controller holds the current pose.
- Stale state aborts the running goal.
- Feedback every ``feedback_period`` wall s, published from the control callback.

Threads
-------
The control subscription and the watchdog timer share a mutually exclusive callback group;
the action server has a reentrant group. Its execute callback is a coroutine that awaits a
future completed by the control callback, so nothing long runs in a callback. The
``executor`` parameter picks the EventsExecutor (one thread, default: lower latency, see
``bench/bench_controller.py``) or a two-thread MultiThreadedExecutor. Goal hand-over uses
one lock, taken once per cycle.

Parameters
----------
Declared from :data:`slosh_controller.parameters.PARAMETERS`. The on-set callback only
validates (the proposed set merged over the current one, including the linearized stability
of the gains); the post-set callback swaps in a new ``LawSettings`` in one assignment,
effective at the next cycle. The PID integral is kept across a gain change.

Bad input
---------
A JointState with a joint missing, a non-finite position or velocity of a mapped joint,
position/velocity arrays of another length than ``name``, or a stamp not newer than the last
valid one is skipped: no command, counted in ``rejected_states``, logged (throttled). With no
valid state for ``state_timeout`` wall s the node stops commanding (the robot's command
timeout brakes), reports ``state_stale`` and resumes with the next valid state, whatever its
stamp (a restarted driver starts its clock again). A torque
that is not finite or beyond the limits is never published.
"""

from __future__ import annotations

import gc
import math
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, MultiThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slosh_common.model_parameters import (
    declare_model_parameters,
    describe,
    description_defaults,
    design_defaults,
)
from slosh_common.qos import STREAM_READER, STREAM_WRITER
from slosh_common.ros_parameters import declare_parameters, parameter_changes
from slosh_common.spin import events_executor, run_nodes
from slosh_controller.law import PhaseReference, TiltLaw, hold_reference
from slosh_controller.parameters import PARAMETERS, ControllerSettings, validate
from slosh_controller.tilt_action import (
    TiltOutcome,
    TiltPhase,
    TiltRequest,
    fast_hold_reference,
    resolve_request,
)
from slosh_model.parameters import ModelConfig
from slosh_msgs.action import Tilt
from slosh_msgs.msg import ControllerStatus

NODE_NAME = 'slosh_controller'
WATCHDOG_PERIOD = 0.02
"""s (wall): how often the stale-state watchdog looks; it computes no commands."""
DIAGNOSTICS_EVERY = 50
"""Watchdog ticks between /diagnostics messages (1 Hz)."""
CYCLE_WINDOW = 4096
"""Control cycles kept for the cost percentiles of /diagnostics."""

_SUCCEEDED, _ABORTED, _CANCELED = 'succeeded', 'aborted', 'canceled'
RCLError = _rclpy.RCLError


def _state_qos(depth: int) -> QoSProfile:
    """``STREAM_READER`` with ``depth`` (default 1: a late cycle answers the newest state)."""
    return QoSProfile(reliability=STREAM_READER.reliability, history=STREAM_READER.history,
                      depth=depth, durability=STREAM_READER.durability)


@dataclass
class _Job:
    """A Tilt goal between the action callbacks and the control callback."""

    goal_handle: Any
    request: TiltRequest
    label: str
    future: Future = field(default_factory=Future)
    cancel_requested: bool = False

    def finish(self, status: str, outcome: TiltOutcome) -> None:
        """Hand the outcome to the awaiting execute callback (once)."""
        if not self.future.done():
            self.future.set_result((status, outcome))


def _no_phase_outcome(message: str) -> TiltOutcome:
    return TiltOutcome(success=False, message=message, max_abs_tank_angle=0.0,
                       max_abs_generalized_force=(0.0, 0.0, 0.0), torque_limits_held=True,
                       final_tank_error=math.nan, settle_time=math.inf)


class ControllerNode(Node):
    """The controller node; see the module docstring for interfaces and behaviour."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        # The pouring-system description (model_file, liquid_level between goals, model_id)
        # first: it gives the defaults of gains.*, k1, k2 and torque_limits.
        self._model = declare_model_parameters(self, refuse=self._level_refusal,
                                               on_change=self._use_model)
        self._config = self._model.config
        # Parameters, from the one spec table.
        values = declare_parameters(self, description_defaults(PARAMETERS,
                                                               design_defaults(self._config)))
        reason = validate(values, ControllerSettings.from_values({}), self._config)
        if reason:
            raise ValueError(reason)
        self._settings = ControllerSettings.from_values(values)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self._law = TiltLaw(self._config.system, self._settings.law_settings())
        self._warm_up()

        # Control state (touched by the control group only).
        self._joint_map: tuple[list[str], tuple[int, int, int]] | None = None
        self._last_stamp_ns: int | None = None
        self._last_interval: float | None = None
        self._last_valid_wall = time.monotonic()
        self._stale = True
        self._ever_valid = False
        self._hold: PhaseReference | None = None
        self._hold_start_ns = 0
        self._job: _Job | None = None
        self._phase: TiltPhase | None = None
        self._reference: PhaseReference | None = None
        self._last_feedback_wall = 0.0
        self._cycles = 0
        self._rejected_states = 0
        self._unsafe_outputs = 0
        self._last_rejection = ''
        self._cycle_ns = np.zeros(CYCLE_WINDOW, dtype=np.int64)
        self._watchdog_ticks = 0
        # Goal hand-over from the action callbacks.
        self._goal_lock = threading.Lock()
        self._pending: _Job | None = None
        self._goal_count = 0

        # Publishers, subscriptions, action server, timers.
        self._control_group = MutuallyExclusiveCallbackGroup()
        self._action_group = ReentrantCallbackGroup()
        self._command_pub = self.create_publisher(Float64MultiArray,
                                                  '/effort_controller/commands', STREAM_WRITER)
        self._status_pub = self.create_publisher(ControllerStatus, '~/status', STREAM_WRITER)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._state_sub = self.create_subscription(
            JointState, '/joint_states', self._on_joint_state,
            _state_qos(self._settings.state_queue_depth),
            callback_group=self._control_group)
        self._action_server = ActionServer(
            self, Tilt, '~/tilt', execute_callback=self._execute,
            goal_callback=self._on_goal, cancel_callback=self._on_cancel,
            callback_group=self._action_group)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._watchdog = self.create_timer(WATCHDOG_PERIOD, self._on_watchdog,
                                           callback_group=self._control_group,
                                           clock=self._steady)

        # Preallocated messages.
        self._command = Float64MultiArray()
        self._status = ControllerStatus()
        s = self._settings
        self.get_logger().info(
            f'gains p={s.gain_p:g} i={s.gain_i:g} d={s.gain_d:g}, k1={s.k1:g}, k2={s.k2:g}, '
            f'torque_limits={list(s.torque_limits)}, joints={list(s.joint_names)}, '
            f'executor={s.executor}')
        self.get_logger().info(describe(self._model))

    def _warm_up(self) -> None:
        """Compile and exercise the 1 kHz path once, so the first real cycle is not slow."""
        q_bar = np.array([0.5 * math.pi, -0.5 * math.pi, 0.0])
        request = resolve_request(1, [], [], [], 0.0, 0.0, config=self._config,
                                  default_timeout=self._settings.default_tilt_timeout)
        for reference in (hold_reference(q_bar), fast_hold_reference(q_bar),
                          request.start(q_bar, self._config, 1e-3)):
            self._law.update(0.0, 1e-3, q_bar, np.zeros(3), reference)
        self._law.reset()

    # -- parameters --------------------------------------------------------------------------
    def _level_refusal(self) -> str:
        """Refuse a new liquid_level during a Tilt goal (the reason, or '')."""
        busy = self._job is not None or self._pending is not None
        return 'a Tilt goal is running; set it between goals' if busy else ''

    def _use_model(self, config: ModelConfig) -> None:
        """Take a new liquid level: the law's m_p, l_p and the forward default -eta_c."""
        self._law = TiltLaw(config.system, self._law.settings)
        self._config = config
        self.get_logger().info(f'liquid_level set: {describe(self._model)}')

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate only (the proposed set merged over the current one)."""
        reason = validate(parameter_changes(parameters), self._settings, self._config)
        return SetParametersResult(successful=not reason, reason=reason)

    def _post_set_parameters(self, parameters: list[Parameter]) -> None:
        """Swap in the new settings and LawSettings in one step; the integral is kept."""
        settings = self._settings.merged(parameter_changes(parameters))
        law_settings = settings.law_settings()
        self._settings = settings
        self._law.settings = law_settings

    # -- the control cycle -------------------------------------------------------------------
    def _parse(self, msg: JointState) -> tuple[int, list[float], list[float]] | str:
        """(stamp ns, theta, dtheta) of the mapped joints, or the reason to skip ``msg``."""
        names = msg.name
        cached = self._joint_map
        if cached is None or cached[0] != names:
            try:
                indices = tuple(names.index(joint) for joint in self._settings.joint_names)
            except ValueError:
                missing = [j for j in self._settings.joint_names if j not in names]
                return f'joint(s) {missing} missing from {list(names)}'
            self._joint_map = cached = (list(names), indices)
        position, velocity = msg.position, msg.velocity
        count = len(names)
        if len(position) != count or len(velocity) != count:
            return (f'{count} names but {len(position)} positions and {len(velocity)} '
                    'velocities')
        i, j, k = cached[1]
        theta = [position[i], position[j], position[k]]
        rate = [velocity[i], velocity[j], velocity[k]]
        for value in theta + rate:
            if not math.isfinite(value):
                return f'non-finite position or velocity {theta + rate}'
        stamp = msg.header.stamp
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        if self._last_stamp_ns is not None and stamp_ns <= self._last_stamp_ns:
            return f'stamp {stamp_ns} ns not newer than the last valid one {self._last_stamp_ns}'
        return stamp_ns, theta, rate

    def _on_joint_state(self, msg: JointState) -> None:
        """Compute and publish one command for one joint state."""
        begin = time.perf_counter_ns()
        parsed = self._parse(msg)
        if isinstance(parsed, str):
            self._rejected_states += 1
            self._last_rejection = parsed
            self.get_logger().warn(f'skipped a joint state: {parsed} ({self._rejected_states} '
                                   'skipped so far)', throttle_duration_sec=1.0)
            return
        stamp_ns, theta, rate = parsed
        self._last_valid_wall = time.monotonic()
        if self._last_stamp_ns is not None and not self._stale:
            self._last_interval = (stamp_ns - self._last_stamp_ns) * 1e-9
        self._last_stamp_ns = stamp_ns
        if self._stale:
            self._stale = False
            if self._ever_valid:
                self.get_logger().info('joint states are back: commanding again')
                if self._job is None:
                    self._hold = None
            self._ever_valid = True
        # q_bar = (q1, q2, q_t) from the relative joint angles (joint_space.generalized_arm_tank).
        q_bar = np.array([theta[0], theta[1], theta[0] + theta[1] + theta[2]])
        q_bar_dot = np.array([rate[0], rate[1], rate[0] + rate[1] + rate[2]])

        if self._pending is not None:
            self._start_pending(stamp_ns, q_bar)
        job = self._job
        if job is not None and job.cancel_requested:
            self._end_job(_CANCELED, self._phase.outcome(False, 'canceled: holding the pose'))
        if job is None or self._job is None:
            if self._hold is None:
                self._hold = fast_hold_reference(q_bar)
                self._hold_start_ns = stamp_ns
            reference, phase_time = self._hold, (stamp_ns - self._hold_start_ns) * 1e-9
        else:
            reference = self._reference
            phase_time = (stamp_ns - self._phase.start_stamp_ns) * 1e-9
        dt = self._last_interval or self._settings.nominal_period
        output = self._law.update(phase_time, dt, q_bar, q_bar_dot, reference)

        tau = output.effort.tolist()
        u = output.generalized_force.tolist()
        limits = self._law.settings.torque_limits
        if not (all(math.isfinite(v) for v in tau)
                and all(abs(u[n]) <= limits[n] for n in range(3))):
            self._unsafe_outputs += 1
            self.get_logger().error(f'law output not finite or beyond the limits (tau={tau}, '
                                    f'u={u}): no command sent', throttle_duration_sec=1.0)
            return
        self._command.data = tau
        self._command_pub.publish(self._command)

        self._cycles += 1
        if self._cycles % self._settings.status_decimation == 0:
            self._publish_status(msg, phase_time, q_bar, output, tau, u)
        if self._job is not None:
            self._account(phase_time, q_bar, q_bar_dot, output)
        self._cycle_ns[self._cycles % CYCLE_WINDOW] = time.perf_counter_ns() - begin

    def _start_pending(self, stamp_ns: int, q_bar: np.ndarray) -> None:
        """Start the goal handed over by the execute callback at this state."""
        with self._goal_lock:
            job, self._pending = self._pending, None
        if job is None:
            return
        if job.cancel_requested:
            job.finish(_CANCELED, _no_phase_outcome('canceled before it started'))
            return
        if self._job is not None:
            self._end_job(_ABORTED, self._phase.outcome(False, f'preempted by {job.label}'))
        grid = round((self._last_interval or self._settings.nominal_period) * 1e9) * 1e-9
        try:
            reference = job.request.start(q_bar, self._config, grid)
        except ValueError as error:
            job.finish(_ABORTED, _no_phase_outcome(f'invalid goal: {error}'))
            return
        s = self._settings
        self._law.reset()
        self._job, self._reference = job, reference
        self._phase = TiltPhase(job.request, stamp_ns, s.settle_tolerance,
                                s.settle_rate_tolerance, s.settle_dwell)
        self._last_feedback_wall = 0.0
        self.get_logger().info(
            f'{job.label}: {job.request.name} tilt to q_t = {job.request.target:.4f} rad '
            f'started at stamp {stamp_ns} ns')

    def _account(self, phase_time: float, q_bar: np.ndarray, q_bar_dot: np.ndarray,
                 output: Any) -> None:
        """Update the running phase, publish feedback, end the goal when it is done."""
        tank_error = float(output.tracking_error[2])
        outcome = self._phase.update(phase_time, float(q_bar[2]), float(q_bar_dot[2]),
                                     tank_error, output.demanded_force.tolist(),
                                     output.saturated.tolist())
        if outcome is not None:
            self._end_job(_SUCCEEDED if outcome.success else _ABORTED, outcome)
            return
        now = time.monotonic()
        if now - self._last_feedback_wall >= self._settings.feedback_period:
            self._last_feedback_wall = now
            phase = self._phase
            self._job.goal_handle.publish_feedback(Tilt.Feedback(
                phase_time=phase_time, tank_angle=phase.tank_angle, tank_error=tank_error,
                max_abs_generalized_force=list(phase.max_abs_force)))

    def _end_job(self, status: str, outcome: TiltOutcome) -> None:
        """End the running goal; the next cycle captures a hold at its state.

        After a goal that succeeded, the hold is the phase's own law running on: the same
        references (the arm at the path's end, the tank command at the target) and the same
        integral, so q_t keeps converging to the target as in the offline run, where a new PD
        hold would step onto the constraint boundary at -eta_c.
        """
        job = self._job
        self._hold = None
        if status == _SUCCEEDED and self._phase is not None:
            self._hold = self._reference
            self._hold_start_ns = self._phase.start_stamp_ns
        self._job = self._phase = self._reference = None
        if job is not None:
            self.get_logger().info(f'{job.label} {status}: {outcome.message}')
            job.finish(status, outcome)

    def _publish_status(self, msg: JointState, phase_time: float, q_bar: np.ndarray,
                        output: Any, tau: list[float], u: list[float]) -> None:
        status = self._status
        status.header.stamp = msg.header.stamp
        status.phase = self._phase.request.direction if self._job is not None else 0
        status.phase_time = phase_time
        error = output.tracking_error
        status.tank_reference = float(error[2] + q_bar[2])
        status.tracking_error = error
        status.p_term = float(output.p_term)
        status.i_term = float(output.i_term)
        status.d_term = float(output.d_term)
        status.generalized_force = u
        status.effort = tau
        status.saturated = output.saturated.tolist()
        status.state_stale = False
        status.rejected_states = self._rejected_states
        self._status_pub.publish(status)

    # -- watchdog ----------------------------------------------------------------------------
    def _on_watchdog(self) -> None:
        """Detect stale state (no commands computed here); 1 Hz diagnostics and GC."""
        self._watchdog_ticks += 1
        age = time.monotonic() - self._last_valid_wall
        if not self._stale and age > self._settings.state_timeout:
            self._stale = True
            # A driver that comes back may have restarted its clock (a new plant process
            # starts at t = 0): the next valid state starts a new time base.
            self._last_stamp_ns = None
            self.get_logger().warn(f'no valid joint state for {age:.3f} s (state_timeout '
                                   f'{self._settings.state_timeout:g} s): commanding stopped')
            if self._job is not None:
                self._end_job(_ABORTED, self._phase.outcome(
                    False, f'joint states stale for {age:.3f} s: tilt aborted'))
        if self._stale and self._watchdog_ticks % 5 == 0:
            status = ControllerStatus(state_stale=True, rejected_states=self._rejected_states)
            status.header.stamp = self.get_clock().now().to_msg()
            self._status_pub.publish(status)
        if self._watchdog_ticks % DIAGNOSTICS_EVERY == 0:
            self._publish_diagnostics()
            gc.collect(1)

    def _publish_diagnostics(self) -> None:
        count = min(self._cycles, CYCLE_WINDOW)
        costs = self._cycle_ns[:count] if count < CYCLE_WINDOW else self._cycle_ns
        p50, p99, peak = ((np.percentile(costs, 50), np.percentile(costs, 99), costs.max())
                          if count else (0.0, 0.0, 0.0))
        values = {'cycles': self._cycles, 'rejected_states': self._rejected_states,
                  'last_rejection': self._last_rejection,
                  'unsafe_outputs': self._unsafe_outputs, 'state_stale': self._stale,
                  'phase': self._phase.request.name if self._job is not None else 'hold',
                  'cycle_p50_us': f'{p50 / 1e3:.1f}', 'cycle_p99_us': f'{p99 / 1e3:.1f}',
                  'cycle_max_us': f'{peak / 1e3:.1f}'}
        level = DiagnosticStatus.WARN if self._stale else DiagnosticStatus.OK
        status = DiagnosticStatus(level=level, name=f'{NODE_NAME}: control loop',
                                  message='state stale' if self._stale else 'running',
                                  hardware_id=NODE_NAME,
                                  values=[KeyValue(key=k, value=str(v))
                                          for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)

    # -- action ------------------------------------------------------------------------------
    def _on_goal(self, goal_request: Tilt.Goal) -> GoalResponse:
        """Accept every goal: the execute callback checks it and aborts with the reason."""
        return GoalResponse.ACCEPT

    def _on_cancel(self, goal_handle: Any) -> CancelResponse:
        """Accept; the control callback ends the goal and holds the pose at its next cycle."""
        with self._goal_lock:
            for job in (self._pending, self._job):
                if job is not None and job.goal_handle is goal_handle:
                    job.cancel_requested = True
        return CancelResponse.ACCEPT

    async def _execute(self, goal_handle: Any) -> Tilt.Result:
        """Check the goal, hand it to the control callback and await its outcome."""
        goal = goal_handle.request
        self._goal_count += 1
        label = f'goal {self._goal_count}'
        try:
            request = resolve_request(goal.direction, goal.target_angle, goal.grasp_start,
                                      goal.grasp_end, goal.duration, goal.timeout,
                                      config=self._config,
                                      default_timeout=self._settings.default_tilt_timeout)
        except ValueError as error:
            self.get_logger().warn(f'{label} aborted: invalid goal: {error}')
            goal_handle.abort()
            return _result(_no_phase_outcome(f'invalid goal: {error}'))
        if self._stale:
            message = 'no valid joint state within state_timeout: cannot tilt'
            goal_handle.abort()
            return _result(_no_phase_outcome(message))
        job = _Job(goal_handle, request, label)
        with self._goal_lock:
            previous, self._pending = self._pending, job
            if goal_handle.is_cancel_requested:
                job.cancel_requested = True
        if previous is not None:
            previous.finish(_ABORTED, _no_phase_outcome(f'preempted by {label} before it '
                                                        'started'))
        status, outcome = await job.future
        if status == _SUCCEEDED:
            goal_handle.succeed()
        elif status == _CANCELED and goal_handle.status == GoalStatus.STATUS_CANCELING:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return _result(outcome)


def _result(outcome: TiltOutcome) -> Tilt.Result:
    return Tilt.Result(success=outcome.success, message=outcome.message,
                       max_abs_tank_angle=outcome.max_abs_tank_angle,
                       max_abs_generalized_force=list(outcome.max_abs_generalized_force),
                       torque_limits_held=outcome.torque_limits_held,
                       final_tank_error=outcome.final_tank_error,
                       settle_time=outcome.settle_time)


def main(args: list[str] | None = None) -> None:
    """Run the node (entry points ``controller`` and ``slosh-controller``)."""
    nodes: list[ControllerNode] = []

    def make_nodes() -> list[ControllerNode]:
        try:
            nodes.append(ControllerNode())
        except (ValueError, ParameterException) as error:
            print(f'{NODE_NAME}: invalid parameters: {error}', file=sys.stderr)
            raise SystemExit(2) from None
        return nodes

    def make_executor() -> Executor:
        # Automatic GC off before run_nodes freezes the start-up heap; the watchdog collects
        # the young generations once a second, between cycles.
        gc.disable()
        if nodes and nodes[0].get_parameter('executor').value == 'multi_threaded':
            return MultiThreadedExecutor(num_threads=2)
        return events_executor()

    try:
        code = run_nodes(make_nodes, args, make_executor=make_executor)
    except RCLError as error:
        # A signal shut the context down while a callback was publishing: a normal stop.
        if 'context is invalid' not in str(error):
            raise
        code = 0
    sys.exit(code)


if __name__ == '__main__':
    main()


__all__ = ['NODE_NAME', 'ControllerNode', 'main']
