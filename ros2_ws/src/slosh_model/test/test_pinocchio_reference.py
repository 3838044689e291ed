"""The closed form of dynamics.py against Pinocchio's recursive algorithms.

Geometry and coordinates: docs/CONVENTIONS.md.

Pinocchio works in relative joint angles theta = A q. Then D = A^T M A, G = A^T g and
C dq = A^T (nle(theta, dtheta) - g); generalized forces map as f_theta = A^{-T} f_q.
Both sides are exact up to rounding: entries are O(30) kg m^2, so 1e-9 leaves 1e5 eps margin.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin  # pinned (requirements/): an ImportError fails the suite, never skips
import pytest

from slosh_model.description import load_config
from slosh_model.dynamics import (
    coriolis_matrix,
    forward_dynamics,
    gravity_vector,
    mass_matrix,
    viscous_torque,
)
from slosh_model.liquid import rest_volume, system_at_volume

TOLERANCE = 1e-9  # the brief's bound; measured agreement is ~1e-12


@pytest.fixture
def relative_map():
    """A of theta = A q (relative joint angles of the Pinocchio chain)."""
    return np.array([[1.0, 0.0, 0.0, 0.0],
                     [0.0, 1.0, 0.0, 0.0],
                     [-1.0, -1.0, 1.0, 0.0],
                     [0.0, 0.0, -1.0, 1.0]])


@pytest.fixture(params=['table_one', 'other_level', 'compact_arm', 'poured', 'nearly_empty'])
def parameter_set(request, system):
    """Table I, another liquid level, the shipped second system, and poured tanks.

    Phase II: Table I's tank at 0.8 V0, and at 0.15 V0 where the pivot has sunk below the
    tank's center of mass (l_ct < 0).
    """
    if request.param == 'compact_arm':
        return load_config('compact_arm').system
    if request.param in ('poured', 'nearly_empty'):
        fraction = 0.8 if request.param == 'poured' else 0.15
        reduced = system_at_volume(system, fraction * rest_volume(system))
        assert (reduced.l_ct < 0.0) is (request.param == 'nearly_empty')
        return reduced
    return system if request.param == 'table_one' else system.with_liquid_level(0.05)


def test_mass_coriolis_gravity_match_pinocchio(parameter_set, pinocchio_chain, relative_map,
                                               random_states):
    """D, C(q, dq) dq and G agree with crba, nonLinearEffects and generalized gravity."""
    model = pinocchio_chain(parameter_set)
    data = model.createData()
    a = relative_map
    q, q_dot = random_states(25, rate=4.0)
    for qi, dqi in zip(q, q_dot):
        theta, theta_dot = a @ qi, a @ dqi
        inertia = np.triu(pin.crba(model, data, theta))  # crba fills the upper triangle
        inertia = inertia + np.triu(inertia, 1).T
        gravity = pin.computeGeneralizedGravity(model, data, theta).copy()
        nonlinear = pin.nonLinearEffects(model, data, theta, theta_dot).copy()
        np.testing.assert_allclose(mass_matrix(qi, parameter_set), a.T @ inertia @ a,
                                   rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(gravity_vector(qi, parameter_set), a.T @ gravity,
                                   rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(coriolis_matrix(qi, dqi, parameter_set) @ dqi,
                                   a.T @ (nonlinear - gravity), rtol=0, atol=TOLERANCE)


def test_forward_dynamics_matches_aba(parameter_set, pinocchio_chain, relative_map,
                                      random_states, rng):
    """forward_dynamics = A^{-1} aba(theta, dtheta, A^{-T} [u1, u2, u3, tau_c])."""
    model = pinocchio_chain(parameter_set)
    data = model.createData()
    a = relative_map
    q, q_dot = random_states(25, rate=4.0)
    u = rng.uniform(-100.0, 100.0, (25, 3))
    for qi, dqi, ui in zip(q, q_dot, u):
        forces = np.append(ui, viscous_torque(qi, dqi, parameter_set))
        theta_ddot = pin.aba(model, data, a @ qi, a @ dqi, np.linalg.solve(a.T, forces))
        expected = np.linalg.solve(a, theta_ddot)
        # Accelerations are up to ~1e4 rad/s^2 (the light pendulum): relative tolerance.
        np.testing.assert_allclose(forward_dynamics(qi, dqi, ui, parameter_set), expected,
                                   rtol=TOLERANCE, atol=TOLERANCE)
