"""``/slosh_plant_sim``: the pouring system as a 1 kHz node that stands in for a robot driver.

A thin adapter around :class:`slosh_plant_sim.plant.PlantSimulator` (the physics is
``slosh_model``'s). Interfaces (docs/INTERFACES.md):

- pub ``/joint_states`` (sensor_msgs/JointState): ``arm_joint_1, arm_joint_2, tank_joint``,
  position/velocity in physical joint space, effort = the motor torques applied; stamp = plant
  time. The liquid never appears there.
- sub ``/effort_controller/commands`` (std_msgs/Float64MultiArray): ``[tau1, tau2, tau3]``,
  N m, zero-order hold of the latest valid command.
- pub ``~/liquid_state`` (slosh_msgs/LiquidState): ground truth, for monitoring only.
- pub ``/clock`` (rosgraph_msgs/Clock) in lockstep mode; pub ``/diagnostics`` at 2 Hz.
- srv ``~/reset`` (slosh_msgs/srv/ResetPlant).

QoS
---
- ``/joint_states``, ``~/liquid_state``, ``/clock``: RELIABLE, KEEP_LAST 1000, VOLATILE. A
  reliable writer matches both reliable and best-effort readers, so every subscriber
  receives it. KEEP_LAST never blocks the 1 kHz loop on a slow reader (old samples are
  overwritten); 1000 samples (1 s) let a reliable reader (a recorder) recover from a
  hiccup by retransmission. A reader that wants only the newest state keeps a small depth
  of its own (the controller reads with depth 1).
- ``/effort_controller/commands``: BEST_EFFORT, KEEP_LAST 10. A best-effort reader matches
  both reliable and best-effort writers (the ros2_control forward-command convention is a
  reliable writer). Every queued command is processed in order, so the last valid one wins.

Clock modes
-----------
``realtime``: a loop with absolute deadlines ``t0 + k dt`` (not an rclpy timer) that owns
the executor: between deadlines it runs the callbacks (``spin_once`` with a timeout that ends
``SPIN_MARGIN_NS`` before the deadline), then sleeps to the deadline. At each deadline it
publishes the state of that instant, then integrates the next period with the command held at
that moment, so a command acts from the next period on, as with a real drive. One thread
does everything, so no GIL hand-off delays a deadline (measured: p99 lateness 55-230 µs with
one thread against 170-2000 µs with a separate loop thread next to the executor). The thread
asks for SCHED_FIFO (``realtime_priority``) and a 1 µs timer slack; without the privilege it
runs normally. When late it catches up (publishes and steps without waiting); a backlog longer
than ``max_catch_up`` re-anchors the schedule. Late and missed periods are counted and
published on /diagnostics with period, lateness and step-cost percentiles.

``lockstep``: no loop. State k is published with ``/clock`` = t_k; the first valid command
received after that *answers* k and triggers the step k -> k+1 inside its callback, so
the step uses exactly that command. If none arrives within ``lockstep_timeout`` (wall s), the
plant steps anyway with the held command; before the first command after start-up or a reset it
only republishes the state instead (a plant waits for its controller). Two runs with the same
command sequence are identical.

Garbage collection
------------------
Python's cyclic GC stalls for 15-40 ms when it scans everything at 1 kHz. After start-up the
node collects once, ``gc.freeze()``s the surviving objects (they are never scanned again) and
disables automatic collection; the stepping path then runs ``gc.collect(1)`` itself once a
second of plant time, right after a step (the slack of the period), and records its duration
(about 10-40 µs). A throwaway plant is stepped at construction so that JIT compilation
(numba, in slosh_model) happens before the loop and before the freeze.
"""

from __future__ import annotations

import ctypes
import gc
import os
import sys
import threading
import time
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slosh_common.model_parameters import declare_model_parameters, describe
from slosh_common.qos import STREAM_READER, STREAM_WRITER
from slosh_common.ros_parameters import declare_parameters, parameter_changes
from slosh_common.spin import SPIN_TIMEOUT, events_executor
from slosh_model.parameters import ModelConfig, initial_state
from slosh_msgs.msg import LiquidState
from slosh_msgs.srv import ResetPlant
from slosh_plant_sim.loop_stats import LoopStats
from slosh_plant_sim.parameters import PARAMETERS, PlantSimSettings, validate
from slosh_plant_sim.plant import JOINT_NAMES, JointSample, PlantSimulator

