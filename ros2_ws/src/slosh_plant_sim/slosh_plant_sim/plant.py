"""ROS-free core of the plant simulator: state, zero-order hold, brakes and spill statistics.

:class:`PlantSimulator` advances the pouring system of eq. (1) by fixed steps of ``dt`` with
``slosh_model``'s RK4, holding the latest valid motor-torque command over each step. It is
what a robot driver would be, minus the transport:

- **The robot's convention.** Joint angles, rates and torques go in and out as the robot of
  the description's ``joint_map`` has them (``slosh_model.parameters.JointMap``,
  docs/CONVENTIONS.md "Joint space"): the joint sample is ``theta_robot_i = sign_i (theta_i -
  offset_i)``, rates and torques ``sign_i`` times the model's, and a command is the robot's
  ``tau_robot``, so ``tau_i = sign_i tau_robot_i``. Without a map all of it is the model's.
- **Zero-order hold.** :meth:`PlantSimulator.set_command` takes motor torques
  ``tau_robot = [tau1, tau2, tau3]`` (N m). A command of the wrong length, with NaN/inf or
  beyond the motors' limits (the description's ``design.motor_limits``) is rejected and
  counted; the last valid command stays. The plant integrates with the generalized forces
  ``u = (tau1 - tau3, tau2 - tau3, tau3)`` of the model's tau (virtual work,
  docs/CONVENTIONS.md).
- **Brakes.** When no valid command has arrived for ``command_timeout`` seconds of plant time,
  the brakes engage at the start of the next step: the actuated rates ``(dq1, dq2, dq_t)``
  are set to 0 (an ideal brake) and the state is integrated with
  ``dynamics.braked_vector_field``, so only the liquid moves. The reported effort is then the
  brake's holding torque, ``motor_torques(holding_forces(q, dq))``. The next valid command
  releases the brakes; the arm starts from rest under that command.
- **The liquid volume** (docs/OUTPOURING.md) is a state: the RK4 step integrates
  ``x = [q, dq, V]`` with ``dV/dt = -Q(V, eta)`` and D, C, G at (m_p, l_t, l_p)(V)
  (``dynamics.volume_plant_step``, braked or not). The poured volume is what left since the
  last reset, ``V_reset - V``.
- **Spill bookkeeping.** After every step, ``|eta| > eta_c(V)`` (constraint (8), eta_c
  following the volume: ``liquid.critical_angle_at_volume``) is checked on the new state;
  an entry into spilling counts one episode, and every step that ends spilling adds ``dt`` to
  the spill duration.
- **Time.** Plant time is ``steps * dt`` (no accumulated rounding) and never goes back: a reset
  replaces the state and advances the time by one period without integrating, so every
  published stamp is strictly later than the one before.

The command timeout counts from the last valid command, or from start-up or the last reset
when there was none, so a controller has ``command_timeout`` seconds to send its first command.

The class is not thread-safe; the node serializes access.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from slosh_model import constraints, dynamics, joint_space, outpouring
from slosh_model.kernels import volume_plant_period_kernel
from slosh_model.liquid import check_volume, critical_angle_at_volume, rest_volume
from slosh_model.parameters import ModelConfig, PouringSystem


@dataclass(frozen=True)
class JointSample:
    """The robot's measurable state at plant time ``time``, in the robot's convention.

    The model's joint space is ``(q1, q2, q_t - q1 - q2)``; the robot's is that through the
    joint map (the identity without one).
    """

    time: float
    """Plant time, s."""
    position: tuple[float, float, float]
    """rad: ``sign_i ((q1, q2, q_t - q1 - q2)_i - offset_i)``."""
    velocity: tuple[float, float, float]
    """rad/s: ``sign_i (dq1, dq2, dq_t - dq1 - dq2)_i``."""
    effort: tuple[float, float, float]
    """N m: the robot's motor torques being applied (the held command, or the brake's)."""


@dataclass(frozen=True)
class LiquidSample:
    """Ground truth of the liquid at plant time ``time`` (fields of slosh_msgs/LiquidState)."""

    time: float
    """Plant time, s."""
    liquid_angle: float
    """q_p, rad: free surface against the horizontal."""
    liquid_rate: float
    """dq_p/dt, rad/s."""
    eta: float
    """q_p - q_t, rad: free surface against the tank bottom."""
    eta_margin: float
    """eta_c - |eta|, rad (< 0: spilling, constraint (8))."""
    tank_margin: float
    """eta_c - |q_t|, rad (constraint (9))."""
    spilling: bool
    """|eta| > eta_c now."""
    spill_episodes: int
    """Entries into spilling since start-up or the last reset."""
    spill_duration: float
    """Total time spent spilling since start-up or the last reset, s."""
    volume: float
    """V, m^3: the liquid in the tank."""
    head: float
    """m above the rim, perpendicular to the free surface (0: no outflow)."""
    outflow_rate: float
    """Q(V, eta), m^3/s."""
    poured_volume: float
    """m^3 that left since start-up or the last reset."""


@dataclass(frozen=True)
class PlantCounters:
    """Event counters of the simulator since start-up (not cleared by a reset)."""

    steps: int
    accepted_commands: int
    rejected_commands: int
    brake_engagements: int
    resets: int


def validate_command(data: Sequence[float] | np.ndarray, limits: Sequence[float] | None = None
                     ) -> tuple[tuple[float, float, float] | None, str]:
    """Check a motor-torque command: exactly 3 finite numbers within the drive limits.

    Plain float arithmetic (no numpy): the plant checks every command of a 1 kHz loop.

    Parameters
    ----------
    data : sequence of float — ``[tau1, tau2, tau3]``, N m.
    limits : 3 floats, N m — the motors' peak torques (``design.motor_limits``); None =
        unbounded.

    Returns
    -------
    (tau, reason) — ``tau`` is the 3 torques as floats, or None when the command is invalid,
    in which case ``reason`` says why.
    """
    try:
        tau = tuple(map(float, data))
    except (TypeError, ValueError) as error:
        return None, f'not an array of numbers ({error})'
    if len(tau) != 3:
        return None, f'expected 3 motor torques, got {len(tau)}'
    if not all(map(math.isfinite, tau)):
        return None, f'non-finite motor torque in {list(tau)}'
    if limits is not None and any(abs(value) > limit * (1.0 + 1e-9)
                                  for value, limit in zip(tau, limits)):
        return None, f'motor torque {list(tau)} beyond the drive limits {list(limits)}'
    return tau, ''


def validate_volume(values: Sequence[float] | np.ndarray, system: PouringSystem,
                    step: float) -> float | None:
    """Check a reset's volume: empty (None is returned: use the default) or one volume V.

    Besides ``0 < V < R W h_t`` (:func:`slosh_model.liquid.check_volume`), V must be at
    least ``c h / rho`` for the RK4 step h: the liquid's damping rate ``c / m_p(V)`` grows
    without bound as the tank empties, and beyond ``1/h`` (RK4 is stable to 2.78/h) the
    explicit step would blow up.

    Raises
    ------
    ValueError
        Naming the rule and the value.
    """
    array = np.array(values, dtype=float).reshape(-1)
    if array.size == 0:
        return None
    if array.size != 1:
        raise ValueError(f'volume must be empty or have 1 element [V], got {array.size}')
    volume = float(array[0])
    check_volume(volume, system)
    least = system.c * step / system.liquid_density
    if volume < least:
        raise ValueError(f'volume must be at least c h / rho = {least:.3g} m^3 to be '
                         f'integrated with steps of h = {step:g} s, got {volume!r}')
    return volume


def validate_state_vector(name: str, values: Sequence[float] | np.ndarray) -> np.ndarray | None:
    """Check a reset argument: empty (None is returned: use the default) or 4 finite numbers.

    Raises
    ------
    ValueError
        Naming ``name``, the rule and the value.
    """
    array = np.array(values, dtype=float).reshape(-1)
    if array.size == 0:
        return None
    if array.size != 4:
        raise ValueError(f'{name} must be empty or have 4 elements [q1, q2, q_t, q_p], '
                         f'got {array.size}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {array.tolist()}')
    return array


class PlantSimulator:
    """The pouring system under a zero-order-held torque command, with brakes.

    Parameters
    ----------
    config : ModelConfig — Table I (``config.system``, its liquid volume ``R W h_s`` the initial
        one), eta_c (``config.design.critical_angle``, at that volume), the motors' limits
        (``config.design.motor_limits``) and the robot's joint convention
        (``config.joint_map``).
    dt : float, s — the fixed step (1 / rate).
    q0, q_dot0 : (4,) arrays — initial ``[q1, q2, q_t, q_p]`` (rad) and rates (rad/s); these
        are also what a reset with empty arrays restores.
    substeps : int, keyword-only — RK4 substeps per step (default 1).
    command_timeout : float, s, keyword-only — plant time without a valid command after which
        the brakes engage (default 0.05).
    """

    def __init__(self, config: ModelConfig, dt: float, q0: np.ndarray, q_dot0: np.ndarray, *,
                 substeps: int = 1, command_timeout: float = 0.05) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be a finite number > 0, got {dt!r}')
        self._use(config)
        self._drive_limits = tuple(float(limit) for limit in config.design.motor_limits)
        self.joint_map = config.joint_map
        self._signs = tuple(float(sign) for sign in config.joint_map.signs)
        self._offsets = tuple(float(offset) for offset in config.joint_map.offsets)
        self._sign_array = np.array(self._signs)
        self._diverged = 0
        self._dt = float(dt)
        self._default_q = validate_state_vector('q0', q0)
        self._default_q_dot = validate_state_vector('q_dot0', q_dot0)
        if self._default_q is None or self._default_q_dot is None:
            raise ValueError('q0 and q_dot0 must have 4 elements each')
        self.substeps = substeps
        self.command_timeout = command_timeout
        self._steps = 0
        self._accepted = 0
        self._rejected = 0
        self._brake_engagements = 0
        self._resets = 0
        self._last_rejection = ''
        self._x = np.empty(9)
        self._trial = np.empty(9)
        self._generalized_command = np.zeros(3)
        self._restart(self._default_q, self._default_q_dot, self._rest_volume)

    def _use(self, config: ModelConfig) -> None:
        """Take the tank and liquid of ``config`` (its volume is the default of a reset)."""
        self._system = config.system
        self._coefficients = dynamics.volume_coefficients(config.system)
        self._design_critical_angle = float(config.design.critical_angle)
        self._rest_volume = rest_volume(config.system)
        self._critical_angle_volume = math.nan  # eta_c(V) is recomputed when V changes
        self._chain_volume = math.nan  # and so are the braked plant's coefficients

    def _coefficients_at_volume(self) -> dynamics.ChainCoefficients:
        """D, C, G's coefficients at the current volume (for the brake's holding torque)."""
        if self._x[8] != self._chain_volume:
            self._chain_volume = float(self._x[8])
            self._chain = self._coefficients.at_volume(self._chain_volume)
        return self._chain

    # -- configuration -----------------------------------------------------------------------
    @property
    def substeps(self) -> int:
        """RK4 substeps per step (>= 1); takes effect at the next step."""
        return self._substeps

    @substeps.setter
    def substeps(self, value: int) -> None:
        if int(value) != value or value < 1:
            raise ValueError(f'substeps must be an integer >= 1, got {value!r}')
        self._substeps = int(value)

    @property
    def command_timeout(self) -> float:
        """Seconds of plant time without a valid command before the brakes engage (> 0)."""
        return self._command_timeout

    @command_timeout.setter
    def command_timeout(self, value: float) -> None:
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f'command_timeout must be a finite number > 0, got {value!r}')
        self._command_timeout = float(value)
        # Whole periods, rounded, so the decision does not depend on float rounding of t.
        self._timeout_steps = max(1, round(self._command_timeout / self._dt))

    @property
    def dt(self) -> float:
        """The fixed step, s."""
        return self._dt

    @property
    def system(self) -> PouringSystem:
        """The tank and liquid simulated (its volume V0 = R W h_s is a reset's default)."""
        return self._system

    @property
    def critical_angle(self) -> float:
        """eta_c(V) at the current volume, rad."""
        volume = self._x[8]
        if volume != self._critical_angle_volume:
            self._critical_angle = critical_angle_at_volume(
                self._system, self._design_critical_angle, volume)
            self._critical_angle_volume = volume
        return self._critical_angle

    # -- state -------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Plant time, s: ``steps * dt``."""
        return self._steps * self._dt

    @property
    def diverged_steps(self) -> int:
        """Steps whose integration gave a non-finite state (kept the last one, braked)."""
        return self._diverged

    @property
    def steps(self) -> int:
        """Periods elapsed since start-up (integration steps plus resets)."""
        return self._steps

    @property
    def state(self) -> np.ndarray:
        """A copy of ``x = [q1, q2, q_t, q_p, dq1, dq2, dq_t, dq_p]``."""
        return self._x[:8].copy()

    @property
    def volume(self) -> float:
        """V, m^3: the liquid in the tank."""
        return float(self._x[8])

    @property
    def poured_volume(self) -> float:
        """m^3 that left since start-up or the last reset."""
        return self._reset_volume - float(self._x[8])

    @property
    def command(self) -> np.ndarray:
        """A copy of the held motor-torque command, (3,) N m."""
        return np.array(self._command)

    @property
    def brake_engaged(self) -> bool:
        """True while the brakes hold the actuated joints."""
        return self._brake

    @property
    def has_command(self) -> bool:
        """True once a valid command arrived since start-up or the last reset."""
        return self._has_command

    @property
    def last_rejection(self) -> str:
        """Why the last rejected command was rejected ('' if none was)."""
        return self._last_rejection

    @property
    def counters(self) -> PlantCounters:
        """Event counters since start-up."""
        return PlantCounters(steps=self._steps, accepted_commands=self._accepted,
                             rejected_commands=self._rejected,
                             brake_engagements=self._brake_engagements, resets=self._resets)

    # -- inputs ------------------------------------------------------------------------------
    def set_command(self, data: Sequence[float] | np.ndarray) -> bool:
        """Hold a new motor-torque command from now on, if it is valid.

        Parameters
        ----------
        data : sequence of float — ``[tau1, tau2, tau3]``, N m, the robot's torques.

        Returns
        -------
        bool — True if accepted. A rejected command is counted, :attr:`last_rejection` says
        why, and the previous command stays.
        """
        tau, reason = validate_command(data, self._drive_limits)
        if tau is None:
            self.reject_command(reason)
            return False
        self._command = tau
        s1, s2, s3 = self._signs
        self._generalized_command[:] = joint_space.generalized_force_components(
            s1 * tau[0], s2 * tau[1], s3 * tau[2])
        self._accepted += 1
        self._has_command = True
        self._last_command_step = self._steps
        if self._brake:
            self._brake = False
        return True

    def reject_command(self, reason: str) -> None:
        """Count a command that could not be read (``reason``); the held command stays."""
        self._rejected += 1
        self._last_rejection = reason

    def reset(self, q: Sequence[float] | np.ndarray | None = None,
              q_dot: Sequence[float] | np.ndarray | None = None,
              config: ModelConfig | None = None,
              volume: Sequence[float] | np.ndarray | None = None) -> None:
        """Set a new state; clear the brakes, the held command, the spill and pour statistics.

        Plant time advances by one period (no integration), so it stays strictly monotonic.

        Parameters
        ----------
        q, q_dot : None, empty, or 4 finite numbers each — None or empty restores the
            initial values given at construction.
        config : ModelConfig, optional — from now on, this tank and liquid (e.g. another
            ``liquid_level``: m_p, l_p and eta_c of
            :func:`slosh_model.liquid.at_liquid_level`).
        volume : None, empty, or [V] — the liquid volume, m^3, in (0, R W h_t) and not below
            :func:`validate_volume`'s least; None or empty restores the description's
            ``R W h_s`` (of ``config`` when given).

        Raises
        ------
        ValueError
            If an argument is invalid; then nothing changes.
        """
        new_q = validate_state_vector('q', [] if q is None else q)
        new_q_dot = validate_state_vector('q_dot', [] if q_dot is None else q_dot)
        new_volume = validate_volume([] if volume is None else volume,
                                     self._system if config is None else config.system,
                                     self._dt / self._substeps)
        if config is not None:
            self._use(config)
        self._steps += 1
        self._resets += 1
        self._restart(self._default_q if new_q is None else new_q,
                      self._default_q_dot if new_q_dot is None else new_q_dot,
                      self._rest_volume if new_volume is None else new_volume)

    def _restart(self, q: np.ndarray, q_dot: np.ndarray, volume: float) -> None:
        self._x[:4] = q
        self._x[4:8] = q_dot
        self._x[8] = volume
        self._reset_volume = volume
        self._command = (0.0, 0.0, 0.0)
        self._generalized_command[:] = 0.0
        self._has_command = False
        self._last_command_step = self._steps
        self._brake = False
        self._holding_torque = (0.0, 0.0, 0.0)
        self._spilling = bool(constraints.is_spilling(self._x[:4], self.critical_angle))
        self._spill_episodes = 1 if self._spilling else 0
        self._spill_steps = 0

    # -- stepping ----------------------------------------------------------------------------
    def step(self) -> None:
        """Advance the plant by one period ``dt`` under the held command (or the brakes)."""
        if not self._brake and self._steps - self._last_command_step >= self._timeout_steps:
            self._brake = True
            self._brake_engagements += 1
            self._x[4:7] = 0.0
        if not volume_plant_period_kernel(self._x, self._generalized_command, self._dt,
                                          self._substeps, *self._coefficients.kernel_arguments,
                                          self._brake, self._trial):
            # The integration failed (a runaway state): keep the last finite pose, stop every
            # rate and brake, as a drive that faults would; counted as diverged steps.
            self._diverged += 1
            self._brake = True
            self._x[4:8] = 0.0
        if self._brake:
            # An ideal brake: the actuated joints stay exactly where they are.
            self._x[4:7] = 0.0
            self._holding_torque = tuple((self._sign_array * joint_space.motor_torques(
                dynamics.holding_forces(self._x[:4], self._x[4:8],
                                        self._coefficients_at_volume()))).tolist())
        self._steps += 1
        spilling = bool(constraints.is_spilling(self._x[:4], self.critical_angle))
        if spilling:
            self._spill_steps += 1
            if not self._spilling:
                self._spill_episodes += 1
        self._spilling = spilling

    # -- outputs -----------------------------------------------------------------------------
    def joint_sample(self) -> JointSample:
        """Return what the robot's encoders and drives report now, its convention (no liquid)."""
        q1, q2, q_t, _, dq1, dq2, dq_t, _, _ = self._x.tolist()
        theta_1, theta_2, theta_3 = joint_space.joint_coordinates(q1, q2, q_t)
        rate_1, rate_2, rate_3 = joint_space.joint_coordinates(dq1, dq2, dq_t)
        (s1, s2, s3), (o1, o2, o3) = self._signs, self._offsets
        return JointSample(time=self.time,
                           position=(s1 * (theta_1 - o1), s2 * (theta_2 - o2),
                                     s3 * (theta_3 - o3)),
                           velocity=(s1 * rate_1, s2 * rate_2, s3 * rate_3),
                           effort=self._holding_torque if self._brake else self._command)

    def liquid_sample(self) -> LiquidSample:
        """Ground truth of the liquid now."""
        q = self._x[:4]
        volume = float(self._x[8])
        eta = float(constraints.surface_tank_angle(q))
        critical_angle = self.critical_angle
        return LiquidSample(
            time=self.time,
            liquid_angle=float(q[3]),
            liquid_rate=float(self._x[7]),
            eta=eta,
            eta_margin=float(constraints.eta_margin(q, critical_angle)),
            tank_margin=float(constraints.tank_margin(q, critical_angle)),
            spilling=self._spilling,
            spill_episodes=self._spill_episodes,
            spill_duration=self._spill_steps * self._dt,
            volume=volume,
            head=outpouring.head(volume, eta, self._system),
            outflow_rate=outpouring.outflow_rate(volume, eta, self._system),
            poured_volume=self.poured_volume,
        )


def warm_up(config: ModelConfig, dt: float, q0: np.ndarray, q_dot0: np.ndarray) -> None:
    """Step a throwaway plant (free and braked) so JIT compilation happens before a loop."""
    plant = PlantSimulator(config, dt, q0, q_dot0, command_timeout=dt)
    plant.set_command((0.0, 0.0, 0.0))
    for _ in range(3):
        plant.step()
        plant.joint_sample()
        plant.liquid_sample()
