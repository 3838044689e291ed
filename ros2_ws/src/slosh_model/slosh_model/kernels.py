"""Compiled inner loops of the plant: eq. (1) for the accelerations, RK4, eq. (3)'s model terms.

The same closed form as :mod:`slosh_model.dynamics`, written as scalar loops (numba) so that
a 1 kHz step costs microseconds. The ``*_row`` functions work on one state and are the
building blocks of the batch kernels here and of the controller's compiled closed loop.
Coefficient arrays are those of ``ChainCoefficients.kernel_arguments``: ``products`` P
(M, 4, 4), ``cross_products`` Q (M, 4, 4), ``gravity_torques`` g w (M, 4),
``gravity_cross_torques`` g v (M, 4), ``rotational_inertia`` diag J (M, 4, 4) and
``viscous`` c l_p^2 (M,), with M = 1 (one plant for every state) or N. Inputs are trusted.
With the links' centers of mass on their axes Q and g v are 0 and add exactly nothing.

Phase II (docs/OUTPOURING.md): the ``volume_*`` kernels integrate x = [q, dq, V] (9,). Only
the pendulum depends on V, so P and g w are the dry part (links and tank, ``dry_products``,
``dry_gravity_torques``) plus the pendulum's ``m_p a a^T`` and ``g m_p a`` with
``a = (l1, l2, l_t(V), l_p(V))``, and the viscous coefficient is ``c l_p(V)^2``, rebuilt at
every RK4 stage (Q and g v come from the links alone and do not depend on V); ``liquid``
(M, LIQUID_SIZE) holds the constants, indexed as below (``VolumeCoefficients.kernel_arguments``
of :mod:`slosh_model.dynamics`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from slosh_model.liquid import liquid_segment
from slosh_model.outpouring import outflow_rate_scalar

# Columns of the ``liquid`` array of the volume kernels.
LINK_1 = 0
"""l1, m."""
LINK_2 = 1
"""l2, m."""
REST_VOLUME = 2
"""V0 = R W h_s, m^3: the volume at which m_p, l_t, l_p are the description's."""
REST_MASS = 3
"""m_p at V0, kg."""
REST_PENDULUM_LENGTH = 4
"""l_p at V0, m."""
REST_PIVOT = 5
"""l_t at V0, m."""
WALL_DISTANCE = 6
"""R, m."""
DEPTH = 7
"""W (tank_depth), m."""
RIM_HEIGHT = 8
"""h_t, m."""
DISCHARGE_COEFFICIENT = 9
"""C_d."""
GRAVITY = 10
"""g, m/s^2."""
DAMPING = 11
"""c of the viscous torque (c l_p^2 is the coefficient), N s/m."""
LIQUID_SIZE = 12


@njit(cache=True)
def accelerations_row(q: np.ndarray, q_dot: np.ndarray, u: np.ndarray, products: np.ndarray,
                      cross_products: np.ndarray, gravity_torques: np.ndarray,
                      gravity_cross_torques: np.ndarray, rotational_inertia: np.ndarray,
                      viscous: float, matrix: np.ndarray, out: np.ndarray) -> None:
    """Write d2q of eq. (1) for one state (4,) under u (3,); ``matrix`` (4, 4) is scratch.

    ``M(phi) d2phi = S^{-T}[u, tau_c] - h - g`` in the absolute angles, then
    ``d2q = S^{-1} d2phi``, with ``M_jk = P_jk cos d_jk + Q_jk sin d_jk + J_j delta_jk``,
    ``h_j = sum_k (P_jk sin d_jk - Q_jk cos d_jk) dphi_k^2`` and
    ``g_j = g w_j cos phi_j - g v_j sin phi_j`` (``d_jk = phi_j - phi_k``).
    """
    phi = (q[0], q[0] + q[1], q[2] - 0.5 * math.pi, q[3] - 0.5 * math.pi)
    rate = (q_dot[0], q_dot[0] + q_dot[1], q_dot[2], q_dot[3])
    tank_cos = math.cos(q[2])
    out[0] = u[0] - u[1]
    out[1] = u[1]
    out[2] = u[2]
    out[3] = -viscous * tank_cos * tank_cos * (q_dot[3] - q_dot[2])
    for j in range(4):
        out[j] -= (gravity_torques[j] * math.cos(phi[j])
                   - gravity_cross_torques[j] * math.sin(phi[j]))
        for k in range(4):
            cos_difference = math.cos(phi[j] - phi[k])
            sin_difference = math.sin(phi[j] - phi[k])
            matrix[j, k] = (products[j, k] * cos_difference
                            + cross_products[j, k] * sin_difference)
            out[j] -= ((products[j, k] * sin_difference - cross_products[j, k] * cos_difference)
                       * rate[k] * rate[k])
        matrix[j, j] += rotational_inertia[j, j]
    _cholesky_solve_in_place(matrix, out)
    out[1] -= out[0]


