"""Unit tests of the ROS-free core: zero-order hold, rejection, brakes, spills, reset."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from slosh_model import constraints, dynamics, integrator, joint_space
from slosh_model.description import initial_state, load_config
from slosh_model.liquid import critical_angle_at_volume, rest_volume
from slosh_model.parameters import JointMap
from slosh_plant_sim.plant import PlantSimulator, validate_command, validate_state_vector

DT = 1e-3
CONFIG = load_config()
SYSTEM = CONFIG.system
ETA_C = CONFIG.design.critical_angle


def make_plant(preset: str = 'section_iv', **kwargs) -> PlantSimulator:
    q0, q_dot0 = initial_state(preset)
    return PlantSimulator(CONFIG, DT, q0, q_dot0, **kwargs)


def gravity_torque(q: np.ndarray) -> np.ndarray:
    """Motor torques that balance gravity at q with the liquid at rest (q_p = 0)."""
    q_bar = np.array([q[0], q[1], q[2], 0.0])
    return joint_space.motor_torques(dynamics.gravity_vector(q_bar, SYSTEM)[:3])


def test_initial_state_is_the_preset():
    plant = make_plant()
    q0, q_dot0 = initial_state('section_iv')
    np.testing.assert_array_equal(plant.state, np.concatenate([q0, q_dot0]))
    assert plant.time == 0.0
    assert not plant.brake_engaged
    sample = plant.joint_sample()
    np.testing.assert_allclose(sample.position, joint_space.joint_positions(q0))
    np.testing.assert_array_equal(sample.effort, np.zeros(3))


@pytest.mark.parametrize('data, reason', [
    ([1.0, 2.0], 'expected 3'),
    ([1.0, 2.0, 3.0, 4.0], 'expected 3'),
    ([], 'expected 3'),
    ([1.0, math.nan, 0.0], 'non-finite'),
    ([math.inf, 0.0, 0.0], 'non-finite'),
    ([0.0, 0.0, -math.inf], 'non-finite'),
    (['a', 0.0, 0.0], 'not an array'),
])
def test_bad_commands_are_rejected_and_the_last_valid_one_stays(data, reason):
    plant = make_plant()
    assert plant.set_command([1.0, 2.0, 3.0])
    assert not plant.set_command(data)
    assert reason in plant.last_rejection
    np.testing.assert_array_equal(plant.command, [1.0, 2.0, 3.0])
    assert plant.counters.rejected_commands == 1
    assert plant.counters.accepted_commands == 1


def test_validate_command_returns_a_copy():
    source = np.array([1.0, 2.0, 3.0])
    tau, reason = validate_command(source)
    assert reason == ''
    source[0] = 9.0
    np.testing.assert_array_equal(tau, [1.0, 2.0, 3.0])


def test_step_is_rk4_with_the_zero_order_held_generalized_forces():
    # Reference: slosh_model's RK4 with u = (tau1 - tau3, tau2 - tau3, tau3) (docs/CONVENTIONS.md).
    plant = make_plant(substeps=2)
    tau = np.array([40.0, -20.0, 1.5])
    plant.set_command(tau)
    x = plant.state
    u = np.array([tau[0] - tau[2], tau[1] - tau[2], tau[2]])
    for _ in range(5):
        plant.step()
        x = integrator.rk4_step(dynamics.plant_vector_field, 0.0, x, u, DT, SYSTEM, substeps=2)
    np.testing.assert_array_equal(plant.state, x)
    assert plant.time == pytest.approx(5 * DT, abs=1e-15)
    np.testing.assert_array_equal(plant.joint_sample().effort, tau)


def test_gravity_compensation_at_rest_holds_the_arm_still():
    # At the rest pose with the liquid at rest, G(q) balances exactly: an equilibrium.
    plant = make_plant('rest')
    q0 = plant.state[:4]
    plant.set_command(gravity_torque(q0))
    for _ in range(2000):
        plant.step()
        plant.set_command(gravity_torque(q0))
    np.testing.assert_allclose(plant.state[:4], q0, atol=1e-10)
    np.testing.assert_allclose(plant.state[4:], 0.0, atol=1e-10)
    assert not plant.brake_engaged


def test_brakes_engage_after_the_command_timeout_and_the_liquid_keeps_moving():
    plant = make_plant(command_timeout=0.01)  # 10 periods
    plant.set_command(gravity_torque(plant.state[:4]))
    for _ in range(10):
        plant.step()
        assert not plant.brake_engaged
    plant.step()  # the 11th step starts 10 periods after the command
    assert plant.brake_engaged
    assert plant.counters.brake_engagements == 1
    held = plant.state
    np.testing.assert_array_equal(held[4:7], 0.0)
    for _ in range(200):
        plant.step()
    x = plant.state
    np.testing.assert_array_equal(x[:3], held[:3])
    np.testing.assert_array_equal(x[4:7], 0.0)
    assert abs(x[3] - held[3]) > 1e-4, 'the liquid angle should keep changing under brakes'
    expected = joint_space.motor_torques(dynamics.holding_forces(x[:4], x[4:], SYSTEM))
    np.testing.assert_allclose(plant.joint_sample().effort, expected, rtol=1e-12)
    np.testing.assert_array_equal(plant.joint_sample().velocity, 0.0)


def test_braked_liquid_follows_the_braked_vector_field():
    plant = make_plant(command_timeout=DT)
    plant.step()
    plant.step()  # no command one period after start-up: the brakes engage
    assert plant.brake_engaged
    x = plant.state
    plant.step()
    reference = integrator.rk4_step(dynamics.braked_vector_field, 0.0, x, np.zeros(3), DT,
                                    SYSTEM)
    np.testing.assert_allclose(plant.state, reference, rtol=0, atol=1e-15)


def test_a_valid_command_releases_the_brakes():
    plant = make_plant(command_timeout=0.002)
    for _ in range(5):
        plant.step()
    assert plant.brake_engaged
    assert not plant.set_command([math.nan, 0.0, 0.0]), 'a bad command must not release'
    assert plant.brake_engaged
    plant.set_command([0.0, 0.0, 0.0])
    assert not plant.brake_engaged
    plant.step()
    assert np.any(plant.state[4:7] != 0.0), 'the arm moves again under the command'


def test_spill_episodes_and_duration():
    # Braked tank upright, liquid released at 0.5 rad > eta_c: it swings through +-eta_c.
    q0 = np.array([math.pi / 2, -math.pi / 2, 0.0, 0.5])
    plant = PlantSimulator(CONFIG, DT, q0, np.zeros(4), command_timeout=DT)
    assert plant.liquid_sample().spilling
    assert plant.liquid_sample().spill_episodes == 1
    spilling_steps, episodes, previous = 0, 1, True
    for _ in range(1500):
        plant.step()
        liquid = plant.liquid_sample()
        assert liquid.spilling == (liquid.eta_margin < 0.0)
        if liquid.spilling:
            spilling_steps += 1
            episodes += not previous
        previous = liquid.spilling
    assert episodes >= 2
    assert liquid.spill_episodes == episodes
    assert liquid.spill_duration == pytest.approx(spilling_steps * DT)
    q = plant.state[:4]
    assert liquid.eta == pytest.approx(constraints.surface_tank_angle(q))
    # The waves poured over the rims: eta_c follows the lower volume (docs/OUTPOURING.md).
    assert liquid.volume < rest_volume(CONFIG.system)
    eta_c = critical_angle_at_volume(CONFIG.system, ETA_C, liquid.volume)
    assert eta_c > ETA_C
    assert liquid.tank_margin == pytest.approx(eta_c - abs(q[2]), rel=1e-12)
    assert liquid.eta_margin == pytest.approx(eta_c - abs(liquid.eta), rel=1e-12)


@pytest.mark.parametrize('q, q_dot, match', [
    ([0.0, 0.0, 0.0], [], 'q must be empty or have 4'),
    ([], [0.0] * 5, 'q_dot must be empty or have 4'),
    ([0.0, math.nan, 0.0, 0.0], [], 'q must be finite'),
    ([], [0.0, 0.0, math.inf, 0.0], 'q_dot must be finite'),
])
def test_bad_reset_raises_and_changes_nothing(q, q_dot, match):
    plant = make_plant(command_timeout=0.002)
    plant.set_command([1.0, 2.0, 3.0])
    for _ in range(5):
        plant.step()
    before = (plant.state, plant.time, plant.brake_engaged, plant.command.tolist(),
              plant.liquid_sample(), plant.counters)
    with pytest.raises(ValueError, match=match):
        plant.reset(q, q_dot)
    after = (plant.state, plant.time, plant.brake_engaged, plant.command.tolist(),
             plant.liquid_sample(), plant.counters)
    np.testing.assert_array_equal(after[0], before[0])
    assert after[1:] == before[1:]


def test_reset_sets_the_state_clears_brake_and_spills_and_keeps_time_monotonic():
    q0 = np.array([math.pi / 2, -math.pi / 2, 0.0, 0.5])
    plant = PlantSimulator(CONFIG, DT, q0, np.zeros(4), command_timeout=DT)
    for _ in range(300):
        plant.step()
    assert plant.brake_engaged and plant.liquid_sample().spill_duration > 0
    t_before = plant.time
    plant.reset([1.0, -1.0, 0.1, 0.0], [])
    assert plant.time == pytest.approx(t_before + DT)
    assert not plant.brake_engaged and not plant.has_command
    np.testing.assert_array_equal(plant.state, [1.0, -1.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    liquid = plant.liquid_sample()
    assert (liquid.spill_episodes, liquid.spill_duration) == (0, 0.0)
    np.testing.assert_array_equal(plant.command, np.zeros(3))
    plant.reset()
    np.testing.assert_array_equal(plant.state[:4], q0)


def test_identical_command_sequences_give_identical_trajectories():
    rng = np.random.default_rng(7)
    commands = rng.normal(0.0, 5.0, size=(300, 3))
    runs = []
    for _ in range(2):
        plant = make_plant()
        states = []
        for tau in commands:
            plant.set_command(gravity_torque(plant.state[:4]) + tau)
            plant.step()
            states.append(plant.state)
        runs.append(np.array(states))
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize('kwargs, match', [
    ({'substeps': 0}, 'substeps'),
    ({'substeps': 1.5}, 'substeps'),
    ({'command_timeout': 0.0}, 'command_timeout'),
    ({'command_timeout': math.nan}, 'command_timeout'),
])
def test_bad_settings_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_plant(**kwargs)


def test_validate_state_vector():
    assert validate_state_vector('q', []) is None
    np.testing.assert_array_equal(validate_state_vector('q', [1, 2, 3, 4]), [1, 2, 3, 4])


def test_commands_beyond_the_drive_limits_are_rejected():
    """Peak motor torques are the paper's u_p as tau = (u1 + u3, u2 + u3, u3) (Section III)."""
    limits = joint_space.motor_torques(np.asarray(CONFIG.design.torque_limits))
    tau, reason = validate_command(limits.tolist(), limits)
    assert reason == '' and np.array_equal(tau, limits)
    tau, reason = validate_command([1e8, 0.0, 0.0], limits)
    assert tau is None and 'beyond the drive limits' in reason


