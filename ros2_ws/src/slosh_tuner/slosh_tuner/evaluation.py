"""Section III's constraints (a)-(e) and objective on the linear closed loop, batched.

For candidate gains ``f = (f1, f2, f3)`` (paper's names: ``p = f1``, ``d = f2``, ``i = f3``)
the augmented closed loop of eqs. (4)-(6) is sampled exactly
(:mod:`slosh_tuner.linear_simulation`) from Section III's initial values with the tank
commanded to the operating point ``q_t0`` (docs/CONVENTIONS.md), and checked against

- (a) stability: every closed-loop pole has ``Re < 0``;
- (b) ``|Im(pole)| < i_m``;
- (c) ``|eta(t)| <= eta_c`` over the horizon, ``eta = q_p - q_t``, constraint (8);
- (d) ``|q_t(t)| <= eta_c``, constraint (9);
- (e) ``|u_i(t)| <= u_p,i`` with u of eq. (3) along the paper's arm trajectories, the arm
  exactly on them: ``q_bar = (q_d1, q_d2, q_t)``, ``v = (ddq_d1, ddq_d2,
  -k1 dq_t - k2 q_t + k2 w3)`` and ``w3 = f1 e_t + f2 de_t + f3 z``.

The objective is the settling time of eta: the last time ``|eta(t) - eta(inf)| > 0.02 eta_c``
with ``eta(inf) = -q_t0``, infinite if that never ends within the horizon. Between the last
sample outside the band and the next one the exit is interpolated linearly, which reads the
continuous-time definition more exactly than the grid and gives the search a smooth
objective (the nonlinear reports use ``simulate_tilt``'s grid value).

Unstable candidates, and candidates that fail (b), are not simulated: their figures are inf.
All of this is vectorized over the candidates of one call.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from slosh_controller.closed_loop.linear import LINEAR_MODELS, LinearClosedLoop, linearize
from slosh_controller.law import LawSettings, PidGains, law_on_the_arm_path
from slosh_model.constraints import SETTLING_BAND_FRACTION, ConstraintMargins
from slosh_model.parameters import ModelConfig
from slosh_model.trajectories import tuning_trajectory
from slosh_tuner.linear_simulation import simulate_linear, tuning_initial_state

DEFAULT_HORIZON = 20.0
"""s, of the linear tuning run: the paper's gains settle at ~11.7 s."""

DEFAULT_DT = 1e-2
"""s, grid of the exact linear simulation: ~42 samples per period of a 15 rad/s mode, so a
sampled peak of an oscillation of amplitude A is low by at most A (1 - cos(w dt / 2)) <= 3e-3 A.
"""

CONSTRAINT_NAMES = ('stability', 'max_imag', 'eta', 'tank_angle', 'torque', 'slow_oscillation')
"""Names of (a)-(e), and of the ``strict`` rule, as they appear in ``violations``."""


@dataclass(frozen=True)
class DesignProblem:
    """Everything a linear evaluation needs; build it with :func:`make_problem`."""

    config: ModelConfig
    closed_loop: LinearClosedLoop
    critical_angle: float
    max_imag: float
    torque_limits: np.ndarray
    horizon: float = DEFAULT_HORIZON
    dt: float = DEFAULT_DT
    strict: bool = False
    """Also reject gains whose slowest tank/liquid/integral mode oscillates."""
    initial_state: np.ndarray = field(default=None, repr=False)
    t: np.ndarray = field(default=None, repr=False)
    arm: object = field(default=None, repr=False)


