"""Grasp-point kinematics and the paper's arm references (kinematics, trajectories)."""

from __future__ import annotations

import numpy as np
import pytest

from slosh_model.description import load_config
from slosh_model.kinematics import grasp_point, inverse_kinematics, joint_rates
from slosh_model.trajectories import (
    GraspLine,
    HoldPosition,
    paper_tuning_trajectory,
    quintic_blend,
)


def _section_iv_line(system) -> GraspLine:
    path = load_config().grasp_path
    return GraspLine(path.start, path.end, path.duration, system)


def test_inverse_kinematics_branch_at_start(system):
    """IK of (1, 1) is Section IV's (q1, q2) = (pi/2, -pi/2)."""
    np.testing.assert_allclose(inverse_kinematics(np.array([1.0, 1.0]), system),
                               [np.pi / 2, -np.pi / 2], rtol=0, atol=1e-15)


def test_inverse_kinematics_round_trip(system, rng):
    """grasp_point(IK(p)) = p on the whole reachable annulus 0 < |p| < l1 + l2, q2 <= 0."""
    radius = rng.uniform(0.05, 1.999, 500)
    angle = rng.uniform(-np.pi, np.pi, 500)
    points = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    q = inverse_kinematics(points, system)
    assert np.all(q[:, 1] <= 0.0)
    # Near full extension arccos amplifies rounding: cos q2 error eps -> q2 error sqrt(eps).
    np.testing.assert_allclose(grasp_point(q[:, 0], q[:, 1], system), points, rtol=0,
                               atol=1e-9)


@pytest.mark.parametrize('point', [(2.5, 0.0), (0.0, -2.01), (1.5, 1.5)])
def test_inverse_kinematics_rejects_unreachable(system, point):
    """Points beyond l1 + l2 = 2 m raise ValueError."""
    with pytest.raises(ValueError, match='reachable'):
        inverse_kinematics(np.array(point), system)


