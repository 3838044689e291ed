"""Fixed-step RK4 with zero-order-hold input, and a solve_ivp reference path."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

VectorField = Callable[[float, np.ndarray, np.ndarray, Any], np.ndarray]
"""``f(t, x, u, params) -> dx/dt``, the python-control argument order."""


def rk4_step(f: VectorField, t: float, x: np.ndarray, u: np.ndarray, dt: float, params: Any,
             *, substeps: int = 1) -> np.ndarray:
    """Advance ``x`` by ``dt`` with classical RK4, holding ``u`` constant (zero-order hold).

    Parameters
    ----------
    f : vector field ``f(t, x, u, params)``.
    t : float, s — time at the start of the step.
    x : (..., n) array — state; any batch shape.
    u : (..., m) array — input held over the step.
    dt : float, s — step.
    params : passed through to ``f``.
    substeps : int, keyword-only — RK4 substeps of ``dt / substeps`` each (default 1).

    Returns
    -------
    (..., n) array — the state at ``t + dt``.
    """
    h = dt / substeps
    for index in range(substeps):
        time = t + index * h
        k1 = f(time, x, u, params)
        k2 = f(time + 0.5 * h, x + 0.5 * h * k1, u, params)
        k3 = f(time + 0.5 * h, x + 0.5 * h * k2, u, params)
        k4 = f(time + h, x + h * k3, u, params)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def reference_step(f: VectorField, t: float, x: np.ndarray, u: np.ndarray, dt: float,
                   params: Any, *, rtol: float = 1e-10, atol: float = 1e-12) -> np.ndarray:
    """Advance one unbatched state by ``dt`` with ``solve_ivp`` (DOP853), holding ``u``.

    The high-accuracy reference for :func:`rk4_step`.
    """
    solution = solve_ivp(lambda time, state: f(time, state, u, params), (t, t + dt),
                         np.asarray(x, dtype=float), method='DOP853', rtol=rtol, atol=atol)
    if not solution.success:
        raise RuntimeError(f'solve_ivp failed: {solution.message}')
    return solution.y[:, -1]


def simulate_reference(f: VectorField, x0: np.ndarray, u_of_t: Callable[[float], np.ndarray],
                       t_span: tuple[float, float], params: Any, *, t_eval: np.ndarray,
                       rtol: float = 1e-10, atol: float = 1e-12) -> np.ndarray:
    """Integrate ``dx/dt = f(t, x, u(t), params)`` with ``solve_ivp`` (DOP853).

    Returns
    -------
    (len(t_eval), n) array of states.
    """
    solution = solve_ivp(lambda time, state: f(time, state, u_of_t(time), params), t_span,
                         np.asarray(x0, dtype=float), method='DOP853', t_eval=t_eval,
                         rtol=rtol, atol=atol)
    if not solution.success:
        raise RuntimeError(f'solve_ivp failed: {solution.message}')
    return solution.y.T
