"""The default design call: feasible on both models, faster than the paper, reproducible."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slosh_tuner.design import TuneRequest, check_request, ladder, tune
from slosh_tuner.search import SearchSettings, random_search


def test_paper_gains_pass_the_nonlinear_tilts(default_tune):
    for report in (default_tune.paper_nonlinear_forward, default_tune.paper_nonlinear_backward):
        assert report.feasible, report.violations
        assert math.isnan(report.max_abs_imag) and math.isnan(report.slowest_real_part)
    # Regression values (the lead's run of the offline loop: forward settles at 8.4 s,
    # backward at 12.3 s), as in slosh_controller's test_closed_loop.py; checked
    # independently there by the constraints, not by another settling time.
    assert default_tune.paper_nonlinear_forward.settling_time == pytest.approx(8.4, abs=0.02)
    assert default_tune.paper_nonlinear_backward.settling_time == pytest.approx(12.33, abs=0.02)
    assert default_tune.paper_linear.feasible


def test_default_tune_is_feasible_on_both_models(default_tune):
    assert default_tune.success, default_tune.message
    assert default_tune.linear.feasible, default_tune.linear.violations
    assert default_tune.nonlinear_forward.feasible, default_tune.nonlinear_forward.violations
    assert default_tune.nonlinear_backward.feasible, default_tune.nonlinear_backward.violations
    assert default_tune.linear.eta_margin >= 0.0 and min(default_tune.linear.torque_margin) > 0


def test_default_tune_is_faster_than_the_paper(default_tune):
    assert (default_tune.nonlinear_forward.settling_time
            < default_tune.paper_nonlinear_forward.settling_time)
    assert default_tune.linear.settling_time < default_tune.paper_linear.settling_time


def test_default_tune_reports_its_search(default_tune):
    assert default_tune.evaluations == 2000
    assert 0 < default_tune.feasible_evaluations <= default_tune.evaluations
    assert default_tune.history and default_tune.stop_reason in ('evaluation budget',
                                                                 'converged')
    times = [entry.best_settling_time for entry in default_tune.history]
    assert all(later <= earlier for earlier, later in zip(times, times[1:]))


def test_search_is_reproducible(config):
    """Same request, same answer (the verification after it is deterministic)."""
    request = TuneRequest(seed=3, max_evaluations=600, skip_nonlinear_verification=True)
    first, second = tune(request, config), tune(request, config)
    assert first.f == second.f
    assert first.linear.settling_time == second.linear.settling_time
    other = tune(TuneRequest(seed=4, max_evaluations=600, skip_nonlinear_verification=True),
                 config)
    assert other.f != first.f


def test_box_moves_out_of_the_initial_box(config):
    from slosh_tuner.design import initial_box
    from slosh_tuner.evaluation import make_problem
    lower, upper = initial_box(config)
    result = random_search(make_problem(config), lower, upper, np.random.default_rng(0),
                           SearchSettings(max_evaluations=1500))
    assert result.best_f is not None
    assert np.any((result.best_f < lower) | (result.best_f > upper))


@pytest.mark.parametrize('changes, match', [
    ({'time_budget': -1.0}, 'time_budget'),
    ({'lower_bounds': (0.0, 0.0, 0.0), 'upper_bounds': (1.0, 0.0, 1.0)}, 'lower_bounds'),
    ({'lower_bounds': (0.0, math.nan, 0.0), 'upper_bounds': (1.0, 1.0, 1.0)}, 'finite'),
    ({'torque_limits': (1.0, 2.0)}, '3 elements'),
    ({'max_imag': math.inf}, 'max_imag'),
    ({'operating_point': 0.5}, 'operating_point'),
    ({'linear_model': 'rigid'}, 'linear_model'),
    ({'tank_reference': 'shaped'}, 'tank_reference'),
])
def test_bad_requests_are_refused(changes, match):
    request = TuneRequest(**changes)
    assert match in check_request(request)
    with pytest.raises(ValueError, match=match):
        tune(request)


def test_ladder_spreads_over_settling_times():
    times = np.concatenate([np.full(50, 3.7), np.linspace(3.7, 12.0, 50), [np.inf]])
    times.sort()
    chosen = ladder(times, 8, slowest=11.0)
    assert len(chosen) == 8 and times[chosen[0]] == 3.7
    assert times[chosen[-1]] == pytest.approx(11.0, abs=0.2)
