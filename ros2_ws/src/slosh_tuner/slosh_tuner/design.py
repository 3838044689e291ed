"""The PID design of Section III, end to end: search, nonlinear verification, reports.

:func:`tune` is what the ``/slosh_tuner/tune_pid`` service runs (the node only translates
messages):

1. linearize at the operating point and fix constraints (a)-(e)
   (:mod:`slosh_tuner.evaluation`);
2. run the box search (:mod:`slosh_tuner.search`), seeded by the request;
3. verify on the nonlinear forward and backward tilts (:mod:`slosh_tuner.verification`):
   the search's feasible points are verified in rounds of ``pool_size`` candidates, one
   batched run per scenario and round, and the best by the linear objective among those that
   pass wins. The pool is a ladder over the archive's settling times (:func:`ladder`), from
   the fastest up to the paper's: the linear optimum typically sits on (8)'s boundary, where
   the nonlinear plant spills, so slower, better damped candidates must be in the pool too.
   A new best thus counts only if it passes the nonlinear runs;
4. refine the verified winner on the nonlinear plant (:mod:`slosh_tuner.refinement`, the
   project's step beyond the paper; ``skip_refinement`` turns it off): the winner is replaced
   only by gains that pass the full verification and settle faster on the forward tilt;
5. evaluate the paper's gains (1.8566, 2.4191, 0.5634) with the same checker.

When step 2 or 3 finds nothing, the message names the constraint that bound, with its numbers
(:mod:`slosh_tuner.diagnosis`).

That is the ``"step"`` tank reference, the paper's procedure. With ``"zvd"`` (the
model-designed reference) steps 2-4 are the joint search of :mod:`slosh_tuner.shaped`
instead: the gains and the reference's free parameters together, with the same nonlinear
constraints and detuned corners; step 5 stays the paper's gains with the step.

For the pour's end state (docs/OUTPOURING.md) the node tunes at a reduced volume (its
``config`` then has the liquid parameters and eta_c at that volume, the controller's
:func:`slosh_model.liquid.at_volume`) and the request's
``backward_start_angle`` starts the backward tilt at the pouring angle, past eta_c, where
(8) and (9) count from the stream's stop on (:mod:`slosh_tuner.verification`).

With ``strict`` the search also rejects gains whose slowest tank/liquid/integral mode
oscillates, and the nonlinear checks run even if ``skip_nonlinear_verification`` is set.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from slosh_controller.closed_loop.linear import LINEAR_MODELS
from slosh_model.description import load_config
from slosh_model.parameters import ModelConfig
from slosh_model.tank_reference import TANK_REFERENCES, ShapingParameters
from slosh_tuner.diagnosis import linear_bound, nonlinear_bound
from slosh_tuner.evaluation import LinearEvaluation, evaluate_linear, make_problem
from slosh_tuner.refinement import RefinementSettings, refine
from slosh_tuner.search import HistoryEntry, SearchResult, SearchSettings, random_search
from slosh_tuner.shaped import ShapedSettings, search_shaped, shaped_gain_box
from slosh_tuner.verification import (
    ScenarioReport,
    VerificationSettings,
    verify_nonlinear,
    with_backward_start,
    with_torque_limits,
)

DEFAULT_MAX_EVALUATIONS = 2000
"""Linear candidate evaluations of a default request."""

DEFAULT_TIME_BUDGET = 60.0
"""s of wall time of a default request (search and verification rounds)."""

POOL_SIZE = 16
"""Candidates verified per nonlinear round."""

MAX_ROUNDS = 4
"""Nonlinear verification rounds at most."""

MAX_REFINE_EVALUATIONS = 4096
"""Nonlinear refinement candidates a request may ask for (each costs two tilts)."""

DEFAULT_TANK_REFERENCE = 'step'
"""The tank reference of a request whose ``tank_reference`` is ''."""


@dataclass(frozen=True)
class TuneRequest:
    """A tuning request in Python terms (``None`` or 0 means the default)."""

    seed: int = 0
    max_evaluations: int = 0
    time_budget: float = 0.0
    lower_bounds: tuple[float, float, float] | None = None
    upper_bounds: tuple[float, float, float] | None = None
    operating_point: float | None = None
    max_imag: float | None = None
    torque_limits: tuple[float, float, float] | None = None
    linear_model: str = 'locked'
    skip_nonlinear_verification: bool = False
    strict: bool = False
    refine_evaluations: int = 0
    skip_refinement: bool = False
    return_candidates: bool = False
    """Keep every linear candidate in :attr:`TuneResult.search` (for plots)."""
    tank_reference: str = ''
    """'' = DEFAULT_TANK_REFERENCE, or one of TANK_REFERENCES."""
    backward_start_angle: float | None = None
    """rad: q_t at which the backward tilt starts (the pouring angle); None = -eta_c."""


def initial_box(config: ModelConfig) -> tuple[np.ndarray, np.ndarray]:
    """Return the paper's initial box: f1 in [-1, 1], f2 in [-k1/k2, k1/k2], f3 in [-1, 1]."""
    ratio = config.design.k1 / config.design.k2
    return np.array([-1.0, -ratio, -1.0]), np.array([1.0, ratio, 1.0])


