"""The motion rule of design.torque_limits: nominal tilt, need, and the box within the motors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from slosh_model.description import load_config
from slosh_model.dynamics import coriolis_matrix, gravity_vector, mass_matrix
from slosh_model.joint_space import motor_torques
from slosh_model.kinematics import inverse_kinematics
from slosh_model.torque_limits import (
    NOMINAL_TILT_DT,
    NOMINAL_TILT_SETTLING,
    NominalTankLoop,
    limits_within_motors,
    motor_factors,
    nominal_tank_tilt,
    torque_need,
)
from slosh_model.trajectories import GraspLine, HoldPosition, tuning_trajectory


def test_nominal_tilt_is_the_closed_form_of_the_pd_loop():
    """f3 = 0: q'' + (k1 + k2 f2) q' + k2 (1 + f1) q = k2 f1 q_c, two real poles, from rest."""
    k1, k2, f1, f2 = 11.0, 30.0, 1.5, 0.5
    loop = NominalTankLoop(k1, k2, (f1, f2, 0.0))
    t = np.arange(0.0, 3.0, 1e-3)
    target = -0.4
    q, rate, acceleration = nominal_tank_tilt(loop, 0.0, 0.0, target, t)
    poles = np.roots([1.0, k1 + k2 * f2, k2 * (1.0 + f1)])
    assert np.all(np.isreal(poles))
    r1, r2 = np.real(poles)
    final = f1 * target / (1.0 + f1)
    expected = final * (1.0 - (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1))
    expected_rate = final * r1 * r2 * (np.exp(r2 * t) - np.exp(r1 * t)) / (r2 - r1)
    np.testing.assert_allclose(q, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rate, expected_rate, rtol=0, atol=1e-11)
    assert acceleration[0] == pytest.approx(k2 * f1 * target, rel=1e-14)


