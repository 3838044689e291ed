"""Compiled offline closed loop: the law of eqs. (3)-(4) at 1 kHz on the plant of eq. (1).

:func:`closed_loop_kernel` runs :func:`slosh_controller.law_kernel.law_cycle` (the law the
node runs) against :func:`slosh_model.kernels.plant_rk4_row` with a zero-order hold, for a
batch of runs, with no per-step Python overhead. Inputs are trusted (checked by
:func:`slosh_controller.closed_loop.simulate_tilt`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from slosh_controller.law_kernel import LAW_INPUT, LAW_OUTPUT, law_cycle, reference_at
from slosh_model.kernels import plant_rk4_row


@njit(cache=True)
def closed_loop_kernel(x0: np.ndarray, gains: np.ndarray, references: np.ndarray, dt: float,
                       substeps: int, constants: np.ndarray, plant: tuple, record_every: int,
                       states: np.ndarray, forces: np.ndarray, statistics: np.ndarray
                       ) -> None:
    """Run B closed loops of eqs. (1), (3), (4) for ``len(references) - 1`` steps.

    Parameters
    ----------
    x0 : (B, 8) initial states. gains : (1 or B, 3) p, i, d.
    references : (n + 1,) LAW_REFERENCE records on the grid t_k = k dt.
    constants : (1,) LAW_CONSTANTS record (the controller's model, one plant).
    plant : ``ChainCoefficients.kernel_arguments`` of the simulated plant(s), 1 or B.
    states : (B, samples, 8), forces : (B, samples, 3) — every ``record_every``-th step.
    statistics : (B, 10) — max |eta|, min q_t, max q_t, max |u_i| demanded (3), saturated
        steps, sum of squared arm errors, final tank error, steps.
    """
    (plant_products, plant_cross_products, plant_gravity, plant_cross_gravity, plant_inertia,
     plant_viscous) = plant
    steps = references.shape[0] - 1
    cycle = np.zeros(1, LAW_INPUT)
    result = np.zeros(1, LAW_OUTPUT)
    state, out = cycle[0], result[0]
    state.dt = dt
    for run in range(x0.shape[0]):
        index = np.int64(run)
        m = np.int64(0) if plant_products.shape[0] == 1 else index
        g = np.int64(0) if gains.shape[0] == 1 else index
        for n in range(3):
            state.gains[n] = gains[g, n]
        x = x0[index].copy()
        state.i_term = 0.0
        max_eta = abs(x[3] - x[2])
        min_tank = x[2]
        max_tank = x[2]
        max_force = np.zeros(3)
        saturated = 0.0
        squared_error = 0.0
        sample = 0
        for k in range(steps + 1):
            for n in range(3):
                state.q_bar[n] = x[n]
                state.q_bar_dot[n] = x[4 + n]
            reference_at(references, dt, k * dt, state)
            law_cycle(state, constants[0], out)
            state.i_term = out.next_i_term
            if k % record_every == 0:
                states[index, sample] = x
                forces[index, sample] = out.generalized_force
                sample += 1
            for joint in range(3):
                max_force[joint] = max(max_force[joint], abs(out.demanded_force[joint]))
            if out.saturated[0] + out.saturated[1] + out.saturated[2] > 0:
                saturated += 1.0
            squared_error += (out.tracking_error[0] * out.tracking_error[0]
                              + out.tracking_error[1] * out.tracking_error[1])
            if k == steps:
                break
            plant_rk4_row(x, out.generalized_force, dt, substeps, plant_products[m],
                          plant_cross_products[m], plant_gravity[m], plant_cross_gravity[m],
                          plant_inertia[m], plant_viscous[m])
            max_eta = max(max_eta, abs(x[3] - x[2]))
            min_tank = min(min_tank, x[2])
            max_tank = max(max_tank, x[2])
        statistics[index, 0] = max_eta
        statistics[index, 1] = min_tank
        statistics[index, 2] = max_tank
        statistics[index, 3:6] = max_force
        statistics[index, 6] = saturated
        statistics[index, 7] = squared_error
        statistics[index, 8] = out.tracking_error[2]
        statistics[index, 9] = steps
