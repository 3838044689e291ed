"""The node's ROS-free parts: parameter spec and validation, Tilt goal defaults and settle rule."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from slosh_common.model_parameters import design_defaults
from slosh_common.parameter_spec import markdown_table, settings_field
from slosh_controller.closed_loop import forward_tilt
from slosh_controller.law import PidGains, hold_reference
from slosh_controller.parameters import PARAMETERS, ControllerSettings, validate
from slosh_controller.tilt_action import (
    BACKWARD,
    FORWARD,
    TiltPhase,
    fast_hold_reference,
    resolve_request,
)
from slosh_model.description import load_config

CONFIG = load_config()
CURRENT = ControllerSettings.from_values({})
ETA_C = CONFIG.design.critical_angle


def flatten(tree: dict, prefix: str = '') -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def test_config_yaml_matches_the_spec():
    path = Path(__file__).parents[1] / 'config' / 'controller.yaml'
    values = flatten(yaml.safe_load(path.read_text())['slosh_controller']['ros__parameters'])
    described = design_defaults(load_config())  # these come from the description (#10)
    expected = {spec.name: list(spec.default) if spec.array else spec.default
                for spec in PARAMETERS if spec.name not in described}
    assert values == expected


def test_defaults_are_the_papers():
    # Paper (Section IV): f1 = 1.8566 -> p, f2 = 2.4191 -> d, f3 = 0.5634 -> i.
    assert CURRENT.gains == PidGains(p=1.8566, i=0.5634, d=2.4191)
    assert (CURRENT.k1, CURRENT.k2) == (11.0, 30.0)
    assert CURRENT.torque_limits == (572.79, 191.69, 12.96)
    assert '| `gains.p` |' in markdown_table(PARAMETERS)
    assert validate(CURRENT.values(), CURRENT) == ''


@pytest.mark.parametrize('changes, words', [
    ({'gains.p': math.nan}, ["'gains.p'", 'finite', 'nan']),
    ({'gains.i': math.inf}, ["'gains.i'", 'finite', 'inf']),
    ({'gains.d': 'fast'}, ["'gains.d'", 'type float', "'fast'"]),
    ({'gains.p': -5.0}, ['gains.p=-5.0', 'unstable', 'real part']),
    ({'k1': -1.0}, ["'k1'", '>=']),
    ({'torque_limits': [1.0, 2.0]}, ["'torque_limits'", '3 elements', 'got 2']),
    ({'torque_limits': [1.0, 2.0, 0.0]}, ["'torque_limits'", '>=', '0.0']),
    ({'torque_limits': [1.0, 2.0, math.nan]}, ["'torque_limits'", 'finite']),
    ({'antiwindup_strategy': 'clamp'}, ["'antiwindup_strategy'", 'one of', "'clamp'"]),
    ({'settle_tolerance': 0.0}, ["'settle_tolerance'", '>=']),
    ({'tank_reference': 'shaped'}, ["'tank_reference'", 'one of', "'shaped'"]),
    ({'zvd.forward': [1.0, 2.0]}, ["'zvd.forward'", '3 elements']),
    ({'zvd.backward': [0.0, 0.0, 0.0]}, ['zvd.backward', 'duration > 0']),
    ({'zvd.forward': [-1.0, 0.5, 0.0]}, ['zvd.forward', 'delay >= -duration']),
])
def test_validate_rejects_with_reason(changes, words):
    reason = validate(changes, CURRENT)
    for word in words:
        assert word in reason, reason


def test_settings_are_the_table_one_field_per_parameter():
    """ControllerSettings is generated from PARAMETERS (settings_base), names both ways."""
    assert [f.name for f in dataclasses.fields(CURRENT)] == [
        settings_field(spec.name) for spec in PARAMETERS]
    assert list(CURRENT.values()) == [spec.name for spec in PARAMETERS]
    assert ControllerSettings.from_values(CURRENT.values()) == CURRENT
    assert CURRENT.gains_p == CURRENT.gains.p == CURRENT.law_settings().gains.p
    assert CURRENT.tank_loop().p == CURRENT.gains.p


def test_validate_merges_over_the_current_set():
    # i < 0 alone: checked together with the current p and d, which the reason names...
    reason = validate({'gains.i': -1.0}, CURRENT)
    assert 'unstable' in reason and 'gains.p=1.8566' in reason and 'gains.d=2.4191' in reason
    # ...and a name the node does not own is not its business.
    assert validate({'use_sim_time': True}, CURRENT) == ''
    merged = CURRENT.merged({'gains.p': 2.0, 'gains.i': 0.5, 'gains.d': 2.5})
    assert merged.law_settings().gains.p == 2.0 and merged.gains.i == 0.5


def test_forward_defaults_are_section_iv():
    request = resolve_request(FORWARD, [], [], [], 0.0, 0.0, config=CONFIG,
                              default_timeout=30.0)
    assert request.target == -ETA_C
    assert request.grasp_start is None
    assert request.grasp_end == pytest.approx(CONFIG.grasp_path.end)
    assert (request.duration, request.timeout) == (2.0, 30.0)
    # From the paper's initial state, the references equal the offline scenario's.
    scenario = forward_tilt()
    q_bar = scenario.q0[:3]
    reference = request.start(q_bar, CONFIG, 1e-3)
    for t in (0.0, 0.5, 1.234, 2.0, 5.0):
        node = reference.arm(t)
        offline = scenario.reference.arm(t)
        np.testing.assert_allclose(node.position, offline.position, rtol=0, atol=1e-15)
        np.testing.assert_allclose(node.velocity, offline.velocity, rtol=0, atol=1e-14)
        np.testing.assert_allclose(node.acceleration, offline.acceleration, rtol=0, atol=1e-13)


def test_backward_defaults_hold_the_arm():
    request = resolve_request(BACKWARD, [], [], [], 0.0, 5.0, config=CONFIG,
                              default_timeout=30.0)
    assert request.target == 0.0 and request.grasp_end is None and request.timeout == 5.0
    q_bar = np.array([1.0, -1.2, -0.3])
    arm = request.start(q_bar, CONFIG, 1e-3).arm(0.7)
    np.testing.assert_array_equal(arm.position, [1.0, -1.2])
    np.testing.assert_array_equal(arm.velocity, [0.0, 0.0])


def test_fast_hold_equals_hold_reference():
    q_bar = np.array([1.0, -1.2, -0.3])
    fast, slow = fast_hold_reference(q_bar), hold_reference(q_bar)
    assert fast.tank == slow.tank and fast.tank_pid is slow.tank_pid is False
    for name in ('position', 'velocity', 'acceleration'):
        np.testing.assert_array_equal(getattr(fast.arm(3.0), name), getattr(slow.arm(3.0), name))


@pytest.mark.parametrize('fields, words', [
    ({'direction': 3}, ['direction', '3']),
    ({'direction': 0}, ['direction']),
    ({'target_angle': [0.1, 0.2]}, ['target_angle', '2']),
    ({'target_angle': [math.nan]}, ['target_angle', 'finite']),
    ({'target_angle': [2.0]}, ['target_angle', 'pi/2']),
    ({'grasp_start': [1.0]}, ['grasp_start', '2 elements']),
    ({'grasp_end': [math.inf, 1.0]}, ['grasp_end', 'finite']),
    ({'grasp_end': [5.0, 5.0]}, ['grasp_end', 'reachable']),
    ({'duration': -1.0}, ['duration', '>= 0']),
    ({'timeout': -0.5}, ['timeout', '>= 0']),
    ({'duration': 3.0, 'timeout': 2.0}, ['timeout', 'exceed']),
    ({'tank_reference': 'shaped'}, ['tank_reference', "'shaped'", 'zvd']),
])
def test_invalid_goals_are_named(fields, words):
    goal = {'direction': FORWARD, 'target_angle': [], 'grasp_start': [], 'grasp_end': [],
            'duration': 0.0, 'timeout': 0.0}
    goal.update(fields)
    with pytest.raises(ValueError) as error:
        resolve_request(goal['direction'], goal['target_angle'], goal['grasp_start'],
                        goal['grasp_end'], goal['duration'], goal['timeout'], config=CONFIG,
                        default_timeout=30.0, tank_reference=goal.get('tank_reference', ''))
    for word in words:
        assert word in str(error.value)


def make_phase(dwell: float = 0.003) -> TiltPhase:
    request = resolve_request(FORWARD, [], [], [], 0.004, 0.02, config=CONFIG,
                              default_timeout=30.0)
    return TiltPhase(request, 0, tolerance=0.01, rate_tolerance=0.05, dwell=dwell)


def test_settle_rule_needs_the_arm_motion_done_and_an_unbroken_dwell():
    phase = make_phase()
    u, free = [1.0, -2.0, 0.5], [False, False, False]
    # In band from t = 0, but the arm moves until 4 ms: nothing before that counts.
    for k in range(4):
        assert phase.update(k * 1e-3, -0.4, 0.0, 0.001, u, free) is None
    assert phase.update(0.004, -0.4, 0.0, 0.001, u, free) is None   # band starts at 4 ms
    assert phase.update(0.005, -0.4, 0.2, 0.001, u, free) is None   # rate too high: break
    assert phase.update(0.006, -0.4, 0.0, 0.001, u, free) is None   # band restarts at 6 ms
    assert phase.update(0.008, -0.4, 0.0, 0.001, u, free) is None
    outcome = phase.update(0.009, -0.41, 0.0, -0.002, [3.0, 1.0, -4.0], [False, False, True])
    assert outcome is not None and outcome.success
    assert outcome.settle_time == pytest.approx(0.006)
    assert outcome.max_abs_tank_angle == 0.41
    assert outcome.max_abs_generalized_force == (3.0, 2.0, 4.0)
    assert outcome.torque_limits_held is False
    assert outcome.final_tank_error == -0.002


def test_timeout_fails_the_goal():
    phase = make_phase()
    outcome = None
    for k in range(21):
        outcome = phase.update(k * 1e-3, -0.3, 0.0, 0.1, [0.0] * 3, [False] * 3)
        if outcome:
            break
    assert outcome is not None and not outcome.success and k == 20
    assert 'timed out' in outcome.message and outcome.settle_time == math.inf
