"""A request without feasible gains names the constraint that bound it, with its numbers."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
import yaml

from slosh_model.description import resolve_description
from slosh_model.parameters import parameter_file_path
from slosh_tuner.client import build_parser
from slosh_tuner.design import TuneRequest, tune
from slosh_tuner.diagnosis import Check, binding_constraint, nonlinear_bound
from slosh_tuner.verification import verify_nonlinear, with_torque_limits


def _figure(message: str, pattern: str) -> float:
    match = re.search(pattern, message)
    assert match, message
    return float(match.group(1))


def test_the_first_constraint_no_remaining_candidate_meets_binds():
    """Each check counts only the candidates that met the ones before it."""
    first = Check(np.array([True, True, False]), np.array([1.0, 2.0, 3.0]), 'a {figure} {count}')
    second = Check(np.array([False, False, True]), np.array([5.0, 4.0, 0.0]), 'b {figure} {count}')
    assert binding_constraint([first, second]) == 'b 4.0 2'  # the third failed the first
    assert binding_constraint([second, first]) == 'a 3.0 1'  # only the third met b
    never = Check(np.zeros(3, dtype=bool), np.array([7.0, 6.0, 8.0]), 'c {figure:.1f} {count}')
    assert binding_constraint([never, first]) == 'c 6.0 3'
    assert binding_constraint([first, Check(np.array([True, False, False]), np.zeros(3),
                                            'd')]) == ''


def _without_max_imag_small_tank(max_imag: float | None) -> dict:
    """Table I's arm with a 0.10 m tank filled to 0.06 m: sqrt(g / l_p) = 17.155 rad/s."""
    raw = yaml.safe_load(parameter_file_path().read_text(encoding='utf-8'))
    for key in ('m_p', 'l_p'):
        del raw['table1'][key]
    raw['table1'].update(R=0.10, h_t=0.12, h_s=0.06, tank_depth=0.10)
    if max_imag is None:
        del raw['design']['max_imag']
    else:
        raw['design']['max_imag'] = max_imag
    return raw


def test_a_liquid_mode_above_max_imag_is_named_and_a_derived_bound_lifts_it():
    """Constraint (b) binds with the template's 15 rad/s; the derived 17.27 rad/s tunes."""
    stuck = resolve_description(_without_max_imag_small_tank(15.0)).config
    result = tune(TuneRequest(seed=1, max_evaluations=400, skip_nonlinear_verification=True),
                  stuck)
    assert not result.success
    assert result.message.startswith('no feasible gains found on the linear model: '
                                     'constraint (b): every stable candidate')
    assert "max_imag = 15 rad/s: the liquid's mode sqrt(g / l_p) = 17.16 rad/s is above the " \
           'bound; raise max_imag above it' in result.message
    assert _figure(result.message, r'\|Im\| >= ([0-9.]+) rad/s') > 15.0
    assert 'widen the box' not in result.message
    derived = resolve_description(_without_max_imag_small_tank(None)).config
    assert 17.155 < derived.design.max_imag < 17.3
    tuned = tune(TuneRequest(seed=1, max_evaluations=400, skip_nonlinear_verification=True),
                 derived)
    assert tuned.success, tuned.message
    assert tuned.linear.max_abs_imag < derived.design.max_imag


def test_a_zvd_request_names_the_liquid_mode_above_max_imag_too():
    """The "zvd" search asks (a) and (b) of the linear model: (b) binds the same way."""
    stuck = resolve_description(_without_max_imag_small_tank(15.0)).config
    result = tune(TuneRequest(seed=1, max_evaluations=8, tank_reference='zvd'), stuck)
    assert not result.success
    assert result.message.startswith('no gains and zvd shaping passed the nonlinear forward '
                                     'and backward tilts: constraint (b): every stable '
                                     'candidate'), result.message
    assert "the liquid's mode sqrt(g / l_p) = 17.16 rad/s is above the bound" in result.message


def test_a_torque_limit_below_the_tuning_run_is_named(config):
    """u3 <= 1 N m on Table I: the linear run's tilted tank alone needs more (1.3 N m)."""
    result = tune(TuneRequest(seed=1, max_evaluations=400, skip_nonlinear_verification=True,
                              torque_limits=(572.79, 191.69, 1.0)), config)
    assert not result.success
    assert re.search(r'linear model: torque limit u3: the linear tuning run needs [0-9.]+ N m '
                     r'or more on every candidate \(\d+\) that meets \(a\)-\(d\), limit 1 N m$',
                     result.message), result.message
    assert _figure(result.message, r'needs ([0-9.]+) N m') > 1.0


def test_the_nonlinear_check_every_candidate_failed_is_named(config):
    """u3 <= 1.2 N m: the paper's and a faster candidate keep (8) and (9), exceed u3."""
    limited = with_torque_limits(config, np.array([572.79, 191.69, 1.2]))
    candidates = np.array([config.design.paper_gains, [2.5, 2.4191, 0.8]])
    forward, backward = verify_nonlinear(limited, candidates)
    assert np.all(forward.eta_margin >= 0) and np.all(backward.eta_margin >= 0)
    needed = np.maximum(forward.max_abs_generalized_force[:, 2],
                        backward.max_abs_generalized_force[:, 2])
    assert np.all(needed > 1.2)
    message = nonlinear_bound(forward, backward)
    assert message == (f'torque limit u3: the nonlinear verification needed {needed.min():.4g} '
                       'N m or more on every candidate (2) that keeps (8) and (9), limit 1.2 N m')
    forward, backward = verify_nonlinear(config, candidates[:1])  # the paper's limits
    assert forward.feasible[0] and backward.feasible[0]
    assert not (forward.robust & backward.robust)[0]  # the paper's gains: the detuned corner
    detuned_eta = max(forward.detuned_max_abs_eta[0], backward.detuned_max_abs_eta[0])
    assert detuned_eta > config.design.critical_angle  # what the corner breaks: (8)
    assert nonlinear_bound(forward, backward) == (
        'the detuned plant: every candidate (1) that passes the nominal tilts fails (8), (9) '
        f'or the torque limits on a detuned corner; there |eta| reaches {detuned_eta:.4g} rad '
        f'or more, eta_c = {config.design.critical_angle:.4g} rad')


def test_a_tune_whose_tilts_need_more_than_the_limit_names_it(config):
    """A 1 kg m^2 tank, u3 <= 20 N m: the linear run fits, the tilts' steps need ~35 N m."""
    heavy = dataclasses.replace(config, system=config.system.replace(I_t=1.0))
    result = tune(TuneRequest(seed=1, max_evaluations=400, skip_refinement=True,
                              torque_limits=(572.79, 191.69, 20.0)),
                  heavy, pool_size=4, max_rounds=1)
    assert not result.success and result.feasible_evaluations > 0
    assert result.message.startswith('none of 4 linearly feasible candidates passed the '
                                     'nonlinear verification: torque limit u3: the nonlinear '
                                     'verification needed '), result.message
    assert result.message.endswith('limit 20 N m')
    assert _figure(result.message, r'needed ([0-9.]+) N m') > 20.0


@pytest.mark.parametrize('option, key', [('--max-imag', 'design.max_imag'),
                                         ('--torque-limits', 'design.torque_limits')])
def test_help_says_the_defaults_are_the_descriptions(option, key):
    """slosh-tune --help: i_m and u_p default to the tuner's description, not the paper."""
    text = ' '.join(build_parser().format_help().split())
    assert re.search(re.escape(option) + r' .*?\(default: the tuner\'s description\'s '
                     + re.escape(key), text), text
    assert "(default: the paper's)" not in text.split(option)[1].split('--')[0]
