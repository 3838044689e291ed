"""The control law of eqs. (3)-(4) (slosh_controller/law.py), without ROS.

References: eq. (3) and eq. (4) of the paper (Section III); docs/CONVENTIONS.md for the conventions
(D-bar, C-bar, G-bar at q_p = dq_p = 0; the integral of e_t starts at 0; tau = (u1 + u3,
u2 + u3, u3)). With m_p -> 0 and c = 0 in both plant and controller model, eq. (3) is an
exact inverse dynamics, so Section III's polynomials hold exactly in continuous time:

- hold/PD (w_3 = q_dt): ``s^2 + k1 s + k2 = (s + 5)(s + 6)`` for k1 = 11, k2 = 30;
- PID: ``s^3 + (k1 + k2 f2) s^2 + (k2 + k2 f1) s + k2 f3`` (the paper's
  ``s^2 + (k1 + k2 f2) s + (k2 + k2 f1)`` for f3 = 0).

At 1 kHz the zero-order hold adds an error of first order in dt. The tolerance is the hold's
bound: u is held for dt, so the acceleration lags the continuous law by dt/2 on average, a
disturbance of about ``(dt / 2) |d3q/dt3|`` through the error dynamics ``1/(s^2 + k1 s + k2)``
(L1 norm ``1/k2``); we also check that the error halves with dt (Richardson).
"""

from __future__ import annotations

import dataclasses
import inspect
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from slosh_controller.closed_loop import forward_tilt, simulate_tilt
from slosh_controller.law import (
    LawSettings,
    PhaseReference,
    PidGains,
    TankReference,
    TiltLaw,
    hold_reference,
    tank_inertia,
)
from slosh_model.description import initial_state, load_config
from slosh_model.dynamics import (
    coriolis_matrix,
    forward_dynamics,
    gravity_vector,
    mass_matrix,
    plant_step,
)
from slosh_model.joint_space import generalized_forces, motor_torques
from slosh_model.kinematics import inverse_kinematics
from slosh_model.trajectories import HoldPosition

PAPER_GAINS = PidGains.from_paper(1.8566, 2.4191, 0.5634)  # Section III: f1, f2, f3
K1, K2 = 11.0, 30.0  # Section III
TANK_TARGET = -0.2  # rad, a step command for the m_p -> 0 tests
HORIZON = 3.0  # s


@pytest.fixture(scope='module')
def massless():
    """(config, system): Table I with m_p = 1e-9 and c = 0 in plant AND controller."""
    config = load_config()
    system = config.system.replace(m_p=1e-9, c=0.0)
    return dataclasses.replace(config, system=system), system


def _pd_step(t, q0, dq0, target):
    """Closed-form q_t(t) of (s + 5)(s + 6) from (q0, dq0) with a step to target, and jerk."""
    a = 6.0 * (q0 - target) + dq0
    b = -5.0 * (q0 - target) - dq0
    position = target + a * np.exp(-5.0 * t) + b * np.exp(-6.0 * t)
    jerk = -125.0 * a * np.exp(-5.0 * t) - 216.0 * b * np.exp(-6.0 * t)
    return position, jerk


def _pid_step(t, q0, dq0, target, gains: PidGains):
    """Closed-form q_t(t) of the cubic of eq. (4) closed on s^2 (exact eq. (3)), and jerk.

    y = q_t - q_dt obeys y''' + a2 y'' + a1 y' + a0 y = 0 with y(0) = q0 - q_dt,
    y'(0) = dq0 and y''(0) = v3(0) = -k1 dq0 - k2 q0 + k2 (f1 e_t(0) - f2 dq0) (z(0) = 0).
    """
    f1, f2, f3 = gains.as_paper()
    roots = np.roots([1.0, K1 + K2 * f2, K2 + K2 * f1, K2 * f3])
    y0 = [q0 - target, dq0, -K1 * dq0 - K2 * q0 + K2 * (f1 * (target - q0) - f2 * dq0)]
    coefficients = np.linalg.solve(np.vander(roots, 3, increasing=True).T, y0)
    modes = np.exp(np.outer(t, roots))
    return (target + np.real(modes @ coefficients),
            np.real(modes @ (coefficients * roots ** 3)))


