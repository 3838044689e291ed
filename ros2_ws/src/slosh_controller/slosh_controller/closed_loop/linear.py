"""The linearized closed loop of eqs. (5)-(6), augmented with the PID integral.

States ``x = [e1, e2, dq_t, q_p, de1, de2, d(dq_t), dq_p]`` (``e_i = q_i - q_{d,i}``,
``dq_t = q_t - q_t0``) and input ``r = w_3 - w_30`` with ``w_30 = q_t0``, around the
operating point ``q_t0`` (default ``-eta_c``, eq. (10)) with the liquid level and all rates 0.

Two models (docs/CONVENTIONS.md):

- ``'locked'`` (default): the arm is held exactly on its trajectory. The tank/pendulum rows
  come from rows 3-4 of eq. (1) with ``d2q_1 = d2q_2 = 0``,
  ``D33 (d2q_t - v3) + D34 d2q_p = 0`` and ``D43 d2q_t + D44 d2q_p + G4 = tau_c``, so they do
  not depend on the arm configuration, and A has exactly the zero blocks of (6a). The arm
  rows carry the coupling ``-(D-bar^{-1} D_{1:3,4})_{1,2} d2q_p`` at ``arm_configuration``.
- ``'full'``: the Jacobian of the whole closed loop at ``arm_configuration``: every row uses
  ``d2q_bar = v - D-bar^{-1} D_{1:3,4} d2q_p`` and the pendulum row with the arm's reaction.

Both are exact at the operating point: u - G vanishes there, so D's derivatives drop out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from slosh_controller.law import PidGains
from slosh_model.description import load_config
from slosh_model.dynamics import chain_coefficients, mass_matrix
from slosh_model.parameters import ModelConfig

LinearModel = Literal['locked', 'full']
LINEAR_MODELS: tuple[str, ...] = ('locked', 'full')

TANK, LIQUID = 2, 3
"""Indices of delta q_t and q_p in the 8-state vector (rates at +4)."""

DEFAULT_ARM_CONFIGURATION = (0.25 * np.pi, -0.2 * np.pi)
"""(q1, q2) at the start of Section III's tuning trajectory, rad."""


@dataclass(frozen=True)
class LinearClosedLoop:
    """Eqs. (5)-(6): ``dx/dt = A x + B r`` around the operating point ``q_t0``."""

    A: np.ndarray
    """(8, 8)."""
    B: np.ndarray
    """(8,)."""
    operating_point: float
    """q_t0, rad."""
    model: str
    k1: float
    k2: float

    def augmented(self, gains: PidGains, tank_command: float | None = None) -> np.ndarray:
        """Build the closed loop with eq. (4), states ``[x, z, 1]``: (..., 10, 10).

        Gains may be batched.

        ``z`` is the integral of ``e_t = q_dt - q_t`` (starting at 0) and the constant state
        carries the offsets: ``r = f1 e_t + f2 de_t + f3 z - q_t0`` with
        ``e_t = (q_dt - q_t0) - dq_t``. ``tank_command`` q_dt defaults to q_t0.
        """
        command_offset = 0.0 if tank_command is None else tank_command - self.operating_point
        p, i, d = (np.asarray(value, dtype=float) for value in (gains.p, gains.i, gains.d))
        shape = np.broadcast_shapes(p.shape, i.shape, d.shape)
        gain_row = np.zeros(shape + (10,))
        gain_row[..., TANK] = -p
        gain_row[..., TANK + 4] = -d
        gain_row[..., 8] = i
        gain_row[..., 9] = p * command_offset - self.operating_point
        matrix = np.zeros(shape + (10, 10))
        matrix[..., :8, :8] = self.A
        matrix[..., :8, :] += self.B[:, None] * gain_row[..., None, :]
        matrix[..., 8, TANK] = -1.0
        matrix[..., 8, 9] = command_offset
        return matrix

    def poles(self, gains: PidGains) -> np.ndarray:
        """Closed-loop poles with eq. (4): eigenvalues of the 9x9 block, (..., 9)."""
        return np.linalg.eigvals(self.augmented(gains)[..., :9, :9])

    def tank_liquid_poles(self, gains: PidGains) -> np.ndarray:
        """Poles of the tank/pendulum/integral subsystem only, (..., 5).

        In the locked model these are all poles except the arm's ``s^2 + k1 s + k2``.
        """
        indices = [TANK, LIQUID, TANK + 4, LIQUID + 4, 8]
        block = self.augmented(gains)[..., indices, :][..., :, indices]
        return np.linalg.eigvals(block)


