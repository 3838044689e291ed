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
saturated at ``|u_i| <= u_p,i`` (Section III) and then mapped to motor torques
``tau = (u1 + u3, u2 + u3, u3)``, which are clipped to the motors' limits (the description's
``design.motor_limits``); u is then the one the clipped tau applies. Every array
argument may carry a leading batch shape, so the offline closed loop runs many plants at once
through this same code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from slosh_controller.law_kernel import (
    ANTIWINDUP_CODES,
    LAW_CONSTANTS,
    LAW_INPUT,
    LAW_OUTPUT,
    LAW_REFERENCE,
    control_cycle,
    law_kernel,
)
from slosh_model.dynamics import (
    ChainCoefficients,
    SystemLike,
    arm_tank_inverse_dynamics,
    chain_coefficients,
)
from slosh_model.joint_space import motor_torques
from slosh_model.parameters import PouringSystem
from slosh_model.tank_reference import TankLoop
from slosh_model.trajectories import ArmTrajectory, HoldPosition, JointReference, quintic_blend

AntiwindupStrategy = Literal['back_calculation', 'conditional_integration', 'none']
ANTIWINDUP_STRATEGIES: tuple[str, ...] = tuple(ANTIWINDUP_CODES)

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
    """Constants of eqs. (3)-(4) and of the saturation (control_toolbox's PID names)."""

    gains: PidGains
    k1: float = 11.0
    """Derivative gain of eq. (3), 1/s."""
    k2: float = 30.0
    """Proportional gain of eq. (3), 1/s^2."""
    torque_limits: tuple[float, float, float] = (572.79, 191.69, 12.96)
    """u_p,i, N m, on the generalized forces."""
    motor_limits: tuple[float, float, float] | None = None
    """N m on the motor torques tau = (u1 + u3, u2 + u3, u3) (the description's
    ``design.motor_limits``); None = what the u limits need, so that the clip never binds."""
    antiwindup_strategy: AntiwindupStrategy = 'back_calculation'
    """PID integrator policy while u_3 saturates (control_toolbox's names)."""
    tracking_time_constant: float = 0.1
    """Back-calculation time constant T_t, s."""
    derivative_on_measurement: bool = False
    """Use -dq_t instead of de_t/dt (differs only for a moving tank reference)."""

    def __post_init__(self) -> None:
        """Reject settings that make the law meaningless, naming the field."""
        for name in ('k1', 'k2', 'tracking_time_constant'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'LawSettings.{name} must be finite and > 0, got {value!r}')
        limits = np.asarray(self.torque_limits, dtype=float)
        if limits.shape != (3,) or not np.all(np.isfinite(limits) & (limits > 0.0)):
            raise ValueError(f'LawSettings.torque_limits must be 3 finite values > 0, '
                             f'got {self.torque_limits!r}')
        motors = np.asarray(self.motor_limit_values, dtype=float)
        if motors.shape != (3,) or not np.all(np.isfinite(motors) & (motors > 0.0)):
            raise ValueError(f'LawSettings.motor_limits must be 3 finite values > 0, '
                             f'got {self.motor_limits!r}')
        if self.antiwindup_strategy not in ANTIWINDUP_STRATEGIES:
            raise ValueError(f'LawSettings.antiwindup_strategy must be one of '
                             f'{ANTIWINDUP_STRATEGIES}, got {self.antiwindup_strategy!r}')
        for name in ('p', 'i', 'd'):
            if not np.all(np.isfinite(getattr(self.gains, name))):
                raise ValueError(f'gains.{name} must be finite')

    def tank_loop(self) -> TankLoop:
        """Return the tank row of eqs. (3)-(4) these settings run, for a shaped reference.

        The one place the law's settings become a :class:`~slosh_model.tank_reference.TankLoop`
        (scalar gains only), with every option of the tank row the feed-forward depends on:
        ``derivative_on_measurement`` changes the PID's output along the motion. The
        saturation and the anti-windup strategy act only when u_3 saturates, which the
        feed-forward does not model.
        """
        return TankLoop(k1=self.k1, k2=self.k2, p=float(self.gains.p), i=float(self.gains.i),
                        d=float(self.gains.d),
                        derivative_on_measurement=self.derivative_on_measurement)

    @property
    def motor_limit_values(self) -> tuple[float, float, float]:
        """N m: ``motor_limits``, or what the u limits need, ``motor_torques(u_p)``."""
        if self.motor_limits is not None:
            return self.motor_limits
        return tuple(float(value) for value in motor_torques(np.asarray(self.torque_limits,
                                                                        dtype=float)))