def make_problem(config: ModelConfig, *, model: str = 'locked',
                 operating_point: float | None = None, max_imag: float | None = None,
                 torque_limits: np.ndarray | None = None, horizon: float = DEFAULT_HORIZON,
                 dt: float = DEFAULT_DT, strict: bool = False) -> DesignProblem:
    """Linearize at ``operating_point`` (default ``-eta_c``) and fix the constraints.

    Raises
    ------
    ValueError
        For an unknown model or a non-finite or non-positive value, naming it.
    """
    if model not in LINEAR_MODELS:
        raise ValueError(f'linear_model must be one of {list(LINEAR_MODELS)}, got {model!r}')
    design = config.design
    max_imag = design.max_imag if max_imag is None else float(max_imag)
    limits = (design.torque_limit_array if torque_limits is None
              else np.asarray(torque_limits, dtype=float))
    if not (np.isfinite(max_imag) and max_imag > 0.0):
        raise ValueError(f'max_imag must be finite and > 0, got {max_imag}')
    if limits.shape != (3,) or not np.all(np.isfinite(limits) & (limits > 0.0)):
        raise ValueError(f'torque_limits must be 3 finite values > 0, got {limits.tolist()}')
    closed_loop = linearize(config, model=model, operating_point=operating_point,
                            arm_configuration=config.initial_values.tuning_arm_start)
    t = np.arange(int(round(horizon / dt)) + 1) * dt
    return DesignProblem(config=config, closed_loop=closed_loop,
                         critical_angle=design.critical_angle, max_imag=max_imag,
                         torque_limits=limits, horizon=horizon, dt=dt, strict=strict,
                         initial_state=tuning_initial_state(config), t=t,
                         arm=tuning_trajectory(config.initial_values)(t))


@dataclass(frozen=True)
class LinearEvaluation(ConstraintMargins):
    """Constraint figures and objective of a batch of candidates, shape (N,) unless noted."""

    f: np.ndarray
    """(N, 3): f1, f2, f3."""
    slowest_real_part: np.ndarray
    """max Re of the closed-loop poles, 1/s."""
    max_abs_imag: np.ndarray
    """max |Im| of the closed-loop poles, 1/s."""
    slow_mode_oscillates: np.ndarray
    """The slowest pole of the tank/liquid/integral subsystem is complex (for ``strict``)."""
    max_abs_eta: np.ndarray
    max_abs_tank_angle: np.ndarray
    max_abs_generalized_force: np.ndarray
    """(N, 3) N m."""
    settling_time: np.ndarray
    """s; inf if unsettled within the horizon or not simulated."""
    critical_angle: float
    max_imag: float
    torque_limits: np.ndarray
    strict: bool = False

    @property
    def torque_checked(self) -> np.ndarray:
        """Constraint (e) was evaluated (see :func:`evaluate_linear`)."""
        return np.all(np.isfinite(self.max_abs_generalized_force), axis=-1)

    @property
    def held(self) -> np.ndarray:
        """(N, 6) bool: (a)-(e) and the strict rule, in the order of :data:`CONSTRAINT_NAMES`.

        The strict rule holds trivially unless ``strict``.
        """
        return np.stack([self.slowest_real_part < 0.0, self.max_abs_imag < self.max_imag,
                         self.eta_margin >= 0.0, self.tank_margin >= 0.0,
                         self.torque_checked & np.all(self.torque_margin >= 0.0, axis=-1),
                         ~(self.strict & self.slow_mode_oscillates)], axis=-1)

    @property
    def feasible(self) -> np.ndarray:
        """(a)-(e) all hold."""
        return np.all(self.held, axis=-1)

    def violations(self, index: int) -> list[str]:
        """Names of the constraints candidate ``index`` violates."""
        return [name for name, ok in zip(CONSTRAINT_NAMES, self.held[index]) if not ok]


