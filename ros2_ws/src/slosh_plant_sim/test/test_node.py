"""Node tests with real processes over DDS on loopback (fixtures from slosh_testing).

Numbers are asserted in lockstep mode, where the plant steps only when this test's node
answers a state; wall-clock behaviour (realtime mode) is asserted only loosely.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slosh_common.processes import allocate_domain_id, release_domain_id
from slosh_model import dynamics, joint_space
from slosh_model.description import initial_state, load_config
from slosh_model.liquid import (
    critical_angle_at_volume,
    full_tank_weight,
    rest_volume,
    static_weight,
)
from slosh_msgs.msg import LiquidState
from slosh_msgs.srv import ResetPlant
from slosh_testing.spin import spin_for, spin_until

pytestmark = pytest.mark.ros

CONFIG = load_config()
SYSTEM = CONFIG.system
V0 = rest_volume(SYSTEM)
JOINTS = ['arm_joint_1', 'arm_joint_2', 'tank_joint']
LOCKSTEP = ['-p', 'clock_mode:=lockstep']


def gravity_command(position: Any) -> list[float]:
    """Motor torques balancing gravity at the measured joints, liquid at rest (q_p = 0)."""
    theta = np.asarray(position, dtype=float)
    q = np.array([theta[0], theta[1], theta[0] + theta[1] + theta[2], 0.0])
    return joint_space.motor_torques(dynamics.gravity_vector(q, SYSTEM)[:3]).tolist()


def stamp(msg: Any) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Harness:
    """A test node that watches the plant and can answer its states with commands."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.joint_states: list[JointState] = []
        self.best_effort_count = 0
        self.liquid: list[LiquidState] = []
        self.diagnostics: dict[str, str] = {}
        self.answer: Callable[[JointState], list[float] | None] | None = None
        self.answered_stamp = -1
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        node.create_subscription(JointState, '/joint_states', self._on_joint_state, reliable)
        node.create_subscription(JointState, '/joint_states', self._on_best_effort, best_effort)
        node.create_subscription(LiquidState, '/slosh_plant_sim/liquid_state',
                                 self.liquid.append, reliable)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.load_cell: list[WrenchStamped] = []
        node.create_subscription(WrenchStamped, '/slosh_plant_sim/load_cell',
                                 self.load_cell.append, reliable)
        self.clock: list[int] = []
        node.create_subscription(  # reliable and deep: the test checks every sample
            Clock, '/clock', lambda m: self.clock.append(m.clock.sec * 10**9 + m.clock.nanosec),
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.command_pub = node.create_publisher(Float64MultiArray,
                                                 '/effort_controller/commands', 10)
        self.reset_client = node.create_client(ResetPlant, '/slosh_plant_sim/reset')
        self.parameters = AsyncParameterClient(node, 'slosh_plant_sim')

    def _on_joint_state(self, msg: JointState) -> None:
        self.joint_states.append(msg)
        if self.answer is not None and stamp(msg) >= self.answered_stamp:
            # Answer each state, and a republished one again: the plant republishes only
            # while it has no command at all (ours was lost before discovery completed).
            self.answered_stamp = stamp(msg)
            command = self.answer(msg)
            if command is not None:
                self.send(command)

    def _on_best_effort(self, msg: JointState) -> None:
        self.best_effort_count += 1

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == 'slosh_plant_sim':
                self.diagnostics = {kv.key: kv.value for kv in status.values}

    def send(self, data: list[float]) -> None:
        self.command_pub.publish(Float64MultiArray(data=[float(v) for v in data]))

    def spin_until(self, predicate: Callable[[], Any], timeout: float, what: str) -> Any:
        return spin_until(self.executor, predicate, timeout, what)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for a while (used to show that something does NOT happen)."""
        spin_for(self.executor, seconds)

    def wait_ready(self, plant: Any, timeout: float = 60.0) -> None:
        """Wait until the plant's first state arrived and it hears our commands.

        ``timeout`` (s, wall) covers the process's start-up to discovery: a clean clone's
        Python 3.13 smoke run beside a busy loop took more than 20 s.
        """
        self.spin_until(lambda: self.joint_states or not plant.running(), timeout,
                        'the first /joint_states message')
        assert plant.running(), f'the plant exited:\n{plant.log_text()}'
        self.spin_until(lambda: self.command_pub.get_subscription_count() > 0, timeout,
                        'the plant to subscribe to /effort_controller/commands')

    def wait_diagnostics(self, key: str, predicate: Callable[[str], bool], timeout: float,
                         what: str) -> str:
        return self.spin_until(
            lambda: key in self.diagnostics and predicate(self.diagnostics[key])
            and self.diagnostics[key], timeout, what)

    def call(self, future: Any, timeout: float, what: str) -> Any:
        self.spin_until(future.done, timeout, what)
        return future.result()

    def reset(self, q: list[float], q_dot: list[float],
              volume: list[float] | None = None) -> ResetPlant.Response:
        self.spin_until(lambda: self.reset_client.wait_for_service(timeout_sec=0.0), 20.0,
                        'the reset service')
        future = self.reset_client.call_async(
            ResetPlant.Request(q=q, q_dot=q_dot, volume=volume or []))
        return self.call(future, 10.0, 'the reset response')

    def set_parameter(self, name: str, value: Any) -> Any:
        self.spin_until(lambda: self.parameters.wait_for_services(timeout_sec=0.0), 20.0,
                        'the parameter services')
        future = self.parameters.set_parameters([Parameter(name, value=value)])
        return self.call(future, 10.0, f'setting {name}').results[0]


@pytest.fixture
def harness(ros_node: Callable[..., Any]) -> Harness:
    return Harness(ros_node('plant_sim_test'))


@pytest.fixture
def shared_harness(ros_node: Callable[..., Any], module_domain: int) -> Harness:
    """A test node in the domain of the module's shared plant."""
    return Harness(ros_node('plant_sim_test', domain_id=module_domain))


# A lockstep plant shared by the tests of this module that need no fresh process (a start
# costs a second or more, several on a loaded machine). Each such test begins with what a
# fresh plant gives it, an empty reset (the preset's state, the description's volume, no held
# command, so the plant republishes its state until the test's first command), and puts back
# any parameter it changed. Idle, it costs nothing (a realtime plant would cost a third of a
# core: not shared).
SHARED_PRESET = 'rest'


@pytest.fixture(scope='module', autouse=True)
def lockstep_plant(module_launch: Callable[..., Any]) -> Any:
    """A lockstep plant that never steps without an answer, with every liquid state.

    Its ``initial_preset`` is ``rest``: an empty reset restores that preset's state. It starts
    with the module's first test (idle until a test resets it), not in the first that uses it.
    """
    return module_launch('slosh-plant-sim', name='lockstep_plant', ros_args=[
        *LOCKSTEP, '-p', 'lockstep_timeout:=30.0', '-p', 'liquid_state_decimation:=1',
        '-p', f'initial_preset:={SHARED_PRESET}'])


@pytest.fixture(scope='module', autouse=True)
def turbo_plant(module_launch: Callable[..., Any]) -> Iterator[Any]:
    """A plant with an invalid clock_mode, started with the module's first test, not after.

    In a domain of its own: until it exits, its node (named like the shared plant) exists.
    """
    domain = allocate_domain_id()
    yield module_launch('slosh-plant-sim', name='turbo_plant', env={'ROS_DOMAIN_ID': str(domain)},
                        ros_args=['-p', 'clock_mode:=turbo'])
    release_domain_id(domain)


def reset_ready(harness: Harness, plant: Any) -> None:
    """Reset the shared lockstep ``plant`` to its preset; wait until this node can answer it.

    Ready: the reset state is this node's latest, and the plant's command reader has matched.
    """
    assert plant.running(), f'the shared plant exited:\n{plant.log_text()}'
    response = harness.reset([], [])
    assert response.success, response.message
    expected = joint_space.joint_positions(initial_state(SHARED_PRESET)[0])
    harness.spin_until(lambda: harness.joint_states and np.allclose(
        harness.joint_states[-1].position, expected, rtol=0.0, atol=1e-12), 20.0,
        'the reset state')
    harness.wait_ready(plant)


def run_answering(harness: Harness, steps: int,
                  answer: Callable[[JointState], list[float]]) -> list[JointState]:
    """Answer every state with ``answer`` until ``steps`` steps after the first were seen."""
    start = len(harness.joint_states)
    first = stamp(harness.joint_states[-1])
    harness.answered_stamp = first
    harness.answer = answer
    harness.send(answer(harness.joint_states[-1]))
    harness.spin_until(
        lambda: any(stamp(m) >= first + steps * 1_000_000 for m in harness.joint_states[start:]),
        60.0, f'{steps} lockstep steps')
    harness.answer = None
    return [m for m in harness.joint_states if first < stamp(m) <= first + steps * 1_000_000]


def test_joint_states_carry_the_three_joints_and_never_the_liquid(launch, harness):
    plant = launch('slosh-plant-sim')
    harness.wait_ready(plant)
    harness.spin_until(lambda: len(harness.joint_states) >= 200 and harness.best_effort_count,
                       20.0, '200 states on a reliable and one on a best-effort subscription')
    for msg in harness.joint_states:
        assert list(msg.name) == JOINTS
        assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 3
    stamps = np.array([stamp(m) for m in harness.joint_states])
    steps = np.diff(stamps)
    assert np.all(steps > 0), 'stamps (plant time) must increase'
    assert np.all(steps % 1_000_000 == 0), 'plant time advances in whole 1 ms periods'
    topics = dict(harness.node.get_topic_names_and_types())
    assert topics['/joint_states'] == ['sensor_msgs/msg/JointState']
    assert topics['/slosh_plant_sim/liquid_state'] == ['slosh_msgs/msg/LiquidState']
    assert '/clock' not in topics or not harness.node.count_publishers('/clock')


def test_bad_commands_are_rejected_and_the_node_keeps_the_last_valid_one(launch, harness):
    plant = launch('slosh-plant-sim', ros_args=[*LOCKSTEP, '-p', 'lockstep_timeout:=0.05'])
    harness.wait_ready(plant)
    # Before its first command a lockstep plant only republishes state 0: Section IV's,
    # theta = (q1, q2, q_t - q1 - q2), with zero effort.
    q0, _ = initial_state('section_iv')
    first = harness.joint_states[0]
    assert stamp(first) == 0
    np.testing.assert_allclose(first.position, joint_space.joint_positions(q0), atol=1e-15)
    assert list(first.effort) == [0.0, 0.0, 0.0]
    good = gravity_command(harness.joint_states[-1].position)

    def good_in_force() -> bool:
        # The plant reads commands best effort: one may be lost, so send until one is taken.
        harness.send(good)
        harness.spin_for(0.05)
        return list(harness.joint_states[-1].effort) == good

    harness.spin_until(good_in_force, 10.0, 'a state with the valid command as effort')
    bad_commands = ([1.0, 2.0], [1.0, 2.0, 3.0, 4.0], [math.nan, 0.0, 0.0],
                    [0.0, math.inf, 0.0], [], [1e9, 0.0, 0.0])

    def all_rejected() -> bool:
        # The plant reads commands best effort: resend until every one was counted.
        for bad in bad_commands:
            harness.send(bad)
        harness.spin_for(0.6)  # /diagnostics comes at 2 Hz
        return int(harness.diagnostics.get('rejected_commands', '0')) >= len(bad_commands)

    harness.spin_until(all_rejected, 30.0, f'{len(bad_commands)} rejections in /diagnostics')
    seen = len(harness.joint_states)
    harness.spin_until(lambda: len(harness.joint_states) > seen + 3, 10.0,
                       'lockstep-timeout steps after the bad commands')
    assert plant.running(), f'the plant died:\n{plant.log_text()}'
    for msg in harness.joint_states[seen:]:
        assert list(msg.effort) == good, 'the last valid command must stay in force'
    assert int(harness.diagnostics['accepted_commands']) >= 1  # the good one, maybe resent
    assert 'rejected command' in plant.log_text()


def test_command_timeout_engages_the_brakes_and_commands_release_them(launch, harness):
    # 50 periods of command timeout; unanswered states step after 20 ms of wall time.
    plant = launch('slosh-plant-sim', ros_args=[
        *LOCKSTEP, '-p', 'command_timeout:=0.05', '-p', 'lockstep_timeout:=0.02',
        '-p', 'liquid_state_decimation:=1'])
    harness.wait_ready(plant)
    run_answering(harness, 30, lambda m: gravity_command(m.position))
    moving = harness.joint_states[-1]
    assert any(abs(v) > 1e-6 for v in moving.velocity)
    # No more commands: the plant steps on lockstep_timeout and brakes 50 periods of plant
    # time after the last command took effect.
    braked_from = harness.spin_until(
        lambda: next((i for i, m in enumerate(harness.joint_states)
                      if stamp(m) > stamp(moving) and not any(m.velocity)), None),
        20.0, 'a state with the brakes engaged (all joint velocities 0)')
    braked_stamp = stamp(harness.joint_states[braked_from])
    states = harness.joint_states
    # The state after the step that first held the last command carries it as effort.
    last_command_at = max(stamp(states[i]) for i in range(1, braked_from)
                          if list(states[i].effort) != list(states[i - 1].effort))
    assert braked_stamp - last_command_at == 50_000_000
    harness.spin_until(lambda: len(harness.joint_states) > braked_from + 25, 20.0,
                       '25 braked states')
    braked = harness.joint_states[braked_from:]
    for msg in braked:
        assert list(msg.velocity) == [0.0, 0.0, 0.0]
        assert list(msg.position) == list(braked[0].position)
        assert any(abs(e) > 0.1 for e in msg.effort), 'effort = the brake holding torque'
    liquid = [m for m in harness.liquid if stamp(m) >= braked_stamp]
    assert len(liquid) > 10
    assert len({m.liquid_angle for m in liquid}) > 5, 'the liquid keeps moving under brakes'
    harness.wait_diagnostics('brake_engaged', lambda v: v == 'True', 5.0,
                             'brake_engaged in /diagnostics')
    assert 'brakes engaged' in plant.log_text()
    # Commands return: the brakes release and the arm moves under them.
    resumed = len(harness.joint_states)
    harness.answer = lambda m: gravity_command(m.position)
    harness.send(gravity_command(harness.joint_states[-1].position))
    harness.wait_diagnostics('brake_engaged', lambda v: v == 'False', 5.0,
                             'brake_engaged False while commands are answered again')
    assert any(any(m.velocity) for m in harness.joint_states[resumed:])
    harness.answer = None
    assert harness.diagnostics['brake_engagements'] == '1'
    assert 'brakes released' in plant.log_text()


def test_brakes_hold_in_realtime_until_a_controller_streams_commands(launch, harness):
    plant = launch('slosh-plant-sim')
    harness.wait_ready(plant)
    harness.wait_diagnostics('brake_engaged', lambda v: v == 'True', 10.0,
                             'the brakes to engage without a controller')
    braked_at = round(float(harness.diagnostics['plant_time']) * 1e9)
    harness.spin_until(lambda: stamp(harness.joint_states[-1]) > braked_at + 50_000_000, 10.0,
                       '50 ms of plant time with the brakes engaged')
    braked = [m for m in harness.joint_states if stamp(m) >= braked_at]
    assert braked and all(not any(m.velocity) for m in braked)
    # A controller's stream: every state answered, at whatever rate this process keeps up
    # (no wall-clock rate: a loaded machine may not keep one).
    released = len(harness.joint_states)
    harness.answer = lambda m: gravity_command(m.position)
    try:
        harness.send(gravity_command(harness.joint_states[-1].position))
        harness.spin_until(lambda: 'brakes released' in plant.log_text(), 10.0,
                           'the brakes to release under a stream of commands')
        harness.spin_until(lambda: any(any(m.velocity) for m in harness.joint_states[released:]),
                           10.0, 'the arm to move under the commands')
    finally:
        harness.answer = None
    assert plant.running()


def test_lockstep_runs_with_the_same_commands_are_identical(launch, harness, ros_node):
    # Two plant processes, started at once, each in a domain of its own with its own test
    # node; the second waits (republishing its first state) while the first one runs. Its
    # test node is made only then: one that had queued those republished states would
    # answer them all as soon as the run began, each a command to the plant.
    # No wall-clock bound: a plant never steps without this test's answer, however slow a
    # loaded machine makes the answer.
    second_domain = allocate_domain_id()
    try:
        plants = [launch('slosh-plant-sim', name=f'plant_run_{k}', env=env,
                         ros_args=[*LOCKSTEP, '-p', 'lockstep_timeout:=30.0'])
                  for k, env in ((1, None), (2, {'ROS_DOMAIN_ID': str(second_domain)}))]
        first = one_identical_run(harness, plants[0])
        second = one_identical_run(Harness(ros_node('plant_sim_test_2', domain_id=second_domain)),
                                   plants[1])
    finally:
        release_domain_id(second_domain)
    assert len(first[0]) == 400
    assert first[0] == second[0], 'joint trajectories differ between identical lockstep runs'
    assert first[1] == second[1], 'liquid trajectories differ between identical lockstep runs'
    assert first[0][-1][0] == 400 * 1_000_000
    assert max(abs(v) for row in first[0] for v in row[2]) > 1e-3, 'the run should move'


def one_identical_run(h: Harness, plant: Any) -> tuple[list, list]:
    """400 lockstep steps of ``plant`` under gravity compensation: joint and liquid rows."""
    h.wait_ready(plant)
    states = run_answering(h, 400, lambda m: gravity_command(m.position))
    h.spin_until(lambda: h.liquid and stamp(h.liquid[-1]) >= stamp(states[-1]), 10.0,
                 'the liquid states of the run')
    plant.stop()
    trajectory = [(stamp(m), tuple(m.position), tuple(m.velocity), tuple(m.effort))
                  for m in states]
    # Keyed by stamp: state 0 may have been republished while waiting for the first command.
    liquid = sorted({stamp(m): (stamp(m), m.liquid_angle, m.liquid_rate, m.eta)
                     for m in h.liquid if stamp(m) <= stamp(states[-1])}.values())
    return trajectory, liquid


def test_constant_gravity_compensation_at_rest_holds_the_arm_still(lockstep_plant, shared_harness):
    harness = shared_harness
    reset_ready(harness, lockstep_plant)  # to the plant's initial_preset, 'rest'
    q_rest, _ = initial_state('rest')
    hold = joint_space.motor_torques(dynamics.gravity_vector(q_rest, SYSTEM)[:3]).tolist()
    start = np.array(harness.joint_states[-1].position)
    np.testing.assert_allclose(start, joint_space.joint_positions(q_rest), atol=1e-12)
    states = run_answering(harness, 1000, lambda m: hold)
    positions = np.array([m.position for m in states])
    velocities = np.array([m.velocity for m in states])
    np.testing.assert_allclose(positions, np.broadcast_to(start, positions.shape), atol=1e-9)
    np.testing.assert_allclose(velocities, 0.0, atol=1e-9)
    np.testing.assert_array_equal(states[-1].effort, hold)
    # Lockstep publishes /clock = plant time, before the state of the same instant.
    harness.spin_until(lambda: harness.clock and harness.clock[-1] >= stamp(states[-1]), 5.0,
                       '/clock to reach the last state')
    assert all(b >= a for a, b in zip(harness.clock, harness.clock[1:])), '/clock goes back'
    assert stamp(states[-1]) in harness.clock


def test_reset_rejects_bad_requests_and_changes_nothing(launch, harness):
    plant = launch('slosh-plant-sim', ros_args=[*LOCKSTEP, '-p', 'lockstep_timeout:=0.1'])
    harness.wait_ready(plant)
    run_answering(harness, 5, lambda m: gravity_command(m.position))
    before = harness.joint_states[-1]
    for q, q_dot, fragment in (([0.0, 0.0, 0.0], [], 'q must be empty or have 4'),
                               ([], [0.0] * 5, 'q_dot must be empty or have 4'),
                               ([0.0, math.nan, 0.0, 0.0], [], 'q must be finite'),
                               ([], [0.0, 0.0, math.inf, 0.0], 'q_dot must be finite')):
        response = harness.reset(q, q_dot)
        assert not response.success
        assert fragment in response.message and 'nothing changed' in response.message
    harness.spin_for(0.3)  # lockstep timeouts may step with the held command, never reset
    harness.wait_diagnostics('resets', lambda v: True, 5.0, 'diagnostics')
    assert harness.diagnostics['resets'] == '0'
    later = harness.joint_states[-1]
    assert stamp(later) >= stamp(before)
    response = harness.reset([1.0, -1.0, 0.1, 0.05], [])
    assert response.success, response.message
    def reset_index() -> int | None:
        return next((i for i, m in enumerate(harness.joint_states)
                     if stamp(m) > stamp(later) and abs(m.position[0] - 1.0) < 1e-12), None)

    index = harness.spin_until(reset_index, 5.0, 'the state after the reset')
    reset_state, previous = harness.joint_states[index], harness.joint_states[index - 1]
    # Held-command steps (lockstep_timeout) may have happened before the reset took effect.
    assert stamp(reset_state) == stamp(previous) + 1_000_000, 'a reset advances one period'
    np.testing.assert_allclose(reset_state.position, [1.0, -1.0, 0.1], atol=1e-15)
    _, q_dot0 = initial_state('section_iv')  # empty q_dot = Section IV's rates
    np.testing.assert_allclose(reset_state.velocity, joint_space.joint_positions(q_dot0),
                               atol=1e-15)
    harness.spin_until(lambda: any(stamp(m) == stamp(reset_state) and m.eta == 0.05 - 0.1
                                   for m in harness.liquid), 5.0, 'the reset liquid state')


def test_parameters_reject_bad_updates_with_a_reason(lockstep_plant, shared_harness):
    harness = shared_harness
    reset_ready(harness, lockstep_plant)
    result = harness.set_parameter('substeps', 0)
    assert not result.successful
    result = harness.set_parameter('substeps', 2.5)
    assert not result.successful
    result = harness.set_parameter('command_timeout', -1.0)
    assert not result.successful and 'command_timeout' in result.reason
    result = harness.set_parameter('clock_mode', 'realtime')
    assert not result.successful and 'read-only' in result.reason.lower()
    result = harness.set_parameter('command_timeout', 0.2)
    assert result.successful, result.reason
    result = harness.set_parameter('substeps', 4)
    assert result.successful, result.reason
    future = harness.parameters.get_parameters(['command_timeout', 'substeps', 'rate'])
    values = harness.call(future, 10.0, 'get_parameters').values
    assert [values[0].double_value, values[1].integer_value, values[2].double_value] == [
        0.2, 4, 1000.0]
    # The defaults back, for the next test of the shared plant.
    assert harness.set_parameter('command_timeout', 0.05).successful
    assert harness.set_parameter('substeps', 1).successful


def test_invalid_start_up_parameters_exit_with_a_reason(turbo_plant, wait_for):
    plant = turbo_plant
    wait_for(lambda: not plant.running(), 20.0, 'the plant to refuse clock_mode:=turbo')
    assert plant.returncode == 2
    assert "'clock_mode' must be one of" in plant.log_text()


def liquid_after(harness: Harness, after: int) -> list[LiquidState]:
    """The liquid states received with a stamp later than ``after``, by stamp, once each."""
    return sorted({stamp(m): m for m in harness.liquid if stamp(m) > after}.values(), key=stamp)


def test_a_tilt_past_the_onset_pours_and_liquid_state_reports_it(lockstep_plant, shared_harness):
    """Tank at q_t = -0.6 rad (eq. (7)'s onset is 0.405): V falls, poured rises, eta_c grows."""
    harness = shared_harness
    reset_ready(harness, lockstep_plant)  # the preset's state, full volume, nothing poured
    q_rest, _ = initial_state('rest')
    tilted = [q_rest[0], q_rest[1], -0.6, 0.0]
    assert harness.reset(tilted, [0.0] * 4).success
    harness.spin_until(lambda: harness.joint_states[-1].position[2] == -0.6 - q_rest[0]
                       - q_rest[1], 10.0, 'the tilted state')
    start = stamp(harness.joint_states[-1])
    states = run_answering(harness, 400, lambda m: gravity_command(m.position))
    harness.spin_until(lambda: harness.liquid and stamp(harness.liquid[-1]) >= stamp(states[-1]),
                       10.0, 'the liquid states of the pour')
    liquid = liquid_after(harness, start - 1)
    assert len(liquid) > 50
    volume = np.array([m.volume for m in liquid])
    poured = np.array([m.poured_volume for m in liquid])
    rate = np.array([m.outflow_rate for m in liquid])
    assert np.all(np.isfinite(volume)) and np.all(np.isfinite(poured))
    np.testing.assert_allclose(volume + poured, V0, rtol=0, atol=1e-15)
    assert np.all(np.diff(volume) <= 0.0) and np.all(np.diff(poured) >= 0.0)
    assert poured[-1] > 1e-3 * V0, 'the tilted tank should have poured'
    assert np.all(rate > 0.0) and all(m.head > 0.0 for m in liquid)
    # Consistent: the poured volume between two received states is the outflow's integral.
    times = np.array([stamp(m) for m in liquid]) * 1e-9
    trapezoid = np.sum(0.5 * (rate[1:] + rate[:-1]) * np.diff(times))
    assert poured[-1] - poured[0] == pytest.approx(trapezoid, rel=0.02)
    last = liquid[-1]
    eta_c = critical_angle_at_volume(SYSTEM, CONFIG.design.critical_angle,
                                     last.volume)
    assert eta_c > CONFIG.design.critical_angle
    assert last.eta_margin == pytest.approx(eta_c - abs(last.eta), abs=1e-12)
    assert last.tank_margin < 0.0 and last.spilling == (last.eta_margin < 0.0)


def test_reset_takes_a_volume_and_refuses_a_bad_one(launch, harness):
    plant = launch('slosh-plant-sim', ros_args=[*LOCKSTEP, '-p', 'lockstep_timeout:=0.1',
                                                '-p', 'liquid_state_decimation:=1'])
    harness.wait_ready(plant)
    response = harness.reset([1.0, -1.0, 0.1, 0.05], [], [0.6 * V0])
    assert response.success, response.message
    after = harness.spin_until(
        lambda: next((m for m in harness.liquid if m.volume == 0.6 * V0), None), 5.0,
        'a liquid state at the requested volume')
    assert after.poured_volume == 0.0
    for volume, fragment in (([0.0], 'volume must lie in'), ([math.nan], 'volume must lie in'),
                             ([-1e-3], 'volume must lie in'), ([1.0], 'volume must lie in'),
                             ([1e-3, 1e-3], 'volume must be empty or have 1')):
        response = harness.reset([0.0, 0.0, 0.0, 0.0], [], volume)
        assert not response.success
        assert fragment in response.message and 'nothing changed' in response.message
    assert all(m.volume == 0.6 * V0 for m in liquid_after(harness, stamp(after)))
    response = harness.reset([], [])
    assert response.success, response.message
    harness.spin_until(lambda: harness.liquid[-1].volume == V0, 5.0,
                       "the description's volume after an empty reset")
    # Diagnostics from after the last reset count two resets: the refused ones are not.
    harness.wait_diagnostics('resets', lambda v: int(v) >= 2, 10.0, 'two resets counted')
    assert harness.diagnostics['resets'] == '2'
    assert plant.running()


def test_the_load_cell_weighs_tank_and_liquid_when_enabled(launch, harness):
    plant = launch('slosh-plant-sim', ros_args=[
        *LOCKSTEP, '-p', 'lockstep_timeout:=30.0', '-p', 'load_cell.enabled:=true',
        '-p', 'load_cell.noise:=0.0'])
    harness.wait_ready(plant)
    states = run_answering(harness, 100, lambda m: gravity_command(m.position))
    harness.spin_until(lambda: harness.load_cell and stamp(harness.load_cell[-1])
                       >= stamp(states[-1]), 10.0, 'the load cell readings')
    topics = dict(harness.node.get_topic_names_and_types())
    assert topics['/slosh_plant_sim/load_cell'] == ['geometry_msgs/msg/WrenchStamped']
    state_stamps = {stamp(m) for m in harness.joint_states}
    for reading in harness.load_cell:
        assert stamp(reading) in state_stamps, 'published with a joint state, same stamp'
        assert reading.header.frame_id == 'load_cell'
        assert reading.wrench.force.z == static_weight(SYSTEM, V0)  # upright: nothing left
    assert static_weight(SYSTEM, V0) == pytest.approx((1.68 + 2.744) * 9.81, rel=1e-12)
    # A reset with a volume: the cell weighs the new contents.
    assert harness.reset([], [], [0.5 * V0]).success
    harness.spin_until(lambda: harness.load_cell[-1].wrench.force.z
                       == static_weight(SYSTEM, 0.5 * V0), 5.0, 'the lighter tank')
    # Noise: 0.5 % of the full-tank weight, from the seed; never NaN.
    assert harness.set_parameter('load_cell.noise', 0.005).successful
    assert not harness.set_parameter('load_cell.noise', -1.0).successful
    seen = len(harness.load_cell)
    run_answering(harness, 300, lambda m: gravity_command(m.position))
    harness.spin_for(0.2)
    noisy = np.array([m.wrench.force.z for m in harness.load_cell[seen + 5:]])
    assert len(noisy) > 100 and np.all(np.isfinite(noisy))
    spread = np.std(noisy - static_weight(SYSTEM, 0.5 * V0))
    assert spread == pytest.approx(0.005 * full_tank_weight(SYSTEM), rel=0.3)


def test_the_load_cell_is_silent_by_default(lockstep_plant, shared_harness):
    harness = shared_harness
    reset_ready(harness, lockstep_plant)
    run_answering(harness, 100, lambda m: gravity_command(m.position))
    harness.spin_for(0.3)
    assert harness.node.count_publishers('/slosh_plant_sim/load_cell') == 0
    assert harness.load_cell == []
    assert harness.liquid, 'the plant publishes, only not the load cell'
