"""The robot's own joint convention through real nodes (issue 27), lockstep over DDS on loopback.

A plant whose description has a UR5-like ``joint_map`` (other names, every sign -1, offsets)
stands in for that robot's driver; a controller on the same description tilts the tank
forward and back without a spill, and the joint states on the wire are the robot's. A
controller whose description flips the tank's sign against the plant's aborts the forward
tilt with the safety check's reason. The liquid's truth (``~/liquid_state``) is read here
only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from rclpy.action import ActionClient
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from slosh_common.lifecycle import activate_node
from slosh_common.ros_session import Watchdog
from slosh_controller.direction_check import AGAINST_COMMAND
from slosh_model.description import load_description
from slosh_model.joint_space import generalized_arm_tank
from slosh_model.kinematics import grasp_point
from slosh_model.parameters import parameter_file_path
from slosh_msgs.action import Tilt
from slosh_msgs.msg import ControllerStatus, LiquidState
from slosh_testing.by_stamp import SerializedByStamp
from slosh_testing.spin import goal_result, send_goal, spin_until

pytestmark = pytest.mark.ros

UR5_NAMES = ('shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint')
UR5_OFFSETS = (math.pi / 2, -math.pi / 2, -math.pi / 2)
"""rad: the model angle at the robot's zero of each joint (an arbitrary but fixed choice)."""
LOCKSTEP = ['-p', 'clock_mode:=lockstep', '-p', 'liquid_state_decimation:=1']
CONTROLLER = ['-p', 'settle_tolerance:=0.05', '-p', 'settle_dwell:=0.1',
              '-p', 'status_decimation:=50', '-p', 'state_timeout:=1.0']


def ur5_description(directory: Path, name: str, tank_sign: float = -1.0) -> Path:
    """Write the packaged description with a UR5-like joint map (the tank's sign given)."""
    document = yaml.safe_load(parameter_file_path().read_text())
    signs = (-1.0, -1.0, tank_sign)
    document['joint_map'] = [{'name': joint, 'sign': sign, 'offset': offset}
                             for joint, sign, offset in zip(UR5_NAMES, signs, UR5_OFFSETS)]
    path = directory / f'{name}.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


class Client:
    """The test node: the Tilt client, the controller's status, the plant's topics."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.executor = EventsExecutor(context=node.context)
        self.executor.add_node(node)
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.status: list[ControllerStatus] = []
        self.joint_states = SerializedByStamp(JointState)
        self.liquid = SerializedByStamp(LiquidState)
        node.create_subscription(ControllerStatus, '/slosh_controller/status',
                                 self.status.append, reliable)
        node.create_subscription(JointState, '/joint_states', self.joint_states.add, reliable,
                                 raw=True)
        node.create_subscription(LiquidState, '/slosh_plant_sim/liquid_state', self.liquid.add,
                                 reliable, raw=True)
        self.tilt = ActionClient(node, Tilt, '/slosh_controller/tilt')

    def spin_until(self, predicate: Callable[[], Any], timeout: float, what: str) -> Any:
        return spin_until(self.executor, predicate, timeout, what)

    def start(self, launch: Callable[..., Any], plant_file: Path, controller_file: Path
              ) -> tuple[Any, Any]:
        plant = launch('slosh-plant-sim', name='plant',
                       ros_args=LOCKSTEP + ['-p', f'model_file:={plant_file}'])
        controller = launch('slosh-controller', name='controller',
                            ros_args=CONTROLLER + ['-p', f'model_file:={controller_file}'])
        activate_node(self.node, 'slosh_controller', 180.0,
                      spin_once=lambda: self.executor.spin_once(timeout_sec=0.01),
                      check=Watchdog({'slosh_controller': controller}).check)
        self.spin_until(lambda: not controller.running() or (
            self.tilt.server_is_ready() and any(not s.state_stale for s in self.status)),
            180.0, 'the controller commanding from plant states')
        assert controller.running(), controller.log_text()
        self.spin_until(lambda: self.joint_states and self.liquid, 60.0,
                        'the plant states at the test node')
        return plant, controller

    def tilt_to(self, direction: int, timeout: float = 400.0) -> Any:
        handle = send_goal(self.executor, self.tilt, Tilt.Goal(direction=direction))
        assert handle.accepted
        return goal_result(self.executor, handle, timeout, 'the Tilt result').result


@pytest.fixture
def client(ros_node: Callable[..., Any]) -> Client:
    return Client(ros_node('joint_map_test'))


def test_a_ur5_like_driver_is_tilted_forward_and_back_without_a_spill(launch, client,
                                                                      tmp_path):
    path = ur5_description(tmp_path, 'ur5_like')
    joint_map = load_description(path).config.joint_map
    client.start(launch, path, path)

    forward = client.tilt_to(Tilt.Goal.FORWARD)
    assert forward.success, forward.message
    backward = client.tilt_to(Tilt.Goal.BACKWARD)
    assert backward.success, backward.message
    assert forward.torque_limits_held and backward.torque_limits_held

    # On the wire: the robot's names and its convention. The model's tank angle is the
    # plant's truth, q_t = q_p - eta (~/liquid_state at the same stamp); the robot's angles
    # give it only through the map.
    stamps = [stamp for stamp in client.joint_states.keys() if stamp in client.liquid]
    assert len(stamps) >= 100, f'only {len(stamps)} states with their liquid state'
    for stamp in stamps[:: max(len(stamps) // 200, 1)]:
        state, liquid = client.joint_states[stamp], client.liquid[stamp]
        assert tuple(state.name) == UR5_NAMES
        position, velocity = joint_map.to_model(np.array(state.position),
                                                np.array(state.velocity))
        q_bar = generalized_arm_tank(position)
        assert abs(q_bar[2] - (liquid.liquid_angle - liquid.eta)) <= 1e-9
        robot, rate = joint_map.to_robot(position, velocity)
        np.testing.assert_allclose(robot, state.position, atol=1e-12)
        np.testing.assert_allclose(rate, state.velocity, atol=1e-12)
    # The identity reading would be another tank angle altogether.
    assert abs(sum(state.position) - (liquid.liquid_angle - liquid.eta)) > 0.1

    # The arm reached the grasp path's end (model coordinates) and the liquid stayed in.
    final = client.joint_states[client.joint_states.newest]
    q_bar = generalized_arm_tank(joint_map.to_model(np.array(final.position),
                                                    np.array(final.velocity))[0])
    config = load_description(path).config
    np.testing.assert_allclose(grasp_point(q_bar[0], q_bar[1], config.system),
                               config.grasp_path.end, atol=1e-3)
    last = client.liquid[client.liquid.newest]
    assert last.spill_episodes == 0 and last.spill_duration == 0.0, last
    assert max(abs(client.liquid[stamp].eta) for stamp in stamps) <= (
        config.design.critical_angle)


def test_a_tank_sign_flipped_against_the_driver_aborts_the_forward_tilt(launch, client,
                                                                       tmp_path):
    plant_file = ur5_description(tmp_path, 'ur5_like')
    flipped = ur5_description(tmp_path, 'tank_flipped', tank_sign=1.0)
    _, controller = client.start(launch, plant_file, flipped)
    result = client.tilt_to(Tilt.Goal.FORWARD)
    assert not result.success
    assert result.message == AGAINST_COMMAND
    assert AGAINST_COMMAND in controller.log_text()
    assert controller.running(), controller.log_text()
