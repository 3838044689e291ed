"""The model-designed tank reference on the offline nonlinear closed loop (issue 14).

The step figures are today's, to 1e-9: the shaped reference changes nothing of the paper's
procedure. The shaped tilts run the unchanged law; their command comes from the model only.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from slosh_analysis.monte_carlo import draw_unit_samples, initial_states, sample_plants
from slosh_controller.closed_loop import backward_tilt, forward_tilt, simulate_tilt
from slosh_controller.closed_loop.scenarios import TiltScenario
from slosh_controller.law import PhaseReference, PidGains
from slosh_model.description import load_config
from slosh_model.tank_reference import (
    BACKWARD_SHAPING,
    FORWARD_SHAPING,
    ShapedTankReference,
    TankLoop,
    design_tilt_reference,
)

CONFIG = load_config()
PAPER = PidGains.from_paper(*CONFIG.design.paper_gains)
STIFF_INTEGRAL = PidGains.from_paper(8.0, 2.4191, 10.0)
"""The gains of the 0-spill forward study (docs/BENCHMARKS.md, "Tank reference")."""
REGRESSION_STEP_FIGURES = {
    # Regression values: the offline loop's own output for the paper's gains and a step
    # (settling time (s), max |eta|, min q_t, max |u3| demanded), kept to 1e-9 to show that
    # the shaped reference changed nothing of the step path. Checked independently: the
    # constraints (8), (9) and eta by geometry (slosh_controller test_closed_loop.py).
    'forward': (8.404, 0.4036545151366337, -0.4036548314611785, 1.294024180543979),
    'backward': (12.336, 0.404, -0.404, 1.2402064750513693),
}


def _scenario(name: str, **states) -> TiltScenario:
    return (forward_tilt if name == 'forward' else backward_tilt)(CONFIG, **states)


def _shaped(scenario: TiltScenario, gains: PidGains, start: float) -> TiltScenario:
    parameters = FORWARD_SHAPING if scenario.name == 'forward' else BACKWARD_SHAPING
    loop = TankLoop(CONFIG.design.k1, CONFIG.design.k2, float(gains.p), float(gains.i),
                    float(gains.d))
    reference = design_tilt_reference(CONFIG.system, loop, start,
                                      scenario.reference.tank.target, parameters)
    return TiltScenario(scenario.name, scenario.q0, scenario.q_dot0,
                        PhaseReference(scenario.reference.arm, reference), scenario.horizon)


@pytest.mark.parametrize('name', ['forward', 'backward'])
def test_step_mode_keeps_todays_figures(name):
    result = simulate_tilt(PAPER, _scenario(name), config=CONFIG)
    settling, max_eta, min_tank, max_u3 = REGRESSION_STEP_FIGURES[name]
    assert float(result.settling_time) == pytest.approx(settling, abs=1e-9)
    assert float(result.max_abs_eta) == pytest.approx(max_eta, abs=1e-9)
    assert float(result.min_tank_angle) == pytest.approx(min_tank, abs=1e-9)
    assert float(result.max_abs_generalized_force[2]) == pytest.approx(max_u3, abs=1e-9)


@pytest.mark.parametrize('name', ['forward', 'backward'])
def test_shaped_tilt_settles_faster_within_the_constraints(name):
    scenario = _scenario(name)
    result = simulate_tilt(PAPER, _shaped(scenario, PAPER, float(scenario.q0[2])),
                           config=CONFIG)
    assert bool(result.constraints_held), (result.eta_margin, result.tank_margin)
    assert float(result.settling_time) <= 0.5 * REGRESSION_STEP_FIGURES[name][0]


def test_reference_is_designed_from_the_model_and_the_joints_only():
    """Nothing of the liquid's state enters the design (the controller never senses it)."""
    for function in (design_tilt_reference, ShapedTankReference):
        for parameter in inspect.signature(function).parameters:
            assert not any(word in parameter for word in ('q_p', 'liquid', 'pendulum', 'eta'))


@pytest.mark.parametrize('name', ['forward', 'backward'])
def test_small_monte_carlo_of_the_shaped_tilt(name):
    """A few runs of the nominal ranges (the full study: bench/bench_tank_reference.py).

    Every run's reference is designed from its own measured start q_t(0), as a node does.
    Forward, with the stiff integral, (8), (9) and the limits hold in every run (0 of 200 in
    the full study). Backward the start sits on the rim and 1 of 200 runs spills (by
    0.45 mrad) in the full study: only the torque limits and finiteness are required there.
    """
    runs = 6
    unit = draw_unit_samples(runs, 3)
    plants = sample_plants(unit, None, CONFIG.system)
    q0, q_dot0 = initial_states(name, unit, 1.0, config=CONFIG)
    for k in range(runs):
        scenario = _shaped(_scenario(name, q0=q0[k], q_dot0=q_dot0[k]), STIFF_INTEGRAL,
                           float(q0[k, 2]))
        result = simulate_tilt(STIFF_INTEGRAL, scenario, config=CONFIG, plant=plants[k],
                               record_every=50)
        assert np.isfinite(result.q).all()
        assert float(np.min(result.torque_margin)) > 0.0
        if name == 'forward':
            assert bool(result.constraints_held), (k, result.eta_margin, result.tank_margin)