def check_request(request: TuneRequest) -> str:
    """Return '' if ``request`` is valid, else the reason (naming the field)."""
    def finite(values) -> bool:
        return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)

    if not isinstance(request.seed, int) or request.seed < 0:
        return f'seed must be an integer >= 0, got {request.seed!r}'
    if request.max_evaluations < 0:
        return f'max_evaluations must be >= 0, got {request.max_evaluations}'
    if not 0 <= request.refine_evaluations <= MAX_REFINE_EVALUATIONS:
        return (f'refine_evaluations must lie in [0, {MAX_REFINE_EVALUATIONS}], '
                f'got {request.refine_evaluations}')
    if not finite([request.time_budget]) or request.time_budget < 0.0:
        return f'time_budget must be finite and >= 0 s, got {request.time_budget}'
    for name in ('lower_bounds', 'upper_bounds', 'torque_limits'):
        value = getattr(request, name)
        if value is None:
            continue
        if len(value) != 3:
            return f'{name} must have 3 elements (or none), got {len(value)}'
        if not finite(value):
            return f'{name} must be finite, got {list(value)}'
    if (request.lower_bounds is None) != (request.upper_bounds is None):
        return 'lower_bounds and upper_bounds must be given together (or both empty)'
    if request.lower_bounds is not None and not all(
            lo < up for lo, up in zip(request.lower_bounds, request.upper_bounds)):
        return (f'lower_bounds must be < upper_bounds element-wise, got '
                f'{list(request.lower_bounds)} and {list(request.upper_bounds)}')
    if request.torque_limits is not None and min(request.torque_limits) <= 0.0:
        return f'torque_limits must be > 0, got {list(request.torque_limits)}'
    for name in ('operating_point', 'max_imag', 'backward_start_angle'):
        value = getattr(request, name)
        if value is not None and not finite([value]):
            return f'{name} must be finite, got {value}'
    if request.max_imag is not None and request.max_imag <= 0.0:
        return f'max_imag must be > 0, got {request.max_imag}'
    for name in ('operating_point', 'backward_start_angle'):
        value = getattr(request, name)
        if value is not None and not -math.pi / 2 < value < 0.0:
            return f'{name} must lie in (-pi/2, 0) rad, got {value}'
    if request.tank_reference and request.tank_reference not in TANK_REFERENCES:
        return (f'tank_reference must be one of {list(TANK_REFERENCES)} (or empty), '
                f'got {request.tank_reference!r}')
    if request.linear_model not in LINEAR_MODELS:
        return (f'linear_model must be one of {list(LINEAR_MODELS)} (or empty), '
                f'got {request.linear_model!r}')
    return ''


