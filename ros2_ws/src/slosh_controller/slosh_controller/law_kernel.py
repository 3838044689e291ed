"""Compiled law of eqs. (3)-(4): the single implementation of the control law.

:func:`law_cycle` computes one cycle for one state. It reads a :data:`LAW_INPUT` record (the
measured state, the phase's references, the PID gains and its integral term, dt), a
:data:`LAW_CONSTANTS` record (k1, k2, the limits, the anti-windup policy and the controller
model's coefficients; built by :func:`slosh_controller.law.law_constants`) and writes a
:data:`LAW_OUTPUT` record: every quantity by name, none by offset. :func:`law_kernel` runs
it over an array of records: the node (one record, preallocated), ``TiltLaw`` and the
tuner's torque evaluation (many). ``slosh_controller.closed_loop.kernel`` runs it at 1 kHz
against the compiled plant step. Inputs are trusted (checked by the callers).

The PID of eq. (4) has control_toolbox's shape (``Pid::compute_command(error, error_dot,
dt)``): the state is the integral term ``i_term = i * int e_t dt`` itself, so a live change
of ``i`` moves nothing; the command ``w_3 = p e + i_term + d de`` is clamped to the window
in which ``|u_3| <= u_p,3`` and ``|tau_3| = |u_3|`` is within its motor limit (u_3 is affine
in w_3 with slope ``k2 D-bar_33``), and the anti-windup strategy (``none``,
``back_calculation``, ``conditional_integration``) acts on the difference between the clamped
and the unclamped command, as control_toolbox's does.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from slosh_model.kernels import arm_tank_inverse_dynamics_row

NONE, BACK_CALCULATION, CONDITIONAL_INTEGRATION = 0, 1, 2
"""Codes of control_toolbox's ``antiwindup_strategy`` names."""
ANTIWINDUP_CODES = {'none': NONE, 'back_calculation': BACK_CALCULATION,
                    'conditional_integration': CONDITIONAL_INTEGRATION}

LAW_CONSTANTS = np.dtype([
    ('k1', 'f8'), ('k2', 'f8'), ('torque_limits', 'f8', (3,)), ('motor_limits', 'f8', (3,)),
    ('antiwindup_strategy', 'i8'), ('tracking_time_constant', 'f8'),
    ('derivative_on_measurement', 'i8'),
    ('products', 'f8', (4, 4)), ('gravity_torques', 'f8', (4,)),
    ('rotational_inertia', 'f8', (4, 4)),
    ('cross_products', 'f8', (4, 4)), ('gravity_cross_torques', 'f8', (4,)),
])
"""Constants of eqs. (3)-(4): gains of eq. (3), u_p,i, the motors' limits on tau (N m), the
integrator policy and T_t, and the controller model's coefficients (``ChainCoefficients`` of
one plant)."""

_REFERENCE_FIELDS = [
    ('arm_position', 'f8', (2,)), ('arm_velocity', 'f8', (2,)),
    ('arm_acceleration', 'f8', (2,)), ('tank_command', 'f8'), ('tank_command_rate', 'f8'),
    ('tank_pid', 'i8'),
]
LAW_REFERENCE = np.dtype(_REFERENCE_FIELDS)
"""A phase's references at one time: q_d1, q_d2 and their rates, q_dt and its rate, and
``tank_pid`` (0: hold with ``w_3 = q_dt``, no PID)."""

LAW_INPUT = np.dtype([('q_bar', 'f8', (3,)), ('q_bar_dot', 'f8', (3,)), *_REFERENCE_FIELDS,
                      ('gains', 'f8', (3,)), ('i_term', 'f8'), ('dt', 'f8')])
"""One cycle's inputs: measured [q1, q2, q_t] and rates, the references (LAW_REFERENCE),
gains (p, i, d), the PID's integral term so far (0 at the phase start) and dt (s, to the
next cycle)."""

LAW_OUTPUT = np.dtype([
    ('generalized_force', 'f8', (3,)), ('demanded_force', 'f8', (3,)),
    ('effort', 'f8', (3,)), ('saturated', 'u1', (3,)), ('tracking_error', 'f8', (3,)),
    ('p_term', 'f8'), ('i_term', 'f8'), ('d_term', 'f8'), ('auxiliary_input', 'f8'),
    ('next_i_term', 'f8'), ('motor_saturated', 'u1', (3,)), ('tank_acceleration', 'f8'),
])
"""One cycle's outputs: u applied and u demanded, motor torques tau, the u saturation flags,
q_d - q (q1, q2, q_t), the PID terms, w_3, the integral term for the next cycle, the
motor-limit flags of tau and the tank's acceleration the model expects of the applied u
(rad/s^2: v_3 of eq. (3) plus the clamp of u_3 over D-bar_33)."""


