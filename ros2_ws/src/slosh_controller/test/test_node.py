"""Controller node tests with real processes over DDS on loopback (slosh_testing fixtures).

Numbers are asserted against a lockstep plant, where each step waits for the controller's
answer, so the run is the offline closed loop's. The bad-input, parameter and stale-state
tests run the controller alone and feed it JointStates from the test node.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from rclpy.action import ActionClient
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slosh_common.lifecycle import activate_node
from slosh_common.ros_session import Watchdog
from slosh_common.scheduling import fifo_refusal
from slosh_common.serialized import JointStateEncoder
from slosh_controller.closed_loop import forward_tilt, simulate_tilt
from slosh_controller.law import PidGains
from slosh_model import joint_space
from slosh_model.description import initial_state, load_config
from slosh_msgs.action import Tilt
from slosh_msgs.msg import ControllerStatus, LiquidState
from slosh_plant_sim.plant import PlantSimulator
from slosh_testing.by_stamp import SerializedByStamp
from slosh_testing.processes import thread_scheduling
from slosh_testing.spin import goal_result, send_goal, spin_for, spin_until

pytestmark = pytest.mark.ros

CONFIG = load_config()
PAPER = PidGains.from_paper(*CONFIG.design.paper_gains)
JOINTS = ['arm_joint_1', 'arm_joint_2', 'tank_joint']
LOCKSTEP = ['-p', 'clock_mode:=lockstep', '-p', 'liquid_state_decimation:=1']
# Fast settle for the suite: |e_t| <= 0.05 rad for 0.1 s ends the forward tilt at ~3.7 s.
SETTLE_DWELL = 0.1
FAST_SETTLE = ['-p', 'settle_tolerance:=0.05', '-p', f'settle_dwell:={SETTLE_DWELL}',
               '-p', 'status_decimation:=50']
# Lockstep waits for each answer: a loaded CI machine may pause it longer than the default.
PATIENT = ['-p', 'state_timeout:=1.0']
TRAJECTORY_TOLERANCE = 1e-6  # rad, issue 4: "the plumbing adds no error"
# s (wall) for a lockstep tilt's result: its <= 10 s of plant time pass at the machine's
# speed (~1k steps/s idle, ten times fewer beside a busy loop), so this bounds only a hang.
LOCKSTEP_GOAL_WAIT = 400.0


def stamp_ns(msg: Any) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Harness:
    """A test node that records the controller's and, on request, the plant's topics.

    The 1 kHz topics are read only by the tests that need them (``joint_states``,
    ``liquid``, ``commands``): this process shares 2 cores with the lockstep pair, and each
    1 kHz reliable reader here costs it CPU and the writer's process acknowledgements.
    """

    def __init__(self, node: Any) -> None:
        self.node = node
        self.executor = EventsExecutor(context=node.context)
        self.executor.add_node(node)
        self.reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.joint_states = SerializedByStamp(JointState)
        self.liquid = SerializedByStamp(LiquidState)
        self.status: list[ControllerStatus] = []
        self.commands: list[list[float]] = []
        node.create_subscription(ControllerStatus, '/slosh_controller/status',
                                 self.status.append, self.reliable)
        self.state_pub = node.create_publisher(JointState, '/joint_states', self.reliable)
        self.tilt = ActionClient(node, Tilt, '/slosh_controller/tilt')
        self.parameters = AsyncParameterClient(node, 'slosh_controller')

    def read_joint_states(self) -> None:
        self.node.create_subscription(JointState, '/joint_states', self.joint_states.add,
                                      self.reliable, raw=True)

    def read_liquid(self) -> None:
        self.node.create_subscription(LiquidState, '/slosh_plant_sim/liquid_state',
                                      self.liquid.add, self.reliable, raw=True)

    def read_commands(self) -> Any:
        return self.node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                             lambda m: self.commands.append(list(m.data)),
                                             self.reliable)

    def spin_until(self, predicate: Callable[[], Any], timeout: float, what: str) -> Any:
        return spin_until(self.executor, predicate, timeout, what)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for a while (to show that something does NOT happen)."""
        spin_for(self.executor, seconds)

    def wait_controller(self, controller: Any, timeout: float = 30.0) -> None:
        """Configure and activate the controller, then wait for its servers and a status."""
        activate_node(self.node, 'slosh_controller', timeout,
                      spin_once=lambda: self.executor.spin_once(timeout_sec=0.01),
                      check=Watchdog({'slosh_controller': controller}).check)
        self.spin_until(lambda: not controller.running() or (
            self.tilt.server_is_ready() and self.parameters.wait_for_services(0.0)
            and self.status), timeout, 'the controller to come up')
        assert controller.running(), f'the controller exited:\n{controller.log_text()}'

    def send_goal(self, goal: Tilt.Goal, feedback: list | None = None) -> Any:
        handle = send_goal(self.executor, self.tilt, goal, feedback)
        assert handle.accepted
        return handle

    def result(self, handle: Any, timeout: float) -> Any:
        return goal_result(self.executor, handle, timeout, 'the Tilt result')

    def publish_state(self, stamp: int, position: list[float], velocity: list[float],
                      names: list[str] | None = None) -> None:
        msg = JointState(name=names or JOINTS, position=position, velocity=velocity)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        self.state_pub.publish(msg)