def test_quintic_blend_is_half_alpha():
    """0.5 alpha(t), alpha = (3 t^5 - 15 t^4 + 20 t^3) / 8 of Section IV, is sigma (T = 2 s)."""
    t = np.linspace(0.0, 2.0, 401)
    alpha = (3 * t ** 5 - 15 * t ** 4 + 20 * t ** 3) / 8  # Section IV
    alpha_dot = (15 * t ** 4 - 60 * t ** 3 + 60 * t ** 2) / 8
    alpha_ddot = (60 * t ** 3 - 180 * t ** 2 + 120 * t) / 8
    sigma, sigma_dot, sigma_ddot = quintic_blend(t, 2.0)
    # Same polynomial, different evaluation order: a few ulps of O(1) values.
    np.testing.assert_allclose(sigma, 0.5 * alpha, rtol=0, atol=1e-14)
    np.testing.assert_allclose(sigma_dot, 0.5 * alpha_dot, rtol=0, atol=1e-13)
    np.testing.assert_allclose(sigma_ddot, 0.5 * alpha_ddot, rtol=0, atol=1e-13)
    # Rest to rest: zero rates at both ends, held outside [0, T].
    end = quintic_blend(np.array([-1.0, 0.0, 2.0, 3.0]), 2.0)
    np.testing.assert_array_equal(end[0], [0.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(end[1], 0.0)
    np.testing.assert_array_equal(end[2], 0.0)


def test_grasp_line_ends(system):
    """Section IV: from (1, 1) at t = 0 to (1.8 cos(pi/4), 1.8 sin(pi/4)) at t = 2, at rest."""
    line = _section_iv_line(system)
    end = 1.8 * np.array([np.cos(np.pi / 4), np.sin(np.pi / 4)])  # Section IV's x_d(2), y_d(2)
    np.testing.assert_allclose(line.end, end, rtol=1e-15)
    points, rates, accelerations = line.point(np.array([0.0, 2.0]))
    np.testing.assert_allclose(points, [[1.0, 1.0], end], rtol=1e-15)
    np.testing.assert_array_equal(rates, 0.0)
    np.testing.assert_array_equal(accelerations, 0.0)
    reference = line(np.array([0.0, 2.0]))
    np.testing.assert_allclose(grasp_point(reference.position[:, 0], reference.position[:, 1],
                                           system), [[1.0, 1.0], end], rtol=0, atol=1e-14)
    np.testing.assert_array_equal(reference.velocity, 0.0)


def test_grasp_line_follows_paper_formula(system):
    """x_d = 1 + 0.5 (1.8 cos(pi/4) - 1) alpha(t), likewise y_d (Section IV)."""
    line = _section_iv_line(system)
    t = np.linspace(0.0, 2.0, 81)
    alpha = (3 * t ** 5 - 15 * t ** 4 + 20 * t ** 3) / 8
    x_d = 1 + 0.5 * (1.8 * np.cos(np.pi / 4) - 1) * alpha
    y_d = 1 + 0.5 * (1.8 * np.sin(np.pi / 4) - 1) * alpha
    np.testing.assert_allclose(line.point(t)[0], np.stack([x_d, y_d], axis=1), rtol=0,
                               atol=1e-14)


def test_grasp_line_joint_rates_match_finite_differences(system):
    """The closed-form dq, d2q of joint_rates match central differences of IK along the line.

    Step h = 1e-4 s: truncation h^2 |q'''| / 6 ~ 1e-8 (|q'''| ~ 5 rad/s^3), rounding
    eps / h ~ 1e-12 for dq and eps / h^2 ~ 1e-8 for d2q; tolerance 1e-6.
    """
    line = _section_iv_line(system)
    h = 1e-4
    t = np.linspace(0.05, 1.95, 39)

    def position(time):
        return inverse_kinematics(line.point(time)[0], system)
    reference = line(t)
    velocity = (position(t + h) - position(t - h)) / (2 * h)
    acceleration = (position(t + h) - 2 * position(t) + position(t - h)) / h ** 2
    np.testing.assert_allclose(reference.velocity, velocity, rtol=0, atol=1e-6)
    np.testing.assert_allclose(reference.acceleration, acceleration, rtol=0, atol=1e-6)


def test_joint_rates_are_jacobian_inverse(system, rng):
    """Velocity dp = J dq for joint_rates' dq at random poses away from the singularity q2 = 0."""
    q = np.stack([rng.uniform(-np.pi, np.pi, 50), rng.uniform(-2.8, -0.3, 50)], axis=1)
    rate = rng.uniform(-1, 1, (50, 2))
    q_dot, _ = joint_rates(q, rate, np.zeros((50, 2)), system)
    h = 1e-6
    moved = grasp_point(q[:, 0] + h * q_dot[:, 0], q[:, 1] + h * q_dot[:, 1], system)
    back = grasp_point(q[:, 0] - h * q_dot[:, 0], q[:, 1] - h * q_dot[:, 1], system)
    np.testing.assert_allclose((moved - back) / (2 * h), rate, rtol=0, atol=1e-7)


@pytest.mark.parametrize('duration', [0.0, -1.0])
def test_grasp_line_rejects_bad_duration(system, duration):
    """A non-positive duration raises ValueError naming the field."""
    with pytest.raises(ValueError, match='duration'):
        GraspLine((1.0, 1.0), (1.2, 1.2), duration, system)


def test_grasp_line_rejects_unreachable_or_non_finite(system):
    """An unreachable end point or a NaN coordinate raise ValueError."""
    with pytest.raises(ValueError, match='reachable'):
        GraspLine((1.0, 1.0), (1.6, 1.6), 2.0, system)
    with pytest.raises(ValueError, match='finite'):
        GraspLine((1.0, np.nan), (1.2, 1.2), 2.0, system)


def test_paper_tuning_trajectory_piecewise_formulas():
    """Section III: q_d1 = 0.125 pi (t^2 + 2), 0.125 pi (-t^2 + 4 t); q_d2 = 0.1 pi (t^2 - 2),
    0.1 pi (-t^2 + 4 t - 4), on [0, 1] and [1, 2].
    """  # noqa: D205, D400
    t1 = np.linspace(0.0, 1.0, 51)
    t2 = np.linspace(1.0, 2.0, 51)
    first, second = paper_tuning_trajectory(t1), paper_tuning_trajectory(t2)
    np.testing.assert_allclose(first.position[:, 0], 0.125 * np.pi * (t1 ** 2 + 2), rtol=1e-14)
    np.testing.assert_allclose(first.position[:, 1], 0.1 * np.pi * (t1 ** 2 - 2), rtol=1e-14)
    np.testing.assert_allclose(second.position[:, 0], 0.125 * np.pi * (-t2 ** 2 + 4 * t2),
                               rtol=1e-14)
    np.testing.assert_allclose(second.position[:, 1], 0.1 * np.pi * (-t2 ** 2 + 4 * t2 - 4),
                               rtol=0, atol=1e-15)
    # Derivatives of the same formulas.
    np.testing.assert_allclose(first.velocity, np.outer(2 * t1, [0.125 * np.pi, 0.1 * np.pi]),
                               rtol=1e-14)
    np.testing.assert_allclose(second.velocity,
                               np.outer(4 - 2 * t2, [0.125 * np.pi, 0.1 * np.pi]), rtol=0,
                               atol=1e-15)
    np.testing.assert_allclose(first.acceleration[:-1], [[0.25 * np.pi, 0.2 * np.pi]] * 50)
    np.testing.assert_allclose(second.acceleration[1:-1], [[-0.25 * np.pi, -0.2 * np.pi]] * 49)
    # Held outside [0, 2].
    outside = paper_tuning_trajectory(np.array([-1.0, 3.0]))
    np.testing.assert_allclose(outside.position, [[0.25 * np.pi, -0.2 * np.pi],
                                                  [0.5 * np.pi, 0.0]], atol=1e-15)
    np.testing.assert_array_equal(outside.velocity, 0.0)
    np.testing.assert_array_equal(outside.acceleration, 0.0)


def test_paper_tuning_trajectory_continuity_and_derivatives():
    """Position and velocity are continuous at t = 1; rates match central differences.

    Quadratics: the central difference of position is exact up to rounding (eps / h); that
    of velocity is exact away from t = 1, the only kink of the velocity.
    """
    h = 1e-6
    before, after = paper_tuning_trajectory(1.0 - 1e-12), paper_tuning_trajectory(1.0 + 1e-12)
    np.testing.assert_allclose(before.position, after.position, rtol=0, atol=1e-11)
    np.testing.assert_allclose(before.velocity, after.velocity, rtol=0, atol=1e-11)
    t = np.concatenate([np.linspace(0.01, 0.99, 30), np.linspace(1.01, 1.99, 30)])
    reference = paper_tuning_trajectory(t)
    plus, minus = paper_tuning_trajectory(t + h), paper_tuning_trajectory(t - h)
    np.testing.assert_allclose(reference.velocity, (plus.position - minus.position) / (2 * h),
                               rtol=0, atol=1e-8)
    np.testing.assert_allclose(reference.acceleration,
                               (plus.velocity - minus.velocity) / (2 * h), rtol=0, atol=1e-8)


def test_hold_position(system):
    """HoldPosition returns the held pose with zero rates, shaped like t."""
    reference = HoldPosition((0.3, -0.4))(np.zeros((2, 3)))
    assert reference.position.shape == (2, 3, 2)
    np.testing.assert_array_equal(reference.position[..., 0], 0.3)
    np.testing.assert_array_equal(reference.velocity, 0.0)


def test_tuning_trajectory_of_the_packaged_description_is_section_iii():
    """The description's arm_start/arm_end rebuild the paper's quadratics to rounding."""
    from slosh_model.description import load_config
    from slosh_model.trajectories import tuning_trajectory
    t = np.linspace(-0.5, 2.5, 61)
    ours, paper = tuning_trajectory(load_config().initial_values)(t), paper_tuning_trajectory(t)
    for name in ('position', 'velocity', 'acceleration'):
        np.testing.assert_allclose(getattr(ours, name), getattr(paper, name), rtol=0,
                                   atol=1e-14)
