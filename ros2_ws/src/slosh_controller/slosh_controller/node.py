"""``/slosh_controller``: the law of eqs. (3)-(4) as an event-driven node with the Tilt action.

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
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor, MultiThreadedExecutor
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


class ControllerNode(Node):
    """The controller node; see the module docstring for interfaces and behaviour."""

    def __init__(self, gc_policy: GcPolicy | None = None, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._gc_policy = GcPolicy.manual(GC_PERIOD) if gc_policy is None else gc_policy
        # The pouring-system description (model_file, liquid_level between goals, model_id)
        # first: it gives the defaults of gains.*, k1, k2 and torque_limits.
        self._model = declare_model_parameters(self, refuse=self._level_refusal,
                                               on_change=self._use_model)
        self._config = self._model.config
        values = declare_parameters(self, description_defaults(PARAMETERS,
                                                               design_defaults(self._config)))
        reason = validate(values, ControllerSettings.from_values({}), self._config)
        if reason:
            raise ValueError(reason)
        self._settings = s = ControllerSettings.from_values(values)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self._law = ControlCycle(self._config.system, s.law_settings())
        self._input = StateInput(s.joint_names, s.nominal_period, self._config.joint_map)
        self._decoder = JointStateDecoder()
        self._encoder = Float64ArrayEncoder(3)
        self._supervisor = TiltSupervisor(self._law, self._config, lambda: self._settings,
                                          self.get_logger().info,
                                          log_error=self.get_logger().error)
        self._warm_up()
        self._last_valid_wall = time.monotonic()
        self._stale = True
        self._cycles = self._rejected_states = self._unsafe_outputs = self._late = 0
        self._last_rejection = ''
        self._cycle_ns = np.zeros(CYCLE_WINDOW, dtype=np.int64)
        self._watchdog_ticks = 0
        self._scheduling = 'normal'

        control = MutuallyExclusiveCallbackGroup()
        self._command_pub = self.create_publisher(Float64MultiArray,
                                                  '/effort_controller/commands', STREAM_WRITER)
        self._status_pub = self.create_publisher(ControllerStatus, '~/status', STREAM_WRITER)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        state_qos = QoSProfile(reliability=STREAM_READER.reliability,
                               history=STREAM_READER.history, depth=s.state_queue_depth,
                               durability=STREAM_READER.durability)
        self.create_subscription(JointState, '/joint_states', self._on_joint_state, state_qos,
                                 callback_group=control, raw=True)
        self._tilt_server = TiltServer(self, self._supervisor, self._config,
                                       lambda: self._settings, lambda: self._stale)
        self._pour_server = PourServer(self, self._supervisor, self._config,
                                       lambda: self._settings, lambda: self._stale,
                                       self._input, control, self._use_model)
        self.create_timer(WATCHDOG_PERIOD, self._on_watchdog, callback_group=control,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._status = ControllerStatus()
        self.get_logger().info(
            f'gains p={s.gain_p:g} i={s.gain_i:g} d={s.gain_d:g}, k1={s.k1:g}, k2={s.k2:g}, '
            f'torque_limits={list(s.torque_limits)}, joints={list(s.joint_names)}, '
            f'executor={s.executor}')
        self.get_logger().info(describe(self._model))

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
    def _level_refusal(self) -> str:
        """Refuse a new liquid_level during a Tilt or Pour goal (the reason, or '')."""
        kind = 'Pour' if self._supervisor.pouring else 'Tilt'
        return f'a {kind} goal is running; set it between goals' if self._supervisor.busy else ''

    def _use_model(self, config: ModelConfig) -> None:
        """Take a new liquid level or, after a pour, the volume left: m_p, l_p, l_t, eta_c."""
        self._law.use_system(config.system)
        self._supervisor.config = self._tilt_server.config = self._config = config
        self._pour_server.config = config
        self.get_logger().info(f'model: h_s = {config.system.h_s:.5g} m, eta_c = '
                               f'{config.design.critical_angle:.5g} rad')

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate only (the proposed set merged over the current one)."""
        reason = validate(parameter_changes(parameters), self._settings, self._config)
        return SetParametersResult(successful=not reason, reason=reason)

    def _post_set_parameters(self, parameters: list[Parameter]) -> None:
        """Swap in the new settings; the law's integral term is kept (bumpless)."""
        settings = self._settings.merged(parameter_changes(parameters))
        self._law.settings = settings.law_settings()
        self._settings = settings

    # -- the control cycle -------------------------------------------------------------------
    def _on_joint_state(self, data: bytes) -> None:
        """Compute and publish one command for one serialized joint state."""
        begin = time.perf_counter_ns()
        state, decoded = self._input, self._decoder
        reason = decoded.read(data)
        if reason is None:
            reason = state.read(decoded.names, decoded.position, decoded.velocity,
                                decoded.stamp_ns)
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
        self._command_pub.publish(self._encoder.encode(state.robot_effort(law.effort)))
        cost = time.perf_counter_ns() - begin
        if state.period is not None and cost > state.period * 1e9:
            self._late += 1
        self._cycles += 1
        self._supervisor.end_cycle(phase_time, state.q_bar, state.q_bar_dot, state.dt)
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
        """Detect stale state (no commands computed here); 1 Hz diagnostics."""
        self._watchdog_ticks += 1
        age = time.monotonic() - self._last_valid_wall
        if not self._stale and age > self._settings.state_timeout:
            self._stale = True
            # A driver that comes back may have restarted its clock: a new time base.
            self._input.restart()
            self.get_logger().warn(f'no valid joint state for {age:.3f} s (state_timeout '
                                   f'{self._settings.state_timeout:g} s): commanding stopped')
            self._supervisor.abort(f'joint states stale for {age:.3f} s: tilt aborted')
        if self._stale and self._watchdog_ticks % 5 == 0:
            status = ControllerStatus(state_stale=True)
            status.header.stamp = self.get_clock().now().to_msg()
            self._publish_counts(status)
        if self._stale:
            self._gc_policy.after_cycle()  # no cycles run while stale: collect from here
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
                  'phase': job.request.name if job is not None else 'hold',
                  'cycle_p50_us': f'{p50 / 1e3:.1f}', 'cycle_p99_us': f'{p99 / 1e3:.1f}',
                  'cycle_max_us': f'{peak / 1e3:.1f}',
                  'scheduling': self._scheduling,
                  'gc_collections': self._gc_policy.collections,
                  'gc_max_us': f'{self._gc_policy.max_ns / 1e3:.1f}'}
        level = DiagnosticStatus.WARN if self._stale else DiagnosticStatus.OK
        status = DiagnosticStatus(level=level, name=f'{NODE_NAME}: control loop',
                                  message='state stale' if self._stale else 'running',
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