@njit(cache=True)
def forward_dynamics_kernel(q: np.ndarray, q_dot: np.ndarray, u: np.ndarray,
                            products: np.ndarray, cross_products: np.ndarray,
                            gravity_torques: np.ndarray, gravity_cross_torques: np.ndarray,
                            rotational_inertia: np.ndarray, viscous: np.ndarray,
                            out: np.ndarray) -> None:
    """Write d2q of eq. (1) into ``out`` (N, 4) for N states q, dq (N, 4) under u (N, 3)."""
    shared = products.shape[0] == 1
    matrix = np.empty((4, 4))
    for row in range(q.shape[0]):
        m = 0 if shared else row
        accelerations_row(q[row], q_dot[row], u[row], products[m], cross_products[m],
                          gravity_torques[m], gravity_cross_torques[m], rotational_inertia[m],
                          viscous[m], matrix, out[row])


@njit(cache=True)
def plant_rk4_row(state: np.ndarray, u: np.ndarray, dt: float, substeps: int,
                  products: np.ndarray, cross_products: np.ndarray,
                  gravity_torques: np.ndarray, gravity_cross_torques: np.ndarray,
                  rotational_inertia: np.ndarray, viscous: float) -> None:
    """Advance one state x = [q, dq] (8,) in place by classical RK4 over ``dt``, u held.

    The same scheme as :func:`slosh_model.integrator.rk4_step`, compiled for the plant.
    """
    matrix = np.empty((4, 4))
    stages = np.empty((4, 8))
    trial = np.empty(8)
    h = dt / substeps
    for _ in range(substeps):
        for stage in range(4):
            _rk4_trial(state, stages, stage, h, trial)
            stages[stage, :4] = trial[4:]
            accelerations_row(trial[:4], trial[4:], u, products, cross_products,
                              gravity_torques, gravity_cross_torques, rotational_inertia,
                              viscous, matrix, stages[stage, 4:])
        _rk4_update(state, stages, h)


@njit(cache=True)
def _rk4_trial(state: np.ndarray, stages: np.ndarray, stage: int, h: float,
               trial: np.ndarray) -> None:
    """Write the state at which RK4 evaluates ``stage``: x, x + h/2 k1, x + h/2 k2, x + h k3."""
    if stage == 0:
        trial[:] = state
        return
    weight = h if stage == 3 else 0.5 * h
    for index in range(state.shape[0]):
        trial[index] = state[index] + weight * stages[stage - 1, index]


@njit(cache=True)
def _rk4_update(state: np.ndarray, stages: np.ndarray, h: float) -> None:
    """Advance ``state`` in place by one RK4 step: x += h/6 (k1 + 2 k2 + 2 k3 + k4)."""
    for index in range(state.shape[0]):
        state[index] += (h / 6.0) * (stages[0, index] + 2.0 * stages[1, index]
                                     + 2.0 * stages[2, index] + stages[3, index])


@njit(cache=True)
def plant_rk4_kernel(x: np.ndarray, u: np.ndarray, dt: float, substeps: int,
                     products: np.ndarray, cross_products: np.ndarray,
                     gravity_torques: np.ndarray, gravity_cross_torques: np.ndarray,
                     rotational_inertia: np.ndarray, viscous: np.ndarray,
                     out: np.ndarray) -> None:
    """RK4 of eq. (1) over ``dt`` with u held, for N states x (N, 8); result in ``out``."""
    shared = products.shape[0] == 1
    for row in range(x.shape[0]):
        m = 0 if shared else row
        out[row] = x[row]
        plant_rk4_row(out[row], u[row], dt, substeps, products[m], cross_products[m],
                      gravity_torques[m], gravity_cross_torques[m], rotational_inertia[m],
                      viscous[m])


