r"""Phase II's tank reference, designed from the flow model: rise, hold, anticipated cut-off.

The pour starts at the lip (the forward tilt's end, ``q_t ~ -eta_c``, the liquid at rest,
volume ``V0``) and tilts further negative. docs/OUTPOURING.md's flow model is used only
through :mod:`slosh_model.outpouring`:

1. **Flow profile** ``Q(t)``: a septic rise from 0 to ``Q_hold`` over ``rise_time``, then the
   hold at ``Q_hold`` (:func:`flow_profile`).
2. **Tank angle for it** (quasi-static, ``q_p ~ 0`` so ``|eta| = |q_t|``):
   ``|q_t|(t) = surface_angle_for_rate(V(t), Q(t))`` with ``V(t) = V0 - int Q``, blended in
   from the measured start angle over the rise (:class:`PourPlan`).
3. **Cut-off** at an (unshaped) time ``t_c``: the motion blends from the hold motion to the
   onset angle of the remaining volume minus ``margin``,
   ``u(t) = u_hold(t) + (a_end - u_hold(t)) sigma((t - t_c) / T_cut)`` with the septic
   ``sigma`` of :func:`~slosh_model.tank_reference.septic_blend`: C^3 at ``t_c`` (the
   difference and its three derivatives vanish there) and at rest at ``a_end``.
4. **Shaping** with the ZVD shaper at the pendulum mode (:func:`pendulum_mode`) and the
   PID feed-forward of :class:`~slosh_model.tank_reference.TankLoop`, as the forward tilt.
   The PID starts from the forward tilt's settled state (its integral term is kept), so the
   loop is fed the *increment* of the motion; the cut-off is the superposition of the hold's
   command and the command of the difference, which starts at rest at ``t_c`` (linear loop).
5. **Anticipation**: the volume still flowing while the tank turns back is the flow model
   integrated along the shaped cut-off motion (:meth:`PourPlan.tail`), so the cut-off starts
   when ``poured + tail = V_cmd``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.interpolate import CubicSpline

from slosh_model.dynamics import chain_coefficients, liquid_acceleration
from slosh_model.liquid import check_volume, system_at_volume
from slosh_model.outpouring import onset_angle, outflow_rate_scalar, surface_angle_for_rate
from slosh_model.parameters import PouringSystem
from slosh_model.tank_reference import Shaper, TankLoop, pendulum_mode, septic_blend

DEFAULT_FLOW_RATE = 1.4e-4
"""m^3/s: the hold's flow rate; a 20 % pour's whole cycle (forward + pour + backward to
settling) stays within 15 s (bench/bench_outpour.py prints it)."""

DESIGN_STEP = 0.02
"""s: the grid on which the inverse flow model is solved; a cubic spline interpolates it."""

CUTOFF_SETTLING = 2.0
"""s the cut-off's command table runs past its motion's rest (the PID's own transient)."""

TAIL_STEP = 0.005
"""s: the step of the tail prediction's integration along the cut-off motion."""


@dataclass(frozen=True)
class PourProfile:
    """The free parameters of a pour: the flow profile and the cut-off."""

    flow_rate: float = DEFAULT_FLOW_RATE
    """Q_hold, m^3/s."""
    rise_time: float = 1.2
    """s of the septic rise of Q from 0 to Q_hold."""
    cutoff_duration: float = 0.6
    """s of the (unshaped) blend from the hold motion back to the end angle."""
    margin: float = 0.03
    """rad: the end angle is this far below the remaining volume's onset angle."""
    shaper: str = 'zvd'

    def __post_init__(self) -> None:
        """Reject a profile that cannot be designed, naming the field."""
        for name in ('flow_rate', 'rise_time', 'cutoff_duration'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'PourProfile.{name} must be finite and > 0, got {value!r}')
        if not (math.isfinite(self.margin) and self.margin >= 0.0):
            raise ValueError(f'PourProfile.margin must be finite and >= 0, got {self.margin!r}')


def flow_profile(t: np.ndarray, profile: PourProfile) -> np.ndarray:
    """Q(t) of the rise and hold: ``Q_hold sigma(t / rise_time)`` (m^3/s)."""
    return profile.flow_rate * septic_blend(t, profile.rise_time)[0]


@njit(cache=True)
def flow_along(volume: float, abs_angles: np.ndarray, dt: float, wall_distance: float,
               depth: float, rim_height: float, discharge_coefficient: float,
               gravity: float) -> np.ndarray:
    """Cumulative volume that leaves along a tank motion ``|q_t|`` sampled every ``dt`` (m^3).

    The quasi-static flow ``Q(V, |q_t|)`` of docs/OUTPOURING.md with V integrated (trapezoid
    in Q, the volume updated each step); element k is the volume poured by sample k.
    """
    poured = np.zeros(abs_angles.shape[0])
    previous = outflow_rate_scalar(volume, abs_angles[0], wall_distance, depth, rim_height,
                                   discharge_coefficient, gravity)
    for k in range(1, abs_angles.shape[0]):
        rate = outflow_rate_scalar(volume - poured[k - 1] - previous * dt, abs_angles[k],
                                   wall_distance, depth, rim_height, discharge_coefficient,
                                   gravity)
        poured[k] = poured[k - 1] + 0.5 * (previous + rate) * dt
        previous = rate
    return poured


@dataclass(frozen=True)
class PourPlan:
    """The designed pour: the hold motion, the cut-off, their shaped commands and the tail.

    Angles are q_t (rad, negative: the pour tilts further than the lip). ``system`` is the
    controller's model at the pour's start (volume ``volume``); ``start`` the measured q_t.

    Parameters
    ----------
    system : PouringSystem. volume : m^3 in the tank at the start. pour_volume : m^3 to pour.
    start : rad. profile : PourProfile. loop : the law's tank row, or None (no feed-forward).
    horizon : s of the planned hold (the pour's timeout). dt : s, the command's grid.
    arm : (q1, q2), rad.

    The tail is the flow along ``|eta| = |q_p - q_d,t|``: ``q_p`` is the pendulum's response
    to the cut-off motion (eq. (1)'s 4th row, :func:`~slosh_model.dynamics.
    liquid_acceleration`, from rest), computed once at the nominal cut-off
    (:meth:`planned_cutoff`) and applied at any cut-off time (the motion's shape barely
    changes along the hold).
    """

    system: PouringSystem
    volume: float
    pour_volume: float
    """V_cmd, m^3."""
    start: float
    profile: PourProfile
    horizon: float
    loop: TankLoop | None = None
    dt: float = 1e-3
    arm: tuple[float, float] = (0.5 * math.pi, -0.5 * math.pi)
    """(q1, q2) held during the pour, rad: the pendulum's absolute angle depends on it."""
    _hold: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)
    _liquid: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        """Check the goal and tabulate the hold motion and its command."""
        check_volume(self.volume, self.system)
        if not (math.isfinite(self.pour_volume) and 0.0 < self.pour_volume < self.volume):
            raise ValueError(f'the pour volume must lie in (0, {self.volume:.6g}) m^3, '
                             f'got {self.pour_volume!r}')
        if not (math.isfinite(self.horizon) and self.horizon > self.profile.rise_time):
            raise ValueError(f'horizon must exceed the rise time, got {self.horizon!r}')
        coarse = np.arange(int(math.ceil(self.horizon / DESIGN_STEP)) + 1) * DESIGN_STEP
        angles = self._hold_angles(coarse)
        spline = CubicSpline(coarse, angles, bc_type='clamped')
        t = self.grid
        magnitude = spline(t)
        sigma, rate, acceleration, _ = septic_blend(t, self.profile.rise_time)
        # Blend in from the measured start over the rise: u = a + (|q0| - a(0)) (1 - sigma).
        lead = abs(self.start) - angles[0]
        motion = -(magnitude + lead * (1.0 - sigma))
        motion_rate = -(spline(t, 1) - lead * rate)
        motion_acceleration = -(spline(t, 2) - lead * acceleration)
        object.__setattr__(self, '_hold', (motion, motion_rate, motion_acceleration))
        object.__setattr__(self, '_liquid', np.zeros(self._tail_grid(0.0).size))
        object.__setattr__(self, '_liquid', self.liquid_response(self.planned_cutoff()))

    def _hold_angles(self, t: np.ndarray) -> np.ndarray:
        """|q_t| of the rise and hold on ``t`` (the inverse flow model along V(t))."""
        rates = flow_profile(t, self.profile)
        poured = np.concatenate([[0.0], np.cumsum(0.5 * (rates[1:] + rates[:-1]) * np.diff(t))])
        floor = 0.1 * self.volume  # the plan stops tilting when 90 % would have left
        angles = np.empty(t.shape)
        for k, (rate, left) in enumerate(zip(rates, self.volume - poured)):
            if left <= floor:
                angles[k:] = angles[k - 1]
                break
            try:
                angles[k] = surface_angle_for_rate(left, rate, self.system)
            except ValueError:  # the rate is beyond what is left: hold the last angle
                angles[k:] = angles[k - 1]
                break
        return angles

    @property
    def grid(self) -> np.ndarray:
        """Phase times of the tabulated command, s."""
        return np.arange(int(math.ceil(self.horizon / self.dt)) + 1) * self.dt

    @property
    def impulses(self) -> Shaper:
        """The shaper at the pendulum mode of the model at the start angle."""
        frequency, damping = pendulum_mode(self.system, self.start)
        return Shaper(self.profile.shaper, frequency, damping)

    @property
    def end_angle(self) -> float:
        """q_t where the cut-off stops: the remaining volume's onset angle less the margin."""
        return self.end_angle_for(self.volume - self.pour_volume)

    def end_angle_for(self, volume: float) -> float:
        """q_t of a cut-off that leaves ``volume`` m^3: its onset angle less the margin."""
        return -(onset_angle(volume, self.system) - self.profile.margin)

    def hold_motion(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unshaped rise-and-hold motion q_t, rate, acceleration at t (held past the grid)."""
        grid = self.grid
        motion, rate, acceleration = self._hold
        inside = np.asarray(t) <= grid[-1]
        return (np.interp(t, grid, motion), np.where(inside, np.interp(t, grid, rate), 0.0),
                np.where(inside, np.interp(t, grid, acceleration), 0.0))

    def unshaped_motion(self, t: np.ndarray, cutoff: float = math.inf,
                        end: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the unshaped motion with a cut-off at ``cutoff`` s towards ``end`` (rad).

        ``u = u_hold + (end - u_hold) sigma((t - t_c) / T_cut)``, from rest at ``start``
        before 0. ``end`` defaults to :attr:`end_angle`.
        """
        t = np.asarray(t, dtype=float)
        motion, rate, acceleration = self.hold_motion(np.maximum(t, 0.0))
        before = t < 0.0
        motion = np.where(before, self.start, motion)
        rate, acceleration = np.where(before, 0.0, rate), np.where(before, 0.0, acceleration)
        if math.isfinite(cutoff):
            end = self.end_angle if end is None else end
            sigma, sigma_rate, sigma_acceleration, _ = septic_blend(
                t - cutoff, self.profile.cutoff_duration)
            gap = end - motion
            motion, rate, acceleration = (
                motion + gap * sigma,
                rate + gap * sigma_rate - rate * sigma,
                acceleration + gap * sigma_acceleration - 2.0 * rate * sigma_rate
                - acceleration * sigma)
        return motion, rate, acceleration

    def motion(self, t: np.ndarray, cutoff: float = math.inf, end: float | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the shaped motion q_d,t, rate, acceleration: the shaper on the unshaped."""
        t = np.asarray(t, dtype=float)
        shaper = self.impulses
        totals = [np.zeros(t.shape) for _ in range(3)]
        for amplitude, at in zip(shaper.amplitudes, shaper.times):
            for total, part in zip(totals, self.unshaped_motion(t - at, cutoff, end)):
                total += amplitude * part
        return totals[0], totals[1], totals[2]

    @property
    def cutoff_length(self) -> float:
        """S from the cut-off's start until the shaped motion is at rest."""
        return self.profile.cutoff_duration + self.impulses.length

    def command(self, cutoff: float = math.inf, end: float | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, q_c, dq_c) on the grid: the command that makes the law track :meth:`motion`.

        With a loop, the PID is fed the increment of the feed-forward over its settled
        state at the start; the cut-off's part is the command of the difference of the two
        motions from ``cutoff`` on (zero before it), computed over the cut-off only: the
        table ends :data:`CUTOFF_SETTLING` s after the cut-off's motion is at rest.
        """
        t, command, command_rate = self._hold_command()
        if not math.isfinite(cutoff):
            return t, command.copy(), command_rate.copy()
        # The table ends CUTOFF_SETTLING s after the cut-off's motion (the command holds then).
        last = int(math.ceil((cutoff + self.cutoff_length + CUTOFF_SETTLING) / self.dt))
        t = np.arange(last + 1) * self.dt
        stop = min(last + 1, command.size)
        command = np.concatenate([command[:stop], np.full(last + 1 - stop, command[-1])])
        command_rate = np.concatenate([command_rate[:stop], np.zeros(last + 1 - stop)])
        first = int(math.floor(cutoff / self.dt))
        window = t[first:]
        cut = self.motion(window, cutoff, end)
        hold = self.motion(window)
        difference = [new - old for new, old in zip(cut, hold)]
        if self.loop is None:
            command[first:] += difference[0]
            command_rate[first:] += difference[1]
        else:
            extra, extra_rate = self.loop.command(window - window[0], *difference)
            command[first:] += extra
            command_rate[first:] += extra_rate
        return t, command, command_rate

    def _hold_command(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the rise-and-hold command on the grid (computed once)."""
        cached = self.__dict__.get('_hold_table')
        if cached is None:
            t = self.grid
            motion, rate, acceleration = self.motion(t)
            if self.loop is None:
                command, command_rate = motion, rate
            else:
                command, command_rate = self.loop.command(t, motion - motion[0], rate,
                                                          acceleration)
                command = command + motion[0]
            cached = (t, command, command_rate)
            object.__setattr__(self, '_hold_table', cached)
        return cached

    def _tail_grid(self, cutoff: float) -> np.ndarray:
        return cutoff + np.arange(int(math.ceil(self.cutoff_length / TAIL_STEP)) + 1) * TAIL_STEP

    def liquid_response(self, cutoff: float) -> np.ndarray:
        """q_p (rad) along the shaped cut-off from ``cutoff`` s, the liquid at rest there.

        Eq. (1)'s pendulum row with the tank on the motion and the arm held
        (:func:`~slosh_model.dynamics.liquid_acceleration`, semi-implicit Euler on the tail's
        grid), at the volume left after the pour.
        """
        t = self._tail_grid(cutoff)
        motion, rate, acceleration = self.motion(t, cutoff)
        coefficients = chain_coefficients(system_at_volume(self.system,
                                                           self.volume - self.pour_volume))
        angle = liquid_rate = 0.0
        response = np.empty(t.size)
        for k in range(t.size):
            response[k] = angle
            q = np.array([self.arm[0], self.arm[1], motion[k], angle])
            q_dot = np.array([0.0, 0.0, rate[k], liquid_rate])
            actuated = np.array([0.0, 0.0, acceleration[k]])
            liquid_rate += TAIL_STEP * float(liquid_acceleration(q, q_dot, actuated,
                                                                 coefficients))
            angle += TAIL_STEP * liquid_rate
        return response

    def tail(self, cutoff: float, volume: float, discharge_scale: float = 1.0,
             end: float | None = None) -> float:
        """Volume predicted to leave after a cut-off at ``cutoff`` s with ``volume`` left (m^3).

        The flow model (its C_d scaled by ``discharge_scale``) along the shaped cut-off
        motion, ``|eta| = |q_p - q_d,t|`` with the liquid's response (class docstring).
        """
        t = self._tail_grid(cutoff)
        angles = np.abs(self._liquid - self.motion(t, cutoff, end)[0])
        s = self.system
        return float(flow_along(volume, angles, TAIL_STEP, s.R, s.tank_depth, s.h_t,
                                s.discharge_coefficient * discharge_scale, s.g)[-1])

    def planned_poured(self, t: np.ndarray) -> np.ndarray:
        """Volume the nominal model pours along the hold motion by the times t (m^3)."""
        s = self.system
        return flow_along(self.volume, np.abs(self.motion(t)[0]), float(t[1] - t[0]), s.R,
                          s.tank_depth, s.h_t, s.discharge_coefficient, s.g)

    def planned_cutoff(self) -> float:
        """Return the nominal model's cut-off time (s): poured + tail = V_cmd along the plan.

        Raises ValueError if the plan's hold cannot pour the volume within the horizon.
        """
        t = np.arange(int(math.ceil(self.horizon / TAIL_STEP)) + 1) * TAIL_STEP
        poured = self.planned_poured(t)

        def excess(k: int) -> float:
            return poured[k] + self.tail(t[k], self.volume - poured[k]) - self.pour_volume

        low, high = 0, t.size - 1
        if excess(high) < 0.0:
            raise ValueError(f'the pour of {self.pour_volume:.4g} m^3 does not complete within '
                             f'{self.horizon:g} s at {self.profile.flow_rate:.4g} m^3/s')
        while high - low > 1:
            middle = (low + high) // 2
            low, high = (middle, high) if excess(middle) < 0.0 else (low, middle)
        return float(t[high])


__all__ = ['DEFAULT_FLOW_RATE', 'PourPlan', 'PourProfile', 'flow_along', 'flow_profile']