def linearize(config: ModelConfig | None = None, *, model: LinearModel = 'locked',
              operating_point: float | None = None,
              arm_configuration: tuple[float, float] = DEFAULT_ARM_CONFIGURATION,
              k1: float | None = None, k2: float | None = None) -> LinearClosedLoop:
    """Build A and B of eqs. (5)-(6) for the closed loop of eq. (3) on eq. (1)."""
    if model not in LINEAR_MODELS:
        raise ValueError(f'model must be one of {LINEAR_MODELS}, got {model!r}')
    config = config or load_config()
    design = config.design
    k1 = design.k1 if k1 is None else k1
    k2 = design.k2 if k2 is None else k2
    q_t0 = -design.critical_angle if operating_point is None else operating_point
    if not np.isfinite(q_t0):
        raise ValueError(f'operating_point must be finite, got {q_t0}')
    system = config.system
    coefficients = chain_coefficients(system)
    inertia = mass_matrix(np.array([*arm_configuration, q_t0, 0.0]), system)
    arm_tank = inertia[:3, :3]
    coupling = np.linalg.solve(arm_tank, inertia[:3, 3])  # D-bar^{-1} D_{1:3,4}
    liquid_stiffness = coefficients.gravity_torques[3]  # G4 = g w4 sin(q_p) ~ g w4 q_p
    viscous = coefficients.viscous_coefficient * np.cos(q_t0) ** 2

    # v as a linear map of [x (8), r]: v_i = -k2 e_i - k1 de_i; v3 = -k2 dq_t - k1 d(dq_t) + k2 r.
    v_map = np.zeros((3, 9))
    for joint in range(3):
        v_map[joint, joint] = -k2
        v_map[joint, joint + 4] = -k1
    v_map[2, 8] = k2
    # Pendulum row's right-hand side -G4 + tau_c as a map of [x, r].
    liquid_force = np.zeros(9)
    liquid_force[LIQUID] = -liquid_stiffness
    liquid_force[LIQUID + 4] = -viscous
    liquid_force[TANK + 4] = viscous

    if model == 'locked':
        # [D33 D34; D43 D44] [d2q_t; d2q_p] = [D33 v3; -G4 + tau_c], arm rows prescribed.
        pair = inertia[2:, 2:]
        rhs = np.stack([inertia[2, 2] * v_map[2], liquid_force])
        tank_liquid = np.linalg.solve(pair, rhs)
        tank_row, liquid_row = tank_liquid
        arm_rows = v_map[:2] - np.outer(coupling[:2], liquid_row)
    else:
        # d2q_bar = v - c d2q_p and D_4,1:3 d2q_bar + D44 d2q_p = -G4 + tau_c.
        effective = inertia[3, 3] - inertia[3, :3] @ coupling
        liquid_row = (liquid_force - inertia[3, :3] @ v_map) / effective
        accelerations = v_map - np.outer(coupling, liquid_row)
        arm_rows, tank_row = accelerations[:2], accelerations[2]

    A = np.zeros((8, 8))
    A[:4, 4:] = np.eye(4)
    A[4:6] = arm_rows[:, :8]
    A[6] = tank_row[:8]
    A[7] = liquid_row[:8]
    B = np.concatenate([np.zeros(4), arm_rows[:, 8], [tank_row[8], liquid_row[8]]])
    return LinearClosedLoop(A=A, B=B, operating_point=q_t0, model=model, k1=k1, k2=k2)
