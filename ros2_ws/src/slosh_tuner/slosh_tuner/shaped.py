"""The gains tuned together with the model-designed tank reference (TunePID ``"zvd"``, issue 14).

The paper's procedure (``"step"``, :mod:`slosh_tuner.design`) tunes the gains for a step
command. With the ZVD-shaped reference of :mod:`slosh_model.tank_reference` the command is
designed from the model and the gains themselves (the feed-forward passes through the PID),
so the gains and the reference's free parameters are searched together, on the nonlinear
plant, by the same box search (:func:`slosh_tuner.search.random_search`) in the nine
coordinates ``x = (f1, f2, f3, forward delay, duration, offset, backward delay, duration,
offset)``:

- feasible: the gains' linearized closed loop at the operating point is stable with
  ``|Im| < i_m`` (constraints (a), (b)); on the nonlinear forward and backward tilts, each
  with the reference designed for the candidate's gains from the scenario's start, (8), (9)
  and the torque limits hold on the nominal plant and on the detuned corners
  (:class:`~slosh_tuner.verification.VerificationSettings`); the shaping stays in its box
  (:data:`SHAPING_LOWER` .. :data:`SHAPING_UPPER`: the offset inside the settling band, both
  offsets scaled with eta_c, :func:`offset_scale`).
  (c)-(e) of the linear model are figures of the step response, not of this reference: the
  nonlinear runs check the same quantities on the response that is actually commanded.
- objective: eta's settling time on the nonlinear forward tilt (the backward one is far
  shorter, 0.7 s against 3.8 s at :data:`START`).

The search starts around :data:`START`, the point studied in docs/BENCHMARKS.md (0 of 200
Monte Carlo spills forward), which is screened first, so the result is never worse than it;
the winner then passes the full verification's horizons.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from slosh_model.description import paper_design
from slosh_model.parameters import ModelConfig
from slosh_model.tank_reference import BACKWARD_SHAPING, FORWARD_SHAPING, ShapingParameters
from slosh_tuner.evaluation import DesignProblem, evaluate_linear
from slosh_tuner.search import HistoryEntry, SearchSettings, random_search
from slosh_tuner.verification import ScenarioReport, VerificationSettings, verify_nonlinear

START = np.array([8.0, 2.4191, 10.0, *(getattr(shape, name) for shape in (
    FORWARD_SHAPING, BACKWARD_SHAPING) for name in ('delay', 'duration', 'offset'))])
"""x of the studied point: the stiff integral (f1, f2, f3) = (8, 2.4191, 10) with the
module defaults FORWARD_SHAPING and BACKWARD_SHAPING."""

SHAPING_LOWER = np.array([0.0, 0.2, 0.0, -0.2, 0.2, 0.0])
"""(delay s, duration s, offset rad) forward, then backward: lower bounds."""
SHAPING_UPPER = np.array([3.0, 4.0, 0.008, 3.0, 4.0, 0.008])
"""Upper bounds; 8 mrad = the settling band 0.02 eta_c."""

OFFSETS = np.array([5, 8])
"""Indices in x of the two offsets (rad). :data:`START`, the bounds and the start box hold them
for Table I's eta_c; :func:`offset_scale` carries them to another description's, so that
an offset stays the same share of the settling band 0.02 eta_c."""


def offset_scale(config: ModelConfig) -> np.ndarray:
    """(9,) factors of x for ``config``: 1, but eta_c / Table I's eta_c at :data:`OFFSETS`."""
    scale = np.ones(9)
    scale[OFFSETS] = config.design.critical_angle / paper_design().critical_angle
    return scale


@dataclass(frozen=True)
class ShapedSettings:
    """Budget, start box and screening horizons of the joint search."""

    evaluations: int = 32
    """Candidates after the start point (each two tilts on every plant)."""
    batch_size: int = 8
    initial_half_width: tuple[float, ...] = (1.5, 0.5, 2.0, 0.2, 0.3, 0.001, 0.04, 0.1, 0.001)
    """Half-widths of the start box around :data:`START`, in x's units (Table I's eta_c)."""
    screening: VerificationSettings = VerificationSettings(forward_horizon=6.0,
                                                           backward_horizon=4.0)


