"""The offline closed loop: the law of eqs. (3)-(4) at 1 kHz, zero-order hold, on eq. (1).

It runs the law the node runs (:func:`slosh_controller.law_kernel.law_cycle`, behind
:class:`~slosh_controller.law.TiltLaw`), with no ROS, against the slosh_model plant step,
compiled end to end, over a batch of runs at once (gains, initial states and plants may vary
along the leading axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slosh_controller.closed_loop.kernel import closed_loop_kernel
from slosh_controller.closed_loop.scenarios import TiltScenario
from slosh_controller.law import LawSettings, PidGains, law_constants, reference_table
from slosh_model.constraints import (
    SETTLING_BAND_FRACTION,
    ConstraintMargins,
    settling_time,
    surface_tank_angle,
)
from slosh_model.description import load_config
from slosh_model.dynamics import SystemLike, chain_coefficients
from slosh_model.joint_space import motor_torques
from slosh_model.parameters import ModelConfig


@dataclass(frozen=True)
class ClosedLoopResult(ConstraintMargins):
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
    def spilled(self) -> np.ndarray:
        """Constraint (8) violated at some step."""
        return self.eta_margin < 0.0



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
    settings : LawSettings — default: k1, k2, the u and motor limits of ``config.design``
        with ``gains``.
    dt : float, s — control period and RK4 step (default 1 ms).
    substeps : int — RK4 substeps per control period.
    record_every : int — keep every n-th sample in the series.
    """
    config = config or load_config()
    design = config.design
    settings = settings or LawSettings(gains=gains, k1=design.k1, k2=design.k2,
                                       torque_limits=design.torque_limits,
                                       motor_limits=design.motor_limits)
    coefficients = chain_coefficients(config.system if plant is None else plant)
    batch_shape = np.broadcast_shapes(
        np.shape(gains.p), np.shape(gains.i), np.shape(gains.d), scenario.q0.shape[:-1],
        coefficients.viscous_coefficient.shape)
    runs = int(np.prod(batch_shape, dtype=int))
    x0 = np.broadcast_to(np.concatenate(np.broadcast_arrays(scenario.q0, scenario.q_dot0),
                                        axis=-1),
                         batch_shape + (8,)).reshape(runs, 8)
    gain_table = np.stack([np.broadcast_to(np.asarray(value, dtype=float), batch_shape)
                           .reshape(runs) for value in (gains.p, gains.i, gains.d)], axis=-1)
    steps = int(round(scenario.horizon / dt))
    grid = np.arange(steps + 1) * dt
    references = reference_table(scenario.reference, grid)
    samples = len(range(0, steps + 1, record_every))
    states = np.empty((runs, samples, 8))
    forces = np.empty((runs, samples, 3))
    statistics = np.empty((runs, 10))
    closed_loop_kernel(x0, gain_table, references, float(dt),
                       int(substeps), law_constants(settings, config.system),
                       coefficients.kernel_arguments, int(record_every), states, forces,
                       statistics)

    def per_run(array: np.ndarray) -> np.ndarray:
        return array.reshape(batch_shape + array.shape[1:])

    t = grid[::record_every]
    states, forces, statistics = per_run(states), per_run(forces), per_run(statistics)
    eta = surface_tank_angle(states[..., :4])
    band = SETTLING_BAND_FRACTION * design.critical_angle
    return ClosedLoopResult(
        t=t, q=states[..., :4], q_dot=states[..., 4:], generalized_force=forces,
        effort=motor_torques(forces), arm_reference=references['arm_position'][::record_every],
        eta=eta, max_abs_eta=statistics[..., 0],
        max_abs_tank_angle=np.maximum(np.abs(statistics[..., 1]), np.abs(statistics[..., 2])),
        min_tank_angle=statistics[..., 1], max_tank_angle=statistics[..., 2],
        max_abs_generalized_force=statistics[..., 3:6],
        saturated_steps=statistics[..., 6].astype(int),
        settling_time=settling_time(t, eta, scenario.final_eta, band),
        final_tank_error=statistics[..., 8],
        arm_tracking_rms=np.sqrt(statistics[..., 7] / (2 * (steps + 1))),
        critical_angle=design.critical_angle, torque_limits=design.torque_limit_array,
    )
