"""TunePID with the model-designed tank reference: gains and ZVD shaping searched together."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from slosh_controller.closed_loop import backward_tilt, forward_tilt, simulate_tilt
from slosh_controller.law import PidGains
from slosh_model.description import load_config
from slosh_model.detuning import detuned_plant
from slosh_model.tank_reference import TankLoop, design_tilt_reference
from slosh_tuner.design import TuneRequest, tune
from slosh_tuner.shaped import OFFSETS, START, offset_scale, shaping_of
from slosh_tuner.verification import VerificationSettings

CONFIG = load_config()


@pytest.fixture(scope='module')
def shaped_tune():
    return tune(TuneRequest(seed=1, tank_reference='zvd', max_evaluations=8))


def test_the_result_holds_the_constraints_on_an_independent_run(shaped_tune):
    """Re-run the result's tilts here: (8), (9), the limits on the nominal and detuned plant."""
    assert shaped_tune.success, shaped_tune.message
    assert shaped_tune.tank_reference == 'zvd' and shaped_tune.shaping is not None
    gains = PidGains.from_paper(*shaped_tune.f)
    loop = TankLoop(CONFIG.design.k1, CONFIG.design.k2, float(gains.p), float(gains.i),
                    float(gains.d))
    corners = VerificationSettings().robust_corners
    plants = (CONFIG.system, *(detuned_plant(CONFIG.system, *c) for c in corners))
    reports = (shaped_tune.nonlinear_forward, shaped_tune.nonlinear_backward)
    for scenario, shape, report in zip((forward_tilt(CONFIG, horizon=10.0),
                                        backward_tilt(CONFIG, horizon=13.0)),
                                       shaped_tune.shaping, reports):
        tank = design_tilt_reference(CONFIG.system, loop, float(scenario.q0[2]),
                                     scenario.reference.tank.target, shape)
        shaped = dataclasses.replace(scenario, reference=dataclasses.replace(
            scenario.reference, tank=tank))
        result = simulate_tilt(gains, shaped, config=CONFIG, plant=plants, record_every=10)
        assert np.all(result.constraints_held), (scenario.name, result.eta_margin)
        assert float(result.settling_time[0]) == pytest.approx(report.settling_time)
        assert report.feasible and not report.violations


def test_the_result_is_no_worse_than_the_studied_start(shaped_tune):
    """The start point (docs/BENCHMARKS.md) is screened first: 3.79 s forward there.

    Regression values: 3.79 s (the benchmark's run) and the paper gains' 8.4 s are the
    code's own output, no closed form; the result's settling times are checked against an
    independent run of the offline closed loop in the test above.
    """
    assert shaped_tune.nonlinear_forward.settling_time <= 3.80
    assert shaped_tune.nonlinear_backward.settling_time <= 3.0
    assert shaped_tune.evaluations == 9
    assert shaped_tune.paper_nonlinear_forward.settling_time == pytest.approx(8.4, abs=0.02)


def test_shaping_of_splits_forward_and_backward():
    forward, backward = shaping_of(START)
    assert (forward.delay, forward.duration, forward.offset) == tuple(START[3:6])
    assert (backward.delay, backward.duration, backward.offset) == tuple(START[6:9])


def test_the_offsets_scale_with_eta_c_and_table_one_keeps_its_start():
    """An offset stays the same share of the settling band 0.02 eta_c on another tank."""
    np.testing.assert_array_equal(offset_scale(CONFIG), np.ones(9))
    other = load_config('compact_arm')
    ratio = other.design.critical_angle / CONFIG.design.critical_angle
    assert abs(ratio - 1.0) > 0.1  # the check can fail
    expected = np.ones(9)
    expected[OFFSETS] = ratio
    np.testing.assert_allclose(offset_scale(other), expected, rtol=1e-15)
    forward, backward = shaping_of(START * offset_scale(other))
    assert forward.offset == pytest.approx(START[5] * ratio, rel=1e-15)
    assert (forward.delay, forward.duration) == tuple(START[3:5])
