"""Detuned plants (slosh_model/detuning.py): eq. (2)'s pendulum follows the liquid level."""

from __future__ import annotations

import pytest

from slosh_model.detuning import detuned_plant
from slosh_model.parameters import pendulum_length


def test_detuned_plants_follow_eq2_and_scale_the_mass(system):
    plant = detuned_plant(system, liquid_level=0.1, viscosity=-0.5, tank_mass=0.1)
    ratio = (pendulum_length(0.154, system.R, system.g)
             / pendulum_length(0.14, system.R, system.g))
    assert plant.h_s == pytest.approx(0.154)
    assert plant.l_p == pytest.approx(system.l_p * ratio, rel=1e-12)
    assert plant.m_p == pytest.approx(system.m_p * 1.1, rel=1e-12)
    assert plant.c == pytest.approx(0.94) and plant.m_t == pytest.approx(1.848)
