"""Phase II: the outflow over a rim.

The model of docs/OUTPOURING.md, written once (the liquid parameters that follow the volume:
:mod:`slosh_model.liquid`). The scalar functions are compiled (numba) so
that the plant's RK4 kernel integrates the volume with the other states; the same functions
are called from Python. Symbols: ``V`` volume (m^3), ``eta = q_p - q_t`` the free surface's
angle to the tank bottom, ``R`` the wall distance, ``W`` the tank depth (``tank_depth``),
``h_t`` the rim height, ``C_d`` the discharge coefficient.
"""

from __future__ import annotations

import math

from numba import njit
from scipy.optimize import brentq

from slosh_model.liquid import check_volume, upright_level
from slosh_model.parameters import PouringSystem, critical_angle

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