NODE_NAME = 'slosh_plant_sim'
STATE_QOS = STREAM_WRITER
"""QoS of /joint_states, ~/liquid_state and /clock: RELIABLE, KEEP_LAST 1000, VOLATILE."""
COMMAND_QOS = STREAM_READER
"""QoS of /effort_controller/commands: BEST_EFFORT, KEEP_LAST 10, VOLATILE."""
DIAGNOSTICS_PERIOD = 0.5
"""s: /diagnostics at 2 Hz."""
GC_PERIOD = 1.0
"""s of plant time between explicit young-generation collections."""
SPIN_MARGIN_NS = 150_000
"""Realtime: callbacks run until this long before a deadline; the rest is a plain sleep."""
_PR_SET_TIMERSLACK = 29


def _warm_up(config: ModelConfig, dt: float, q0: np.ndarray, q_dot0: np.ndarray) -> None:
    """Step a throwaway plant (free and braked) so JIT compilation happens before the loop."""
    plant = PlantSimulator(config, dt, q0, q_dot0, command_timeout=dt)
    plant.set_command(np.zeros(3))
    for _ in range(3):
        plant.step()
        plant.joint_sample()
        plant.liquid_sample()


def _set_timer_slack(nanoseconds: int) -> None:
    """Shrink the calling thread's timer slack (Linux; no-op elsewhere) for tight sleeps."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_TIMERSLACK, nanoseconds, 0, 0, 0)
    except (OSError, AttributeError):
        pass


class PlantSimNode(Node):
    """The plant simulator node; see the module docstring for its interfaces and modes."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        # Parameters, from the one spec table.
        values = declare_parameters(self, PARAMETERS)
        reason = validate(values, PlantSimSettings())
        if reason:
            raise ValueError(reason)
        self._settings = PlantSimSettings().merged(values)
        settings = self._settings
        # model_file, liquid_level (taken at the next ~/reset) and model_id.
        self._model = declare_model_parameters(self)
        config = self._model.config
        q0, q_dot0 = initial_state(settings.initial_preset, config)
        self._plant = PlantSimulator(config, settings.dt, q0, q_dot0,
                                     substeps=settings.substeps,
                                     command_timeout=settings.command_timeout)
        _warm_up(config, settings.dt, q0, q_dot0)
        self._lockstep = settings.clock_mode == 'lockstep'
        self._period_ns = round(1e9 / settings.rate)
        self._stats = LoopStats(self._period_ns)
        self._gc_every = max(1, round(GC_PERIOD * settings.rate))
        self._brake_was_engaged = False
        self._stop = threading.Event()
        self._scheduling = 'lockstep (no loop)' if self._lockstep else 'starting'
        self._lockstep_timeout_steps = 0
        self._lockstep_republishes = 0
        self._pending = self._plant.joint_sample()
        self._pending_liquid = self._plant.liquid_sample()
        self._last_publish_wall = 0.0
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

        # Publishers, subscriptions, services, timers.
        self._joint_pub = self.create_publisher(JointState, '/joint_states', STATE_QOS)
        self._liquid_pub = self.create_publisher(LiquidState, '~/liquid_state', STATE_QOS)
        self._clock_pub = (self.create_publisher(ClockMsg, '/clock', STATE_QOS)
                           if self._lockstep else None)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._command_sub = self.create_subscription(
            Float64MultiArray, '/effort_controller/commands', self._on_command, COMMAND_QOS)
        self._reset_srv = self.create_service(ResetPlant, '~/reset', self._on_reset)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics,
                                                    clock=self._steady)
        self._lockstep_timer = None
        if self._lockstep:
            self._lockstep_timer = self.create_timer(self._lockstep_check_period(),
                                                     self._on_lockstep_timer, clock=self._steady)

        # Preallocated messages, filled in place at every step.
        self._joint_msg = JointState()
        self._joint_msg.name = list(JOINT_NAMES)
        self._liquid_msg = LiquidState()
        self._clock_msg = ClockMsg()
        self.get_logger().info(
            f'{settings.clock_mode} at {settings.rate:g} Hz, command_timeout '
            f'{settings.command_timeout:g} s, substeps {settings.substeps}, initial preset '
            f"'{settings.initial_preset}'; {describe(self._model)}")

    # -- life cycle --------------------------------------------------------------------------
    def spin(self, executor: Any) -> None:
        """Run until shutdown: apply the GC policy, then step (realtime) or serve (lockstep).

        ``executor`` holds this node. Realtime: this thread runs the loop and, between
        deadlines, the executor's callbacks (one thread: no GIL hand-offs before a deadline).
        Lockstep: the callbacks do the stepping; this only spins with a timeout.
        """
        gc.collect()
        gc.freeze()
        gc.disable()
        try:
            if self._lockstep:
                self._publish_current()
                while self.context.ok() and not self._stop.is_set():
                    executor.spin_once(timeout_sec=SPIN_TIMEOUT)
            else:
                self._spin_realtime(executor)
        finally:
            gc.enable()

    def stop(self) -> None:
        """Make :meth:`spin` return (thread-safe)."""
        self._stop.set()

    # -- parameters --------------------------------------------------------------------------
    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate only; the post-set callback applies."""
        reason = validate(parameter_changes(parameters), self._settings)
        return SetParametersResult(successful=not reason, reason=reason)

    def _post_set_parameters(self, parameters: list[Parameter]) -> None:
        """Swap in the new settings in one step and hand them to the plant."""
        settings = self._settings.merged(parameter_changes(parameters))
        self._plant.substeps = settings.substeps
        self._plant.command_timeout = settings.command_timeout
        old = self._settings
        self._settings = settings
        if self._lockstep and settings.lockstep_timeout != old.lockstep_timeout:
            self.destroy_timer(self._lockstep_timer)
            self._lockstep_timer = self.create_timer(self._lockstep_check_period(),
                                                     self._on_lockstep_timer, clock=self._steady)

    def _lockstep_check_period(self) -> float:
        return min(max(self._settings.lockstep_timeout / 5.0, 1e-3), 0.05)

    # -- callbacks ---------------------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        accepted = self._plant.set_command(msg.data)
        if not accepted:
            self.get_logger().warn(
                f'rejected command ({self._plant.last_rejection}); holding the last valid '
                f'one ({self._plant.counters.rejected_commands} rejected so far)',
                throttle_duration_sec=1.0)
            return
        if self._brake_was_engaged:
            self._brake_was_engaged = False
            self.get_logger().info(f'commands resumed at t = {self._plant.time:.3f} s: '
                                   'brakes released')
        if self._lockstep:
            self._step_and_publish()

    def _on_lockstep_timer(self) -> None:
        if time.monotonic() - self._last_publish_wall < self._settings.lockstep_timeout:
            return
        if self._plant.has_command:
            self._lockstep_timeout_steps += 1
            self._step_and_publish()
        else:
            self._lockstep_republishes += 1
            self._publish_current()

    def _on_reset(self, request: ResetPlant.Request,
                  response: ResetPlant.Response) -> ResetPlant.Response:
        try:
            self._plant.reset(request.q, request.q_dot, config=self._model.config)
        except ValueError as error:
            response.success = False
            response.message = f'reset rejected: {error}; nothing changed'
            return response
        self._brake_was_engaged = False
        sample = self._plant.joint_sample()
        if self._lockstep:
            self._publish_current()
        else:
            self._pending = sample
            self._pending_liquid = self._plant.liquid_sample()
        response.success = True
        response.message = (f'reset at t = {sample.time:.6f} s to q = '
                            f'{np.round(self._plant.state[:4], 6).tolist()}')
        self.get_logger().info(response.message)
        return response

    # -- stepping and publishing -------------------------------------------------------------
    def _step_and_publish(self) -> None:
        """Lockstep: one step, then publish the new state."""
        self._plant.step()
        self._check_brake()
        self._publish_current()
        if self._plant.steps % self._gc_every == 0:
            self._collect_garbage()

    def _publish_current(self) -> None:
        """Lockstep: publish /clock, /joint_states and ~/liquid_state now."""
        sample = self._plant.joint_sample()
        if self._clock_pub is not None:
            seconds, nanoseconds = _split_time(sample.time)
            self._clock_msg.clock.sec = seconds
            self._clock_msg.clock.nanosec = nanoseconds
            self._clock_pub.publish(self._clock_msg)
        self._publish_joint_state(sample)
        if self._plant.steps % self._settings.liquid_state_decimation == 0:
            self._publish_liquid(self._plant.liquid_sample())
        self._last_publish_wall = time.monotonic()

    def _publish_joint_state(self, sample: JointSample) -> None:
        msg = self._joint_msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = _split_time(sample.time)
        msg.position = sample.position.tolist()
        msg.velocity = sample.velocity.tolist()
        msg.effort = sample.effort.tolist()
        self._joint_pub.publish(msg)

    def _publish_liquid(self, liquid: Any) -> None:
        msg = self._liquid_msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = _split_time(liquid.time)
        msg.liquid_angle = liquid.liquid_angle
        msg.liquid_rate = liquid.liquid_rate
        msg.eta = liquid.eta
        msg.eta_margin = liquid.eta_margin
        msg.tank_margin = liquid.tank_margin
        msg.spilling = liquid.spilling
        msg.spill_episodes = liquid.spill_episodes
        msg.spill_duration = liquid.spill_duration
        self._liquid_pub.publish(msg)

    def _check_brake(self) -> None:
        """Log a brake engagement once."""
        if self._plant.brake_engaged and not self._brake_was_engaged:
            self._brake_was_engaged = True
            self.get_logger().warn(
                f'no valid command for {self._plant.command_timeout:g} s (plant time): brakes '
                f'engaged at t = {self._plant.time:.3f} s')

    def _collect_garbage(self) -> None:
        start = time.perf_counter_ns()
        gc.collect(1)
        self._stats.record_gc(time.perf_counter_ns() - start)

    def _spin_realtime(self, executor: Any) -> None:
        """Realtime: run callbacks until shortly before each absolute deadline, then tick."""
        _set_timer_slack(1000)
        self._set_realtime_priority(self._settings.realtime_priority)
        deadline = time.monotonic_ns()
        margin = SPIN_MARGIN_NS
        while self.context.ok() and not self._stop.is_set():
            now = time.monotonic_ns()
            if now < deadline - margin:
                executor.spin_once(timeout_sec=min((deadline - margin - now) * 1e-9,
                                                   SPIN_TIMEOUT))
                continue
            if now < deadline:
                time.sleep((deadline - now) * 1e-9)
                now = time.monotonic_ns()
            deadline = self._tick(now, deadline)

    def _tick(self, now: int, deadline: int) -> int:
        """Publish the state due at ``deadline``, step once; return the next deadline."""
        period = self._period_ns
        stats = self._stats
        backlog = now - deadline
        if backlog > self._settings.max_catch_up * 1e9 + period:
            skipped = backlog // period
            stats.record_skip(skipped)
            deadline += skipped * period
            self.get_logger().warn(
                f'{backlog * 1e-6:.1f} ms behind (more than max_catch_up): skipped '
                f'{skipped} periods', throttle_duration_sec=1.0)
        stats.record_publication(now, deadline)
        self._publish_joint_state(self._pending)
        if self._pending_liquid is not None:
            self._publish_liquid(self._pending_liquid)
        begin = time.monotonic_ns()
        self._plant.step()
        self._check_brake()
        self._pending = self._plant.joint_sample()
        self._pending_liquid = (
            self._plant.liquid_sample()
            if self._plant.steps % self._settings.liquid_state_decimation == 0
            else None)
        gc_due = self._plant.steps % self._gc_every == 0
        stats.step_cost.add(time.monotonic_ns() - begin)
        if gc_due:
            self._collect_garbage()
        return deadline + period

    def _set_realtime_priority(self, priority: int) -> None:
        """Put the calling (loop) thread under SCHED_FIFO at ``priority`` (0: leave it alone)."""
        self._scheduling = 'normal'
        if priority <= 0:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, AttributeError) as error:
            self.get_logger().warn(f'realtime_priority {priority}: SCHED_FIFO not permitted '
                                   f'({error}); the loop runs with normal scheduling')
            return
        self._scheduling = f'SCHED_FIFO {priority}'
        self.get_logger().info(f'realtime loop runs under SCHED_FIFO priority {priority}')

    # -- diagnostics -------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        plant = self._plant
        counters = plant.counters
        brake = plant.brake_engaged
        time_now = plant.time
        rejection = plant.last_rejection
        liquid = plant.liquid_sample()
        stats = self._stats
        values = {
            'clock_mode': self._settings.clock_mode,
            'scheduling': self._scheduling,
            'plant_time': f'{time_now:.6f}',
            'steps': counters.steps,
            'brake_engaged': brake,
            'brake_engagements': counters.brake_engagements,
            'diverged_steps': plant.diverged_steps,
            'accepted_commands': counters.accepted_commands,
            'rejected_commands': counters.rejected_commands,
            'last_rejection': rejection,
            'resets': counters.resets,
            'spill_episodes': liquid.spill_episodes,
            'spill_duration': f'{liquid.spill_duration:.6f}',
            'late_periods': stats.late_periods,
            'missed_periods': stats.missed_periods,
            'resyncs': stats.resyncs,
            'lockstep_timeout_steps': self._lockstep_timeout_steps,
            'lockstep_republishes': self._lockstep_republishes,
            'gc_collections': stats.gc_collections,
            'gc_max_us': f'{stats.gc_max_ns / 1000:.1f}',
        }
        for label, histogram in (('period', stats.period), ('lateness', stats.lateness),
                                 ('step_cost', stats.step_cost)):
            summary = histogram.summary()
            values[f'{label}_count'] = summary.count
            for key in ('p50', 'p99', 'max'):
                values[f'{label}_{key}_us'] = f'{getattr(summary, key):.1f}'
        level = DiagnosticStatus.OK
        message = 'running'
        if brake:
            level, message = DiagnosticStatus.WARN, 'brakes engaged: no valid command'
        elif stats.missed_periods:
            level, message = DiagnosticStatus.WARN, 'missed periods'
        status = DiagnosticStatus(level=level, name=f'{NODE_NAME}: plant', message=message,
                                  hardware_id=NODE_NAME,
                                  values=[KeyValue(key=k, value=str(v)) for k, v in
                                          values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)


def _split_time(seconds: float) -> tuple[int, int]:
    """(sec, nanosec) of a non-negative time in seconds, rounded to the nanosecond."""
    total = round(seconds * 1e9)
    return total // 1_000_000_000, total % 1_000_000_000


def main(args: list[str] | None = None) -> int:
    """Run the node (entry points ``plant_sim`` and ``slosh-plant-sim``); return the exit code.

    After ros2/examples' composed.py: build inside ``try``, spin with timeouts, shut the
    executor down and destroy the node in ``finally``, 0 on a signal, 2 on invalid parameters,
    ``rclpy.try_shutdown()`` last.
    """
    rclpy.init(args=args)
    try:
        try:
            node = PlantSimNode()
        except (ValueError, ParameterException) as error:
            print(f'{NODE_NAME}: invalid parameters: {error}', file=sys.stderr)
            return 2
        executor = events_executor()
        executor.add_node(node)
        try:
            node.spin(executor)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass  # a signal (rclpy reports it either way, see slosh_common.spin)
        finally:
            executor.shutdown(timeout_sec=SPIN_TIMEOUT)
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())


__all__ = ['COMMAND_QOS', 'STATE_QOS', 'PlantSimNode', 'main']
