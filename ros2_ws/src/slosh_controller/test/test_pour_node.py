"""The Pour action of the controller node, with real processes over DDS on loopback (#15).

Bad goals are refused with their reason and nothing moves: the plant runs in lockstep, so
every plant state is one the controller answered, and the tank must stay where the hold
keeps it. A Pour goal sent while a Tilt goal runs is refused and leaves the tilt alone. A
20 % pour against the plant node with its load cell lands within 1 % with one flow and no
dribble.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from rclpy.action import ActionClient
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from slosh_common.lifecycle import activate_node
from slosh_common.ros_session import Watchdog
from slosh_controller.pour_action import POUR
from slosh_model import joint_space
from slosh_model.description import load_config
from slosh_model.liquid import rest_volume
from slosh_msgs.action import Pour, Tilt
from slosh_msgs.msg import ControllerStatus, LiquidState
from slosh_testing.by_stamp import SerializedByStamp
from slosh_testing.spin import goal_result, send_goal, spin_for, spin_until

pytestmark = pytest.mark.ros

CONFIG = load_config()
V0 = rest_volume(CONFIG.system)
LOCKSTEP = ['-p', 'clock_mode:=lockstep']
FAST = ['-p', 'settle_tolerance:=0.05', '-p', 'settle_dwell:=0.1', '-p', 'state_timeout:=1.0']


class PourHarness:
    """A test node with Tilt and Pour clients and the plant's joint states."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.executor = EventsExecutor(context=node.context)
        self.executor.add_node(node)
        # Kept serialized: a free-running lockstep pair outruns a reader that deserializes
        # every state, and the goal responses would wait behind its queue.
        self.joint_states = SerializedByStamp(JointState)
        self.joint_state_reader = node.create_subscription(
            JointState, '/joint_states', self.joint_states.add,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
        self.tilt = ActionClient(node, Tilt, '/slosh_controller/tilt')
        self.pour = ActionClient(node, Pour, '/slosh_controller/pour')

    def tank_angles(self, since: int = 0) -> np.ndarray:
        """Return q_t (rad) of the received states, in stamp order, from the ``since``-th."""
        stamps = sorted(self.joint_states)[since:]
        return np.array([joint_space.generalized_arm_tank(
            np.array(self.joint_states[s].position))[2] for s in stamps])

    def spin_until(self, predicate: Callable[[], Any], timeout: float, what: str) -> Any:
        return spin_until(self.executor, predicate, timeout, what)

    def activate(self, controller: Any) -> None:
        """Configure and activate the managed controller (it commands nothing before)."""
        activate_node(self.node, 'slosh_controller', 60.0,
                      spin_once=lambda: self.executor.spin_once(timeout_sec=0.01),
                      check=Watchdog({'slosh_controller': controller}).check)

    def send(self, client: ActionClient, goal: Any, feedback: list | None = None) -> Any:
        handle = send_goal(self.executor, client, goal, feedback)
        assert handle.accepted
        return handle

    def result(self, handle: Any, timeout: float) -> Any:
        return goal_result(self.executor, handle, timeout).result


@pytest.fixture
def harness(ros_node: Callable[..., Any]) -> PourHarness:
    return PourHarness(ros_node('pour_test'))


def test_bad_pour_goals_are_refused_and_nothing_moves(launch, harness):
    plant = launch('slosh-plant-sim', name='plant', ros_args=LOCKSTEP)
    controller = launch('slosh-controller', name='controller', ros_args=FAST)
    harness.activate(controller)
    harness.spin_until(lambda: not controller.running() or (
        harness.pour.server_is_ready() and harness.tilt.server_is_ready()
        and len(harness.joint_states) > 50), 30.0, 'the controller and plant states')
    assert controller.running(), controller.log_text()
    before = harness.tank_angles()[-1]
    refused = {
        'volume must be > 0': Pour.Goal(volume=0.0),
        'volume must be > 0 ': Pour.Goal(volume=-1e-4),
        'volume must be finite': Pour.Goal(volume=math.nan),
        'finite': Pour.Goal(volume=math.inf),
        'not less than the contents': Pour.Goal(volume=V0),
        'flow_rate must be >= 0': Pour.Goal(volume=1e-4, flow_rate=-1e-4),
        # Section IV's start is upright, not at the lip: run the forward tilt first.
        'not at rest at the lip': Pour.Goal(volume=0.2 * V0),
    }
    for reason, goal in refused.items():
        result = harness.result(harness.send(harness.pour, goal), 10.0)
        assert not result.success and reason.strip() in result.message, result.message
        assert result.estimated_poured_volume == 0.0
    count = len(harness.joint_states)
    spin_for(harness.executor, 0.5)
    assert len(harness.joint_states) > count, 'the plant stopped'
    moved = np.abs(harness.tank_angles(count - 1) - before)
    assert moved.max() < 0.02, f'the tank moved by {moved.max():.4g} rad'

    # A Pour goal while a Tilt goal runs is refused; the tilt goes on and succeeds.
    tilt = harness.send(harness.tilt, Tilt.Goal(direction=Tilt.Goal.FORWARD))
    during = harness.result(harness.send(harness.pour, Pour.Goal(volume=0.2 * V0)), 10.0)
    assert not during.success and 'running' in during.message, during.message
    tilted = harness.result(tilt, 120.0)
    assert tilted.success, tilted.message
    assert controller.running() and plant.running()


SHAPED = ['-p', 'tank_reference:=zvd', '-p', 'gains.p:=8.0', '-p', 'gains.i:=10.0',
          '-p', 'gains.d:=2.4191']


def test_the_pour_phase_is_the_status_message_constant():
    assert POUR == ControllerStatus.POUR


@pytest.mark.parametrize('feedback', ['load_cell'])
def test_a_pour_goal_pours_against_the_plant(launch, harness, feedback):
    """Forward tilt, a 20 % Pour, backward tilt against the plant node with the volume state.

    The plant's ``~/liquid_state`` (read by the test only) gives the truth: the volume that
    left, and every outflow sample, for dribbles. The load cell runs the whole path (the
    model-only path is its subset; it runs end to end offline in test_pour_action.py; add
    'model' here to run it against the node too, ~40 s more).
    """
    plant_args = list(LOCKSTEP)
    if feedback == 'load_cell':
        plant_args += ['-p', 'load_cell.enabled:=true']
    plant = launch('slosh-plant-sim', name='plant', ros_args=plant_args)
    controller = launch('slosh-controller', name='controller',
                        ros_args=FAST + SHAPED + ['-p', f'volume_feedback:={feedback}'])
    harness.activate(controller)
    liquid: list[LiquidState] = []
    harness.node.create_subscription(LiquidState, '/slosh_plant_sim/liquid_state',
                                     liquid.append,
                                     QoSProfile(depth=1000,
                                                reliability=ReliabilityPolicy.RELIABLE))
    harness.spin_until(lambda: not controller.running() or (
        harness.pour.server_is_ready() and len(harness.joint_states) > 50 and liquid), 30.0,
        'the controller and plant states')
    assert controller.running(), controller.log_text()
    # From here on the test reads only the plant's truth at its default 100 Hz: a test
    # process that took every 1 kHz state would fall seconds behind on a loaded machine,
    # and answer the pour's feedback after the lockstep pour had ended.
    harness.node.destroy_subscription(harness.joint_state_reader)
    forward = harness.result(harness.send(harness.tilt, Tilt.Goal(direction=Tilt.Goal.FORWARD)),
                             120.0)
    assert forward.success, forward.message
    command = 0.2 * V0
    progress: list[Any] = []
    pour = harness.send(harness.pour, Pour.Goal(volume=command), progress)
    harness.spin_until(lambda: progress, 30.0, 'feedback of the pour')
    # A Tilt goal while the pour runs is refused; the pour goes on.
    refused = harness.result(harness.send(harness.tilt,
                                          Tilt.Goal(direction=Tilt.Goal.BACKWARD)), 10.0)
    assert not refused.success and 'Pour goal is running' in refused.message, refused.message
    poured = harness.result(pour, 180.0)
    assert poured.success, poured.message
    assert max(f.estimated_flow_rate for f in progress) > 0.5 * 1.4e-4
    assert min(f.tank_angle for f in progress) < -0.6  # tilted past the lip to pour
    assert poured.estimated_poured_volume == pytest.approx(command, rel=0.01)
    # The backward tilt uses the new level: its default target is upright, eta_c(V) larger.
    backward = harness.result(harness.send(harness.tilt,
                                           Tilt.Goal(direction=Tilt.Goal.BACKWARD)), 120.0)
    assert backward.success, backward.message
    spin_for(harness.executor, 0.5)
    truth = liquid[-1].poured_volume
    goal = 0.02 if feedback == 'model' else 0.01
    assert abs(truth - command) <= goal * command, (truth, command)
    rates = np.array([m.outflow_rate for m in liquid])
    flowing = rates > 0.0
    starts = int(np.sum(flowing[1:] & ~flowing[:-1]) + flowing[0])
    assert starts == 1, f'the flow started {starts} times (dribbles)'
    assert controller.running() and plant.running()
