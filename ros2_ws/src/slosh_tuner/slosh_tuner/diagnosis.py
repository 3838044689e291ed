"""Why a tuning request found no gains: the constraint that bound it, with its numbers.

The constraints are taken in the order of their lists, each over the candidates that met the
ones before it (Section III's (a)-(e) and the strict rule on the linear model; (8), (9), the
torque limits and the detuned plant on the nonlinear tilts). The first that no remaining
candidate meets is the one that bound: its message gives the smallest figure among those
candidates against the bound, so the user sees which number to change. If every constraint
is met by some candidate, no single one bound: the search needed a larger budget or box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slosh_model.tank_reference import pendulum_mode
from slosh_tuner.evaluation import DesignProblem, evaluate_linear
from slosh_tuner.verification import ScenarioReport

DIAGNOSIS_SAMPLES = 256
"""Candidates the linear diagnosis draws: half in the initial box, half in the searched one."""

POLE_CHECKS = 2
"""(a) and (b), the first checks of :func:`linear_bound`: all that the ``"zvd"`` search asks
of the linear model (:mod:`slosh_tuner.shaped`)."""


@dataclass(frozen=True)
class Check:
    """One constraint over N candidates: which meet it, and the figure it bounds."""

    held: np.ndarray
    """(N,) bool."""
    figure: np.ndarray
    """(N,) the candidate's figure against the bound (the message shows the smallest)."""
    message: str
    """Formatted with ``figure`` (the smallest figure) and ``count`` (the candidates)."""


def binding_constraint(checks: list[Check]) -> str:
    """Return the message of the first check no remaining candidate meets, or ''."""
    remaining = np.ones(len(checks[0].held), dtype=bool)
    for check in checks:
        meeting = remaining & check.held
        if not np.any(meeting):
            return check.message.format(figure=float(np.min(check.figure[remaining])),
                                        count=int(remaining.sum()))
        remaining = meeting
    return ''


def linear_bound(problem: DesignProblem, initial: tuple[np.ndarray, np.ndarray],
                 searched: tuple[np.ndarray, np.ndarray], slowest_of_interest: float,
                 rng: np.random.Generator, *, poles_only: bool = False) -> str:
    """Diagnose the linear search: which of (a)-(e) excludes every candidate sampled.

    Parameters
    ----------
    problem : the request's linear closed loop and constraints.
    initial, searched : (lower, upper) of the initial box and of the search's last one.
    slowest_of_interest : s — the search keeps only candidates that settle this fast
        (:attr:`slosh_tuner.search.SearchSettings.slowest_of_interest`): the last check.
    rng : the source of the sample (the request's seed makes the diagnosis reproducible).
    poles_only : check (a) and (b) only (:data:`POLE_CHECKS`).

    Returns
    -------
    str — the binding constraint with its numbers, or '' if some sampled candidate is
    feasible.
    """
    half = DIAGNOSIS_SAMPLES // 2
    points = np.concatenate([rng.uniform(*initial, size=(half, 3)),
                             rng.uniform(*searched, size=(half, 3))])
    evaluation = evaluate_linear(problem, points)
    held = evaluation.held
    mode, _ = pendulum_mode(problem.config.system, 0.0)
    bound = problem.max_imag
    why = (f": the liquid's mode sqrt(g / l_p) = {mode:.4g} rad/s is above the bound; raise "
           'max_imag above it' if mode >= bound else
           f" (the liquid's mode sqrt(g / l_p) is {mode:.4g} rad/s); raise max_imag")
    torque = evaluation.max_abs_generalized_force
    checks = [
        Check(held[:, 0], evaluation.slowest_real_part,
              'constraint (a): none of the {count} candidates sampled in the searched box is '
              'stable (the least unstable has a pole at Re = {figure:.3g} 1/s); move or widen '
              'the box'),
        Check(held[:, 1], evaluation.max_abs_imag,
              "constraint (b): every stable candidate ({count}) has a pole with |Im| >= "
              f'{{figure:.4g}} rad/s, max_imag = {bound:.4g} rad/s{why}'),
        Check(held[:, 2], evaluation.max_abs_eta,
              'constraint (c), eq. (8): |eta| reaches {figure:.4g} rad or more on every '
              'candidate ({count}) that meets (a)-(b), eta_c = '
              f'{problem.critical_angle:.4g} rad'),
        Check(held[:, 3], evaluation.max_abs_tank_angle,
              'constraint (d), eq. (9): |q_t| reaches {figure:.4g} rad or more on every '
              'candidate ({count}) that meets (a)-(c), eta_c = '
              f'{problem.critical_angle:.4g} rad'),
        *(Check(evaluation.torque_margin[:, joint] >= 0.0, torque[:, joint],
                f'torque limit u{joint + 1}: the linear tuning run needs {{figure:.4g}} N m or '
                'more on every candidate ({count}) that meets (a)-(d), limit '
                f'{problem.torque_limits[joint]:.4g} N m')
          for joint in range(3)),
        Check(held[:, 5], np.zeros(len(points)),
              'strict: the slowest tank/liquid/integral mode oscillates on every candidate '
              '({count}) that meets (a)-(e)'),
        Check(evaluation.settling_time <= slowest_of_interest, evaluation.settling_time,
              'settling time: none of the {count} candidates that meet (a)-(e) settles '
              f"within the {slowest_of_interest:.4g} s the search keeps (the paper's gains'); "
              'the fastest takes {figure:.4g} s (inf: not within the '
              f'{problem.horizon:g} s horizon), the faster gains fail (a)-(e)'),
    ]
    return binding_constraint(checks[:POLE_CHECKS] if poles_only else checks)