@njit(cache=True)
def pid_command(p: float, i_term: float, d: float, error: float, error_dot: float
                ) -> tuple[float, float, float]:
    """(p_term, d_term, unclamped command) of ``p e + i_term + d de``: control_toolbox's."""
    p_term = p * error
    d_term = d * error_dot
    return p_term, d_term, p_term + i_term + d_term


@njit(cache=True)
def pid_integrate(i: float, i_term: float, error: float, dt: float, command: float,
                  unclamped: float, antiwindup_strategy: int,
                  tracking_time_constant: float) -> float:
    """Return the integral term for the next cycle, as control_toolbox's ``compute_command``.

    ``back_calculation``: ``i_term += dt (i e + (command - unclamped) / T_t)`` (nothing if
    ``i = 0``). ``conditional_integration``: ``i_term += dt i e`` unless the command is
    clamped and the step would drive it further into the clamp (control_toolbox's
    ``error * cmd_unsat > 0`` for a window around 0, here for any window). ``none``: always.
    """
    increment = dt * i * error
    if antiwindup_strategy == BACK_CALCULATION:
        if i == 0.0:
            return i_term
        return i_term + increment + dt * (command - unclamped) / tracking_time_constant
    if antiwindup_strategy == CONDITIONAL_INTEGRATION:
        if command != unclamped and increment * (unclamped - command) > 0.0:
            return i_term
    return i_term + increment


@njit(cache=True)
def law_cycle(state, constants, out) -> None:
    """One cycle of eqs. (3)-(4): ``state`` (LAW_INPUT) into ``out`` (LAW_OUTPUT)."""
    k1, k2 = constants.k1, constants.k2
    q_bar, q_bar_dot = state.q_bar, state.q_bar_dot
    # Eq. (4): w3 = f1 e_t + f2 de_t + f3 int e_t, e_t = q_dt - q_t.
    tank_error = state.tank_command - q_bar[2]
    tank_error_rate = -q_bar_dot[2] if constants.derivative_on_measurement else (
        state.tank_command_rate - q_bar_dot[2])
    p, i, d = state.gains[0], state.gains[1], state.gains[2]
    if state.tank_pid:
        p_term, d_term, auxiliary = pid_command(p, state.i_term, d, tank_error,
                                                tank_error_rate)
        i_term = state.i_term
    else:
        p_term = i_term = d_term = 0.0
        auxiliary = state.tank_command
    # Eq. (3): u = C-bar dq_bar + G-bar + D-bar v.
    v = np.empty(3)
    for joint in range(2):
        error = state.arm_position[joint] - q_bar[joint]
        error_rate = state.arm_velocity[joint] - q_bar_dot[joint]
        out.tracking_error[joint] = error
        v[joint] = state.arm_acceleration[joint] + k1 * error_rate + k2 * error
    out.tracking_error[2] = tank_error
    v[2] = -k1 * q_bar_dot[2] - k2 * q_bar[2] + k2 * auxiliary
    demanded = out.demanded_force
    arm_tank_inverse_dynamics_row(q_bar, q_bar_dot, v, constants.products,
                                  constants.cross_products, constants.gravity_torques,
                                  constants.gravity_cross_torques,
                                  constants.rotational_inertia, demanded)
    # Saturation |u_i| <= u_p,i, then tau = (u1 + u3, u2 + u3, u3) clipped to the motors'
    # limits; u is then the one the clipped tau applies, u = (tau1 - tau3, tau2 - tau3, tau3).
    limits = constants.torque_limits
    force = out.generalized_force
    for joint in range(3):
        force[joint] = min(max(demanded[joint], -limits[joint]), limits[joint])
        out.saturated[joint] = 1 if abs(demanded[joint]) > limits[joint] else 0
    effort, motors = out.effort, constants.motor_limits
    effort[0] = force[0] + force[2]
    effort[1] = force[1] + force[2]
    effort[2] = force[2]
    clipped = False
    for joint in range(3):
        out.motor_saturated[joint] = 1 if abs(effort[joint]) > motors[joint] else 0
        if out.motor_saturated[joint]:
            effort[joint] = min(max(effort[joint], -motors[joint]), motors[joint])
            clipped = True
    if clipped:
        force[0] = effort[0] - effort[2]
        force[1] = effort[1] - effort[2]
        force[2] = effort[2]
    out.p_term, out.i_term, out.d_term = p_term, i_term, d_term
    out.auxiliary_input = auxiliary
    # u3 = ... + k2 D-bar_33 w3 (D-bar_33 = P_33 + J_33 > 0): the clamp of u3 is a clamp of w3,
    # and the model's tank acceleration is v3 with the clamp's share of it.
    tank_inertia = constants.products[2, 2] + constants.rotational_inertia[2, 2]
    out.tank_acceleration = v[2] + (force[2] - demanded[2]) / tank_inertia
    if not state.tank_pid:
        out.next_i_term = state.i_term
        return
    clamped = auxiliary + (force[2] - demanded[2]) / (k2 * tank_inertia)
    out.next_i_term = pid_integrate(i, state.i_term, tank_error, state.dt, clamped, auxiliary,
                                    constants.antiwindup_strategy,
                                    constants.tracking_time_constant)