def _scenario(config, *, tank_pid: bool, q_dot0=None, target=TANK_TARGET):
    scenario = forward_tilt(config, horizon=HORIZON, target=target, q_dot0=q_dot0)
    return dataclasses.replace(scenario, reference=dataclasses.replace(
        scenario.reference, tank_pid=tank_pid))


def _continuous(config, system, reference, q0, q_dot0, gains=PAPER_GAINS):
    """The closed loop in continuous time: the law evaluated inside the vector field.

    State [q, dq, z]; z is the PID integral, handed to the law before each evaluation
    (update with dt = 0 leaves it unchanged).
    """
    law = TiltLaw(system, LawSettings(gains=gains, k1=K1, k2=K2))

    def field(t, x):
        law.i_term = np.asarray(gains.i * x[8])  # i_term = i * int e_t
        output = law.update(t, 0.0, x[:3], x[4:7], reference)
        q_ddot = forward_dynamics(x[:4], x[4:8], output.generalized_force, system)
        e_t = output.tracking_error[2] if reference.tank_pid else 0.0
        return np.concatenate([x[4:8], q_ddot, [e_t]])

    t = np.linspace(0.0, HORIZON, 301)
    solution = solve_ivp(field, (0.0, HORIZON), np.concatenate([q0, q_dot0, [0.0]]),
                         method='DOP853', rtol=1e-10, atol=1e-12, t_eval=t)
    assert solution.success
    return t, solution.y.T


# --- eq. (3) itself ----------------------------------------------------------------------


def test_update_signature_has_no_liquid_state():
    parameters = list(inspect.signature(TiltLaw.update).parameters)
    assert parameters == ['self', 't', 'dt', 'q_bar', 'q_bar_dot', 'reference']
    fields = [f.name for f in dataclasses.fields(TiltLaw)]
    for name in parameters + fields:
        assert not any(word in name for word in ('q_p', 'liquid', 'pendulum', 'eta')), name


