r"""Partial inverse dynamics, eq. (3), plus a PID on the tank angle, eq. (4).

.. math::

    u = \bar C(\bar q, \dot{\bar q})\dot{\bar q} + \bar G(\bar q) + \bar D(\bar q) v,
    \qquad
    v = \begin{bmatrix} \ddot q_{d,1} + k_1 \dot e_1 + k_2 e_1 \\
                         \ddot q_{d,2} + k_1 \dot e_2 + k_2 e_2 \\
                         -k_1 \dot q_t - k_2 q_t + k_2 w_3 \end{bmatrix}

    w_3 = f_1 e_t + f_2 \dot e_t + f_3 \int_0^t e_t\,d\tau, \qquad e_t = q_{d,t} - q_t

with ``q_bar = [q1, q2, q_t]``, ``e_i = q_{d,i} - q_i`` and D-bar, C-bar, G-bar the 3x3 blocks
of the model's D, C, G with the pendulum set to 0 (``q_p = dq_p = 0``). The law never sees
the liquid: its inputs are joint measurements, the phase time and the phase's references.

Gains follow control_toolbox: ``p = f1``, ``i = f3``, ``d = f2``. The generalized forces are
saturated at ``|u_i| <= u_p,i`` (Section III) and then mapped to motor torques. Every array
argument may carry a leading batch shape, so the offline closed loop runs many plants at once
through this same code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from slosh_model.dynamics import arm_tank_inverse_dynamics, chain_coefficients
from slosh_model.joint_space import motor_torques
from slosh_model.parameters import PouringSystem
from slosh_model.trajectories import ArmTrajectory, HoldPosition, quintic_blend

AntiWindup = Literal['conditional', 'back_calculation', 'none']
ANTI_WINDUP_STRATEGIES: tuple[str, ...] = ('conditional', 'back_calculation', 'none')

Scalar = float | np.ndarray


@dataclass(frozen=True)
class PidGains:
    """PID gains of eq. (4): ``p = f1`` (1), ``i = f3`` (1/s), ``d = f2`` (s).

    Fields may be arrays of one batch shape, one candidate per element.
    """

    p: Scalar
    i: Scalar
    d: Scalar

    @classmethod
    def from_paper(cls, f1: Scalar, f2: Scalar, f3: Scalar) -> PidGains:
        """Gains from the paper's (f1, f2, f3)."""
        return cls(p=f1, i=f3, d=f2)

    def as_paper(self) -> tuple[Scalar, Scalar, Scalar]:
        """Return the paper's (f1, f2, f3) = (p, d, i)."""
        return self.p, self.d, self.i


@dataclass(frozen=True)
class LawSettings:
    """Constants of eqs. (3)-(4) and of the saturation."""

    gains: PidGains
    k1: float = 11.0
    """Derivative gain of eq. (3), 1/s."""
    k2: float = 30.0
    """Proportional gain of eq. (3), 1/s^2."""
    torque_limits: tuple[float, float, float] = (572.79, 191.69, 12.96)
    """u_p,i, N m, on the generalized forces."""
    anti_windup: AntiWindup = 'conditional'
    """Integrator policy while u_3 saturates."""
    tracking_time: float = 0.1
    """Back-calculation time constant T_t, s."""
    derivative_on_measurement: bool = False
    """Use -dq_t instead of de_t/dt (differs only for a moving tank reference)."""

    def __post_init__(self) -> None:
        """Reject settings that make the law meaningless, naming the field."""
        for name in ('k1', 'k2', 'tracking_time'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'LawSettings.{name} must be finite and > 0, got {value!r}')
        limits = np.asarray(self.torque_limits, dtype=float)
        if limits.shape != (3,) or not np.all(np.isfinite(limits) & (limits > 0.0)):
            raise ValueError(f'LawSettings.torque_limits must be 3 finite values > 0, '
                             f'got {self.torque_limits!r}')
        if self.anti_windup not in ANTI_WINDUP_STRATEGIES:
            raise ValueError(f'LawSettings.anti_windup must be one of {ANTI_WINDUP_STRATEGIES}, '
                             f'got {self.anti_windup!r}')
        for name in ('p', 'i', 'd'):
            if not np.all(np.isfinite(getattr(self.gains, name))):
                raise ValueError(f'gains.{name} must be finite')


