"""Spill criteria (8)-(9) and the settling time of docs/CONVENTIONS.md (constraints.py)."""

from __future__ import annotations

import numpy as np
import pytest

from slosh_model.constraints import (
    eta_margin,
    is_spilling,
    settling_time,
    surface_tank_angle,
    tank_margin,
)

ETA_C = 0.404  # Section III


def test_eta_and_margins():
    """Surface angle eta = q_p - q_t (CONVENTIONS.md); margins eta_c - |eta| and eta_c - |q_t|."""
    q = np.array([[0.0, 0.0, -0.404, 0.0],    # nominal operating point: eta = +eta_c
                  [0.0, 0.0, -0.3, 0.2],      # eta = 0.5 > eta_c: spilling
                  [0.0, 0.0, 0.1, 0.05]])     # eta = -0.05
    np.testing.assert_allclose(surface_tank_angle(q), [0.404, 0.5, -0.05], rtol=1e-15)
    np.testing.assert_allclose(eta_margin(q, ETA_C), [0.0, -0.096, 0.354], atol=1e-15)
    np.testing.assert_allclose(tank_margin(q, ETA_C), [0.0, 0.104, 0.304], atol=1e-15)
    np.testing.assert_array_equal(is_spilling(q, ETA_C), [False, True, False])
    # Symmetric in the sign of eta.
    assert is_spilling(np.array([0.0, 0.0, 0.3, -0.2]), ETA_C)


def test_settling_time_of_decay():
    """exp(-t) leaves the band 0.02 for the last time just before ln 50 = 3.912 s."""
    t = np.linspace(0.0, 10.0, 1001)
    settled = settling_time(t, np.exp(-t), 0.0, 0.02)
    assert settled == pytest.approx(3.91, abs=1e-12)  # last sample with exp(-t) > 0.02
    assert np.exp(-settled) > 0.02 > np.exp(-(settled + 0.01))


def test_settling_time_never_outside_band():
    """A signal that never leaves the band settles at t[0]."""
    t = np.linspace(2.0, 5.0, 31)
    assert settling_time(t, 0.01 * np.sin(t), 0.0, 0.02) == 2.0


def test_settling_time_outside_at_horizon_is_infinite():
    """Still outside the band at the last sample: inf (docs/CONVENTIONS.md)."""
    t = np.linspace(0.0, 1.0, 11)
    signal = np.zeros(11)
    signal[-1] = 1.0
    assert settling_time(t, signal, 0.0, 0.02) == np.inf


def test_settling_time_batched_with_final_values():
    """A batch of signals with per-signal final values, e.g. eta - eta_c in Figs. 9/14."""
    t = np.linspace(0.0, 4.0, 401)
    band = 0.02 * ETA_C
    signals = np.stack([ETA_C + 0.1 * np.exp(-2 * t),        # settles
                        np.full_like(t, -0.3),                 # never leaves its final value
                        ETA_C + 0.1 * np.cos(3 * t)])          # never settles
    result = settling_time(t, signals, np.array([ETA_C, -0.3, ETA_C]), band)
    expected_first = t[np.nonzero(0.1 * np.exp(-2 * t) > band)[0][-1]]
    np.testing.assert_array_equal(result, [expected_first, 0.0, np.inf])