def shaped_gain_box(settings: ShapedSettings) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of the start box's gain coordinates (f1, f2, f3)."""
    half = np.asarray(settings.initial_half_width[:3], dtype=float)
    return START[:3] - half, START[:3] + half


@dataclass(frozen=True)
class ShapedDesign:
    """The joint search's winner with its full verification."""

    x: np.ndarray
    forward: ScenarioReport
    backward: ScenarioReport
    evaluations: int
    feasible_evaluations: int

    @property
    def f(self) -> np.ndarray:
        """(f1, f2, f3)."""
        return self.x[:3]

    @property
    def shaping(self) -> tuple[ShapingParameters, ShapingParameters]:
        """The (forward, backward) free parameters."""
        return shaping_of(self.x)


def shaping_of(x: np.ndarray) -> tuple[ShapingParameters, ShapingParameters]:
    """Return the (forward, backward) :class:`ShapingParameters` of a point ``x`` (9,)."""
    return ShapingParameters(*map(float, x[3:6])), ShapingParameters(*map(float, x[6:9]))


def search_shaped(problem: DesignProblem, config: ModelConfig, rng: np.random.Generator,
                  settings: ShapedSettings, verification: VerificationSettings, *,
                  progress: Callable[[HistoryEntry], None] | None = None,
                  should_stop: Callable[[], bool] | None = None,
                  screened: list[tuple[ScenarioReport, ScenarioReport]] | None = None
                  ) -> ShapedDesign | None:
    """Search gains and shaping together (module docstring); None if nothing passes.

    ``screened``, if given, receives the (forward, backward) reports of every batch of
    candidates the nonlinear screening ran (for :func:`slosh_tuner.diagnosis.nonlinear_bound`).
    """
    scale = offset_scale(config)
    start, lower, upper = START * scale, SHAPING_LOWER * scale[3:], SHAPING_UPPER * scale[3:]

    def evaluate(points: np.ndarray, threshold: float = np.inf
                 ) -> tuple[np.ndarray, np.ndarray]:
        linear = evaluate_linear(problem, points[:, :3], torque_threshold=0.0)
        feasible = ((linear.slowest_real_part < 0.0) & (linear.max_abs_imag < problem.max_imag)
                    & np.all((points[:, 3:] >= lower) & (points[:, 3:] <= upper), axis=1)
                    & (points[:, 6] >= -points[:, 7]))  # a backward lead of at most a blend
        settling = np.full(len(points), np.inf)
        candidates = np.flatnonzero(feasible)
        if len(candidates):
            forward, backward = verify_nonlinear(
                config, points[candidates, :3], settings.screening,
                shaping=[shaping_of(points[k]) for k in candidates])
            if screened is not None:
                screened.append((forward, backward))
            feasible[candidates] = (forward.accepted & backward.accepted
                                    & np.isfinite(forward.settling_time))
            settling[candidates] = forward.settling_time
        return feasible, np.where(feasible, settling, np.inf)

    def report(entry: HistoryEntry) -> None:  # TuneProgress carries the gains only
        if progress is not None:
            progress(HistoryEntry(entry.evaluations + 1, entry.feasible_evaluations,
                                  entry.best_settling_time, entry.best_f[:3],
                                  entry.box_lower[:3], entry.box_upper[:3], entry.elapsed))

    start_feasible, start_settling = evaluate(start[None])
    half = np.asarray(settings.initial_half_width, dtype=float) * scale
    search = random_search(evaluate, start - half, start + half, rng, SearchSettings(
        max_evaluations=settings.evaluations, time_budget=np.inf,
        batch_size=settings.batch_size), progress=report, should_stop=should_stop)
    best, best_time = (start, start_settling[0]) if start_feasible[0] else (None, np.inf)
    if search.best_f is not None and search.best_settling_time < best_time:
        best = search.best_f
    if best is None:
        return None
    forward, backward = verify_nonlinear(config, best[None, :3], verification,
                                         shaping=[shaping_of(best)])
    if not (forward.accepted[0] and backward.accepted[0]):
        return None
    return ShapedDesign(np.array(best), forward, backward, search.evaluations + 1,
                        search.feasible_evaluations + int(start_feasible[0]))
