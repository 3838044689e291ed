"""Constraint (e) is checked with the controller's own law, eqs. (3)-(4) (issue 12).

The tuner's torque figure (``evaluate_linear(...).max_abs_generalized_force``) must equal

- u of eq. (3) built independently from the model's explicit blocks D, C, G at
  ``q_p = dq_p = 0`` along the same linear run (no law code), and
- the law the node runs (``ControlCycle``, one state at a time) at the same samples,

so neither a re-derived w_3 nor a drift between the tuner and the controller can pass.
"""

from __future__ import annotations

import numpy as np
import pytest

from slosh_controller.law import (
    ControlCycle,
    LawSettings,
    PhaseReference,
    PidGains,
    TankReference,
)
from slosh_model.dynamics import coriolis_matrix, gravity_vector, mass_matrix
from slosh_model.trajectories import JointReference
from slosh_tuner.evaluation import evaluate_linear, make_problem
from slosh_tuner.linear_simulation import simulate_linear

CANDIDATES = np.array([[1.8566, 2.4191, 0.5634],   # the paper's (f1, f2, f3)
                       [1.2, 1.5, 0.3],
                       [2.5, 2.0, 1.0]])


@pytest.fixture(scope='module')
def runs(config):
    problem = make_problem(config)
    evaluation = evaluate_linear(problem, CANDIDATES)
    run = simulate_linear(problem.closed_loop, PidGains.from_paper(*CANDIDATES.T),
                          problem.initial_state, horizon=problem.horizon, dt=problem.dt)
    return problem, evaluation, run


def _explicit_blocks(problem, f, q_t, q_t_rate, z):
    """Peak |u_i| of eq. (3) from D, C, G themselves, w_3 = f1 e_t - f2 dq_t + f3 z."""
    system, closed_loop, arm = problem.config.system, problem.closed_loop, problem.arm
    k1, k2 = closed_loop.k1, closed_loop.k2
    peak = np.zeros(3)
    for k in range(len(q_t)):
        w3 = f[0] * (closed_loop.operating_point - q_t[k]) - f[1] * q_t_rate[k] + f[2] * z[k]
        q = np.array([*arm.position[k], q_t[k], 0.0])
        q_dot = np.array([*arm.velocity[k], q_t_rate[k], 0.0])
        v = np.array([*arm.acceleration[k], -k1 * q_t_rate[k] - k2 * q_t[k] + k2 * w3])
        u = (mass_matrix(q, system)[:3, :3] @ v
             + coriolis_matrix(q, q_dot, system)[:3, :3] @ q_dot[:3]
             + gravity_vector(q, system)[:3])
        peak = np.maximum(peak, np.abs(u))
    return peak


@pytest.mark.parametrize('index', range(len(CANDIDATES)))
def test_tuner_torques_equal_eq3_from_the_explicit_blocks(runs, index):
    problem, evaluation, run = runs
    q_t = problem.closed_loop.operating_point + run.state(2)[index]
    expected = _explicit_blocks(problem, CANDIDATES[index], q_t, run.state(6)[index],
                                run.state(8)[index])
    np.testing.assert_allclose(evaluation.max_abs_generalized_force[index], expected,
                               rtol=1e-10)


def test_tuner_torques_equal_the_nodes_law(runs):
    """The node's one-state path, with the integral term set to f3 z at each sample."""
    problem, evaluation, run = runs
    closed_loop, arm = problem.closed_loop, problem.arm
    index = 0
    f1, f2, f3 = CANDIDATES[index]
    gains = PidGains.from_paper(f1, f2, f3)
    settings = LawSettings(gains=gains, k1=closed_loop.k1, k2=closed_loop.k2,
                           torque_limits=(1e9, 1e9, 1e9))
    peak = np.zeros(3)
    q_t = closed_loop.operating_point + run.state(2)[index]
    for k in range(len(q_t)):
        law = ControlCycle(problem.config.system, settings)
        hold = PhaseReference(_Sample(arm, k), TankReference(closed_loop.operating_point))
        law.start(hold, 1.0, 0.0)
        law.i_term = f3 * run.state(8)[index, k]
        law((*arm.position[k], q_t[k]), (*arm.velocity[k], run.state(6)[index, k]), 0.0, 1e-3)
        peak = np.maximum(peak, np.abs(law.output['demanded_force']))
    np.testing.assert_allclose(evaluation.max_abs_generalized_force[index], peak, rtol=1e-12)


class _Sample:
    """The arm reference of sample k at every time (a one-row table)."""

    def __init__(self, arm, k):
        self.arm, self.k = arm, k

    def __call__(self, t):
        arm, k = self.arm, self.k
        return JointReference(arm.position[k], arm.velocity[k], arm.acceleration[k])