@dataclass
class Report:
    """One closed-loop response against the constraints (mirrors ConstraintReport.msg)."""

    feasible: bool
    settling_time: float
    max_abs_eta: float
    max_abs_tank_angle: float
    max_abs_generalized_force: tuple[float, float, float]
    max_abs_imag: float
    slowest_real_part: float
    eta_margin: float
    tank_margin: float
    torque_margin: tuple[float, float, float]
    violations: list[str] = field(default_factory=list)

    @classmethod
    def from_linear(cls, evaluation: LinearEvaluation, index: int = 0) -> Report:
        """Report candidate ``index`` of a linear evaluation."""
        return cls(
            feasible=bool(evaluation.feasible[index]),
            settling_time=float(evaluation.settling_time[index]),
            max_abs_eta=float(evaluation.max_abs_eta[index]),
            max_abs_tank_angle=float(evaluation.max_abs_tank_angle[index]),
            max_abs_generalized_force=_triple(evaluation.max_abs_generalized_force[index]),
            max_abs_imag=float(evaluation.max_abs_imag[index]),
            slowest_real_part=float(evaluation.slowest_real_part[index]),
            eta_margin=float(evaluation.eta_margin[index]),
            tank_margin=float(evaluation.tank_margin[index]),
            torque_margin=_triple(evaluation.torque_margin[index]),
            violations=evaluation.violations(index))

    @classmethod
    def from_nonlinear(cls, report: ScenarioReport, index: int = 0) -> Report:
        """Report candidate ``index`` of a nonlinear scenario (no poles: NaN)."""
        return cls(
            feasible=bool(report.feasible[index]),
            settling_time=float(report.settling_time[index]),
            max_abs_eta=float(report.max_abs_eta[index]),
            max_abs_tank_angle=float(report.max_abs_tank_angle[index]),
            max_abs_generalized_force=_triple(report.max_abs_generalized_force[index]),
            max_abs_imag=math.nan, slowest_real_part=math.nan,
            eta_margin=float(report.eta_margin[index]),
            tank_margin=float(report.tank_margin[index]),
            torque_margin=_triple(report.torque_margin[index]),
            violations=report.violations(index))

    @classmethod
    def not_run(cls, reason: str = 'not_verified') -> Report:
        """Report a check that did not run: NaN figures, not feasible."""
        nan3 = (math.nan,) * 3
        return cls(False, math.nan, math.nan, math.nan, nan3, math.nan, math.nan, math.nan,
                   math.nan, nan3, [reason])


@dataclass
class TuneResult:
    """Everything :func:`tune` found; field names follow TunePID.srv."""

    success: bool
    message: str
    f: tuple[float, float, float] | None
    linear: Report
    nonlinear_forward: Report
    nonlinear_backward: Report
    paper_linear: Report
    paper_nonlinear_forward: Report
    paper_nonlinear_backward: Report
    evaluations: int
    feasible_evaluations: int
    elapsed: float
    history: list[HistoryEntry]
    stop_reason: str
    verified_candidates: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    search: SearchResult | None = None
    """The box search itself (every candidate with ``return_candidates``)."""
    tank_reference: str = 'step'
    """The reference the gains were tuned for."""
    shaping: tuple[ShapingParameters, ShapingParameters] | None = None
    """Its (forward, backward) free parameters; None with the step."""

    @property
    def gains(self) -> dict[str, float] | None:
        """``{p, i, d}`` of the result (p = f1, i = f3, d = f2), or None."""
        if self.f is None:
            return None
        return {'p': self.f[0], 'i': self.f[2], 'd': self.f[1]}


_PAPER_NONLINEAR: dict[tuple, tuple[ScenarioReport, ScenarioReport]] = {}
"""The paper's nonlinear reports per (config, settings): deterministic, so computed once per
process (they ride along in the first verification batch)."""