@pytest.fixture
def harness(ros_node: Callable[..., Any]) -> Harness:
    return Harness(ros_node('controller_test'))


@pytest.fixture
def lone_harness(ros_node: Callable[..., Any], module_domain: int) -> Harness:
    """A test node in the domain of the module's shared controller."""
    return Harness(ros_node('controller_test', domain_id=module_domain))


@pytest.fixture(scope='module')
def lone_controller(module_launch: Callable[..., Any]) -> Any:
    """A controller without a plant, shared by the two tests that feed it from this node.

    Neither depends on the other's leftovers: the parameter test publishes no state and puts
    the gains back; the state test starts its stamps afresh and counts from a stale hold.
    """
    return module_launch('slosh-controller', name='lone_controller',
                         ros_args=['-p', 'state_timeout:=1.0', '-p', 'state_queue_depth:=10'])


def last_status(harness: Harness) -> ControllerStatus:
    return harness.status[-1]


def test_forward_tilt_matches_the_offline_closed_loop(launch, harness):
    harness.read_joint_states()
    harness.read_liquid()
    plant = launch('slosh-plant-sim', name='plant', ros_args=LOCKSTEP)
    controller = launch('slosh-controller', name='controller',
                        ros_args=FAST_SETTLE + PATIENT)
    harness.wait_controller(controller)
    harness.spin_until(lambda: any(not s.state_stale for s in harness.status), 30.0,
                       'a status computed from a plant state')
    assert plant.running(), plant.log_text()
    # The plant's states reach this node reliably once its readers have matched the plant's
    # writers: wait for that before the phase starts, or its first states are never seen.
    harness.spin_until(lambda: harness.joint_states and harness.liquid, 30.0,
                       'the plant states at the test node')

    # The controller reads nothing of the liquid: its subscriptions are the joint states only.
    harness.spin_until(lambda: 'slosh_controller' in harness.node.get_node_names(), 10.0,
                       'the controller in the node graph')
    topics = dict(harness.node.get_subscriber_names_and_types_by_node('slosh_controller', '/'))
    assert '/joint_states' in topics
    assert not [name for name in topics if 'liquid' in name or 'slosh_plant_sim' in name], topics

    # An invalid goal is aborted with its reason and leaves the hold alone.
    bad = harness.result(harness.send_goal(Tilt.Goal(direction=7)), 10.0).result
    assert not bad.success and 'direction' in bad.message

    feedback: list[Any] = []
    handle = harness.send_goal(Tilt.Goal(direction=Tilt.Goal.FORWARD), feedback)
    result = harness.result(handle, LOCKSTEP_GOAL_WAIT).result
    assert result.success, result.message
    assert result.torque_limits_held
    assert 2.0 < result.settle_time < 10.0 and abs(result.final_tank_error) <= 0.05
    assert feedback and feedback[-1].phase_time > 2.0

    # Phase start: any FORWARD status gives it (stamp - phase_time, both from stamps); the
    # phase ends at the first state at least settle_dwell after settle_time. The result may
    # overtake the statuses of the phase (another topic; a sample repaired after a loss on a
    # loaded machine comes at the next heartbeat), so wait for one.
    forward = harness.spin_until(
        lambda: [s for s in harness.status if s.phase == ControllerStatus.FORWARD], 10.0,
        'a status of the forward phase')
    start = stamp_ns(forward[0]) - round(forward[0].phase_time * 1e9)
    steps = math.ceil(round((result.settle_time + SETTLE_DWELL) * 1e9) / 1e6)
    end = start + steps * 1_000_000
    harness.spin_until(lambda: (harness.joint_states.newest or 0) >= end, 10.0,
                       'the plant states of the whole phase')
    assert start in harness.joint_states and start in harness.liquid, (
        'the test node missed the plant state at the phase start (overloaded machine?)')

    # The plant's full state at the phase start: joints from /joint_states, liquid from
    # ~/liquid_state (only the test reads it).
    first, liquid = harness.joint_states[start], harness.liquid[start]
    q_bar0 = joint_space.generalized_arm_tank(np.array(first.position))
    q_bar_dot0 = joint_space.generalized_arm_tank(np.array(first.velocity))
    q0 = np.array([*q_bar0, liquid.liquid_angle])
    q_dot0 = np.array([*q_bar_dot0, liquid.liquid_rate])
    offline = simulate_tilt(PAPER, forward_tilt(CONFIG, q0=q0, q_dot0=q_dot0,
                                                horizon=steps * 1e-3))
    # Compare at every recorded state (a loaded test process may miss a few samples).
    # The phase's first state is there (asserted above); a reader that falls a writer's
    # history behind on a loaded machine may miss some later ones, never the comparison.
    indices = [k for k in range(steps + 1) if start + k * 1_000_000 in harness.joint_states]
    assert indices[0] == 0 and len(indices) >= 100, f'only {len(indices)} of {steps + 1} recorded'
    recorded = np.array([joint_space.generalized_arm_tank(np.array(
        harness.joint_states[start + k * 1_000_000].position)) for k in indices])
    error = np.abs(recorded - offline.q[indices, :3])
    assert error.max() <= TRAJECTORY_TOLERANCE, (
        f'max |q_node - q_offline| = {error.max():.3g} rad at step {error.argmax() // 3}')
    np.testing.assert_allclose(result.max_abs_tank_angle,
                               np.max(np.abs(offline.q[:, 2])), atol=TRAJECTORY_TOLERANCE)
    # The initial state counts in both, so the maxima of u agree too.
    np.testing.assert_allclose(result.max_abs_generalized_force,
                               offline.max_abs_generalized_force, rtol=1e-5)
    assert controller.running() and plant.running()


