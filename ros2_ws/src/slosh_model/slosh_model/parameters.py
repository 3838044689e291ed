"""Table I, the paper's design constants, and eqs. (2) and (7).

Everything physical is loaded from a pouring-system description: by default
``pouring_system.yaml`` next to this module (Table I), or any file of the same schema
(:func:`slosh_model.description.load_config` reads it, validates it and derives what is left
out).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from numba import njit

PARAMETER_FILE = 'pouring_system.yaml'


def parameter_file_path() -> Path:
    """Path of the YAML file that holds Table I and the paper's constants."""
    return Path(str(resources.files('slosh_model').joinpath(PARAMETER_FILE)))


SYSTEMS_DIRECTORY = ('config', 'systems')
"""Shipped descriptions of other pouring systems: ``config/systems/<name>.yaml`` here."""


def _systems_directory() -> Path:
    return Path(str(resources.files('slosh_model').joinpath(*SYSTEMS_DIRECTORY)))


def shipped_systems() -> tuple[str, ...]:
    """Names of the shipped descriptions (``config/systems/<name>.yaml``), sorted."""
    return tuple(sorted(path.stem for path in _systems_directory().glob('*.yaml')))


def system_file_path(name_or_path: str | Path) -> Path:
    """Path of a description: a file path as given, or the name of a shipped system."""
    text = str(name_or_path)
    if text in shipped_systems():
        return _systems_directory() / f'{text}.yaml'
    return Path(text)


class DescriptionError(ValueError):
    """A description that cannot be used: ``key`` is the dotted key, ``reason`` says why."""

    def __init__(self, key: str, reason: str) -> None:
        """Build the message ``'<key>: <reason>'``."""
        super().__init__(f'{key}: {reason}')
        self.key = key
        self.reason = reason


def critical_angle(tank_height: float, liquid_level: float, wall_distance: float) -> float:
    r"""Critical angle eta_c of eq. (7): the free surface reaches the rim.

    .. math:: \eta_c = \tan^{-1}\left(\frac{2 (h_t - h_s)}{R}\right)

    Parameters
    ----------
    tank_height : float, m — h_t.
    liquid_level : float, m — h_s at rest.
    wall_distance : float, m — R.

    Returns
    -------
    float, rad.

    Examples
    --------
    >>> round(critical_angle(0.17, 0.14, 0.14), 4)
    0.4049
    """
    return math.atan(2.0 * (tank_height - liquid_level) / wall_distance)


@njit(cache=True)
def natural_frequency(liquid_level: float, wall_distance: float, gravity: float) -> float:
    r"""First sloshing mode's natural frequency f_s of eq. (2), in Hz.

    .. math:: f_s = \frac{1}{2\pi}\sqrt{\frac{g\pi}{R}\tanh\frac{\pi h_s}{R}}

    Examples
    --------
    >>> round(natural_frequency(0.14, 0.14, 9.81), 4)
    2.357
    """
    omega_squared = gravity * math.pi / wall_distance * math.tanh(math.pi * liquid_level
                                                                  / wall_distance)
    return math.sqrt(omega_squared) / (2.0 * math.pi)


@njit(cache=True)
def pendulum_length(liquid_level: float, wall_distance: float, gravity: float) -> float:
    """Equivalent pendulum length l_p = g / (4 pi^2 f_s^2), with f_s from eq. (2).

    Examples
    --------
    >>> round(pendulum_length(0.14, 0.14, 9.81), 4)
    0.0447
    """
    frequency = natural_frequency(liquid_level, wall_distance, gravity)
    return gravity / (4.0 * math.pi ** 2 * frequency ** 2)


SIGNED_FIELDS = frozenset({'l_ct', 'dc1', 'dc2'})
"""Fields that may be negative: l_ct, the pivot-to-tank-CM offset, changes sign when a low
volume lowers the pendulum's pivot (the free surface) below the tank's own center of mass
(:func:`slosh_model.liquid.system_at_volume`); dc1 and dc2, a link's center of mass across
its axis, lie on either side of it."""


@dataclass(frozen=True)
class PouringSystem:
    """Table I: the physical parameters of the liquid transfer structure (SI units).

    Symbols are the paper's. Inertias are about each body's center of mass.
    """

    m1: float
    m2: float
    l1: float
    l2: float
    I1: float
    I2: float
    lc1: float
    lc2: float
    m_t: float
    l_t: float
    l_ct: float
    I_t: float
    R: float
    h_t: float
    h_s: float
    m_p: float
    l_p: float
    c: float
    g: float
    tank_depth: float
    """W, m: the tank's inner size perpendicular to the tilting plane."""
    liquid_density: float
    """rho, kg/m^3."""
    discharge_coefficient: float
    """C_d of the outflow over the rim (docs/OUTPOURING.md)."""
    dc1: float = 0.0
    """m: link 1's center of mass across its axis, counter-clockwise positive (docs/DYNAMICS.md);
    ``lc1`` is its distance along the axis. 0 puts it on the axis, as Table I does."""
    dc2: float = 0.0
    """m: link 2's center of mass across its axis, counter-clockwise positive."""

    def __post_init__(self) -> None:
        """Reject non-finite or non-physical values, naming the field."""
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not math.isfinite(value):
                raise ValueError(f'PouringSystem.{field.name} must be finite, got {value!r}')
            if value < 0.0 and field.name not in SIGNED_FIELDS:
                raise ValueError(f'PouringSystem.{field.name} must be >= 0, got {value!r}')

    def replace(self, **changes: float) -> PouringSystem:
        """Return a copy with some parameters changed (e.g. ``m_p=0.0``)."""
        return dataclasses.replace(self, **changes)

    def with_liquid_level(self, liquid_level: float) -> PouringSystem:
        """Copy with another liquid level h_s, scaling m_p and l_p consistently.

        The liquid mass scales with the level. The pendulum length is scaled by the ratio of
        eq. (2)'s lengths, so the nominal level keeps Table I's l_p.
        """
        if not (math.isfinite(liquid_level) and 0.0 < liquid_level < self.h_t):
            raise ValueError(f'liquid_level must lie in (0, h_t={self.h_t}), got {liquid_level}')
        length_ratio = (pendulum_length(liquid_level, self.R, self.g)
                        / pendulum_length(self.h_s, self.R, self.g))
        return dataclasses.replace(self, h_s=liquid_level,
                                   m_p=self.m_p * liquid_level / self.h_s,
                                   l_p=self.l_p * length_ratio)

    @property
    def critical_angle_eq7(self) -> float:
        """eta_c computed from eq. (7) with this table's h_t, h_s and R (rad)."""
        return critical_angle(self.h_t, self.h_s, self.R)

    @property
    def pendulum_length_eq2(self) -> float:
        """l_p computed from eq. (2) with this table's h_s, R and g (m)."""
        return pendulum_length(self.h_s, self.R, self.g)


