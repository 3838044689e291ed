"""Benchmark of slosh_model's plant: RK4 step cost and a 30 s open-loop run vs DOP853.

Run from the repository root (after ``source env.sh``, or with slosh_model on PYTHONPATH)::

    python bench/bench_model.py

Prints

- the cost of one ``plant_vector_field`` call and of one RK4 step (``rk4_step``, 4 calls),
  unbatched, and per state when batched over 64 and 256 states;
- a 30 s open-loop run with RK4 at 1 kHz vs ``solve_ivp`` DOP853 at rtol 1e-10: wall times,
  their ratio (same process, same run) and the max state difference;
- a prototype of a specialized single-state step (not part of slosh_model), to show what an
  unbatched fast path could gain.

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

from slosh_model.dynamics import gravity_vector, plant_vector_field
from slosh_model.integrator import rk4_step
from slosh_model.parameters import initial_state, table_one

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
        x = rk4_step(plant_vector_field, index * DT, x, u, DT, system)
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
    print(f'  RK4 1 kHz ({steps} steps)         : {rk4_wall:8.3f} s wall')
    print(f'  solve_ivp DOP853 rtol 1e-10 ({solution.nfev} f-evals): {ivp_wall:8.3f} s wall')
    print(f'  wall-time ratio RK4 / DOP853   : {rk4_wall / ivp_wall:8.3f}')
    print(f'  max |x_RK4 - x_DOP853|         : {difference.max():.3e} '
          f'(q: {difference[:, :4].max():.3e} rad, dq: {difference[:, 4:].max():.3e} rad/s)')


# --- prototype: a specialized single-state path (not part of slosh_model) ---------------

def _prototype_coefficients(s):
    """P, g w, J and c l_p^2 of the closed form, recomputed from Table I as plain floats."""
    arms = [[s.lc1, 0.0, 0.0, 0.0], [s.l1, s.lc2, 0.0, 0.0],
            [s.l1, s.l2, s.l_t + s.l_ct, 0.0], [s.l1, s.l2, s.l_t, s.l_p]]
    masses = [s.m1, s.m2, s.m_t, s.m_p]
    products = [[sum(m * a[j] * a[k] for m, a in zip(masses, arms)) for k in range(4)]
                for j in range(4)]
    weights = [s.g * sum(m * a[j] for m, a in zip(masses, arms)) for j in range(4)]
    return products, weights, [s.I1, s.I2, s.I_t, 0.0], s.c * s.l_p ** 2


def _prototype_field(x, u, coefficients):
    """Pure-Python scalar vector field: the same closed form, Cholesky on a 4x4."""
    products, weights, inertia, viscous = coefficients
    q1, q2, qt, qp, w1, w2, wt, wp = x
    phi = (q1, q1 + q2, qt - 0.5 * math.pi, qp - 0.5 * math.pi)
    rate = (w1, w1 + w2, wt, wp)
    square = [r * r for r in rate]
    cqt = math.cos(qt)
    rhs = [u[0] - u[1], u[1], u[2], -viscous * cqt * cqt * (wp - wt)]
    m = [[0.0] * 4 for _ in range(4)]
    for j in range(4):
        rhs[j] -= weights[j] * math.cos(phi[j])
        m[j][j] = products[j][j] + inertia[j]
        for k in range(j + 1, 4):
            d = phi[j] - phi[k]
            c, s = math.cos(d), math.sin(d)
            p = products[j][k]
            m[j][k] = m[k][j] = p * c
            rhs[j] -= p * s * square[k]
            rhs[k] += p * s * square[j]
    for j in range(4):  # Cholesky, lower triangle in place
        pivot = math.sqrt(m[j][j] - sum(m[j][k] ** 2 for k in range(j)))
        m[j][j] = pivot
        for i in range(j + 1, 4):
            m[i][j] = (m[i][j] - sum(m[i][k] * m[j][k] for k in range(j))) / pivot
    y = [0.0] * 4
    for i in range(4):
        y[i] = (rhs[i] - sum(m[i][k] * y[k] for k in range(i))) / m[i][i]
    for i in range(3, -1, -1):
        y[i] = (y[i] - sum(m[k][i] * y[k] for k in range(i + 1, 4))) / m[i][i]
    return (w1, w2, wt, wp, y[0], y[1] - y[0], y[2], y[3])


def _prototype_rk4(x, u, dt, coefficients):
    k1 = _prototype_field(x, u, coefficients)
    k2 = _prototype_field([a + 0.5 * dt * b for a, b in zip(x, k1)], u, coefficients)
    k3 = _prototype_field([a + 0.5 * dt * b for a, b in zip(x, k2)], u, coefficients)
    k4 = _prototype_field([a + dt * b for a, b in zip(x, k3)], u, coefficients)
    return [a + dt / 6.0 * (b + 2.0 * c + 2.0 * d + e)
            for a, b, c, d, e in zip(x, k1, k2, k3, k4)]


def _bench_prototypes(system) -> None:
    q, q_dot = initial_state('section_iv')
    x = np.concatenate([q, q_dot])
    u = gravity_vector(q, system)[:3]
    coefficients = _prototype_coefficients(system)
    x_list, u_list = x.tolist(), u.tolist()
    error = np.abs(np.array(_prototype_rk4(x_list, u_list, DT, coefficients))
                   - rk4_step(plant_vector_field, 0.0, x, u, DT, system)).max()
    step = _per_call(lambda: _prototype_rk4(x_list, u_list, DT, coefficients), 2000)
    print('\nPrototype single-state paths (not in slosh_model):')
    print(f'  pure-Python floats RK4 step    : {step * 1e6:8.2f} us per step '
          f'(|diff| to rk4_step {error:.1e})')
    try:
        from numba import njit
    except ImportError:
        print('  numba not importable: compiled whole-step prototype skipped')
        return
    field = njit(cache=False)(_numba_field_source())
    arrays = (np.array(coefficients[0]), np.array(coefficients[1]),
              np.array(coefficients[2]), float(coefficients[3]))

    @njit(cache=False)
    def whole_step(x, u, dt, products, weights, inertia, viscous):
        k1 = field(x, u, products, weights, inertia, viscous)
        k2 = field(x + 0.5 * dt * k1, u, products, weights, inertia, viscous)
        k3 = field(x + 0.5 * dt * k2, u, products, weights, inertia, viscous)
        k4 = field(x + dt * k3, u, products, weights, inertia, viscous)
        return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    error = np.abs(whole_step(x, u, DT, *arrays)
                   - rk4_step(plant_vector_field, 0.0, x, u, DT, system)).max()
    step = _per_call(lambda: whole_step(x, u, DT, *arrays), 20000)
    print(f'  numba whole RK4 step (1 call)  : {step * 1e6:8.2f} us per step '
          f'(|diff| to rk4_step {error:.1e})')


def _numba_field_source():
    def field(x, u, products, weights, inertia, viscous):
        phi = np.array([x[0], x[0] + x[1], x[2] - 0.5 * np.pi, x[3] - 0.5 * np.pi])
        rate = np.array([x[4], x[4] + x[5], x[6], x[7]])
        m = np.empty((4, 4))
        cqt = np.cos(x[2])
        rhs = np.array([u[0] - u[1], u[1], u[2], -viscous * cqt * cqt * (x[7] - x[6])])
        for j in range(4):
            rhs[j] -= weights[j] * np.cos(phi[j])
            for k in range(4):
                m[j, k] = products[j, k] * np.cos(phi[j] - phi[k])
                rhs[j] -= products[j, k] * np.sin(phi[j] - phi[k]) * rate[k] ** 2
            m[j, j] += inertia[j]
        y = np.linalg.solve(m, rhs)
        return np.array([x[4], x[5], x[6], x[7], y[0], y[1] - y[0], y[2], y[3]])
    return field


def main() -> None:
    system = table_one()
    rng = np.random.default_rng(0)
    print('slosh_model benchmark (Table I)\n')
    _bench_steps(system, rng)
    _open_loop_run(system)
    _bench_prototypes(system)


if __name__ == '__main__':
    main()
