"""Seeded Monte Carlo study of disturbances and plant detuning on the offline closed loop.

Each study runs one batched :func:`~slosh_controller.closed_loop.simulate_tilt` call per
scenario and gain set: every run has its own initial state and its own simulated plant
(``plant=`` a tuple of :class:`~slosh_model.parameters.PouringSystem`), while the controller
keeps the nominal Table I model, as on a real robot.

Sampling (uniform, from one seeded generator; the "nominal" ranges are the defaults of
:class:`DisturbanceRanges` and :class:`DetuningRanges`):

- initial state, forward tilt: around Section IV's values ``q_t(0) = 0.01``,
  ``q_p(0) = 0.02``, ``dq_t(0) = 0.05``, ``dq_p(0) = -0.02``: ``q_p0 +- 0.03 rad``,
  ``dq_p0 +- 0.05 rad/s``, ``q_t0 +- 0.01 rad``, ``dq_t0 +- 0.05 rad/s``;
- initial state, backward tilt: around rest at ``q_t = -eta_c`` with a level surface
  (``eta = eta_c``: the rim). That start sits on constraints (8) and (9), so a symmetric
  offset would "spill" at t = 0 in half of the runs, whatever the controller does. By
  default (``admissible_start=True``) the offsets are folded onto the admissible side:
  ``q_t0 = -eta_c + |d_t|`` and ``eta0 = eta_c - |d_p|`` with ``|d_t| <= 0.01``,
  ``|d_p| <= 0.03``; rates are symmetric (``+- 0.05 rad/s``);
- plant: liquid level ``h_s (1 +- 10 %)`` through
  :meth:`~slosh_model.parameters.PouringSystem.with_liquid_level` (``l_p`` by eq. (2)'s ratio,
  ``m_p`` scaled with the level), viscosity ``c (1 +- 50 %)``, tank mass ``m_t (1 +- 10 %)``.

Spill boundary: the same unit draws (common random numbers) are rescaled by the factors
``1, 1.5, 2, 3, ...`` on the initial-state offsets (the detuning keeps its nominal range),
all in the same batch; the boundary is the first factor with a spill.

The spill criterion is constraint (8) with the design's ``eta_c`` (0.404) for every run.
:func:`level_critical_angle` gives eq. (7)'s level-dependent alternative (shifted so that
the nominal level gives the design value); with it any level above nominal spills at rest at
``q_t = -eta_c``, so it is reported separately (:attr:`StudyResult.level_spills`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from slosh_controller.closed_loop import backward_tilt, forward_tilt, simulate_tilt
from slosh_controller.closed_loop.scenarios import DEFAULT_HORIZON, TiltScenario
from slosh_controller.law import PidGains
from slosh_model.description import load_config
from slosh_model.detuning import detuned_plant
from slosh_model.liquid import critical_angle_at_volume, rest_volume
from slosh_model.parameters import ModelConfig, PouringSystem

ScenarioName = Literal['forward', 'backward']
SCENARIOS: tuple[str, ...] = ('forward', 'backward')
DEFAULT_FACTORS: tuple[float, ...] = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)
"""Scales of the initial-state offsets for the spill boundary."""
UNIT_COLUMNS: tuple[str, ...] = ('liquid_angle', 'liquid_rate', 'tank_angle', 'tank_rate',
                                 'liquid_level', 'viscosity', 'tank_mass')
"""Meaning of the columns of :attr:`StudyResult.unit`, each uniform on [-1, 1]."""


@dataclass(frozen=True)
class DisturbanceRanges:
    """Half-widths of the initial-state offsets (rad, rad/s) at factor 1."""

    liquid_angle: float = 0.03
    liquid_rate: float = 0.05
    tank_angle: float = 0.01
    tank_rate: float = 0.05

    def as_array(self) -> np.ndarray:
        """Return the half-widths in :data:`UNIT_COLUMNS` order, shape (4,)."""
        return np.array([self.liquid_angle, self.liquid_rate, self.tank_angle,
                         self.tank_rate])


@dataclass(frozen=True)
class DetuningRanges:
    """Relative half-widths of the plant parameters (fractions of Table I)."""

    liquid_level: float = 0.10
    viscosity: float = 0.50
    tank_mass: float = 0.10

    def __post_init__(self) -> None:
        """Reject ranges that would make a parameter non-physical."""
        for name in ('liquid_level', 'viscosity', 'tank_mass'):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value < 1.0):
                raise ValueError(f'DetuningRanges.{name} must lie in [0, 1), got {value!r}')


@dataclass(frozen=True)
class StudyResult:
    """Constraint figures of one study: arrays of shape (factors, runs[, 3]).

    Margins are positive when the constraint holds: ``eta_c - max |eta|`` for (8),
    ``eta_c - max |q_t|`` for (9) and ``u_p,i - max |u_i|`` (demanded) for the limits.
    """

    scenario: str
    gains: tuple[float, float, float]
    """(f1, f2, f3)."""
    factors: np.ndarray
    unit: np.ndarray
    """(runs, 7) uniform draws on [-1, 1]; columns :data:`UNIT_COLUMNS`."""
    plants: tuple[PouringSystem, ...] = field(repr=False)
    eta_margin: np.ndarray
    tank_margin: np.ndarray
    torque_margin: np.ndarray
    settling_time: np.ndarray
    level_critical_angle: np.ndarray
    """(runs,) eq. (7)'s eta_c for each run's liquid level (nominal level -> design value)."""
    max_abs_eta: np.ndarray
    critical_angle: float

    @property
    def runs(self) -> int:
        """Runs per factor."""
        return self.unit.shape[0]

    @property
    def spilled(self) -> np.ndarray:
        """(factors, runs): constraint (8) violated at some step."""
        return self.eta_margin < 0.0

    @property
    def level_spills(self) -> np.ndarray:
        """(factors, runs): (8) violated against eq. (7)'s level-dependent eta_c."""
        return self.max_abs_eta > self.level_critical_angle

    def violations(self, factor_index: int = 0) -> dict[str, int]:
        """Count the runs that violate each constraint at one factor."""
        k = factor_index
        counts = {'(8) eta': int(np.sum(self.eta_margin[k] < 0.0)),
                  '(9) q_t': int(np.sum(self.tank_margin[k] < 0.0))}
        for i in range(3):
            counts[f'u{i + 1}'] = int(np.sum(self.torque_margin[k, :, i] < 0.0))
        return counts

    def margin_percentiles(self, factor_index: int = 0,
                           q: tuple[float, ...] = (1.0, 50.0, 99.0)) -> np.ndarray:
        """Percentiles of the eta margin (rad) at one factor."""
        return np.percentile(self.eta_margin[factor_index], q)

    def spill_counts(self) -> np.ndarray:
        """Spills per factor, shape (factors,)."""
        return np.sum(self.spilled, axis=-1)

    def first_spill_factor(self) -> float:
        """Smallest factor with at least one spill; inf if none spills."""
        spilling = np.flatnonzero(self.spill_counts() > 0)
        return float(self.factors[spilling[0]]) if spilling.size else math.inf

    def sensitivity(self, factor_index: int = 0) -> dict[str, float]:
        """Least-squares slope of the eta margin on each unit draw (rad per half-range).

        The largest magnitude names the most sensitive parameter at that factor.
        """
        design = np.column_stack([np.ones(self.runs), self.unit])
        slopes, *_ = np.linalg.lstsq(design, self.eta_margin[factor_index], rcond=None)
        return dict(zip(UNIT_COLUMNS, (float(s) for s in slopes[1:])))

    def summary(self, factor_index: int = 0) -> dict[str, object]:
        """Figures of one factor for a report table."""
        p1, p50, p99 = self.margin_percentiles(factor_index)
        return {'scenario': self.scenario, 'gains': self.gains,
                'factor': float(self.factors[factor_index]), 'runs': self.runs,
                'spills': int(self.spill_counts()[factor_index]),
                'violations': self.violations(factor_index),
                'margin_p1': float(p1), 'margin_p50': float(p50), 'margin_p99': float(p99),
                'margin_min': float(np.min(self.eta_margin[factor_index])),
                'first_spill_factor': self.first_spill_factor(),
                'level_spills': int(np.sum(self.level_spills[factor_index]))}


