"""The plant's liquid volume (docs/OUTPOURING.md): integrated, reported, reset (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slosh_model import dynamics, outpouring
from slosh_model.description import initial_state, load_config
from slosh_model.liquid import critical_angle_at_volume, rest_volume
from slosh_plant_sim.plant import PlantSimulator

DT = 1e-3
CONFIG = load_config()
SYSTEM = CONFIG.system
V0 = rest_volume(SYSTEM)


def tilted_plant(q_t: float, **kwargs) -> PlantSimulator:
    """A plant at rest with the tank at q_t and the surface level (q_p = 0)."""
    q0, q_dot0 = initial_state('rest')
    q0 = q0.copy()
    q0[2] = q_t
    return PlantSimulator(CONFIG, DT, q0, q_dot0, **kwargs)


def test_upright_nothing_leaves_and_the_fields_are_the_description():
    q0, q_dot0 = initial_state('section_iv')
    plant = PlantSimulator(CONFIG, DT, q0, q_dot0)
    plant.set_command(np.zeros(3))
    for _ in range(20):
        plant.step()
    liquid = plant.liquid_sample()
    assert (liquid.volume, liquid.head, liquid.outflow_rate, liquid.poured_volume) == (
        V0, 0.0, 0.0, 0.0)
    assert plant.critical_angle == CONFIG.design.critical_angle


def test_a_braked_tank_past_the_onset_pours_and_reports_it():
    """Braked at q_t = -0.6 rad (past eq. (7)'s 0.405): V falls, poured rises, eta_c grows.

    The reported poured volume is the trapezoid of the reported outflow rates to 1 %, and
    poured + left = V0 exactly (to 1e-15).
    """
    plant = tilted_plant(-0.6, command_timeout=DT)
    samples = [plant.liquid_sample()]
    assert samples[0].outflow_rate > 0.0 and samples[0].head > 0.0
    for _ in range(2000):
        plant.step()
        samples.append(plant.liquid_sample())
    assert plant.brake_engaged
    volume = np.array([s.volume for s in samples])
    poured = np.array([s.poured_volume for s in samples])
    rate = np.array([s.outflow_rate for s in samples])
    assert np.all(np.diff(volume) <= 0.0) and np.all(np.diff(poured) >= 0.0)
    assert poured[-1] > 0.05 * V0
    np.testing.assert_allclose(poured + volume, V0, rtol=0, atol=1e-15)
    integral = np.sum(0.5 * (rate[1:] + rate[:-1])) * DT
    assert poured[-1] == pytest.approx(integral, rel=1e-2)
    for sample in samples[::200]:
        eta = sample.eta
        assert sample.head == outpouring.head(sample.volume, eta, SYSTEM)
        assert sample.outflow_rate == outpouring.outflow_rate(sample.volume, eta, SYSTEM)
    eta_c = critical_angle_at_volume(SYSTEM, CONFIG.design.critical_angle,
                                     volume[-1])
    assert plant.critical_angle == eta_c > CONFIG.design.critical_angle
    assert samples[-1].eta_margin == pytest.approx(eta_c - abs(samples[-1].eta), abs=1e-15)


def test_the_braked_step_is_the_volume_kernel_braked():
    plant = tilted_plant(-0.6, command_timeout=DT)
    plant.step()
    plant.step()  # the brakes engage one period after start-up without a command
    assert plant.brake_engaged
    x = np.append(plant.state, plant.volume)
    plant.step()
    expected = dynamics.volume_plant_step(x, np.zeros(3), DT, SYSTEM, braked=True)
    np.testing.assert_array_equal(np.append(plant.state, plant.volume), expected)


def test_reset_restores_the_description_volume_or_the_requested_one():
    plant = tilted_plant(-0.6, command_timeout=DT)
    for _ in range(300):
        plant.step()
    assert plant.volume < V0
    plant.reset(volume=[0.5 * V0])
    liquid = plant.liquid_sample()
    assert (liquid.volume, liquid.poured_volume) == (0.5 * V0, 0.0)
    for _ in range(300):
        plant.step()
    assert plant.poured_volume == pytest.approx(0.5 * V0 - plant.volume, abs=1e-18)
    # A lower volume has a larger eta_c (eq. (7) at h_s(V)).
    assert plant.critical_angle > CONFIG.design.critical_angle
    plant.reset()
    assert (plant.volume, plant.poured_volume) == (V0, 0.0)


@pytest.mark.parametrize('volume, match', [
    ([0.0], 'volume must lie in'),
    ([-1e-4], 'volume must lie in'),
    ([math.nan], 'volume must lie in'),
    ([math.inf], 'volume must lie in'),
    ([0.14 * 0.14 * 0.17], 'volume must lie in'),  # full to the rim: pours when upright
    ([1e-3, 1e-3], 'volume must be empty or have 1'),
    ([1e-7], 'volume must be at least c h / rho = 1.88e-06'),  # 1.88 * 1e-3 / 1000
])
def test_a_bad_volume_is_refused_and_nothing_changes(volume, match):
    plant = tilted_plant(-0.6, command_timeout=DT)
    for _ in range(50):
        plant.step()
    before = (plant.state, plant.volume, plant.poured_volume, plant.time, plant.counters)
    with pytest.raises(ValueError, match=match):
        plant.reset(q=[0.0, 0.0, 0.0, 0.0], volume=volume)
    after = (plant.state, plant.volume, plant.poured_volume, plant.time, plant.counters)
    np.testing.assert_array_equal(before[0], after[0])
    assert before[1:] == after[1:]
