"""Joint states in, the law's inputs out, without ROS: checks, the joint map, dt, skips.

:meth:`StateInput.read` takes the fields of a ``sensor_msgs/JointState`` in the robot's own
convention and either returns the reason to skip it (a mapped joint missing, arrays of
another length than ``name``, a non-finite position or velocity of a mapped joint, a stamp
not newer than the last valid one) or sets ``q_bar``, ``q_bar_dot`` (tuples), ``stamp_ns`` and
``dt``: the interval between the last two valid stamps (``nominal_period`` before two states
were seen, and after :meth:`restart`). So a driver at 500 Hz, 2 kHz or with jitter gets the
right integral.

The robot's joints are found by ``joint_names`` and converted by the description's joint map
(``slosh_model.parameters.JointMap``, docs/CONVENTIONS.md "Joint space"): the model angle is
``theta_i = sign_i * theta_robot_i + offset_i`` and the rate ``sign_i * rate_robot_i``, then
``q_bar = joint_space.arm_tank_coordinates(theta)``. The way back,
:meth:`StateInput.robot_effort` gives the robot's torques ``tau_robot_i = sign_i * tau_i`` of
the law's motor torques. Both use three floats precomputed here and a preallocated array:
nothing is allocated per cycle but the tuples.

Skipped states: a stamp gap of ``n`` state periods means ``n - 1`` states were published
that this reader never took (the controller answers the newest state, so under overload the
older ones are dropped). The period is the smallest recent interval: it starts at the first
interval and follows any interval below 1.5 times it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from slosh_model.joint_space import arm_tank_coordinates
from slosh_model.parameters import JointMap

SKIP_RATIO = 1.5
"""A stamp gap above this many periods counts skipped states."""


class StateInput:
    """The controller's reading of joint states; see the module docstring."""

    def __init__(self, joint_names: Sequence[str], nominal_period: float,
                 joint_map: JointMap = JointMap()) -> None:
        self.joint_names = tuple(joint_names)
        """The robot's names of (arm joint 1, arm joint 2, tank joint): the map's by default."""
        self.nominal_period = nominal_period
        self.joint_map = joint_map
        self._signs = tuple(float(sign) for sign in joint_map.signs)
        self._offsets = tuple(float(offset) for offset in joint_map.offsets)
        self._sign_array = np.array(self._signs)
        self._robot_effort = np.zeros(3)
        self.q_bar: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.q_bar_dot: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.stamp_ns: int | None = None
        self.dt = nominal_period
        """s: the interval of the last two valid stamps (the PID integral's step)."""
        self.period: float | None = None
        """s: the driver's state period as seen here (None before two states)."""
        self.skipped_states = 0
        self.after_gap = False
        """True when states were skipped just before the last valid one (a stamp gap of more
        than ``SKIP_RATIO`` periods): the driver ran that long without this reader's answers."""
        self.tank_effort = math.nan
        """The tank joint's effort in the last valid state, robot convention (nan: none)."""
        self._names: tuple[str, ...] | None = None
        self._indices = (0, 0, 0)

    def restart(self) -> None:
        """Start a new time base: the next valid state is accepted whatever its stamp."""
        self.stamp_ns = None
        self.dt = self.nominal_period

    def read(self, names: Sequence[str], position: Sequence[float],
             velocity: Sequence[float], stamp_ns: int,
             effort: Sequence[float] = ()) -> str | None:
        """Take one state; the reason to skip it, or None (then the fields are set).

        ``effort`` may be empty (a driver that reports none); the tank's is kept as it is.
        """
        names = tuple(names)
        if names != self._names:  # the joints are mapped again only when the names change
            try:
                self._indices = tuple(names.index(joint) for joint in self.joint_names)
            except ValueError:
                missing = [joint for joint in self.joint_names if joint not in names]
                return f'joint(s) {missing} missing from {list(names)}'
            self._names = names
        count = len(names)
        if len(position) != count or len(velocity) != count:
            return (f'{count} names but {len(position)} positions and {len(velocity)} '
                    'velocities')
        i, j, k = self._indices
        theta = (position[i], position[j], position[k])
        rate = (velocity[i], velocity[j], velocity[k])
        if not all(map(math.isfinite, theta + rate)):
            return f'non-finite position or velocity {list(theta + rate)}'
        (s1, s2, s3), (o1, o2, o3) = self._signs, self._offsets
        theta = (s1 * theta[0] + o1, s2 * theta[1] + o2, s3 * theta[2] + o3)
        rate = (s1 * rate[0], s2 * rate[1], s3 * rate[2])
        last = self.stamp_ns
        self.after_gap = False
        if last is not None:
            if stamp_ns <= last:
                return f'stamp {stamp_ns} ns not newer than the last valid one {last}'
            self._count_skips((stamp_ns - last) * 1e-9)
        self.stamp_ns = stamp_ns
        self.tank_effort = float(effort[k]) if len(effort) == count else math.nan
        self.q_bar = arm_tank_coordinates(*theta)
        self.q_bar_dot = arm_tank_coordinates(*rate)
        return None

    def robot_effort(self, effort: np.ndarray) -> np.ndarray:
        """Return the robot's torques ``sign_i * tau_i`` of the model's ``effort`` tau (3,), N m.

        The array is this reader's own, overwritten by the next call (no allocation).
        """
        return np.multiply(self._sign_array, effort, out=self._robot_effort)

    def _count_skips(self, interval: float) -> None:
        self.dt = interval
        period = self.period
        if period is None or interval < SKIP_RATIO * period:
            self.period = interval
        else:
            self.skipped_states += round(interval / period) - 1
            self.after_gap = True


__all__ = ['StateInput']
