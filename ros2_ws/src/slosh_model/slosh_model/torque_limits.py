r"""The rule that derives ``design.torque_limits`` from the description's own motions.

docs/DYNAMICS.md, "Torque limits from the description's motions". The limits bound the
generalized forces u that eq. (3) demands, so the rule evaluates eq. (3)'s model,
``u = D-bar(q_bar) q_bar'' + C-bar(q_bar, q_bar') q_bar' + G-bar(q_bar)``
(:func:`slosh_model.dynamics.arm_tank_inverse_dynamics`), along the three motions every
description defines, with the arm exactly on its path and the tank on the *nominal tilt*:

- the forward tilt: the grasp point on ``grasp_path`` (Section IV's quintic), the tank from
  Section IV's initial angle and rate to ``-eta_c``;
- the backward tilt: the arm holding at the path's end, the tank from rest at ``-eta_c``
  to 0;
- the tuning run: Section III's arm motion (``initial_values.tuning``), the tank from the
  tuning run's initial offset and rate to ``-eta_c``.

The nominal tilt is the tank row of eqs. (3)-(4) with an exact model, commanded by the
paper's step and run with the description's ``k1``, ``k2`` and ``paper_gains``
(:func:`nominal_tank_tilt`): what the controller does with its default gains. The peak
``|u_i|`` over the motions and their end poses at rest is the *need* ``n``; the limits are
``u_p = s n`` with the safety factor ``s`` (:data:`TORQUE_SAFETY_FACTOR`), which leaves room
for gains faster than the paper's, the liquid's reaction and a detuned plant. With motor
limits m on ``tau = (u1 + u3, u2 + u3, u3)`` the factor is lowered to what the motors allow
(:func:`limits_within_motors`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import expm

from slosh_model.dynamics import arm_tank_inverse_dynamics
from slosh_model.joint_space import motor_torques
from slosh_model.kinematics import inverse_kinematics
from slosh_model.parameters import GraspPath, InitialValues, PouringSystem
from slosh_model.trajectories import ArmTrajectory, GraspLine, HoldPosition, tuning_trajectory

TORQUE_SAFETY_FACTOR = 2.0
"""s: the limits are s times the need of the nominal motions (docs/DYNAMICS.md)."""

NOMINAL_TILT_SETTLING = 8.0
"""s after the arm stops that the motions are evaluated: the paper's gains settle eta within
8.4 s of a 2 s arm motion; afterwards the tank only creeps onto its target, and the end poses
at rest close the bound."""

NOMINAL_TILT_DT = 2e-3
"""s: grid of the nominal motions (the step's peak acceleration is at t = 0, on the grid)."""


@dataclass(frozen=True)
class NominalTankLoop:
    """The tank row of eqs. (3)-(4) with an exact model: ``q_t'' = v_3``.

    ``v_3 = -k1 q_t' - k2 q_t + k2 w_3`` and ``w_3 = f1 e + f2 e' + f3 z``, ``e = q_c - q_t``,
    ``z' = e``; for a step command ``q_c`` (``q_c' = 0``) the state ``x = (q_t, q_t', z)`` obeys
    ``x' = A x + b q_c`` with

        A = [[0, 1, 0], [-k2 (1 + f1), -(k1 + k2 f2), k2 f3], [-1, 0, 0]],
        b = (0, k2 f1, 1).
    """

    k1: float
    k2: float
    gains: tuple[float, float, float]
    """(f1, f2, f3) = (p, d, i) of eq. (4)."""

    @property
    def matrix(self) -> np.ndarray:
        """A, (3, 3)."""
        f1, f2, f3 = self.gains
        return np.array([[0.0, 1.0, 0.0],
                         [-self.k2 * (1.0 + f1), -(self.k1 + self.k2 * f2), self.k2 * f3],
                         [-1.0, 0.0, 0.0]])

    @property
    def input_vector(self) -> np.ndarray:
        """b, (3,)."""
        return np.array([0.0, self.k2 * self.gains[0], 1.0])

    @property
    def augmented_matrix(self) -> np.ndarray:
        """[[A, b], [0, 0]], (4, 4): the command as a fourth, constant state."""
        augmented = np.zeros((4, 4))
        augmented[:3, :3] = self.matrix
        augmented[:3, 3] = self.input_vector
        return augmented

    @property
    def stable(self) -> bool:
        """Routh-Hurwitz on ``s^3 + (k1 + k2 f2) s^2 + k2 (1 + f1) s + k2 f3``.

        With ``f3 = 0`` the integral decouples (its pole at 0 moves nothing): the tank's own
        second-order loop must be stable.
        """
        f1, f2, f3 = self.gains
        a2, a1, a0 = self.k1 + self.k2 * f2, self.k2 * (1.0 + f1), self.k2 * f3
        if f3 == 0.0:
            return a2 > 0.0 and a1 > 0.0
        return a2 > 0.0 and a0 > 0.0 and a2 * a1 > a0


def nominal_tank_tilt(loop: NominalTankLoop, start: float, start_rate: float, target: float,
                      t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tank angle, rate and acceleration of the step response of ``loop`` on the grid ``t``.

    From ``(q_t, q_t') = (start, start_rate)`` with the integral at 0 (eq. (4) integrates from
    each phase's start), commanded to ``target`` from ``t = 0``. The grid is uniform from 0;
    the states are exact: with the command as a fourth, constant state,
    ``y = (q_t, q_t', z, q_c)`` and ``y[n] = Phi^n y[0]``,
    ``Phi = expm([[A, b], [0, 0]] dt)`` (:func:`_matrix_powers`).

    Returns
    -------
    q_t, q_t', q_t'' : arrays like ``t``, rad, rad/s, rad/s^2.
    """
    transition = _transition(loop, float(t[1] - t[0]))
    states = _matrix_powers(transition, len(t)) @ np.array([start, start_rate, 0.0, target])
    return states[:, 0], states[:, 1], states @ loop.augmented_matrix[1]


@lru_cache(maxsize=16)
def _transition(loop: NominalTankLoop, dt: float) -> np.ndarray:
    """Phi = expm([[A, b], [0, 0]] dt), read-only (the three motions of a need share it)."""
    transition = expm(loop.augmented_matrix * dt)
    transition.setflags(write=False)
    return transition


def _matrix_powers(matrix: np.ndarray, count: int) -> np.ndarray:
    """``matrix^n`` for n = 0 .. count - 1, (count, k, k): about 2 sqrt(count) products.

    ``n = m B + j`` with ``B = ceil(sqrt(count))``: ``matrix^n = (matrix^B)^m matrix^j``.
    """
    block = math.isqrt(count - 1) + 1
    small = [np.eye(len(matrix))]
    for _ in range(block - 1):
        small.append(matrix @ small[-1])
    stride = matrix @ small[-1]
    large = [np.eye(len(matrix))]
    for _ in range((count - 1) // block):
        large.append(stride @ large[-1])
    powers = np.asarray(large)[:, None] @ np.asarray(small)[None]
    return powers.reshape(-1, *matrix.shape)[:count]


def torque_need(system: PouringSystem, loop: NominalTankLoop, critical_angle: float,
                grasp_path: GraspPath, initial_values: InitialValues) -> np.ndarray:
    """Peak ``|u_i|`` of eq. (3)'s model along the description's motions (module docstring).

    Returns
    -------
    (3,) array, N m: the need ``n``.
    """
    end_pose = tuple(inverse_kinematics(np.asarray(grasp_path.end), system))
    tuning = tuning_trajectory(initial_values)
    motions: tuple[tuple[ArmTrajectory, float, float, float, float], ...] = (
        (GraspLine(grasp_path.start, grasp_path.end, grasp_path.duration, system),
         grasp_path.duration, initial_values.section_iv_q[2],
         initial_values.section_iv_q_dot[2], -critical_angle),
        (HoldPosition(end_pose), 0.0, -critical_angle, 0.0, 0.0),
        (tuning, tuning.duration,
         -critical_angle + initial_values.tuning_tank_offset_fraction * critical_angle,
         initial_values.tuning_tank_rate, -critical_angle),
    )
    need = np.zeros(3)
    for arm, duration, start, start_rate, target in motions:
        t = np.arange(0.0, duration + NOMINAL_TILT_SETTLING + 0.5 * NOMINAL_TILT_DT,
                      NOMINAL_TILT_DT)
        reference = arm(t)
        tank = nominal_tank_tilt(loop, start, start_rate, target, t)
        q_bar, rate, acceleration = (np.column_stack([arm_part, tank_part])
                                     for arm_part, tank_part in zip(
                                         (reference.position, reference.velocity,
                                          reference.acceleration), tank))
        at_rest = np.append(reference.position[-1], target)[None]
        u = np.concatenate([arm_tank_inverse_dynamics(q_bar, rate, acceleration, system),
                            arm_tank_inverse_dynamics(at_rest, np.zeros((1, 3)),
                                                      np.zeros((1, 3)), system)])
        need = np.maximum(need, np.abs(u).max(axis=0))
    return need


def motor_factors(need: np.ndarray, motor_limits: np.ndarray) -> np.ndarray:
    """Per joint, how many times the motor holds the need: ``m_i / tau_i(n)``, (3,).

    ``tau(n) = (n1 + n3, n2 + n3, n3)`` is what the smallest u box that covers the need asks
    of each motor; a factor below 1 means no box within the motors covers it.
    """
    needed = motor_torques(np.asarray(need, dtype=float))
    with np.errstate(divide='ignore'):
        return np.where(needed > 0.0, np.asarray(motor_limits, dtype=float) / needed, np.inf)


def limits_within_motors(need: np.ndarray, motor_limits: np.ndarray,
                         safety_factor: float = TORQUE_SAFETY_FACTOR) -> np.ndarray:
    r"""Fit the u box of the need into the motors: the largest common factor, then the rest.

    .. math:: \lambda = \min(s, \min_i m_i / \tau_i(n)), \quad u_{p,3} = \lambda n_3,
              \quad u_{p,i} = \min(s n_i, m_i - u_{p,3}),\ i = 1, 2

    so that ``u_p >= lambda n`` and ``tau(u_p) <= m``: every limit keeps at least the margin
    ``lambda`` over its need, the arm joints take what their motors leave beyond it (up to
    ``s``). The caller refuses ``lambda < 1`` (:func:`motor_factors`).

    Returns
    -------
    (3,) array, N m.
    """
    need = np.asarray(need, dtype=float)
    motor_limits = np.asarray(motor_limits, dtype=float)
    factor = min(safety_factor, float(motor_factors(need, motor_limits).min()))
    tank = min(factor * need[2], motor_limits[2])
    arm = np.minimum(safety_factor * need[:2], motor_limits[:2] - tank)
    return np.append(arm, tank)
