"""Benchmark of slosh_model's plant: RK4 step cost and a 30 s open-loop run vs DOP853.

Run from the repository root (after ``source env.sh``, or with slosh_model on PYTHONPATH)::

    python bench/bench_model.py

Prints

- the cost of one ``plant_vector_field`` call and of one RK4 step (``rk4_step``, 4 calls),
  unbatched, and per state when batched over 64 and 256 states;
- a 30 s open-loop run with RK4 at 1 kHz vs ``solve_ivp`` DOP853 at rtol 1e-10: wall times,
  their ratio (same process, same run) and the max state difference;
- the compiled ``dynamics.plant_step`` (what the plant node runs, also used for the 30 s
  run), against the same goal.

The goal of the issue is a model step <= 30 us.

The open-loop input: the Section IV pose (link 1 upright) is unstable under any constant
input, so the run uses a hanging pose q0 = (-pi/2 + 0.3, -0.6, 0, 0). There the constant
gravity-holding forces u = G(q0)[:3] make q0 a stable equilibrium (dG/dq positive definite,
checked below). The run starts at q0 with Section IV's tank and liquid disturbance
(q_t, q_p, dq_t, dq_p) = (0.01, 0.02, 0.05, -0.02), so the arm swings a little and the
liquid sloshes with damping; the state stays bounded.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from slosh_model.description import initial_state, table_one
from slosh_model.dynamics import chain_coefficients, gravity_vector, plant_step, plant_vector_field
from slosh_model.integrator import rk4_step

DT = 1e-3
RUN_SECONDS = 30.0


def _per_call(function, repeats: int) -> float:
    """Best of 5 rounds of ``repeats`` calls, seconds per call."""
    function()  # warm-up (and compilation, if any)
    best = math.inf
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(repeats):
            function()
        best = min(best, (time.perf_counter() - start) / repeats)
    return best


def _bench_steps(system, rng) -> None:
    q, q_dot = initial_state('section_iv')
    x = np.concatenate([q, q_dot])
    u = gravity_vector(q, system)[:3]
    field = _per_call(lambda: plant_vector_field(0.0, x, u, system), 2000)
    step = _per_call(lambda: rk4_step(plant_vector_field, 0.0, x, u, DT, system), 1000)
    print(f'plant_vector_field, 1 state      : {field * 1e6:8.2f} us per call')
    print(f'rk4_step, 1 state                : {step * 1e6:8.2f} us per step '
          f'(goal <= 30 us: {"met" if step <= 30e-6 else "MISSED"})')
    for batch in (64, 256):
        xs = x + 0.05 * rng.standard_normal((batch, 8))
        us = np.broadcast_to(u, (batch, 3)).copy()
        per_step = _per_call(lambda: rk4_step(plant_vector_field, 0.0, xs, us, DT, system),
                             200)
        print(f'rk4_step, batch of {batch:3d}          : {per_step * 1e6:8.2f} us per step, '
              f'{per_step / batch * 1e6:6.3f} us per state-step')


def _open_loop_run(system) -> None:
    q0 = np.array([-0.5 * np.pi + 0.3, -0.6, 0.0, 0.0])
    u = gravity_vector(q0, system)[:3]
    coefficients = chain_coefficients(system)
    plant_step(np.zeros(8), u, DT, coefficients)  # compile (or load the cache)
    h = 1e-6
    stiffness = np.array([(gravity_vector(q0 + h * e, system)
                           - gravity_vector(q0 - h * e, system)) / (2 * h)
                          for e in np.eye(4)])
    stiffness_eigenvalues = np.linalg.eigvalsh(0.5 * (stiffness + stiffness.T))
    _, section_iv_rates = initial_state('section_iv')
    x0 = np.concatenate([q0 + [0.0, 0.0, 0.01, 0.02], section_iv_rates])
    steps = int(round(RUN_SECONDS / DT))
    t_eval = np.arange(steps + 1) * DT

    start = time.perf_counter()
    rk4 = np.empty((steps + 1, 8))
    rk4[0] = x = x0
    for index in range(steps):
        x = plant_step(x, u, DT, coefficients)
        rk4[index + 1] = x
    rk4_wall = time.perf_counter() - start

    start = time.perf_counter()
    solution = solve_ivp(lambda t, state: plant_vector_field(t, state, u, system),
                         (0.0, RUN_SECONDS), x0, method='DOP853', t_eval=t_eval, rtol=1e-10,
                         atol=1e-12)
    ivp_wall = time.perf_counter() - start
    difference = np.abs(rk4 - solution.y.T)
    print(f'\n30 s open-loop run, hanging pose q0 = {np.round(q0, 4).tolist()}, '
          f'u = G(q0)[:3] = {np.round(u, 3).tolist()} N m held')
    print(f'  dG/dq eigenvalues at q0 (all > 0: stable): {np.round(stiffness_eigenvalues, 3)}')
    print(f'  max |q| excursion from q0: {np.abs(rk4[:, :4] - q0).max():.4f} rad, '
          f'max |dq|: {np.abs(rk4[:, 4:]).max():.4f} rad/s')
    print(f'  plant_step RK4 1 kHz ({steps} steps): {rk4_wall:8.3f} s wall')
    print(f'  solve_ivp DOP853 rtol 1e-10 ({solution.nfev} f-evals): {ivp_wall:8.3f} s wall')
    print(f'  wall-time ratio RK4 / DOP853   : {rk4_wall / ivp_wall:8.3f}')
    print(f'  max |x_RK4 - x_DOP853|         : {difference.max():.3e} '
          f'(q: {difference[:, :4].max():.3e} rad, dq: {difference[:, 4:].max():.3e} rad/s)')


def _bench_plant_step(system, rng) -> None:
    """Time the compiled RK4 step that the plant node and the offline closed loop use."""
    coefficients = chain_coefficients(system)
    x = np.concatenate(initial_state('section_iv'))
    u = rng.normal(0.0, 10.0, size=3)
    plant_step(x, u, DT, coefficients)  # compile (or load the cache)
    error = np.abs(plant_step(x, u, DT, coefficients)
                   - rk4_step(plant_vector_field, 0.0, x, u, DT, system)).max()
    step = _per_call(lambda: plant_step(x, u, DT, coefficients), 20000)
    verdict = 'met' if step <= 30e-6 else 'MISSED'
    print('\ndynamics.plant_step (compiled RK4 of eq. (1); the sim and the offline loop use it):')
    print(f'  1 state                        : {step * 1e6:8.2f} us per step (goal <= 30 us: '
          f'{verdict}; |diff| to rk4_step {error:.1e})')
    for batch in (64, 256):
        xs = np.tile(x, (batch, 1))
        us = np.tile(u, (batch, 1))
        per_step = _per_call(lambda: plant_step(xs, us, DT, coefficients), 500)
        print(f'  batch of {batch:3d}                   : {per_step * 1e6:8.2f} us per step, '
              f'{per_step / batch * 1e6:6.3f} us per state-step')


def main() -> None:
    system = table_one()
    rng = np.random.default_rng(0)
    print('slosh_model benchmark (Table I)\n')
    _bench_steps(system, rng)
    _open_loop_run(system)
    _bench_plant_step(system, rng)


if __name__ == '__main__':
    main()