def ladder(settling_times: np.ndarray, size: int, slowest: float) -> np.ndarray:
    """Pick up to ``size`` points whose settling times spread over a ladder (sorted indices).

    The targets are ``T_k = T_0 + (slowest - T_0) (k / (size - 1))^2`` from the fastest
    ``T_0``: dense near the optimum, reaching ``slowest``. Each target takes the point with the
    nearest settling time not taken yet (``settling_times`` sorted ascending).
    """
    finite = np.flatnonzero(np.isfinite(settling_times))
    if len(finite) <= size:
        return finite
    fastest = settling_times[finite[0]]
    slowest = max(min(slowest, settling_times[finite[-1]]), fastest)
    targets = fastest + (slowest - fastest) * np.linspace(0.0, 1.0, size) ** 2
    free = np.ones(len(finite), dtype=bool)
    chosen = []
    for target in targets:
        gap = np.where(free, np.abs(settling_times[finite] - target), np.inf)
        pick = int(np.argmin(gap))
        free[pick] = False
        chosen.append(finite[pick])
    return np.array(sorted(chosen))


def tune(request: TuneRequest, config: ModelConfig | None = None, *,
         verification: VerificationSettings = VerificationSettings(),
         search_settings: SearchSettings | None = None, pool_size: int = POOL_SIZE,
         max_rounds: int = MAX_ROUNDS,
         progress: Callable[[HistoryEntry], None] | None = None,
         log: Callable[[str], None] | None = None,
         should_stop: Callable[[], bool] | None = None) -> TuneResult:
    """Design PID gains for ``request`` (see the module docstring).

    Raises
    ------
    ValueError
        If the request is invalid (:func:`check_request`'s reason).
    """
    reason = check_request(request)
    if reason:
        raise ValueError(reason)
    start = time.perf_counter()
    say = log or (lambda text: None)
    config = config or load_config()
    limits = (config.design.torque_limit_array if request.torque_limits is None
              else np.asarray(request.torque_limits, dtype=float))
    config = with_torque_limits(config, limits)
    verification = with_backward_start(verification, request.backward_start_angle)
    problem = make_problem(config, model=request.linear_model,
                           operating_point=request.operating_point, max_imag=request.max_imag,
                           torque_limits=limits, strict=request.strict)
    if request.lower_bounds is None:
        lower, upper = initial_box(config)
    else:
        lower = np.asarray(request.lower_bounds, dtype=float)
        upper = np.asarray(request.upper_bounds, dtype=float)
    budget = request.time_budget or DEFAULT_TIME_BUDGET
    paper = np.asarray(config.design.paper_gains, dtype=float)
    paper_linear = Report.from_linear(evaluate_linear(problem, paper[None]))
    settings = search_settings or SearchSettings(
        max_evaluations=request.max_evaluations or DEFAULT_MAX_EVALUATIONS,
        time_budget=budget, slowest_of_interest=max(paper_linear.settling_time, 1.0),
        record_candidates=request.return_candidates)

    if (request.tank_reference or DEFAULT_TANK_REFERENCE) != 'step':
        return _tune_shaped(request, problem, config, paper_linear, verification, start,
                            progress, should_stop)
    search = random_search(problem, lower, upper, np.random.default_rng(request.seed),
                           settings, progress=progress, should_stop=should_stop)
    timings = {'search': search.elapsed}
    say(f'search: {search.evaluations} evaluations, {search.feasible_evaluations} feasible, '
        f'best linear settling time {search.best_settling_time:.3f} s, stop: '
        f'{search.stop_reason} ({search.elapsed:.2f} s)')
    common = dict(evaluations=search.evaluations,
                  feasible_evaluations=search.feasible_evaluations, history=search.history,
                  stop_reason=search.stop_reason, timings=timings, search=search)
    if search.best_f is None:
        searched = ((np.asarray(search.history[-1].box_lower),
                     np.asarray(search.history[-1].box_upper)) if search.history
                    else (lower, upper))
        reason = linear_bound(problem, (lower, upper), searched, settings.slowest_of_interest,
                              np.random.default_rng(request.seed))
        return TuneResult(False, 'no feasible gains found on the linear model: '
                          + (reason or 'widen the box or raise the budget'),
                          None, Report.not_run('no_feasible_point'),
                          Report.not_run(), Report.not_run(), paper_linear, Report.not_run(),
                          Report.not_run(), elapsed=time.perf_counter() - start, **common)

    verify = request.strict or not request.skip_nonlinear_verification
    if not verify:
        best = search.best_f
        result = TuneResult(True, f'tuned on the {request.linear_model} linear model; '
                            'nonlinear verification skipped', tuple(float(v) for v in best),
                            Report.from_linear(evaluate_linear(problem, best[None])),
                            Report.not_run(), Report.not_run(), paper_linear,
                            Report.not_run(), Report.not_run(),
                            elapsed=time.perf_counter() - start, **common)
        return result

    key = (config, verification)
    paper_reports = _PAPER_NONLINEAR.get(key)
    remaining = np.ones(len(search.archive_f), dtype=bool)
    winner = None
    verified = 0
    verified_reports: list[tuple[ScenarioReport, ScenarioReport]] = []
    verify_time = 0.0
    for round_index in range(max_rounds):
        available = np.flatnonzero(remaining)
        if len(available) == 0:
            break
        chosen = available[ladder(search.archive_settling_time[available], pool_size,
                                  paper_linear.settling_time)]
        if len(chosen) == 0:
            break
        remaining[chosen] = False
        pool = search.archive_f[chosen]
        batch = pool if paper_reports is not None else np.concatenate([pool, paper[None]])
        began = time.perf_counter()
        forward, backward = verify_nonlinear(config, batch, verification)
        verify_time += time.perf_counter() - began
        if paper_reports is None:
            last = len(batch) - 1
            paper_reports = (forward.take(last), backward.take(last))
            _PAPER_NONLINEAR[key] = paper_reports
        verified += len(pool)
        passed = (forward.accepted & backward.accepted)[:len(pool)]
        candidates = np.arange(len(pool))
        verified_reports.append((forward.take(candidates), backward.take(candidates)))
        say(f'verification round {round_index + 1}: {int(passed.sum())} of {len(pool)} '
            f'candidates pass the nonlinear forward and backward tilts '
            f'({time.perf_counter() - began:.2f} s)')
        if np.any(passed):
            index = int(np.flatnonzero(passed)[0])  # pool is in archive order: fastest first
            winner = (pool[index], forward.take(index), backward.take(index))
            break
        if time.perf_counter() - start >= budget or (should_stop and should_stop()):
            break
    timings['verification'] = verify_time
    paper_forward = Report.from_nonlinear(paper_reports[0])
    paper_backward = Report.from_nonlinear(paper_reports[1])
    common['timings'] = timings
    if winner is None:
        best = search.best_f
        reason = (nonlinear_bound(*(ScenarioReport.concatenate(reports)
                                    for reports in zip(*verified_reports)))
                  if verified_reports else '')
        return TuneResult(False, f'none of {verified} linearly feasible candidates passed the '
                          'nonlinear verification: '
                          + (reason or 'raise the budget or relax the constraints'),
                          None, Report.from_linear(evaluate_linear(problem, best[None])),
                          Report.not_run('no_verified_candidate'),
                          Report.not_run('no_verified_candidate'), paper_linear,
                          paper_forward, paper_backward, elapsed=time.perf_counter() - start,
                          verified_candidates=verified, **common)
    best, forward, backward = winner
    refined = ''
    if not request.skip_refinement and not (should_stop and should_stop()):
        began = time.perf_counter()
        refinement = refine(problem, config, best, np.random.default_rng(request.seed),
                            RefinementSettings(evaluations=request.refine_evaluations
                                               or RefinementSettings.evaluations,
                                               screening=with_backward_start(
                                                   RefinementSettings.screening,
                                                   request.backward_start_angle)),
                            verification)
        timings['refinement'] = time.perf_counter() - began
        if (refinement is not None
                and refinement.forward.settling_time[0] < forward.settling_time[0]):
            refined = (f'; refined on the nonlinear plant from '
                       f'{forward.settling_time[0]:.3f} s')
            best, forward, backward = refinement.f, refinement.forward, refinement.backward
        say(f'refinement: {timings["refinement"]:.2f} s{refined or ", winner kept"}')
    linear = Report.from_linear(evaluate_linear(problem, best[None]))
    message = (f'tuned on the {request.linear_model} linear model and verified on the '
               f'nonlinear forward and backward tilts: settling time {linear.settling_time:.3f} '
               f's linear, {forward.settling_time[0]:.3f} s nonlinear forward{refined} (paper: '
               f'{paper_linear.settling_time:.3f} s, {paper_forward.settling_time:.3f} s)')
    return TuneResult(True, message, tuple(float(v) for v in best), linear,
                      Report.from_nonlinear(forward), Report.from_nonlinear(backward),
                      paper_linear, paper_forward, paper_backward,
                      elapsed=time.perf_counter() - start, verified_candidates=verified,
                      **common)


