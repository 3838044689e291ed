"""Map between the generalized coordinates of eq. (1) and physical joint space.

A robot driver measures the relative joint angles ``theta = (q1, q2, q_t - q1 - q2)`` and takes
motor torques ``tau``. By virtual work, ``u = A^T tau`` with ``theta = A q``, so
``tau = (u1 + u3, u2 + u3, u3)``. The liquid angle q_p is not a robot joint.
"""

from __future__ import annotations

import numpy as np


def joint_coordinates(q_1: float, q_2: float, q_t: float) -> tuple[float, float, float]:
    """Joint angles or rates (q1, q2, q_t - q1 - q2) from q1, q2, q_t (floats or arrays)."""
    return q_1, q_2, q_t - q_1 - q_2


def joint_positions(q: np.ndarray) -> np.ndarray:
    """Physical joint angles (q1, q2, q_t - q1 - q2) from q of shape (..., >=3), rad."""
    return np.stack(joint_coordinates(q[..., 0], q[..., 1], q[..., 2]), axis=-1)


def arm_tank_coordinates(theta_1: float, theta_2: float, theta_3: float
                         ) -> tuple[float, float, float]:
    """(q1, q2, q_t) from the three joint angles or rates (floats or arrays of one shape)."""
    return theta_1, theta_2, theta_1 + theta_2 + theta_3


def generalized_arm_tank(theta: np.ndarray) -> np.ndarray:
    """(q1, q2, q_t) from physical joint angles or rates theta of shape (..., 3)."""
    return np.stack(arm_tank_coordinates(theta[..., 0], theta[..., 1], theta[..., 2]), axis=-1)


def motor_torques(u: np.ndarray) -> np.ndarray:
    """Motor torques tau = (u1 + u3, u2 + u3, u3) from generalized forces u, N m."""
    return np.stack([u[..., 0] + u[..., 2], u[..., 1] + u[..., 2], u[..., 2]], axis=-1)


def generalized_force_components(tau_1: float, tau_2: float, tau_3: float
                                 ) -> tuple[float, float, float]:
    """(u1, u2, u3) = (tau1 - tau3, tau2 - tau3, tau3) from motor torques (floats or arrays)."""
    return tau_1 - tau_3, tau_2 - tau_3, tau_3


def generalized_forces(tau: np.ndarray) -> np.ndarray:
    """Generalized forces u = (tau1 - tau3, tau2 - tau3, tau3) from motor torques, N m."""
    return np.stack(generalized_force_components(tau[..., 0], tau[..., 1], tau[..., 2]),
                    axis=-1)
