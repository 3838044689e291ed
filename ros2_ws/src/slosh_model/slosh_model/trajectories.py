"""Desired arm trajectories: Section IV's grasp-point line and Section III's quadratics.

Every trajectory maps time (s, any array shape) to a :class:`JointReference` for (q1, q2).
Before its start a trajectory holds its initial value; after its end, its final value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from slosh_model.kinematics import inverse_kinematics, joint_rates
from slosh_model.parameters import InitialValues, PouringSystem


@dataclass(frozen=True)
class JointReference:
    """Desired (q1, q2) with rates: arrays of shape (..., 2) in rad, rad/s, rad/s^2."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class ArmTrajectory(Protocol):
    """Anything that gives the desired arm motion at time t."""

    def __call__(self, t: np.ndarray | float) -> JointReference:
        """Desired (q1, q2) and rates at t (s)."""


def quintic_blend(t: np.ndarray | float, duration: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest blend sigma(t) = 10 s^3 - 15 s^4 + 6 s^5, s = t / duration, clipped.

    Section IV's ``alpha(t) = (3 t^5 - 15 t^4 + 20 t^3) / 8`` equals ``2 sigma(t)`` for a
    duration of 2 s; its ``0.5 alpha`` is this sigma.

    Returns
    -------
    sigma, dsigma/dt, d2sigma/dt2 — arrays like t.
    """
    s = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)
    inside = (np.asarray(t) > 0.0) & (np.asarray(t) < duration)
    sigma = s ** 3 * (10.0 + s * (-15.0 + 6.0 * s))
    sigma_dot = np.where(inside, 30.0 * s ** 2 * (1.0 - s) ** 2 / duration, 0.0)
    sigma_ddot = np.where(inside, 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / duration ** 2, 0.0)
    return sigma, sigma_dot, sigma_ddot


@dataclass(frozen=True)
class GraspLine:
    """Straight grasp-point path from ``start`` to ``end`` (m) in ``duration`` s, Section IV.

    The joint references follow by inverse kinematics on the branch through (pi/2, -pi/2).
    """

    start: tuple[float, float]
    end: tuple[float, float]
    duration: float
    system: PouringSystem

    def __post_init__(self) -> None:
        """Check the path is finite and reachable."""
        values = np.array([*self.start, *self.end, self.duration], dtype=float)
        if values.shape != (5,) or not np.all(np.isfinite(values)):
            raise ValueError('GraspLine: start and end must be finite (x, y) pairs')
        if self.duration <= 0.0:
            raise ValueError(f'GraspLine.duration must be > 0 s, got {self.duration}')
        inverse_kinematics(np.array([self.start, self.end]), self.system)

    def point(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Grasp point (x, y), its velocity and acceleration at t: arrays (..., 2)."""
        sigma, sigma_dot, sigma_ddot = quintic_blend(t, self.duration)
        start = np.asarray(self.start)
        span = np.asarray(self.end) - start
        return (start + sigma[..., None] * span, sigma_dot[..., None] * span,
                sigma_ddot[..., None] * span)

    def __call__(self, t: np.ndarray | float) -> JointReference:
        """Joint references (q1, q2) along the line at t."""
        point, point_rate, point_acceleration = self.point(t)
        position = inverse_kinematics(point, self.system)
        velocity, acceleration = joint_rates(position, point_rate, point_acceleration,
                                             self.system)
        return JointReference(position, velocity, acceleration)


@dataclass(frozen=True)
class HoldPosition:
    """Hold (q1, q2) constant."""

    position: tuple[float, float]

    def __call__(self, t: np.ndarray | float) -> JointReference:
        """Return the held position with zero rates, shaped like t."""
        shape = np.shape(t) + (2,)
        position = np.broadcast_to(np.asarray(self.position, dtype=float), shape).copy()
        return JointReference(position, np.zeros(shape), np.zeros(shape))


@dataclass(frozen=True)
class QuadraticRestToRest:
    """Section III's piecewise-quadratic rest-to-rest joint motion from ``start`` to ``end``.

    With ``s = t / duration``: ``sigma = 2 s^2`` on [0, 1/2] and ``1 - 2 (1 - s)^2`` on
    [1/2, 1] (constant acceleration, then constant deceleration); ``q_d = start + sigma
    (end - start)``, held at the end values after ``duration`` and at the start before 0.
    """

    start: tuple[float, float]
    end: tuple[float, float]
    duration: float = 2.0

    def __call__(self, t: np.ndarray | float) -> JointReference:
        """Joint references (q1, q2) at t."""
        time = np.asarray(t, dtype=float)
        s = np.clip(time / self.duration, 0.0, 1.0)
        moving = (time >= 0.0) & (time <= self.duration)
        accelerating = s <= 0.5
        sigma = np.where(accelerating, 2.0 * s ** 2, 1.0 - 2.0 * (1.0 - s) ** 2)
        rate = np.where(accelerating, 4.0 * s, 4.0 * (1.0 - s)) / self.duration
        curvature = np.where(accelerating, 4.0, -4.0) / self.duration ** 2
        start = np.asarray(self.start, dtype=float)
        span = np.asarray(self.end, dtype=float) - start
        position = start + sigma[..., None] * span
        velocity = np.where(moving, rate, 0.0)[..., None] * span
        acceleration = np.where(moving & (s < 1.0), curvature, 0.0)[..., None] * span
        return JointReference(position, velocity, acceleration)


def tuning_trajectory(values: InitialValues) -> QuadraticRestToRest:
    """Build the tuning run's arm references of a description (``initial_values.tuning``)."""
    return QuadraticRestToRest(start=values.tuning_arm_start, end=values.tuning_arm_end)


SECTION_III_TUNING = QuadraticRestToRest(start=(0.25 * math.pi, -0.2 * math.pi),
                                         end=(0.5 * math.pi, 0.0))
"""Section III's references: ``q_d1 = 0.125 pi (t^2 + 2)``, ``q_d2 = 0.1 pi (t^2 - 2)`` on
[0, 1]; ``q_d1 = 0.125 pi (-t^2 + 4 t)``, ``q_d2 = 0.1 pi (-t^2 + 4 t - 4)`` on [1, 2]."""


def paper_tuning_trajectory(t: np.ndarray | float) -> JointReference:
    """Section III's piecewise-quadratic arm references used to tune the PID.

    ``q_d1 = 0.125 pi (t^2 + 2)`` and ``q_d2 = 0.1 pi (t^2 - 2)`` on [0, 1];
    ``q_d1 = 0.125 pi (-t^2 + 4 t)`` and ``q_d2 = 0.1 pi (-t^2 + 4 t - 4)`` on [1, 2];
    held at the end values after 2 s (and at the start values before 0).
    """
    return SECTION_III_TUNING(t)


class TabulatedTrajectory:
    """A rest-to-rest trajectory evaluated once on the grid ``t_k = k dt``, looked up by index.

    The table covers [0, duration] with one vectorized evaluation, so grid times give exactly
    the trajectory's values; past ``duration`` the last row is held with zero rates (a
    rest-to-rest trajectory's own end); other times fall back to the trajectory itself. It
    keeps the 1 kHz loops from re-solving the inverse kinematics.

    Raises
    ------
    ValueError
        If the trajectory is not finite on the grid.
    """

    def __init__(self, trajectory: ArmTrajectory, dt: float, duration: float) -> None:
        """Tabulate ``trajectory`` on [0, duration] with step ``dt`` (s)."""
        self.trajectory = trajectory
        self.dt = dt
        self.duration = duration
        steps = int(math.ceil(duration / dt - 1e-9))
        self.times = np.arange(steps + 1) * dt
        self.table = trajectory(self.times)
        if not np.all(np.isfinite(self.table.position)):
            raise ValueError('trajectory: not finite on the grid (outside the workspace?)')
        self._final = JointReference(self.table.position[-1], np.zeros(2), np.zeros(2))

    def __call__(self, t: np.ndarray | float) -> JointReference:
        """Look up the reference at t (scalar or array)."""
        if isinstance(t, float | int):
            if t >= self.duration:
                return self._final
            index = round(t / self.dt)
            if abs(index * self.dt - t) <= 1e-9 * self.dt and 0 <= index < len(self.times):
                return JointReference(self.table.position[index], self.table.velocity[index],
                                      self.table.acceleration[index])
            return self.trajectory(t)
        index = np.rint(np.asarray(t, dtype=float) / self.dt).astype(int)
        if (np.all(np.abs(index * self.dt - t) <= 1e-9 * self.dt) and index.min(initial=0) >= 0
                and index.max(initial=0) < len(self.table.position)):
            return JointReference(self.table.position[index], self.table.velocity[index],
                                  self.table.acceleration[index])
        return self.trajectory(t)