def _tune_shaped(request: TuneRequest, problem, config: ModelConfig,
                 paper_linear: Report, verification: VerificationSettings, start: float,
                 progress: Callable[[HistoryEntry], None] | None,
                 should_stop: Callable[[], bool] | None) -> TuneResult:
    """Answer a ``"zvd"`` request: the joint search of :mod:`slosh_tuner.shaped`, then reports."""
    settings = ShapedSettings(evaluations=request.max_evaluations
                              or ShapedSettings.evaluations,
                              screening=with_backward_start(ShapedSettings.screening,
                                                            request.backward_start_angle))
    began = time.perf_counter()
    screened: list[tuple[ScenarioReport, ScenarioReport]] = []
    design = search_shaped(problem, config, np.random.default_rng(request.seed), settings,
                           verification, progress=progress, should_stop=should_stop,
                           screened=screened)
    timings = {'shaped_search': time.perf_counter() - began}
    paper = np.asarray(config.design.paper_gains, dtype=float)
    key = (config, verification)
    if key not in _PAPER_NONLINEAR:
        forward, backward = verify_nonlinear(config, paper[None], verification)
        _PAPER_NONLINEAR[key] = (forward, backward)
    paper_forward, paper_backward = (Report.from_nonlinear(r) for r in _PAPER_NONLINEAR[key])
    if design is None:
        box = shaped_gain_box(settings)
        reason = (linear_bound(problem, box, box, math.inf,
                               np.random.default_rng(request.seed), poles_only=True)
                  or (nonlinear_bound(*(ScenarioReport.concatenate(reports)
                                        for reports in zip(*screened))) if screened else ''))
        return TuneResult(False, 'no gains and zvd shaping passed the nonlinear forward and '
                          'backward tilts: ' + (reason or 'raise max_evaluations or relax the '
                                                'constraints'),
                          None, Report.not_run('no_feasible_point'), Report.not_run(),
                          Report.not_run(), paper_linear, paper_forward, paper_backward,
                          0, 0, time.perf_counter() - start, [], 'no feasible point',
                          timings=timings, tank_reference='zvd')
    forward_shape, backward_shape = design.shaping
    message = (f'tuned with the zvd tank reference on the nonlinear forward and backward '
               f'tilts (nominal and detuned): settling time {design.forward.settling_time[0]:.3f} '
               f's forward, {design.backward.settling_time[0]:.3f} s backward (paper, step: '
               f'{paper_forward.settling_time:.3f} s, {paper_backward.settling_time:.3f} s); '
               f'forward (delay, duration, offset) = ({forward_shape.delay:.3f} s, '
               f'{forward_shape.duration:.3f} s, {forward_shape.offset * 1e3:.2f} mrad), '
               f'backward ({backward_shape.delay:.3f} s, {backward_shape.duration:.3f} s, '
               f'{backward_shape.offset * 1e3:.2f} mrad)')
    return TuneResult(True, message, tuple(float(v) for v in design.f),
                      Report.from_linear(evaluate_linear(problem, design.f[None])),
                      Report.from_nonlinear(design.forward),
                      Report.from_nonlinear(design.backward),
                      paper_linear, paper_forward, paper_backward, design.evaluations,
                      design.feasible_evaluations, time.perf_counter() - start, [],
                      'evaluation budget', verified_candidates=design.evaluations,
                      timings=timings, tank_reference='zvd', shaping=design.shaping)


def _triple(values) -> tuple[float, float, float]:
    return tuple(float(v) for v in np.asarray(values, dtype=float).reshape(3))
