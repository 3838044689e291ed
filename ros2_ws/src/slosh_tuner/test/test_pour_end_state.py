"""TunePID for the pour's end state: a reduced volume, the backward tilt from the pouring angle."""

from __future__ import annotations

import numpy as np
import pytest

from slosh_model.description import load_config
from slosh_model.liquid import at_volume, critical_angle_at_volume, rest_volume, system_at_volume
from slosh_tuner.design import TuneRequest, tune
from slosh_tuner.verification import VerificationSettings, after_the_stream, verify_nonlinear

CONFIG = load_config()
VOLUME = 0.8 * rest_volume(CONFIG.system)
"""What is left after pouring 20 %."""
POURING_ANGLE = -0.75
"""rad: about where a 20 % pour ends (docs: |q_t| from ~0.40 to ~0.75 rad)."""


def test_the_config_at_a_volume_follows_the_document() -> None:
    config = at_volume(CONFIG, VOLUME)
    assert config.system == system_at_volume(CONFIG.system, VOLUME)
    assert config.design.critical_angle == pytest.approx(
        critical_angle_at_volume(CONFIG.system, CONFIG.design.critical_angle, VOLUME))
    assert config.design.critical_angle > CONFIG.design.critical_angle  # a lower level
    assert config.design.torque_limits == CONFIG.design.torque_limits
    assert at_volume(CONFIG, rest_volume(CONFIG.system)) == CONFIG
    with pytest.raises(ValueError, match='volume'):
        at_volume(CONFIG, 0.0)


def test_after_the_stream_counts_from_the_stop_on() -> None:
    eta = np.array([[0.75, 0.72, 0.68, 0.5, 0.6, 0.2],   # within at 0.68, then 0.6 max
                    [0.75, 0.72, 0.68, 0.5, 0.71, 0.2],  # back past 0.7: a dribble
                    [0.75, 0.74, 0.73, 0.72, 0.71, 0.75]])  # never within
    q_t = -np.array([[0.75, 0.74, 0.7, 0.6, 0.3, 0.0],
                     [0.75, 0.74, 0.7, 0.6, 0.3, 0.0],
                     [0.75, 0.76, 0.7, 0.6, 0.3, 0.0]])  # tilts past its start
    max_eta, max_tank = after_the_stream(eta, q_t, -0.75, 0.7)
    np.testing.assert_allclose(max_eta, [0.68, 0.71, 0.75])
    np.testing.assert_allclose(max_tank, [0.7, 0.7, 0.76])


def test_the_backward_tilt_starts_at_the_pouring_angle() -> None:
    config = at_volume(CONFIG, VOLUME)
    paper = np.array([CONFIG.design.paper_gains])
    eta_c = config.design.critical_angle
    _, lip = verify_nonlinear(config, paper, VerificationSettings(robust_corners=()))
    _, poured = verify_nonlinear(config, paper, VerificationSettings(
        robust_corners=(), backward_start_angle=POURING_ANGLE))
    # From the lip the figures are those of today's backward tilt, at most eta_c.
    assert lip.max_abs_tank_angle[0] == pytest.approx(eta_c)
    # From the pouring angle the start is beyond eta_c (the stream's tail), yet (8) and (9)
    # hold once the stream has stopped, and the tilt takes longer to settle.
    assert abs(POURING_ANGLE) > eta_c
    assert poured.feasible[0], poured.violations(0)
    assert poured.max_abs_eta[0] <= eta_c and poured.max_abs_tank_angle[0] <= eta_c
    assert poured.settling_time[0] > lip.settling_time[0]


def test_tune_for_the_end_state_of_a_pour() -> None:
    config = at_volume(CONFIG, VOLUME)
    result = tune(TuneRequest(seed=1, max_evaluations=300, skip_refinement=True,
                              backward_start_angle=POURING_ANGLE), config)
    assert result.success, result.message
    eta_c = config.design.critical_angle
    for report in (result.nonlinear_forward, result.nonlinear_backward):
        assert report.feasible, report.violations
        assert report.max_abs_eta <= eta_c
    # The forward tilt went to the reduced volume's -eta_c, past the full tank's.
    assert result.nonlinear_forward.max_abs_tank_angle > CONFIG.design.critical_angle
