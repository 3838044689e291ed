"""The Tilt action's logic without ROS: goal defaults and checks, the phase, its outcome.

A goal (``slosh_msgs/action/Tilt``) becomes a :class:`TiltRequest` (:func:`resolve_request`,
which fills the defaults and raises ``ValueError`` naming the bad field). At the first valid
joint state after the goal was accepted, :meth:`TiltRequest.start` builds the phase's
:class:`~slosh_controller.law.PhaseReference` from that state, the same way
``closed_loop.forward_tilt`` / ``backward_tilt`` do offline, and a :class:`TiltPhase` then
watches every cycle until the goal ends.

Defaults (empty arrays / zeros, docs/INTERFACES.md):

- ``target_angle`` = ``-eta_c`` (forward) or ``0`` (backward);
- ``grasp_start`` = the grasp point of the phase's first state;
- ``grasp_end`` = Section IV's end point (forward) or hold the arm (backward);
- ``duration`` = 2 s (the grasp path's); ``timeout`` = the ``default_tilt_timeout`` parameter;
- ``tank_reference`` = the ``tank_reference`` parameter: ``"step"`` (the paper's) or ``"zvd"``,
  the model-designed reference of ``slosh_model.tank_reference``, designed at the phase's
  start from the measured q_t, the target, the model and the PID gains only.

Settle rule (:class:`TiltPhase`): the goal succeeds at the first cycle where, for at least
``dwell`` s of phase time without a break, the phase time is past the arm motion and the
desired tank motion (``motion_end``),
``|e_t| <= tolerance`` and ``|dq_t| <= rate_tolerance``. ``settle_time`` is the phase time
at which that unbroken run began. The goal fails at ``timeout`` s of phase time. Times are
plant times (JointState stamps), so lockstep runs end exactly like the offline loop.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from slosh_controller.law import PhaseReference, TankReference, hold_reference
from slosh_model.kinematics import grasp_point, inverse_kinematics
from slosh_model.parameters import ModelConfig
from slosh_model.tank_reference import (
    BACKWARD_SHAPING,
    FORWARD_SHAPING,
    TANK_REFERENCES,
    ShapedTankReference,
    ShapingParameters,
    TankLoop,
    design_tilt_reference,
)
from slosh_model.trajectories import GraspLine, JointReference, TabulatedTrajectory

FORWARD = 1
BACKWARD = 2
DIRECTION_NAMES = {FORWARD: 'forward', BACKWARD: 'backward'}
_TIME_EPSILON = 1e-9
"""s: stamps are in ns; a dwell of n periods must not miss by a rounding error."""


@dataclass(frozen=True)
class TiltRequest:
    """A checked Tilt goal with its defaults filled in (except the phase-start grasp point)."""

    direction: int
    target: float
    """q_t target, rad."""
    grasp_start: tuple[float, float] | None
    """m; None = the grasp point of the phase's first state."""
    grasp_end: tuple[float, float] | None
    """m; None = hold the arm where the phase starts."""
    duration: float
    """s of the arm motion."""
    timeout: float
    """s of phase time."""
    tank_reference: str = 'step'
    """One of TANK_REFERENCES."""
    shaping: ShapingParameters | None = None
    """The free parameters of a shaped reference (None with the step)."""

    @property
    def name(self) -> str:
        """'forward' or 'backward'."""
        return DIRECTION_NAMES[self.direction]

    def start(self, q_bar: np.ndarray, config: ModelConfig, grid: float,
              loop: TankLoop | None = None) -> PhaseReference:
        """Build the phase's references from its first state ``q_bar = [q1, q2, q_t]`` (rad).

        ``loop`` (the law's tank row and PID gains) is needed by a shaped tank reference,
        which is designed here from ``q_bar[2]``, the target and the model. A grasp
        line is tabulated on ``t_k = k grid`` over the arm motion (the inverse kinematics
        are solved once here, not per cycle); it holds its end afterwards.

        Raises
        ------
        ValueError
            If the path leaves the reachable workspace or the shaped reference cannot be
            designed (e.g. its offset exceeds the tilt).
        """
        tank = self.tank_command(float(q_bar[2]), config, loop)
        if self.grasp_end is None and self.grasp_start is None:
            return PhaseReference(FixedPose((float(q_bar[0]), float(q_bar[1]))), tank)
        start = self.grasp_start
        if start is None:
            point = grasp_point(q_bar[0], q_bar[1], config.system)
            start = (float(point[0]), float(point[1]))
        end = start if self.grasp_end is None else self.grasp_end
        line = GraspLine(start=start, end=end, duration=self.duration, system=config.system)
        return PhaseReference(TabulatedTrajectory(line, grid, self.duration), tank)

    def tank_command(self, start: float, config: ModelConfig, loop: TankLoop | None
                     ) -> TankReference | ShapedTankReference:
        """Build the tank command of the phase from the measured start angle ``start`` (rad)."""
        if self.shaping is None:
            return TankReference(target=self.target)
        if loop is None:
            raise ValueError(f'the {self.tank_reference!r} tank reference needs the PID gains')
        return design_tilt_reference(config.system, loop, start, self.target, self.shaping)


