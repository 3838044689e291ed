"""The shaped tank reference against closed forms and an independent integration (issue 14)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from slosh_model.description import load_config
from slosh_model.tank_reference import (
    ShapedTankReference,
    Shaper,
    TankLoop,
    pendulum_mode,
    septic_blend,
)

CONFIG = load_config()
SYSTEM = CONFIG.system
ETA_C = CONFIG.design.critical_angle
OMEGA, ZETA = pendulum_mode(SYSTEM, -ETA_C)


def pendulum_residual(motion, end: float, omega: float, zeta: float) -> float:
    """Residual amplitude at ``end`` of eq. (1)'s linearized pendulum row under a tank motion.

    ``q_p'' + (l_t / l_p) q_t'' + omega^2 q_p + 2 zeta omega (q_p' - q_t') = 0`` from rest,
    integrated by solve_ivp (an independent method), then the free oscillation's amplitude.
    """
    ratio = SYSTEM.l_t / SYSTEM.l_p

    def rhs(t, x):
        _, rate, acceleration = motion(np.array([t]))
        return [x[1], -ratio * acceleration[0] - omega ** 2 * x[0]
                - 2.0 * zeta * omega * (x[1] - rate[0])]

    x = solve_ivp(rhs, (0.0, end), [0.0, 0.0], rtol=1e-10, atol=1e-13, max_step=1e-2).y[:, -1]
    damped = omega * math.sqrt(1.0 - zeta ** 2)
    return math.hypot(x[0], (x[1] + zeta * omega * x[0]) / damped)


def septic_motion(start: float, end: float, duration: float):
    """The unshaped septic from start to end, as (q, dq, d2q)."""
    def motion(t):
        sigma, rate, acceleration, _ = septic_blend(t, duration)
        return (start + (end - start) * sigma, (end - start) * rate,
                (end - start) * acceleration)
    return motion


def test_septic_blend_is_rest_to_rest_and_its_rates_are_derivatives():
    t = np.linspace(-0.1, 1.3, 1401)
    sigma, rate, acceleration, jerk = septic_blend(t, 1.2)
    assert sigma[0] == 0.0 and sigma[-1] == 1.0
    for value, derivative in ((sigma, rate), (rate, acceleration), (acceleration, jerk)):
        np.testing.assert_allclose(np.gradient(value, t), derivative,
                                   atol=1e-3 * np.max(np.abs(derivative)) + 0.2)
    edges = septic_blend(np.array([0.0, 1.2]), 1.2)
    for derivative in edges[1:]:
        np.testing.assert_allclose(derivative, 0.0, atol=1e-12)


@pytest.mark.parametrize('kind', ['zv', 'zvd'])
def test_shaper_cancels_its_mode_in_closed_form(kind):
    shaper = Shaper(kind, OMEGA, ZETA)
    assert math.isclose(shaper.amplitudes.sum(), 1.0)
    assert shaper.residual_vibration(OMEGA) < 1e-12
    assert shaper.residual_vibration(0.8 * OMEGA) > 1e-3


def test_zvd_is_flat_at_its_mode():
    shaper = Shaper('zvd', OMEGA, ZETA)
    step = 1e-4 * OMEGA
    slope = (shaper.residual_vibration(OMEGA + step) - shaper.residual_vibration(OMEGA - step))
    assert abs(slope / (2.0 * step)) < 1e-6
    assert shaper.residual_vibration(0.9 * OMEGA) < Shaper('zv', OMEGA, ZETA) \
        .residual_vibration(0.9 * OMEGA)


@pytest.mark.parametrize('kind', ['zv', 'zvd'])
def test_linear_pendulum_residual_under_the_shaped_tilt_is_below_one_percent(kind):
    """Issue 14: residual vibration <= 1 % of the unshaped one at the design frequency."""
    duration = 0.5  # short enough for the unshaped tilt to leave a visible residual
    reference = ShapedTankReference(start=0.0, target=-ETA_C, duration=duration,
                                    frequency=OMEGA, damping=ZETA, shaper=kind)
    unshaped = pendulum_residual(septic_motion(0.0, -ETA_C, duration), duration, OMEGA, ZETA)
    shaped = pendulum_residual(reference.motion, reference.motion_end, OMEGA, ZETA)
    assert unshaped > 1e-3
    assert shaped <= 0.01 * unshaped
    # Off the design frequency the ratio is the closed form's V (LTI superposition).
    off = 0.85 * OMEGA
    ratio = (pendulum_residual(reference.motion, reference.motion_end, off, ZETA)
             / pendulum_residual(septic_motion(0.0, -ETA_C, duration), duration, off, ZETA))
    assert ratio == pytest.approx(reference.impulses.residual_vibration(off, ZETA), rel=1e-3)


@pytest.mark.parametrize('derivative_on_measurement', [False, True])
def test_command_makes_the_tank_loop_track_the_motion(derivative_on_measurement):
    """Eq. (3)'s tank row with eq. (4), integrated independently, follows q_d,t.

    With ``derivative_on_measurement`` the PID's derivative term is ``-d dq_t``.
    """
    loop = TankLoop(k1=CONFIG.design.k1, k2=CONFIG.design.k2, p=1.8566, i=0.5634, d=2.4191,
                    derivative_on_measurement=derivative_on_measurement)
    reference = ShapedTankReference(start=-ETA_C, target=0.0, duration=1.0, frequency=OMEGA,
                                    damping=ZETA, delay=0.3, loop=loop)

    def rhs(t, x):
        q, rate, integral = x
        command, command_rate = reference(t)
        error = command - q
        error_rate = -rate if derivative_on_measurement else command_rate - rate
        w3 = loop.p * error + loop.d * error_rate + loop.i * integral
        return [rate, -loop.k1 * rate - loop.k2 * q + loop.k2 * w3, error]

    t = np.linspace(0.0, 6.0, 601)
    solution = solve_ivp(rhs, (0.0, 6.0), [-ETA_C, 0.0, 0.0], t_eval=t, rtol=1e-9,
                         atol=1e-12, max_step=1e-3)
    desired, _, _ = reference.motion(t)
    np.testing.assert_allclose(solution.y[0], desired, atol=2e-5)
    # The step's command is the target; this one starts where the tank is held (at rest: on
    # measurement the law reads no command rate, and z(0) = 0 fixes e(0), hence de(0)).
    if not derivative_on_measurement:
        assert reference(0.0)[1] == pytest.approx(0.0, abs=1e-9)
    assert reference(1e3)[0] == pytest.approx(0.0, abs=1e-6)


def test_offset_stops_short_of_the_target_towards_the_start():
    forward = ShapedTankReference(start=0.01, target=-ETA_C, duration=1.0, frequency=OMEGA,
                                  damping=ZETA, offset=0.004)
    backward = ShapedTankReference(start=-ETA_C, target=0.0, duration=1.0, frequency=OMEGA,
                                   damping=ZETA, offset=0.004)
    assert forward.end == pytest.approx(-ETA_C + 0.004)
    assert backward.end == pytest.approx(-0.004)
    q, rate = forward(np.array([0.0, forward.motion_end, 50.0]))
    np.testing.assert_allclose(q, [0.01, forward.end, forward.end], atol=1e-12)
    np.testing.assert_allclose(rate, 0.0, atol=1e-8)


@pytest.mark.parametrize('changes', [{'duration': 0.0}, {'delay': -1.5}, {'offset': -1e-3},
                                     {'offset': 1.0}, {'target': math.nan},
                                     {'shaper': 'zvdd'}, {'damping': 1.0},
                                     {'frequency': 0.0}])
def test_bad_parameters_are_rejected(changes):
    arguments = dict(start=0.0, target=-ETA_C, duration=1.0, frequency=OMEGA, damping=ZETA)
    arguments.update(changes)
    with pytest.raises(ValueError):
        ShapedTankReference(**arguments)


def test_loop_without_derivative_gain_is_rejected():
    with pytest.raises(ValueError, match='d > 0'):
        TankLoop(k1=11.0, k2=30.0, p=1.0, i=0.5, d=0.0)


def test_loop_with_derivative_on_measurement_needs_a_proportional_gain_only():
    """On measurement the command solves ``p z' + i z = w_3 + d dq_d``: p > 0, any d."""
    TankLoop(k1=11.0, k2=30.0, p=1.0, i=0.5, d=0.0, derivative_on_measurement=True)
    with pytest.raises(ValueError, match='p > 0'):
        TankLoop(k1=11.0, k2=30.0, p=0.0, i=0.5, d=2.0, derivative_on_measurement=True)


def test_pendulum_mode_is_eq_1_linearized():
    omega, zeta = pendulum_mode(SYSTEM, 0.0)
    assert omega == pytest.approx(math.sqrt(SYSTEM.g / SYSTEM.l_p))
    assert zeta == pytest.approx(SYSTEM.c / (2.0 * SYSTEM.m_p * omega))
    assert pendulum_mode(SYSTEM, -ETA_C)[1] == pytest.approx(zeta * math.cos(ETA_C) ** 2)