def test_a_non_finite_step_keeps_the_last_state_and_brakes():
    """A runaway integration must never publish NaN: the plant keeps its state and brakes."""
    q0, _ = initial_state('section_iv')
    plant = PlantSimulator(CONFIG, DT, q0, np.array([0.0, 0.0, 0.0, 1e200]))
    before = plant.state
    plant.step()
    assert plant.diverged_steps == 1
    assert np.all(np.isfinite(plant.state)) and np.array_equal(plant.state[:4], before[:4])
    assert plant.brake_engaged
    assert np.all(np.isfinite(plant.joint_sample().effort))


UR5 = JointMap(('shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint'), (-1.0, -1.0, -1.0),
               (0.5 * math.pi, -0.5 * math.pi, -0.5 * math.pi))


def ur5_plant(**kwargs) -> PlantSimulator:
    q0, q_dot0 = initial_state('section_iv')
    return PlantSimulator(dataclasses.replace(CONFIG, joint_map=UR5), DT, q0, q_dot0, **kwargs)


def test_a_robot_convention_reports_to_robot_of_the_model_joints():
    plant, model = ur5_plant(), make_plant()
    tau = np.array([40.0, -20.0, 1.5])
    assert plant.set_command(UR5.torque_to_robot(tau)) and model.set_command(tau)
    plant.step()
    model.step()
    mapped, own = plant.joint_sample(), model.joint_sample()
    position, velocity = UR5.to_robot(np.array(own.position), np.array(own.velocity))
    np.testing.assert_allclose(mapped.position, position, rtol=0, atol=1e-15)
    np.testing.assert_allclose(mapped.velocity, velocity, rtol=0, atol=1e-15)
    # ... and back: the model's joints are the map's to_model of what is reported.
    back, _ = UR5.to_model(np.array(mapped.position), np.array(mapped.velocity))
    np.testing.assert_allclose(back, joint_space.joint_positions(plant.state[:4]), atol=1e-15)