class FixedPose:
    """``HoldPosition`` for scalar times, with the reference built once (1 kHz path).

    Returns the same values as ``slosh_model.trajectories.HoldPosition(position)(t)`` for a
    scalar ``t``: the position with zero rates.
    """

    def __init__(self, position: tuple[float, float]) -> None:
        self.position = position
        self._reference = JointReference(np.array(position, dtype=float), np.zeros(2),
                                         np.zeros(2))

    def __call__(self, t: float) -> JointReference:
        """Return the held (q1, q2) (rad) with zero rates."""
        return self._reference


def fast_hold_reference(q_bar: np.ndarray) -> PhaseReference:
    """``law.hold_reference(q_bar)`` with a :class:`FixedPose` arm: same values, cheaper."""
    reference = hold_reference(q_bar)
    return PhaseReference(arm=FixedPose(reference.arm.position), tank=reference.tank,
                          tank_pid=reference.tank_pid)


def resolve_request(direction: int, target_angle: Sequence[float],
                    grasp_start: Sequence[float], grasp_end: Sequence[float], duration: float,
                    timeout: float, *, config: ModelConfig, default_timeout: float,
                    tank_reference: str = '', default_reference: str = 'step',
                    shaping: tuple[ShapingParameters, ShapingParameters] = (
                        FORWARD_SHAPING, BACKWARD_SHAPING)) -> TiltRequest:
    """Check a Tilt goal's fields and fill the defaults; raises ``ValueError`` naming the field.

    Parameters
    ----------
    direction : int — FORWARD (1) or BACKWARD (2).
    target_angle : [] or [q_t] (rad), finite, within (-pi/2, pi/2).
    grasp_start, grasp_end : [] or [x, y] (m), finite and reachable.
    duration : float, s — >= 0 (0 = the grasp path's 2 s).
    timeout : float, s — >= 0 (0 = ``default_timeout``); must exceed the duration.
    config : ModelConfig — Table I, the design constants and the grasp path.
    default_timeout : float, s.
    tank_reference : str — '' (= ``default_reference``) or one of TANK_REFERENCES.
    shaping : the shaped reference's free parameters (forward, backward).
    """
    if direction not in DIRECTION_NAMES:
        raise ValueError(f'direction must be FORWARD (1) or BACKWARD (2), got {direction}')
    reference = tank_reference or default_reference
    if reference not in TANK_REFERENCES:
        raise ValueError(f'tank_reference must be "" (the default) or one of '
                         f'{list(TANK_REFERENCES)}, got {tank_reference!r}')
    target = _optional(target_angle, 1, 'target_angle')
    start = _optional(grasp_start, 2, 'grasp_start')
    end = _optional(grasp_end, 2, 'grasp_end')
    for name, value in (('duration', duration), ('timeout', timeout)):
        if not math.isfinite(value) or value < 0.0:
            raise ValueError(f'{name} must be finite and >= 0 s (0 = default), got {value!r}')
    if target is not None and abs(target[0]) >= 0.5 * math.pi:
        raise ValueError(f'target_angle must lie within (-pi/2, pi/2) rad, got {target[0]!r}')
    for name, point in (('grasp_start', start), ('grasp_end', end)):
        if point is not None:
            try:
                inverse_kinematics(np.asarray(point), config.system)
            except ValueError:
                raise ValueError(f'{name} {list(point)} m is outside the reachable workspace '
                                 'of the arm') from None
    if direction == FORWARD:
        default_target = -config.design.critical_angle
        if end is None:
            end = tuple(float(v) for v in config.grasp_path.end)
    else:
        default_target = 0.0
    duration = duration or config.grasp_path.duration
    timeout = timeout or default_timeout
    if timeout <= duration:
        raise ValueError(f'timeout ({timeout:g} s) must exceed the arm motion\'s duration '
                         f'({duration:g} s)')
    return TiltRequest(direction=direction,
                       target=default_target if target is None else target[0],
                       grasp_start=start, grasp_end=end, duration=duration, timeout=timeout,
                       tank_reference=reference,
                       shaping=None if reference == 'step' else shaping[direction - 1])