def test_preempt_and_cancel(launch, harness):
    launch('slosh-plant-sim', name='plant', ros_args=LOCKSTEP)
    controller = launch('slosh-controller', name='controller', ros_args=PATIENT)
    harness.wait_controller(controller)
    harness.spin_until(lambda: any(not s.state_stale for s in harness.status), 30.0,
                       'a status computed from a plant state')
    feedback: list[Any] = []
    first = harness.send_goal(Tilt.Goal(direction=Tilt.Goal.FORWARD), feedback)
    harness.spin_until(lambda: feedback, 20.0, 'feedback of the first goal')
    second = harness.send_goal(Tilt.Goal(direction=Tilt.Goal.BACKWARD, timeout=20.0))
    preempted = harness.result(first, 10.0)
    assert not preempted.result.success and 'preempted' in preempted.result.message
    harness.spin_until(lambda: last_status(harness).phase == ControllerStatus.BACKWARD, 10.0,
                       'the backward phase')
    cancel = second.cancel_goal_async()
    harness.spin_until(cancel.done, 10.0, 'the cancel response')
    canceled = harness.result(second, 10.0)
    assert canceled.status == 5, canceled  # GoalStatus.STATUS_CANCELED
    assert 'canceled' in canceled.result.message
    harness.spin_until(lambda: last_status(harness).phase == ControllerStatus.IDLE, 10.0,
                       'the hold after the cancel')


