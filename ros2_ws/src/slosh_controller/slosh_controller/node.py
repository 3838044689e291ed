"""``/slosh_controller``: the law of eqs. (3)-(4) as an event-driven node with the Tilt action.

A managed node (``rclpy.lifecycle.LifecycleNode``, like ros2_control's controllers), driven by
the standard ``lifecycle_msgs`` services ``~/change_state``, ``~/get_state`` and
``~/get_available_transitions`` (``ros2 lifecycle set /slosh_controller configure``):

- at start (*unconfigured*) it declares its parameters (the description gives their defaults;
  a bad one stops the process) and serves only them: they may be set in every state, the
  tuner's ``set_parameters_atomically`` included;
- *configure* builds from the description in force (``model_file`` at ``liquid_level``) and the
  parameters: the law, the state reader, the supervisor, the topics, the Tilt and Pour servers
  and the watchdog; *cleanup* (and *shutdown*) destroys them again;
- *activate* starts commanding at the next valid joint state with a bumpless hold: the pose
  that state measures (gravity compensation plus the PD, no PID, the integral term zeroed), on
  a new time base. *deactivate* stops commanding at once (nothing is published, so a real
  driver's command timeout brakes) and aborts a waiting or running goal with the reason;
- while not active, states are not answered, ``~/status`` is not published, and Tilt and Pour
  goals are refused with the state named. ``autostart`` (read-only) configures and activates
  at start.

The lifecycle services share the control callback group, so a transition never runs beside a
control cycle; the cycle's only lifecycle cost is one attribute check per state.

A thin adapter: :class:`~slosh_controller.state_input.StateInput` checks each joint state,
:class:`~slosh_controller.supervisor.TiltSupervisor` runs the goals and
:class:`~slosh_controller.law.ControlCycle` computes the command in one compiled call (the
law the offline closed loop runs). Interfaces (docs/INTERFACES.md):

- sub ``/joint_states`` (``STREAM_READER``, depth ``state_queue_depth``, default 1: under
  overload the next cycle answers the newest state, never a queued one; the states never
  taken are counted as ``skipped_states``), mapped by ``joint_names`` and converted from the
  robot's convention by the description's ``joint_map`` (``StateInput``); the liquid is never
  read. pub ``/effort_controller/commands`` ``[tau1, tau2, tau3]`` N m in the robot's
  convention (``sign_i tau_i``), one per valid state, in its callback. pub ``~/status``
  every ``status_decimation`` cycles (default 100; 1 for a recording), at the first cycle
  after stale state and from the watchdog while stale.
  Actions ``~/tilt`` and ``~/pour`` (``pour_server``, with the load cell), feedback every
  ``feedback_period`` wall s. ``/diagnostics`` at 1 Hz.
- Phase time is the state's stamp minus the phase's first stamp; the integral advances by the
  interval of the last two stamps, so lockstep repeats ``closed_loop.simulate_tilt``. A *late
  answer* is a cycle whose own cost (state taken to command sent) exceeded the state period.
- The hot path allocates no numpy array (except a running pour's estimate) and formats no
  log line. Both 1 kHz topics skip rclpy's message conversion: the joint state arrives
  serialized (a raw subscription, read by ``slosh_common.serialized.JointStateDecoder``;
  malformed bytes are a rejected state) and the command goes out serialized. With no valid
  state for ``state_timeout`` wall s the node stops commanding, aborts a goal, reports
  ``state_stale`` and resumes at the next valid state, whatever its stamp. A torque that is
  not finite or beyond the limits is never published. The post-set parameter callback swaps
  the settings in one assignment, effective at the next cycle (bumpless).
- The control subscription and the watchdog share a mutually exclusive callback group; the
  Tilt execute callback awaits a future the control side completes. ``executor``: the
  EventsExecutor (default) or a two-thread MultiThreadedExecutor.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor, MultiThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleNodeMixin, LifecycleState
from rclpy.lifecycle import TransitionCallbackReturn as Return
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slosh_common.gc_policy import GcPolicy
from slosh_common.model_parameters import (
    declare_model_parameters,
    describe,
    description_defaults,
    design_defaults,
)
from slosh_common.qos import STREAM_READER, STREAM_WRITER
from slosh_common.ros_parameters import declare_parameters, parameter_changes
from slosh_common.scheduling import set_fifo_priority
from slosh_common.serialized import Float64ArrayEncoder, JointStateDecoder
from slosh_common.spin import events_executor, run_nodes, spin_until_shutdown
from slosh_controller.direction_check import TorqueEcho
from slosh_controller.law import ControlCycle
from slosh_controller.parameters import PARAMETERS, ControllerSettings, validate
from slosh_controller.pour_server import PourServer
from slosh_controller.state_input import StateInput
from slosh_controller.supervisor import TiltSupervisor
from slosh_controller.tilt_server import TiltServer
from slosh_model.parameters import ModelConfig
from slosh_msgs.msg import ControllerStatus

NODE_NAME = 'slosh_controller'
WATCHDOG_PERIOD = 0.02
"""s (wall): how often the stale-state watchdog looks; it computes no commands."""
DIAGNOSTICS_EVERY = 50
"""Watchdog ticks between /diagnostics messages (1 Hz)."""
CYCLE_WINDOW = 4096
"""Control cycles kept for the cost percentiles of /diagnostics."""
GC_PERIOD = 1.0
"""s (wall): the shortest time between two young-generation collections (manual GC)."""

Owned = TypeVar('Owned')


INACTIVE_REFUSAL = ('controller is inactive: activate it first (ros2 lifecycle set '
                    f'/{NODE_NAME} activate)')
"""The reason a goal is refused while the node is configured but not active."""


class ControllerNode(LifecycleNode):
    """The controller node; see the module docstring for interfaces and behaviour."""

    def __init__(self, gc_policy: GcPolicy | None = None, **kwargs: Any) -> None:
        Node.__init__(self, NODE_NAME, **kwargs)
        # The lifecycle services in the control group: no transition beside a cycle.
        self._control = MutuallyExclusiveCallbackGroup()
        LifecycleNodeMixin.__init__(self, callback_group=self._control)
        self._refuse_unavailable_transitions()
        self._gc_policy = GcPolicy.manual(GC_PERIOD) if gc_policy is None else gc_policy
        self._configured = self._active = False
        self._supervisor: TiltSupervisor | None = None
        self._owned: list[tuple[Any, Callable[[Any], Any]]] = []
        """What configure made, each with the call that destroys it."""
        # The pouring-system description (model_file, liquid_level between goals, model_id)
        # first: it gives the defaults of gains.*, k1, k2 and torque_limits.
        self._model = declare_model_parameters(self, refuse=self._level_refusal,
                                               on_change=self._use_model)
        values = declare_parameters(self, description_defaults(PARAMETERS,
                                                               design_defaults(self._config)))
        reason = validate(values, ControllerSettings.from_values({}), self._config)
        if reason:
            raise ValueError(reason)
        self._settings = s = ControllerSettings.from_values(values)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self._scheduling = 'normal'
        self.get_logger().info(
            f'gains p={s.gains_p:g} i={s.gains_i:g} d={s.gains_d:g}, k1={s.k1:g}, k2={s.k2:g}, '
            f'torque_limits={list(s.torque_limits)}, joints={list(s.joint_names)}, '
            f'executor={s.executor}')
        self.get_logger().info(describe(self._model))
        if s.autostart:
            for transition in (self.trigger_configure, self.trigger_activate):
                if transition() != Return.SUCCESS:
                    raise RuntimeError(f'autostart: {transition.__name__} failed (see above)')
        else:
            self.get_logger().info(f'unconfigured: ros2 lifecycle set /{NODE_NAME} configure, '
                                   'then activate (or autostart:=true)')

    # -- lifecycle ---------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> Return:
        """Build the law, state input, supervisor, topics, servers and watchdog."""
        try:
            self._build()
        except Exception as error:  # a failed configure leaves the node unconfigured
            self.get_logger().error(f'configure failed: {error}')
            self._release()
            return Return.FAILURE
        self.get_logger().info('configured (inactive): activate to command')
        return Return.SUCCESS

    def on_activate(self, state: LifecycleState) -> Return:
        """Command from the next valid state on, holding the pose it measures (bumpless)."""
        # A goal that slipped in while deactivating never starts now.
        self._supervisor.stop('the controller was deactivated before the goal started')
        self._law.i_term = 0.0
        self._input.restart()  # a new time base: dt never spans the inactive time
        self._last_valid_wall = time.monotonic()
        self._stale = True
        self._active = True
        self.get_logger().info('active: commanding from the next joint state, holding its pose')
        return Return.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> Return:
        """Stop commanding (publish nothing) and abort any goal with the reason."""
        self._stop_commanding('deactivated')
        return Return.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> Return:
        """Release what configure built."""
        self._release()
        self.get_logger().info('cleaned up (unconfigured)')
        return Return.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> Return:
        """Stop commanding and release everything (from any state)."""
        self._stop_commanding('shut down')
        self._release()
        self.get_logger().info('shut down (finalized)')
        return Return.SUCCESS

    def on_error(self, state: LifecycleState) -> Return:
        """Stop and release after a transition raised; back to unconfigured."""
        self._stop_commanding('in error')
        self._release()
        return Return.SUCCESS

    def _refuse_unavailable_transitions(self) -> None:
        """Answer a ChangeState by id that the state does not offer with success false.

        rclpy's handler raises on such a request (a transition id without a label), and the
        exception would end the process; by label it already refuses.
        """
        service = self._service_change_state
        handle = service.callback

        def change_state(request: ChangeState.Request,
                         response: ChangeState.Response) -> ChangeState.Response:
            offered = {transition[0] for transition in
                       self._state_machine.available_transitions}
            if not request.transition.label and request.transition.id not in offered:
                self.get_logger().warn(f'refused transition id {request.transition.id}: not '
                                       f'offered in this state (offered: {sorted(offered)})')
                response.success = False
                return response
            return handle(request, response)

        service.callback = change_state

    def _lifecycle_refusal(self) -> str:
        """'' while active, else why a goal is refused (the state named)."""
        return '' if self._active else INACTIVE_REFUSAL

    def _stop_commanding(self, why: str) -> None:
        if self._active:
            self._active = False
            self._supervisor.stop(f'controller {why}: goal aborted')
            self.get_logger().info(f'{why}: no more commands')

    def _build(self) -> None:
        """Create what configure makes, from the description and the parameters in force."""
        s, config = self._settings, self._model.config
        self._law = ControlCycle(config.system, s.law_settings())
        self._input = StateInput(s.joint_names, s.nominal_period, config.joint_map)
        self._echo = TorqueEcho()
        self._decoder = JointStateDecoder()
        self._encoder = Float64ArrayEncoder(3)
        # The supervisor holds the model in force; the servers and the node read it there.
        self._supervisor = TiltSupervisor(self._law, config, lambda: self._settings,
                                          self.get_logger().info,
                                          log_error=self.get_logger().error)
        self._warm_up()
        self._last_valid_wall = time.monotonic()
        self._stale = True
        self._cycles = self._rejected_states = self._unsafe_outputs = self._late = 0
        self._last_rejection = ''
        self._cycle_ns = np.zeros(CYCLE_WINDOW, dtype=np.int64)
        self._watchdog_ticks = 0

        control, own = self._control, self._own
        self._command_pub = own(self.create_publisher(
            Float64MultiArray, '/effort_controller/commands', STREAM_WRITER),
            self.destroy_publisher)
        self._status_pub = own(self.create_publisher(ControllerStatus, '~/status',
                                                     STREAM_WRITER), self.destroy_publisher)
        self._diagnostics_pub = own(self.create_publisher(DiagnosticArray, '/diagnostics', 10),
                                    self.destroy_publisher)
        state_qos = QoSProfile(reliability=STREAM_READER.reliability,
                               history=STREAM_READER.history, depth=s.state_queue_depth,
                               durability=STREAM_READER.durability)
        own(self.create_subscription(JointState, '/joint_states', self._on_joint_state,
                                     state_qos, callback_group=control, raw=True),
            self.destroy_subscription)
        self._tilt_server = own(TiltServer(self, self._supervisor,
                                           lambda: self._settings, lambda: self._stale,
                                           self._lifecycle_refusal), TiltServer.destroy)
        self._pour_server = own(PourServer(self, self._supervisor,
                                           lambda: self._settings, lambda: self._stale,
                                           self._input, control, self._use_model,
                                           self._lifecycle_refusal), PourServer.destroy)
        own(self.create_timer(WATCHDOG_PERIOD, self._on_watchdog, callback_group=control,
                              clock=Clock(clock_type=ClockType.STEADY_TIME)),
            self.destroy_timer)
        self._status = ControllerStatus()
        self._configured = True

    def _own(self, entity: Owned, destroy: Callable[[Owned], Any]) -> Owned:
        """Keep ``entity`` for :meth:`_release`, which calls ``destroy(entity)``."""
        self._owned.append((entity, destroy))
        return entity

    def _release(self) -> None:
        """Destroy what :meth:`_build` made (as far as it got), the last first: unconfigured."""
        self._configured = False
        while self._owned:
            entity, destroy = self._owned.pop()
            destroy(entity)
        self._supervisor = None

    def spin(self, executor: Executor) -> None:
        """Take ``realtime_priority`` for the whole process, then serve callbacks until shutdown.

        The node's spin hook for ``run_nodes``: every thread exists by now (the DDS threads
        and the executor's), and threads started later inherit the policy.
        """
        self._scheduling, problem = set_fifo_priority(self._settings.realtime_priority,
                                                      whole_process=True)
        if problem:
            self.get_logger().warn(f'{problem}: the node runs with normal scheduling')
        spin_until_shutdown(executor)

    def _warm_up(self) -> None:
        """Run the 1 kHz path once (numba's cache is filled at setup), then reset it."""
        q_bar = (0.5, -0.5, 0.0)
        self._supervisor.begin_cycle(0, q_bar, 1e-3)
        self._law(q_bar, (0.0, 0.0, 0.0), 0.0, 1e-3)
        self._supervisor.abort('warm-up')
        self._law.i_term = 0.0

    # -- parameters --------------------------------------------------------------------------
    @property
    def _config(self) -> ModelConfig:
        """The model in force: the supervisor's once configured, else the description's."""
        supervisor = self._supervisor
        return self._model.config if supervisor is None else supervisor.config

    def _level_refusal(self) -> str:
        """Refuse a new liquid_level during a Tilt or Pour goal (the reason, or '')."""
        supervisor = self._supervisor
        if supervisor is None or not supervisor.busy:
            return ''
        kind = 'Pour' if supervisor.pouring else 'Tilt'
        return f'a {kind} goal is running; set it between goals'

    def _use_model(self, config: ModelConfig) -> None:
        """Take a new liquid level or, after a pour, the volume left: m_p, l_p, l_t, eta_c.

        Unconfigured, the next configure takes the level from the description.
        """
        if not self._configured:
            return
        self._law.use_system(config.system)
        self._supervisor.config = config  # the one holder (the servers read it there)
        self.get_logger().info(f'model: h_s = {config.system.h_s:.5g} m, eta_c = '
                               f'{config.design.critical_angle:.5g} rad')

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate only (the proposed set merged over the current one)."""
        reason = validate(parameter_changes(parameters), self._settings, self._config)
        return SetParametersResult(successful=not reason, reason=reason)

    def _post_set_parameters(self, parameters: list[Parameter]) -> None:
        """Swap in the new settings; the law's integral term is kept (bumpless)."""
        settings = self._settings.merged(parameter_changes(parameters))
        if self._configured:
            self._law.settings = settings.law_settings()
        self._settings = settings

    # -- the control cycle -------------------------------------------------------------------
    def _on_joint_state(self, data: bytes) -> None:
        """Compute and publish one command for one serialized joint state (active only)."""
        if not self._active:
            return
        begin = time.perf_counter_ns()
        state, decoded = self._input, self._decoder
        reason = decoded.read(data)
        if reason is None:
            reason = state.read(decoded.names, decoded.position, decoded.velocity,
                                decoded.stamp_ns, decoded.effort)
        if reason is not None:
            self._rejected_states += 1
            self._last_rejection = reason
            self.get_logger().warn(f'skipped a joint state: {reason} ({self._rejected_states} '
                                   'skipped so far)', throttle_duration_sec=1.0)
            return
        self._last_valid_wall = time.monotonic()
        resumed = self._stale
        if resumed:
            self._stale = False
            self.get_logger().info('joint states arrive: commanding')
        phase_time = self._supervisor.begin_cycle(state.stamp_ns, state.q_bar, state.dt)
        law = self._law
        if not law(state.q_bar, state.q_bar_dot, phase_time, state.dt):
            self._unsafe_outputs += 1
            self.get_logger().error(f'law output not finite or beyond the limits '
                                    f'({law.output}): no command sent',
                                    throttle_duration_sec=1.0)
            return
        law_torque = self._echo.in_force(state.tank_effort) and not state.after_gap
        command = state.robot_effort(law.effort)
        self._command_pub.publish(self._encoder.encode(command))
        self._echo.sent(float(command[2]))
        cost = time.perf_counter_ns() - begin
        if state.period is not None and cost > state.period * 1e9:
            self._late += 1
        self._cycles += 1
        self._supervisor.end_cycle(phase_time, state.q_bar, state.q_bar_dot, state.dt,
                                  law_torque)
        if resumed or self._cycles % self._settings.status_decimation == 0:
            self._publish_status(state.stamp_ns, phase_time)
        self._cycle_ns[self._cycles % CYCLE_WINDOW] = cost
        self._gc_policy.after_cycle()

    def _publish_status(self, stamp_ns: int, phase_time: float) -> None:
        out, status = self._law.output, self._status
        status.header.stamp.sec, status.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        job = self._supervisor.job
        status.phase = job.request.direction if job is not None else 0
        status.phase_time = phase_time
        error = out['tracking_error']
        status.tank_reference = float(error[2] + self._input.q_bar[2])
        status.tracking_error = error.tolist()
        status.p_term, status.i_term = float(out['p_term']), float(out['i_term'])
        status.d_term = float(out['d_term'])
        status.generalized_force = out['generalized_force'].tolist()
        status.effort = out['effort'].tolist()
        status.saturated = out['saturated'].astype(bool).tolist()
        status.motor_saturated = out['motor_saturated'].astype(bool).tolist()
        status.state_stale = False
        self._publish_counts(status)

    def _publish_counts(self, status: ControllerStatus) -> None:
        status.rejected_states = self._rejected_states
        status.skipped_states = self._input.skipped_states
        status.late_answers = self._late
        self._status_pub.publish(status)

    # -- watchdog ----------------------------------------------------------------------------
    def _on_watchdog(self) -> None:
        """Detect stale state (no commands computed here; active only); 1 Hz diagnostics."""
        self._watchdog_ticks += 1
        age = time.monotonic() - self._last_valid_wall
        if self._active and not self._stale and age > self._settings.state_timeout:
            self._stale = True
            # A driver that comes back may have restarted its clock: a new time base.
            self._input.restart()
            self.get_logger().warn(f'no valid joint state for {age:.3f} s (state_timeout '
                                   f'{self._settings.state_timeout:g} s): commanding stopped')
            self._supervisor.abort(f'joint states stale for {age:.3f} s: tilt aborted')
        if self._active and self._stale and self._watchdog_ticks % 5 == 0:
            status = ControllerStatus(state_stale=True)
            status.header.stamp = self.get_clock().now().to_msg()
            self._publish_counts(status)
        if self._stale or not self._active:
            self._gc_policy.after_cycle()  # no cycles run: collect from here
        if self._watchdog_ticks % DIAGNOSTICS_EVERY == 0:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        count = min(self._cycles, CYCLE_WINDOW)
        costs = self._cycle_ns[:count] if count < CYCLE_WINDOW else self._cycle_ns
        p50, p99, peak = ((np.percentile(costs, 50), np.percentile(costs, 99), costs.max())
                          if count else (0.0, 0.0, 0.0))
        job = self._supervisor.job
        values = {'cycles': self._cycles, 'rejected_states': self._rejected_states,
                  'skipped_states': self._input.skipped_states, 'late_answers': self._late,
                  'last_rejection': self._last_rejection,
                  'unsafe_outputs': self._unsafe_outputs, 'state_stale': self._stale,
                  'active': self._active,
                  'phase': job.request.name if job is not None else 'hold',
                  'cycle_p50_us': f'{p50 / 1e3:.1f}', 'cycle_p99_us': f'{p99 / 1e3:.1f}',
                  'cycle_max_us': f'{peak / 1e3:.1f}',
                  'scheduling': self._scheduling,
                  'gc_collections': self._gc_policy.collections,
                  'gc_max_us': f'{self._gc_policy.max_ns / 1e3:.1f}'}
        level = DiagnosticStatus.WARN if self._stale and self._active else DiagnosticStatus.OK
        message = ('inactive' if not self._active else
                   'state stale' if self._stale else 'running')
        status = DiagnosticStatus(level=level, name=f'{NODE_NAME}: control loop',
                                  message=message,
                                  hardware_id=NODE_NAME,
                                  values=[KeyValue(key=k, value=str(v))
                                          for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)


def main(args: list[str] | None = None) -> None:
    """Run the node (entry points ``controller`` and ``slosh-controller``)."""
    # Automatic GC is off while the node spins; each cycle collects the young generations at
    # most once per GC_PERIOD, after its command is out (slosh_common.gc_policy).
    policy = GcPolicy.manual(GC_PERIOD)
    nodes: list[ControllerNode] = []

    def make_nodes() -> list[ControllerNode]:
        nodes.append(ControllerNode(gc_policy=policy))
        return nodes

    def make_executor() -> Executor:
        if nodes and nodes[0].get_parameter('executor').value == 'multi_threaded':
            return MultiThreadedExecutor(num_threads=2)
        return events_executor()

    sys.exit(run_nodes(make_nodes, args, make_executor=make_executor,
                       spin=lambda executor, nodes: nodes[0].spin(executor), gc_policy=policy))


if __name__ == '__main__':
    main()


__all__ = ['NODE_NAME', 'ControllerNode', 'main']