@dataclass(frozen=True)
class TankReference:
    """Tank-angle command q_dt: a step to ``target`` (the paper's), or a quintic blend.

    ``blend_duration = 0`` is the step. Otherwise q_dt moves from ``start`` to ``target``.
    """

    target: float
    start: float = 0.0
    blend_duration: float = 0.0

    def __call__(self, t: Scalar) -> tuple[np.ndarray, np.ndarray]:
        """q_dt (rad) and dq_dt/dt (rad/s) at phase time t."""
        if self.blend_duration <= 0.0:
            return np.full(np.shape(t), self.target), np.zeros(np.shape(t))
        sigma, sigma_dot, _ = quintic_blend(t, self.blend_duration)
        span = self.target - self.start
        return self.start + sigma * span, sigma_dot * span


@dataclass(frozen=True)
class PhaseReference:
    """References of one phase: the arm trajectory and the tank command.

    With ``tank_pid = False`` the law holds: ``w_3 = q_dt`` (gravity compensation plus the
    inverse-dynamics PD), which is what the controller does with no goal active.
    """

    arm: ArmTrajectory
    tank: TankReference
    tank_pid: bool = True


def hold_reference(q_bar: np.ndarray) -> PhaseReference:
    """Hold the current pose q_bar = [q1, q2, q_t], with no PID."""
    return PhaseReference(arm=HoldPosition((float(q_bar[0]), float(q_bar[1]))),
                          tank=TankReference(target=float(q_bar[2])), tank_pid=False)


@dataclass(frozen=True)
class LawOutput:
    """One cycle of the law: shapes (..., 3) or (...)."""

    generalized_force: np.ndarray
    """u after saturation, N m."""
    demanded_force: np.ndarray
    """u of eq. (3) before saturation, N m."""
    effort: np.ndarray
    """Motor torques tau = (u1 + u3, u2 + u3, u3), N m."""
    saturated: np.ndarray
    """|u_i| > u_p,i before saturation."""
    tracking_error: np.ndarray
    """q_d - q for q1, q2 and q_t, rad."""
    p_term: np.ndarray
    i_term: np.ndarray
    d_term: np.ndarray
    auxiliary_input: np.ndarray
    """w_3 of eq. (4), rad."""


def partial_inverse_dynamics(q_bar: np.ndarray, q_bar_dot: np.ndarray, v: np.ndarray,
                             system: PouringSystem) -> np.ndarray:
    """Generalized forces of eq. (3), ``u = C-bar dq_bar + G-bar + D-bar v``, (..., 3) N m.

    D-bar, C-bar, G-bar are the model's 3x3 blocks with the pendulum set to 0.
    """
    return arm_tank_inverse_dynamics(q_bar, q_bar_dot, v, system)


def tank_inertia(system: PouringSystem) -> float:
    """D-bar_33 = D_33: the tank-and-liquid inertia about the CR, the gain from v3 to u3."""
    coefficients = chain_coefficients(system)
    return float(coefficients.inertia_products[2, 2] + coefficients.rotational_inertia[2, 2])