def test_bad_states_are_skipped_and_stale_state_stops_commanding(lone_controller, lone_harness):
    """Over DDS: what StateInput rejects (test_state_input.py) is never answered."""
    harness = lone_harness
    controller = lone_controller
    commands = harness.read_commands()
    harness.wait_controller(controller)
    assert last_status(harness).state_stale, 'stale before any state arrived'
    q, q_dot = initial_state('section_iv')
    position = joint_space.joint_positions(q).tolist()
    velocity = joint_space.joint_positions(q_dot).tolist()
    # Both ways matched: the controller reads this node's states, this node its commands.
    harness.spin_until(lambda: harness.state_pub.get_subscription_count() > 0
                       and commands.get_publisher_count() > 0, 20.0,
                       'the controller to subscribe to /joint_states and this node to its '
                       'commands')

    stamp = 1_000_000_000
    harness.publish_state(stamp, position, velocity)
    harness.spin_until(lambda: harness.commands, 10.0, 'a command for a valid state')
    reference = harness.commands[-1]
    assert all(math.isfinite(v) for v in reference)

    bad = [
        (stamp + 1_000_000, position[:2], velocity[:2], JOINTS[:2]),           # joint missing
        (stamp + 2_000_000, [math.nan, *position[1:]], velocity, None),        # NaN
        (stamp + 3_000_000, position, [*velocity[:2], math.inf], None),        # inf
        (stamp + 4_000_000, position, velocity[:2], None),                     # unequal lengths
    ]
    for state in bad:
        harness.publish_state(*state)
    # Extra joints, any order: accepted. Same state as the first, hold pose unchanged, no PID,
    # so the same command comes back.
    names = ['gripper', 'tank_joint', 'arm_joint_2', 'arm_joint_1']
    harness.publish_state(stamp + 5_000_000, [9.9, position[2], position[1], position[0]],
                          [math.nan, velocity[2], velocity[1], velocity[0]], names)
    harness.spin_until(lambda: len(harness.commands) >= 2, 10.0, 'the command for the last')
    harness.spin_until(lambda: last_status(harness).rejected_states == len(bad), 10.0,
                       f'rejected_states == {len(bad)}')
    harness.spin_for(0.1)
    assert len(harness.commands) == 2, 'a skipped state produced a command'
    assert harness.commands[-1] == reference
    assert controller.running(), controller.log_text()

    # Stale: no state for state_timeout -> reported, and no command without a state.
    harness.spin_until(lambda: last_status(harness).state_stale, 5.0, 'state_stale')
    assert len(harness.commands) == 2
    harness.publish_state(stamp + 6_000_000, position, velocity)
    harness.spin_until(lambda: len(harness.commands) == 3, 10.0, 'commanding to resume')
    harness.spin_until(lambda: not last_status(harness).state_stale, 5.0,
                       'state_stale to clear')
    assert controller.running(), controller.log_text()


DETERMINISM_STEPS = 500


def spin_until_or_none(h: Harness, predicate: Callable[[], Any], timeout: float) -> Any:
    """Spin until ``predicate()`` is truthy (its value) or ``timeout`` s pass (None)."""
    try:
        return h.spin_until(predicate, timeout, '')
    except TimeoutError:
        return None