def slow_mode_oscillates(poles: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """Tell where the pole with the largest real part of (..., n) is complex."""
    slowest = np.take_along_axis(poles, np.argmax(poles.real, axis=-1)[..., None], -1)[..., 0]
    return np.abs(slowest.imag) > tolerance * np.maximum(np.abs(slowest), 1.0)


def interpolated_settling_time(t: np.ndarray, deviation: np.ndarray, band: float
                               ) -> np.ndarray:
    """Last exit of ``|deviation|`` from ``band``, linearly interpolated, (...).

    ``t[0]`` if never outside, inf if outside at the last sample.
    """
    excess = np.abs(deviation) - band
    outside = excess > 0.0
    n = outside.shape[-1]
    last = n - 1 - np.argmax(outside[..., ::-1], axis=-1)
    nxt = np.minimum(last + 1, n - 1)
    e0 = np.take_along_axis(excess, last[..., None], -1)[..., 0]
    e1 = np.take_along_axis(excess, nxt[..., None], -1)[..., 0]
    dt = t[1] - t[0]
    with np.errstate(divide='ignore', invalid='ignore'):
        fraction = np.where(e0 > e1, e0 / (e0 - e1), 0.0)
    crossing = t[last] + np.clip(fraction, 0.0, 1.0) * dt
    result = np.where(outside.any(axis=-1), crossing, t[0])
    return np.where(outside[..., -1], np.inf, result)


def evaluate_linear(problem: DesignProblem, f: np.ndarray, *,
                    torque_threshold: float = np.inf) -> LinearEvaluation:
    """Evaluate (a)-(e) and the settling time for candidates ``f`` of shape (N, 3).

    Constraint (e) needs eq. (3) at every sample of every candidate, the costliest part, so
    it is evaluated only for candidates that pass (a)-(d) with a settling time
    ``<= torque_threshold`` (default: all of them); the others report NaN torques and are
    not feasible (:attr:`LinearEvaluation.torque_checked`).
    """
    f = np.atleast_2d(np.asarray(f, dtype=float))
    count = len(f)
    closed_loop = problem.closed_loop
    gains = PidGains.from_paper(f[:, 0], f[:, 1], f[:, 2])
    poles = closed_loop.poles(gains)
    slowest = poles.real.max(axis=-1)
    imag = np.abs(poles.imag).max(axis=-1)
    oscillates = slow_mode_oscillates(closed_loop.tank_liquid_poles(gains)
                                      if closed_loop.model == 'locked' else poles)
    max_eta = np.full(count, np.inf)
    max_tank = np.full(count, np.inf)
    max_force = np.full((count, 3), np.nan)
    settle = np.full(count, np.inf)
    simulate = (slowest < 0.0) & (imag < problem.max_imag)
    if problem.strict:
        simulate &= ~oscillates
    if np.any(simulate):
        chosen = f[simulate]
        run = simulate_linear(closed_loop, PidGains.from_paper(*chosen.T),
                              problem.initial_state, horizon=problem.horizon, dt=problem.dt)
        q_t0 = closed_loop.operating_point
        q_t = q_t0 + run.state(2)
        eta = run.state(3) - q_t
        max_eta[simulate] = np.abs(eta).max(axis=-1)
        max_tank[simulate] = np.abs(q_t).max(axis=-1)
        settle[simulate] = interpolated_settling_time(
            run.t, eta + q_t0, SETTLING_BAND_FRACTION * problem.critical_angle)
        # (e) only where it can matter: (a)-(d) hold and the candidate is not slower than
        # ``torque_threshold`` (the search's incumbent); elsewhere it stays NaN, unchecked.
        need = ((max_eta[simulate] <= problem.critical_angle)
                & (max_tank[simulate] <= problem.critical_angle)
                & (settle[simulate] <= torque_threshold))
        if np.any(need):
            rows = np.flatnonzero(simulate)[need]
            max_force[rows] = _max_abs_force(problem, chosen[need], run, need)
    return LinearEvaluation(
        f=f, slowest_real_part=slowest, max_abs_imag=imag, slow_mode_oscillates=oscillates,
        max_abs_eta=max_eta, max_abs_tank_angle=max_tank, max_abs_generalized_force=max_force,
        settling_time=settle, critical_angle=problem.critical_angle,
        max_imag=problem.max_imag, torque_limits=problem.torque_limits, strict=problem.strict)


def _max_abs_force(problem: DesignProblem, f: np.ndarray, run, rows: np.ndarray
                   ) -> np.ndarray:
    """max_t |u_i(t)| of the controller's law, eqs. (3)-(4), on the paper's arm paths, (N, 3).

    The tank command is q_t0; the linear state holds q_t - q_t0, dq_t and z = int e_t.
    """
    closed_loop = problem.closed_loop
    gains = PidGains.from_paper(f[:, 0, None], f[:, 1, None], f[:, 2, None])
    settings = LawSettings(gains=gains, k1=closed_loop.k1, k2=closed_loop.k2,
                           torque_limits=tuple(problem.torque_limits))
    output = law_on_the_arm_path(
        problem.arm, closed_loop.operating_point + run.state(2)[rows], run.state(6)[rows],
        closed_loop.operating_point, gains, gains.i * run.state(8)[rows], settings,
        problem.config.system)
    return np.abs(output.demanded_force).max(axis=-2)
