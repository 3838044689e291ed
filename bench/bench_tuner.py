"""Benchmark of slosh_tuner: candidate evaluations/s vs a naive solve_ivp loop, and a default call.

Run from the repository root (after ``source env.sh``)::

    python bench/bench_tuner.py

Prints

- candidate evaluations per second of the batched exact evaluation
  (:func:`slosh_tuner.evaluation.evaluate_linear`: matrix exponential on the grid, every
  constraint (a)-(e), torques for every candidate that passes (a)-(d)) and of a naive loop
  doing the same checks one candidate at a time with ``solve_ivp`` (RK45, rtol 1e-8,
  atol 1e-10, ``t_eval`` on the same grid) and eq. (3) per candidate, on the same candidates,
  in the same run; their ratio (goal >= 200) and whether both agree on feasibility; and, for
  reference, the naive loop at solve_ivp's default tolerances (rtol 1e-3);
- the wall time of a default TunePID-equivalent design call (``tune(TuneRequest(seed=1))``:
  search and nonlinear verification), split into its phases (goal <= 10 s), then the same
  with ``tank_reference='zvd'`` (the joint search of gains and shaping, issue 14).

The machine's load changes the absolute figures; the ratio is measured within one run.
"""

from __future__ import annotations

import os
import time

import numpy as np
from scipy.integrate import solve_ivp

from slosh_controller.law import LawSettings, PidGains, law_on_the_arm_path
from slosh_model.constraints import SETTLING_BAND_FRACTION
from slosh_model.description import load_config
from slosh_tuner.design import TuneRequest, tune
from slosh_tuner.evaluation import (
    evaluate_linear,
    interpolated_settling_time,
    make_problem,
)

ACCURATE = {'rtol': 1e-8, 'atol': 1e-10}
"""Tolerances that bring solve_ivp near the exact method (the tests' 1e-8 agreement)."""
CANDIDATES = 400
NAIVE_CANDIDATES = 25
BOX = (np.array([0.0, 0.0, 0.0]), np.array([5.0, 3.0, 4.0]))
"""Where the search spends its evaluations (around the paper's gains and the optimum)."""


def naive_evaluate(problem, f: np.ndarray, tolerances: dict | None = None) -> bool:
    """One candidate, the straightforward way: poles, solve_ivp, eq. (3) on the grid."""
    closed_loop = problem.closed_loop
    gains = PidGains.from_paper(*f)
    poles = closed_loop.poles(gains)
    if poles.real.max() >= 0.0 or np.abs(poles.imag).max() >= problem.max_imag:
        return False
    matrix = closed_loop.augmented(gains)
    solution = solve_ivp(lambda t, x: matrix @ x, (0.0, problem.horizon), problem.initial_state,
                         t_eval=problem.t, **(tolerances or ACCURATE))
    x = solution.y
    q_t0 = closed_loop.operating_point
    q_t = q_t0 + x[2]
    eta = x[3] - q_t
    eta_c = problem.critical_angle
    settle = interpolated_settling_time(problem.t, eta + q_t0, SETTLING_BAND_FRACTION * eta_c)
    if np.abs(eta).max() > eta_c or np.abs(q_t).max() > eta_c:
        return False
    settings = LawSettings(gains=gains, k1=closed_loop.k1, k2=closed_loop.k2)
    u = law_on_the_arm_path(problem.arm, q_t, x[6], q_t0, gains, gains.i * x[8], settings,
                            problem.config.system).demanded_force
    del settle  # computed as the search needs it; feasibility does not depend on it
    return bool(np.all(np.abs(u).max(axis=0) <= problem.torque_limits))


def bench_evaluations() -> None:
    config = load_config()
    problem = make_problem(config)
    rng = np.random.default_rng(0)
    f = rng.uniform(*BOX, size=(CANDIDATES, 3))
    evaluate_linear(problem, f[:8])  # warm-up
    naive_evaluate(problem, f[0])
    best_batched = np.inf
    for _ in range(3):
        start = time.perf_counter()
        result = evaluate_linear(problem, f)
        best_batched = min(best_batched, time.perf_counter() - start)
    start = time.perf_counter()
    naive = [naive_evaluate(problem, f[k]) for k in range(NAIVE_CANDIDATES)]
    naive_time = (time.perf_counter() - start) / NAIVE_CANDIDATES
    start = time.perf_counter()
    for k in range(NAIVE_CANDIDATES):
        naive_evaluate(problem, f[k], {})
    loose_time = (time.perf_counter() - start) / NAIVE_CANDIDATES
    batched_rate = CANDIDATES / best_batched
    naive_rate = 1.0 / naive_time
    agree = np.array_equal(np.array(naive), result.feasible[:NAIVE_CANDIDATES])
    print(f'candidates: {CANDIDATES} uniform in f1 [0, 5], f2 [0, 3], f3 [0, 4]; '
          f'{int(result.feasible.sum())} feasible')
    print(f'batched exact evaluation : {batched_rate:9.0f} candidates/s '
          f'({best_batched / CANDIDATES * 1e3:.3f} ms each)')
    print(f'naive solve_ivp loop     : {naive_rate:9.1f} candidates/s '
          f'({naive_time * 1e3:.1f} ms each, {NAIVE_CANDIDATES} candidates)')
    print(f'ratio                    : {batched_rate / naive_rate:9.0f}x   (goal >= 200x); '
          f'feasibility agrees: {agree}')
    print(f'naive, default tolerances: {1.0 / loose_time:9.1f} candidates/s '
          f'({loose_time * 1e3:.1f} ms each; rtol 1e-3, not accurate to 1e-8) -> ratio '
          f'{batched_rate * loose_time:.0f}x')


def bench_default_call(tank_reference: str = '') -> None:
    start = time.perf_counter()
    result = tune(TuneRequest(seed=1, tank_reference=tank_reference))
    wall = time.perf_counter() - start
    timings = ', '.join(f'{name} {seconds:.2f} s' for name, seconds in result.timings.items())
    print(f'default design call (seed 1, tank_reference {tank_reference!r}): {wall:.2f} s '
          f'wall ({timings}; goal <= 10 s); success {result.success}')
    if result.f is not None:
        print(f'  gains f1 = p = {result.f[0]:.4f}, f2 = d = {result.f[1]:.4f}, '
              f'f3 = i = {result.f[2]:.4f}')
    for name in ('linear', 'nonlinear_forward', 'nonlinear_backward'):
        ours, paper = getattr(result, name), getattr(result, 'paper_' + name)
        print(f'  {name:<19} settling {ours.settling_time:6.3f} s '
              f'(paper {paper.settling_time:6.3f} s), max|eta| {ours.max_abs_eta:.5f} '
              f'(paper {paper.max_abs_eta:.5f}), '
              f'feasible {ours.feasible} (paper {paper.feasible})')


def main() -> None:
    print(f'load average: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs')
    bench_evaluations()
    bench_default_call()
    bench_default_call('zvd')


if __name__ == '__main__':
    main()
