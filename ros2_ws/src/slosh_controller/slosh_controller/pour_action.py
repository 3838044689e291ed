"""The Pour action's logic without ROS: the goal's checks, the designed phase, its outcome.

A goal (``slosh_msgs/action/Pour``) becomes a :class:`PourRequest`
(:func:`resolve_pour_request`: the defaults filled, ``ValueError`` naming the bad field).
:func:`design_pour` checks that the tank is at the lip and at rest and designs the pour
(:class:`slosh_model.pour_design.PourPlan`) from the measured state; that takes a fraction of
a second, so the action side does it before the control side starts the phase.
:class:`PourPhase` then runs every cycle: the volume estimate
(:class:`~slosh_controller.volume_estimator.VolumeEstimator`), the anticipated cut-off
(poured + predicted tail = V_cmd, evaluated every ``TAIL_PERIOD`` s of phase time), and the
end: the goal succeeds when the cut-off motion is at rest and the estimated flow has
stopped. A timeout or a cancel starts the cut-off at once (the flow must stop either way)
and ends the goal when it has.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from slosh_controller.law import PhaseReference
from slosh_controller.parameters import ControllerSettings
from slosh_controller.tilt_action import FixedPose
from slosh_controller.volume_estimator import LoadCellNoise, VolumeEstimator
from slosh_model.liquid import full_tank_weight, rest_volume
from slosh_model.parameters import ModelConfig
from slosh_model.pour_design import PourPlan, PourProfile
from slosh_model.tank_reference import TankLoop

POUR = 3
"""ControllerStatus.POUR: the phase of a running pour (after FORWARD = 1, BACKWARD = 2)."""
LIP_TOLERANCE = 0.03
"""rad: a pour starts only within this of q_t = -eta_c."""
REST_TOLERANCE = 0.05
"""rad/s: ... and with |dq_t| below this."""
TAIL_PERIOD = 0.01
"""s of phase time between two evaluations of the cut-off condition."""
FLOW_STOPPED = 1e-9
"""m^3/s: the estimated flow below which the pour has ended."""
TARE_SAMPLES = 200
"""Load-cell samples at rest averaged for the tare (0.2 s at 1 kHz)."""
SETTLE_WAIT = 3.0
"""s after the cut-off motion's end that the goal waits at most for the flow to stop."""


@dataclass(frozen=True)
class PourRequest:
    """A checked Pour goal with its defaults filled in."""

    volume: float
    """V_cmd, m^3."""
    flow_rate: float
    """Q_hold, m^3/s."""
    timeout: float
    """s of phase time."""
    contents: float
    """m^3 in the tank when the goal arrived (the controller's estimate)."""
    name: str = 'pour'
    direction: int = POUR


def resolve_pour_request(volume: float, flow_rate: float, timeout: float, *,
                         contents: float, default_flow_rate: float,
                         default_timeout: float) -> PourRequest:
    """Check a Pour goal's fields and fill the defaults; raises ``ValueError`` naming the field.

    ``volume`` in (0, contents), finite; ``flow_rate`` >= 0 (0 = ``default_flow_rate``);
    ``timeout`` >= 0 (0 = ``default_timeout``).
    """
    for name, value in (('volume', volume), ('flow_rate', flow_rate), ('timeout', timeout)):
        if not math.isfinite(value):
            raise ValueError(f'{name} must be finite, got {value!r}')
    if volume <= 0.0:
        raise ValueError(f'volume must be > 0 m^3, got {volume!r}')
    if volume >= contents:
        raise ValueError(f'volume {volume:.6g} m^3 is not less than the contents, '
                         f'{contents:.6g} m^3')
    for name, value in (('flow_rate', flow_rate), ('timeout', timeout)):
        if value < 0.0:
            raise ValueError(f'{name} must be >= 0 (0 = default), got {value!r}')
    return PourRequest(volume=volume, flow_rate=flow_rate or default_flow_rate,
                       timeout=timeout or default_timeout, contents=contents)