def answered_run(launch: Callable[..., Any], h: Harness, name: str) -> list[tuple]:
    """Close the loop through one fresh controller process, the plant stepped in this process.

    Lockstep paced by this node: state k (serialized, as the plant node sends it) goes out
    only after the answer to state k - 1 came back on a reliable reader, so no state and no
    answer can be lost however loaded the machine. State 0 is sent again until answered: the
    controller's best-effort reader drops what arrives before it has matched this writer
    (matching is not symmetric), and a copy it did take is refused by the stamp rule, with
    no command. Returns (position, velocity, command) per step.
    """
    controller = launch('slosh-controller', name=name,
                        ros_args=['-p', 'state_timeout:=30.0', '-p', 'autostart:=true'])
    commands: list[tuple[float, ...]] = []
    reader = h.node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                        lambda m: commands.append(tuple(m.data)), h.reliable)
    h.spin_until(lambda: h.state_pub.get_subscription_count() >= 1
                 and reader.get_publisher_count() >= 1, 30.0, f'{name} matched')
    plant = PlantSimulator(CONFIG, 1e-3, *initial_state('section_iv'))
    encoder = JointStateEncoder(JOINTS)
    run = []
    for k in range(DETERMINISM_STEPS):
        sample = plant.joint_sample()
        answered = len(commands)
        state = encoder.encode(*divmod(k * 1_000_000, 1_000_000_000), sample.position,
                               sample.velocity, sample.effort)
        for _ in range(60 if k == 0 else 1):
            h.state_pub.publish(state)
            if spin_until_or_none(h, lambda: len(commands) > answered, 0.5 if k == 0 else 30.0):
                break
        assert len(commands) > answered, f'{name}: no answer to state {k}'
        assert plant.set_command(commands[-1]), plant.last_rejection
        plant.step()
        run.append((sample.position, sample.velocity, commands[-1]))
    controller.stop()
    h.node.destroy_subscription(reader)
    return run


def test_two_lockstep_runs_through_the_controller_are_bit_identical(launch, harness):
    # Two fresh controller processes, one after the other, each closing the loop from the
    # Section IV state with the plant model: the same states, the same commands, bit for bit.
    # It is the hold (eq. (3) with the arm's k1, k2; a change of k1 by 1e-7 shows at step 0):
    # a goal would start at a step that depends on when its execute callback runs.
    first = answered_run(launch, harness, 'controller_run_1')
    second = answered_run(launch, harness, 'controller_run_2')
    differing = [k for k, (a, b) in enumerate(zip(first, second)) if a != b]
    assert not differing, (f'the runs differ first at step {differing[0]}: '
                           f'{first[differing[0]]} vs {second[differing[0]]}')
    assert len({command for _, _, command in first}) > 10, 'the controller should act'
    assert max(abs(a - b) for a, b in zip(first[0][0], first[-1][0])) > 1e-9, 'it should move'


def test_realtime_priority_puts_every_thread_of_the_process_under_fifo(launch, harness):
    # From the spin hook, so the DDS threads that wake the node on a state are included; the
    # hook has run once the watchdog publishes status. (A refusal: test_scheduling.py.)
    refusal = fifo_refusal(20)
    if refusal:
        pytest.skip(f'no SCHED_FIFO privilege here (CAP_SYS_NICE or an rtprio limit): {refusal}')
    controller = launch('slosh-controller', name='fifo_controller',
                        ros_args=['-p', 'realtime_priority:=20'])
    harness.wait_controller(controller)
    assert thread_scheduling(controller.popen.pid) == {(os.SCHED_FIFO, 20)}, \
        controller.log_text()


