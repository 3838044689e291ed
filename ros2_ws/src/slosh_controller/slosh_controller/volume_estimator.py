r"""The controller's volume estimate during a pour: the model's, optionally weighed.

The controller never measures the liquid's motion. It runs the pendulum of eq. (1)'s 4th row
as an observer driven by the *measured* arm and tank motion
(:func:`slosh_model.dynamics.liquid_acceleration`, the actuated accelerations by differencing
the measured rates), so ``eta_hat = q_p_hat - q_t``, and integrates docs/OUTPOURING.md's
flow ``Q(V_hat, eta_hat)`` (:func:`slosh_model.outpouring.outflow_rate`) with the
discharge coefficient scaled by ``discharge_scale``.

With a load cell (``volume_feedback: load_cell``) a two-state extended Kalman filter on
``[poured, discharge_scale]`` corrects both: the process is ``d poured/dt = s Q_1(V0 - poured,
eta_hat)`` (``Q_1`` the flow at the nominal C_d), the measurement the poured volume the
weight says, ``(F_0 - F) / (rho g)`` against the tare ``F_0`` taken at rest before the pour
(so the tank's own mass, which the model may not know exactly, cancels). Correcting the
scale, not only the volume, makes the cut-off's tail prediction right too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from slosh_model.dynamics import ChainCoefficients, chain_coefficients, liquid_acceleration
from slosh_model.liquid import system_at_volume
from slosh_model.outpouring import outflow_rate
from slosh_model.parameters import PouringSystem

MODEL_REFRESH = 0.05
"""s: how often the observer's (and the law's) model follows V_hat."""


@dataclass(frozen=True)
class LoadCellNoise:
    """The filter's noise model (standard deviations)."""

    weight: float
    """N per load-cell sample."""
    scale_drift: float = 0.02
    """1/sqrt(s): random walk of the discharge scale."""
    volume_drift: float = 2e-7
    """m^3/sqrt(s): random walk of the poured volume (model error of the flow)."""
    initial_scale: float = 0.15
    """The prior's spread of the discharge scale (C_d known to +-15 %)."""


@dataclass
class VolumeEstimator:
    """Pendulum observer, flow integration and (optionally) the load-cell filter.

    Parameters
    ----------
    system : the controller's model at the start of the pour (volume ``volume``).
    volume : m^3 in the tank at the start.
    noise : LoadCellNoise, or None for the model alone.
    tare : N, the load cell's mean weight at rest before the pour (with ``noise``).
    """

    system: PouringSystem
    volume: float
    noise: LoadCellNoise | None = None
    tare: float = math.nan
    poured: float = 0.0
    discharge_scale: float = 1.0
    flow_rate: float = 0.0
    liquid_angle: float = 0.0
    liquid_rate: float = 0.0
    _covariance: np.ndarray = field(init=False, repr=False)
    _previous_rates: tuple[float, float, float] | None = field(default=None, init=False,
                                                               repr=False)
    _since_refresh: float = field(default=math.inf, init=False, repr=False)
    model_changed: bool = field(default=False, init=False)
    """Set when :attr:`coefficients` moved to V_hat (the law may follow; reset by the reader)."""

    def __post_init__(self) -> None:
        """Start at rest with the prior of the filter."""
        spread = 0.0 if self.noise is None else self.noise.initial_scale
        self._covariance = np.diag([0.0, spread ** 2])
        self._coefficients = chain_coefficients(self.system)

    @property
    def remaining(self) -> float:
        """V_hat: the estimated volume in the tank, m^3."""
        return self.volume - self.poured

    def predict(self, q_bar: tuple[float, float, float],
                q_bar_dot: tuple[float, float, float], dt: float) -> None:
        """Advance the observer and the flow by one control period ``dt`` (s)."""
        if dt <= 0.0:
            return
        previous = self._previous_rates
        self._previous_rates = tuple(q_bar_dot)
        self._refresh(dt)
        q = np.array([q_bar[0], q_bar[1], q_bar[2], self.liquid_angle])
        rates = np.array([q_bar_dot[0], q_bar_dot[1], q_bar_dot[2], self.liquid_rate])
        actuated = (np.zeros(3) if previous is None
                    else (np.asarray(q_bar_dot) - np.asarray(previous)) / dt)
        acceleration = float(liquid_acceleration(q, rates, actuated, self._coefficients))
        self.liquid_rate += acceleration * dt  # semi-implicit Euler
        self.liquid_angle += self.liquid_rate * dt
        eta = self.liquid_angle - q_bar[2]
        unit_rate = outflow_rate(max(self.remaining, 0.0), eta, self.system)
        self.flow_rate = self.discharge_scale * unit_rate
        self.poured += self.flow_rate * dt
        if self.noise is not None:
            transition = np.array([[1.0, unit_rate * dt], [0.0, 1.0]])
            drift = np.diag([self.noise.volume_drift ** 2, self.noise.scale_drift ** 2]) * dt
            self._covariance = transition @ self._covariance @ transition.T + drift

    def correct(self, weight: float) -> None:
        """Fuse one load-cell sample ``weight`` (N, tank plus liquid along gravity)."""
        if self.noise is None or not (math.isfinite(weight) and math.isfinite(self.tare)):
            return
        per_volume = self.system.liquid_density * self.system.g
        measured = (self.tare - weight) / per_volume
        variance = (self.noise.weight / per_volume) ** 2
        p = self._covariance
        innovation = measured - self.poured
        gain = p[:, 0] / (p[0, 0] + variance)
        self.poured += gain[0] * innovation
        self.discharge_scale = min(max(self.discharge_scale + gain[1] * innovation, 0.5), 1.5)
        self._covariance = p - np.outer(gain, p[0])

    def _refresh(self, dt: float) -> None:
        """Let the observer's pendulum follow V_hat every MODEL_REFRESH s."""
        self._since_refresh += dt
        if self._since_refresh >= MODEL_REFRESH and self.remaining > 0.0:
            self._since_refresh = 0.0
            self._coefficients = chain_coefficients(system_at_volume(self.system,
                                                                     self.remaining))
            self.model_changed = True

    @property
    def coefficients(self) -> ChainCoefficients:
        """Eq. (1)'s coefficients of the model at V_hat (refreshed every MODEL_REFRESH s)."""
        return self._coefficients


__all__ = ['LoadCellNoise', 'MODEL_REFRESH', 'VolumeEstimator']