def draw_unit_samples(runs: int, seed: int | np.random.Generator) -> np.ndarray:
    """Draw the (runs, 7) uniform variates on [-1, 1] of one study (seeded).

    Parameters
    ----------
    runs : int
        Sample size.
    seed : int or numpy.random.Generator
        Seed, or a generator to draw from.

    Returns
    -------
    numpy.ndarray
        Columns :data:`UNIT_COLUMNS`.
    """
    if runs < 1:
        raise ValueError(f'runs must be >= 1, got {runs}')
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, (runs, len(UNIT_COLUMNS)))


def initial_states(scenario: ScenarioName, unit: np.ndarray, factor: float = 1.0, *,
                   disturbances: DisturbanceRanges | None = None,
                   config: ModelConfig | None = None,
                   admissible_start: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Map unit draws to initial states ``(q0, q_dot0)``, each (runs, 4).

    Parameters
    ----------
    scenario : {'forward', 'backward'}
        Forward: offsets around Section IV's values. Backward: around rest at -eta_c.
    unit : numpy.ndarray
        (runs, >= 4) draws on [-1, 1] (:data:`UNIT_COLUMNS`).
    factor : float
        Scale of the offsets.
    disturbances : DisturbanceRanges, optional
        Half-widths at factor 1 (default: the nominal ranges).
    config : ModelConfig, optional
        Table I and the design constants (default: the packaged YAML).
    admissible_start : bool
        Backward only: fold the angle offsets so that (8) and (9) hold at t = 0.

    Returns
    -------
    tuple of numpy.ndarray
        ``q0`` and ``q_dot0``.
    """
    config = config or load_config()
    ranges = (disturbances or DisturbanceRanges()).as_array() * factor
    d_liquid, d_liquid_rate, d_tank, d_tank_rate = (unit[:, k] * ranges[k] for k in range(4))
    if scenario == 'forward':
        base = forward_tilt(config)
    elif scenario == 'backward':
        base = backward_tilt(config)
    else:
        raise ValueError(f'scenario must be one of {SCENARIOS}, got {scenario!r}')
    q0 = np.broadcast_to(base.q0, (unit.shape[0], 4)).copy()
    q_dot0 = np.broadcast_to(base.q_dot0, (unit.shape[0], 4)).copy()
    if scenario == 'backward' and admissible_start:
        q0[:, 2] += np.abs(d_tank)
        eta0 = config.design.critical_angle - np.abs(d_liquid)
        q0[:, 3] = q0[:, 2] + eta0
    else:
        q0[:, 2] += d_tank
        q0[:, 3] += d_liquid
    q_dot0[:, 2] += d_tank_rate
    q_dot0[:, 3] += d_liquid_rate
    return q0, q_dot0


def sample_plants(unit: np.ndarray, detuning: DetuningRanges | None = None,
                  system: PouringSystem | None = None) -> tuple[PouringSystem, ...]:
    """Detuned plants from the unit draws' columns 4-6 (level, viscosity, tank mass).

    Parameters
    ----------
    unit : numpy.ndarray
        (runs, 7) draws on [-1, 1].
    detuning : DetuningRanges, optional
        Relative half-widths (default: the nominal ranges).
    system : PouringSystem, optional
        The nominal plant (default: Table I).

    Returns
    -------
    tuple of PouringSystem
        One plant per run.
    """
    detuning = detuning or DetuningRanges()
    system = system or load_config().system
    scale = np.array([detuning.liquid_level, detuning.viscosity, detuning.tank_mass])
    return tuple(detuned_plant(system, *fractions) for fractions in unit[:, 4:7] * scale)


def level_critical_angle(plants: tuple[PouringSystem, ...],
                         config: ModelConfig | None = None) -> np.ndarray:
    """Return eq. (7)'s eta_c per plant, shifted so that the nominal level gives eta_c.

    Parameters
    ----------
    plants : tuple of PouringSystem
        The sampled plants.
    config : ModelConfig, optional
        Nominal configuration (default: the packaged YAML).

    Returns
    -------
    numpy.ndarray
        (runs,) rad.
    """
    config = config or load_config()
    return np.array([critical_angle_at_volume(config.system, config.design.critical_angle,
                                              rest_volume(plant)) for plant in plants])


def _scenario(name: ScenarioName, q0: np.ndarray, q_dot0: np.ndarray, config: ModelConfig,
              horizon: float, backward_arm: str) -> TiltScenario:
    if name == 'forward':
        return forward_tilt(config, q0=q0, q_dot0=q_dot0, horizon=horizon)
    return backward_tilt(config, arm=backward_arm, q0=q0, q_dot0=q_dot0, horizon=horizon)


def run_study(gains: PidGains, scenario: ScenarioName, *, runs: int = 200, seed: int = 1,
              factors: tuple[float, ...] = DEFAULT_FACTORS,
              disturbances: DisturbanceRanges | None = None,
              detuning: DetuningRanges | None = None, config: ModelConfig | None = None,
              horizon: float = DEFAULT_HORIZON, admissible_start: bool = True,
              backward_arm: str = 'hold', dt: float = 1e-3,
              record_every: int = 20) -> StudyResult:
    """Run the study of one scenario and gain set in one batched closed-loop call.

    Parameters
    ----------
    gains : PidGains
        Scalar gains (one gain set).
    scenario : {'forward', 'backward'}
        The tilting phase.
    runs : int
        Sample size per factor.
    seed : int
        Seed of the draws; the same seed gives the same plants and offsets for every gain
        set, so gain sets are compared on common random numbers.
    factors : tuple of float
        Scales of the initial-state offsets (the first is the nominal study, normally 1).
    disturbances, detuning : optional
        Ranges at factor 1 (default: the nominal ones of the module docstring).
    config : ModelConfig, optional
        Nominal Table I and design constants; the controller's model.
    horizon : float
        Seconds per run.
    admissible_start : bool
        Backward: fold the offsets so that the start satisfies (8) and (9).
    backward_arm : {'hold', 'return'}
        Backward arm reference.
    dt : float
        Control period, s.
    record_every : int
        Series decimation (the margins use every step; settling times use the series).

    Returns
    -------
    StudyResult
    """
    config = config or load_config()
    unit = draw_unit_samples(runs, seed)
    plants = sample_plants(unit, detuning, config.system)
    states = [initial_states(scenario, unit, factor, disturbances=disturbances, config=config,
                             admissible_start=admissible_start) for factor in factors]
    q0 = np.concatenate([s[0] for s in states])
    q_dot0 = np.concatenate([s[1] for s in states])
    result = simulate_tilt(gains, _scenario(scenario, q0, q_dot0, config, horizon, backward_arm),
                           config=config, plant=plants * len(factors), dt=dt,
                           record_every=record_every)
    shape = (len(factors), runs)
    return StudyResult(
        scenario=scenario, gains=tuple(float(g) for g in gains.as_paper()),
        factors=np.asarray(factors, dtype=float), unit=unit, plants=plants,
        eta_margin=result.eta_margin.reshape(shape),
        tank_margin=result.tank_margin.reshape(shape),
        torque_margin=result.torque_margin.reshape(shape + (3,)),
        settling_time=result.settling_time.reshape(shape),
        level_critical_angle=level_critical_angle(plants, config),
        max_abs_eta=result.max_abs_eta.reshape(shape),
        critical_angle=config.design.critical_angle,
    )


SWEEP_PARAMETERS: tuple[str, ...] = ('liquid_level', 'viscosity', 'tank_mass')


@dataclass(frozen=True)
class SweepResult:
    """Eta margin along one plant parameter, every other value nominal."""

    scenario: str
    parameter: str
    fractions: np.ndarray
    """Relative changes of the parameter, e.g. -0.2 for 80 % of nominal."""
    eta_margin: np.ndarray
    tank_margin: np.ndarray

    def spill_boundary(self) -> tuple[float, float]:
        """Return the fractions nearest to 0 (below, above) where (8) fails; nan if none.

        Linear interpolation of the margin's zero crossing between grid points.
        """
        bounds = []
        for side in (-1.0, 1.0):
            order = np.argsort(side * self.fractions)
            f, m = self.fractions[order], self.eta_margin[order]
            keep = side * f >= 0.0
            f, m = f[keep], m[keep]
            crossing = np.flatnonzero((m[:-1] >= 0.0) & (m[1:] < 0.0))
            if crossing.size == 0:
                bounds.append(math.nan)
                continue
            k = crossing[0]
            bounds.append(float(f[k] + (f[k + 1] - f[k]) * m[k] / (m[k] - m[k + 1])))
        return bounds[0], bounds[1]


def sweep_parameter(gains: PidGains, scenario: ScenarioName, parameter: str,
                    fractions: np.ndarray, *, config: ModelConfig | None = None,
                    horizon: float = DEFAULT_HORIZON, backward_arm: str = 'hold',
                    dt: float = 1e-3) -> SweepResult:
    """Scan one plant parameter in one batched run from the scenario's nominal start.

    Parameters
    ----------
    gains : PidGains
        One gain set.
    scenario : {'forward', 'backward'}
        The tilting phase.
    parameter : {'liquid_level', 'viscosity', 'tank_mass'}
        The plant parameter (level through ``with_liquid_level``).
    fractions : numpy.ndarray
        Relative changes, each > -1.
    config, horizon, backward_arm, dt
        As in :func:`run_study`.

    Returns
    -------
    SweepResult
    """
    if parameter not in SWEEP_PARAMETERS:
        raise ValueError(f'parameter must be one of {SWEEP_PARAMETERS}, got {parameter!r}')
    config = config or load_config()
    fractions = np.asarray(fractions, dtype=float)
    unit = np.zeros((fractions.size, len(UNIT_COLUMNS)))
    plants = tuple(detuned_plant(config.system, **{parameter: float(f)}) for f in fractions)
    q0, q_dot0 = initial_states(scenario, unit, 0.0, config=config)
    result = simulate_tilt(gains, _scenario(scenario, q0, q_dot0, config, horizon,
                                            backward_arm),
                           config=config, plant=plants, dt=dt, record_every=50)
    return SweepResult(scenario=scenario, parameter=parameter, fractions=fractions,
                       eta_margin=result.eta_margin, tank_margin=result.tank_margin)
