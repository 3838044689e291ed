r"""A tank reference designed from the model: a ZVD-shaped rest-to-rest tilt, fed forward.

The paper commands the tank with a step and leaves all sloshing suppression to the PID of
eq. (4). With ``w_3 = PID(e_t)`` alone the integral of ``e_t`` has to carry the whole target
(at rest ``q_t = w_3``), so the tank creeps onto ``-eta_c``. This module designs instead

1. the **tank motion** ``q_d,t(t)``: a C^3 rest-to-rest septic blend from the start to the
   target (stopping ``offset`` short of it, inside the settling band, so that eta approaches
   the rim from below), convolved with a zero-vibration-derivative (ZVD) shaper at the
   sloshing mode of the description's linear pendulum (:func:`pendulum_mode`): the tilt
   leaves no residual sloshing at the design frequency, and little for a +-20 % error in it;
2. the **command** that makes the unchanged law track that motion: eq. (3)'s tank row gives
   ``d2q_t = -k1 dq_t - k2 q_t + k2 w_3``, so ``q_t`` follows ``q_d,t`` exactly (with an exact
   inverse-dynamics model) when ``w_3 = q_d,t + (k1 dq_d,t + d2q_d,t) / k2``. The PID of
   eq. (4) produces that ``w_3`` when ``e_t = q_c - q_t`` solves
   ``d de + p e + i int e = w_3`` along the motion (with the law's
   ``derivative_on_measurement``, ``p e + i int e - d dq_d,t = w_3``): the command is
   ``q_c = q_d,t + e`` (:class:`TankLoop`). The law and its gains stay those of the paper;
   only the reference changes, so the controller still never reads the liquid.

Why ZVD of a smooth profile rather than a trajectory optimization: the tilt itself is a weak
exciter (the pendulum pivots only ``l_t`` = 3.3 cm below the CR), the closed form makes the
design fast (~0.1 s: a node can design a goal when it arrives) and checkable, and ZVD keeps the
cancellation under the +-10 % level (frequency) and +-50 % viscosity spread of the Monte
Carlo. The arm's grasp-path motion, the main exciter, is fixed by the task; the reference
accounts for it through its timing (``delay``, ``duration``) and the target ``offset``, which
the tuner chooses on the nonlinear closed loop with the arm moving.

Free parameters (explicit fields of :class:`ShapedTankReference`): ``delay`` (s after the
goal's start), ``duration`` (s of the unshaped blend), ``offset`` (rad short of the target),
and the design mode ``frequency`` / ``damping`` (default: :func:`pendulum_mode` at the target).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal
from scipy.linalg import expm

from slosh_model.parameters import PouringSystem

TANK_REFERENCES: tuple[str, ...] = ('step', 'zvd')
"""Names of the tank references (docs/INTERFACES.md): the paper's step, this module's ZVD."""

SHAPERS: tuple[str, ...] = ('none', 'zv', 'zvd')
"""Input shapers: none (the blend alone), zero vibration (2 impulses), zero vibration and
derivative (3)."""


def septic_blend(t: np.ndarray | float, duration: float) -> tuple[np.ndarray, ...]:
    """C^3 rest-to-rest blend ``sigma = 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7``, ``s = t / T``.

    Returns
    -------
    sigma and its first three time derivatives — arrays like t (0 rates outside [0, T]).
    """
    s = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)
    sigma = s ** 4 * (35.0 + s * (-84.0 + s * (70.0 - 20.0 * s)))
    rate = 140.0 * s ** 3 * (1.0 - s) ** 3 / duration
    acceleration = 420.0 * s ** 2 * (1.0 - s) ** 2 * (1.0 - 2.0 * s) / duration ** 2
    jerk = 840.0 * s * (1.0 - s) * (1.0 - 5.0 * s + 5.0 * s ** 2) / duration ** 3
    return sigma, rate, acceleration, jerk


@dataclass(frozen=True)
class Shaper:
    """Impulses ``(A_j, t_j)`` of a ZV or ZVD shaper for a mode ``(omega, zeta)``.

    'none' is one unit impulse at 0. ZV: ``A = (1, K) / (1 + K)``; ZVD:
    ``A = (1, 2K, K^2) / (1 + K)^2``, with ``K = exp(-zeta pi / sqrt(1 - zeta^2))``, spaced
    by the half damped period ``pi / omega_d``.
    """

    kind: str
    frequency: float
    """omega, rad/s."""
    damping: float
    """zeta, 1."""

    def __post_init__(self) -> None:
        """Reject a shaper that does not exist or a mode that does not oscillate."""
        if self.kind not in SHAPERS:
            raise ValueError(f'shaper must be one of {SHAPERS}, got {self.kind!r}')
        if not (math.isfinite(self.frequency) and self.frequency > 0.0):
            raise ValueError(f'shaper frequency must be finite and > 0, got {self.frequency!r}')
        if not (math.isfinite(self.damping) and 0.0 <= self.damping < 1.0):
            raise ValueError(f'shaper damping must lie in [0, 1), got {self.damping!r}')

    @property
    def amplitudes(self) -> np.ndarray:
        """A_j, summing to 1."""
        k = math.exp(-self.damping * math.pi / math.sqrt(1.0 - self.damping ** 2))
        weights = {'none': np.array([1.0]), 'zv': np.array([1.0, k]),
                   'zvd': np.array([1.0, 2.0 * k, k * k])}[self.kind]
        return weights / weights.sum()

    @property
    def times(self) -> np.ndarray:
        """t_j, s, from 0."""
        half_period = math.pi / (self.frequency * math.sqrt(1.0 - self.damping ** 2))
        return half_period * np.arange(len(self.amplitudes))

    @property
    def length(self) -> float:
        """Time the shaper adds to a motion, s."""
        return float(self.times[-1])

    def residual_vibration(self, frequency: float, damping: float | None = None) -> float:
        """Closed-form residual vibration ratio V of the shaper at a mode (Singer-Seering).

        ``V = e^{-zeta w t_n} |sum_j A_j e^{zeta w t_j} e^{i w_d t_j}|``: the residual
        amplitude of a second-order mode after the impulses, over that of one unit impulse.
        """
        zeta = self.damping if damping is None else damping
        damped = frequency * math.sqrt(1.0 - zeta ** 2)
        t = self.times
        phasor = np.sum(self.amplitudes * np.exp(zeta * frequency * t) * np.exp(1j * damped * t))
        return float(math.exp(-zeta * frequency * t[-1]) * abs(phasor))


def pendulum_mode(system: PouringSystem, tank_angle: float) -> tuple[float, float]:
    r"""Sloshing mode ``(omega, zeta)`` of eq. (1)'s pendulum row with the tank prescribed.

    Linearized in ``q_p`` at a tank angle ``q_t``: ``D44 = m_p l_p^2``, ``G4 ~ m_p g l_p q_p``
    and the viscous torque ``c l_p^2 cos^2 q_t``, so ``omega = sqrt(g / l_p)`` and
    ``zeta = c cos^2(q_t) / (2 m_p omega)``.
    """
    omega = math.sqrt(system.g / system.l_p)
    return omega, system.c * math.cos(tank_angle) ** 2 / (2.0 * system.m_p * omega)


@dataclass(frozen=True)
class TankLoop:
    """The tank row of eqs. (3)-(4) as the reference sees it: k1, k2 and the PID.

    ``p``, ``i``, ``d`` are control_toolbox's names for the paper's f1, f3, f2.
    ``derivative_on_measurement`` is the law's option of that name: the PID's derivative term
    acts on ``-dq_t`` instead of ``de_t`` (``slosh_controller.law.LawSettings``, which builds
    this loop with ``tank_loop()``).
    """

    k1: float
    k2: float
    p: float
    i: float
    d: float
    derivative_on_measurement: bool = False

    def __post_init__(self) -> None:
        """Reject gains the command cannot use (it solves for ``int e``, see :meth:`command`)."""
        for name in ('k1', 'k2', 'p', 'i', 'd'):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f'TankLoop.{name} must be finite, got {value!r}')
        if self.derivative_on_measurement:
            if self.k2 <= 0.0 or self.p <= 0.0:
                raise ValueError('TankLoop with derivative_on_measurement needs k2 > 0 and '
                                 f'p > 0, got k2={self.k2}, p={self.p}')
        elif self.k2 <= 0.0 or self.d <= 0.0:
            raise ValueError(f'TankLoop needs k2 > 0 and d > 0, got k2={self.k2}, d={self.d}')

    @property
    def slowest_rate(self) -> float:
        """Decay rate (1/s) of the command's own modes: roots of ``d s^2 + p s + i``.

        With ``derivative_on_measurement``: the root of ``p s + i``.
        """
        polynomial = [self.p, self.i] if self.derivative_on_measurement else [
            self.d, self.p, self.i]
        return float(-np.max(np.roots(polynomial).real))

    def command(self, t: np.ndarray, motion: np.ndarray, rate: np.ndarray,
                acceleration: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Command q_c and its rate on the grid ``t`` for a desired tank motion (rad, rad/s).

        The feed-forward of eq. (3)'s tank row is ``w_3 = q_d + (k1 dq_d + d2q_d) / k2``;
        eq. (4) produces it along the motion (``q_t = q_d``) when ``z = int e`` solves

        - ``d z'' + p z' + i z = w_3`` (derivative on ``e``), ``z(0) = 0``, ``e(0)`` chosen so
          that ``de(0) = 0``;
        - ``p z' + i z = w_3 + d dq_d`` (``derivative_on_measurement``: the derivative term
          is ``-d dq_t = -d dq_d``), ``z(0) = 0``.

        Then ``q_c = q_d + e``, ``dq_c = dq_d + de``. With ``derivative_on_measurement`` the
        law does not read ``dq_c``; ``de`` is then the grid's central difference of ``e``.
        """
        w3 = motion + (self.k1 * rate + acceleration) / self.k2
        dt = float(t[1] - t[0])
        if self.derivative_on_measurement:
            drive = w3 + self.d * rate
            integral, = _linear_response(np.array([[-self.i / self.p]]), 1.0 / self.p, drive,
                                         dt, np.zeros(1))
            error = (drive - self.i * integral) / self.p
            return motion + error, rate + np.gradient(error, dt)
        matrix = np.array([[0.0, 1.0], [-self.i / self.d, -self.p / self.d]])
        error0 = w3[0] / self.p if self.p != 0.0 else 0.0
        integral, error = _linear_response(matrix, 1.0 / self.d, w3, dt,
                                           np.array([0.0, error0]))
        error_rate = (w3 - self.p * error - self.i * integral) / self.d
        return motion + error, rate + error_rate


