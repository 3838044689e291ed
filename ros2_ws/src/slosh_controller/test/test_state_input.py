"""Joint states in, law inputs out (slosh_controller/state_input.py), without ROS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slosh_controller.state_input import StateInput
from slosh_model.joint_space import generalized_arm_tank
from slosh_model.parameters import JointMap

JOINTS = ('arm_joint_1', 'arm_joint_2', 'tank_joint')
THETA, RATE = [0.5, -0.25, 0.125], [1.0, 2.0, -4.0]


def reader() -> StateInput:
    state = StateInput(JOINTS, 1e-3)
    assert state.read(list(JOINTS), THETA, RATE, 1_000_000_000) is None
    return state


def test_q_bar_is_the_generalized_arm_tank_of_the_joints():
    state = reader()
    assert state.q_bar == (0.5, -0.25, 0.375) and state.q_bar_dot == (1.0, 2.0, -1.0)
    assert state.dt == 1e-3 and state.stamp_ns == 1_000_000_000  # nominal before 2 states


@pytest.mark.parametrize(('names', 'position', 'velocity', 'stamp', 'words'), [
    (list(JOINTS[:2]), THETA[:2], RATE[:2], 2, ["['tank_joint'] missing"]),
    (list(JOINTS), [math.nan, *THETA[1:]], RATE, 2, ['non-finite']),
    (list(JOINTS), THETA, [*RATE[:2], math.inf], 2, ['non-finite']),
    (list(JOINTS), THETA, RATE[:2], 2, ['3 names but 3 positions and 2 velocities']),
    (list(JOINTS), THETA, RATE, 0, ['not newer']),
    (list(JOINTS), THETA, RATE, -5, ['not newer']),
], ids=['missing', 'nan', 'inf', 'lengths', 'same stamp', 'older stamp'])
def test_a_bad_state_is_skipped_with_its_reason_and_changes_nothing(names, position,
                                                                    velocity, stamp, words):
    state = reader()
    before = (state.q_bar, state.q_bar_dot, state.stamp_ns, state.dt)
    reason = state.read(names, [2 * v for v in position], velocity,
                        1_000_000_000 + stamp * 1_000_000)
    assert reason is not None and all(word in reason for word in words), reason
    assert (state.q_bar, state.q_bar_dot, state.stamp_ns, state.dt) == before


def test_other_joints_in_any_order_are_ignored():
    state = reader()
    names = ['gripper', 'tank_joint', 'arm_joint_2', 'arm_joint_1']
    assert state.read(names, [9.9, THETA[2], THETA[1], THETA[0]],
                      [math.nan, RATE[2], RATE[1], RATE[0]], 1_002_000_000) is None
    assert state.q_bar == (0.5, -0.25, 0.375) and state.dt == pytest.approx(2e-3)


def test_stamp_gaps_count_the_states_never_taken():
    state = StateInput(JOINTS, 1e-3)
    gaps = []
    for stamp_ms in (0, 2, 4, 6, 12, 14, 20, 21, 22):  # a 500 Hz driver, then 1 kHz
        assert state.read(list(JOINTS), THETA, RATE, stamp_ms * 1_000_000) is None
        gaps.append(state.after_gap)
    assert state.skipped_states == 2 + 2  # 6 -> 12 and 14 -> 20 ms at 2 ms
    assert gaps == [False, False, False, False, True, False, True, False, False]
    assert state.period == pytest.approx(1e-3) and state.dt == pytest.approx(1e-3)


def test_the_tank_effort_is_kept_in_the_robot_s_convention_or_nan():
    state = reader()
    names = ['gripper', 'tank_joint', 'arm_joint_2', 'arm_joint_1']
    assert state.read(names, [9.9, THETA[2], THETA[1], THETA[0]],
                      [0.0, RATE[2], RATE[1], RATE[0]], 1_002_000_000, [0.5, -3.25, 1.0, 2.0]
                      ) is None
    assert state.tank_effort == -3.25
    assert state.read(names, [9.9, THETA[2], THETA[1], THETA[0]],
                      [0.0, RATE[2], RATE[1], RATE[0]], 1_003_000_000) is None
    assert math.isnan(state.tank_effort)  # a driver that reports no effort


def test_restart_accepts_any_stamp_and_forgets_the_interval():
    state = reader()
    assert state.read(list(JOINTS), THETA, RATE, 1_002_000_000) is None
    state.restart()
    assert state.read(list(JOINTS), THETA, RATE, 5_000_000) is None
    assert state.dt == 1e-3 and state.skipped_states == 0


UR5 = JointMap(('shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint'), (-1.0, -1.0, 1.0),
               (0.5 * math.pi, -0.25, -0.5 * math.pi))


def test_a_robot_convention_is_converted_by_the_joint_map_before_the_coordinates():
    """Against the map's own numpy conversion (JointMap.to_model) and arm_tank_coordinates."""
    state = StateInput(UR5.names, 1e-3, UR5)
    names = ['wrist_1_joint', 'gripper', 'shoulder_lift_joint', 'elbow_joint']
    position, velocity = [THETA[2], 9.0, THETA[0], THETA[1]], [RATE[2], 9.0, RATE[0], RATE[1]]
    assert state.read(names, position, velocity, 5) is None
    theta, rate = UR5.to_model(np.array(THETA), np.array(RATE))
    np.testing.assert_allclose(state.q_bar, generalized_arm_tank(theta), rtol=0, atol=1e-15)
    np.testing.assert_allclose(state.q_bar_dot, generalized_arm_tank(rate), rtol=0, atol=1e-15)
    # Read as the model's own convention, the same numbers are another pose.
    assert abs(reader().q_bar[2] - state.q_bar[2]) > 0.5


def test_the_robot_torques_are_sign_times_tau_in_a_reused_array():
    state = StateInput(UR5.names, 1e-3, UR5)
    tau = np.array([10.0, -2.0, 0.5])
    first = state.robot_effort(tau)
    np.testing.assert_array_equal(first, UR5.torque_to_robot(tau))
    assert state.robot_effort(2 * tau) is first  # preallocated: no array per cycle
    np.testing.assert_array_equal(first, UR5.torque_to_robot(2 * tau))


def test_the_identity_map_leaves_names_angles_and_torques_alone():
    state = reader()
    assert state.joint_map.is_identity
    tau = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(state.robot_effort(tau), tau)
