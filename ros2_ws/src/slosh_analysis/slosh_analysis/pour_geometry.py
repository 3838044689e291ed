"""Where the arm, the tank and the liquid are, in the vertical plane, for drawings.

The conventions of docs/CONVENTIONS.md: x horizontal away from the base, y up, angles
counter-clockwise; ``q_t`` is the tank axis from the vertical and ``q_p`` the free surface from
the horizontal, ``eta = q_p - q_t``. The tank hangs from its center of rotation (the grasp
point, at the end of link 2); the description's free surface at rest lies ``l_t`` below it on
the tank axis, the bottom ``h_s`` below that surface, the rim ``h_t`` above the bottom; the
walls stand ``R / 2`` either side of the axis. The liquid at volume ``V`` (default the
description's, ``R W h_s``) is the cross-section under a straight surface at ``eta`` to the
bottom whose height at the wall it rises to is docs/OUTPOURING.md's ``s_lip``
(:func:`slosh_model.outpouring.rim_surface_height`), clipped at the rim and the bottom: at
the description's volume it reaches the rim exactly when ``|eta|`` is eq. (7)'s angle. Over
that rim, while liquid flows out, :func:`stream` draws the falling jet. The animation
(:mod:`slosh_analysis.animation`) and the 3D scene (:mod:`slosh_analysis.scene`) both draw
from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slosh_model.liquid import rest_volume
from slosh_model.outpouring import rim_surface_height
from slosh_model.parameters import PouringSystem

__all__ = ['STREAM_DROP', 'STREAM_POINTS', 'PourPose', 'margin_color', 'pose', 'stream']

STREAM_DROP = 0.15
"""m: how far below the rim the drawn jet falls."""
STREAM_POINTS = 12
"""Points of the drawn jet."""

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
    """(6, 2) a convex polygon: the wet bottom's left and right ends, the surface at the right
    wall, two points along it (where it meets the bottom or the rim, else repeats), the
    surface at the left wall (or where it meets the bottom)."""
    up: np.ndarray
    """Unit tank axis, bottom to rim: (-sin q_t, cos q_t)."""
    across: np.ndarray
    """Unit vector along the bottom: (cos q_t, sin q_t)."""
    lip: np.ndarray
    """The rim of the wall the surface rises to (where liquid leaves), world (x, y)."""
    outward: np.ndarray
    """Unit vector along the bottom out through that wall."""


def _section(volume: float, eta: float, system: PouringSystem) -> np.ndarray:
    """Return the liquid's cross-section, (6, 2) points (x along the bottom, height above it).

    The surface is the line at ``eta`` to the bottom through ``s_lip`` at the wall it rises
    to (+R/2 for eta > 0), clipped to [0, h_t]; the section is the convex polygon under it
    over the wet part of the bottom: its two bottom corners, then the surface at four
    breakpoints right to left (the walls, and where it crosses the bottom and the rim;
    repeated points where it does not).
    """
    half = system.R / 2.0
    side = 1.0 if eta >= 0.0 else -1.0
    slope = np.tan(min(abs(eta), 1.5))
    lip = rim_surface_height(max(volume, 0.0), min(abs(eta), 1.5), system.R,
                             system.tank_depth)

    def crossing(level: float) -> float:
        if slope == 0.0:
            return -side * half if level < lip else side * half
        return float(np.clip(side * (half - (lip - level) / slope), -half, half))

    dry = crossing(0.0)
    wet = (dry, half) if side > 0.0 else (-half, dry)
    x = np.clip([half, *sorted((dry, crossing(system.h_t)), reverse=True), -half], *wet)
    height = np.clip(lip - (half - side * x) * slope, 0.0, system.h_t)
    return np.array([(wet[0], 0.0), (wet[1], 0.0), *zip(x, height)])


def pose(q1: float, q2: float, q_t: float, eta: float, system: PouringSystem,
         volume: float | None = None) -> PourPose:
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
        l1, l2, R, h_t, h_s, l_t, tank_depth of the description.
    volume : float, optional
        Liquid in the tank, m^3 (default, or NaN: the description's R W h_s).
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
    if volume is None or not np.isfinite(volume):
        volume = rest_volume(system)
    liquid = np.array([at(x, height - system.h_s)
                       for x, height in _section(float(volume), float(eta), system)])
    side = 1.0 if eta >= 0.0 else -1.0
    return PourPose(base=base, elbow=elbow, grasp=grasp, tank=tank, liquid=liquid, up=up,
                    across=across, lip=at(side * half, rim), outward=side * across)


def stream(at: PourPose, head: float, gravity: float) -> np.ndarray:
    """Return the jet over the lip, (STREAM_POINTS, 2) world points; empty without head.

    Drawn as a free fall from the lip, leaving along the bottom at ``sqrt(2 g h)`` (a
    picture, not the flow model), until it is :data:`STREAM_DROP` below the rim.
    """
    if not (np.isfinite(head) and head > 0.0):
        return np.empty((0, 2))
    speed = np.sqrt(2.0 * gravity * head) * at.outward
    drop_time = (speed[1] + np.sqrt(speed[1] ** 2 + 2.0 * gravity * STREAM_DROP)) / gravity
    s = np.linspace(0.0, drop_time, STREAM_POINTS)[:, None]
    return at.lip + speed * s + np.array([0.0, -0.5 * gravity]) * s ** 2