def test_parameter_sets_are_checked(lone_controller, lone_harness):
    harness = lone_harness
    controller = lone_controller
    harness.wait_controller(controller)

    def call(future: Any, what: str) -> Any:
        harness.spin_until(future.done, 10.0, what)
        return future.result()

    def set_one(name: str, value: Any) -> Any:
        return call(harness.parameters.set_parameters([Parameter(name, value=value)]),
                    f'setting {name}').results[0]

    # NaN fails the descriptor's range first (rclpy's reason names parameter and value).
    cases = [('gains.p', math.nan, ['gains.p', 'nan']),
             # A wrong type fails rclpy's own type check, whose reason names the types.
             ('gains.i', 'large', ['expected', 'DOUBLE', 'STRING']),
             ('gains.p', -5.0, ['gains.p=-5.0', 'unstable']),
             ('torque_limits', [1.0, 2.0], ['torque_limits', '3 elements']),
             ('torque_limits', [1.0, -2.0, 3.0], ['torque_limits', '>=']),
             ('joint_names', ['a', 'b', 'c'], ['read-only'])]
    for name, value, words in cases:
        outcome = set_one(name, value)
        assert not outcome.successful, (name, value)
        for word in words:
            assert word in outcome.reason, outcome.reason
    values = call(harness.parameters.get_parameters(
        ['gains.p', 'gains.i', 'gains.d', 'torque_limits']), 'getting the gains').values
    assert [v.double_value for v in values[:3]] == [1.8566, 0.5634, 2.4191]
    assert list(values[3].double_array_value) == [572.79, 191.69, 12.96]

    # The tuner's way: all three gains at once, or none.
    atomic = call(harness.parameters.set_parameters_atomically(
        [Parameter('gains.p', value=2.0), Parameter('gains.i', value=0.5),
         Parameter('gains.d', value=2.5)]), 'an atomic set').result
    assert atomic.successful, atomic.reason
    rejected = call(harness.parameters.set_parameters_atomically(
        [Parameter('gains.p', value=-5.0), Parameter('gains.d', value=3.0)]),
        'a rejected atomic set').result
    assert not rejected.successful and 'unstable' in rejected.reason
    values = call(harness.parameters.get_parameters(['gains.p', 'gains.i', 'gains.d']),
                  'getting the gains').values
    assert [v.double_value for v in values] == [2.0, 0.5, 2.5]
    assert controller.running(), controller.log_text()
    # Put the paper's gains back for the next test of the shared controller.
    restored = call(harness.parameters.set_parameters_atomically(
        [Parameter('gains.p', value=1.8566), Parameter('gains.i', value=0.5634),
         Parameter('gains.d', value=2.4191)]), 'restoring the gains').result
    assert restored.successful, restored.reason


def test_forward_tilt_with_the_zvd_reference_holds_the_constraints(launch, harness):
    """A goal's ``tank_reference`` picks the model-designed reference (issue 14).

    Designed in the node from the measured start, it holds (8), (9) and the torque limits
    in lockstep.
    """
    stiff = ['-p', 'gains.p:=8.0', '-p', 'gains.d:=2.4191', '-p', 'gains.i:=10.0']
    harness.read_liquid()  # the (8) check; neither joint states nor commands are read
    launch('slosh-plant-sim', name='plant', ros_args=LOCKSTEP)
    controller = launch('slosh-controller', name='controller',
                        ros_args=PATIENT + stiff + ['-p', f'settle_dwell:={SETTLE_DWELL}'])
    harness.wait_controller(controller)
    harness.spin_until(lambda: any(not s.state_stale for s in harness.status), 30.0,
                       'a status computed from a plant state')
    harness.spin_until(lambda: harness.liquid, 30.0, 'the plant states at the test node')
    handle = harness.send_goal(Tilt.Goal(direction=Tilt.Goal.FORWARD, tank_reference='zvd'))
    result = harness.result(handle, LOCKSTEP_GOAL_WAIT).result
    assert result.success, result.message
    assert result.torque_limits_held and max(result.max_abs_generalized_force) > 0.0
    eta_c = CONFIG.design.critical_angle
    assert result.max_abs_tank_angle <= eta_c                                   # (9)
    # Past the desired motion's end (delay + ZVD length + blend), not at the arm's 2 s.
    assert 4.0 < result.settle_time < 10.0 and abs(result.final_tank_error) <= 0.01
    forward = [s for s in harness.status if s.phase == ControllerStatus.FORWARD]
    start = stamp_ns(forward[0]) - round(forward[0].phase_time * 1e9)
    end = start + round((result.settle_time + SETTLE_DWELL) * 1e9)
    harness.spin_until(lambda: (harness.liquid.newest or 0) >= end, 10.0,
                       'the liquid states of the whole phase')
    # (8) on every liquid state received in the phase: a reader that falls a writer's history
    # behind on a loaded machine may miss some, so their count is no delivery measure.
    phase = [m for stamp, m in harness.liquid.items() if start <= stamp <= end]
    assert len(phase) >= 100, f'{len(phase)} liquid states'
    assert max(abs(m.eta) for m in phase) <= eta_c                               # (8)
    assert controller.running(), controller.log_text()
