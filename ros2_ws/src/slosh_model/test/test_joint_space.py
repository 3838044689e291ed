"""Generalized coordinates <-> physical joint space (joint_space.py, docs/CONVENTIONS.md)."""

from __future__ import annotations

import numpy as np

from slosh_model.joint_space import (
    generalized_arm_tank,
    generalized_forces,
    joint_positions,
    motor_torques,
)


def test_motor_torques_formula_and_round_trip(rng):
    """Torques tau = (u1 + u3, u2 + u3, u3) (CONVENTIONS.md), and generalized_forces inverts it."""
    u = rng.uniform(-600, 600, (100, 3))
    tau = motor_torques(u)
    np.testing.assert_array_equal(tau, np.stack([u[:, 0] + u[:, 2], u[:, 1] + u[:, 2],
                                                 u[:, 2]], axis=1))
    np.testing.assert_allclose(generalized_forces(tau), u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(motor_torques(generalized_forces(tau)), tau, rtol=0,
                               atol=1e-12)


def test_joint_positions_round_trip(rng):
    """Joint angles theta = (q1, q2, q_t - q1 - q2) and back; q_p is not a joint and is ignored."""
    q = rng.uniform(-np.pi, np.pi, (100, 4))
    theta = joint_positions(q)
    np.testing.assert_allclose(theta[:, 2], q[:, 2] - q[:, 0] - q[:, 1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(generalized_arm_tank(theta), q[:, :3], rtol=0, atol=1e-14)
    # Section IV's start (pi/2, -pi/2, 0.01): the tank joint reads 0.01.
    np.testing.assert_allclose(joint_positions(np.array([np.pi / 2, -np.pi / 2, 0.01, 0.02])),
                               [np.pi / 2, -np.pi / 2, 0.01], rtol=1e-15)


def test_virtual_work(rng):
    """Virtual work tau . dtheta = u . dq for any u, dq (the dual of theta = A q)."""
    u = rng.uniform(-100, 100, (200, 3))
    q_dot = rng.uniform(-5, 5, (200, 4))
    theta_dot = joint_positions(q_dot)  # linear map: rates transform like positions
    power_joint = np.sum(motor_torques(u) * theta_dot, axis=1)
    power_generalized = np.sum(u * q_dot[:, :3], axis=1)
    np.testing.assert_allclose(power_joint, power_generalized, rtol=1e-12, atol=1e-10)
