"""Nonlinear verification: candidate gains on the nonlinear forward and backward tilts.

The paper tunes on the linear model only; gains optimal there can still spill on the
nonlinear plant (CONVENTIONS.md). A candidate passes only if, on both nonlinear closed-loop runs of
:func:`slosh_controller.closed_loop.simulate_tilt` (eqs. (1), (3), (4) at 1 kHz),

- constraint (8) ``|eta| <= eta_c``,
- constraint (9) ``|q_t| <= eta_c``,
- and the torque limits ``|u_i| <= u_p,i`` (u demanded by eq. (3), before saturation)

hold at every step. All candidates of a call share one batched ``simulate_tilt`` per
scenario: the plant step is sub-linear in the batch, so verifying 16 candidates costs little
more than verifying one. The horizons are the cost: they are chosen to cover the forward
arm motion (2 s) plus the settling of fast gains, and the backward return; the settling times
the reports give are those within the horizon (inf if not settled by then).

For the pour's end state (docs/OUTPOURING.md) the backward tilt may start from the pouring
angle (``backward_start_angle``), beyond eta_c: the liquid is still at the rim there and
leaves as the pour's last stream. There (8) holds from the first step at which
``|eta| <= eta_c`` (the stream has stopped) on: liquid that leaves again after that would be
a dribble and a spill; and (9) from the first step with ``|q_t| <= eta_c`` on, the tank
never tilting beyond its start.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from slosh_controller.closed_loop import backward_tilt, forward_tilt, simulate_tilt
from slosh_controller.closed_loop.scenarios import TiltScenario
from slosh_controller.law import PidGains
from slosh_model.constraints import ConstraintMargins, max_abs_once_within
from slosh_model.detuning import detuned_plant
from slosh_model.parameters import ModelConfig
from slosh_model.tank_reference import ShapingParameters, TankLoop, design_tilt_reference


@dataclass(frozen=True)
class VerificationSettings:
    """Horizons and sampling of the nonlinear runs."""

    forward_horizon: float = 10.0
    """s: the paper's gains settle at 8.4 s forward."""
    backward_horizon: float = 13.0
    """s: the paper's gains settle at 12.3 s backward."""
    dt: float = 1e-3
    """s: the controller's period (the node runs at 1 kHz)."""
    record_every: int = 10
    """Samples kept for the settling time (10 ms); maxima use every step."""
    robust_corners: tuple[tuple[float, float, float], ...] = ((0.10, -0.50, -0.10),)
    """Detuned plants a candidate must pass too, as relative (liquid level, viscosity, tank
    mass) offsets (:func:`slosh_model.detuning.detuned_plant`): the corner of the
    Monte Carlo's nominal detuning range that lowers the forward eta margin on all three."""
    backward_start_angle: float | None = None
    """rad: q_t at which the backward tilt starts (the pouring angle); None = -eta_c."""


def with_backward_start(settings: VerificationSettings, angle: float | None
                        ) -> VerificationSettings:
    """Return ``settings`` whose backward tilt starts at q_t = ``angle`` (None: unchanged)."""
    if angle is None:
        return settings
    return dataclasses.replace(settings, backward_start_angle=float(angle))