@dataclass
class TiltLaw:
    """The stateful controller of eqs. (3)-(4): it owns the PID integral of e_t.

    Parameters
    ----------
    system : PouringSystem — the controller's model (nominal Table I).
    settings : LawSettings.
    batch_shape : tuple — leading shape of the integral state (offline batches).
    """

    system: PouringSystem
    settings: LawSettings
    batch_shape: tuple[int, ...] = ()
    integral: np.ndarray = field(init=False)
    _tank_inertia: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Start with a zero integral."""
        self._tank_inertia = tank_inertia(self.system)
        self.reset()

    def reset(self) -> None:
        """Zero the integral of e_t: a phase starts (NOTES: eq. (4) integrates from t = 0)."""
        self.integral = np.zeros(self.batch_shape)

    def update(self, t: float, dt: float, q_bar: np.ndarray, q_bar_dot: np.ndarray,
               reference: PhaseReference) -> LawOutput:
        """Compute one cycle and advance the integral by ``dt``.

        Parameters
        ----------
        t : float, s — time since the phase started.
        dt : float, s — the control period, to the next cycle.
        q_bar, q_bar_dot : (..., 3) arrays — measured [q1, q2, q_t] (rad) and rates (rad/s).
        reference : PhaseReference.

        Returns
        -------
        LawOutput.
        """
        s = self.settings
        arm = reference.arm(t)
        tank_command, tank_command_rate = reference.tank(t)
        arm_error = arm.position - q_bar[..., :2]
        arm_error_rate = arm.velocity - q_bar_dot[..., :2]
        tank_error = tank_command - q_bar[..., 2]
        tank_rate = q_bar_dot[..., 2]
        tank_error_rate = -tank_rate if s.derivative_on_measurement else (
            tank_command_rate - tank_rate)

        if reference.tank_pid:
            p_term = s.gains.p * tank_error
            i_term = s.gains.i * self.integral
            d_term = s.gains.d * tank_error_rate
            auxiliary = p_term + i_term + d_term
        else:
            p_term = i_term = d_term = np.zeros(np.shape(tank_error))
            auxiliary = tank_command + np.zeros(np.shape(tank_error))

        arm_acceleration = arm.acceleration + s.k1 * arm_error_rate + s.k2 * arm_error
        tank_acceleration = -s.k1 * tank_rate - s.k2 * q_bar[..., 2] + s.k2 * auxiliary
        v = np.concatenate([arm_acceleration, tank_acceleration[..., None]], axis=-1)
        demanded = partial_inverse_dynamics(q_bar, q_bar_dot, v, self.system)

        limits = np.asarray(s.torque_limits)
        applied = np.clip(demanded, -limits, limits)
        saturated = np.abs(demanded) > limits
        if reference.tank_pid:
            self._integrate(tank_error, dt, demanded[..., 2], applied[..., 2])
        return LawOutput(
            generalized_force=applied,
            demanded_force=demanded,
            effort=motor_torques(applied),
            saturated=saturated,
            tracking_error=np.concatenate([arm_error, tank_error[..., None]], axis=-1),
            p_term=np.asarray(p_term), i_term=np.asarray(i_term), d_term=np.asarray(d_term),
            auxiliary_input=np.asarray(auxiliary),
        )

    def _integrate(self, tank_error: np.ndarray, dt: float, demanded_u3: np.ndarray,
                   applied_u3: np.ndarray) -> None:
        """Advance the integral of e_t with the chosen anti-windup policy.

        u_3 grows with w_3 at the rate ``k2 * D-bar_33`` (> 0). Conditional integration skips
        a step that would push a saturated u_3 further out. Back-calculation feeds back the
        w_3 excess ``(u3_sat - u3) / (k2 D-bar_33)`` with the time constant T_t.
        """
        s = self.settings
        rate = tank_error
        if s.anti_windup == 'conditional':
            pushing_out = (demanded_u3 != applied_u3) & (
                np.sign(demanded_u3) * np.sign(s.gains.i) * tank_error > 0.0)
            rate = np.where(pushing_out, 0.0, tank_error)
        elif s.anti_windup == 'back_calculation':
            excess = (applied_u3 - demanded_u3) / (s.k2 * self._tank_inertia)
            gain = np.asarray(s.gains.i, dtype=float)
            safe_gain = np.where(gain == 0.0, 1.0, gain)
            rate = tank_error + np.where(gain == 0.0, 0.0,
                                         excess / (safe_gain * s.tracking_time))
        self.integral = self.integral + rate * dt
