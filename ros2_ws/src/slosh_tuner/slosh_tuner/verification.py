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
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from slosh_controller.closed_loop import backward_tilt, forward_tilt, simulate_tilt
from slosh_controller.law import PidGains
from slosh_model.constraints import ConstraintMargins
from slosh_model.detuning import detuned_plant
from slosh_model.parameters import ModelConfig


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

    def take(self, index: int | np.ndarray) -> ScenarioReport:
        """Keep the report of some candidates only."""
        index = np.atleast_1d(index)
        return dataclasses.replace(
            self, max_abs_eta=self.max_abs_eta[index],
            max_abs_tank_angle=self.max_abs_tank_angle[index],
            max_abs_generalized_force=self.max_abs_generalized_force[index],
            settling_time=self.settling_time[index], robust=self.robust[index])


def with_torque_limits(config: ModelConfig, torque_limits: np.ndarray) -> ModelConfig:
    """``config`` whose design uses ``torque_limits`` (the law saturates there too)."""
    limits = tuple(float(v) for v in np.asarray(torque_limits, dtype=float))
    if limits == tuple(config.design.torque_limits):
        return config
    return dataclasses.replace(config, design=dataclasses.replace(config.design,
                                                                  torque_limits=limits))


def verify_nonlinear(config: ModelConfig, f: np.ndarray,
                     settings: VerificationSettings = VerificationSettings()
                     ) -> tuple[ScenarioReport, ScenarioReport]:
    """Run the forward and backward tilts for candidates ``f`` (N, 3), batched.

    ``config.design.torque_limits`` are the limits checked (see :func:`with_torque_limits`).

    Returns
    -------
    (forward, backward) : ScenarioReport, each over the N candidates.
    """
    f = np.atleast_2d(np.asarray(f, dtype=float))
    plants = (config.system, *(detuned_plant(config.system, *corner)
                               for corner in settings.robust_corners))
    # One batch: every candidate on every plant, plant-major per candidate.
    batch = np.repeat(f, len(plants), axis=0)
    gains = PidGains.from_paper(batch[:, 0], batch[:, 1], batch[:, 2])
    plant_batch = plants * len(f)
    reports = []
    for name, scenario in (('forward', forward_tilt(config, horizon=settings.forward_horizon)),
                           ('backward', backward_tilt(config,
                                                      horizon=settings.backward_horizon))):
        result = simulate_tilt(gains, scenario, config=config, plant=plant_batch,
                               dt=settings.dt, record_every=settings.record_every)

        def nominal(values: np.ndarray) -> np.ndarray:
            return np.asarray(values, dtype=float).reshape(len(f), len(plants),
                                                           *np.shape(values)[1:])[:, 0]

        held = np.asarray(result.constraints_held).reshape(len(f), len(plants))
        reports.append(ScenarioReport(
            scenario=name, max_abs_eta=nominal(result.max_abs_eta),
            max_abs_tank_angle=nominal(result.max_abs_tank_angle),
            max_abs_generalized_force=nominal(result.max_abs_generalized_force),
            settling_time=nominal(result.settling_time),
            critical_angle=config.design.critical_angle,
            torque_limits=config.design.torque_limit_array, robust=held.all(axis=1)))
    return reports[0], reports[1]
