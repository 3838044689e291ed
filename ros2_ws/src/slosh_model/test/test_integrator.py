"""RK4 against solve_ivp, its order, and energy conservation (integrator.py, dynamics.py)."""

from __future__ import annotations

import numpy as np
import pytest

from slosh_model.description import initial_state
from slosh_model.dynamics import (
    gravity_vector,
    kinetic_energy,
    plant_vector_field,
    potential_energy,
)
from slosh_model.integrator import reference_step, rk4_step, simulate_reference


def _section_iv_state() -> np.ndarray:
    q, q_dot = initial_state('section_iv')  # Section IV: q(0-), dq(0-)
    return np.concatenate([q, q_dot])


def _smooth_input(system):
    """Gravity-holding forces at the Section IV pose plus a 0.5 Hz sinusoid.

    The pose (link 1 upright) is unstable, so the arm drifts (q1 reaches ~2.3 rad in 2 s),
    but smoothly: a good integrator test, not a physical scenario.
    """
    q0, _ = initial_state('rest')
    hold = gravity_vector(q0, system)[:3]

    def u_of_t(t: float) -> np.ndarray:
        return hold + np.array([2.0, 1.0, 0.1]) * np.sin(2.0 * np.pi * 0.5 * t)
    return u_of_t


def _energy(x: np.ndarray, system) -> float:
    return float(kinetic_energy(x[:4], x[4:], system) + potential_energy(x[:4], system))


def _rk4_run(x0, system, dt, duration, u_of_t=None, substeps=1):
    x = x0.copy()
    steps = int(round(duration / dt))
    zero = np.zeros(3)
    for index in range(steps):
        u = zero if u_of_t is None else u_of_t(index * dt)
        x = rk4_step(plant_vector_field, index * dt, x, u, dt, system, substeps=substeps)
    return x


def test_rk4_step_exact_for_cubic():
    """RK4 integrates dx/dt = 3 t^2 + u exactly (its order covers cubics), batched."""
    def field(t, x, u, params):
        return np.broadcast_to(3.0 * t ** 2 + u, x.shape)
    x = np.zeros((5, 2))
    u = np.full((5, 2), 0.5)
    out = rk4_step(field, 1.0, x, u, 0.5, None)
    np.testing.assert_allclose(out, 1.5 ** 3 - 1.0 + 0.25, rtol=1e-15)
    out = rk4_step(field, 1.0, x, u, 0.5, None, substeps=3)
    np.testing.assert_allclose(out, 1.5 ** 3 - 1.0 + 0.25, rtol=1e-14)


@pytest.mark.slow
def test_rk4_matches_solve_ivp_zero_order_hold(system):
    """RK4 with a 10 ms zero-order-hold input vs reference_step (DOP853, rtol 1e-10), 2 s.

    Halving the RK4 step (substeps 4, 8, 16: h = 2.5, 1.25, 0.625 ms) must cut the error
    ~16x (global order 4). Measured ratios 25, 22, 20, 17.5 for substeps 1 to 16: they
    approach 16 from above, so the band is (12, 24). With 10 substeps (1 ms, the plant's
    rate) the error is ~2e-9 (bound 1e-7); the reference itself is good to ~5e-13.
    """
    period = 0.01
    u_of_t = _smooth_input(system)
    x0 = _section_iv_state()
    reference = x0.copy()
    for index in range(200):
        reference = reference_step(plant_vector_field, index * period, reference,
                                   u_of_t(index * period), period, system)
    errors = []
    for substeps in (4, 8, 16, 10):
        x = _rk4_run(x0, system, period, 2.0, u_of_t, substeps=substeps)
        errors.append(np.abs(x - reference).max())
    ratios = np.array(errors[:2]) / np.array(errors[1:3])
    print(f'RK4 vs DOP853 over 2 s: errors {errors}, halving ratios {ratios}')
    assert np.all((ratios > 12.0) & (ratios < 24.0)), ratios  # 2^4 = 16
    assert errors[3] < 1e-7


