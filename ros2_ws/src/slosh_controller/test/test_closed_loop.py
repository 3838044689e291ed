"""The offline nonlinear closed loop (closed_loop/nonlinear.py) with the paper's gains.

References: Section III's gains (f1, f2, f3) = (1.8566, 2.4191, 0.5634) and limits
u_p = (572.79, 191.69, 12.96); Section IV's forward run (constraints (8), (9) and the torque
limits hold, "the two first joints achieve perfect tracking"); Figs. 13-14's backward run.
The lead's measurements (forward max|eta| 0.4037, settling 8.4 s; backward settling 12.3 s)
are regression values, to the settling band's 1 ms resolution.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from slosh_controller.closed_loop import backward_tilt, forward_tilt, simulate_tilt
from slosh_controller.law import PhaseReference, PidGains
from slosh_controller.parameters import ControllerSettings
from slosh_model.description import load_config
from slosh_model.tank_reference import design_tilt_reference

PAPER_GAINS = PidGains.from_paper(1.8566, 2.4191, 0.5634)
ETA_C = 0.404
LIMITS = np.array([572.79, 191.69, 12.96])


@pytest.fixture(scope='module')
def paper_runs():
    return {
        'forward': simulate_tilt(PAPER_GAINS, forward_tilt()),
        'backward': simulate_tilt(PAPER_GAINS, backward_tilt()),
        'backward_return': simulate_tilt(PAPER_GAINS, backward_tilt(arm='return')),
    }


@pytest.mark.parametrize('name', ['forward', 'backward', 'backward_return'])
def test_paper_gains_meet_the_constraints(paper_runs, name):
    r = paper_runs[name]
    print(f'\n{name}: settling {r.settling_time:.3f} s, max|eta| {r.max_abs_eta:.6f}, '
          f'min q_t {r.min_tank_angle:.6f}, max q_t {r.max_tank_angle:.6f}, '
          f'max|u| {np.round(r.max_abs_generalized_force, 3)}, '
          f'arm RMS {r.arm_tracking_rms:.2e}, saturated steps {r.saturated_steps}')
    assert r.max_abs_eta <= ETA_C  # (8)
    assert r.max_abs_tank_angle <= ETA_C  # (9)
    assert np.all(r.max_abs_generalized_force <= LIMITS)  # demanded, before saturation
    assert r.saturated_steps == 0
    assert bool(r.constraints_held)
    assert r.arm_tracking_rms < 1e-4  # rad; the 1 kHz hold's floor is ~3e-5 (test_law)
    assert np.isfinite(r.settling_time)
    # the recorded series agree with the running figures
    assert np.max(np.abs(r.eta)) <= r.max_abs_eta + 1e-15
    # eta by geometry, not by its formula: the signed angle from the tank axis to the
    # pendulum (both hang along -y at 0; the free surface is normal to the pendulum).
    axis = np.stack([np.sin(r.q[:, 2]), -np.cos(r.q[:, 2])], axis=-1)
    pendulum = np.stack([np.sin(r.q[:, 3]), -np.cos(r.q[:, 3])], axis=-1)
    cross = axis[:, 0] * pendulum[:, 1] - axis[:, 1] * pendulum[:, 0]
    np.testing.assert_allclose(r.eta, np.arctan2(cross, np.sum(axis * pendulum, axis=-1)),
                               rtol=0, atol=1e-12)


def test_forward_regression_values(paper_runs):
    r = paper_runs['forward']
    assert r.max_abs_eta == pytest.approx(0.4037, abs=5e-5)
    assert r.settling_time == pytest.approx(8.4, abs=0.05)
    assert r.min_tank_angle == pytest.approx(-0.4037, abs=5e-5)
    # the tank is still converging at 20 s: (8) and (9) sit at eta_c at rest (docs/CONVENTIONS.md).
    assert 0.0 < r.eta_margin < 1e-3


@pytest.mark.parametrize('name', ['backward', 'backward_return'])
def test_backward_regression_values(paper_runs, name):
    r = paper_runs[name]
    assert r.settling_time == pytest.approx(12.3, abs=0.05)
    assert r.max_abs_eta == pytest.approx(ETA_C, abs=1e-12)  # the start: eta(0) = eta_c
    assert abs(r.final_tank_error) < 2e-3


def test_forward_end_pose_is_the_grasp_end(paper_runs):
    from slosh_model.kinematics import grasp_point
    r = paper_runs['forward']
    system = load_config().system
    end = grasp_point(r.q[-1, 0], r.q[-1, 1], system)
    np.testing.assert_allclose(end, load_config().grasp_path.end, atol=1e-6)


# --- batches ----------------------------------------------------------------------------

SHORT = 1.5  # s: covers the arm motion and the tank's fast transient


def _compare(batched, index, single):
    for name in ('q', 'q_dot', 'generalized_force', 'eta'):
        np.testing.assert_allclose(getattr(batched, name)[index], getattr(single, name),
                                   rtol=1e-12, atol=1e-12, err_msg=name)
    for name in ('max_abs_eta', 'min_tank_angle', 'max_abs_generalized_force',
                 'arm_tracking_rms', 'settling_time', 'final_tank_error'):
        np.testing.assert_allclose(getattr(batched, name)[index], getattr(single, name),
                                   rtol=1e-12, atol=1e-14, err_msg=name)


def test_batched_gains_equal_per_gain_runs():
    gains = [(1.8566, 2.4191, 0.5634), (1.0, 1.5, 0.2), (0.5, 0.3, 0.9)]
    f1, f2, f3 = (np.array(column) for column in zip(*gains))
    scenario = forward_tilt(horizon=SHORT)
    batched = simulate_tilt(PidGains.from_paper(f1, f2, f3), scenario)
    assert batched.q.shape[:-2] == (3,)
    for n, paper in enumerate(gains):
        _compare(batched, n, simulate_tilt(PidGains.from_paper(*paper), scenario))


def test_batched_initial_states_and_plants_equal_single_runs():
    config = load_config()
    rng = np.random.default_rng(7)
    base = forward_tilt(horizon=SHORT)
    q0 = base.q0 + np.array([0.0, 0.0, 0.01, 0.03]) * rng.uniform(-1, 1, (3, 4))
    plants = (config.system, config.system.with_liquid_level(0.13).replace(c=2.5),
              config.system.replace(m_t=1.8, c=1.0))
    q_dot0 = np.broadcast_to(base.q_dot0, q0.shape)
    batched = simulate_tilt(PAPER_GAINS, forward_tilt(horizon=SHORT, q0=q0, q_dot0=q_dot0),
                            plant=plants)
    for n in range(3):
        single = simulate_tilt(PAPER_GAINS, forward_tilt(horizon=SHORT, q0=q0[n]),
                               plant=plants[n])
        _compare(batched, n, single)
    # the plant matters: the runs differ
    assert np.max(np.abs(batched.q[1] - batched.q[0])) > 1e-4


def test_batched_q0_with_default_q_dot0():
    """A batched q0 (n, 4) with the default unbatched q_dot0 (4,) broadcasts (was a bug)."""
    base = forward_tilt(horizon=0.01)
    q0 = np.stack([base.q0, base.q0])
    result = simulate_tilt(PAPER_GAINS, forward_tilt(horizon=0.01, q0=q0))
    assert result.q.shape[0] == 2
    np.testing.assert_array_equal(result.q_dot[:, 0], np.stack([base.q_dot0] * 2))


def test_an_off_axis_arm_tracks_with_its_own_model():
    """Link CMs off their axes (dc1, dc2) in plant and model: the arm tracks as Table I's does.

    The controller's model without the offsets (the plant keeps them) misses their gravity
    and coupling terms, and tracks visibly worse: the test sees the offsets in both kernels.
    """
    config = load_config()
    off_axis = dataclasses.replace(config, system=config.system.replace(dc1=0.07, dc2=-0.045))
    scenario = forward_tilt(off_axis, horizon=SHORT)
    matched = simulate_tilt(PAPER_GAINS, scenario, config=off_axis)
    dropped = simulate_tilt(PAPER_GAINS, scenario, config=config, plant=off_axis.system)
    assert matched.saturated_steps == 0
    assert matched.arm_tracking_rms < 1e-4  # the 1 kHz hold's floor, as for Table I
    assert dropped.arm_tracking_rms > 10.0 * matched.arm_tracking_rms


@pytest.fixture(scope='module')
def shaped_tracking():
    """Max |q_t - q_d,t| (rad) of the 'zvd' tilts per (direction, derivative_on_measurement).

    The controller's own path: its settings give the law and the TankLoop the reference is
    designed for (``ControllerSettings.tank_loop``), so an option the design ignores shows.
    """
    config = load_config()
    deviations = {}
    for measurement in (False, True):
        settings = ControllerSettings.from_values({'tank_reference': 'zvd',
                                                   'derivative_on_measurement': measurement})
        for scenario, shaping in zip((forward_tilt(config), backward_tilt(config)),
                                     settings.shaping):
            reference = design_tilt_reference(config.system, settings.tank_loop(),
                                              float(scenario.q0[2]),
                                              scenario.reference.tank.target, shaping)
            shaped = dataclasses.replace(
                scenario, reference=PhaseReference(scenario.reference.arm, reference))
            run = simulate_tilt(settings.gains, shaped, config=config,
                                settings=settings.law_settings())
            motion = reference.motion(run.t)[0]
            deviations[scenario.name, measurement] = (
                float(np.max(np.abs(run.q[:, 2] - motion))), bool(run.constraints_held))
    return deviations


@pytest.mark.parametrize('name', ['forward', 'backward'])
def test_zvd_tracks_its_motion_with_derivative_on_measurement(shaped_tracking, name):
    """The 'zvd' command is designed for the PID the law runs, either derivative option.

    With the derivative on -dq_t the PID's output along the motion is ``p e + i int e -
    d dq_d,t``, not ``p e + i int e + d de``: a command designed for the latter leaves the
    tank 0.22 rad (forward, which then spills) and 0.29 rad (backward) off the motion.
    """
    default, default_held = shaped_tracking[name, False]
    measured, measured_held = shaped_tracking[name, True]
    print(f'\n{name}: max|q_t - q_d,t| {default:.3g} rad (derivative on error), '
          f'{measured:.3g} rad (on measurement)')
    assert default_held and measured_held
    assert measured <= default + 1e-3