def law_constants(settings: LawSettings, system: SystemLike) -> np.ndarray:
    """Build the :data:`~slosh_controller.law_kernel.LAW_CONSTANTS` record (shape (1,)).

    The one place where ``settings`` and the controller model (one plant) are laid out for
    the compiled law; the node, ``TiltLaw``, the offline closed loop and the tuner call it.
    """
    coefficients = system if isinstance(system, ChainCoefficients) else (
        chain_coefficients(system))
    (products, cross_products, gravity_torques, gravity_cross_torques, rotational_inertia,
     _) = coefficients.kernel_arguments
    if products.shape[0] != 1:
        raise ValueError('the controller model is one plant, got a batch')
    constants = np.zeros(1, LAW_CONSTANTS)
    record = constants[0]
    record['k1'], record['k2'] = settings.k1, settings.k2
    record['torque_limits'] = settings.torque_limits
    record['motor_limits'] = settings.motor_limit_values
    record['antiwindup_strategy'] = ANTIWINDUP_CODES[settings.antiwindup_strategy]
    record['tracking_time_constant'] = settings.tracking_time_constant
    record['derivative_on_measurement'] = settings.derivative_on_measurement
    record['products'] = products[0]
    record['gravity_torques'] = gravity_torques[0]
    record['rotational_inertia'] = rotational_inertia[0]
    record['cross_products'] = cross_products[0]
    record['gravity_cross_torques'] = gravity_cross_torques[0]
    return constants


@dataclass(frozen=True)
class TankReference:
    """Tank-angle command q_dt: a step to ``target`` (the paper's), or a quintic blend.

    ``blend_duration = 0`` is the step. Otherwise q_dt moves from ``start`` to ``target``.
    """

    target: float
    start: float = 0.0
    blend_duration: float = 0.0

    @property
    def motion_end(self) -> float:
        """Phase time (s) at which the desired tank motion is at rest."""
        return max(self.blend_duration, 0.0)

    @property
    def horizon(self) -> float:
        """Phase time (s) after which the command is constant."""
        return self.motion_end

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


def reference_records(arm: JointReference, tank_command: Scalar, tank_command_rate: Scalar,
                      tank_pid: bool = True) -> np.ndarray:
    """:data:`~slosh_controller.law_kernel.LAW_REFERENCE` records of evaluated references.

    ``arm`` holds (..., 2) arrays; the tank command and rate broadcast against ``...``.
    """
    shape = np.broadcast_shapes(np.shape(arm.position)[:-1], np.shape(tank_command),
                                np.shape(tank_command_rate))
    records = np.zeros(shape, LAW_REFERENCE)
    records['arm_position'] = arm.position
    records['arm_velocity'] = arm.velocity
    records['arm_acceleration'] = arm.acceleration
    records['tank_command'] = tank_command
    records['tank_command_rate'] = tank_command_rate
    records['tank_pid'] = tank_pid
    return records


def reference_table(reference: PhaseReference, t: Scalar) -> np.ndarray:
    """Evaluate the phase's references at the times t (s): LAW_REFERENCE records, t's shape."""
    tank_command, tank_command_rate = reference.tank(t)
    return reference_records(reference.arm(t), tank_command, tank_command_rate,
                             reference.tank_pid)


