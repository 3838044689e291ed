"""The metaheuristic of Section III: the project's reading of reference [8].

Reference [8]'s algorithm is not public. The paper describes it as "repeated random search
within a hyperrectangle in the controller parameters space" whose "search area changes
adaptively". The project implements that description as follows (docs/CONVENTIONS.md):

1. The box starts as the paper's: ``f1 in [-1, 1]``, ``f2 in [-k1/k2, k1/k2]``,
   ``f3 in [-1, 1]`` (or the request's bounds); centre ``c``, half-widths ``h``.
2. Each iteration draws ``batch_size`` points uniformly in ``[c - h, c + h]`` (a seeded
   ``numpy.random.Generator``) and evaluates them all at once on the linear closed loop
   (:func:`slosh_tuner.evaluation.evaluate_linear`): constraints (a)-(e), objective the
   settling time of eta.
3. If a feasible point beats the best so far it becomes the best. On every axis where it lies
   in the outer part of the box (``|f - c| > boundary_fraction * h``) the box grows by
   ``grow`` on that axis: the optimum may lie outside. The box then re-centres on the best.
4. If no better point was found the box shrinks by ``shrink`` on every axis around the best.
   While no feasible point has been found at all, the box grows instead (by ``grow``, at most
   to ``max_growth`` times its initial size) so it can move out of a box that holds none.
5. It stops at ``max_evaluations``, at ``time_budget`` seconds, or on convergence: every
   half-width below ``tolerance`` times its initial value.

Every feasible point goes to an archive; :func:`random_search` returns the best feasible
gains, the archive (for the nonlinear verification of :mod:`slosh_tuner.design`) and the
convergence history. The same seed, bounds and problem give the same answer, as long as the
evaluation budget or convergence stops the search (a time-budget stop depends on the
machine; the result says which stop happened).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from slosh_tuner.evaluation import DesignProblem, evaluate_linear


@dataclass(frozen=True)
class SearchSettings:
    """Knobs of the box search (defaults are the project's)."""

    max_evaluations: int = 2000
    time_budget: float = 5.0
    """s of wall time for the linear search."""
    batch_size: int = 50
    shrink: float = 0.7
    grow: float = 1.5
    boundary_fraction: float = 0.8
    tolerance: float = 1e-3
    max_growth: float = 64.0
    archive_size: int = 100_000
    """Feasible points kept (best first)."""
    slowest_of_interest: float = np.inf
    """s: constraint (e) is evaluated only for candidates at least this fast (the design uses
    the paper's linear settling time: slower gains are of no use), see
    :func:`slosh_tuner.evaluation.evaluate_linear`."""
    record_candidates: bool = False
    """Keep every candidate with its verdict (:attr:`SearchResult.candidates_f`), for plots."""


@dataclass
class HistoryEntry:
    """One iteration of the search."""

    evaluations: int
    feasible_evaluations: int
    best_settling_time: float
    best_f: tuple[float, float, float]
    box_lower: tuple[float, float, float]
    box_upper: tuple[float, float, float]
    elapsed: float


@dataclass
class SearchResult:
    """What :func:`random_search` found."""

    best_f: np.ndarray | None
    best_settling_time: float
    evaluations: int
    feasible_evaluations: int
    archive_f: np.ndarray
    """(M, 3) feasible points, best settling time first."""
    archive_settling_time: np.ndarray
    history: list[HistoryEntry] = field(default_factory=list)
    stop_reason: str = ''
    elapsed: float = 0.0
    candidates_f: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    """(N, 3) every candidate in evaluation order, with ``record_candidates`` (else empty)."""
    candidates_feasible: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=bool))
    candidates_settling_time: np.ndarray = field(default_factory=lambda: np.empty(0))


Evaluator = Callable[[np.ndarray, float], tuple[np.ndarray, np.ndarray]]
"""``evaluate(points (N, 3), threshold) -> (feasible (N,), settling_time (N,))``."""


