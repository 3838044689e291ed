"""The Tilt goal state machine without ROS: hand-over, preemption, cancel, the hold.

The action server's callbacks (any thread) :meth:`~TiltSupervisor.submit` a checked goal as
a :class:`Job` and :meth:`~TiltSupervisor.cancel` it; the control callback calls
:meth:`~TiltSupervisor.begin_cycle` before the law and :meth:`~TiltSupervisor.end_cycle`
after it. The supervisor owns what the law runs (:class:`~slosh_controller.law.ControlCycle`
``start``):

- A job starts at the first valid state after it was submitted, with the integral term
  reset, on the references :meth:`TiltRequest.start` builds from that state (a shaped tank
  reference is designed there, for the gains in force), tabulated on the state period until
  both the arm motion and the tank command are at rest. A job submitted while another
  waits preempts the waiting one ("preempted by ... before it started"); a job that
  starts while another runs preempts the running one.
- Cancel: a waiting job ends as canceled before it starts; a running one ends at the next
  cycle, and the controller holds the pose of that cycle's state.
- With no job, the law holds the pose captured at the first cycle of the hold
  (``fast_hold_reference``: gravity compensation plus the PD, no PID): after start-up, a
  cancel, a failure, or :meth:`abort` (stale state). After a success the phase's law runs
  on (same references and integral term), so q_t keeps converging to the target.
- Each cycle of a running job goes to its :class:`~slosh_controller.tilt_action.TiltPhase`
  (settle rule, timeout, in phase time); feedback every ``feedback_period`` wall s.
- A Pour job arrives with its :class:`~slosh_controller.pour_action.PourPhase` designed (the
  action side designs it). It starts like a tilt but keeps the integral term (the pour's
  command is the increment over the forward tilt's settled state); the law's model follows
  the estimated volume (every ``MODEL_REFRESH`` s); its cut-off replaces the
  law's table (same phase time, integral kept). A cancel starts the cut-off; the job ends
  when the flow has stopped, and ``on_volume`` then receives the estimated volume left (the
  node switches its model to it). Stale state aborts a pour too; its hold then commands the
  tank below the onset of the volume left. While a pour waits or runs, :attr:`pouring` is
  True.
- :meth:`~TiltSupervisor.stop` (the node stops commanding: lifecycle deactivation) ends the
  waiting job and the running one, and the next cycle holds the pose it measures, whatever
  an aborted pour would hold: the first command after a restart is bumpless.
- Every cycle of a running Tilt or Pour job first goes to an
  :class:`~slosh_controller.direction_check.AgainstCommandCheck` (the measured tank error and
  rate): when the tank moves against the command (a joint map with a wrong sign), the job is
  aborted as stale state aborts it, with the reason
  :data:`~slosh_controller.direction_check.AGAINST_COMMAND`, logged as an error.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from slosh_controller.direction_check import AGAINST_COMMAND, AgainstCommandCheck
from slosh_controller.law import ControlCycle
from slosh_controller.parameters import ControllerSettings
from slosh_controller.pour_action import PourOutcome, PourPhase
from slosh_controller.tilt_action import (
    TiltOutcome,
    TiltPhase,
    fast_hold_reference,
)
from slosh_model.parameters import ModelConfig

SUCCEEDED, ABORTED, CANCELED = 'succeeded', 'aborted', 'canceled'


class Feedback(Protocol):
    """Where a running job's feedback goes (the goal handle's ``publish_feedback``)."""

    def __call__(self, phase_time: float, tank_angle: float, tank_error: float,
                 max_abs_force: list[float]) -> None:
        """Publish one feedback message (a Pour job's: poured, flow rate, tank angle)."""


Outcome = TiltOutcome | PourOutcome


@dataclass
class Job:
    """A checked Tilt goal, or a designed pour: ``finish`` receives (status, outcome) once."""

    request: Any
    """TiltRequest, or the PourRequest of ``pour``."""
    label: str
    finish_callback: Callable[[str, Outcome], None]
    feedback: Feedback
    key: Any = None
    """What the action side names the goal by (its goal handle)."""
    cancel_requested: bool = False
    pour: PourPhase | None = None
    """The designed pour phase of a Pour job."""
    done: bool = field(default=False, init=False)

    def finish(self, status: str, outcome: Outcome) -> None:
        """Hand the outcome over, once."""
        if not self.done:
            self.done = True
            self.finish_callback(status, outcome)


def no_phase_outcome(message: str) -> TiltOutcome:
    """Build the outcome of a goal that never ran a phase."""
    return TiltOutcome(success=False, message=message, max_abs_tank_angle=0.0,
                       max_abs_generalized_force=(0.0, 0.0, 0.0), torque_limits_held=True,
                       final_tank_error=math.nan, settle_time=math.inf)


class TiltSupervisor:
    """Runs Tilt goals on a :class:`ControlCycle`; see the module docstring."""

    def __init__(self, law: ControlCycle, config: ModelConfig,
                 settings: Callable[[], ControllerSettings],
                 log: Callable[[str], None] = lambda message: None,
                 clock: Callable[[], float] = time.monotonic,
                 on_volume: Callable[[float], None] = lambda volume: None,
                 log_error: Callable[[str], None] | None = None) -> None:
        self._law, self.config, self._settings = law, config, settings
        """The controller model in force (a new level or the volume left after a pour is set
        here, once): the node and its Tilt and Pour servers read it from here."""
        self._log, self._clock, self.on_volume = log, clock, on_volume
        """Receives the estimated volume left when a pour ends."""
        self._log_error = log if log_error is None else log_error
        """Where a job's safety abort is reported (``log`` unless given)."""
        self._direction = AgainstCommandCheck()
        self._grid = 1e-3
        self._lock = threading.Lock()
        self._pending: Job | None = None
        self.job: Job | None = None
        """The running job."""
        self.phase: TiltPhase | PourPhase | None = None
        self._holding = False
        self._hold_tank: float | None = None
        """q_t of the next hold instead of the pose's (after an aborted pour)."""
        self._time_base_ns = 0
        self._last_feedback = -math.inf

    @property
    def busy(self) -> bool:
        """True while a goal waits or runs."""
        return self._pending is not None or self.job is not None

    @property
    def pouring(self) -> bool:
        """True while a Pour goal waits or runs."""
        return any(job is not None and job.pour is not None
                   for job in (self._pending, self.job))

    # -- action side -------------------------------------------------------------------------
    def submit(self, job: Job) -> None:
        """Hand ``job`` to the control side; a job still waiting is preempted."""
        with self._lock:
            previous, self._pending = self._pending, job
        if previous is not None:
            previous.finish(ABORTED, no_phase_outcome(f'preempted by {job.label} before it '
                                                      'started'))

    def cancel(self, key: Any) -> None:
        """Request the cancel of the waiting or running job named ``key``."""
        with self._lock:
            for job in (self._pending, self.job):
                if job is not None and job.key is key:
                    job.cancel_requested = True

    # -- control side ------------------------------------------------------------------------
    def begin_cycle(self, stamp_ns: int, q_bar: tuple[float, float, float],
                    period: float) -> float:
        """Start, cancel or hold before this cycle's law; return its phase time (s)."""
        if self._pending is not None:
            self._start_pending(stamp_ns, q_bar, period)
        job = self.job
        if job is not None and job.cancel_requested:
            if job.pour is not None:
                job.pour.cancel()
            else:
                self._end(CANCELED, self.phase.outcome(False, 'canceled: holding the pose'))
        if self.job is None and not self._holding:
            hold = q_bar if self._hold_tank is None else (q_bar[0], q_bar[1], self._hold_tank)
            self._law.start(fast_hold_reference(hold), 1.0, 0.0, reset=False)
            self._holding, self._time_base_ns, self._hold_tank = True, stamp_ns, None
        return (stamp_ns - self._time_base_ns) * 1e-9

    def end_cycle(self, phase_time: float, q_bar: tuple[float, float, float],
                  q_bar_dot: tuple[float, float, float], dt: float,
                  law_torque: bool = True) -> None:
        """Account the law's output of this cycle to the running job, if any.

        ``law_torque``: the interval before this state ran on the law's torque (no gap of
        states, and the driver's echo agrees; ``direction_check``).
        """
        phase = self.phase
        if phase is None:
            return
        check, law = self._direction, self._law
        tank_error = float(law.tracking_error[2])
        if check.update(phase_time, tank_error, q_bar_dot[2],
                        float(law.output['tank_acceleration']), law_torque):
            self._log_error(f'{self.job.label} ({self.job.request.name}): {AGAINST_COMMAND} '
                            f'(q_t = {q_bar[2]:.4f} rad, e_t = {tank_error:.4f} rad, dq_t = '
                            f'{q_bar_dot[2]:.4f} rad/s, acceleration residual '
                            f'{check.residual:.3g} rad/s^2 at {phase_time:.3f} s)')
            self.abort(AGAINST_COMMAND)
            return
        if isinstance(phase, PourPhase):
            self._pour_cycle(phase, phase_time, q_bar, q_bar_dot, dt)
            return
        outcome = phase.update(phase_time, q_bar[2], q_bar_dot[2], tank_error,
                               law.demanded_force, law.saturated, law.motor_saturated)
        if outcome is not None:
            self._end(SUCCEEDED if outcome.success else ABORTED, outcome)
            return
        now = self._clock()
        if now - self._last_feedback >= self._settings().feedback_period:
            self._last_feedback = now
            self.job.feedback(phase_time, phase.tank_angle, tank_error,
                              list(phase.max_abs_force))

    def _pour_cycle(self, phase: PourPhase, phase_time: float,
                    q_bar: tuple[float, float, float], q_bar_dot: tuple[float, float, float],
                    dt: float) -> None:
        outcome = phase.update(phase_time, q_bar, q_bar_dot, dt)
        if phase.estimator.model_changed:  # the law's model follows the volume left
            phase.estimator.model_changed = False
            self._law.use_system(phase.estimator.coefficients)
        if phase.reference_changed:
            phase.reference_changed = False
            reference = phase.reference()
            self._law.start(reference, self._grid, reference.tank.horizon, reset=False)
            self._log(f'{self.job.label}: cut-off at {phase_time:.3f} s, '
                      f'{phase.estimator.poured:.6g} m^3 poured (estimate)'
                      + (f': {phase.reason}' if phase.reason else ''))
        if outcome is not None:
            self._end(CANCELED if phase.canceled else
                      SUCCEEDED if outcome.success else ABORTED, outcome)
            return
        now = self._clock()
        if now - self._last_feedback >= self._settings().feedback_period:
            self._last_feedback = now
            estimator = phase.estimator
            self.job.feedback(estimator.poured, estimator.flow_rate, phase.tank_angle)

    def abort(self, message: str) -> None:
        """End the running job (stale state); the next cycle captures a new hold.

        An aborted pour's hold puts the tank below the onset of the volume left (the pose
        may be pouring): the flow stops when the states come back.
        """
        if self.job is not None:
            pour = self.job.pour
            if pour is not None:
                self._hold_tank = pour.plan.end_angle_for(max(pour.estimator.remaining, 1e-9))
            self._end(ABORTED, self.phase.outcome(False, message))
        self._holding = False

    def stop(self, message: str) -> None:
        """End the waiting and the running job; the next cycle holds the pose it measures."""
        with self._lock:
            waiting, self._pending = self._pending, None
        if waiting is not None:
            waiting.finish(ABORTED, no_phase_outcome(message))
        self.abort(message)
        self._hold_tank = None

    def _start_pending(self, stamp_ns: int, q_bar: tuple[float, float, float],
                       period: float) -> None:
        with self._lock:
            job, self._pending = self._pending, None
        if job is None:
            return
        if job.cancel_requested:
            job.finish(CANCELED, no_phase_outcome('canceled before it started'))
            return
        if self.job is not None:
            self._end(ABORTED, self.phase.outcome(False, f'preempted by {job.label}'))
        grid = self._grid = round(period * 1e9) * 1e-9
        self._direction = AgainstCommandCheck()
        if job.pour is not None:
            reference = job.pour.reference()
            self._law.start(reference, grid, reference.tank.horizon, reset=False)
            self.job, self.phase, self._holding = job, job.pour, False
            self._time_base_ns, self._last_feedback = stamp_ns, -math.inf
            self._log(f'{job.label}: pour of {job.request.volume:.6g} m^3 at '
                      f'{job.request.flow_rate:.4g} m^3/s started at stamp {stamp_ns} ns')
            return
        s = self._settings()
        try:
            reference = job.request.start(q_bar, self.config, grid, s.tank_loop())
        except ValueError as error:
            job.finish(ABORTED, no_phase_outcome(f'invalid goal: {error}'))
            return
        self._law.start(reference, grid, max(job.request.duration, reference.tank.horizon))
        self.job, self._holding, self._time_base_ns = job, False, stamp_ns
        self.phase = TiltPhase(job.request, stamp_ns, s.settle_tolerance,
                               s.settle_rate_tolerance, s.settle_dwell,
                               motion_end=reference.tank.motion_end)
        self._last_feedback = -math.inf
        self._log(f'{job.label}: {job.request.name} tilt to q_t = {job.request.target:.4f} '
                  f'rad ({job.request.tank_reference} reference) started at stamp {stamp_ns} ns')

    def _end(self, status: str, outcome: Outcome) -> None:
        """End the running job; after a success (or any pour) its law runs on as the hold."""
        job = self.job
        self._holding = status == SUCCEEDED or job.pour is not None
        self.job = self.phase = None
        self._log(f'{job.label} {status}: {outcome.message}')
        if job.pour is not None:
            self.on_volume(job.pour.estimator.remaining)
        job.finish(status, outcome)


__all__ = ['ABORTED', 'CANCELED', 'SUCCEEDED', 'Feedback', 'Job', 'TiltSupervisor',
           'no_phase_outcome']
