"""Planar two-link kinematics of the grasp point (the tank's center of rotation)."""

from __future__ import annotations

import numpy as np

from slosh_model.parameters import PouringSystem


def grasp_point(q1: np.ndarray, q2: np.ndarray, system: PouringSystem) -> np.ndarray:
    """Grasp point (x, y) = (l1 cos q1 + l2 cos(q1+q2), l1 sin q1 + l2 sin(q1+q2)), m."""
    return np.stack([system.l1 * np.cos(q1) + system.l2 * np.cos(q1 + q2),
                     system.l1 * np.sin(q1) + system.l2 * np.sin(q1 + q2)], axis=-1)


def inverse_kinematics(point: np.ndarray, system: PouringSystem) -> np.ndarray:
    """Joint angles (q1, q2) reaching ``point`` (..., 2) on the branch q2 <= 0.

    That is the branch through (pi/2, -pi/2) at (1, 1), where Section IV starts.

    Raises
    ------
    ValueError
        If a point lies outside the annulus the arm reaches.
    """
    x, y = point[..., 0], point[..., 1]
    cos_q2 = (x ** 2 + y ** 2 - system.l1 ** 2 - system.l2 ** 2) / (2.0 * system.l1 * system.l2)
    if np.any(np.abs(cos_q2) > 1.0):
        raise ValueError('point: outside the reachable workspace of the arm')
    q2 = -np.arccos(cos_q2)
    q1 = np.arctan2(y, x) - np.arctan2(system.l2 * np.sin(q2), system.l1 + system.l2 * np.cos(q2))
    return np.stack([q1, q2], axis=-1)


def _jacobian(q1: np.ndarray, q2: np.ndarray, system: PouringSystem) -> np.ndarray:
    s1, c1 = np.sin(q1), np.cos(q1)
    s12, c12 = np.sin(q1 + q2), np.cos(q1 + q2)
    return np.stack([
        np.stack([-system.l1 * s1 - system.l2 * s12, -system.l2 * s12], axis=-1),
        np.stack([system.l1 * c1 + system.l2 * c12, system.l2 * c12], axis=-1),
    ], axis=-2)


def joint_rates(q: np.ndarray, point_rate: np.ndarray, point_acceleration: np.ndarray,
                system: PouringSystem) -> tuple[np.ndarray, np.ndarray]:
    """Joint velocities and accelerations for a grasp-point motion, in closed form.

    ``dq = J^{-1} dp`` and ``d2q = J^{-1}(d2p - dJ dq)``, with ``dJ dq`` the centripetal
    term ``-(l1 e(q1) dq1^2 + l2 e(q1+q2) (dq1+dq2)^2)``.
    """
    q1, q2 = q[..., 0], q[..., 1]
    jacobian = _jacobian(q1, q2, system)
    q_dot = np.linalg.solve(jacobian, point_rate[..., None])[..., 0]
    w1, w12 = q_dot[..., 0], q_dot[..., 0] + q_dot[..., 1]
    centripetal = -np.stack([
        system.l1 * np.cos(q1) * w1 ** 2 + system.l2 * np.cos(q1 + q2) * w12 ** 2,
        system.l1 * np.sin(q1) * w1 ** 2 + system.l2 * np.sin(q1 + q2) * w12 ** 2,
    ], axis=-1)
    q_ddot = np.linalg.solve(jacobian, (point_acceleration - centripetal)[..., None])[..., 0]
    return q_dot, q_ddot
