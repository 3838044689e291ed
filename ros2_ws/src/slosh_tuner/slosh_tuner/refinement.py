"""Nonlinear refinement: the project's step beyond the paper's linear design.

The paper minimizes the settling time of eta on the linear model (5). Its optimum sits on
constraint (8)'s boundary and spills on the nonlinear plant, where the arm's motion excites
the liquid (docs/CONVENTIONS.md), so the verified linear winner is a cautious, slower point.
The refinement runs the same box search (:func:`slosh_tuner.search.random_search`) once
more, started in a small box around that winner, with the objective measured where it matters:

- feasible: constraints (a)-(e) on the linear model, and (8), (9) and the torque limits on the
  nonlinear forward and backward tilts (screening horizons, shorter than the verification's);
- objective: the settling time of eta on the nonlinear forward tilt.

Its best point then passes the full verification (:mod:`slosh_tuner.verification`) before it
replaces the winner; otherwise the winner stands. Its budget is a number of candidates, so a
seeded request stays reproducible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slosh_model.parameters import ModelConfig
from slosh_tuner.evaluation import DesignProblem, evaluate_linear
from slosh_tuner.search import SearchResult, SearchSettings, random_search
from slosh_tuner.verification import ScenarioReport, VerificationSettings, verify_nonlinear


@dataclass(frozen=True)
class RefinementSettings:
    """Budget and screening horizons of the refinement."""

    evaluations: int = 64
    """Nonlinear candidates (each one forward and one backward tilt)."""
    batch_size: int = 16
    initial_half_width: float = 0.6
    """Half-width of the start box around the winner, as a fraction of |f| (at least 0.05)."""
    screening: VerificationSettings = VerificationSettings(forward_horizon=6.0,
                                                           backward_horizon=6.0)


@dataclass(frozen=True)
class Refinement:
    """A refined point that passed the full verification, with its reports."""

    f: np.ndarray
    forward: ScenarioReport
    backward: ScenarioReport
    search: SearchResult


def refine(problem: DesignProblem, config: ModelConfig, start: np.ndarray,
           rng: np.random.Generator, settings: RefinementSettings,
           verification: VerificationSettings) -> Refinement | None:
    """Search around ``start`` (3,) for gains that settle faster on the nonlinear plant.

    Returns None if no candidate beats nothing feasible or if the best fails verification.
    """
    def evaluate(points: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
        feasible = evaluate_linear(problem, points).feasible.copy()
        settling = np.full(len(points), np.inf)
        candidates = np.flatnonzero(feasible)
        if len(candidates):
            forward, backward = verify_nonlinear(config, points[candidates], settings.screening)
            feasible[candidates] = forward.accepted & backward.accepted
            settling[candidates] = forward.settling_time
        return feasible, np.where(feasible, settling, np.inf)

    start = np.asarray(start, dtype=float)
    half = np.maximum(settings.initial_half_width * np.abs(start), 0.05)
    search = random_search(evaluate, start - half, start + half, rng, SearchSettings(
        max_evaluations=settings.evaluations, time_budget=np.inf,
        batch_size=settings.batch_size))
    if search.best_f is None:
        return None
    forward, backward = verify_nonlinear(config, search.best_f[None], verification)
    if not (forward.accepted[0] and backward.accepted[0]):
        return None
    return Refinement(search.best_f, forward, backward, search)
