"""The linearized closed loop of eqs. (5)-(6) (closed_loop/linear.py) against the plant.

References: (6a)'s block structure (Section III); CONVENTIONS.md: the 'locked' model holds the arm
on its trajectory (rows 3-4 of eq. (1) with d2q1 = d2q2 = 0) and its tank/pendulum rows do
not depend on the arm configuration; the 'full' model is the Jacobian of the whole closed
loop and has the higher sloshing frequency. The finite differences below are built from the
plant (slosh_model.dynamics) and the law (slosh_controller.law), not from linear.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from slosh_controller.closed_loop import linearize
from slosh_controller.closed_loop.linear import DEFAULT_ARM_CONFIGURATION
from slosh_controller.law import LawSettings, PhaseReference, PidGains, TankReference, TiltLaw
from slosh_model.description import load_config
from slosh_model.dynamics import (
    coriolis_matrix,
    forward_dynamics,
    gravity_vector,
    liquid_acceleration,
    mass_matrix,
)
from slosh_model.trajectories import HoldPosition

PAPER_GAINS = PidGains.from_paper(1.8566, 2.4191, 0.5634)
ETA_C = 0.404
Q_T0 = -ETA_C  # eq. (10), docs/CONVENTIONS.md: the operating point is -eta_c
STEP = 1e-6  # central-difference step; truncation ~STEP^2, rounding ~1e-16 / STEP


def _law(system, gains=PAPER_GAINS):
    return TiltLaw(system, LawSettings(gains=gains, torque_limits=(1e9, 1e9, 1e9)))


def _full_field(x_r, system, arm=DEFAULT_ARM_CONFIGURATION, q_t0=Q_T0):
    """Continuous closed loop in the deviation state of (5): f(x, r), x of eq. (5).

    Eq. (3) with the arm reference at rest at ``arm`` and w3 = q_t0 + r: hold mode with the
    command q_dt = q_t0 + r gives exactly w3 = q_dt (law.py).
    """
    x, r = x_r[:8], x_r[8]
    q = np.array([arm[0] + x[0], arm[1] + x[1], q_t0 + x[2], x[3]])
    q_dot = x[4:8]
    reference = PhaseReference(HoldPosition(arm), TankReference(target=q_t0 + r),
                               tank_pid=False)
    out = _law(system).update(0.0, 0.0, q[:3], q_dot[:3], reference)
    assert not out.saturated.any()
    return np.concatenate([q_dot, forward_dynamics(q, q_dot, out.generalized_force, system)])


def _locked_field(x_r, system, arm=DEFAULT_ARM_CONFIGURATION, q_t0=Q_T0):
    """Tank/pendulum subsystem with the arm locked at ``arm``: rows 3-4 of eq. (1).

    States [dq_t, q_p, d(dq_t), dq_p] and r. d2q_p = a + b d2q_t is liquid_acceleration with
    prescribed (0, 0, d2q_t); row 3 then gives d2q_t from u3 of eq. (3).
    """
    dq_t, q_p, rate_t, rate_p, r = x_r
    q = np.array([arm[0], arm[1], q_t0 + dq_t, q_p])
    q_dot = np.array([0.0, 0.0, rate_t, rate_p])
    reference = PhaseReference(HoldPosition(arm), TankReference(target=q_t0 + r),
                               tank_pid=False)
    u3 = _law(system).update(0.0, 0.0, q[:3], q_dot[:3], reference).generalized_force[2]
    a = liquid_acceleration(q, q_dot, np.zeros(3), system)
    b = liquid_acceleration(q, q_dot, np.array([0.0, 0.0, 1.0]), system) - a
    d = mass_matrix(q, system)[2]
    h3 = coriolis_matrix(q, q_dot, system)[2] @ q_dot + gravity_vector(q, system)[2]
    tank = (u3 - h3 - d[3] * a) / (d[2] + d[3] * b)
    return np.array([rate_t, rate_p, tank, a + b * tank])


def _jacobian(field, point, **kwargs):
    columns = []
    for k in range(len(point)):
        delta = np.zeros(len(point))
        delta[k] = STEP
        columns.append((field(point + delta, **kwargs) - field(point - delta, **kwargs))
                       / (2 * STEP))
    return np.array(columns).T


@pytest.fixture(scope='module')
def system():
    return load_config().system


@pytest.fixture(scope='module')
def models():
    return {model: linearize(model=model) for model in ('locked', 'full')}


def test_locked_block_structure_of_6a(models):
    lin = models['locked']
    A, B = lin.A, lin.B
    arm_columns = [0, 1, 4, 5]  # e1, e2, de1, de2
    assert np.all(A[6:8][:, arm_columns] == 0.0)  # tank/pendulum rows ignore e
    np.testing.assert_array_equal(A[:4, :4], 0.0)
    np.testing.assert_array_equal(A[:4, 4:], np.eye(4))
    np.testing.assert_array_equal(A[4:6, [0, 1]], -30.0 * np.eye(2))  # -k2 I2
    np.testing.assert_array_equal(A[4:6, [4, 5]], -11.0 * np.eye(2))  # -k1 I2
    assert np.all(B[:4] == 0.0)  # (6b)
    assert lin.operating_point == Q_T0


def test_locked_tank_rows_do_not_depend_on_the_arm():
    reference = linearize(model='locked')
    for arm in [(0.0, 0.0), (np.pi / 2, -np.pi / 2), (1.2, -2.0)]:
        other = linearize(model='locked', arm_configuration=arm)
        np.testing.assert_allclose(other.A[6:8], reference.A[6:8], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(other.B[6:8], reference.B[6:8], rtol=1e-12, atol=1e-12)
    full_a = linearize(model='full', arm_configuration=(0.0, 0.0)).A
    full_b = linearize(model='full').A
    assert np.max(np.abs(full_a[6:8] - full_b[6:8])) > 1e-3  # but the full model does


@pytest.mark.parametrize('arm', [DEFAULT_ARM_CONFIGURATION, (np.pi / 2, -np.pi / 2)])
def test_full_jacobian_matches_finite_differences(system, arm):
    lin = linearize(model='full', arm_configuration=arm)
    numeric = _jacobian(_full_field, np.zeros(9), system=system, arm=arm)
    analytic = np.column_stack([lin.A, lin.B])
    np.testing.assert_allclose(numeric, analytic, rtol=1e-6,
                               atol=1e-6 * np.max(np.abs(analytic)))


def test_locked_model_matches_finite_differences(system, models):
    lin = models['locked']
    index = [2, 3, 6, 7]
    numeric = _jacobian(_locked_field, np.zeros(5), system=system)
    analytic = np.column_stack([lin.A[np.ix_(index, index)], lin.B[index]])
    np.testing.assert_allclose(numeric, analytic, rtol=1e-6,
                               atol=1e-6 * np.max(np.abs(analytic)))


def test_augmented_matches_the_pid_closed_loop(system, models):
    """augmented(gains)[:9, :9] is the Jacobian with eq. (4) closed (z at equilibrium)."""
    f1, f2, f3 = PAPER_GAINS.as_paper()

    def pid_field(state):
        x, z = state[:8], state[8]
        e_t = -x[2]  # q_dt = q_t0
        r = f1 * e_t + f2 * (-x[6]) + f3 * z - Q_T0
        return np.append(_full_field(np.append(x, r), system), e_t)

    z0 = Q_T0 / f3  # r = 0 at x = 0
    numeric = _jacobian(lambda s: pid_field(s), np.append(np.zeros(8), z0))
    analytic = models['full'].augmented(PAPER_GAINS)[:9, :9]
    np.testing.assert_allclose(numeric, analytic, rtol=1e-6,
                               atol=1e-6 * np.max(np.abs(analytic)))
    # the affine column: at z = z0, the constant state's column cancels f3 z0
    affine = models['full'].augmented(PAPER_GAINS)
    np.testing.assert_allclose(affine[:9, :9] @ np.append(np.zeros(8), z0) + affine[:9, 9],
                               0.0, atol=1e-12)


def _sloshing_pair(poles):
    pair = poles[np.abs(poles.imag) > 1.0]
    assert len(pair) == 2
    return pair[pair.imag > 0][0]


def test_sloshing_poles_full_is_faster(models):
    locked = _sloshing_pair(models['locked'].poles(PAPER_GAINS))
    full = _sloshing_pair(models['full'].poles(PAPER_GAINS))
    print(f'\nsloshing poles, paper gains: locked {locked:.4f}, full {full:.4f}')
    for name, model in models.items():
        print(f'{name}: {np.sort_complex(model.poles(PAPER_GAINS))}')
    assert abs(full.imag) > abs(locked.imag)  # docs/CONVENTIONS.md: the arm's reaction raises it
    assert np.all(models['locked'].poles(PAPER_GAINS).real < 0)
    assert np.all(models['full'].poles(PAPER_GAINS).real < 0)
    # locked: the arm's s^2 + k1 s + k2 poles (-5, -6) appear twice, exactly
    arm = np.sort(models['locked'].poles(PAPER_GAINS).real)
    assert np.sum(np.isclose(arm, -5.0, atol=1e-8)) == 2
    assert np.sum(np.isclose(arm, -6.0, atol=1e-8)) == 2


# --- linear vs nonlinear --------------------------------------------------------------


def _nonlinear_pid(system, deviation, horizon):
    """Continuous nonlinear loop with eq. (4), arm held at the default configuration.

    The law's PID integral starts at its equilibrium q_t0 / f3, so that the operating point
    is at rest; the state is deviated by ``deviation`` (8,) from it.
    """
    f3 = PAPER_GAINS.i
    arm = DEFAULT_ARM_CONFIGURATION
    law = _law(system)
    reference = PhaseReference(HoldPosition(arm), TankReference(target=Q_T0))
    offset = np.array([arm[0], arm[1], Q_T0, 0.0, 0.0, 0.0, 0.0, 0.0])

    def field(t, state):
        x, z = state[:8] + offset, state[8]
        law.i_term = np.asarray(f3 * z)  # i_term = i * int e_t
        out = law.update(t, 0.0, x[:3], x[4:7], reference)
        q_ddot = forward_dynamics(x[:4], x[4:], out.generalized_force, system)
        return np.concatenate([x[4:], q_ddot, [out.tracking_error[2]]])

    t = np.linspace(0.0, horizon, 61)
    solution = solve_ivp(field, (0.0, horizon), np.append(deviation, Q_T0 / f3),
                         method='DOP853', rtol=1e-11, atol=1e-13, t_eval=t)
    assert solution.success
    return t, solution.y.T


def test_linear_matches_nonlinear_to_second_order(system, models):
    direction = np.array([0.0, 0.0, 1.0, 0.5, 0.0, 0.0, 2.0, -3.0])  # tank and liquid
    closed = models['full'].augmented(PAPER_GAINS)
    f3 = PAPER_GAINS.i
    errors = []
    for scale in (1e-3, 2e-3):
        t, nonlinear = _nonlinear_pid(system, scale * direction, horizon=3.0)
        start = np.concatenate([scale * direction, [Q_T0 / f3, 1.0]])
        linear = np.array([expm(closed * time) @ start for time in t])[:, :9]
        errors.append(np.max(np.abs(nonlinear - linear)))
        assert errors[-1] < 0.02 * scale  # the linear model captures the response
        response = np.max(np.abs(nonlinear[:, :8]))
        assert response > 0.5 * scale
    print(f'\nmax |nonlinear - full linear|: {errors[0]:.3e} (1e-3), {errors[1]:.3e} (2e-3)')
    assert 3.6 < errors[1] / errors[0] < 4.4  # O(deviation^2)


def test_locked_model_misses_the_arm_reaction(system, models):
    """The locked model's error is first order: it neglects the arm's reaction (CONVENTIONS.md)."""
    direction = np.array([0.0, 0.0, 1.0, 0.5, 0.0, 0.0, 2.0, -3.0])
    closed = models['locked'].augmented(PAPER_GAINS)
    scale = 1e-3
    t, nonlinear = _nonlinear_pid(system, scale * direction, horizon=3.0)
    start = np.concatenate([scale * direction, [Q_T0 / PAPER_GAINS.i, 1.0]])
    linear = np.array([expm(closed * time) @ start for time in t])
    tank_liquid = [2, 3]
    assert np.max(np.abs(nonlinear[:, tank_liquid] - linear[:, tank_liquid])) > 0.05 * scale
