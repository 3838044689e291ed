"""Phase II: the outflow over a rim and the liquid parameters that follow the volume.

The model of docs/OUTPOURING.md, written once. The scalar functions are compiled (numba) so
that the plant's RK4 kernel integrates the volume with the other states; the same functions
are called from Python. Symbols: ``V`` volume (m^3), ``eta = q_p - q_t`` the free surface's
angle to the tank bottom, ``R`` the wall distance, ``W`` the tank depth (``tank_depth``),
``h_t`` the rim height, ``C_d`` the discharge coefficient.
"""

from __future__ import annotations

import math

from numba import njit
from scipy.optimize import brentq

from slosh_model.parameters import PouringSystem, critical_angle, pendulum_length

WEIR_FACTOR = 2.0 / 3.0
"""The 2/3 of the sharp-crested weir, Q = C_d W (2/3) sqrt(2 g) h^(3/2)."""


BRACKET_STEP = 0.02
"""rad: the step in |eta| that brackets the flow model's inverse."""


@njit(cache=True)
def rim_surface_height(volume: float, abs_eta: float, wall_distance: float,
                       depth: float) -> float:
    """s_lip: the free surface's height above the bottom at the lowered wall (m).

    Both walls wet (``A/R >= (R/2) tan|eta|``): ``s_lip = A/R + (R/2) tan|eta|``; bottom
    exposed: ``s_lip = sqrt(2 A tan|eta|)``, with ``A = V/W``.
    """
    area = volume / depth
    slope = math.tan(abs_eta)
    if area / wall_distance >= 0.5 * wall_distance * slope:
        return area / wall_distance + 0.5 * wall_distance * slope
    return math.sqrt(2.0 * area * slope)


@njit(cache=True)
def head_over_rim(volume: float, eta: float, wall_distance: float, depth: float,
                  rim_height: float) -> float:
    """Return h = max(0, s_lip - h_t) cos(eta), the head above the rim normal to the surface.

    The normal head falls to 0 as |eta| -> pi/2; past it (a tumbling tank, outside the weir
    model) the head stays 0 instead of turning negative.
    """
    normal = math.cos(eta)
    if normal <= 0.0:
        return 0.0
    excess = rim_surface_height(volume, abs(eta), wall_distance, depth) - rim_height
    return max(0.0, excess) * normal


@njit(cache=True)
def weir_rate(head: float, depth: float, discharge_coefficient: float,
              gravity: float) -> float:
    """Q = C_d W (2/3) sqrt(2 g) h^(3/2), the outflow of a sharp-crested weir (m^3/s)."""
    return (discharge_coefficient * depth * WEIR_FACTOR * math.sqrt(2.0 * gravity)
            * head ** 1.5)


@njit(cache=True)
def outflow_rate_scalar(volume: float, eta: float, wall_distance: float, depth: float,
                        rim_height: float, discharge_coefficient: float,
                        gravity: float) -> float:
    """Q(V, eta) over the rim the surface is higher at (m^3/s); dV/dt = -Q."""
    if volume <= 0.0:
        return 0.0
    head = head_over_rim(volume, eta, wall_distance, depth, rim_height)
    return weir_rate(head, depth, discharge_coefficient, gravity)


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


def rest_volume(system: PouringSystem) -> float:
    """V0 = R W h_s: the description's liquid volume (m^3)."""
    return system.R * system.tank_depth * system.h_s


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


def upright_level(volume: float, system: PouringSystem) -> float:
    """h_s(V) = V / (R W): the mean level of the volume with the tank upright (m)."""
    return volume / (system.R * system.tank_depth)


def head(volume: float, eta: float, system: PouringSystem) -> float:
    """Return the head above the rim at volume V and surface angle eta (m)."""
    return head_over_rim(volume, eta, system.R, system.tank_depth, system.h_t)


def outflow_rate(volume: float, eta: float, system: PouringSystem) -> float:
    """Q(V, eta) of docs/OUTPOURING.md (m^3/s)."""
    return outflow_rate_scalar(volume, eta, system.R, system.tank_depth, system.h_t,
                               system.discharge_coefficient, system.g)


def head_for_rate(rate: float, system: PouringSystem) -> float:
    """Invert the weir: the head that makes the outflow ``rate`` (m)."""
    unit = weir_rate(1.0, system.tank_depth, system.discharge_coefficient, system.g)
    return (rate / unit) ** (2.0 / 3.0)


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


def onset_angle(volume: float, system: PouringSystem) -> float:
    """|eta| at which the volume V reaches the rim (s_lip = h_t): the flow's onset (rad).

    Both walls wet (h_s(V) >= h_t / 2) it is eq. (7) at h_s(V); with the bottom exposed,
    ``tan|eta| = h_t^2 / (2 A)``.
    """
    check_volume(volume, system)
    level = upright_level(volume, system)
    if level >= 0.5 * system.h_t:
        return critical_angle(system.h_t, level, system.R)
    return math.atan(system.h_t ** 2 / (2.0 * volume / system.tank_depth))


def surface_angle_for_rate(volume: float, rate: float, system: PouringSystem) -> float:
    """|eta| at which the volume V flows out at ``rate`` (m^3/s): the flow model's inverse.

    The head grows with |eta| from :func:`onset_angle` (zero head) until the cos(eta) of the
    normal head wins near pi/2; the root is the first crossing, bracketed in steps.
    """
    if rate < 0.0 or not math.isfinite(rate):
        raise ValueError(f'rate must be finite and >= 0, got {rate!r}')
    onset = onset_angle(volume, system)
    if rate == 0.0:
        return onset
    target = head_for_rate(rate, system)
    lower = onset
    while head(volume, lower + BRACKET_STEP, system) < target:
        lower += BRACKET_STEP
        if lower + BRACKET_STEP >= 0.5 * math.pi:
            raise ValueError(f'rate {rate!r} m^3/s is beyond what volume {volume!r} m^3 '
                             'can give')
    return brentq(lambda eta: head(volume, eta, system) - target, lower,
                  lower + BRACKET_STEP, xtol=1e-14)
