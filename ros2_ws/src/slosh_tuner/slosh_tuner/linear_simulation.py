r"""Exact simulation of the augmented linear closed loop, batched over candidate gains.

The closed loop of eqs. (5)-(6) with the PID of eq. (4) is linear and time invariant in the
augmented state ``xi = [x (8), z, 1]`` (``z`` the integral of ``e_t``, the constant state
carrying the offsets, :meth:`slosh_controller.closed_loop.LinearClosedLoop.augmented`):

.. math::

    \dot\xi = M(f)\,\xi \quad\Rightarrow\quad
    \xi(t_{k+1}) = \Phi\,\xi(t_k), \qquad \Phi = e^{M(f)\,\Delta t}

so sampling on the fixed grid ``t_k = k dt`` is exact (no integration error): one matrix
exponential per candidate (stacked), then batched matrix products. To cut the Python loop,
the powers ``Phi^1 .. Phi^m`` of a block of ``m`` steps are formed once and each block is one
batched product.

:func:`batched_expm` is scaling and squaring with a degree-18 Taylor polynomial, vectorized
over the stack (``scipy.linalg.expm`` loops over a stack in Python and costs ~1.5 ms per
10x10 matrix here). With the scaled norm <= 1/2 the truncation error is below 1e-21, far under
rounding; the tests check it against ``scipy.linalg.expm``.

Only the states that the observed ones depend on are propagated (:func:`coupled_states`):
with the locked model the arm errors do not feed back, so 6 of the 10 states suffice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slosh_controller.closed_loop.linear import LinearClosedLoop
from slosh_controller.law import PidGains
from slosh_model.parameters import ModelConfig

STATE_SIZE = 10
"""Augmented state size: x (8), z, 1."""


@dataclass(frozen=True)
class LinearRun:
    """Sampled trajectories of a batch of augmented linear closed loops.

    Only the propagated states are stored: ``reduced[..., k, j]`` is ``xi_indices[j](t[k])``.
    """

    t: np.ndarray
    """(n,) s."""
    reduced: np.ndarray
    """(..., n, m): the propagated states."""
    indices: np.ndarray
    """(m,) their indices in ``[x (8), z, 1]``."""

    def state(self, index: int) -> np.ndarray:
        """Trajectory of augmented state ``index``, (..., n); NaN if it was not propagated."""
        where = np.flatnonzero(self.indices == index)
        if len(where) == 0:
            return np.full(self.reduced.shape[:-1], np.nan)
        return self.reduced[..., where[0]]

    @property
    def states(self) -> np.ndarray:
        """(..., n, 10): all augmented states, NaN where not propagated."""
        full = np.full(self.reduced.shape[:-1] + (STATE_SIZE,), np.nan)
        full[..., self.indices] = self.reduced
        return full


def tuning_initial_state(config: ModelConfig) -> np.ndarray:
    """Section III's initial augmented state (docs/CONVENTIONS.md), (10,).

    ``dq_t = eta_c / 2`` (so ``q_t = q_t0 + eta_c / 2``), ``q_p = eta_c / 12``,
    ``d(dq_t) = pi / 32``, ``dq_p = pi / 64``; ``e1 = e2 = 0`` and their rates 0; the
    integral ``z = 0``; the constant state 1.
    """
    eta_c = config.design.critical_angle
    values = config.initial_values
    xi = np.zeros(STATE_SIZE)
    xi[2] = values.tuning_tank_offset_fraction * eta_c
    xi[3] = values.tuning_liquid_angle_fraction * eta_c
    xi[6] = values.tuning_tank_rate
    xi[7] = values.tuning_liquid_rate
    xi[9] = 1.0
    return xi


OBSERVED_STATES = (2, 3, 6, 7, 8, 9)
"""dq_t, q_p, their rates, z and 1: everything the constraints and eq. (3) need."""

TAYLOR_DEGREE = 18


def batched_expm(matrices: np.ndarray) -> np.ndarray:
    """Matrix exponential of a stack (..., n, n), vectorized (scaling and squaring, Taylor)."""
    matrices = np.asarray(matrices, dtype=float)
    norm = np.max(np.sum(np.abs(matrices), axis=-2), initial=0.0)  # 1-norm, whole stack
    squarings = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    scaled = matrices / 2.0 ** squarings
    identity = np.broadcast_to(np.eye(matrices.shape[-1]), matrices.shape)
    result = identity + scaled / TAYLOR_DEGREE
    for order in range(TAYLOR_DEGREE - 1, 0, -1):  # Horner: I + A/1 (I + A/2 (I + ...))
        result = identity + (scaled @ result) / order
    for _ in range(squarings):
        result = result @ result
    return result


def coupled_states(matrix: np.ndarray, observed: tuple[int, ...] = OBSERVED_STATES
                   ) -> np.ndarray:
    """Find the states that ``observed`` depend on through ``matrix`` (..., n, n)."""
    pattern = np.any(np.asarray(matrix).reshape(-1, *matrix.shape[-2:]) != 0.0, axis=0)
    needed = set(observed)
    while True:
        grown = needed | {int(j) for i in needed for j in np.flatnonzero(pattern[i])}
        if grown == needed:
            return np.array(sorted(needed))
        needed = grown


def transition_matrices(closed_loop: LinearClosedLoop, gains: PidGains, dt: float
                        ) -> np.ndarray:
    """``Phi = expm(M dt)`` of the augmented closed loop for batched gains, (..., 10, 10)."""
    return batched_expm(closed_loop.augmented(gains) * dt)


def simulate_linear(closed_loop: LinearClosedLoop, gains: PidGains, initial_state: np.ndarray,
                    *, horizon: float, dt: float, block: int = 50) -> LinearRun:
    """Sample the augmented closed loop exactly on ``t_k = k dt``, ``k = 0 .. horizon / dt``.

    States that the observed ones (:data:`OBSERVED_STATES`) do not depend on are not
    propagated (the arm errors with the locked model): :meth:`LinearRun.state` gives NaN.

    Parameters
    ----------
    closed_loop : LinearClosedLoop — A, B of eqs. (5)-(6).
    gains : PidGains — scalars or arrays of one batch shape ``...``.
    initial_state : (10,) or (..., 10) array — ``xi(0)``.
    horizon : float, s.
    dt : float, s — grid step.
    block : int — steps per batched product (a speed knob; results do not depend on it).

    Returns
    -------
    LinearRun, ``n = round(horizon / dt) + 1`` samples.
    """
    if not (np.isfinite(dt) and dt > 0.0 and np.isfinite(horizon) and horizon > 0.0):
        raise ValueError(f'horizon and dt must be finite and > 0, got {horizon}, {dt}')
    steps = int(round(horizon / dt))
    matrix = closed_loop.augmented(gains)
    batch = matrix.shape[:-2]
    keep = coupled_states(matrix)
    size = len(keep)
    count_all = int(np.prod(batch, dtype=int))
    phi = batched_expm(matrix[..., keep[:, None], keep[None, :]].reshape(count_all, size, size)
                       * dt)
    block = max(1, min(block, steps))
    # powers[j] = Phi^(j+1), j = 0 .. block-1, laid out (block * size, size, N): the batch is
    # the contiguous axis, so each block is `size` vectorized multiply-adds.
    powers = np.empty((block, count_all, size, size))
    powers[0] = phi
    for j in range(1, block):
        powers[j] = powers[j - 1] @ phi
    stacked = np.ascontiguousarray(powers.transpose(0, 2, 3, 1)).reshape(
        block * size, size, count_all)
    reduced = np.empty((steps + 1, size, count_all))
    start = np.broadcast_to(np.asarray(initial_state, dtype=float), batch + (STATE_SIZE,))
    reduced[0] = start.reshape(count_all, STATE_SIZE)[:, keep].T
    k = 0
    while k < steps:
        count = min(block, steps - k)
        x = reduced[k]
        out = stacked[:count * size, 0] * x[0]
        for b in range(1, size):
            out += stacked[:count * size, b] * x[b]
        reduced[k + 1:k + 1 + count] = out.reshape(count, size, count_all)
        k += count
    reduced = reduced.transpose(2, 0, 1).reshape(batch + (steps + 1, size))
    return LinearRun(t=np.arange(steps + 1) * dt, reduced=reduced, indices=keep)