@njit(cache=True)
def liquid_chain_row(volume: float, dry_products: np.ndarray,
                     dry_gravity_torques: np.ndarray, liquid: np.ndarray,
                     products: np.ndarray, gravity_torques: np.ndarray) -> float:
    """Write P and g w at the volume V into ``products`` (4, 4), ``gravity_torques`` (4,).

    ``P = P_dry + m_p a a^T``, ``g w = g w_dry + g m_p a`` with ``a = (l1, l2, l_t, l_p)`` and
    ``(m_p, l_t, l_p)`` of :func:`slosh_model.liquid.liquid_segment` at V. Returns the
    viscous coefficient ``c l_p^2``.
    """
    mass, pivot, length = liquid_segment(volume, liquid[REST_VOLUME], liquid[REST_MASS],
                                         liquid[REST_PENDULUM_LENGTH], liquid[REST_PIVOT],
                                         liquid[WALL_DISTANCE], liquid[DEPTH])
    arm = (liquid[LINK_1], liquid[LINK_2], pivot, length)
    for j in range(4):
        gravity_torques[j] = dry_gravity_torques[j] + liquid[GRAVITY] * mass * arm[j]
        for k in range(4):
            products[j, k] = dry_products[j, k] + mass * arm[j] * arm[k]
    return liquid[DAMPING] * length * length


@njit(cache=True)
def volume_derivative_row(trial: np.ndarray, u: np.ndarray, dry_products: np.ndarray,
                          cross_products: np.ndarray, dry_gravity_torques: np.ndarray,
                          gravity_cross_torques: np.ndarray, rotational_inertia: np.ndarray,
                          liquid: np.ndarray, braked: bool, products: np.ndarray,
                          gravity_torques: np.ndarray, matrix: np.ndarray,
                          out: np.ndarray) -> None:
    """Write dx/dt of x = [q, dq, V] (9,) into ``out`` (9,); the other arrays are scratch.

    ``dV/dt = -Q(V, q_p - q_t)`` (:func:`slosh_model.outpouring.outflow_rate_scalar`) and eq.
    (1) at (m_p, l_t, l_p)(V). ``braked``: the actuated joints stand still (their rates in
    ``trial`` must be 0) and only the liquid moves,
    ``P_44 d2q_p = -c l_p^2 cos^2(q_t) dq_p - g w_4 sin(q_p)`` (Q's 4th row and ``v_4`` are 0:
    the bob lies on its segment).
    """
    volume = trial[8]
    viscous = liquid_chain_row(volume, dry_products, dry_gravity_torques, liquid, products,
                               gravity_torques)
    out[8] = -outflow_rate_scalar(volume, trial[3] - trial[2], liquid[WALL_DISTANCE],
                                  liquid[DEPTH], liquid[RIM_HEIGHT],
                                  liquid[DISCHARGE_COEFFICIENT], liquid[GRAVITY])
    if braked:
        tank_cos = math.cos(trial[2])
        out[:7] = 0.0
        out[3] = trial[7]
        out[7] = ((-viscous * tank_cos * tank_cos * (trial[7] - trial[6])
                   - gravity_torques[3] * math.sin(trial[3])) / products[3, 3])
        return
    out[:4] = trial[4:8]
    accelerations_row(trial[:4], trial[4:8], u, products, cross_products, gravity_torques,
                      gravity_cross_torques, rotational_inertia, viscous, matrix, out[4:8])


@njit(cache=True)
def volume_plant_rk4_row(state: np.ndarray, u: np.ndarray, dt: float, substeps: int,
                         dry_products: np.ndarray, cross_products: np.ndarray,
                         dry_gravity_torques: np.ndarray, gravity_cross_torques: np.ndarray,
                         rotational_inertia: np.ndarray, liquid: np.ndarray,
                         braked: bool) -> None:
    """Advance x = [q, dq, V] (9,) in place by classical RK4 over ``dt``, u held.

    D, C, G and dV/dt are evaluated at every stage's volume (:func:`volume_derivative_row`).
    A stage whose volume is not > 0 (an empty tank, outside the model) makes the whole state
    NaN, for the caller's divergence check.
    """
    matrix = np.empty((4, 4))
    products = np.empty((4, 4))
    gravity_torques = np.empty(4)
    stages = np.empty((4, 9))
    trial = np.empty(9)
    h = dt / substeps
    for _ in range(substeps):
        for stage in range(4):
            _rk4_trial(state, stages, stage, h, trial)
            if not trial[8] > 0.0:
                state[:] = np.nan
                return
            volume_derivative_row(trial, u, dry_products, cross_products, dry_gravity_torques,
                                  gravity_cross_torques, rotational_inertia, liquid, braked,
                                  products, gravity_torques, matrix, stages[stage])
        _rk4_update(state, stages, h)


