"""The exact linear simulation against scipy (matrix exponential and solve_ivp)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from slosh_controller.closed_loop import linearize
from slosh_controller.law import PidGains
from slosh_tuner.linear_simulation import (
    batched_expm,
    coupled_states,
    simulate_linear,
    tuning_initial_state,
)

F = np.array([[1.8566, 2.4191, 0.5634], [3.9, 0.09, 3.5], [0.4, 0.3, 0.5]])


@pytest.mark.parametrize('model', ['locked', 'full'])
def test_batched_expm_matches_scipy(config, model):
    closed_loop = linearize(config, model=model)
    matrices = closed_loop.augmented(PidGains.from_paper(*F.T)) * 0.05
    ours = batched_expm(matrices)
    for k in range(len(F)):
        np.testing.assert_allclose(ours[k], expm(matrices[k]), rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize('model', ['locked', 'full'])
def test_exact_simulation_agrees_with_solve_ivp(config, model):
    """Reference: DOP853 at rtol 1e-12 on the same augmented ODE; the grid is exact."""
    closed_loop = linearize(config, model=model)
    gains = PidGains.from_paper(*F.T)
    x0 = tuning_initial_state(config)
    run = simulate_linear(closed_loop, gains, x0, horizon=20.0, dt=1e-2)
    matrices = closed_loop.augmented(gains)
    for k in range(len(F)):
        reference = solve_ivp(lambda t, x, m=matrices[k]: m @ x, (0.0, 20.0), x0,
                              t_eval=run.t, method='DOP853', rtol=1e-12, atol=1e-14)
        for index in run.indices:
            np.testing.assert_allclose(run.state(int(index))[k], reference.y[index],
                                       rtol=0.0, atol=1e-8, err_msg=f'state {index}')


def test_locked_model_propagates_only_the_coupled_states(config):
    locked = linearize(config).augmented(PidGains(1.0, 1.0, 1.0))
    full = linearize(config, model='full').augmented(PidGains(1.0, 1.0, 1.0))
    assert coupled_states(locked).tolist() == [2, 3, 6, 7, 8, 9]
    assert coupled_states(full).tolist() == list(range(10))


def test_initial_state_follows_the_notes(config):
    eta_c = config.design.critical_angle
    x0 = tuning_initial_state(config)
    np.testing.assert_allclose(x0[[2, 3, 6, 7, 8, 9]],
                               [eta_c / 2, eta_c / 12, np.pi / 32, np.pi / 64, 0.0, 1.0])
    assert np.all(x0[[0, 1, 4, 5]] == 0.0)


def test_bad_grid_is_rejected(config):
    with pytest.raises(ValueError, match='horizon and dt'):
        simulate_linear(linearize(config), PidGains(1.0, 1.0, 1.0),
                        tuning_initial_state(config), horizon=1.0, dt=0.0)
