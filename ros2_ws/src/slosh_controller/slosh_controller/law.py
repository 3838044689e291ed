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

from slosh_controller._law_kernel import (
    BACK_CALCULATION,
    CONDITIONAL,
    NO_ANTI_WINDUP,
    OUTPUT_SIZE,
    law_kernel,
)
from slosh_model.dynamics import arm_tank_inverse_dynamics, chain_coefficients
from slosh_model.parameters import PouringSystem
from slosh_model.trajectories import ArmTrajectory, HoldPosition, quintic_blend

AntiWindup = Literal['conditional', 'back_calculation', 'none']
ANTI_WINDUP_CODES = {'conditional': CONDITIONAL, 'back_calculation': BACK_CALCULATION,
                     'none': NO_ANTI_WINDUP}
ANTI_WINDUP_STRATEGIES: tuple[str, ...] = tuple(ANTI_WINDUP_CODES)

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

    def __post_init__(self) -> None:
        """Lay the settings out for the compiled law and start with a zero integral."""
        self._lay_out()
        self.reset()

    def _lay_out(self) -> None:
        """Arrange ``settings`` for the compiled law (again whenever they are replaced)."""
        s = self.settings
        self._laid_out = s
        gains = [np.asarray(value, dtype=float) for value in (s.gains.p, s.gains.i, s.gains.d)]
        shape = np.broadcast_shapes(*(value.shape for value in gains))
        self._gains = np.stack([np.broadcast_to(value, shape).reshape(-1) for value in gains],
                               axis=-1)
        self._limits = np.asarray(s.torque_limits, dtype=float)
        self._anti_windup = ANTI_WINDUP_CODES[s.anti_windup]
        self._model_coefficients = chain_coefficients(self.system).kernel_arguments[:3]

    def reset(self) -> None:
        """Zero the integral of e_t: a phase starts (eq. (4) integrates from t = 0)."""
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
        if s is not self._laid_out:  # new settings take effect at this cycle
            self._lay_out()
        arm = reference.arm(t)
        tank_command, tank_command_rate = reference.tank(t)
        batch = q_bar.shape[:-1]
        count = q_bar.size // 3
        out = np.empty((count, OUTPUT_SIZE))
        integral = np.array(np.broadcast_to(self.integral, batch), dtype=float).reshape(count)
        law_kernel(q_bar.reshape(count, 3), q_bar_dot.reshape(count, 3),
                   np.reshape(arm.position, (-1, 2)), np.reshape(arm.velocity, (-1, 2)),
                   np.reshape(arm.acceleration, (-1, 2)),
                   np.reshape(tank_command, -1).astype(float),
                   np.reshape(tank_command_rate, -1).astype(float), self._gains, integral,
                   reference.tank_pid, s.k1, s.k2, self._limits, self._anti_windup,
                   s.tracking_time, s.derivative_on_measurement, float(dt),
                   *self._model_coefficients, out)
        self.integral = integral.reshape(batch)
        out = out.reshape(batch + (OUTPUT_SIZE,))
        return LawOutput(
            generalized_force=out[..., 0:3], demanded_force=out[..., 3:6],
            effort=out[..., 13:16], saturated=out[..., 16:19] > 0.0,
            tracking_error=out[..., 6:9], p_term=out[..., 9], i_term=out[..., 10],
            d_term=out[..., 11], auxiliary_input=out[..., 12])