@njit(cache=True)
def volume_plant_rk4_kernel(x: np.ndarray, u: np.ndarray, dt: float, substeps: int,
                            dry_products: np.ndarray, cross_products: np.ndarray,
                            dry_gravity_torques: np.ndarray, gravity_cross_torques: np.ndarray,
                            rotational_inertia: np.ndarray, liquid: np.ndarray, braked: bool,
                            out: np.ndarray) -> None:
    """RK4 of x = [q, dq, V] over ``dt`` with u held, for N states x (N, 9); into ``out``."""
    shared = dry_products.shape[0] == 1
    for row in range(x.shape[0]):
        m = 0 if shared else row
        out[row] = x[row]
        volume_plant_rk4_row(out[row], u[row], dt, substeps, dry_products[m],
                             cross_products[m], dry_gravity_torques[m],
                             gravity_cross_torques[m], rotational_inertia[m], liquid[m],
                             braked)


@njit(cache=True)
def volume_plant_period_kernel(x: np.ndarray, u: np.ndarray, dt: float, substeps: int,
                               dry_products: np.ndarray, cross_products: np.ndarray,
                               dry_gravity_torques: np.ndarray,
                               gravity_cross_torques: np.ndarray,
                               rotational_inertia: np.ndarray, liquid: np.ndarray,
                               braked: bool, trial: np.ndarray) -> bool:
    """One period of one plant in place: RK4 of x = [q, dq, V] (9,) over ``dt`` with u held.

    The step is taken in ``trial`` (9,) and copied into x only if all of it is finite (True);
    otherwise x keeps its state (False). Coefficients of plant 0 of the kernel arguments.
    """
    trial[:] = x
    volume_plant_rk4_row(trial, u, dt, substeps, dry_products[0], cross_products[0],
                         dry_gravity_torques[0], gravity_cross_torques[0],
                         rotational_inertia[0], liquid[0], braked)
    for value in trial:
        if not math.isfinite(value):
            return False
    x[:] = trial
    return True


@njit(cache=True)
def arm_tank_inverse_dynamics_row(q_bar: np.ndarray, q_bar_dot: np.ndarray,
                                  q_bar_ddot: np.ndarray, products: np.ndarray,
                                  cross_products: np.ndarray, gravity_torques: np.ndarray,
                                  gravity_cross_torques: np.ndarray,
                                  rotational_inertia: np.ndarray, out: np.ndarray) -> None:
    """Write rows 1-3 of eq. (1) at ``q_p = dq_p = 0`` for one state into ``out`` (3,).

    ``S3^T [M3(phi) d2phi + (P3 sin d - Q3 cos d) dphi^2 + g3(phi)]`` (M, g of
    :func:`accelerations_row`): the ``D-bar a + C-bar dq_bar + G-bar`` of eq. (3).
    """
    phi = (q_bar[0], q_bar[0] + q_bar[1], q_bar[2] - 0.5 * math.pi)
    rate = (q_bar_dot[0], q_bar_dot[0] + q_bar_dot[1], q_bar_dot[2])
    acceleration = (q_bar_ddot[0], q_bar_ddot[0] + q_bar_ddot[1], q_bar_ddot[2])
    force = np.empty(3)
    for j in range(3):
        value = ((gravity_torques[j] * math.cos(phi[j])
                  - gravity_cross_torques[j] * math.sin(phi[j]))
                 + rotational_inertia[j, j] * acceleration[j])
        for k in range(3):
            cos_difference = math.cos(phi[j] - phi[k])
            sin_difference = math.sin(phi[j] - phi[k])
            value += (products[j, k] * (cos_difference * acceleration[k]
                                        + sin_difference * rate[k] * rate[k])
                      + cross_products[j, k] * (sin_difference * acceleration[k]
                                                - cos_difference * rate[k] * rate[k]))
        force[j] = value
    # u = S3^T f: u1 = f1 + f2, u2 = f2, u3 = f3.
    out[0] = force[0] + force[1]
    out[1] = force[1]
    out[2] = force[2]


@njit(cache=True)
def arm_tank_inverse_dynamics_kernel(q_bar: np.ndarray, q_bar_dot: np.ndarray,
                                     q_bar_ddot: np.ndarray, products: np.ndarray,
                                     cross_products: np.ndarray, gravity_torques: np.ndarray,
                                     gravity_cross_torques: np.ndarray,
                                     rotational_inertia: np.ndarray, out: np.ndarray) -> None:
    """Write rows 1-3 of eq. (1) at ``q_p = dq_p = 0`` into ``out`` (N, 3) for N states."""
    shared = products.shape[0] == 1
    for row in range(q_bar.shape[0]):
        m = 0 if shared else row
        arm_tank_inverse_dynamics_row(q_bar[row], q_bar_dot[row], q_bar_ddot[row],
                                      products[m], cross_products[m], gravity_torques[m],
                                      gravity_cross_torques[m], rotational_inertia[m],
                                      out[row])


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