def _optional(values: Sequence[float], length: int, name: str) -> tuple[float, ...] | None:
    values = tuple(float(v) for v in values)
    if not values:
        return None
    if len(values) != length:
        raise ValueError(f'{name} must be empty (default) or have {length} elements, '
                         f'got {len(values)}')
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f'{name} must be finite, got {list(values)}')
    return values


@dataclass(frozen=True)
class TiltOutcome:
    """How a goal ended (the fields of Tilt's result)."""

    success: bool
    message: str
    max_abs_tank_angle: float
    max_abs_generalized_force: tuple[float, float, float]
    torque_limits_held: bool
    final_tank_error: float
    settle_time: float
    """s of phase time; inf if the tank never settled."""


@dataclass
class TiltPhase:
    """One running Tilt phase: maxima, the settle rule and the timeout (module docstring)."""

    request: TiltRequest
    start_stamp_ns: int
    """Stamp of the phase's first joint state: phase time 0."""
    tolerance: float
    rate_tolerance: float
    dwell: float
    motion_end: float = 0.0
    """s of phase time at which the tank reference's desired motion is at rest."""
    max_abs_tank_angle: float = 0.0
    max_abs_force: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    torque_limits_held: bool = True
    tank_error: float = math.nan
    tank_angle: float = math.nan
    phase_time: float = 0.0
    cycles: int = 0
    _band_since: float | None = None

    def update(self, phase_time: float, tank_angle: float, tank_rate: float,
               tank_error: float, demanded_force: Sequence[float],
               saturated: Sequence[bool],
               motor_saturated: Sequence[bool] = (False, False, False)
               ) -> TiltOutcome | None:
        """Account one cycle; the outcome if the goal ends with it, else None.

        ``demanded_force`` is u of eq. (3) before saturation (N m), so the maxima show what
        the law asked for; ``saturated`` flags where it exceeded the limits, and
        ``motor_saturated`` where tau exceeded the motors' (either ends
        ``torque_limits_held``).
        """
        self.cycles += 1
        self.phase_time = phase_time
        self.tank_angle = tank_angle
        self.tank_error = tank_error
        self.max_abs_tank_angle = max(self.max_abs_tank_angle, abs(tank_angle))
        maxima = self.max_abs_force
        for index in range(3):
            value = abs(demanded_force[index])
            if value > maxima[index]:
                maxima[index] = value
        if (saturated[0] or saturated[1] or saturated[2] or motor_saturated[0]
                or motor_saturated[1] or motor_saturated[2]):
            self.torque_limits_held = False
        in_band = (phase_time >= max(self.request.duration, self.motion_end)
                   and abs(tank_error) <= self.tolerance
                   and abs(tank_rate) <= self.rate_tolerance)
        if not in_band:
            self._band_since = None
        elif self._band_since is None:
            self._band_since = phase_time
        if (self._band_since is not None
                and phase_time - self._band_since >= self.dwell - _TIME_EPSILON):
            return self.outcome(True, f'{self.request.name} tilt settled at '
                                      f'{self._band_since:.3f} s (|e_t| <= '
                                      f'{self.tolerance:g} rad)')
        if phase_time >= self.request.timeout:
            return self.outcome(False, f'{self.request.name} tilt timed out after '
                                       f'{self.request.timeout:g} s: |e_t| = '
                                       f'{abs(tank_error):.4g} rad not settled')
        return None

    def outcome(self, success: bool, message: str) -> TiltOutcome:
        """Return the result so far (also for cancel, preemption and stale state)."""
        settle = self._band_since if success and self._band_since is not None else math.inf
        return TiltOutcome(success=success, message=message,
                           max_abs_tank_angle=self.max_abs_tank_angle,
                           max_abs_generalized_force=tuple(self.max_abs_force),
                           torque_limits_held=self.torque_limits_held,
                           final_tank_error=self.tank_error, settle_time=settle)


__all__ = ['BACKWARD', 'FORWARD', 'FixedPose', 'TiltOutcome', 'TiltPhase',
           'TiltRequest', 'fast_hold_reference', 'resolve_request']
