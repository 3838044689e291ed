"""/slosh_controller as a managed node: its lifecycle over DDS, with real processes (#27).

A test node drives every transition through the standard ``lifecycle_msgs`` services
(``slosh_common.lifecycle``) while a lockstep plant publishes states, and counts the torque
commands on ``/effort_controller/commands`` with a reliable reader: none before activation,
commands while active, none after deactivation. The first command after an activation holds
the measured pose: against a plant at rest it is the gravity load of that pose, computed here
in closed form from Table I (the potential energy of the chain differentiated by hand).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.action import ActionClient
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slosh_common.lifecycle import LifecycleClient, LifecycleError, activate_node
from slosh_common.ros_session import Watchdog
from slosh_common.serialized import JointStateEncoder
from slosh_controller.node import INACTIVE_REFUSAL
from slosh_model import joint_space
from slosh_model.description import load_config
from slosh_model.parameters import PouringSystem
from slosh_msgs.action import Tilt
from slosh_msgs.srv import ResetPlant
from slosh_testing.spin import goal_result, send_goal, spin_until

pytestmark = pytest.mark.ros

CONFIG = load_config()
STARTUP = 60.0  # s (wall): start-up to discovery on a loaded 2-core machine
# The plant steps on with the held command 0.1 s after an unanswered state (default 0.5 s),
# so states keep coming while the controller is inactive.
PLANT = ['-p', 'clock_mode:=lockstep', '-p', 'lockstep_timeout:=0.1']
CONTROLLER = ['-p', 'state_timeout:=5.0', '-p', 'status_decimation:=50']
POSE_FIRST = (1.3, -1.0, 0.2)
"""(q1, q2, q_t) at rest where the first activation starts (the liquid at rest, q_p = 0)."""
POSE_AGAIN = (1.1, -0.6, -0.3)
"""The rest pose of the second activation."""
PAPER_GAINS = (1.8566, 0.5634, 2.4191)  # p, i, d


def gravity_hold(q_bar: tuple[float, float, float], s: PouringSystem) -> np.ndarray:
    """Motor torques (tau1, tau2, tau3) that hold the arm and tank at rest at ``q_bar``.

    The controller's model, the pendulum at q_p = 0: V = g (m1 y1 + m2 y2 + m_t y_t + m_p y_p)
    with y1 = lc1 sin q1, y2 = l1 sin q1 + lc2 sin(q1 + q2), y_t = l1 sin q1 + l2 sin(q1 + q2)
    - (l_t + l_ct) cos q_t and y_p = l1 sin q1 + l2 sin(q1 + q2) - l_t cos q_t - l_p; u = dV/dq
    and tau = (u1 + u3, u2 + u3, u3) (docs/CONVENTIONS.md).
    """
    q1, q2, q_t = q_bar
    carried = s.m_t + s.m_p
    elbow = s.g * (s.m2 * s.lc2 + carried * s.l2) * math.cos(q1 + q2)
    u1 = s.g * (s.m1 * s.lc1 + (s.m2 + carried) * s.l1) * math.cos(q1) + elbow
    u3 = s.g * (s.m_t * (s.l_t + s.l_ct) + s.m_p * s.l_t) * math.sin(q_t)
    return np.array([u1 + u3, elbow + u3, u3])


class Rig:
    """The test node: lifecycle, Tilt and parameter clients, the plant's reset, two readers."""

    def __init__(self, node: Any, controller: Any) -> None:
        self.node = node
        self.controller = controller
        self.executor = EventsExecutor(context=node.context)
        self.executor.add_node(node)
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.commands: list[list[float]] = []
        self.states: list[JointState] = []
        self.command_reader = node.create_subscription(
            Float64MultiArray, '/effort_controller/commands',
            lambda m: self.commands.append(list(m.data)), reliable)
        node.create_subscription(JointState, '/joint_states', self.states.append, reliable)
        self.lifecycle = LifecycleClient(node, '/slosh_controller', spin_once=self.spin_once,
                                         check=Watchdog({'slosh_controller': controller}).check)
        self.tilt = ActionClient(node, Tilt, '/slosh_controller/tilt')
        self.parameters = AsyncParameterClient(node, '/slosh_controller')
        self.reset = node.create_client(ResetPlant, '/slosh_plant_sim/reset')
        self.change_state = node.create_client(ChangeState, '/slosh_controller/change_state')

    def spin_once(self) -> None:
        self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, predicate: Callable[[], Any], timeout: float, what: str) -> Any:
        return spin_until(self.executor, predicate, timeout, what)

    def call(self, future: Any, what: str) -> Any:
        self.spin_until(future.done, 30.0, what)
        return future.result()

    def set_gains(self, p: float, i: float, d: float) -> None:
        """Set the gains as the tuner does (set_parameters_atomically) and read them back."""
        parameters = [Parameter(f'gains.{name}', value=value)
                      for name, value in zip('pid', (p, i, d))]
        result = self.call(self.parameters.set_parameters_atomically(parameters),
                           'set_parameters_atomically').result
        assert result.successful, result.reason
        values = self.call(self.parameters.get_parameters(['gains.p', 'gains.i', 'gains.d']),
                           'get_parameters').values
        assert [v.double_value for v in values] == [p, i, d]

    def refused_by_id(self, transition: int) -> bool:
        """Request a transition by id alone, as a raw client may; True if it was refused.

        Sent again until answered (a refusal changes nothing, and an answer to a client the
        server has not matched yet is lost).
        """
        request = ChangeState.Request(transition=Transition(id=transition))
        for _ in range(10):
            future = self.change_state.call_async(request)
            answer = spin_until_or_none(self.executor, future.done, 5.0)
            if answer:
                return not future.result().success
            self.change_state.remove_pending_request(future)
        raise AssertionError('change_state never answered')

    def rest_at(self, pose: tuple[float, float, float]) -> None:
        """Reset the plant to ``pose`` at rest, and wait for its state here."""
        response = self.call(self.reset.call_async(ResetPlant.Request(
            q=[*pose, 0.0], q_dot=[0.0] * 4, volume=[])), 'the plant reset')
        assert response.success, response.message
        theta = joint_space.joint_positions(np.array([*pose, 0.0]))
        self.spin_until(lambda: self.states and np.allclose(
            self.states[-1].position, theta, atol=1e-12), 30.0, f'a plant state at {pose}')

    def states_arrive(self, count: int, what: str) -> None:
        """Spin until ``count`` more plant states came (the plant publishes on meanwhile)."""
        seen = len(self.states)
        self.spin_until(lambda: len(self.states) >= seen + count, 30.0, what)

    def first_command_after(self, count: int) -> np.ndarray:
        self.spin_until(lambda: len(self.commands) > count, 30.0, 'a command')
        return np.array(self.commands[count])