def test_law_module_imports_no_ros():
    code = ('import sys, slosh_controller.law, slosh_controller.closed_loop; '
            'print(",".join(m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "rosidl_runtime_py", "slosh_msgs", "rcl_interfaces", "launch")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == ''


@pytest.mark.parametrize('offsets', [{}, {'dc1': 0.07, 'dc2': -0.045}],
                         ids=['on_axis', 'off_axis'])
def test_eq3_against_explicit_blocks(offsets):
    """Eq. (3): u = C-bar dq_bar + G-bar + D-bar v, blocks of D, C, G at q_p = dq_p = 0.

    Also with the links' centres of mass off their axes (the compiled law's Q and g v terms).
    """
    config = load_config()
    system = config.system.replace(**offsets)
    rng = np.random.default_rng(3)
    law = TiltLaw(system, LawSettings(gains=PAPER_GAINS, torque_limits=(1e9, 1e9, 1e9)))
    for _ in range(20):
        q_bar = rng.uniform(-np.pi, np.pi, 3)
        q_bar_dot = rng.uniform(-2.0, 2.0, 3)
        arm = HoldPosition(tuple(rng.uniform(-1.0, 1.0, 2)))
        command = rng.uniform(-0.5, 0.5)
        reference = PhaseReference(arm=arm, tank=TankReference(target=command))
        law.reset()
        out = law.update(0.0, 1e-3, q_bar, q_bar_dot, reference)
        f1, f2, f3 = PAPER_GAINS.as_paper()
        e_t = command - q_bar[2]
        w3 = f1 * e_t + f2 * (-q_bar_dot[2]) + f3 * 0.0
        v = np.array([K1 * (0.0 - q_bar_dot[0]) + K2 * (arm.position[0] - q_bar[0]),
                      K1 * (0.0 - q_bar_dot[1]) + K2 * (arm.position[1] - q_bar[1]),
                      -K1 * q_bar_dot[2] - K2 * q_bar[2] + K2 * w3])
        q = np.append(q_bar, 0.0)
        q_dot = np.append(q_bar_dot, 0.0)
        expected = (mass_matrix(q, system)[:3, :3] @ v
                    + coriolis_matrix(q, q_dot, system)[:3, :3] @ q_bar_dot
                    + gravity_vector(q, system)[:3])
        np.testing.assert_allclose(out.demanded_force, expected, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(out.auxiliary_input, w3, rtol=1e-12, atol=1e-15)
        u = out.generalized_force
        np.testing.assert_allclose(out.effort, [u[0] + u[2], u[1] + u[2], u[2]], rtol=1e-15)
        assert out.i_term == 0.0  # eq. (4) integrates from t = 0 (docs/CONVENTIONS.md)
        np.testing.assert_allclose(law.i_term, PAPER_GAINS.i * e_t * 1e-3, rtol=1e-15)


def test_hold_reference_is_gravity_compensation_at_rest():
    """At rest on the held pose, hold mode's u is G-bar (v = 0)."""
    system = load_config().system
    q_bar = np.array([1.2, -0.9, -0.3])
    law = TiltLaw(system, LawSettings(gains=PAPER_GAINS))
    out = law.update(0.0, 1e-3, q_bar, np.zeros(3), hold_reference(q_bar))
    np.testing.assert_allclose(out.demanded_force,
                               gravity_vector(np.append(q_bar, 0.0), system)[:3], rtol=1e-12)
    assert np.all(law.i_term == 0.0)


def test_batched_law_equals_per_element():
    system = load_config().system
    rng = np.random.default_rng(5)
    q_bar, q_bar_dot = rng.uniform(-1, 1, (7, 3)), rng.uniform(-1, 1, (7, 3))
    p = rng.uniform(0.5, 3.0, 7)
    reference = PhaseReference(HoldPosition((1.0, -1.0)), TankReference(-0.404))
    law = TiltLaw(system, LawSettings(gains=PidGains(p=p, i=0.5, d=2.0)), (7,))
    for _ in range(3):
        batched = law.update(0.0, 1e-3, q_bar, q_bar_dot, reference)
    for n in range(7):
        single = TiltLaw(system, LawSettings(gains=PidGains(p=p[n], i=0.5, d=2.0)))
        for _ in range(3):
            out = single.update(0.0, 1e-3, q_bar[n], q_bar_dot[n], reference)
        np.testing.assert_allclose(batched.demanded_force[n], out.demanded_force, rtol=1e-14)
        np.testing.assert_allclose(law.i_term[n], single.i_term, rtol=1e-14)


# --- m_p -> 0: Section III's polynomials ------------------------------------------------


@pytest.mark.parametrize('tank_pid', [False, True], ids=['pd_hold', 'pid'])
def test_massless_liquid_continuous_time_is_exact(massless, tank_pid):
    """Continuous-time loop: q_t is the polynomial's step response, the arm is on the line."""
    config, system = massless
    scenario = _scenario(config, tank_pid=tank_pid)
    t, x = _continuous(config, system, scenario.reference, scenario.q0, scenario.q_dot0)
    q0, dq0 = scenario.q0[2], scenario.q_dot0[2]
    expected = (_pid_step(t, q0, dq0, TANK_TARGET, PAPER_GAINS)[0] if tank_pid
                else _pd_step(t, q0, dq0, TANK_TARGET)[0])
    np.testing.assert_allclose(x[:, 2], expected, rtol=0, atol=1e-8)
    arm_error = x[:, :2] - scenario.reference.arm(t).position
    assert np.max(np.abs(arm_error)) < 1e-8


@pytest.mark.parametrize('tank_pid', [False, True], ids=['pd_hold', 'pid'])
def test_massless_liquid_1khz_within_zoh_bound(massless, tank_pid):
    """simulate_tilt at 1 kHz: q_t within the hold's first-order bound, and O(dt)."""
    config, system = massless
    scenario = _scenario(config, tank_pid=tank_pid)
    q0, dq0 = scenario.q0[2], scenario.q_dot0[2]
    errors = {}
    for dt in (1e-3, 5e-4):
        result = simulate_tilt(PAPER_GAINS, scenario, config=config, plant=system, dt=dt)
        expected, jerk = (_pid_step(result.t, q0, dq0, TANK_TARGET, PAPER_GAINS) if tank_pid
                          else _pd_step(result.t, q0, dq0, TANK_TARGET))
        errors[dt] = np.max(np.abs(result.q[:, 2] - expected))
        bound = 0.5 * dt * np.max(np.abs(jerk)) / K2
        assert errors[dt] < bound, (dt, errors[dt], bound)
        assert np.max(np.abs(result.q[:, :2] - result.arm_reference)) < 0.2 * dt
    print(f'\nq_t error vs closed form ({"PID" if tank_pid else "PD"}): '
          f'{errors[1e-3]:.3e} at 1 ms, {errors[5e-4]:.3e} at 0.5 ms')
    assert 1.8 < errors[1e-3] / errors[5e-4] < 2.2  # first order: the hold, nothing else


def test_massless_arm_tracking_is_zoh_limited(massless):
    """Tank still at its command, the arm on the grasp line: the error is O(dt) only."""
    config, system = massless
    scenario = _scenario(config, tank_pid=False, q_dot0=np.zeros(4), target=0.01)
    errors = []
    for dt in (1e-3, 5e-4, 2.5e-4):
        result = simulate_tilt(PAPER_GAINS, scenario, config=config, plant=system, dt=dt)
        errors.append(np.max(np.abs(result.q[:, :2] - result.arm_reference)))
    print(f'\narm max error, dt = 1, 0.5, 0.25 ms: {errors}')
    assert errors[0] < 0.2 * 1e-3
    assert 1.8 < errors[0] / errors[1] < 2.2 and 1.8 < errors[1] / errors[2] < 2.2


def test_pid_polynomial_is_the_papers_for_f3_zero():
    """The cubic reduces to the paper's s^2 + (k1 + k2 f2) s + (k2 + k2 f1) times s."""
    gains = PidGains.from_paper(1.8566, 2.4191, 0.0)
    t = np.linspace(0.0, 2.0, 50)
    cubic = _pid_step(t, 0.01, 0.05, TANK_TARGET, gains)[0]
    roots = np.roots([1.0, K1 + K2 * 2.4191, K2 + K2 * 1.8566])
    # With f3 = 0 the extra root is 0: the PD loop's steady state f1 q_dt / (1 + f1).
    steady = 1.8566 * TANK_TARGET / (1.0 + 1.8566)
    c = np.linalg.solve(np.vander(roots, 2, increasing=True).T, [0.01 - steady, 0.05])
    quadratic = steady + np.real(np.exp(np.outer(t, roots)) @ c)
    np.testing.assert_allclose(cubic, quadratic, rtol=0, atol=1e-12)


# --- saturation and anti-windup --------------------------------------------------------


def test_saturation_clips_and_flags():
    system = load_config().system
    limits = (5.0, 3.0, 0.2)
    law = TiltLaw(system, LawSettings(gains=PAPER_GAINS, torque_limits=limits), (200,))
    rng = np.random.default_rng(11)
    q_bar = rng.uniform(-np.pi, np.pi, (200, 3))
    q_bar_dot = rng.uniform(-3.0, 3.0, (200, 3))
    reference = PhaseReference(HoldPosition((0.3, 0.4)), TankReference(-0.404))
    out = law.update(0.0, 1e-3, q_bar, q_bar_dot, reference)
    assert np.all(np.abs(out.generalized_force) <= np.asarray(limits))
    np.testing.assert_array_equal(out.saturated, np.abs(out.demanded_force) > limits)
    np.testing.assert_array_equal(out.generalized_force,
                                  np.clip(out.demanded_force, -np.asarray(limits), limits))
    assert out.saturated.any() and not out.saturated.all()


def test_motor_limits_clip_tau_after_u_and_flag_it():
    """Tau = (u1 + u3, u2 + u3, u3) is clipped to the motors; u is then the one tau applies."""
    system = load_config().system
    u_limits, motors = (50.0, 30.0, 2.0), (40.0, 31.0, 2.0)
    law = TiltLaw(system, LawSettings(gains=PAPER_GAINS, torque_limits=u_limits,
                                      motor_limits=motors), (300,))
    rng = np.random.default_rng(5)
    q_bar = rng.uniform(-np.pi, np.pi, (300, 3))
    q_bar_dot = rng.uniform(-3.0, 3.0, (300, 3))
    reference = PhaseReference(HoldPosition((0.3, 0.4)), TankReference(-0.404))
    out = law.update(0.0, 1e-3, q_bar, q_bar_dot, reference)
    u_clipped = np.clip(out.demanded_force, -np.asarray(u_limits), u_limits)
    tau_wanted = motor_torques(u_clipped)
    np.testing.assert_array_equal(out.motor_saturated, np.abs(tau_wanted) > motors)
    np.testing.assert_array_equal(out.effort, np.clip(tau_wanted, -np.asarray(motors), motors))
    np.testing.assert_allclose(out.generalized_force, generalized_forces(out.effort),
                               rtol=0, atol=1e-12)
    np.testing.assert_array_equal(out.saturated, np.abs(out.demanded_force) > u_limits)
    assert out.motor_saturated[:, 0].any() and not out.motor_saturated[:, 0].all()
    assert not out.motor_saturated[:, 2].any()  # |tau3| = |u3| <= u_p,3 = the motor's


def test_without_motor_limits_the_clip_is_what_the_u_limits_need():
    """The default (and the packaged Table I's derived value): the clip never binds."""
    config = load_config()
    design = config.design
    np.testing.assert_allclose(design.motor_limits, motor_torques(
        np.asarray(design.torque_limits)))
    rng = np.random.default_rng(6)
    q_bar, q_bar_dot = rng.uniform(-np.pi, np.pi, (300, 3)), rng.uniform(-9, 9, (300, 3))
    reference = PhaseReference(HoldPosition((0.3, 0.4)), TankReference(-0.404))
    outputs = [TiltLaw(config.system, LawSettings(gains=PAPER_GAINS, motor_limits=motors),
                       (300,)).update(0.0, 1e-3, q_bar, q_bar_dot, reference)
               for motors in (None, design.motor_limits)]
    assert outputs[0].saturated.any() and not outputs[0].motor_saturated.any()
    for field in ('generalized_force', 'effort', 'motor_saturated'):
        np.testing.assert_array_equal(getattr(outputs[0], field), getattr(outputs[1], field))


@pytest.mark.parametrize('motors', [(1.0, 2.0), (1.0, 0.0, 1.0), (1.0, np.nan, 1.0)])
def test_bad_motor_limits_are_refused_naming_the_field(motors):
    with pytest.raises(ValueError, match='LawSettings.motor_limits'):
        LawSettings(gains=PAPER_GAINS, motor_limits=motors)


def test_anti_windup_with_a_frozen_plant():
    """Persistently saturated u3 at a fixed state: z frozen, bounded, or growing as e t."""
    system = load_config().system
    q_bar, q_bar_dot = np.array([1.2, -0.9, 0.0]), np.zeros(3)
    reference = PhaseReference(HoldPosition((1.2, -0.9)), TankReference(-0.404))
    final = {}
    for mode in ('conditional_integration', 'back_calculation', 'none'):
        law = TiltLaw(system, LawSettings(gains=PAPER_GAINS, torque_limits=(1e3, 1e3, 1e-3),
                                          antiwindup_strategy=mode))
        for k in range(5000):
            out = law.update(k * 1e-3, 1e-3, q_bar, q_bar_dot, reference)
            assert out.saturated[2] and abs(out.generalized_force[2]) <= 1e-3
        final[mode] = float(law.i_term) / PAPER_GAINS.i  # z = int e_t
    assert final['conditional_integration'] == 0.0  # every step would push u3 further out
    np.testing.assert_allclose(final['none'], -0.404 * 5.0, rtol=1e-12)  # e_t * t
    # back-calculation: z settles where e_t + (u3_sat - u3) / (k2 D33 f3 T_t) = 0, i.e.
    # w3 = (u3_sat - G3) / (k2 D33) + q_t + f3 T_t e_t: z opposes the P term, bounded.
    f1, _, f3 = PAPER_GAINS.as_paper()
    e_t = -0.404 - q_bar[2]
    g3 = gravity_vector(np.append(q_bar, 0.0), system)[2]
    w3 = (-1e-3 - g3) / (K2 * tank_inertia(system)) + q_bar[2] + f3 * 0.1 * e_t
    np.testing.assert_allclose(final['back_calculation'], (w3 - f1 * e_t) / f3, rtol=1e-9)


def _windup_run(antiwindup_strategy: str, limit_u3: float = 1.0, seconds: float = 16.0,
                dt: float = 1e-3):
    """Closed loop, arm held at the grasp end, tank from rest at 0 commanded to -eta_c.

    ``|u3| <= limit_u3`` is below the 1.29 N m that holds the tank at -eta_c, so e_t cannot
    vanish. Returns z at half time and at the end, and the max applied |u|.
    """
    config = load_config()
    system = config.system
    limits = (572.79, 191.69, limit_u3)
    law = TiltLaw(system, LawSettings(gains=PAPER_GAINS, torque_limits=limits,
                                      antiwindup_strategy=antiwindup_strategy))
    arm = inverse_kinematics(np.array(config.grasp_path.end), system)
    reference = PhaseReference(HoldPosition(tuple(arm)), TankReference(-0.404))
    x = np.array([arm[0], arm[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    steps = int(round(seconds / dt))
    max_u = np.zeros(3)
    at_half = None
    for k in range(steps):
        out = law.update(k * dt, dt, x[:3], x[4:7], reference)
        max_u = np.maximum(max_u, np.abs(out.generalized_force))
        x = plant_step(x, out.generalized_force, dt, system)
        if k == steps // 2:
            at_half = float(law.i_term) / PAPER_GAINS.i
    return at_half, float(law.i_term) / PAPER_GAINS.i, max_u, np.asarray(limits)


@pytest.fixture(scope='module')
def windup_runs():
    return {mode: _windup_run(mode)
            for mode in ('conditional_integration', 'back_calculation', 'none')}


def test_closed_loop_saturation_holds_and_none_winds_up(windup_runs):
    for mode, (half, end, max_u, limits) in windup_runs.items():
        print(f'\n{mode}: z = {half:.4f} at 8 s, {end:.4f} at 16 s')
        assert np.all(max_u <= limits)
    half, end, _, _ = windup_runs['none']
    assert end < half < 0.0 and end - half < -0.5  # ~ e_t * 8 s, e_t ~ -0.1 rad


def test_the_default_strategy_bounds_the_integral_in_the_limit_cycle(windup_runs):
    """The default ``antiwindup_strategy`` bounds z in the saturated limit cycle.

    With u3 limited below the holding torque the tank and liquid enter a limit cycle
    (~0.6 s) that leaves saturation ~40 % of the time. ``conditional_integration`` integrates
    e_t ~ -0.1 rad in every unsaturated step, so z drifts (control_toolbox's rule does the
    same); back-calculation pulls z back towards the clamp in every step and bounds it.
    """
    assert LawSettings(gains=PAPER_GAINS).antiwindup_strategy == 'back_calculation'
    half, end, _, _ = windup_runs['back_calculation']
    drift_none = windup_runs['none'][1] - windup_runs['none'][0]
    assert abs(end - half) < 0.05 * abs(drift_none)


def test_conditional_integration_drifts_in_the_limit_cycle(windup_runs):
    """Why it is not the default: in that limit cycle z drifts like a third of 'none'."""
    half, end, _, _ = windup_runs['conditional_integration']
    drift_none = windup_runs['none'][1] - windup_runs['none'][0]
    assert end < half and abs(end - half) > 0.1 * abs(drift_none)


def test_replaced_settings_take_effect_at_the_next_update():
    """The node swaps ``TiltLaw.settings`` in its post-set callback: the next cycle uses them.

    Reference: eq. (4), p_term = p e_t with e_t = q_dt - q_t (here -0.4 - 0.01 = -0.41).
    """
    config = load_config()
    q, q_dot = initial_state()
    law = TiltLaw(config.system, LawSettings(gains=PidGains(p=1.0, i=0.0, d=0.0)))
    reference = PhaseReference(HoldPosition((q[0], q[1])), TankReference(target=-0.4))
    before = law.update(0.0, 1e-3, q[:3], q_dot[:3], reference).p_term
    law.settings = dataclasses.replace(law.settings, gains=PidGains(p=2.0, i=0.0, d=0.0))
    after = law.update(1e-3, 1e-3, q[:3], q_dot[:3], reference).p_term
    np.testing.assert_allclose([before, after], [-0.41, -0.82], rtol=1e-12)