def linear_evaluator(problem: DesignProblem) -> Evaluator:
    """Evaluate candidates on the linear closed loop: constraints (a)-(e), settling of eta.

    ``threshold`` (s) skips constraint (e) for candidates slower than it (they cannot win).
    """
    def evaluate(points: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
        result = evaluate_linear(problem, points, torque_threshold=threshold)
        return result.feasible, result.settling_time
    return evaluate


def random_search(problem: DesignProblem | Evaluator, lower: np.ndarray, upper: np.ndarray,
                  rng: np.random.Generator, settings: SearchSettings = SearchSettings(), *,
                  progress: Callable[[HistoryEntry], None] | None = None,
                  should_stop: Callable[[], bool] | None = None) -> SearchResult:
    """Run the box search of the module docstring from the box ``[lower, upper]``.

    Parameters
    ----------
    problem : DesignProblem (the linear closed loop and its constraints), or any
        :data:`Evaluator` (the design's nonlinear refinement uses one).
    lower, upper : (3,) arrays — the initial box in (f1, f2, f3), ``lower < upper`` (an
        :data:`Evaluator` may search more coordinates: the gains come first).
    rng : numpy Generator — the only source of randomness.
    settings : SearchSettings.
    progress : called with each iteration's :class:`HistoryEntry`.
    should_stop : polled once per iteration; True stops the search (e.g. a shutdown).
    """
    start = time.perf_counter()
    evaluate = linear_evaluator(problem) if isinstance(problem, DesignProblem) else problem
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    centre = (lower + upper) / 2.0
    half = (upper - lower) / 2.0
    initial_half = half.copy()
    best_f: np.ndarray | None = None
    best_time = np.inf
    evaluations = feasible_count = 0
    archive_f = np.empty((0, len(centre)))
    archive_t = np.empty(0)
    history: list[HistoryEntry] = []
    recorded: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    stop_reason = ''
    while True:
        if evaluations >= settings.max_evaluations:
            stop_reason = 'evaluation budget'
            break
        if time.perf_counter() - start >= settings.time_budget:
            stop_reason = 'time budget'
            break
        if np.all(half < settings.tolerance * initial_half):
            stop_reason = 'converged'
            break
        if should_stop is not None and should_stop():
            stop_reason = 'stopped'
            break
        count = min(settings.batch_size, settings.max_evaluations - evaluations)
        points = centre + half * rng.uniform(-1.0, 1.0, size=(count, len(centre)))
        threshold = min(settings.slowest_of_interest,
                        archive_t[-1] if len(archive_t) >= settings.archive_size else np.inf)
        feasible, settling = evaluate(points, threshold)
        evaluations += count
        feasible_count += int(feasible.sum())
        if settings.record_candidates:
            recorded.append((points, feasible, settling))
        if np.any(feasible):
            archive_f = np.concatenate([archive_f, points[feasible]])
            archive_t = np.concatenate([archive_t, settling[feasible]])
            order = np.argsort(archive_t, kind='stable')[:settings.archive_size]
            archive_f, archive_t = archive_f[order], archive_t[order]
        times = np.where(feasible, settling, np.inf)
        index = int(np.argmin(times))
        if times[index] < best_time:
            candidate = points[index]
            outer = np.abs(candidate - centre) > settings.boundary_fraction * half
            half = np.where(outer, half * settings.grow, half)
            best_f, best_time = candidate.copy(), float(times[index])
            centre = candidate.copy()
        elif best_f is None:
            half = np.minimum(half * settings.grow, settings.max_growth * initial_half)
        else:
            half = half * settings.shrink
        entry = HistoryEntry(
            evaluations=evaluations, feasible_evaluations=feasible_count,
            best_settling_time=best_time,
            best_f=tuple(float(v) for v in (best_f if best_f is not None
                                            else np.full(len(centre), np.nan))),
            box_lower=tuple(float(v) for v in centre - half),
            box_upper=tuple(float(v) for v in centre + half),
            elapsed=time.perf_counter() - start)
        history.append(entry)
        if progress is not None:
            progress(entry)
    candidates = ({'candidates_f': np.concatenate([r[0] for r in recorded]),
                   'candidates_feasible': np.concatenate([r[1] for r in recorded]),
                   'candidates_settling_time': np.concatenate([r[2] for r in recorded])}
                  if recorded else {})
    return SearchResult(best_f=best_f, best_settling_time=best_time, evaluations=evaluations,
                        feasible_evaluations=feasible_count, archive_f=archive_f,
                        archive_settling_time=archive_t, history=history,
                        stop_reason=stop_reason, elapsed=time.perf_counter() - start,
                        **candidates)