@pytest.mark.slow
def test_rk4_matches_simulate_reference_constant_input(system):
    """RK4 at 1 ms vs simulate_reference at rtol 1e-10 on a constant input, 2 s.

    The error estimate from the ZOH test (C h^4 with C from 10 ms) bounds it at ~1e-8.
    """
    q0, _ = initial_state('rest')
    u = gravity_vector(q0, system)[:3] + np.array([1.0, 0.5, 0.05])
    x0 = _section_iv_state()
    t_eval = np.array([0.0, 1.0, 2.0])
    reference = simulate_reference(plant_vector_field, x0, lambda t: u, (0.0, 2.0), system,
                                   t_eval=t_eval)
    np.testing.assert_array_equal(reference[0], x0)
    x = _rk4_run(x0, system, 1e-3, 2.0, lambda t: u)
    assert np.abs(x - reference[-1]).max() < 1e-6


@pytest.mark.slow
def test_energy_conserved_without_damping_and_input(system):
    """With c = 0, u = 0 the kinetic + potential energy is conserved; report RK4's drift.

    From the Section IV state the arm falls freely (u = 0 means zero generalized forces),
    a chaotic 4-link pendulum that reaches ~150 rad/s on the liquid joint. RK4's energy
    error is O(h^4) per unit time: over the first 1 s, before the trajectories of different
    steps part, halving dt must cut the drift 16x (band 11-23). Over 10 s at dt = 1 ms we
    measured 1.6e-3 to 4.8e-3 J (0.9e-5 to 2.6e-5 of the initial 186 J; the chaotic path,
    hence the drift, depends on the rounding of the solver); the bound allows ~10x.
    """
    free = system.replace(c=0.0)
    x0 = _section_iv_state()
    initial = _energy(x0, free)

    drifts = []
    for dt in (4e-3, 2e-3, 1e-3):
        x = x0.copy()
        worst = 0.0
        for index in range(int(round(1.0 / dt))):
            x = rk4_step(plant_vector_field, index * dt, x, np.zeros(3), dt, free)
            worst = max(worst, abs(_energy(x, free) - initial))
        drifts.append(worst)
    ratios = np.array(drifts[:2]) / np.array(drifts[1:])
    print(f'energy drift over 1 s at dt = 4, 2, 1 ms: {drifts} J, ratios {ratios}')
    assert np.all((ratios > 11.0) & (ratios < 23.0)), ratios

    x = x0.copy()
    worst = 0.0
    dt = 1e-3
    for index in range(10_000):
        x = rk4_step(plant_vector_field, index * dt, x, np.zeros(3), dt, free)
        if index % 10 == 9:
            worst = max(worst, abs(_energy(x, free) - initial))
    print(f'energy drift over 10 s at dt = 1 ms: max |dE| = {worst:.3e} J, '
          f'relative {worst / abs(initial):.3e} (E0 = {initial:.6f} J)')
    assert worst / abs(initial) < 3e-4


def test_viscous_power_balance(system):
    """With c > 0 and u = 0: dE/dt = tau_c dq_p along the motion (power of the 4th row).

    The torque sits on the q_p row, so its power is tau_c dq_p =
    -c l_p^2 cos^2(q_t) (dq_p - dq_t) dq_p: not sign-definite, since it is not a relative
    (tank-to-liquid) damper. Check the power balance, not dissipation.
    """
    x = _section_iv_state()
    dt = 1e-4
    from slosh_model.dynamics import viscous_torque
    for index in range(200):
        before = _energy(x, system)
        power = float(viscous_torque(x[:4], x[4:], system) * x[7])
        x_next = rk4_step(plant_vector_field, index * dt, x, np.zeros(3), dt, system)
        power_next = float(viscous_torque(x_next[:4], x_next[4:], system) * x_next[7])
        # Trapezoid rule: error dt^3 |P''| / 12, far below 1e-9 J here.
        assert _energy(x_next, system) - before == pytest.approx(
            0.5 * dt * (power + power_next), abs=1e-9)
        x = x_next