def design_pour(request: PourRequest, q_bar: tuple[float, float, float],
                q_bar_dot: tuple[float, float, float], config: ModelConfig,
                loop: TankLoop | None, dt: float = 1e-3) -> PourPlan:
    """Design the pour from the measured state; raises ``ValueError`` unless at the lip.

    ``config`` is the controller's model at the contents (its eta_c is the lip's angle).
    """
    lip = -config.design.critical_angle
    if abs(q_bar[2] - lip) > LIP_TOLERANCE or abs(q_bar_dot[2]) > REST_TOLERANCE:
        raise ValueError(f'the tank is not at rest at the lip: q_t = {q_bar[2]:.4f} rad, '
                         f'dq_t = {q_bar_dot[2]:.4f} rad/s (a pour starts within '
                         f'{LIP_TOLERANCE:g} rad of -eta_c = {lip:.4f} rad, |dq_t| <= '
                         f'{REST_TOLERANCE:g} rad/s: run the forward tilt first)')
    return PourPlan(config.system, request.contents, request.volume, float(q_bar[2]),
                    PourProfile(flow_rate=request.flow_rate), horizon=request.timeout,
                    loop=loop, dt=dt, arm=(float(q_bar[0]), float(q_bar[1])))


def prepare_pour(request: PourRequest, q_bar: tuple[float, float, float],
                 q_bar_dot: tuple[float, float, float], config: ModelConfig,
                 settings: ControllerSettings, period: float,
                 tare_weights: Sequence[float] = ()) -> PourPhase:
    """Design the pour and its estimator (model, or load cell: ``tare_weights`` N at rest).

    Raises ValueError if the tank is not at the lip or, with ``volume_feedback: load_cell``,
    fewer than :data:`TARE_SAMPLES` weights arrived to tare with.
    """
    plan = design_pour(request, q_bar, q_bar_dot, config, settings.tank_loop(), dt=period)
    plan.command()  # tabulate the hold's command now, not in the control cycle
    system = config.system
    if settings.volume_feedback != 'load_cell':
        estimator = VolumeEstimator(system, request.contents)
    elif len(tare_weights) < TARE_SAMPLES:
        raise ValueError(f'volume_feedback is load_cell but {len(tare_weights)} of '
                         f'{TARE_SAMPLES} load-cell samples arrived to tare with: enable '
                         'the load cell, or wait')
    else:
        noise = LoadCellNoise(weight=settings.load_cell_noise * full_tank_weight(system))
        tare = float(np.mean(tare_weights[-TARE_SAMPLES:]))
        estimator = VolumeEstimator(system, request.contents, noise=noise, tare=tare)
    return PourPhase(request, plan, estimator, arm=(float(q_bar[0]), float(q_bar[1])))


def warm_up_design(config: ModelConfig) -> None:
    """Design a small pour once: the first goal then loads no compiled kernel (~1 s)."""
    volume = contents(config)
    PourPlan(config.system, volume, 0.02 * volume, -config.design.critical_angle,
             PourProfile(), horizon=3.0)


def contents(config: ModelConfig) -> float:
    """Return the volume the controller's model holds (m^3)."""
    return rest_volume(config.system)


