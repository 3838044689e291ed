"""Parameters of ``/slosh_controller``: the spec table, the settings object, validation.

One :class:`~slosh_common.parameter_spec.ParameterSpec` per parameter is the single source
of truth: the node declares them in one loop, ``config/controller.yaml`` lists the same
defaults (a test checks it), and the docs render :data:`PARAMETERS` with ``markdown_table``.
This module does not import rclpy, so validation is tested without ROS.

Validation (:func:`validate`) merges the proposed values over the current ones and checks the
whole candidate: every spec rule (type, finite, range, array length), then the cross-field
rule that the linearized closed loop of eqs. (5)-(6) (``closed_loop.linearize``, the
``'locked'`` model at ``q_t0 = -eta_c``, with the candidate ``k1``, ``k2``) augmented with the
PID integral has every pole in the open left half plane.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import numpy as np

from slosh_common.parameter_spec import ParameterSpec, check_all, settings_base
from slosh_controller.law import ANTIWINDUP_STRATEGIES, LawSettings, PidGains
from slosh_model.description import load_config
from slosh_model.parameters import DEFAULT_JOINT_NAMES, ModelConfig
from slosh_model.pour_design import DEFAULT_FLOW_RATE
from slosh_model.tank_reference import (
    BACKWARD_SHAPING,
    FORWARD_SHAPING,
    TANK_REFERENCES,
    ShapingParameters,
    TankLoop,
)

_DESIGN = load_config().design
_PAPER = PidGains.from_paper(*_DESIGN.paper_gains)

EXECUTORS: tuple[str, ...] = ('events', 'multi_threaded')
VOLUME_FEEDBACKS: tuple[str, ...] = ('model', 'load_cell')
REALTIME_PRIORITY = 20
"""The ``realtime_priority`` for a realtime loop: above the plant's loop thread (10).