def nonlinear_bound(forward: ScenarioReport, backward: ScenarioReport) -> str:
    """Diagnose the nonlinear verification: which check every verified candidate failed.

    ``forward`` and ``backward`` report the same N verified candidates. A figure is the worse
    of the two tilts.

    Returns
    -------
    str — the binding check with its numbers, or '' if no single check excludes them all.
    """
    def both(values: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        return np.maximum(*values)

    eta_c = forward.critical_angle
    limits = forward.torque_limits
    pair = (forward, backward)
    checks = [
        Check(np.all([r.eta_margin >= 0.0 for r in pair], axis=0),
              both(tuple(r.max_abs_eta for r in pair)),
              'constraint (8) on the nonlinear tilts: |eta| reaches {figure:.4g} rad or more '
              f'on every one of the {{count}} candidates verified, eta_c = {eta_c:.4g} rad'),
        Check(np.all([r.tank_margin >= 0.0 for r in pair], axis=0),
              both(tuple(r.max_abs_tank_angle for r in pair)),
              'constraint (9) on the nonlinear tilts: |q_t| reaches {figure:.4g} rad or more '
              f'on every candidate ({{count}}) that keeps (8), eta_c = {eta_c:.4g} rad'),
        *(Check(np.all([r.torque_margin[:, joint] >= 0.0 for r in pair], axis=0),
                both(tuple(r.max_abs_generalized_force[:, joint] for r in pair)),
                f'torque limit u{joint + 1}: the nonlinear verification needed {{figure:.4g}} '
                'N m or more on every candidate ({count}) that keeps (8) and (9), limit '
                f'{limits[joint]:.4g} N m')
          for joint in range(3)),
        Check(forward.robust & backward.robust,
              both(tuple(r.detuned_max_abs_eta for r in pair)),
              'the detuned plant: every candidate ({count}) that passes the nominal tilts '
              'fails (8), (9) or the torque limits on a detuned corner; there |eta| reaches '
              f'{{figure:.4g}} rad or more, eta_c = {eta_c:.4g} rad'),
    ]
    return binding_constraint(checks)