class TabulatedTankCommand:
    """A tank command (q_c, dq_c) tabulated on a grid; it holds its last value after it."""

    def __init__(self, t: np.ndarray, command: np.ndarray, rate: np.ndarray,
                 motion_end: float) -> None:
        self._t, self._command, self._rate = t, command, rate
        self.motion_end = motion_end
        """s of phase time at which the desired motion is at rest (inf before the cut-off)."""

    @property
    def horizon(self) -> float:
        """Phase time (s) of the table's last row."""
        return float(self._t[-1])

    def __call__(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """q_c (rad) and dq_c (rad/s) at phase time t."""
        return (np.interp(t, self._t, self._command),
                np.interp(t, self._t, self._rate, right=0.0))


@dataclass(frozen=True)
class PourOutcome:
    """How a pour ended (the fields of Pour's result)."""

    success: bool
    message: str
    estimated_poured_volume: float
    duration: float
    """s from the goal's start to the estimated end of the flow."""


@dataclass
class PourPhase:
    """One running pour: estimate, cut-off, end (module docstring)."""

    request: PourRequest
    plan: PourPlan
    estimator: VolumeEstimator
    arm: tuple[float, float]
    """(q1, q2) held during the pour, rad."""
    cutoff: float = math.inf
    """s of phase time at which the cut-off started (inf: not yet)."""
    reason: str = ''
    """Why the cut-off started early ('' = the volume was reached)."""
    end: float = math.nan
    """q_t at which the cut-off stops, rad: below the onset of what it leaves."""
    canceled: bool = False
    flow_end: float = 0.0
    phase_time: float = 0.0
    tank_angle: float = math.nan
    reference_changed: bool = field(default=False, init=False)
    """True once per cut-off: the supervisor installs :meth:`reference` again."""
    _next_check: float = 0.0

    def reference(self) -> PhaseReference:
        """Build the law's references now: the arm held, the tank on the designed command."""
        t, command, rate = self.plan.command(self.cutoff, self.end)
        end = self.cutoff + self.plan.cutoff_length if math.isfinite(self.cutoff) else math.inf
        return PhaseReference(FixedPose(self.arm), TabulatedTankCommand(t, command, rate, end))

    def update(self, phase_time: float, q_bar: tuple[float, float, float],
               q_bar_dot: tuple[float, float, float], dt: float) -> PourOutcome | None:
        """Account one cycle (after the law); the outcome if the goal ends with it."""
        self.phase_time, self.tank_angle = phase_time, q_bar[2]
        estimator = self.estimator
        estimator.predict(q_bar, q_bar_dot, dt)
        if estimator.flow_rate > FLOW_STOPPED:
            self.flow_end = phase_time
        if not math.isfinite(self.cutoff):
            if phase_time >= self.request.timeout:
                self.start_cutoff(phase_time, f'timed out after {self.request.timeout:g} s')
            elif phase_time >= self._next_check - 1e-9 and self._near_the_goal():
                self._next_check = phase_time + TAIL_PERIOD
                left = estimator.remaining - (self.request.volume - estimator.poured)
                end = self.plan.end_angle_for(left)
                tail = self.plan.tail(phase_time, estimator.remaining,
                                      estimator.discharge_scale, end)
                if estimator.poured + tail >= self.request.volume - (
                        0.5 * TAIL_PERIOD * estimator.flow_rate):
                    self.start_cutoff(phase_time, end=end)
            return None
        motion_end = self.cutoff + self.plan.cutoff_length
        stopped = estimator.flow_rate <= FLOW_STOPPED
        if phase_time >= motion_end and (stopped or phase_time >= motion_end + SETTLE_WAIT):
            return self.outcome()
        return None

    def _near_the_goal(self) -> bool:
        """Tell whether the tail can reach the goal yet: only then is it predicted.

        The tail is bounded by twice Q_hold over the cut-off's length.
        """
        bound = 2.0 * self.request.flow_rate * self.plan.cutoff_length
        return self.request.volume - self.estimator.poured <= bound

    def start_cutoff(self, phase_time: float, reason: str = '',
                     end: float | None = None) -> None:
        """Turn back now (once) to ``end``: the next cycle runs the cut-off's command.

        ``end`` defaults to below the onset of the volume left now (an early cut-off).
        """
        if math.isfinite(self.cutoff):
            return
        self.cutoff, self.reason = phase_time, reason
        self.end = self.plan.end_angle_for(self.estimator.remaining) if end is None else end
        self.reference_changed = True

    def cancel(self) -> None:
        """Cut off now (a cancel request); the goal ends canceled when the flow has stopped."""
        self.canceled = True
        self.start_cutoff(self.phase_time, 'canceled')

    def outcome(self, success: bool = True, message: str = '') -> PourOutcome:
        """Return the result so far: a success unless ``success`` is False or it cut off early.

        ``message`` replaces the composed one (an abort's reason).
        """
        poured = self.estimator.poured
        success = success and not self.reason
        if not message:
            error = (poured - self.request.volume) / self.request.volume
            state = 'poured' if success else f'{self.reason}: poured'
            message = (f'{state} {poured:.6g} m^3 of {self.request.volume:.6g} m^3 '
                       f'(estimate, {100.0 * error:+.2f} %), flow ended at '
                       f'{self.flow_end:.3f} s')
        return PourOutcome(success=success, message=message,
                           estimated_poured_volume=poured, duration=self.flow_end)


def no_pour_outcome(message: str) -> PourOutcome:
    """Build the outcome of a goal that never poured."""
    return PourOutcome(success=False, message=message, estimated_poured_volume=0.0,
                       duration=0.0)


__all__ = ['POUR', 'PourOutcome', 'PourPhase', 'PourRequest', 'TabulatedTankCommand',
           'TARE_SAMPLES', 'contents', 'design_pour', 'no_pour_outcome',
           'prepare_pour', 'warm_up_design',
           'resolve_pour_request']
