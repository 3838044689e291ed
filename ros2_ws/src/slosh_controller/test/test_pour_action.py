"""The Pour action's logic without ROS: goal checks, the estimate, the cut-off, the cycle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from slosh_controller.closed_loop.pour import simulate_pour
from slosh_controller.law import ControlCycle
from slosh_controller.parameters import ControllerSettings
from slosh_controller.pour_action import (
    LIP_TOLERANCE,
    PourPhase,
    design_pour,
    prepare_pour,
    resolve_pour_request,
)
from slosh_controller.supervisor import ABORTED, Job, TiltSupervisor
from slosh_controller.volume_estimator import LoadCellNoise, VolumeEstimator
from slosh_model.description import load_config
from slosh_model.liquid import at_volume, critical_angle_at_volume, rest_volume
from slosh_model.outpouring import outflow_rate

CONFIG = load_config()
SYSTEM = CONFIG.system
V0 = rest_volume(SYSTEM)
ETA_C = CONFIG.design.critical_angle
ARM = (0.5 * math.pi, -0.5 * math.pi)
SETTINGS = ControllerSettings.from_values({'gains.p': 8.0, 'gains.d': 2.4191, 'gains.i': 10.0,
                                           'tank_reference': 'zvd'})


def request(volume: float = 0.2 * V0, flow_rate: float = 0.0, timeout: float = 0.0):
    return resolve_pour_request(volume, flow_rate, timeout, contents=V0,
                                default_flow_rate=1.4e-4, default_timeout=30.0)


@pytest.mark.parametrize('volume, flow_rate, timeout, reason', [
    (0.0, 0.0, 0.0, 'volume must be > 0'), (-1e-4, 0.0, 0.0, 'volume must be > 0'),
    (math.nan, 0.0, 0.0, 'volume must be finite'), (math.inf, 0.0, 0.0, 'finite'),
    (V0, 0.0, 0.0, 'not less than the contents'), (1.0, 0.0, 0.0, 'contents'),
    (1e-4, -1e-4, 0.0, 'flow_rate must be >= 0'), (1e-4, math.nan, 0.0, 'flow_rate'),
    (1e-4, 0.0, -1.0, 'timeout must be >= 0'),
])
def test_bad_goals_are_refused_with_the_reason(volume, flow_rate, timeout, reason):
    with pytest.raises(ValueError, match=reason):
        request(volume, flow_rate, timeout)


def test_defaults_are_filled():
    goal = request(1e-4)
    assert (goal.flow_rate, goal.timeout, goal.contents) == (1.4e-4, 30.0, V0)
    assert request(1e-4, 2e-4, 12.0).flow_rate == 2e-4


@pytest.mark.parametrize('tank_angle, tank_rate', [(0.0, 0.0), (-ETA_C + 2 * LIP_TOLERANCE, 0.0),
                                                   (-ETA_C, 0.3)])
def test_a_pour_starts_only_at_rest_at_the_lip(tank_angle, tank_rate):
    with pytest.raises(ValueError, match='not at rest at the lip'):
        design_pour(request(), (*ARM, tank_angle), (0.0, 0.0, tank_rate), CONFIG,
                    SETTINGS.tank_loop())


def test_the_estimate_integrates_the_flow_model_at_a_held_angle():
    """At a fixed tilt beyond the lip the observer stays at rest and V_hat solves dV = -Q."""
    angle = -0.6
    estimator = VolumeEstimator(SYSTEM, V0)
    dt, steps = 1e-3, 2000
    for _ in range(steps):
        estimator.predict((*ARM, angle), (0.0, 0.0, 0.0), dt)
    assert abs(estimator.liquid_angle) < 1e-6
    reference = solve_ivp(lambda t, v: [-outflow_rate(v[0], -angle, SYSTEM)], (0.0, steps * dt),
                          [V0], rtol=1e-10, atol=1e-14).y[0, -1]
    assert estimator.remaining == pytest.approx(reference, rel=1e-4)
    assert estimator.flow_rate == pytest.approx(outflow_rate(reference, -angle, SYSTEM),
                                                rel=1e-3)


def test_the_load_cell_corrects_the_volume_and_the_discharge_scale():
    """A plant whose C_d is 10 % lower: the filter finds the scale and the poured volume."""
    angle, dt, scale = -0.6, 1e-3, 0.9
    per_volume = SYSTEM.liquid_density * SYSTEM.g
    tare = (SYSTEM.m_t + SYSTEM.m_p) * SYSTEM.g
    sigma = 0.005 * tare
    rng = np.random.default_rng(4)
    estimator = VolumeEstimator(SYSTEM, V0, noise=LoadCellNoise(weight=sigma), tare=tare)
    model_only = VolumeEstimator(SYSTEM, V0)
    volume = V0
    for _ in range(3000):
        volume -= scale * outflow_rate(volume, -angle, SYSTEM) * dt
        for each in (estimator, model_only):
            each.predict((*ARM, angle), (0.0, 0.0, 0.0), dt)
        estimator.correct(tare - (V0 - volume) * per_volume + sigma * rng.standard_normal())
    poured = V0 - volume
    # Held still, the head falls as the volume does: the model alone ends 2 % off.
    assert abs(model_only.poured - poured) > 0.015 * poured
    assert estimator.poured == pytest.approx(poured, rel=0.005)
    assert estimator.discharge_scale == pytest.approx(scale, abs=0.02)


def perfect_pour(phase: PourPhase, horizon: float, cancel_at: float = math.inf):
    """Feed the phase the designed motion as if the tank tracked it exactly."""
    dt = 1e-3
    for k in range(int(horizon / dt)):
        t = k * dt
        if t >= cancel_at and not phase.canceled:
            phase.cancel()
        end = None if math.isnan(phase.end) else phase.end
        motion, rate, _ = phase.plan.motion(np.array([t]), phase.cutoff, end)
        outcome = phase.update(t, (*ARM, float(motion[0])), (0.0, 0.0, float(rate[0])), dt)
        phase.reference_changed = False
        if outcome is not None:
            return t, outcome
    return horizon, None


def test_the_cutoff_is_anticipated_and_the_pour_ends_when_the_flow_stops():
    goal = request()
    plan = design_pour(goal, (*ARM, -ETA_C + 0.006), (0.0, 0.0, 0.0), CONFIG,
                       SETTINGS.tank_loop())
    phase = PourPhase(goal, plan, VolumeEstimator(SYSTEM, V0), ARM)
    end, outcome = perfect_pour(phase, 15.0)
    assert outcome is not None and outcome.success, outcome
    assert phase.cutoff == pytest.approx(plan.planned_cutoff(), abs=0.2)
    assert end >= phase.cutoff + plan.cutoff_length
    assert outcome.estimated_poured_volume == pytest.approx(goal.volume, rel=0.01)
    assert 'poured' in outcome.message


def test_a_cancel_cuts_off_at_once_and_ends_as_a_failure():
    goal = request()
    plan = design_pour(goal, (*ARM, -ETA_C), (0.0, 0.0, 0.0), CONFIG, SETTINGS.tank_loop())
    phase = PourPhase(goal, plan, VolumeEstimator(SYSTEM, V0), ARM)
    _, outcome = perfect_pour(phase, 15.0, cancel_at=2.0)
    assert phase.cutoff == pytest.approx(2.0, abs=2e-3)
    assert outcome is not None and not outcome.success
    assert outcome.message.startswith('canceled')
    assert outcome.estimated_poured_volume < 0.5 * goal.volume


def test_the_model_after_a_pour_is_the_volume_left():
    left = 0.8 * V0
    config = at_volume(CONFIG, left)
    assert rest_volume(config.system) == pytest.approx(left)
    assert config.design.critical_angle == pytest.approx(
        critical_angle_at_volume(SYSTEM, ETA_C, left))
    assert config.design.critical_angle > ETA_C + 0.2  # a lower level tilts further


@pytest.mark.parametrize('feedback', ['model', 'load_cell'])
def test_a_20_percent_pour_lands_within_the_goal_offline(feedback):
    """The whole cycle on the 9-state plant: forward tilt, Pour, backward tilt."""
    settings = ControllerSettings.from_values({**SETTINGS.values(),
                                               'volume_feedback': feedback})
    run = simulate_pour(0.2 * V0, settings=settings)
    assert run.succeeded, run.message
    assert abs(run.pour_error) <= (0.02 if feedback == 'model' else 0.01)
    assert run.dribbles == 0
    assert run.spilled_tilting == 0.0
    assert run.estimated_poured_volume == pytest.approx(run.poured_volume, rel=0.01)


def test_stale_state_during_a_pour_holds_the_tank_below_the_onset_of_what_is_left():
    """The supervisor aborts the pour; when states return, the hold turns the flow off."""
    law = ControlCycle(SYSTEM, SETTINGS.law_settings())
    volumes: list[float] = []
    supervisor = TiltSupervisor(law, CONFIG, lambda: SETTINGS, on_volume=volumes.append)
    endings: list[tuple[str, object]] = []
    goal = request()
    start = (*ARM, -ETA_C + 0.006)
    phase = prepare_pour(goal, start, (0.0, 0.0, 0.0), CONFIG, SETTINGS, 1e-3)
    supervisor.submit(Job(goal, 'pour', lambda *ending: endings.append(ending),
                          lambda *values: None, pour=phase))
    assert supervisor.pouring
    for k in range(3000):  # the tank exactly on the designed motion for 3 s
        motion, rate, _ = phase.plan.motion(np.array([k * 1e-3]))
        q_bar, q_bar_dot = (*ARM, float(motion[0])), (0.0, 0.0, float(rate[0]))
        phase_time = supervisor.begin_cycle(k * 1_000_000, q_bar, 1e-3)
        assert law(q_bar, q_bar_dot, phase_time, 1e-3)
        supervisor.end_cycle(phase_time, q_bar, q_bar_dot, 1e-3)
    remaining = phase.estimator.remaining
    assert outflow_rate(remaining, -q_bar[2], SYSTEM) > 0.0  # pouring when the states stop
    supervisor.abort('joint states stale')
    assert endings and endings[0][0] == ABORTED and volumes == [remaining]
    supervisor.begin_cycle(5_000_000_000, q_bar, 1e-3)
    law(q_bar, (0.0, 0.0, 0.0), 0.0, 1e-3)
    held = q_bar[2] + float(law.tracking_error[2])
    assert held == pytest.approx(phase.plan.end_angle_for(remaining))
    assert outflow_rate(remaining, -held, SYSTEM) == 0.0
