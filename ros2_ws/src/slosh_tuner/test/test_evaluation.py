"""Section III's constraints on the linear model, and the paper's gains."""

from __future__ import annotations

import numpy as np
import pytest

from slosh_model.constraints import settling_time
from slosh_tuner.evaluation import (
    evaluate_linear,
    interpolated_settling_time,
    make_problem,
    slow_mode_oscillates,
)


@pytest.fixture(scope='module')
def problem(config):
    return make_problem(config)


def test_paper_gains_are_feasible_on_the_linear_model(config, problem):
    result = evaluate_linear(problem, np.array([config.design.paper_gains]))
    assert result.feasible[0], result.violations(0)
    # Regression values (the lead's run of this evaluation, no closed form): poles -0.266
    # (slowest) and |Im| 14.89 < i_m = 15. The constraint they stand for, stability and
    # |Im| < i_m, is checked on its own by feasible[0] above.
    assert result.slowest_real_part[0] == pytest.approx(-0.266, abs=1e-3)
    assert result.max_abs_imag[0] == pytest.approx(14.894, abs=1e-3)
    assert 0.0 <= result.eta_margin[0] < 0.01
    assert np.all(result.torque_margin[0] > 0.0)
    assert 5.0 < result.settling_time[0] < 20.0


def test_each_constraint_can_fail(config, problem):
    candidates = np.array([
        [-2.0, 0.0, 0.0],   # unstable: (a)
        [3.9, 0.09, 3.6],   # past the linear optimum: (b) or (c)
    ])
    result = evaluate_linear(problem, candidates)
    assert 'stability' in result.violations(0)
    assert not result.feasible[1]
    tight = make_problem(config, torque_limits=np.array([572.79, 191.69, 1.0]))
    assert 'torque' in evaluate_linear(tight, np.array([config.design.paper_gains])
                                       ).violations(0)


def test_interpolated_settling_time_refines_the_grid():
    t = np.linspace(0.0, 10.0, 1001)
    signal = np.exp(-t)
    grid = settling_time(t, signal, 0.0, 0.05)
    exact = -np.log(0.05)
    refined = interpolated_settling_time(t, signal, 0.05)
    assert abs(refined - exact) < 1e-4 < abs(grid - exact)
    assert interpolated_settling_time(t, np.ones_like(t), 0.5) == np.inf
    assert interpolated_settling_time(t, np.zeros_like(t), 0.5) == 0.0


def test_slow_mode_oscillation():
    assert slow_mode_oscillates(np.array([-1.0 + 2.0j, -1.0 - 2.0j, -3.0]))
    assert not slow_mode_oscillates(np.array([-0.5, -1.0 + 2.0j, -1.0 - 2.0j]))


def test_bad_problem_is_rejected(config):
    with pytest.raises(ValueError, match='linear_model'):
        make_problem(config, model='rigid')
    with pytest.raises(ValueError, match='torque_limits'):
        make_problem(config, torque_limits=np.array([1.0, -1.0, 1.0]))