def test_a_robot_command_drives_the_model_with_sign_times_it():
    """tau_model = sign * tau_robot: the same motion as the model's own command."""
    plant, model = ur5_plant(substeps=2), make_plant(substeps=2)
    tau = np.array([40.0, -20.0, 1.5])
    assert plant.set_command(UR5.torque_to_robot(tau)) and model.set_command(tau)
    for _ in range(5):
        plant.step()
        model.step()
    np.testing.assert_array_equal(plant.state, model.state)
    np.testing.assert_array_equal(plant.joint_sample().effort, UR5.torque_to_robot(tau))


def test_the_brakes_report_the_robot_torques():
    plant = ur5_plant(command_timeout=DT)
    plant.step()
    plant.step()
    assert plant.brake_engaged
    x = plant.state
    expected = joint_space.motor_torques(dynamics.holding_forces(x[:4], x[4:], SYSTEM))
    np.testing.assert_allclose(plant.joint_sample().effort, UR5.torque_to_robot(expected),
                               rtol=1e-12)


def test_the_drive_limits_are_the_descriptions_motor_limits():
    motors = (100.0, 60.0, 20.0)
    design = dataclasses.replace(CONFIG.design, motor_limits=motors)
    q0, q_dot0 = initial_state('section_iv')
    plant = PlantSimulator(dataclasses.replace(CONFIG, design=design), DT, q0, q_dot0)
    assert plant.set_command([-100.0, 60.0, -20.0])
    assert not plant.set_command([0.0, 60.5, 0.0])
    assert 'beyond the drive limits' in plant.last_rejection