@dataclass(frozen=True)
class ShapedTankReference:
    """Tank command of a tilt: a ZVD-shaped septic from ``start`` to ``target - offset``.

    Used like :class:`slosh_controller.law.TankReference` (``__call__`` gives q_c and its
    rate; ``target`` is the goal's target, which defines eta's final value). With ``loop``
    None the command is the shaped motion itself (no feed-forward through the PID).

    Parameters
    ----------
    start, target : rad — tank angle at the goal's start and the goal's target.
    duration : s — the unshaped septic's duration.
    delay : s — from the goal's start to the start of the motion; negative (a lead, at least
        ``-duration``): the blend is already ``-delay`` s under way at the start, so the
        command steps there and the tank leaves a start on the rim at once.
    offset : rad — the motion stops this far short of ``target`` (towards ``start``).
    frequency, damping : the shaper's mode (see :func:`pendulum_mode`).
    shaper : 'zvd' (default), 'zv' or 'none'.
    loop : TankLoop or None.
    dt : s — grid of the tabulated command.
    """

    start: float
    target: float
    duration: float
    frequency: float
    damping: float
    delay: float = 0.0
    offset: float = 0.0
    shaper: str = 'zvd'
    loop: TankLoop | None = None
    dt: float = 1e-3
    _table: tuple[np.ndarray, np.ndarray, np.ndarray] = field(init=False, repr=False,
                                                               compare=False)

    def __post_init__(self) -> None:
        """Check the parameters, then tabulate the command until it has converged."""
        for name in ('start', 'target', 'duration', 'delay', 'offset', 'dt'):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f'ShapedTankReference.{name} must be finite, got {value!r}')
        if self.duration <= 0.0 or self.dt <= 0.0:
            raise ValueError('ShapedTankReference: duration and dt must be > 0')
        if self.delay < -self.duration or self.offset < 0.0:
            raise ValueError('ShapedTankReference: delay must be >= -duration and offset >= 0, '
                             f'got delay {self.delay!r}, offset {self.offset!r}')
        span = abs(self.target - self.start)
        if self.offset > span:
            raise ValueError(f'ShapedTankReference.offset {self.offset} exceeds the tilt {span}')
        shaper = self.impulses
        end = max(self.delay + shaper.length + self.duration, 0.0)
        tail = 0.0 if self.loop is None else min(12.0 / max(self.loop.slowest_rate, 0.1), 120.0)
        t = np.arange(int(math.ceil((end + tail) / self.dt)) + 2) * self.dt
        motion, rate, acceleration = self.motion(t)
        if self.loop is None:
            command, command_rate = motion, rate
        else:
            command, command_rate = self.loop.command(t, motion, rate, acceleration)
        object.__setattr__(self, '_table', (t, command, command_rate))

    @property
    def impulses(self) -> Shaper:
        """The shaper at the design mode."""
        return Shaper(self.shaper, self.frequency, self.damping)

    @property
    def end(self) -> float:
        """Where the motion stops: ``offset`` short of ``target``, rad."""
        return self.target + math.copysign(self.offset, self.start - self.target)

    @property
    def motion_end(self) -> float:
        """Time the desired tank motion comes to rest, s."""
        return self.delay + self.impulses.length + self.duration

    @property
    def horizon(self) -> float:
        """Phase time (s) after which the command is constant: the end of its table."""
        return float(self._table[0][-1])

    def motion(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired tank motion q_d,t, its rate and acceleration at t: the shaped septic."""
        shaper = self.impulses
        t = np.asarray(t, dtype=float)
        position = np.zeros(t.shape)
        rate = np.zeros(t.shape)
        acceleration = np.zeros(t.shape)
        for amplitude, at in zip(shaper.amplitudes, shaper.times):
            sigma, sigma_rate, sigma_acceleration, _ = septic_blend(t - self.delay - at,
                                                                    self.duration)
            position += amplitude * sigma
            rate += amplitude * sigma_rate
            acceleration += amplitude * sigma_acceleration
        span = self.end - self.start
        return self.start + span * position, span * rate, span * acceleration

    def __call__(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Command q_c (rad) and its rate (rad/s) at phase time t (held after the table)."""
        grid, command, command_rate = self._table
        t = np.asarray(t, dtype=float)
        rate = np.interp(t, grid, command_rate, left=command_rate[0], right=0.0)
        return np.interp(t, grid, command), rate



@dataclass(frozen=True)
class ShapingParameters:
    """The free parameters of a shaped tilt (see :class:`ShapedTankReference`)."""

    delay: float
    """s from the goal's start to the motion's start (< 0: a lead, see ShapedTankReference)."""
    duration: float
    """s of the unshaped septic blend."""
    offset: float
    """rad short of the target, inside the settling band."""
    shaper: str = 'zvd'


FORWARD_SHAPING = ShapingParameters(delay=1.2, duration=2.4, offset=0.006)
"""Forward tilt with the arm on Section IV's 2 s path: nominal settling 3.79 s; with the gains
(f1, f2, f3) = (8, 2.4191, 10), 0 of 200 Monte Carlo runs spill (bench/bench_tank_reference.py,
docs/BENCHMARKS.md). (0.6, 2.4, 0.004) settles in 3.02 s but spills in 89 of 200."""

BACKWARD_SHAPING = ShapingParameters(delay=-0.06, duration=0.4, offset=0.0)
"""Backward tilt with the arm holding: the start is on the rim, so the blend leaves it fast,
with a 60 ms lead (the command steps 0.8 % of the tilt at once): without it the tank of the
detuned corner (10 % lighter) sags past the rim by 0.07-0.4 mrad before the blend pulls it
back. Nominal settling 0.66 s with the gains above (without the lead: 0.73 s, 1 of 200
Monte Carlo runs spilled by 0.45 mrad)."""


def design_tilt_reference(system: PouringSystem, loop: TankLoop | None, start: float,
                          target: float, parameters: ShapingParameters
                          ) -> ShapedTankReference:
    """Design a tilt's reference from the model: the shaper at :func:`pendulum_mode` there.

    Parameters
    ----------
    system : the controller's model (nominal Table I). loop : the law's tank row, or None.
    start : rad — the measured tank angle at the goal's start. target : rad — the goal's.
    parameters : the free parameters.
    """
    frequency, damping = pendulum_mode(system, target)
    return ShapedTankReference(start=start, target=target, duration=parameters.duration,
                               frequency=frequency, damping=damping, delay=parameters.delay,
                               offset=parameters.offset, shaper=parameters.shaper, loop=loop)

def _linear_response(matrix: np.ndarray, gain: float, u: np.ndarray, dt: float,
                     x0: np.ndarray) -> np.ndarray:
    """States (n, N) of ``x' = matrix x + [0, ..., gain] u`` (n = 1 or 2 states) on a grid.

    ``u`` is linear between the samples: exact first-order-hold discretization (the augmented
    matrix exponential), ``x[n] = Ad x[n-1] + B0 u[n-1] + B1 u[n]``, run in the modal
    coordinates of ``Ad`` as first-order filters (``scipy.signal.lfilter``), i.e. vectorized.
    """
    size = matrix.shape[0]
    augmented = np.zeros((size + 2, size + 2))
    augmented[:size, :size] = matrix * dt
    augmented[size - 1, size] = gain * dt
    augmented[size, size + 1] = 1.0
    exponential = expm(augmented)
    transition = exponential[:size, :size]
    first, second = exponential[:size, size], exponential[:size, size + 1]
    drive = np.zeros((size, u.size))
    drive[:, 1:] = np.outer(first - second, u[:-1]) + np.outer(second, u[1:])
    poles, modes = np.linalg.eig(transition)
    if size == 2 and abs(poles[0] - poles[1]) < 1e-9 * max(1.0, abs(poles[0])):
        states = np.empty((2, u.size))  # repeated pole: no modal form, run the recursion
        states[:, 0] = x0
        for n in range(1, u.size):
            states[:, n] = transition @ states[:, n - 1] + drive[:, n]
        return states
    modal_drive = np.linalg.solve(modes, drive.astype(complex))
    modal_start = np.linalg.solve(modes, x0.astype(complex))
    modal = np.array([signal.lfilter([1.0], [1.0, -poles[k]], modal_drive[k],
                                     zi=[modal_start[k]])[0] for k in range(size)])
    return (modes @ modal).real
