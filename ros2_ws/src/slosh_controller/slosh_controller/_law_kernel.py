"""Compiled law of eqs. (3)-(4) for one state, and the offline closed loop built from it.

:func:`law_row` is the single implementation of the control law: :class:`TiltLaw` (which the
node runs) calls it through :func:`law_kernel`, and :func:`closed_loop_kernel` runs it at
1 kHz against the compiled plant step, so the offline closed loop is the same code as the
node with no per-step Python overhead. Inputs are trusted (checked by the callers).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from slosh_model._kernels import arm_tank_inverse_dynamics_row, plant_rk4_row

NO_ANTI_WINDUP, CONDITIONAL, BACK_CALCULATION = 0, 1, 2
"""Integrator policies while u_3 saturates."""

OUTPUT_SIZE = 19
"""Layout of a law output row: u applied [0:3], u demanded [3:6], q_d - q [6:9] (q1, q2,
q_t), p/i/d terms [9:12], w_3 [12], motor torques tau [13:16], saturated flags [16:19]."""


@njit(cache=True)
def law_row(q_bar: np.ndarray, q_bar_dot: np.ndarray, arm_position: np.ndarray,
            arm_velocity: np.ndarray, arm_acceleration: np.ndarray, tank_command: float,
            tank_command_rate: float, gains: np.ndarray, integral: float, tank_pid: bool,
            k1: float, k2: float, limits: np.ndarray, anti_windup: int, tracking_time: float,
            derivative_on_measurement: bool, dt: float, products: np.ndarray,
            gravity_torques: np.ndarray, rotational_inertia: np.ndarray, out: np.ndarray
            ) -> float:
    """Compute one cycle of eqs. (3)-(4) into ``out`` and return the next integral of e_t.

    Parameters
    ----------
    q_bar, q_bar_dot : (3,) — measured [q1, q2, q_t] and rates.
    arm_position, arm_velocity, arm_acceleration : (2,) — q_d1, q_d2 and their rates.
    tank_command, tank_command_rate : q_dt and its rate.
    gains : (3,) — p, i, d (paper f1, f3, f2).
    integral : the integral of e_t so far (0 at the phase start).
    tank_pid : False holds the tank with w_3 = q_dt (gravity compensation + PD).
    limits : (3,) — u_p,i. anti_windup : a policy code. tracking_time : T_t, s.
    dt : s — to the next cycle. products, gravity_torques, rotational_inertia : the
        controller model's coefficients (one plant).
    out : (OUTPUT_SIZE,).
    """
    p, i, d = gains[0], gains[1], gains[2]
    # Eq. (4): w3 = f1 e_t + f2 de_t + f3 int e_t, e_t = q_dt - q_t.
    tank_error = tank_command - q_bar[2]
    tank_error_rate = -q_bar_dot[2] if derivative_on_measurement else (
        tank_command_rate - q_bar_dot[2])
    if tank_pid:
        p_term = p * tank_error
        i_term = i * integral
        d_term = d * tank_error_rate
        auxiliary = p_term + i_term + d_term
    else:
        p_term = i_term = d_term = 0.0
        auxiliary = tank_command
    # Eq. (3): u = C-bar dq_bar + G-bar + D-bar v.
    v = np.empty(3)
    for joint in range(2):
        error = arm_position[joint] - q_bar[joint]
        error_rate = arm_velocity[joint] - q_bar_dot[joint]
        out[6 + joint] = error
        v[joint] = arm_acceleration[joint] + k1 * error_rate + k2 * error
    out[8] = tank_error
    v[2] = -k1 * q_bar_dot[2] - k2 * q_bar[2] + k2 * auxiliary
    arm_tank_inverse_dynamics_row(q_bar, q_bar_dot, v, products, gravity_torques,
                                  rotational_inertia, out[3:6])
    # Saturation |u_i| <= u_p,i, then tau = (u1 + u3, u2 + u3, u3).
    for joint in range(3):
        demanded = out[3 + joint]
        out[joint] = min(max(demanded, -limits[joint]), limits[joint])
        out[16 + joint] = 1.0 if abs(demanded) > limits[joint] else 0.0
    out[9], out[10], out[11], out[12] = p_term, i_term, d_term, auxiliary
    out[13] = out[0] + out[2]
    out[14] = out[1] + out[2]
    out[15] = out[2]
    if not tank_pid:
        return integral
    # The integral, with anti-windup on u_3 (which grows with w_3 at k2 D-bar_33 > 0).
    rate = tank_error
    demanded_u3, applied_u3 = out[5], out[2]
    if anti_windup == CONDITIONAL:
        sign_u3 = 1.0 if demanded_u3 > 0.0 else (-1.0 if demanded_u3 < 0.0 else 0.0)
        sign_i = 1.0 if i > 0.0 else (-1.0 if i < 0.0 else 0.0)
        if demanded_u3 != applied_u3 and sign_u3 * sign_i * tank_error > 0.0:
            rate = 0.0
    elif anti_windup == BACK_CALCULATION and i != 0.0:
        tank_inertia = products[2, 2] + rotational_inertia[2, 2]
        rate += (applied_u3 - demanded_u3) / (k2 * tank_inertia) / (i * tracking_time)
    return integral + rate * dt


@njit(cache=True)
def law_kernel(q_bar: np.ndarray, q_bar_dot: np.ndarray, arm_position: np.ndarray,
               arm_velocity: np.ndarray, arm_acceleration: np.ndarray,
               tank_command: np.ndarray, tank_command_rate: np.ndarray, gains: np.ndarray,
               integral: np.ndarray, tank_pid: bool, k1: float, k2: float,
               limits: np.ndarray, anti_windup: int, tracking_time: float,
               derivative_on_measurement: bool, dt: float, products: np.ndarray,
               gravity_torques: np.ndarray, rotational_inertia: np.ndarray,
               out: np.ndarray) -> None:
    """Run :func:`law_row` for N states; references and gains have 1 or N rows.

    ``integral`` (N,) is advanced in place; ``out`` is (N, OUTPUT_SIZE).
    """
    for row in range(q_bar.shape[0]):
        r = 0 if arm_position.shape[0] == 1 else row
        g = 0 if gains.shape[0] == 1 else row
        integral[row] = law_row(
            q_bar[row], q_bar_dot[row], arm_position[r], arm_velocity[r], arm_acceleration[r],
            tank_command[r], tank_command_rate[r], gains[g], integral[row], tank_pid, k1, k2,
            limits, anti_windup, tracking_time, derivative_on_measurement, dt, products[0],
            gravity_torques[0], rotational_inertia[0], out[row])


@njit(cache=True)
def closed_loop_kernel(x0: np.ndarray, gains: np.ndarray, arm_position: np.ndarray,
                       arm_velocity: np.ndarray, arm_acceleration: np.ndarray,
                       tank_command: np.ndarray, tank_command_rate: np.ndarray,
                       tank_pid: bool, k1: float, k2: float, limits: np.ndarray,
                       anti_windup: int, tracking_time: float,
                       derivative_on_measurement: bool, dt: float, substeps: int,
                       controller: tuple, plant: tuple, record_every: int,
                       states: np.ndarray, forces: np.ndarray, statistics: np.ndarray
                       ) -> None:
    """Run B closed loops of eqs. (1), (3), (4) for ``len(tank_command) - 1`` steps.

    Parameters
    ----------
    x0 : (B, 8) initial states. gains : (1 or B, 3). References: (n + 1, ...) on the grid.
    controller : the controller model's (products, gravity_torques, rotational_inertia),
        one plant. plant : kernel arguments of the simulated plant(s), 1 or B.
    states : (B, samples, 8), forces : (B, samples, 3) — every ``record_every``-th step.
    statistics : (B, 10) — max |eta|, min q_t, max q_t, max |u_i| demanded (3), saturated
        steps, sum of squared arm errors, final tank error, steps.
    """
    products, gravity_torques, rotational_inertia = controller
    plant_products, plant_gravity, plant_inertia, plant_viscous = plant
    steps = tank_command.shape[0] - 1
    for run in range(x0.shape[0]):
        out = np.empty(OUTPUT_SIZE)
        index = np.int64(run)
        m = np.int64(0) if plant_products.shape[0] == 1 else index
        g = np.int64(0) if gains.shape[0] == 1 else index
        x = x0[index].copy()
        integral = 0.0
        max_eta = abs(x[3] - x[2])
        min_tank = x[2]
        max_tank = x[2]
        max_force = np.zeros(3)
        saturated = 0.0
        squared_error = 0.0
        sample = 0
        for k in range(steps + 1):
            integral = law_row(x[:3], x[4:7], arm_position[k], arm_velocity[k],
                               arm_acceleration[k], tank_command[k], tank_command_rate[k],
                               gains[g], integral, tank_pid, k1, k2, limits, anti_windup,
                               tracking_time, derivative_on_measurement, dt, products[0],
                               gravity_torques[0], rotational_inertia[0], out)
            if k % record_every == 0:
                states[index, sample] = x
                forces[index, sample] = out[0:3]
                sample += 1
            for joint in range(3):
                max_force[joint] = max(max_force[joint], abs(out[3 + joint]))
            if out[16] + out[17] + out[18] > 0.0:
                saturated += 1.0
            squared_error += out[6] * out[6] + out[7] * out[7]
            if k == steps:
                break
            plant_rk4_row(x, out[0:3], dt, substeps, plant_products[m], plant_gravity[m],
                          plant_inertia[m], plant_viscous[m])
            max_eta = max(max_eta, abs(x[3] - x[2]))
            min_tank = min(min_tank, x[2])
            max_tank = max(max_tank, x[2])
        statistics[index, 0] = max_eta
        statistics[index, 1] = min_tank
        statistics[index, 2] = max_tank
        statistics[index, 3:6] = max_force
        statistics[index, 6] = saturated
        statistics[index, 7] = squared_error
        statistics[index, 8] = out[8]
        statistics[index, 9] = steps