@dataclass(frozen=True)
class ScenarioReport(ConstraintMargins):
    """Figures of one nonlinear scenario for a batch of N candidates."""

    scenario: str
    max_abs_eta: np.ndarray
    max_abs_tank_angle: np.ndarray
    max_abs_generalized_force: np.ndarray
    """(N, 3) N m, demanded (before saturation)."""
    settling_time: np.ndarray
    critical_angle: float
    torque_limits: np.ndarray
    robust: np.ndarray
    """(N,) (8), (9) and the torque limits also held on every detuned plant."""
    detuned_max_abs_eta: np.ndarray
    """(N,) rad: the largest max |eta| over the detuned plants (0 without any)."""

    @property
    def feasible(self) -> np.ndarray:
        """(8), (9) and the torque limits held (on the nominal plant)."""
        return self.constraints_held

    @property
    def accepted(self) -> np.ndarray:
        """Feasible on the nominal plant and on every detuned one: what a candidate needs."""
        return self.constraints_held & self.robust

    def violations(self, index: int) -> list[str]:
        """Names of the constraints candidate ``index`` violated."""
        names = []
        if self.eta_margin[index] < 0.0:
            names.append('eta')
        if self.tank_margin[index] < 0.0:
            names.append('tank_angle')
        if np.any(self.torque_margin[index] < 0.0):
            names.append('torque')
        if not self.robust[index]:
            names.append('detuned_plant')
        return names

    @staticmethod
    def concatenate(reports: Sequence[ScenarioReport]) -> ScenarioReport:
        """One report of the candidates of several (same scenario and limits)."""
        def joined(name: str) -> np.ndarray:
            return np.concatenate([getattr(report, name) for report in reports])
        return dataclasses.replace(
            reports[0], max_abs_eta=joined('max_abs_eta'),
            max_abs_tank_angle=joined('max_abs_tank_angle'),
            max_abs_generalized_force=joined('max_abs_generalized_force'),
            settling_time=joined('settling_time'), robust=joined('robust'),
            detuned_max_abs_eta=joined('detuned_max_abs_eta'))

    def take(self, index: int | np.ndarray) -> ScenarioReport:
        """Keep the report of some candidates only."""
        index = np.atleast_1d(index)
        return dataclasses.replace(
            self, max_abs_eta=self.max_abs_eta[index],
            max_abs_tank_angle=self.max_abs_tank_angle[index],
            max_abs_generalized_force=self.max_abs_generalized_force[index],
            settling_time=self.settling_time[index], robust=self.robust[index],
            detuned_max_abs_eta=self.detuned_max_abs_eta[index])


def with_torque_limits(config: ModelConfig, torque_limits: np.ndarray) -> ModelConfig:
    """``config`` whose design uses ``torque_limits`` (the law saturates there too)."""
    limits = tuple(float(v) for v in np.asarray(torque_limits, dtype=float))
    if limits == tuple(config.design.torque_limits):
        return config
    return dataclasses.replace(config, design=dataclasses.replace(config.design,
                                                                  torque_limits=limits))


def verify_nonlinear(config: ModelConfig, f: np.ndarray,
                     settings: VerificationSettings = VerificationSettings(),
                     shaping: Sequence[tuple[ShapingParameters, ShapingParameters]] | None
                     = None) -> tuple[ScenarioReport, ScenarioReport]:
    """Run the forward and backward tilts for candidates ``f`` (N, 3), batched.

    ``config.design.torque_limits`` are the limits checked (see :func:`with_torque_limits`).
    ``shaping`` None runs the paper's step; otherwise candidate k runs the model-designed
    tank reference (:func:`slosh_model.tank_reference.design_tilt_reference`, for its own
    gains and the scenario's start) with ``shaping[k]`` = its (forward, backward) free
    parameters: one batch (its plants) per candidate, since each has its own reference.

    Returns
    -------
    (forward, backward) : ScenarioReport, each over the N candidates.
    """
    f = np.atleast_2d(np.asarray(f, dtype=float))
    plants = (config.system, *(detuned_plant(config.system, *corner)
                               for corner in settings.robust_corners))
    scenarios = (forward_tilt(config, horizon=settings.forward_horizon),
                 _backward_scenario(config, settings))
    if shaping is None:
        return tuple(_scenario_report(config, f, plants, scenario, settings)
                     for scenario in scenarios)
    reports: list[list[ScenarioReport]] = [[], []]
    for k, parameters in enumerate(shaping):
        loop = TankLoop(config.design.k1, config.design.k2, float(f[k, 0]), float(f[k, 2]),
                        float(f[k, 1]))
        for index, (scenario, shape) in enumerate(zip(scenarios, parameters)):
            tank = design_tilt_reference(config.system, loop, float(scenario.q0[2]),
                                         scenario.reference.tank.target, shape)
            shaped = dataclasses.replace(scenario, reference=dataclasses.replace(
                scenario.reference, tank=tank))
            reports[index].append(_scenario_report(config, f[k:k + 1], plants, shaped,
                                                   settings))
    return tuple(ScenarioReport.concatenate(parts) for parts in reports)


