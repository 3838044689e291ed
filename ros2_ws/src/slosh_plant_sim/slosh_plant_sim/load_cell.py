"""The plant's optional load cell: the weight of tank plus liquid, with Gaussian noise (no ROS).

A pouring machine weighs what it pours (docs/OUTPOURING.md): the cell under the tank reads the
static weight along gravity, ``(m_t + rho V) g`` (N). The dynamic forces (the tank's and the
liquid's accelerations, the jet's momentum) are neglected, so the reading is what the cell
shows once the tank is still. The noise is white and Gaussian, with standard deviation
``noise`` times the full-tank weight ``(m_t + rho R W h_t) g``, drawn from a generator seeded
with ``seed`` so that a run is reproducible. The weights are ``slosh_model.outpouring``'s
:func:`~slosh_model.liquid.static_weight` and
:func:`~slosh_model.liquid.full_tank_weight`, which the controller uses too.
"""

from __future__ import annotations

import math

import numpy as np

from slosh_model.liquid import full_tank_weight, static_weight
from slosh_model.parameters import PouringSystem


class LoadCell:
    """A weighing cell under the tank.

    Parameters
    ----------
    system : PouringSystem — m_t, rho, g and the tank's size (the full scale).
    noise : float — standard deviation as a fraction of the full-tank weight (>= 0).
    seed : int — seed of the noise generator.
    """

    def __init__(self, system: PouringSystem, noise: float, seed: int) -> None:
        self._system = system
        self._generator = np.random.default_rng(seed)
        self.noise = noise

    @property
    def noise(self) -> float:
        """Standard deviation as a fraction of the full-tank weight."""
        return self._noise

    @noise.setter
    def noise(self, value: float) -> None:
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f'load cell noise must be finite and >= 0, got {value!r}')
        self._noise = float(value)
        self._noise_std = self._noise * full_tank_weight(self._system)

    def use(self, system: PouringSystem) -> None:
        """Weigh another tank and liquid from now on (a reset with another description)."""
        self._system = system
        self.noise = self._noise

    def reading(self, volume: float) -> float:
        """One noisy reading of the weight with the volume V in the tank, N."""
        weight = static_weight(self._system, volume)
        if self._noise_std == 0.0:
            return weight
        return weight + self._noise_std * float(self._generator.standard_normal())