@pytest.fixture
def rig(launch: Callable[..., Any], ros_node: Callable[..., Any]) -> Rig:
    launch('slosh-plant-sim', name='plant', ros_args=PLANT)
    controller = launch('slosh-controller', name='controller', ros_args=CONTROLLER)
    rig = Rig(ros_node('lifecycle_test'), controller)
    rig.spin_until(lambda: rig.lifecycle.services_are_ready() and rig.reset.service_is_ready()
                   and rig.parameters.services_are_ready() and rig.states, STARTUP,
                   'the controller lifecycle services and the plant states')
    return rig


def test_every_transition_commands_only_while_active_and_starts_bumpless(rig):
    lifecycle, commands = rig.lifecycle, rig.commands
    # Unconfigured: no Tilt server, no command, gains still settable (the tuner's way).
    assert lifecycle.state(30.0) == 'unconfigured'
    # A transition this state does not offer, by id alone (rclpy's own handler raises on it):
    # refused, and the node lives on, unconfigured.
    assert rig.refused_by_id(Transition.TRANSITION_ACTIVATE)
    assert rig.refused_by_id(99)
    assert lifecycle.state(30.0) == 'unconfigured' and rig.controller.running()
    rig.set_gains(2.0, 0.5, 2.5)
    rig.rest_at(POSE_FIRST)
    rig.states_arrive(3, 'plant states while unconfigured')
    assert not rig.tilt.server_is_ready()

    assert lifecycle.transition('configure', 30.0) == 'inactive'
    assert set(lifecycle.available_transitions(30.0)) >= {'activate', 'cleanup', 'shutdown'}
    rig.spin_until(lambda: rig.tilt.server_is_ready()
                   and rig.command_reader.get_publisher_count() > 0, 30.0,
                   'the Tilt server and the command writer of the configured controller')
    rig.states_arrive(3, 'plant states while inactive')
    refused = goal_result(rig.executor, send_goal(rig.executor, rig.tilt, Tilt.Goal(
        direction=Tilt.Goal.FORWARD)), 30.0).result
    assert not refused.success and refused.message == INACTIVE_REFUSAL
    assert 'inactive' in refused.message and 'activate' in refused.message
    rig.set_gains(*PAPER_GAINS)
    assert commands == [], 'a command before activation'

    # Active: the first command holds the pose at rest, exactly the gravity load.
    assert lifecycle.transition('activate', 30.0) == 'active'
    first = rig.first_command_after(0)
    expected = gravity_hold(POSE_FIRST, CONFIG.system)
    np.testing.assert_allclose(first, expected, rtol=1e-9, atol=1e-9)
    assert np.all(np.abs(expected) > 0.5)  # each joint carries a load: the check can fail
    rig.spin_until(lambda: len(commands) > 200, 60.0, 'commands while active')

    # A running goal is aborted by the deactivation, with the reason. Back to upright with
    # the arm held, over 30 s of plant time: it is running when the deactivation comes.
    feedback: list[Any] = []
    handle = send_goal(rig.executor, rig.tilt, Tilt.Goal(
        direction=Tilt.Goal.BACKWARD, duration=30.0, timeout=60.0), feedback)
    assert handle.accepted
    rig.spin_until(lambda: feedback, 30.0, 'feedback of the tilt')
    assert lifecycle.transition('deactivate', 30.0) == 'inactive'
    aborted = goal_result(rig.executor, handle, 30.0)
    assert aborted.status == 6, aborted  # GoalStatus.STATUS_ABORTED
    assert 'deactivated' in aborted.result.message, aborted.result.message
    # The plant steps on with the held command; its states are no longer answered. The
    # commands sent before the transition have arrived once a few states came after it.
    rig.states_arrive(3, 'plant states after the deactivation')
    count = len(commands)
    rig.states_arrive(5, 'more plant states while inactive')
    assert len(commands) == count, 'a command after deactivation'

    # Active again, at another pose: the hold starts from the new measured state, not from
    # the aborted tilt's references or integral (a PD towards them would add k2 D e).
    rig.rest_at(POSE_AGAIN)
    assert lifecycle.transition('activate', 30.0) == 'active'
    again = rig.first_command_after(count)
    expected = gravity_hold(POSE_AGAIN, CONFIG.system)
    np.testing.assert_allclose(again, expected, rtol=1e-9, atol=1e-9)
    rig.spin_until(lambda: len(commands) > count + 100, 60.0, 'commands while active again')
    rig.set_gains(*PAPER_GAINS)

    # Cleanup releases the servers and topics; shutdown finalizes; gains stay settable.
    assert lifecycle.transition('deactivate', 30.0) == 'inactive'
    assert lifecycle.transition('cleanup', 30.0) == 'unconfigured'
    rig.spin_until(lambda: not rig.tilt.server_is_ready()
                   and rig.command_reader.get_publisher_count() == 0, 30.0,
                   'the Tilt server and the command writer to go away')
    rig.set_gains(2.0, 0.5, 2.5)
    assert lifecycle.transition('configure', 30.0) == 'inactive'
    assert lifecycle.transition('shutdown', 30.0) == 'finalized'
    assert rig.controller.running(), rig.controller.log_text()
    log = rig.controller.log_text()
    assert 'Traceback' not in log and 'configure failed' not in log, log