@njit(cache=True)
def reference_at(table: np.ndarray, step: float, t: float, state) -> None:
    """Write the references at phase time t (s) from ``table`` into ``state`` (LAW_INPUT).

    ``table`` holds LAW_REFERENCE rows on ``t_k = k step``; at a grid time (within 1e-9
    step) the row is copied exactly, between two rows it is interpolated linearly (a driver
    whose stamps jitter), and from the last row on that row holds (a rest-to-rest phase).
    """
    last = table.shape[0] - 1
    position = t / step
    index = np.int64(np.rint(position))
    if index >= last or last == 0:
        lower, upper, weight = last, last, 0.0
    elif abs(index * step - t) <= 1e-9 * step:
        lower, upper, weight = max(index, 0), max(index, 0), 0.0
    else:
        lower = max(np.int64(np.floor(position)), 0)
        upper, weight = lower + 1, position - lower
    a, b = table[lower], table[upper]
    for n in range(2):
        state.arm_position[n] = a.arm_position[n] + weight * (b.arm_position[n]
                                                              - a.arm_position[n])
        state.arm_velocity[n] = a.arm_velocity[n] + weight * (b.arm_velocity[n]
                                                              - a.arm_velocity[n])
        state.arm_acceleration[n] = a.arm_acceleration[n] + weight * (
            b.arm_acceleration[n] - a.arm_acceleration[n])
    state.tank_command = a.tank_command + weight * (b.tank_command - a.tank_command)
    state.tank_command_rate = a.tank_command_rate + weight * (b.tank_command_rate
                                                              - a.tank_command_rate)
    state.tank_pid = a.tank_pid


@njit(cache=True)
def control_cycle(q_bar: tuple, q_bar_dot: tuple, phase_time: float, dt: float,
                  table: np.ndarray, step: float, gains: np.ndarray, state: np.ndarray,
                  constants: np.ndarray, out: np.ndarray) -> bool:
    """Run the node's cycle in one call: references at ``phase_time``, eqs. (3)-(4), i_term.

    ``state`` (1,) LAW_INPUT keeps the integral term between calls; ``out`` (1,) LAW_OUTPUT.
    Returns whether the motor torques are finite and within the motor limits and u is within
    its limits (else the caller must not send them).
    """
    s, o, c = state[0], out[0], constants[0]
    for n in range(3):
        s.q_bar[n] = q_bar[n]
        s.q_bar_dot[n] = q_bar_dot[n]
        s.gains[n] = gains[n]
    s.dt = dt
    reference_at(table, step, phase_time, s)
    law_cycle(s, c, o)
    s.i_term = o.next_i_term
    safe = math.isfinite(s.i_term)
    for joint in range(3):
        safe = safe and math.isfinite(o.effort[joint]) and (
            abs(o.generalized_force[joint]) <= c.torque_limits[joint]) and (
            abs(o.effort[joint]) <= c.motor_limits[joint])
    return safe


@njit(cache=True)
def law_kernel(states: np.ndarray, constants: np.ndarray, out: np.ndarray) -> None:
    """Run :func:`law_cycle` for every record of ``states`` (N,) into ``out`` (N,)."""
    for row in range(states.shape[0]):
        law_cycle(states[row], constants[0], out[row])


__all__ = ['ANTIWINDUP_CODES', 'BACK_CALCULATION', 'CONDITIONAL_INTEGRATION', 'LAW_CONSTANTS',
           'LAW_INPUT', 'LAW_OUTPUT', 'LAW_REFERENCE', 'NONE', 'control_cycle', 'law_cycle',
           'law_kernel', 'pid_command', 'pid_integrate', 'reference_at']