Measured on 2 cores beside the 1 kHz plant and an observer (bench/bench_controller.py): 0.005 %
of the states unanswered against 0.19 % with normal scheduling (docs/BENCHMARKS.md)."""

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec('gains.p', float, float(_PAPER.p),
                  "PID proportional gain on e_t = q_dt - q_t, eq. (4); the paper's f1 "
                  '(w3 in rad per rad of e_t). Live: next cycle.', unit='1',
                  minimum=-1e3, maximum=1e3,
                  constraints='closed loop linearized at q_t0 = -eta_c must be stable'),
    ParameterSpec('gains.i', float, float(_PAPER.i),
                  "PID integral gain on the integral of e_t, eq. (4); the paper's f3. "
                  'Live: next cycle, bumpless (the state is the integral term i * int e_t, '
                  'as in control_toolbox).', unit='1/s',
                  minimum=-1e3, maximum=1e3,
                  constraints='closed loop linearized at q_t0 = -eta_c must be stable'),
    ParameterSpec('gains.d', float, float(_PAPER.d),
                  "PID derivative gain on de_t/dt, eq. (4); the paper's f2. Live: next cycle.",
                  unit='s', minimum=-1e3, maximum=1e3,
                  constraints='closed loop linearized at q_t0 = -eta_c must be stable'),
    ParameterSpec('k1', float, float(_DESIGN.k1),
                  'Derivative gain of the inverse-dynamics PD, eq. (3). Live: next cycle.',
                  unit='1/s', minimum=1e-6, maximum=1e4),
    ParameterSpec('k2', float, float(_DESIGN.k2),
                  'Proportional gain of the inverse-dynamics PD, eq. (3). Live: next cycle.',
                  unit='1/s^2', minimum=1e-6, maximum=1e6),
    ParameterSpec('torque_limits', float, tuple(float(v) for v in _DESIGN.torque_limits),
                  'Limits u_p,i on the generalized forces u (Section III); u is saturated '
                  'there, then mapped to motor torques.', unit='N m', minimum=1e-9,
                  maximum=1e6, array=True, length=3, constraints='3 finite values > 0'),
    ParameterSpec('motor_limits', float, tuple(float(v) for v in _DESIGN.motor_limits),
                  'Limits on the motor torques tau = (u1 + u3, u2 + u3, u3) (the '
                  "description's design.motor_limits): tau is clipped there after u, and a "
                  'cycle whose tau is beyond them sends nothing.', unit='N m', minimum=1e-9,
                  maximum=1e6, array=True, length=3, read_only=True,
                  constraints='3 finite values > 0'),
    ParameterSpec('joint_names', str, DEFAULT_JOINT_NAMES,
                  'JointState names of (arm joint 1, arm joint 2, tank joint), in command '
                  "order (default: the description's joint_map names; its signs and offsets "
                  'convert them to the model, docs/CONVENTIONS.md); other joints in the '
                  'message are ignored.', read_only=True, array=True, length=3),
    ParameterSpec('settle_tolerance', float, 0.01,
                  'A tilt settles when |e_t| <= this (and |dq_t| <= settle_rate_tolerance) '
                  'for settle_dwell, after the arm motion.', unit='rad', minimum=1e-9,
                  maximum=1.0),
    ParameterSpec('settle_rate_tolerance', float, 0.05,
                  '|dq_t| bound of the settle rule.', unit='rad/s', minimum=1e-9,
                  maximum=10.0),
    ParameterSpec('settle_dwell', float, 0.2,
                  'Phase time the settle conditions must hold without a break.', unit='s',
                  minimum=0.0, maximum=10.0),
    ParameterSpec('default_tilt_timeout', float, 30.0,
                  'Phase-time (plant s) limit of a Tilt goal whose timeout is 0.', unit='s',
                  minimum=1e-3, maximum=3600.0),
    ParameterSpec('state_timeout', float, 0.1,
                  'Wall time without a valid joint state after which the controller stops '
                  'commanding and reports state_stale.', unit='s', minimum=1e-3,
                  maximum=60.0),
    ParameterSpec('nominal_period', float, 1e-3,
                  'Integration step assumed before two valid states gave the plant period.',
                  unit='s', minimum=1e-6, maximum=1.0),
    ParameterSpec('antiwindup_strategy', str, 'back_calculation',
                  "PID integrator policy while u_3 saturates (control_toolbox's names): "
                  'back_calculation bounds the integral term in a saturated limit cycle; '
                  'conditional_integration stops it only while the clamp holds.',
                  choices=ANTIWINDUP_STRATEGIES),
    ParameterSpec('tracking_time_constant', float, 0.1,
                  'Back-calculation time constant T_t (antiwindup_strategy = '
                  'back_calculation).', unit='s', minimum=1e-6, maximum=1e3),
    ParameterSpec('derivative_on_measurement', bool, False,
                  'PID derivative on -dq_t instead of de_t/dt (same for a constant target; '
                  "the 'zvd' reference is designed for either)."),
    ParameterSpec('status_decimation', int, 100,
                  'Publish ~/status every N control cycles (default 100: 10 Hz at 1 kHz; '
                  '1 = every cycle, e.g. for a recording in lockstep).',
                  minimum=1, maximum=10000),
    ParameterSpec('feedback_period', float, 0.04,
                  'Wall time between Tilt feedback messages (25 Hz; 0 = every cycle).',
                  unit='s', minimum=0.0, maximum=10.0),
    ParameterSpec('tank_reference', str, 'step',
                  "Tank reference of a Tilt goal whose tank_reference is '': 'step' (the "
                  "paper's step command) or 'zvd' (the model-designed ZVD-shaped motion fed "
                  'forward, docs/CONVENTIONS.md). Live: next goal.', choices=TANK_REFERENCES),
    ParameterSpec('zvd.forward', float, (FORWARD_SHAPING.delay, FORWARD_SHAPING.duration,
                                         FORWARD_SHAPING.offset),
                  "The 'zvd' reference's free parameters of a forward tilt: [delay (s after "
                  'the goal starts), duration (s of the blend), offset (rad short of the '
                  'target)]. Live: next goal.', unit='s, s, rad', minimum=-60.0,
                  maximum=60.0, array=True, length=3,
                  constraints='duration > 0, delay >= -duration (a lead), offset >= 0'),
    ParameterSpec('zvd.backward', float, (BACKWARD_SHAPING.delay, BACKWARD_SHAPING.duration,
                                          BACKWARD_SHAPING.offset),
                  "The same for a backward tilt. Live: next goal.", unit='s, s, rad',
                  minimum=-60.0, maximum=60.0, array=True, length=3,
                  constraints='duration > 0, delay >= -duration (a lead), offset >= 0'),
    ParameterSpec('state_queue_depth', int, 1,
                  'Depth of the /joint_states reader: 1 answers the newest state after a late '
                  'cycle; more queues bursts (e.g. states published back to back by a test).',
                  minimum=1, maximum=1000, read_only=True),
    ParameterSpec('executor', str, 'events',
                  'Executor of the node process: the EventsExecutor (one thread) or a '
                  'two-thread MultiThreadedExecutor.', choices=EXECUTORS, read_only=True),
    ParameterSpec('realtime_priority', int, 0,
                  'SCHED_FIFO priority of every thread of the node process, the DDS threads '
                  'that wake it on a joint state included (0 = normal scheduling). For a '
                  f'realtime loop with a driver, {REALTIME_PRIORITY} (slosh-pour --realtime '
                  'uses it): the node waits between states, so FIFO only makes it answer at '
                  'once; on a 2-core machine beside a 1 kHz plant and an observer it leaves a '
                  'fraction of the states unanswered that 0 does (docs/BENCHMARKS.md). Off by '
                  'default: in lockstep there is no deadline, and a FIFO controller starves the '
                  'normally scheduled recorder and tools on a small machine. Without the '
                  'privilege (CAP_SYS_NICE / rtprio limit) the node logs it and runs normally.',
                  minimum=0, maximum=98, read_only=True),
    ParameterSpec('autostart', bool, False,
                  'true: configure and activate the node at start, so it commands from the '
                  'first joint state. false (a managed controller, as in ros2_control): it '
                  'waits unconfigured for `ros2 lifecycle set /slosh_controller configure`, '
                  'then `activate` (lifecycle_msgs ChangeState on ~/change_state), and sends '
                  'nothing until active.', read_only=True),
    ParameterSpec('volume_feedback', str, 'model',
                  "A Pour goal's volume estimate: 'model' (the flow model along the observed "
                  "pendulum) or 'load_cell' (corrected by /slosh_plant_sim/load_cell). Live: "
                  'next goal.', choices=VOLUME_FEEDBACKS),
    ParameterSpec('load_cell.noise', float, 0.005,
                  "Standard deviation of a load-cell sample as a fraction of the full tank's "
                  "weight, the filter's measurement noise (volume_feedback = load_cell). "
                  'Live: next goal.', unit='1', minimum=1e-6, maximum=1.0),
    ParameterSpec('pour.flow_rate', float, DEFAULT_FLOW_RATE,
                  "Hold flow rate of a Pour goal whose flow_rate is 0 (the profile rises to "
                  'it, holds it, and cuts off). Live: next goal.', unit='m^3/s',
                  minimum=1e-7, maximum=1e-2),
    ParameterSpec('pour.timeout', float, 30.0,
                  'Phase-time (plant s) limit of a Pour goal whose timeout is 0: the cut-off '
                  'starts at the latest then. Live: next goal.', unit='s', minimum=1.0,
                  maximum=3600.0),
)
"""The controller's parameters (names of docs/INTERFACES.md plus the node's own)."""

_BY_NAME = {spec.name: spec for spec in PARAMETERS}
GAIN_NAMES = ('gains.p', 'gains.i', 'gains.d', 'k1', 'k2')
"""Parameters the stability rule depends on."""


class ControllerSettings(settings_base('ControllerSettingsFields', PARAMETERS)):
    """All parameter values in force, as one immutable object swapped in a single step.

    One field per row of :data:`PARAMETERS` (``gains.p`` -> ``gains_p``, ``zvd.forward`` ->
    ``zvd_forward``: :func:`~slosh_common.parameter_spec.settings_field`), made by the same
    :func:`~slosh_common.parameter_spec.settings_base` as the plant's settings;
    ``from_values``, ``values`` and ``merged`` speak parameter names.
    """

    @property
    def gains(self) -> PidGains:
        """The PID gains of eq. (4), ``gains.p``, ``gains.i``, ``gains.d`` by name."""
        return PidGains(p=self.gains_p, i=self.gains_i, d=self.gains_d)

    @property
    def shaping(self) -> tuple[ShapingParameters, ShapingParameters]:
        """The 'zvd' reference's free parameters of (forward, backward) tilts."""
        return (ShapingParameters(*self.zvd_forward), ShapingParameters(*self.zvd_backward))

    def tank_loop(self) -> TankLoop:
        """Return the law's tank row and PID, which a shaped reference is designed for."""
        return self.law_settings().tank_loop()

    def law_settings(self) -> LawSettings:
        """Build the :class:`~slosh_controller.law.LawSettings` of these values."""
        return LawSettings(gains=self.gains, k1=self.k1, k2=self.k2,
                           torque_limits=self.torque_limits,
                           motor_limits=self.motor_limits,
                           antiwindup_strategy=self.antiwindup_strategy,
                           tracking_time_constant=self.tracking_time_constant,
                           derivative_on_measurement=self.derivative_on_measurement)