def _backward_scenario(config: ModelConfig, settings: VerificationSettings) -> TiltScenario:
    """Phase III from rest at the forward end pose, the tank at ``backward_start_angle``."""
    scenario = backward_tilt(config, horizon=settings.backward_horizon)
    if settings.backward_start_angle is None:
        return scenario
    q0 = np.array(scenario.q0, dtype=float)
    q0[..., 2] = settings.backward_start_angle
    return dataclasses.replace(scenario, q0=q0)


def _beyond_the_rim(scenario: TiltScenario, critical_angle: float) -> bool:
    """Tell whether the scenario starts with the liquid past the rim (|eta| > eta_c)."""
    eta0 = np.asarray(scenario.q0, dtype=float)[..., 3] - np.asarray(scenario.q0)[..., 2]
    return bool(np.any(np.abs(eta0) > critical_angle))


def after_the_stream(eta: np.ndarray, q_t: np.ndarray, q_t0: float, critical_angle: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Return the figures of (8) and (9) for a backward tilt that starts past the rim.

    Per run (``eta``, ``q_t`` (runs, n)): max |eta| from the stream's stop (the first step
    with |eta| <= eta_c) on, and max |q_t| from the first step with |q_t| <= eta_c on; a
    tank that tilts beyond its start ``q_t0`` reports its max |q_t| (infeasible).
    """
    max_tank = max_abs_once_within(q_t, critical_angle)
    overall = np.max(np.abs(q_t), axis=-1)
    return (max_abs_once_within(eta, critical_angle),
            np.where(overall > abs(q_t0), overall, max_tank))


def _scenario_report(config: ModelConfig, f: np.ndarray, plants: tuple, scenario: TiltScenario,
                     settings: VerificationSettings) -> ScenarioReport:
    """Run one scenario for candidates ``f`` on every plant (one batch), report them."""
    # One batch: every candidate on every plant, plant-major per candidate.
    batch = np.repeat(f, len(plants), axis=0)
    gains = PidGains.from_paper(batch[:, 0], batch[:, 1], batch[:, 2])
    eta_c = config.design.critical_angle
    beyond = _beyond_the_rim(scenario, eta_c)
    # From beyond the rim the bounds hold after the stream: every step is needed for that.
    result = simulate_tilt(gains, scenario, config=config, plant=plants * len(f),
                           dt=settings.dt, record_every=1 if beyond else settings.record_every)

    def nominal(values: np.ndarray) -> np.ndarray:
        return np.asarray(values, dtype=float).reshape(len(f), len(plants),
                                                       *np.shape(values)[1:])[:, 0]

    max_eta, max_tank = result.max_abs_eta, result.max_abs_tank_angle
    held = np.asarray(result.constraints_held)
    if beyond:
        max_eta, max_tank = after_the_stream(result.eta, result.q[..., 2],
                                             float(np.ravel(scenario.q0)[2]), eta_c)
        held = ((max_eta <= eta_c) & (max_tank <= eta_c)
                & np.all(result.torque_margin >= 0.0, axis=-1))
    held = held.reshape(len(f), len(plants))
    per_plant = np.asarray(max_eta, dtype=float).reshape(len(f), len(plants))
    return ScenarioReport(
        scenario=scenario.name, max_abs_eta=nominal(max_eta),
        max_abs_tank_angle=nominal(max_tank),
        max_abs_generalized_force=nominal(result.max_abs_generalized_force),
        settling_time=nominal(result.settling_time),
        critical_angle=config.design.critical_angle,
        torque_limits=config.design.torque_limit_array, robust=held.all(axis=1),
        detuned_max_abs_eta=np.max(per_plant[:, 1:], axis=1, initial=0.0))
