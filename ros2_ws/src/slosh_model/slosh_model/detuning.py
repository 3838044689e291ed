"""Detuned plants: Table I with relative errors in the liquid level, the viscosity, the tank mass.

A real robot's model is never exact. The offline studies (the tuner's verification, the Monte
Carlo study) simulate the nonlinear plant with these errors while the controller keeps the
nominal model.
"""

from __future__ import annotations

from slosh_model.parameters import PouringSystem


def detuned_plant(system: PouringSystem, liquid_level: float = 0.0, viscosity: float = 0.0,
                  tank_mass: float = 0.0) -> PouringSystem:
    """Return ``system`` with relative changes of h_s (eq. (2) l_p, scaled m_p), c and m_t."""
    plant = system.with_liquid_level(system.h_s * (1.0 + liquid_level))
    return plant.replace(c=system.c * (1.0 + viscosity), m_t=system.m_t * (1.0 + tank_mass))
