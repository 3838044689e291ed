"""The offline closed loop: the law of eqs. (3)-(4) at 1 kHz, zero-order hold, on eq. (1).

It runs the same :class:`~slosh_controller.law.TiltLaw` the node runs, with no ROS, on the
slosh_model plant, over a batch of runs at once (gains, initial states and plants may vary
along the leading axis).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from slosh_controller.closed_loop.scenarios import TiltScenario
from slosh_controller.law import LawSettings, PidGains, TiltLaw
from slosh_model.constraints import settling_time, surface_tank_angle
from slosh_model.dynamics import SystemLike, chain_coefficients, plant_step
from slosh_model.joint_space import motor_torques
from slosh_model.parameters import ModelConfig, load_config
from slosh_model.trajectories import TabulatedTrajectory

SETTLING_BAND_FRACTION = 0.02
"""Settling band of eta: 2 % of eta_c (NOTES)."""


@dataclass(frozen=True)
class ClosedLoopResult:
    """Time series and constraint figures of a closed-loop run (batch shape ``...``).

    Series are sampled every ``record_every`` control steps; the maxima and margins are taken
    over every step.
    """

    t: np.ndarray
    """(n,) s."""
    q: np.ndarray
    """(..., n, 4) rad: [q1, q2, q_t, q_p]."""
    q_dot: np.ndarray
    """(..., n, 4) rad/s."""
    generalized_force: np.ndarray
    """(..., n, 3) N m: u applied (after saturation)."""
    effort: np.ndarray
    """(..., n, 3) N m: motor torques tau."""
    arm_reference: np.ndarray
    """(n, 2) rad: desired q1, q2."""
    eta: np.ndarray
    """(..., n) rad: q_p - q_t."""
    max_abs_eta: np.ndarray
    max_abs_tank_angle: np.ndarray
    min_tank_angle: np.ndarray
    max_tank_angle: np.ndarray
    max_abs_generalized_force: np.ndarray
    """(..., 3) N m: max |u_i| demanded by eq. (3), before saturation."""
    saturated_steps: np.ndarray
    """(...) steps in which any u_i saturated."""
    settling_time: np.ndarray
    """(...) s: of eta, band 2 % eta_c; inf if not settled within the horizon."""
    final_tank_error: np.ndarray
    arm_tracking_rms: np.ndarray
    """(...) rad: RMS of q_d - q over both arm joints."""
    critical_angle: float
    torque_limits: np.ndarray

    @property
    def eta_margin(self) -> np.ndarray:
        """eta_c - max |eta|: constraint (8)."""
        return self.critical_angle - self.max_abs_eta

    @property
    def tank_margin(self) -> np.ndarray:
        """eta_c - max |q_t|: constraint (9)."""
        return self.critical_angle - self.max_abs_tank_angle

    @property
    def torque_margin(self) -> np.ndarray:
        """u_p,i - max |u_i| (..., 3)."""
        return self.torque_limits - self.max_abs_generalized_force

    @property
    def spilled(self) -> np.ndarray:
        """Constraint (8) violated at some step."""
        return self.eta_margin < 0.0

    @property
    def constraints_held(self) -> np.ndarray:
        """(8), (9) and the torque limits all held."""
        return ((self.eta_margin >= 0.0) & (self.tank_margin >= 0.0)
                & np.all(self.torque_margin >= 0.0, axis=-1))


def simulate_tilt(gains: PidGains, scenario: TiltScenario, *,
                  config: ModelConfig | None = None, plant: SystemLike | None = None,
                  settings: LawSettings | None = None, dt: float = 1e-3, substeps: int = 1,
                  record_every: int = 1) -> ClosedLoopResult:
    """Run the closed loop of eqs. (1), (3), (4) over ``scenario.horizon``.

    Parameters
    ----------
    gains : PidGains — scalars, or arrays of the batch shape.
    scenario : TiltScenario — initial states may be batched.
    config : ModelConfig — Table I and Section III constants (default: the packaged YAML).
    plant : the simulated plant, default Table I; a tuple of PouringSystem gives one plant
        per run (Monte Carlo). The controller always uses ``config.system``.
    settings : LawSettings — default: k1, k2 and limits of ``config.design`` with ``gains``.
    dt : float, s — control period and RK4 step (default 1 ms).
    substeps : int — RK4 substeps per control period.
    record_every : int — keep every n-th sample in the series.
    """
    config = config or load_config()
    design = config.design
    settings = settings or LawSettings(gains=gains, k1=design.k1, k2=design.k2,
                                       torque_limits=design.torque_limits)
    coefficients = chain_coefficients(config.system if plant is None else plant)
    batch_shape = np.broadcast_shapes(
        np.shape(gains.p), np.shape(gains.i), np.shape(gains.d), scenario.q0.shape[:-1],
        coefficients.viscous_coefficient.shape)
    x = np.broadcast_to(np.concatenate([scenario.q0, scenario.q_dot0], axis=-1),
                        batch_shape + (8,)).copy()
    law = TiltLaw(config.system, settings, batch_shape)
    steps = int(round(scenario.horizon / dt))
    reference = dataclasses.replace(scenario.reference, arm=TabulatedTrajectory(
        scenario.reference.arm, dt, scenario.horizon))
    limits = design.torque_limit_array
    recorded = range(0, steps + 1, record_every)
    t = np.array([k * dt for k in recorded])
    states = np.empty(batch_shape + (len(t), 8))
    forces = np.empty(batch_shape + (len(t), 3))
    max_abs_eta = np.abs(surface_tank_angle(x[..., :4]))
    min_tank = x[..., 2].copy()
    max_tank = x[..., 2].copy()
    max_force = np.zeros(batch_shape + (3,))
    saturated_steps = np.zeros(batch_shape, dtype=int)
    squared_arm_error = np.zeros(batch_shape)
    sample = 0
    for k in range(steps + 1):
        output = law.update(k * dt, dt, x[..., :3], x[..., 4:7], reference)
        if k % record_every == 0:
            states[..., sample, :] = x
            forces[..., sample, :] = output.generalized_force
            sample += 1
        max_force = np.maximum(max_force, np.abs(output.demanded_force))
        saturated_steps += np.any(output.saturated, axis=-1)
        squared_arm_error += np.sum(output.tracking_error[..., :2] ** 2, axis=-1)
        if k == steps:
            final_tank_error = output.tracking_error[..., 2]
            break
        x = plant_step(x, output.generalized_force, dt, coefficients, substeps=substeps)
        max_abs_eta = np.maximum(max_abs_eta, np.abs(surface_tank_angle(x[..., :4])))
        min_tank = np.minimum(min_tank, x[..., 2])
        max_tank = np.maximum(max_tank, x[..., 2])

    eta = surface_tank_angle(states[..., :4])
    band = SETTLING_BAND_FRACTION * design.critical_angle
    return ClosedLoopResult(
        t=t, q=states[..., :4], q_dot=states[..., 4:], generalized_force=forces,
        effort=motor_torques(forces), arm_reference=scenario.reference.arm(t).position,
        eta=eta, max_abs_eta=max_abs_eta,
        max_abs_tank_angle=np.maximum(np.abs(min_tank), np.abs(max_tank)),
        min_tank_angle=min_tank, max_tank_angle=max_tank,
        max_abs_generalized_force=max_force, saturated_steps=saturated_steps,
        settling_time=settling_time(t, eta, scenario.final_eta, band),
        final_tank_error=final_tank_error,
        arm_tracking_rms=np.sqrt(squared_arm_error / (2 * (steps + 1))),
        critical_angle=design.critical_angle, torque_limits=limits,
    )