def test_nominal_tilt_with_the_integral_matches_an_ode_solver():
    """The paper's gains, from a moving start: the exact discretization against RK45."""
    design = load_config().design
    loop = NominalTankLoop(design.k1, design.k2, design.paper_gains)
    t = np.arange(0.0, 4.0, 2e-3)
    q, rate, acceleration = nominal_tank_tilt(loop, 0.01, 0.05, -0.404, t)
    solution = solve_ivp(lambda _, x: loop.matrix @ x + loop.input_vector * -0.404,
                         (0.0, t[-1]), [0.01, 0.05, 0.0], t_eval=t, method='Radau',
                         rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(q, solution.y[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rate, solution.y[1], rtol=0, atol=1e-8)
    derivative = np.array([loop.matrix @ x + loop.input_vector * -0.404
                           for x in solution.y.T])[:, 1]
    np.testing.assert_allclose(acceleration, derivative, rtol=0, atol=1e-6)


@pytest.mark.parametrize(('gains', 'stable'), [((1.8566, 2.4191, 0.5634), True),
                                               ((1.0, 0.0, 0.0), True),
                                               ((0.0, 0.0, 400.0), False)])
def test_tank_loop_stability_is_routh_hurwitz(gains, stable):
    """The Routh-Hurwitz rule agrees with the eigenvalues of A."""
    loop = NominalTankLoop(11.0, 30.0, gains)
    assert loop.stable is stable
    eigenvalues = np.linalg.eigvals(loop.matrix)
    if gains[2] == 0.0:
        eigenvalues = eigenvalues[np.abs(eigenvalues) > 1e-12]  # the decoupled integral
    assert bool(np.all(eigenvalues.real < 0.0)) is stable


def test_heavy_tank_needs_the_backward_start_by_hand():
    """A 1 kg m^2 tank: u3 peaks as the backward tilt starts, u3 = D33 k2 (1 + f1) eta_c - G3.

    At rest at -eta_c with the integral at 0 the command steps by eta_c, so the tank's
    acceleration is k2 (f1 eta_c - (-eta_c)) and gravity helps it back:
    G3 = g (m_t (l_t + l_ct) + m_p l_t) sin(-eta_c).
    """
    config = load_config()
    s = config.system.replace(I_t=1.0)
    design = config.design
    loop = NominalTankLoop(design.k1, design.k2, design.paper_gains)
    need = torque_need(s, loop, design.critical_angle, config.grasp_path,
                       config.initial_values)
    eta_c, f1 = design.critical_angle, design.paper_gains[0]
    inertia = s.I_t + s.m_t * (s.l_t + s.l_ct) ** 2 + s.m_p * s.l_t ** 2
    moment = s.m_t * (s.l_t + s.l_ct) + s.m_p * s.l_t
    by_hand = inertia * design.k2 * (1.0 + f1) * eta_c - s.g * moment * math.sin(eta_c)
    assert need[2] == pytest.approx(by_hand, rel=1e-12)


def _need_by_the_full_matrices(config) -> np.ndarray:
    """The need again: RK45 for the tank, rows 1-3 of D q'' + C q' + G with the liquid at 0."""
    s, design, path, values = (config.system, config.design, config.grasp_path,
                               config.initial_values)
    loop = NominalTankLoop(design.k1, design.k2, design.paper_gains)
    eta_c = design.critical_angle
    end = tuple(inverse_kinematics(np.asarray(path.end), s))
    tuning = tuning_trajectory(values)
    need = np.zeros(3)
    for arm, duration, start, start_rate, target in (
            (GraspLine(path.start, path.end, path.duration, s), path.duration,
             values.section_iv_q[2], values.section_iv_q_dot[2], -eta_c),
            (HoldPosition(end), 0.0, -eta_c, 0.0, 0.0),
            (tuning, tuning.duration, -eta_c * (1.0 - values.tuning_tank_offset_fraction),
             values.tuning_tank_rate, -eta_c)):
        t = np.arange(0.0, duration + NOMINAL_TILT_SETTLING + 0.5 * NOMINAL_TILT_DT,
                      NOMINAL_TILT_DT)
        tank = solve_ivp(lambda _, x: loop.matrix @ x + loop.input_vector * target,
                         (0.0, t[-1]), [start, start_rate, 0.0], t_eval=t, method='DOP853',
                         rtol=1e-11, atol=1e-13).y
        tank_acceleration = loop.matrix[1] @ tank + loop.input_vector[1] * target
        reference = arm(t)
        q = np.column_stack([reference.position, tank[0], np.zeros_like(t)])
        q_dot = np.column_stack([reference.velocity, tank[1], np.zeros_like(t)])
        q_ddot = np.column_stack([reference.acceleration, tank_acceleration,
                                  np.zeros_like(t)])
        u = (np.einsum('nij,nj->ni', mass_matrix(q, s), q_ddot)
             + np.einsum('nij,nj->ni', coriolis_matrix(q, q_dot, s), q_dot)
             + gravity_vector(q, s))[:, :3]
        rest = gravity_vector(np.append(reference.position[-1], [target, 0.0]), s)[:3]
        need = np.maximum(need, np.max(np.abs(np.vstack([u, rest])), axis=0))
    return need


@pytest.mark.parametrize('name', ['', 'compact_arm'])
def test_need_matches_a_second_method(name):
    """The closed form of eq. (3) on the exact tilt equals the full D, C, G on an ODE solve."""
    config = load_config(name or None)
    design = config.design
    need = torque_need(config.system, NominalTankLoop(design.k1, design.k2,
                                                      design.paper_gains),
                       design.critical_angle, config.grasp_path, config.initial_values)
    np.testing.assert_allclose(need, _need_by_the_full_matrices(config), rtol=1e-6)


def test_box_within_the_motors_by_hand():
    """Need (100, 50, 10), motors (150, 150, 25): lambda = 150 / 110, u2 keeps s n2."""
    need = np.array([100.0, 50.0, 10.0])
    motors = np.array([150.0, 150.0, 25.0])
    np.testing.assert_allclose(motor_factors(need, motors), [150 / 110, 150 / 60, 25 / 10])
    limits = limits_within_motors(need, motors, safety_factor=2.0)
    factor = 150.0 / 110.0
    np.testing.assert_allclose(limits, [150.0 - 10.0 * factor, 100.0, 10.0 * factor],
                               rtol=1e-14)
    assert np.all(motor_torques(limits) <= motors * (1.0 + 1e-15))
    assert np.all(limits >= factor * need)
    np.testing.assert_allclose(limits_within_motors(need, motors * 10.0, 2.0), 2.0 * need)


def test_a_motor_that_binds_exactly_gives_its_own_limit():
    """The tank motor binds: u3 is its limit (never above), u1 what joint 1 has left."""
    limits = limits_within_motors(np.array([100.0, 50.0, 27.1]), np.array([150.0, 150.0, 28.0]))
    assert limits[2] <= 28.0 and limits[2] == pytest.approx(28.0, rel=1e-15)
    np.testing.assert_allclose(limits[:2], [122.0, 100.0], rtol=1e-15)
