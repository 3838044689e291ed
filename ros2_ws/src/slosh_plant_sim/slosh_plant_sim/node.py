"""``/slosh_plant_sim``: the pouring system as a 1 kHz node that stands in for a robot driver.

A thin adapter around :class:`slosh_plant_sim.plant.PlantSimulator`; its decisions live in
plain modules (``realtime``, ``supervision``, ``messages``, ``state_topics``, ``load_cell``,
``loop_stats``). Topics, service and QoS are in docs/INTERFACES.md: it publishes
``/joint_states`` (stamp = plant time; the liquid is never a joint; the description's
``joint_map`` names, and positions, rates and torques in the robot's convention),
``~/load_cell`` with each when ``load_cell.enabled``, ``~/liquid_state`` (with the volume)
every ``liquid_state_decimation`` steps, ``/clock`` in lockstep and ``/diagnostics`` at 2 Hz,
holds the latest valid ``/effort_controller/commands`` (the robot's torques), and serves
``~/reset`` (state, volume).
State writers are ``slosh_common.qos.STREAM_WRITER``, the command reader ``STREAM_READER``.

``realtime``: a loop on absolute deadlines ``t0 + k dt`` owns the executor (the node's spin
hook for ``run_nodes``). Between deadlines the executor runs callbacks, blocked in its wait,
until ``SPIN_MARGIN_NS`` before the deadline; then the loop sleeps to it (``busy_wait`` spins
the last µs, off by default), so it never holds a core it does not use. At the deadline it
publishes ``/joint_states`` first, then the due ``~/liquid_state``, integrates the next
period with the command held at that moment (a command acts from the next period on, as with
a real drive), and only then, in the slack, collects garbage and publishes a due
``/diagnostics``. The loop thread asks for SCHED_FIFO (``realtime_priority``, chosen by
measurement on 2 cores: docs/BENCHMARKS.md).

``lockstep``: no loop. State k is published (``/joint_states``, then ``/clock`` = t_k); the
first valid command received after that *answers* k and triggers the step k -> k+1 inside its
callback. Without an answer for ``lockstep_timeout`` (wall s) the plant steps with the held
command; before any command since start-up or a reset it republishes the state instead (every
0.5 s at most). Two runs with the same command sequence are identical.

Garbage collection: ``slosh_common.gc_policy.GcPolicy.manual`` (young generations collected
after a step once a second); numba compiles on a throwaway plant before the loop starts.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from slosh_common.gc_policy import GcPolicy
from slosh_common.model_parameters import declare_model_parameters, describe
from slosh_common.qos import STREAM_READER, STREAM_WRITER
from slosh_common.ros_parameters import declare_parameters, parameter_changes
from slosh_common.scheduling import set_fifo_priority
from slosh_common.serialized import decode_float64_array
from slosh_common.spin import SPIN_TIMEOUT, run_nodes, spin_until_shutdown, spinning
from slosh_model.description import initial_state
from slosh_msgs.srv import ResetPlant
from slosh_plant_sim.loop_stats import LoopStats
from slosh_plant_sim.messages import plant_diagnostics
from slosh_plant_sim.parameters import PARAMETERS, PlantSimSettings, validate
from slosh_plant_sim.plant import PlantSimulator, warm_up
from slosh_plant_sim.realtime import (
    DeadlineSchedule,
    run_deadline_loop,
    set_timer_slack,
)
from slosh_plant_sim.state_topics import StateTopics
from slosh_plant_sim.supervision import (
    BrakeWatch,
    LockstepAction,
    is_due,
    lockstep_action,
    lockstep_check_period,
)

NODE_NAME = 'slosh_plant_sim'
STATE_QOS = STREAM_WRITER
"""/joint_states, ~/liquid_state, ~/load_cell and /clock: RELIABLE, KEEP_LAST 1000, VOLATILE."""
COMMAND_QOS = STREAM_READER
"""/effort_controller/commands: BEST_EFFORT, KEEP_LAST 10, VOLATILE."""
DIAGNOSTICS_PERIOD = 0.5
"""s: /diagnostics at 2 Hz."""
GC_PERIOD = 1.0
"""s between explicit young-generation collections."""
SPIN_MARGIN_NS = 150_000
"""Realtime: callbacks run until this long before a deadline; the rest is a plain sleep."""


class PlantSimNode(Node):
    """The plant simulator node; see the module docstring for its interfaces and modes.

    ``gc_policy`` is the process's :class:`GcPolicy` (``run_nodes`` starts it); the node calls
    its ``after_cycle`` after each step. None: the garbage collector is not the node's business.
    """

    def __init__(self, gc_policy: GcPolicy | None = None, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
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
        warm_up(config, settings.dt, q0, q_dot0)
        self._gc = GcPolicy.automatic() if gc_policy is None else gc_policy
        self._lockstep = settings.clock_mode == 'lockstep'
        self._stats = LoopStats(round(1e9 / settings.rate))
        self._brakes = BrakeWatch()
        self._scheduling = 'lockstep (no loop)' if self._lockstep else 'starting'
        self._lockstep_timeout_steps = self._lockstep_republishes = 0
        self._topics = StateTopics(self, settings, config.system, self._stats,
                                   config.joint_map)
        self._topics.sample(self._plant, liquid=True)
        self._last_publish_wall = 0.0
        self._diagnostics_due = False
        self._schedule: DeadlineSchedule | None = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                 self._on_command, COMMAND_QOS, raw=True)
        self.create_service(ResetPlant, '~/reset', self._on_reset)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DIAGNOSTICS_PERIOD, self._on_diagnostics_timer, clock=self._steady)
        self._lockstep_timer = self._create_lockstep_timer()
        self.get_logger().info(
            f'{settings.clock_mode} at {settings.rate:g} Hz, command_timeout '
            f'{settings.command_timeout:g} s, substeps {settings.substeps}, initial preset '
            f"'{settings.initial_preset}'; {describe(self._model)}")

    def spin(self, executor: Executor) -> None:
        """Run until shutdown: step on deadlines (realtime) or serve callbacks (lockstep).

        ``executor`` holds this node; this is the node's spin hook for ``run_nodes``.
        """
        if not self._lockstep:
            self._spin_realtime(executor)
            return
        self._publish_current()
        spin_until_shutdown(executor)

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate only; the post-set callback applies."""
        reason = validate(parameter_changes(parameters), self._settings)
        return SetParametersResult(successful=not reason, reason=reason)

    def _post_set_parameters(self, parameters: list[Parameter]) -> None:
        """Swap in the new settings in one step and hand them to the plant."""
        old, self._settings = self._settings, self._settings.merged(
            parameter_changes(parameters))
        self._plant.substeps = self._settings.substeps
        self._plant.command_timeout = self._settings.command_timeout
        self._topics.use(self._settings, self._plant.system)
        if self._schedule is not None:
            self._schedule.max_catch_up_ns = round(self._settings.max_catch_up * 1e9)
        if self._lockstep and self._settings.lockstep_timeout != old.lockstep_timeout:
            self.destroy_timer(self._lockstep_timer)
            self._lockstep_timer = self._create_lockstep_timer()

    def _create_lockstep_timer(self) -> Any:
        if not self._lockstep:
            return None
        return self.create_timer(lockstep_check_period(self._settings.lockstep_timeout),
                                 self._on_lockstep_timer, clock=self._steady)

    def _on_command(self, data: bytes) -> None:
        """Take a serialized Float64MultiArray (raw subscription: no rclpy conversion)."""
        values = decode_float64_array(data)
        if isinstance(values, str):  # not a Float64MultiArray: the reason
            self._plant.reject_command(values)
            accepted = False
        else:
            accepted = self._plant.set_command(values)
        if not accepted:
            self.get_logger().warn(
                f'rejected command ({self._plant.last_rejection}); holding the last valid '
                f'one ({self._plant.counters.rejected_commands} rejected so far)',
                throttle_duration_sec=1.0)
            return
        if self._brakes.update(self._plant.brake_engaged) == 'released':
            self.get_logger().info(f'commands resumed at t = {self._plant.time:.3f} s: '
                                   'brakes released')
        if self._lockstep:
            self._step()
            self._publish_current()
            self._gc.after_cycle()

    def _on_lockstep_timer(self) -> None:
        action = lockstep_action(time.monotonic() - self._last_publish_wall,
                                 self._settings.lockstep_timeout, self._plant.has_command)
        if action is LockstepAction.STEP:
            self._lockstep_timeout_steps += 1
            self._step()
            self._publish_current()
        elif action is LockstepAction.REPUBLISH:
            self._lockstep_republishes += 1
            self._publish_current()

    def _on_reset(self, request: ResetPlant.Request,
                  response: ResetPlant.Response) -> ResetPlant.Response:
        try:
            self._plant.reset(request.q, request.q_dot, config=self._model.config,
                              volume=request.volume)
        except ValueError as error:
            response.success = False
            response.message = f'reset rejected: {error}; nothing changed'
            return response
        self._topics.use(self._settings, self._plant.system)
        self._brakes.update(False)
        self._topics.sample(self._plant, liquid=True)
        if self._lockstep:
            self._publish_current()
        response.success = True
        response.message = (f'reset at t = {self._plant.time:.6f} s to q = '
                            f'{np.round(self._plant.state[:4], 6).tolist()}, V = '
                            f'{self._plant.volume:.6g} m^3')
        self.get_logger().info(response.message)
        return response

    def _on_diagnostics_timer(self) -> None:
        if self._lockstep:
            self._publish_diagnostics()
        else:
            self._diagnostics_due = True  # published by the loop, in the slack after a step

    def _step(self) -> None:
        """One period under the held command; sample the new state, log a brake engagement."""
        plant = self._plant
        plant.step()
        self._topics.sample(plant, is_due(plant.steps, self._settings.liquid_state_decimation))
        if self._brakes.update(plant.brake_engaged) == 'engaged':
            self.get_logger().warn(
                f'no valid command for {plant.command_timeout:g} s (plant time): brakes '
                f'engaged at t = {plant.time:.3f} s')

    def _publish_current(self) -> None:
        """Lockstep: publish the current state and note when (for ``lockstep_timeout``)."""
        self._topics.publish()
        self._last_publish_wall = time.monotonic()

    def _spin_realtime(self, executor: Executor) -> None:
        """Realtime: run callbacks until shortly before each absolute deadline, then tick."""
        set_timer_slack(1000)
        self._scheduling, problem = set_fifo_priority(self._settings.realtime_priority)
        if problem:
            self.get_logger().warn(f'{problem}: the loop runs with normal scheduling')
        self._schedule = DeadlineSchedule(
            self._stats.period_ns, time.monotonic_ns(), spin_margin_ns=SPIN_MARGIN_NS,
            max_catch_up_ns=round(self._settings.max_catch_up * 1e9))
        run_deadline_loop(self._schedule, lambda timeout: executor.spin_once(timeout),
                          self._tick, spinning,
                          busy_wait_ns=round(self._settings.busy_wait * 1e9),
                          longest_spin_ns=round(SPIN_TIMEOUT * 1e9))

    def _tick(self, now: int, deadline: int, skipped: int) -> None:
        """Realtime, at a deadline: /joint_states first, then step; GC and diagnostics last."""
        stats = self._stats
        if skipped:
            stats.record_skip(skipped)
            self.get_logger().warn(f'{(now - deadline) * 1e-6:.1f} ms behind (more than '
                                   f'max_catch_up): skipped {skipped} periods',
                                   throttle_duration_sec=1.0)
        stats.record_publication(now, deadline)
        self._topics.publish()
        begin = time.monotonic_ns()
        self._step()
        stats.step_cost.add(time.monotonic_ns() - begin)
        self._gc.after_cycle()
        if self._diagnostics_due:
            self._diagnostics_due = False
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        self._diagnostics_pub.publish(plant_diagnostics(NODE_NAME, self._plant, self._stats, {
            'clock_mode': self._settings.clock_mode, 'scheduling': self._scheduling,
            'lockstep_timeout_steps': self._lockstep_timeout_steps,
            'lockstep_republishes': self._lockstep_republishes,
            'gc_collections': self._gc.collections,
            'gc_max_us': f'{self._gc.max_ns / 1000:.1f}'}, self.get_clock().now().to_msg()))


def _spin_plant(executor: Executor, nodes: Sequence[PlantSimNode]) -> None:
    nodes[0].spin(executor)


def main(args: list[str] | None = None) -> int:
    """Run the node (entry points ``plant_sim`` and ``slosh-plant-sim``); return the exit code.

    ``slosh_common.spin.run_nodes`` with the plant's loop as spin hook and the manual
    :class:`~slosh_common.gc_policy.GcPolicy`: 0 on a signal, 2 on invalid parameters.
    """
    policy = GcPolicy.manual(GC_PERIOD)
    return run_nodes(lambda: [PlantSimNode(gc_policy=policy)], args, spin=_spin_plant,
                     gc_policy=policy)


if __name__ == '__main__':
    sys.exit(main())


__all__ = ['COMMAND_QOS', 'STATE_QOS', 'PlantSimNode', 'main']
