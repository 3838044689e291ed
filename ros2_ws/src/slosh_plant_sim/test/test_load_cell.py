"""The load cell's reading: the static weight of tank plus liquid, plus seeded noise (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest

from slosh_model.description import load_config
from slosh_model.liquid import full_tank_weight, static_weight
from slosh_plant_sim.load_cell import LoadCell

SYSTEM = load_config().system
WEIGHT_AT_V0 = (1.68 + 2.744) * 9.81
"""(m_t + rho V0) g for Table I, N."""
FULL_TANK = (1.68 + 1000.0 * 0.14 * 0.14 * 0.17) * 9.81
"""The full scale: the tank filled to the rim, N."""


def test_weights_by_hand():
    assert static_weight(SYSTEM, 2.744e-3) == pytest.approx(WEIGHT_AT_V0, rel=1e-12)
    assert static_weight(SYSTEM, 0.0) == pytest.approx(1.68 * 9.81, rel=1e-12)
    assert full_tank_weight(SYSTEM) == pytest.approx(FULL_TANK, rel=1e-12)


def test_without_noise_the_reading_is_the_weight():
    cell = LoadCell(SYSTEM, 0.0, 0)
    assert cell.reading(2.744e-3) == static_weight(SYSTEM, 2.744e-3)
    assert cell.reading(1e-3) == static_weight(SYSTEM, 1e-3)


def test_the_noise_has_the_stated_spread_and_its_seed():
    cell = LoadCell(SYSTEM, 0.005, 7)
    readings = np.array([cell.reading(2.744e-3) for _ in range(20000)])
    errors = readings - WEIGHT_AT_V0
    # Standard error of the std over 20000 draws is 0.5 %: 4 % leaves ~8 sigma.
    assert np.std(errors) == pytest.approx(0.005 * FULL_TANK, rel=0.04)
    assert abs(np.mean(errors)) < 5.0 * 0.005 * FULL_TANK / np.sqrt(len(errors))
    again = LoadCell(SYSTEM, 0.005, 7)
    assert [again.reading(2.744e-3) for _ in range(5)] == readings[:5].tolist()
    other = LoadCell(SYSTEM, 0.005, 8)
    assert other.reading(2.744e-3) != readings[0]


@pytest.mark.parametrize('noise', [-0.1, float('nan'), float('inf')])
def test_a_bad_noise_is_refused(noise):
    with pytest.raises(ValueError, match='load cell noise must be finite and >= 0'):
        LoadCell(SYSTEM, noise, 0)
