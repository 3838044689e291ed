"""The Monte Carlo study (slosh_analysis/monte_carlo.py): sampling, batching, results.

The CI study is small (16 runs per scenario, seeded); the paper's gains must not spill in
the nominal ranges (constraint (8), Section III).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from slosh_analysis.monte_carlo import (
    DetuningRanges,
    DisturbanceRanges,
    draw_unit_samples,
    initial_states,
    level_critical_angle,
    run_study,
    sample_plants,
)
from slosh_controller.closed_loop import forward_tilt, simulate_tilt
from slosh_controller.law import PidGains
from slosh_model.description import load_config

PAPER_GAINS = PidGains.from_paper(1.8566, 2.4191, 0.5634)
ETA_C = 0.404


def test_draws_are_seeded_and_in_range():
    a, b = draw_unit_samples(50, 3), draw_unit_samples(50, 3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, draw_unit_samples(50, 4))
    assert a.shape == (50, 7) and np.all(np.abs(a) <= 1.0)


def test_initial_states_ranges():
    unit = draw_unit_samples(500, 0)
    q0, q_dot0 = initial_states('forward', unit, 2.0)
    base = forward_tilt()
    offsets = np.abs(q0 - base.q0)
    assert np.all(offsets[:, :2] == 0.0)
    assert offsets[:, 3].max() <= 2 * 0.03 and offsets[:, 3].max() > 1.8 * 0.03
    assert offsets[:, 2].max() <= 2 * 0.01
    assert np.abs(q_dot0 - base.q_dot0)[:, 2:].max() <= 2 * 0.05
    q0, _ = initial_states('backward', unit, 1.0)
    eta0 = q0[:, 3] - q0[:, 2]
    assert np.all(np.abs(eta0) <= ETA_C) and np.all(np.abs(q0[:, 2]) <= ETA_C)
    assert eta0.min() < ETA_C - 0.025 and q0[:, 2].max() > -ETA_C + 0.009
    raw, _ = initial_states('backward', unit, 1.0, admissible_start=False)
    assert np.any(np.abs(raw[:, 3] - raw[:, 2]) > ETA_C)  # half would start "spilled"
    with pytest.raises(ValueError):
        initial_states('sideways', unit)


def test_sampled_plants_stay_in_the_detuning_ranges():
    system = load_config().system
    plants = sample_plants(draw_unit_samples(100, 1), DetuningRanges())
    levels = np.array([p.h_s for p in plants])
    assert np.all(np.abs(levels / 0.14 - 1.0) <= 0.1 + 1e-12)
    masses = np.array([p.m_t for p in plants])
    assert np.all(np.abs(masses / 1.68 - 1.0) <= 0.1 + 1e-12)
    critical = level_critical_angle(plants)
    assert np.all(np.diff(critical[np.argsort(levels)]) < 0)  # more liquid, less margin
    assert level_critical_angle((system,))[0] == pytest.approx(ETA_C, abs=1e-15)


def test_study_equals_individual_runs():
    """One batched call equals simulate_tilt per sampled run (plant and state)."""
    result = run_study(PAPER_GAINS, 'forward', runs=2, seed=5, factors=(1.0, 2.0),
                       horizon=1.0)
    unit = draw_unit_samples(2, 5)
    plants = sample_plants(unit)
    for k, factor in enumerate((1.0, 2.0)):
        q0, q_dot0 = initial_states('forward', unit, factor)
        for n in range(2):
            single = simulate_tilt(PAPER_GAINS, forward_tilt(q0=q0[n], q_dot0=q_dot0[n],
                                                              horizon=1.0), plant=plants[n])
            assert result.eta_margin[k, n] == pytest.approx(float(single.eta_margin),
                                                            rel=1e-12, abs=1e-15)


@pytest.fixture(scope='module')
def ci_studies():
    return {scenario: run_study(PAPER_GAINS, scenario, runs=16, seed=1, factors=(1.0,))
            for scenario in ('forward', 'backward')}


@pytest.mark.parametrize('scenario', ['forward', 'backward'])
def test_paper_gains_do_not_spill_in_the_nominal_ranges(ci_studies, scenario):
    result = ci_studies[scenario]
    s = result.summary(0)
    print(f"\n{scenario}: spills {s['spills']}/{s['runs']}, violations {s['violations']}, "
          f"margin p1/p50/p99 {s['margin_p1']:.2e}/{s['margin_p50']:.2e}/"
          f"{s['margin_p99']:.2e}, min {s['margin_min']:.2e}")
    assert s['spills'] == 0
    assert all(count == 0 for count in s['violations'].values())
    assert math.isinf(result.first_spill_factor())
    assert result.eta_margin.shape == (1, 16)


def test_ranges_validate():
    with pytest.raises(ValueError):
        DetuningRanges(viscosity=1.5)
    assert DisturbanceRanges().as_array().tolist() == [0.03, 0.05, 0.01, 0.05]
