"""The spill criteria: constraints (8) and (9) of Section III.

- (8): ``|eta| <= eta_c`` with ``eta = q_p - q_t``, the free surface against the tank bottom;
- (9): ``|q_t| <= eta_c``, the tank angle itself.
"""

from __future__ import annotations

import numpy as np

SETTLING_BAND_FRACTION = 0.02
"""Settling band of eta: 2 % of eta_c (docs/CONVENTIONS.md)."""


def surface_tank_angle(q: np.ndarray) -> np.ndarray:
    """Angle eta = q_p - q_t of the free surface against the tank bottom, rad.

    ``q`` has shape (..., 4).
    """
    return q[..., 3] - q[..., 2]


def eta_margin(q: np.ndarray, critical_angle: float) -> np.ndarray:
    """Margin of constraint (8), eta_c - |eta|; negative while liquid spills, rad."""
    return critical_angle - np.abs(surface_tank_angle(q))


def tank_margin(q: np.ndarray, critical_angle: float) -> np.ndarray:
    """Margin of constraint (9), eta_c - |q_t|, rad."""
    return critical_angle - np.abs(q[..., 2])


def is_spilling(q: np.ndarray, critical_angle: float) -> np.ndarray:
    """Tell where |eta| > eta_c: liquid outpours (constraint (8) violated)."""
    return eta_margin(q, critical_angle) < 0.0


def max_abs_once_within(signal: np.ndarray, bound: float) -> np.ndarray:
    """Max ``|signal|`` from its first sample with ``|signal| <= bound`` on, along the last axis.

    A phase that starts past a bound (the backward tilt from the pouring angle, where the
    liquid is still at the rim, docs/OUTPOURING.md) holds it once it came within: this is
    the figure to compare with the bound. A signal never within gives its max ``|signal|``.
    """
    magnitude = np.abs(np.asarray(signal, dtype=float))
    within = magnitude <= bound
    first = np.argmax(within, axis=-1)
    after = np.arange(magnitude.shape[-1]) >= first[..., None]
    return np.where(within.any(axis=-1), np.max(np.where(after, magnitude, 0.0), axis=-1),
                    np.max(magnitude, axis=-1))


def settling_time(t: np.ndarray, signal: np.ndarray, final_value: np.ndarray | float,
                  band: float) -> np.ndarray:
    """Settling time: the last time that ``|signal(t) - final_value| > band`` (CONVENTIONS.md).

    Parameters
    ----------
    t : (n,) array, s — sample times.
    signal : (..., n) array — e.g. eta.
    final_value : float or (...) array — the signal's value at t = inf.
    band : float — e.g. 0.02 eta_c.

    Returns
    -------
    (...) array, s: ``t[0]`` if never outside the band, ``inf`` if outside at the horizon.
    """
    outside = np.abs(signal - np.asarray(final_value)[..., None]) > band
    last_outside = outside.shape[-1] - 1 - np.argmax(outside[..., ::-1], axis=-1)
    settled = np.where(outside.any(axis=-1), t[last_outside], t[0])
    return np.where(outside[..., -1], np.inf, settled)


class ConstraintMargins:
    """Margins of constraints (8), (9) and the torque limits, from a run's maxima.

    A mixin for result dataclasses with the fields ``max_abs_eta``, ``max_abs_tank_angle``
    (...), ``max_abs_generalized_force`` (..., 3), ``critical_angle`` and ``torque_limits``
    (3,). (In Section III's list for the linear model these are (c), (d) and (e).)
    """

    max_abs_eta: np.ndarray
    max_abs_tank_angle: np.ndarray
    max_abs_generalized_force: np.ndarray
    critical_angle: float
    torque_limits: np.ndarray

    @property
    def eta_margin(self) -> np.ndarray:
        """eta_c - max |eta|: constraint (8), rad."""
        return self.critical_angle - self.max_abs_eta

    @property
    def tank_margin(self) -> np.ndarray:
        """eta_c - max |q_t|: constraint (9), rad."""
        return self.critical_angle - self.max_abs_tank_angle

    @property
    def torque_margin(self) -> np.ndarray:
        """u_p,i - max |u_i|, (..., 3) N m."""
        return self.torque_limits - self.max_abs_generalized_force

    @property
    def constraints_held(self) -> np.ndarray:
        """(8), (9) and the torque limits all held."""
        return ((self.eta_margin >= 0.0) & (self.tank_margin >= 0.0)
                & np.all(self.torque_margin >= 0.0, axis=-1))