def law_inputs(q_bar: np.ndarray, q_bar_dot: np.ndarray, references: np.ndarray,
               gains: PidGains, i_term: Scalar, dt: float = 0.0) -> np.ndarray:
    """:data:`~slosh_controller.law_kernel.LAW_INPUT` records, broadcast to one batch shape.

    ``q_bar``, ``q_bar_dot`` (..., 3); ``references`` LAW_REFERENCE records; gains and the
    PID's integral term ``i_term`` (``i * int e_t dt``) scalars or arrays.
    """
    gain_stack = np.stack(np.broadcast_arrays(*(np.asarray(value, dtype=float) for value in
                                                (gains.p, gains.i, gains.d))), axis=-1)
    shape = np.broadcast_shapes(np.shape(q_bar)[:-1], np.shape(q_bar_dot)[:-1],
                                references.shape, gain_stack.shape[:-1], np.shape(i_term))
    inputs = np.zeros(shape, LAW_INPUT)
    inputs['q_bar'], inputs['q_bar_dot'] = q_bar, q_bar_dot
    for name in LAW_REFERENCE.names:
        inputs[name] = references[name]
    inputs['gains'] = gain_stack
    inputs['i_term'] = i_term
    inputs['dt'] = dt
    return inputs


def evaluate_law(inputs: np.ndarray, constants: np.ndarray) -> np.ndarray:
    """Eqs. (3)-(4) for LAW_INPUT records of any shape: LAW_OUTPUT records of that shape."""
    flat = np.ascontiguousarray(inputs).reshape(-1)
    out = np.zeros(flat.shape, LAW_OUTPUT)
    law_kernel(flat, constants, out)
    return out.reshape(inputs.shape)