@dataclass(frozen=True)
class DesignConstants:
    """Section III: the paper's controller and tuning constants."""

    critical_angle: float
    """eta_c, rad: the value the paper sets (0.404)."""
    torque_limits: tuple[float, float, float]
    """u_p,i, N m: bounds on the generalized forces u of eq. (1)."""
    k1: float
    """Inverse-dynamics derivative gain of eq. (3), 1/s."""
    k2: float
    """Inverse-dynamics proportional gain of eq. (3), 1/s^2."""
    max_imag: float
    """i_m, rad/s: bound on |Im| of the closed-loop poles, constraint (b)."""
    paper_gains: tuple[float, float, float]
    """(f1, f2, f3) of eq. (4) as found by the paper: p, d, i."""
    motor_limits: tuple[float, float, float]
    """N m: bounds on the motor torques tau = (u1 + u3, u2 + u3, u3) of each joint."""

    @property
    def torque_limit_array(self) -> np.ndarray:
        """u_p as a (3,) array, N m."""
        return np.asarray(self.torque_limits, dtype=float)


@dataclass(frozen=True)
class InitialValues:
    """Initial states of the paper's simulations, q = [q1, q2, q_t, q_p]."""

    section_iv_q: tuple[float, float, float, float]
    section_iv_q_dot: tuple[float, float, float, float]
    tuning_tank_offset_fraction: float
    tuning_liquid_angle_fraction: float
    tuning_tank_rate: float
    tuning_liquid_rate: float
    tuning_arm_start: tuple[float, float]
    """(q1, q2) where Section III's tuning trajectory starts, rad."""
    tuning_arm_end: tuple[float, float]
    """(q1, q2) where it ends, rad."""


@dataclass(frozen=True)
class GraspPath:
    """Section IV's straight grasp-point path: start and end (x, y) in m, duration in s."""

    start: tuple[float, float]
    end: tuple[float, float]
    duration: float


DEFAULT_JOINT_NAMES = ('arm_joint_1', 'arm_joint_2', 'tank_joint')
"""The joints of the model's own convention (docs/CONVENTIONS.md, "Joint space")."""


@dataclass(frozen=True)
class JointMap:
    """A robot's own joint convention against the model's joint space.

    For joint i the model angle is ``theta_i = sign_i * theta_robot_i + offset_i`` (the joint
    space of docs/CONVENTIONS.md: ``(q1, q2, q_t - q1 - q2)``), so the rates map by the sign
    alone and the robot's torque is ``tau_robot_i = sign_i * tau_i``.
    """

    names: tuple[str, str, str] = DEFAULT_JOINT_NAMES
    """The robot's names of (arm joint 1, arm joint 2, tank joint)."""
    signs: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """+1 or -1 per joint."""
    offsets: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """rad per joint: the model angle at the robot's zero."""

    def to_model(self, position: np.ndarray, velocity: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Map the robot's joint angles and rates, (3,) each, to the model's joint space."""
        signs = np.asarray(self.signs)
        return signs * position + np.asarray(self.offsets), signs * velocity

    def to_robot(self, position: np.ndarray, velocity: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Map the model's joint angles and rates, (3,) each, to the robot's convention."""
        signs = np.asarray(self.signs)
        return signs * (position - np.asarray(self.offsets)), signs * velocity

    def torque_to_robot(self, effort: np.ndarray) -> np.ndarray:
        """Map the model's motor torques to the robot's: tau_robot = sign * tau."""
        return np.asarray(self.signs) * effort

    @property
    def is_identity(self) -> bool:
        """True for the model's own names, signs +1 and zero offsets."""
        return self == JointMap()


@dataclass(frozen=True)
class ModelConfig:
    """Everything in ``pouring_system.yaml``."""

    system: PouringSystem
    design: DesignConstants
    initial_values: InitialValues
    grasp_path: GraspPath
    joint_map: JointMap = JointMap()


INITIAL_STATE_PRESETS = ('section_iv', 'rest')
"""Named initial states: Section IV's disturbed start, or at rest on the same pose."""
