"""Structural properties of the closed-form dynamics of eq. (1) (dynamics.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from slosh_model.description import table_one
from slosh_model.dynamics import (
    braked_vector_field,
    coriolis_matrix,
    forward_dynamics,
    gravity_vector,
    holding_forces,
    liquid_acceleration,
    mass_matrix,
    plant_vector_field,
    viscous_torque,
)

EPS = np.finfo(float).eps
angles = arrays(float, 4, elements=st.floats(-2 * np.pi, 2 * np.pi))


@settings(max_examples=200, deadline=None)
@given(q=angles)
def test_mass_matrix_symmetric_positive_definite(q):
    """D(q) is symmetric positive definite (Section II.A) at any configuration."""
    system = table_one()
    inertia = mass_matrix(q, system)
    np.testing.assert_array_equal(inertia, inertia.T)  # S^T M S with M symmetric: exact
    eigenvalues = np.linalg.eigvalsh(inertia)
    # Lower bound: the pendulum's own inertia m_p l_p^2 = 5.4e-3 kg m^2 bounds nothing
    # rigorously, so only require definiteness well above the rounding of the largest entry.
    assert eigenvalues.min() > 1e3 * EPS * np.abs(inertia).max()


def test_mass_matrix_positive_definite_batched(system, random_states):
    """The batched path gives the same SPD matrices as the unbatched one (200 states)."""
    q, _ = random_states(200)
    batched = mass_matrix(q, system)
    assert batched.shape == (200, 4, 4)
    for index in range(0, 200, 37):
        np.testing.assert_array_equal(batched[index], mass_matrix(q[index], system))
    assert np.all(np.linalg.eigvalsh(batched)[:, 0] > 0.0)


def test_mass_matrix_pendulum_entry(system, random_states):
    """D_44 = m_p l_p^2: the bob is a point mass at l_p from its pivot (docs/CONVENTIONS.md)."""
    q, _ = random_states(50)
    np.testing.assert_allclose(mass_matrix(q, system)[:, 3, 3], 2.744 * 0.0442 ** 2,
                               rtol=1e-14)


def test_dd_dt_minus_2c_is_skew(system, random_states):
    """dD/dt - 2C is skew-symmetric; dD/dt from a central difference of D along dq.

    Central difference along q(s) = q + s dq: error (h^2 / 6) |d3D/ds3| + eps |D| / h. With
    |d3D/ds3| <= |P| (2 |dq|)^3 (D is a sum of cos of angle differences) the step
    h = 1e-5 gives about 1e-9 |P| for |dq| <= 3; tolerance 10x that.
    """
    h = 1e-5
    q, q_dot = random_states(50)
    for qi, dqi in zip(q, q_dot):
        d_dot = (mass_matrix(qi + h * dqi, system) - mass_matrix(qi - h * dqi, system)) / (2 * h)
        scale = np.abs(mass_matrix(qi, system)).max()
        tolerance = 10 * (h ** 2 / 6 * (2 * np.abs(dqi).max()) ** 3 + EPS / h) * scale
        n = d_dot - 2.0 * coriolis_matrix(qi, dqi, system)
        np.testing.assert_allclose(n + n.T, 0.0, atol=tolerance)
        # Equivalently dD/dt = C + C^T for this factorization.
        c = coriolis_matrix(qi, dqi, system)
        np.testing.assert_allclose(d_dot, c + c.T, atol=tolerance)


def test_gravity_is_gradient_of_potential(system, random_states):
    """G = dV/dq, by central differences (error h^2 |V'''| / 6 + eps |V| / h)."""
    from slosh_model.dynamics import potential_energy
    h = 1e-5
    q, _ = random_states(50)
    for qi in q:
        gradient = np.array([(potential_energy(qi + h * e, system)
                              - potential_energy(qi - h * e, system)) / (2 * h)
                             for e in np.eye(4)])
        np.testing.assert_allclose(gravity_vector(qi, system), gradient, atol=1e-7)


def test_forward_dynamics_solves_eq1(system, random_states, rng):
    """D d2q + C dq + G = [u, tau_c] for the returned accelerations (residual ~ eps cond)."""
    q, q_dot = random_states(50)
    u = rng.uniform(-20, 20, (50, 3))
    q_ddot = forward_dynamics(q, q_dot, u, system)
    residual = (np.einsum('nij,nj->ni', mass_matrix(q, system), q_ddot)
                + np.einsum('nij,nj->ni', coriolis_matrix(q, q_dot, system), q_dot)
                + gravity_vector(q, system))
    forces = np.concatenate([u, viscous_torque(q, q_dot, system)[:, None]], axis=1)
    np.testing.assert_allclose(residual, forces, atol=1e-9)


def test_viscous_torque_formula(system):
    """tau_c = -c l_p^2 cos^2(q_t) (dq_p - dq_t) (CONVENTIONS.md), Table I: c l_p^2 = 3.673e-3."""
    q = np.array([0.3, -0.2, 0.4, 0.1])
    q_dot = np.array([1.0, 2.0, 0.5, -0.7])
    expected = -1.88 * 0.0442 ** 2 * np.cos(0.4) ** 2 * (-0.7 - 0.5)
    assert viscous_torque(q, q_dot, system) == pytest.approx(expected, rel=1e-14)


def test_equilibrium_at_rest(system):
    """(q_t, q_p) = (q_t0, 0) with u = G[:3] is an equilibrium (docs/CONVENTIONS.md, eq. (5))."""
    for q_t0 in (0.0, -0.404, 0.2):
        q = np.array([np.pi / 2, -np.pi / 2, q_t0, 0.0])
        u = gravity_vector(q, system)[:3]
        assert gravity_vector(q, system)[3] == pytest.approx(0.0, abs=1e-15)
        np.testing.assert_allclose(forward_dynamics(q, np.zeros(4), u, system), 0.0,
                                   atol=1e-12)


def test_plant_vector_field_layout(system, random_states, rng):
    """plant_vector_field = [dq, forward_dynamics] and works batched."""
    q, q_dot = random_states(8)
    u = rng.uniform(-5, 5, (8, 3))
    x = np.concatenate([q, q_dot], axis=1)
    derivative = plant_vector_field(0.0, x, u, system)
    np.testing.assert_array_equal(derivative[:, :4], q_dot)
    np.testing.assert_allclose(derivative[:, 4:], forward_dynamics(q, q_dot, u, system),
                               rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(derivative[3], plant_vector_field(0.0, x[3], u[3], system),
                               rtol=1e-12, atol=1e-12)


# --- the pendulum-free limit (m_p -> 0) -------------------------------------------------

def test_massless_pendulum_reduces_to_rigid_three_link_chain(system, random_states,
                                                             pinocchio_chain):
    """m_p = 0: D[:3, :3], G[:3] equal a 3-link chain whose tank is a rigid link (Pinocchio)."""
    import pinocchio as pin
    empty = system.replace(m_p=0.0)
    model = pinocchio_chain(system, pendulum=False)
    data = model.createData()
    relative = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, -1.0, 1.0]])
    q, _ = random_states(20)
    for qi in q:
        theta = relative @ qi[:3]
        inertia = np.triu(pin.crba(model, data, theta))
        inertia = inertia + np.triu(inertia, 1).T
        gravity = pin.computeGeneralizedGravity(model, data, theta)
        np.testing.assert_allclose(mass_matrix(qi, empty)[:3, :3],
                                   relative.T @ inertia @ relative, rtol=0, atol=1e-10)
        np.testing.assert_allclose(gravity_vector(qi, empty)[:3], relative.T @ gravity,
                                   rtol=0, atol=1e-10)
        # The pendulum row and column vanish with its mass.
        np.testing.assert_array_equal(mass_matrix(qi, empty)[3], 0.0)
        assert gravity_vector(qi, empty)[3] == 0.0


def test_tiny_pendulum_does_not_move_the_arm(system, random_states, rng):
    """m_p = 1e-9: the arm and tank accelerations do not depend on the pendulum state.

    Without viscosity (c = 0) the bob's reaction on the tank is O(m_p), so changing
    (q_p, dq_p) changes d2q_1..3 by ~m_p |stuff| ~ 1e-8 at most.
    """
    tiny = system.replace(m_p=1e-9, c=0.0)
    q, q_dot = random_states(20)
    u = rng.uniform(-10, 10, (20, 3))
    reference = forward_dynamics(q, q_dot, u, tiny)[:, :3]
    for _ in range(5):
        other_q, other_dq = q.copy(), q_dot.copy()
        other_q[:, 3] = rng.uniform(-np.pi, np.pi, 20)
        other_dq[:, 3] = rng.uniform(-3, 3, 20)
        np.testing.assert_allclose(forward_dynamics(other_q, other_dq, u, tiny)[:, :3],
                                   reference, atol=1e-6)


def test_tiny_pendulum_viscosity_reacts_on_world_not_tank(system):
    """With c > 0 the viscous torque sits on the q_p row only (docs/CONVENTIONS.md decision).

    A torque on the q_p row of absolute angles acts from the world on the pendulum. As
    m_p -> 0 its reaction through the pivot tends to tau_c / l_p, independent of m_p, so
    the arm still feels the pendulum state. Document the limit: at dq_p = dq_t (tau_c = 0)
    the pendulum angle has no effect.
    """
    tiny = system.replace(m_p=1e-9)
    q = np.array([1.2, -0.7, 0.3, 0.0])
    q_dot = np.array([0.4, -0.3, 0.8, 0.8])
    u = np.array([50.0, 20.0, 1.0])
    reference = forward_dynamics(q, q_dot, u, tiny)[:3]
    for q_p in np.linspace(-3, 3, 7):
        moved = q.copy()
        moved[3] = q_p
        np.testing.assert_allclose(forward_dynamics(moved, q_dot, u, tiny)[:3], reference,
                                   atol=1e-6)


# --- liquid under prescribed actuated motion, brakes, holding forces --------------------

def test_liquid_acceleration_matches_forward_dynamics(system, random_states, rng):
    """The 4th row with forward_dynamics' own d2q_1..3 returns forward_dynamics' d2q_p."""
    q, q_dot = random_states(50)
    u = rng.uniform(-50, 50, (50, 3))
    q_ddot = forward_dynamics(q, q_dot, u, system)
    np.testing.assert_allclose(liquid_acceleration(q, q_dot, q_ddot[:, :3], system),
                               q_ddot[:, 3], rtol=1e-9, atol=1e-9)


def test_holding_forces_stop_actuated_joints(system, random_states):
    """forward_dynamics under holding_forces has zero actuated accelerations (any dq)."""
    q, q_dot = random_states(50)
    u = holding_forces(q, q_dot, system)
    q_ddot = forward_dynamics(q, q_dot, u, system)
    np.testing.assert_allclose(q_ddot[:, :3], 0.0, atol=1e-9)
    np.testing.assert_allclose(q_ddot[:, 3],
                               liquid_acceleration(q, q_dot, np.zeros((50, 3)), system),
                               rtol=1e-9, atol=1e-9)


def test_braked_vector_field_keeps_actuated_joints_still(system, random_states, rng):
    """Braked: d(q1, q2, q_t)/dt = 0 and d2(q1, q2, q_t) = 0; the liquid follows row 4."""
    q, q_dot = random_states(50)
    q_dot[:, :3] = 0.0
    x = np.concatenate([q, q_dot], axis=1)
    derivative = braked_vector_field(0.0, x, rng.uniform(-9, 9, (50, 3)), system)
    np.testing.assert_array_equal(derivative[:, [0, 1, 2, 4, 5, 6]], 0.0)
    np.testing.assert_array_equal(derivative[:, 3], q_dot[:, 3])
    # Same liquid as the free plant held by the holding forces.
    held = forward_dynamics(q, q_dot, holding_forces(q, q_dot, system), system)
    np.testing.assert_allclose(derivative[:, 7], held[:, 3], rtol=1e-9, atol=1e-9)