def law_on_the_arm_path(arm: JointReference, q_t: np.ndarray, q_t_rate: np.ndarray,
                        tank_command: Scalar, gains: PidGains, i_term: Scalar,
                        settings: LawSettings, system: SystemLike) -> LawOutput:
    """Eqs. (3)-(4) with the arm exactly on its references and the tank at ``q_t``.

    ``q_bar = (q_d1, q_d2, q_t)``, ``dq_bar = (dq_d1, dq_d2, dq_t)`` on the samples of
    ``arm`` (..., 2), for a constant tank command: what constraint (e) of the tuner checks.
    ``q_t``, ``q_t_rate`` and ``i_term`` (``i * int e_t dt``) broadcast against ``...``.
    """
    shape = np.broadcast_shapes(np.shape(q_t), np.shape(arm.position)[:-1])
    q_bar = np.empty(shape + (3,))
    q_bar_dot = np.empty(shape + (3,))
    q_bar[..., :2], q_bar[..., 2] = arm.position, q_t
    q_bar_dot[..., :2], q_bar_dot[..., 2] = arm.velocity, q_t_rate
    inputs = law_inputs(q_bar, q_bar_dot, reference_records(arm, tank_command, 0.0), gains,
                        i_term)
    return LawOutput.from_records(evaluate_law(inputs, law_constants(settings, system)))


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
    motor_saturated: np.ndarray
    """|tau_i| > the motor limit i before the clip of tau."""
    tracking_error: np.ndarray
    """q_d - q for q1, q2 and q_t, rad."""
    p_term: np.ndarray
    i_term: np.ndarray
    """The PID's integral term ``i * int e_t dt`` used in this cycle."""
    d_term: np.ndarray
    auxiliary_input: np.ndarray
    """w_3 of eq. (4), rad."""

    @classmethod
    def from_records(cls, out: np.ndarray) -> LawOutput:
        """Name the fields of LAW_OUTPUT records."""
        return cls(generalized_force=out['generalized_force'],
                   demanded_force=out['demanded_force'], effort=out['effort'],
                   saturated=out['saturated'].astype(bool),
                   motor_saturated=out['motor_saturated'].astype(bool),
                   tracking_error=out['tracking_error'], p_term=out['p_term'],
                   i_term=out['i_term'], d_term=out['d_term'],
                   auxiliary_input=out['auxiliary_input'])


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
    """The stateful controller of eqs. (3)-(4): it owns the PID's integral term.

    Parameters
    ----------
    system : PouringSystem — the controller's model (nominal Table I).
    settings : LawSettings.
    batch_shape : tuple — leading shape of the integral state (offline batches).

    ``i_term`` is control_toolbox's: ``i * int e_t dt``, so replacing ``settings.gains``
    (a live retune) leaves w_3 continuous in the integral part.
    """

    system: PouringSystem
    settings: LawSettings
    batch_shape: tuple[int, ...] = ()
    i_term: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        """Lay the settings out for the compiled law and start with a zero integral term."""
        self._lay_out()
        self.reset()

    def _lay_out(self) -> None:
        """Build the constants record of ``settings`` (again whenever they are replaced)."""
        self._laid_out = self.settings
        self.constants = law_constants(self.settings, self.system)

    def reset(self) -> None:
        """Zero the integral term: a phase starts (eq. (4) integrates from t = 0)."""
        self.i_term = np.zeros(self.batch_shape)

    def update(self, t: float, dt: float, q_bar: np.ndarray, q_bar_dot: np.ndarray,
               reference: PhaseReference) -> LawOutput:
        """Compute one cycle and advance the integral term by ``dt``.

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
        if self.settings is not self._laid_out:  # new settings take effect at this cycle
            self._lay_out()
        inputs = law_inputs(q_bar, q_bar_dot, reference_table(reference, t),
                            self.settings.gains, self.i_term, float(dt))
        out = evaluate_law(inputs, self.constants)
        self.i_term = out['next_i_term'].copy()
        return LawOutput.from_records(out)


class ControlCycle:
    """The law for one state at a time, with every record preallocated: the 1 kHz path.

    One call (:meth:`__call__`) is one compiled call of
    :func:`~slosh_controller.law_kernel.control_cycle`: references looked up in the phase's
    table, eqs. (3)-(4), the integral term advanced. The same law as :class:`TiltLaw`
    (``law_kernel.law_cycle``); :attr:`output` names the last cycle's results.

    ``settings`` may be replaced from another thread (a parameter change): the constants and
    gains are swapped in one assignment and take effect at the next cycle; the integral term
    is kept (bumpless, control_toolbox's ``i_term``).
    """

    def __init__(self, system: SystemLike, settings: LawSettings) -> None:
        self._coefficients = system if isinstance(system, ChainCoefficients) else (
            chain_coefficients(system))
        self._state = np.zeros(1, LAW_INPUT)
        self._out = np.zeros(1, LAW_OUTPUT)
        self.output = self._out[0]
        """The last cycle's LAW_OUTPUT record (fields by name)."""
        self.effort = self._out['effort'][0]
        """Views of the last cycle's motor torques tau (3,) N m, u before saturation, the
        saturation flags of u and of tau and q_d - q (the node reads these without
        allocating)."""
        self.demanded_force = self._out['demanded_force'][0]
        self.saturated = self._out['saturated'][0]
        self.motor_saturated = self._out['motor_saturated'][0]
        self.tracking_error = self._out['tracking_error'][0]
        self.settings = settings
        self._table, self._step = np.zeros(1, LAW_REFERENCE), 1.0

    @property
    def settings(self) -> LawSettings:
        """The law's settings; assigning new ones takes effect at the next cycle."""
        return self._settings

    @settings.setter
    def settings(self, settings: LawSettings) -> None:
        gains = np.array([settings.gains.p, settings.gains.i, settings.gains.d], dtype=float)
        self._parameters = (law_constants(settings, self._coefficients), gains)
        self._settings = settings

    def use_system(self, system: SystemLike) -> None:
        """Compute with another plant model (a new liquid level) from the next cycle."""
        self._coefficients = chain_coefficients(system)
        self.settings = self._settings

    @property
    def i_term(self) -> float:
        """The PID's integral term ``i * int e_t dt`` for the next cycle."""
        return float(self._state['i_term'][0])

    @i_term.setter
    def i_term(self, value: float) -> None:
        self._state['i_term'] = value

    def start(self, reference: PhaseReference, step: float, duration: float,
              reset: bool = True) -> None:
        """Run ``reference`` from phase time 0.

        It is tabulated on ``t_k = k step`` (s) over [0, duration]; ``reset`` zeroes the
        integral term (eq. (4) integrates from 0).
        """
        steps = max(int(math.ceil(duration / step - 1e-9)), 0)
        self._table = reference_table(reference, np.arange(steps + 1) * step)
        self._step = step
        if reset:
            self._state['i_term'] = 0.0

    def __call__(self, q_bar: tuple[float, float, float],
                 q_bar_dot: tuple[float, float, float], phase_time: float,
                 dt: float) -> bool:
        """Compute one cycle; True if tau is finite and u within its limits (send it)."""
        constants, gains = self._parameters
        return control_cycle(q_bar, q_bar_dot, phase_time, dt, self._table, self._step, gains,
                             self._state, constants, self._out)