@lru_cache(maxsize=32)
def _linear_loop(k1: float, k2: float, config: ModelConfig | None = None) -> Any:
    from slosh_controller.closed_loop import linearize
    return linearize(config, model='locked', k1=k1, k2=k2)


def unstable_reason(p: float, i: float, d: float, k1: float, k2: float,
                    config: ModelConfig | None = None) -> str:
    """'' if the linearized closed loop with these gains is stable, else the reason.

    The loop is eqs. (5)-(6) (``linearize(model='locked', k1=k1, k2=k2)``, around
    ``q_t0 = -eta_c``) augmented with the PID integral; stable means every pole has a
    negative real part.
    """
    poles = _linear_loop(k1, k2, config).poles(PidGains(p=p, i=i, d=d))
    worst = float(np.max(poles.real))
    if not math.isfinite(worst) or worst >= 0.0:
        return (f'gains.p={p!r}, gains.i={i!r}, gains.d={d!r} with k1={k1!r}, k2={k2!r}: '
                f'the linearized closed loop is unstable (rule: every pole real part < 0; '
                f'max real part {worst:.4g})')
    return ''


def validate(changes: Mapping[str, Any], current: ControllerSettings,
             config: ModelConfig | None = None) -> str:
    """'' if ``changes`` merged over ``current`` is a valid set, else the first reason.

    ``config`` is the node's description (the stability rule's plant; default Table I).

    Names this node does not own are left alone (rclpy warns against rejecting them).
    """
    own = {name: value for name, value in changes.items() if name in _BY_NAME}
    reason = check_all(PARAMETERS, own)
    if reason:
        return reason
    candidate = current.merged(own)
    if any(name in own for name in GAIN_NAMES):
        gains = candidate.gains
        reason = unstable_reason(gains.p, gains.i, gains.d, candidate.k1, candidate.k2,
                                 config)
        if reason:
            return reason
    for name in ('zvd.forward', 'zvd.backward'):
        delay, duration, offset = candidate.values()[name]
        if name in own and not (duration > 0.0 and delay >= -duration and offset >= 0.0):
            return (f'{name} = [delay, duration, offset] needs duration > 0 s, delay >= '
                    f'-duration and offset >= 0, got {list(own[name])}')
    try:
        candidate.law_settings()
    except ValueError as error:
        return str(error)
    return ''


__all__ = ['EXECUTORS', 'GAIN_NAMES', 'PARAMETERS', 'VOLUME_FEEDBACKS', 'ControllerSettings',
           'unstable_reason', 'validate']
