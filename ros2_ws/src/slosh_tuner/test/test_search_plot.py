"""The search's candidate record and its plot (slosh-tune --plot), without ROS."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from slosh_tuner.design import initial_box
from slosh_tuner.evaluation import make_problem
from slosh_tuner.search import SearchSettings, random_search
from slosh_tuner.search_plot import PLOT_DPI, PLOT_SIZE, write_search_plot


def test_recorded_candidates_are_the_search_and_plot_at_the_promised_size(config, tmp_path):
    lower, upper = initial_box(config)
    settings = SearchSettings(max_evaluations=300, time_budget=60.0, record_candidates=True)
    search = random_search(make_problem(config), lower, upper, np.random.default_rng(3),
                           settings)
    assert len(search.candidates_f) == search.evaluations == 300
    assert search.candidates_feasible.sum() == search.feasible_evaluations > 0
    # The archive is exactly the feasible candidates, best first.
    best = np.argmin(np.where(search.candidates_feasible, search.candidates_settling_time,
                              np.inf))
    np.testing.assert_array_equal(search.candidates_f[best], search.best_f)
    assert len(random_search(make_problem(config), lower, upper, np.random.default_rng(3),
                             SearchSettings(max_evaluations=50)).candidates_f) == 0
    path = write_search_plot(
        tmp_path / 'plot.png', search.candidates_f, search.candidates_feasible,
        search.candidates_settling_time, [h.evaluations for h in search.history],
        [h.best_settling_time for h in search.history], lower, upper, search.best_f,
        config.design.paper_gains)
    with Image.open(path) as image:
        assert image.size == (round(PLOT_SIZE[0] * PLOT_DPI), round(PLOT_SIZE[1] * PLOT_DPI))
    with pytest.raises(ValueError, match='must match'):
        write_search_plot(tmp_path / 'bad.png', search.candidates_f,
                          search.candidates_feasible[:3], search.candidates_settling_time, [],
                          [], lower, upper, None, config.design.paper_gains)
