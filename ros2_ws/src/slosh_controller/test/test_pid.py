"""The PID of eq. (4) with control_toolbox's shape (slosh_controller/pid.py), and the law's use.

References: control_toolbox's ``Pid::compute_command(error, error_dot, dt)``: command
``p e + i_term + d de`` clamped, ``i_term += dt i e`` after the command (so the first
command has no integral part), back-calculation ``i_term += dt (i e + (cmd - unclamped) /
T_t)``, conditional integration stops while the clamp holds and the step pushes further in.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from slosh_controller.law import (
    LawSettings,
    PhaseReference,
    PidGains,
    TankReference,
    TiltLaw,
    tank_inertia,
)
from slosh_controller.pid import Pid
from slosh_model.description import load_config
from slosh_model.trajectories import HoldPosition


def test_unclamped_pid_is_p_plus_the_sum_of_i_e_dt_plus_d():
    pid = Pid(p=2.0, i=0.5, d=0.25)
    errors = [0.3, -0.1, 0.2, 0.05]
    i_term = 0.0
    for k, error in enumerate(errors):
        command = pid.compute_command(error, 10.0 * k, 1e-3)
        assert command == pytest.approx(2.0 * error + i_term + 0.25 * 10.0 * k, rel=1e-15)
        i_term += 0.5 * error * 1e-3
        assert pid.i_term == pytest.approx(i_term, rel=1e-15)
    pid.reset()
    assert pid.i_term == 0.0


def test_a_change_of_i_is_bumpless_and_of_p_moves_by_dp_e():
    pid = Pid(p=2.0, i=0.5, d=0.25)
    for _ in range(100):
        pid.compute_command(0.2, 0.0, 1e-3)
    before = pid.compute_command(0.2, 0.0, 0.0)
    pid.i = 5.0
    assert pid.compute_command(0.2, 0.0, 0.0) == before
    pid.p = 3.0
    assert pid.compute_command(0.2, 0.0, 0.0) == pytest.approx(before + 1.0 * 0.2, rel=1e-15)


def test_back_calculation_settles_where_the_integrand_vanishes():
    """Held in the clamp: i e + (u_max - (p e + i_term)) / T_t = 0."""
    pid = Pid(p=1.0, i=2.0, d=0.0, u_clamp_max=0.5, tracking_time_constant=0.1)
    for _ in range(20000):
        pid.compute_command(1.0, 0.0, 1e-3)
    assert pid.i_term == pytest.approx(0.5 - 1.0 + 2.0 * 0.1 * 1.0, rel=1e-9)


def test_conditional_integration_stops_only_while_it_pushes_into_the_clamp():
    pid = Pid(p=1.0, i=2.0, d=0.0, u_clamp_max=0.5,
              antiwindup_strategy='conditional_integration')
    pid.compute_command(1.0, 0.0, 1e-3)  # clamped, the step pushes further in: held
    assert pid.i_term == 0.0
    pid.compute_command(-1.0, 0.0, 1e-3)  # not clamped: integrates
    assert pid.i_term == pytest.approx(-2e-3, rel=1e-15)
    pid.i_term = 10.0
    pid.compute_command(-1.0, 0.0, 1e-3)  # clamped, but the step pulls out: integrates
    assert pid.i_term == pytest.approx(10.0 - 2e-3, rel=1e-15)


@pytest.mark.parametrize('fields', [
    {'antiwindup_strategy': 'clamp'}, {'u_clamp_min': 1.0, 'u_clamp_max': 0.0},
    {'tracking_time_constant': 0.0}])
def test_bad_settings_are_refused(fields):
    with pytest.raises(ValueError):
        Pid(p=1.0, i=1.0, d=0.0, **fields)


@pytest.mark.parametrize('call', [(math.nan, 0.0, 1e-3), (0.0, math.inf, 1e-3),
                                  (0.0, 0.0, -1e-3)])
def test_bad_inputs_are_refused_and_change_nothing(call):
    pid = Pid(p=1.0, i=1.0, d=0.0, i_term=0.25)
    with pytest.raises(ValueError):
        pid.compute_command(*call)
    assert pid.i_term == 0.25


# --- the law's PID ----------------------------------------------------------------------


def _saturating_run(strategy: str, gains: PidGains, steps: int = 300):
    """The law on a frozen state whose u3 saturates; yields (output, i_term before)."""
    system = load_config().system
    law = TiltLaw(system, LawSettings(gains=gains, torque_limits=(1e3, 1e3, 0.5),
                                      antiwindup_strategy=strategy))
    q_bar, q_bar_dot = np.array([1.2, -0.9, 0.0]), np.array([0.0, 0.0, 0.3])
    reference = PhaseReference(HoldPosition((1.2, -0.9)), TankReference(-0.404))
    for k in range(steps):
        before = float(law.i_term)
        yield law.update(k * 1e-3, 1e-3, q_bar, q_bar_dot, reference), before, law, system


@pytest.mark.parametrize('strategy', ['back_calculation', 'conditional_integration', 'none'])
def test_the_law_runs_control_toolboxs_pid_on_the_u3_window(strategy):
    """w3 is Pid.compute_command with the clamp where |u3| <= u_p,3 (slope k2 D-bar_33)."""
    gains = PidGains(p=1.8566, i=0.5634, d=2.4191)
    pid = Pid(p=gains.p, i=gains.i, d=gains.d, antiwindup_strategy=strategy)
    for out, before, law, system in _saturating_run(strategy, gains):
        assert pid.i_term == pytest.approx(before, rel=1e-12, abs=1e-15)
        slope = law.settings.k2 * tank_inertia(system)
        pid.u_clamp_min = float(out.auxiliary_input + (-0.5 - out.demanded_force[2]) / slope)
        pid.u_clamp_max = float(out.auxiliary_input + (0.5 - out.demanded_force[2]) / slope)
        error, error_dot = float(out.tracking_error[2]), -0.3
        command = pid.compute_command(error, error_dot, 1e-3)
        assert float(out.auxiliary_input) == pytest.approx(
            gains.p * error + before + gains.d * error_dot, rel=1e-12)
        assert command == pytest.approx(
            float(out.auxiliary_input + (out.generalized_force[2] - out.demanded_force[2])
                  / slope), rel=1e-9, abs=1e-12)
    assert out.saturated[2]
    assert pid.i_term == pytest.approx(float(law.i_term), rel=1e-12, abs=1e-15)


def test_a_live_change_of_gains_i_is_bumpless_in_the_law():
    """Replacing ``settings`` (the node's post-set callback) keeps the integral term."""
    gains = PidGains(p=1.8566, i=0.5634, d=2.4191)
    run = _saturating_run('none', gains, steps=200)
    for out, _, law, _ in run:
        pass
    state = (np.array([1.2, -0.9, 0.0]), np.array([0.0, 0.0, 0.3]))
    reference = PhaseReference(HoldPosition((1.2, -0.9)), TankReference(-0.404))
    before = law.update(0.2, 0.0, *state, reference)
    law.settings = dataclasses.replace(law.settings, gains=dataclasses.replace(gains, i=3.0))
    after = law.update(0.2, 0.0, *state, reference)
    assert float(after.auxiliary_input) == float(before.auxiliary_input)
    assert float(after.i_term) == float(before.i_term) != 0.0
    law.settings = dataclasses.replace(law.settings, gains=PidGains(p=2.8566, i=3.0, d=2.4191))
    moved = law.update(0.2, 0.0, *state, reference)
    assert float(moved.auxiliary_input - after.auxiliary_input) == pytest.approx(
        1.0 * float(after.tracking_error[2]), rel=1e-12)