def test_activation_helper_and_autostart(launch, ros_node):
    """activate_node brings an unconfigured controller to active; autostart:=true starts so."""
    managed = launch('slosh-controller', name='managed', ros_args=['-r', '__node:=managed'])
    started = launch('slosh-controller', name='autostarted',
                     ros_args=['-r', '__node:=autostarted', '-p', 'autostart:=true'])
    node = ros_node('lifecycle_helper_test')
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    commands: list[Any] = []
    reader = node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                      commands.append, reliable)
    state_writer = node.create_publisher(JointState, '/joint_states', reliable)

    def spin_once() -> None:
        executor.spin_once(timeout_sec=0.01)

    clients = {name: LifecycleClient(node, name, spin_once=spin_once,
                                     check=Watchdog({name: process}).check)
               for name, process in (('managed', managed), ('autostarted', started))}
    assert clients['autostarted'].state(STARTUP) == 'active'
    assert clients['managed'].state(STARTUP) == 'unconfigured'
    # autostart: it commands from the first state, as the controller did before #27.
    spin_until(executor, lambda: reader.get_publisher_count() == 1
               and state_writer.get_subscription_count() >= 1, STARTUP,
               'the autostarted controller to match this node both ways')
    encoder = JointStateEncoder(['arm_joint_1', 'arm_joint_2', 'tank_joint'])
    theta = joint_space.joint_positions(np.array([*POSE_FIRST, 0.0]))
    for stamp in range(1, 100):
        state_writer.publish(encoder.encode(0, stamp * 1_000_000, theta, [0.0] * 3,
                                            [0.0] * 3))
        if spin_until_or_none(executor, lambda: commands, 0.5):
            break
    assert commands, 'the autostarted controller answered no state'
    np.testing.assert_allclose(commands[0].data, gravity_hold(POSE_FIRST, CONFIG.system),
                               rtol=1e-9, atol=1e-9)

    activate_node(node, 'managed', STARTUP, spin_once=spin_once,
                  check=Watchdog({'managed': managed}).check)
    assert clients['managed'].state(30.0) == 'active'
    activate_node(node, 'managed', 30.0, spin_once=spin_once)  # already active: no change
    assert clients['managed'].state(30.0) == 'active'
    # A finalized node cannot be activated: the error names it and the state.
    assert clients['managed'].transition('shutdown', 30.0) == 'finalized'
    with pytest.raises(LifecycleError, match='/managed is finalized'):
        activate_node(node, 'managed', 30.0, spin_once=spin_once)
    assert managed.running() and started.running()


def spin_until_or_none(executor: Any, predicate: Callable[[], Any], timeout: float) -> Any:
    """Spin until ``predicate()`` is truthy (its value) or ``timeout`` s pass (None)."""
    try:
        return spin_until(executor, predicate, timeout, '')
    except TimeoutError:
        return None
