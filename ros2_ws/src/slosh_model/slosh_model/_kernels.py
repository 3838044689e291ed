"""Compiled inner loop of the plant: eq. (1) solved for the accelerations (numba).

The same closed form as :mod:`slosh_model.dynamics`, written as scalar loops so that a 1 kHz
step costs microseconds. Inputs are trusted (shapes and finiteness are checked by callers).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _accelerations(q: np.ndarray, q_dot: np.ndarray, u: np.ndarray, products: np.ndarray,
                   gravity_torques: np.ndarray, rotational_inertia: np.ndarray,
                   viscous: float, matrix: np.ndarray, out: np.ndarray) -> None:
    """d2q of eq. (1) for one state (4,), with u (3,); ``matrix`` (4, 4) is scratch."""
    phi0 = q[0]
    phi1 = q[0] + q[1]
    phi2 = q[2] - 0.5 * math.pi
    phi3 = q[3] - 0.5 * math.pi
    rate0 = q_dot[0]
    rate1 = q_dot[0] + q_dot[1]
    phi = (phi0, phi1, phi2, phi3)
    rate = (rate0, rate1, q_dot[2], q_dot[3])
    tank_cos = math.cos(q[2])
    out[0] = u[0] - u[1]
    out[1] = u[1]
    out[2] = u[2]
    out[3] = -viscous * tank_cos * tank_cos * (q_dot[3] - q_dot[2])
    for j in range(4):
        out[j] -= gravity_torques[j] * math.cos(phi[j])
        for k in range(4):
            difference = phi[j] - phi[k]
            matrix[j, k] = products[j, k] * math.cos(difference)
            out[j] -= products[j, k] * math.sin(difference) * rate[k] * rate[k]
        matrix[j, j] += rotational_inertia[j, j]
    _cholesky_solve_in_place(matrix, out)
    out[1] -= out[0]


@njit(cache=True)
def forward_dynamics_kernel(q: np.ndarray, q_dot: np.ndarray, u: np.ndarray,
                            products: np.ndarray, gravity_torques: np.ndarray,
                            rotational_inertia: np.ndarray, viscous: np.ndarray,
                            out: np.ndarray) -> None:
    """Write d2q of eq. (1) into ``out`` for N states.

    Parameters
    ----------
    q, q_dot : (N, 4) — generalized coordinates and rates.
    u : (N, 3) — generalized forces.
    products : (M, 4, 4) — P; gravity_torques (M, 4); rotational_inertia (M, 4, 4) diagonal;
        viscous (M,) — c l_p^2. M is 1 (one plant for all states) or N.
    out : (N, 4).
    """
    shared = products.shape[0] == 1
    matrix = np.empty((4, 4))
    for row in range(q.shape[0]):
        m = 0 if shared else row
        _accelerations(q[row], q_dot[row], u[row], products[m], gravity_torques[m],
                       rotational_inertia[m], viscous[m], matrix, out[row])


@njit(cache=True)
def plant_rk4_kernel(x: np.ndarray, u: np.ndarray, dt: float, substeps: int,
                     products: np.ndarray, gravity_torques: np.ndarray,
                     rotational_inertia: np.ndarray, viscous: np.ndarray,
                     out: np.ndarray) -> None:
    """Classical RK4 of eq. (1) over ``dt`` with u held, for N states x = [q, dq] (N, 8).

    The same scheme as :func:`slosh_model.integrator.rk4_step`, compiled for the plant.
    """
    shared = products.shape[0] == 1
    matrix = np.empty((4, 4))
    stages = np.empty((4, 8))
    trial = np.empty(8)
    h = dt / substeps
    weights = (0.5 * h, 0.5 * h, h)
    for row in range(x.shape[0]):
        m = 0 if shared else row
        state = x[row].copy()
        for _ in range(substeps):
            for stage in range(4):
                if stage == 0:
                    trial[:] = state
                else:
                    trial[:] = state + weights[stage - 1] * stages[stage - 1]
                stages[stage, :4] = trial[4:]
                _accelerations(trial[:4], trial[4:], u[row], products[m], gravity_torques[m],
                               rotational_inertia[m], viscous[m], matrix, stages[stage, 4:])
            state += (h / 6.0) * (stages[0] + 2.0 * stages[1] + 2.0 * stages[2] + stages[3])
        out[row] = state


@njit(cache=True)
def _cholesky_solve_in_place(matrix: np.ndarray, rhs: np.ndarray) -> None:
    """Solve ``matrix x = rhs`` for a symmetric positive definite matrix; x overwrites rhs."""
    size = rhs.shape[0]
    for j in range(size):
        pivot = matrix[j, j]
        for k in range(j):
            pivot -= matrix[j, k] * matrix[j, k]
        pivot = math.sqrt(pivot)
        matrix[j, j] = pivot
        for i in range(j + 1, size):
            value = matrix[i, j]
            for k in range(j):
                value -= matrix[i, k] * matrix[j, k]
            matrix[i, j] = value / pivot
    for i in range(size):
        value = rhs[i]
        for k in range(i):
            value -= matrix[i, k] * rhs[k]
        rhs[i] = value / matrix[i, i]
    for i in range(size - 1, -1, -1):
        value = rhs[i]
        for k in range(i + 1, size):
            value -= matrix[k, i] * rhs[k]
        rhs[i] = value / matrix[i, i]


@njit(cache=True)
def arm_tank_inverse_dynamics_kernel(q_bar: np.ndarray, q_bar_dot: np.ndarray,
                                     q_bar_ddot: np.ndarray, products: np.ndarray,
                                     gravity_torques: np.ndarray,
                                     rotational_inertia: np.ndarray, out: np.ndarray) -> None:
    """Write rows 1-3 of eq. (1) at ``q_p = dq_p = 0`` into ``out`` for N states (N, 3).

    ``S3^T [M3(phi) d2phi + (P3 sin(phi_j - phi_k)) dphi^2 + g w3 cos(phi)]``; coefficient
    arrays as in :func:`forward_dynamics_kernel`.
    """
    n = q_bar.shape[0]
    shared = products.shape[0] == 1
    phi = np.empty(3)
    phi_dot = np.empty(3)
    phi_ddot = np.empty(3)
    force = np.empty(3)
    for row in range(n):
        m = 0 if shared else row
        phi[0] = q_bar[row, 0]
        phi[1] = q_bar[row, 0] + q_bar[row, 1]
        phi[2] = q_bar[row, 2] - 0.5 * math.pi
        phi_dot[0] = q_bar_dot[row, 0]
        phi_dot[1] = q_bar_dot[row, 0] + q_bar_dot[row, 1]
        phi_dot[2] = q_bar_dot[row, 2]
        phi_ddot[0] = q_bar_ddot[row, 0]
        phi_ddot[1] = q_bar_ddot[row, 0] + q_bar_ddot[row, 1]
        phi_ddot[2] = q_bar_ddot[row, 2]
        for j in range(3):
            value = gravity_torques[m, j] * math.cos(phi[j]) + rotational_inertia[m, j, j] * (
                phi_ddot[j])
            for k in range(3):
                difference = phi[j] - phi[k]
                value += products[m, j, k] * (math.cos(difference) * phi_ddot[k]
                                              + math.sin(difference) * phi_dot[k] * phi_dot[k])
            force[j] = value
        # u = S3^T f: u1 = f1 + f2, u2 = f2, u3 = f3.
        out[row, 0] = force[0] + force[1]
        out[row, 1] = force[1]
        out[row, 2] = force[2]
