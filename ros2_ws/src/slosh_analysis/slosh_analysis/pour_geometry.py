"""Where the arm, the tank and the liquid are, in the vertical plane, for drawings.

The conventions of docs/CONVENTIONS.md: x horizontal away from the base, y up, angles
counter-clockwise; ``q_t`` is the tank axis from the vertical and ``q_p`` the free surface from
the horizontal, ``eta = q_p - q_t``. The tank hangs from its center of rotation (the grasp
point, at the end of link 2); the free surface at rest lies ``l_t`` below it on the tank axis,
the bottom ``h_s`` below the surface, the rim ``h_t`` above the bottom; the walls stand
``R / 2`` either side of the axis. The drawn surface is the straight line through the surface
centre at ``eta`` to the bottom, clipped at the rim: it reaches the rim exactly when
``|eta| = eta_c`` (eq. (7)). The animation (:mod:`slosh_analysis.animation`) and the 3D scene
(:mod:`slosh_analysis.scene`) both draw from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slosh_model.parameters import PouringSystem

__all__ = ['PourPose', 'margin_color', 'pose']

CALM_RGB = (0.12, 0.47, 0.85)
"""Liquid far from its limit (|eta| = 0)."""
WARNING_RGB = (1.0, 0.65, 0.0)
"""Liquid at |eta| just below eta_c."""
SPILL_RGB = (0.9, 0.0, 0.0)
"""Liquid at or beyond eta_c: spilling."""


def margin_color(eta_ratio: float) -> tuple[float, float, float]:
    """Return the liquid's RGB for ``|eta| / eta_c``: blue to amber below 1, red from 1 on."""
    ratio = abs(float(eta_ratio))
    if not ratio < 1.0:
        return SPILL_RGB
    return tuple(c + (w - c) * ratio ** 2 for c, w in zip(CALM_RGB, WARNING_RGB))


@dataclass(frozen=True)
class PourPose:
    """The drawable points of one instant, world (x, y) in m."""

    base: np.ndarray
    elbow: np.ndarray
    grasp: np.ndarray
    tank: np.ndarray
    """(4, 2) rim left, bottom left, bottom right, rim right (left/right along +w)."""
    liquid: np.ndarray
    """(4, 2) bottom left, bottom right, surface at the right wall, surface at the left wall."""
    up: np.ndarray
    """Unit tank axis, bottom to rim: (-sin q_t, cos q_t)."""
    across: np.ndarray
    """Unit vector along the bottom: (cos q_t, sin q_t)."""


def pose(q1: float, q2: float, q_t: float, eta: float, system: PouringSystem) -> PourPose:
    """Return the arm links, the tank outline and the liquid polygon at one instant.

    Parameters
    ----------
    q1, q2 : float
        Link angles, rad (``q2`` relative to link 1).
    q_t : float
        Absolute tank angle from the vertical, rad.
    eta : float
        Free surface against the tank bottom, rad.
    system : PouringSystem
        l1, l2, R, h_t, h_s, l_t of the description.
    """
    base = np.zeros(2)
    elbow = system.l1 * np.array([np.cos(q1), np.sin(q1)])
    grasp = elbow + system.l2 * np.array([np.cos(q1 + q2), np.sin(q1 + q2)])
    up = np.array([-np.sin(q_t), np.cos(q_t)])
    across = np.array([np.cos(q_t), np.sin(q_t)])
    half = system.R / 2.0
    surface = grasp - system.l_t * up
    rim = system.h_t - system.h_s
    """Height of the rim above the surface at rest, along the axis."""

    def at(s: float, z: float) -> np.ndarray:
        return surface + s * across + z * up

    tank = np.array([at(-half, rim), at(-half, -system.h_s), at(half, -system.h_s),
                     at(half, rim)])
    rise = float(np.clip(half * np.tan(np.clip(eta, -1.5, 1.5)), -system.h_s, rim))
    fall = float(np.clip(-half * np.tan(np.clip(eta, -1.5, 1.5)), -system.h_s, rim))
    liquid = np.array([at(-half, -system.h_s), at(half, -system.h_s), at(half, rise),
                       at(-half, fall)])
    return PourPose(base=base, elbow=elbow, grasp=grasp, tank=tank, liquid=liquid, up=up,
                    across=across)
