"""The liquid: its level and volume, and the parameters that follow them.

The tank holds ``V = R W h_s`` of liquid (``W`` the tank depth, ``tank_depth``). The liquid's
parameters of Table I follow the rest level h_s (:func:`at_liquid_level`) or the volume left
after a pour (:func:`at_volume`, docs/OUTPOURING.md): the pendulum's mass m_p, pivot l_t (and
l_ct) and length l_p of eq. (2), and the critical angle eta_c of eq. (7). The flow over the rim
is :mod:`slosh_model.outpouring`'s; the description that gives the rest level,
:mod:`slosh_model.description`'s.
"""

from __future__ import annotations

import math
from dataclasses import replace

from numba import njit

from slosh_model.parameters import (
    DescriptionError,
    ModelConfig,
    PouringSystem,
    critical_angle,
    pendulum_length,
)


def rest_volume(system: PouringSystem) -> float:
    """V0 = R W h_s: the description's liquid volume (m^3)."""
    return system.R * system.tank_depth * system.h_s


def upright_level(volume: float, system: PouringSystem) -> float:
    """h_s(V) = V / (R W): the mean level of the volume with the tank upright (m)."""
    return volume / (system.R * system.tank_depth)


def full_volume(system: PouringSystem) -> float:
    """R W h_t: the tank's volume up to the rim (m^3)."""
    return system.R * system.tank_depth * system.h_t


def static_weight(system: PouringSystem, volume: float) -> float:
    """(m_t + rho V) g: the weight of the tank and the volume V of liquid in it (N).

    What a load cell under the tank reads once the tank is still (docs/OUTPOURING.md): the
    plant's cell (``slosh_plant_sim.load_cell``), the offline loop's, and the controller's
    full scale of the cell's noise (:func:`full_tank_weight`).
    """
    return (system.m_t + system.liquid_density * volume) * system.g


def full_tank_weight(system: PouringSystem) -> float:
    """Return the weight with the tank filled to the rim (V = R W h_t), a cell's full scale, N."""
    return static_weight(system, full_volume(system))


def check_volume(volume: float, system: PouringSystem) -> None:
    """Raise ValueError unless 0 < V < R W h_t (liquid left, below the rim upright)."""
    full = full_volume(system)
    if not (math.isfinite(volume) and 0.0 < volume < full):
        raise ValueError(f'volume must lie in (0, R W h_t = {full:.6g}) m^3, got {volume!r}')


def system_at_volume(system: PouringSystem, volume: float) -> PouringSystem:
    """``system`` with its liquid at volume V: h_s, m_p, l_t, l_ct and l_p follow V.

    The tank's own center of mass stays where it is (``l_t + l_ct`` constant).
    """
    check_volume(volume, system)
    v0 = rest_volume(system)
    if volume == v0:
        return system
    m_p, l_t, l_p = liquid_segment(volume, v0, system.m_p, system.l_p, system.l_t,
                                   system.R, system.tank_depth)
    return system.replace(h_s=upright_level(volume, system), m_p=m_p, l_p=l_p, l_t=l_t,
                          l_ct=system.l_ct - (l_t - system.l_t))


def critical_angle_at_volume(system: PouringSystem, design_critical_angle: float,
                             volume: float) -> float:
    """eta_c(V): eq. (7) at h_s(V) plus the design's offset from eq. (7) at h_s0 (rad)."""
    offset = design_critical_angle - critical_angle(system.h_t, system.h_s, system.R)
    return critical_angle(system.h_t, upright_level(volume, system), system.R) + offset


@njit(cache=True)
def liquid_segment(volume: float, rest_volume: float, rest_mass: float,
                   rest_pendulum_length: float, rest_pivot: float, wall_distance: float,
                   depth: float) -> tuple[float, float, float]:
    """(m_p, l_t, l_p) at the volume V: the pendulum's mass, pivot and length.

    ``m_p = rho V`` (written ``m_p0 V / V0``), ``l_t = l_t0 + (h_s0 - h_s(V))`` (the pivot
    rides the free surface), ``l_p = l_p0 l(h_s(V)) / l(h_s0)`` with eq. (2)'s pendulum length
    ``l(h)`` (:func:`~slosh_model.parameters.pendulum_length`; the ratio is free of g).
    """
    rest_level = rest_volume / (wall_distance * depth)
    level = volume / (wall_distance * depth)
    length_ratio = (pendulum_length(level, wall_distance, 1.0)
                    / pendulum_length(rest_level, wall_distance, 1.0))
    return (rest_mass * volume / rest_volume, rest_pivot + (rest_level - level),
            rest_pendulum_length * length_ratio)


def liquid_mass(density: float, wall_distance: float, depth: float, level: float) -> float:
    """m_p = rho R W h_s: the liquid of a rectangular tank at rest (kg).

    Examples
    --------
    >>> round(liquid_mass(1000.0, 0.14, 0.14, 0.14), 6)
    2.744
    """
    return density * wall_distance * depth * level


def at_liquid_level(config: ModelConfig, liquid_level: float) -> ModelConfig:
    """``config`` at another rest level h_s: m_p, l_p and eta_c recomputed.

    m_p scales with the level (m_p = rho R W h_s); l_p scales by the ratio of eq. (2)'s
    lengths and eta_c moves by eq. (7)'s difference, so a value the file gave at its own level
    keeps its offset from the equation, and a derived value is the equation's. Torque and
    motor limits, i_m, gains and paths are the robot's and stay (derived ones as the file's
    level gave them).

    Raises
    ------
    DescriptionError
        ``liquid_level`` outside (0, h_t), or one that leaves no margin to the rim.
    """
    system = config.system
    if not (math.isfinite(liquid_level) and 0.0 < liquid_level < system.h_t):
        raise DescriptionError('liquid_level', f'must lie in (0, h_t = {system.h_t:g}) m, '
                               f'got {liquid_level!r}')
    if liquid_level == system.h_s:
        return config
    leveled = system.with_liquid_level(liquid_level)
    result = _with_liquid(config, leveled, rest_volume(leveled))
    eta_c = result.design.critical_angle
    if eta_c <= 0.0:
        raise DescriptionError('liquid_level', f'{liquid_level!r} m leaves eta_c = '
                               f'{eta_c:.4g} rad: no margin to the rim')
    return result


def at_volume(config: ModelConfig, volume: float) -> ModelConfig:
    """``config`` with ``volume`` V of liquid left (a pour's end state): eta_c(V).

    The twin of :func:`at_liquid_level` for a tilted tank that poured: the liquid's parameters
    follow V (:func:`system_at_volume`, docs/OUTPOURING.md) and eta_c
    moves by eq. (7)'s difference. The controller's model after a pour and the tuner's
    ``volume[]`` request both use it.

    Raises
    ------
    ValueError
        ``volume`` outside (0, the rest volume].
    """
    check_volume(volume, config.system)
    return _with_liquid(config, system_at_volume(config.system, volume), volume)


def _with_liquid(config: ModelConfig, system: PouringSystem, volume: float) -> ModelConfig:
    """``config`` with ``system`` (holding ``volume``) and eta_c moved to that volume."""
    eta_c = critical_angle_at_volume(config.system, config.design.critical_angle, volume)
    return replace(config, system=system, design=replace(config.design, critical_angle=eta_c))
