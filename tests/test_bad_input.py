"""Property-based bad input (hypothesis) against the live nodes, in real processes.

Each test starts the node(s) once, then feeds them generated input from a test node:

- JointState messages of any length, names, values and stamps to a controller with no plant;
- effort arrays of any length and values to a lockstep plant;
- parameter updates of any type and value to the controller (``ros2 param set``'s service);
- TunePID requests over the whole field space to the tuner.

The properties: no node dies; no non-finite torque and no torque beyond the limits is ever
published; every input is either accepted (and then it is valid) or refused with a reason,
and a refused one changes nothing. Each test keeps an oracle of what the node must accept,
written from the contract (docs/INTERFACES.md and the nodes' docstrings), and compares the node's
counters with it. The generation is derandomized (a fixed seed, reproducible in CI) and
bounded; each test prints how many inputs it tried.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slosh_controller.parameters import PARAMETERS as CONTROLLER_PARAMETERS
from slosh_controller.parameters import unstable_reason
from slosh_model import joint_space
from slosh_model.description import initial_state, load_config
from slosh_msgs.msg import ControllerStatus
from slosh_msgs.srv import ResetPlant, TunePID
from slosh_testing.processes import thread_scheduling
from slosh_testing.spin import spin_until

pytestmark = pytest.mark.ros

CONFIG = load_config()
LIMITS = np.array(CONFIG.design.torque_limits)  # u_p,i, N m
JOINTS = ['arm_joint_1', 'arm_joint_2', 'tank_joint']
NS = 1_000_000_000
DT_NS = 1_000_000  # the plant period at 1 kHz
STARTUP = 60.0  # s (wall): start-up to discovery on a loaded 2-core machine
SEED = 20240601  # hypothesis seed (derandomize also fixes it; kept for the record)


def hypothesis_settings(max_examples: int) -> settings:
    """Bounded, reproducible settings for a live-node property (no deadline, no database)."""
    return settings(max_examples=max_examples, deadline=None, derandomize=True, database=None,
                    phases=(Phase.explicit, Phase.generate, Phase.shrink),
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture,
                                           HealthCheck.data_too_large])


# Floats: ordinary values, the IEEE specials and the extremes, and anything else.
SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 0.0, 1e16, -1e16]
FLOATS = st.one_of(st.floats(-10.0, 10.0), st.sampled_from(SPECIAL), st.floats())
# Text without NUL (a C string ends there: the node would see a shorter name than the oracle)
# and without surrogates (not encodable as UTF-8, so not a possible message).
TEXT = st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00'),
               max_size=12)


def stamp_ns(msg: Any) -> int:
    """Return the header stamp of ``msg`` in ns."""
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


class Probe:
    """A test node with an EventsExecutor and the subscriptions every test here needs."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.executor = EventsExecutor(context=node.context)
        self.executor.add_node(node)
        self.reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        best_effort = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.commands: list[list[float]] = []
        self.status: list[ControllerStatus] = []
        self.joint_states: dict[int, JointState] = {}
        self.diagnostics: dict[str, dict[str, str]] = {}
        node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                 lambda m: self.commands.append(list(m.data)), best_effort)
        node.create_subscription(ControllerStatus, '/slosh_controller/status',
                                 self.status.append, self.reliable)
        node.create_subscription(JointState, '/joint_states',
                                 lambda m: self.joint_states.__setitem__(stamp_ns(m), m),
                                 self.reliable)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 50)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.diagnostics[status.hardware_id] = {kv.key: kv.value for kv in status.values}

    def spin_until(self, predicate: Callable[[], Any], timeout: float, what: str) -> Any:
        """Spin until ``predicate()`` is truthy; fail naming ``what`` after ``timeout`` s."""
        try:
            return spin_until(self.executor, predicate, timeout, what)
        except TimeoutError as error:
            pytest.fail(str(error), pytrace=False)

    def call(self, future: Any, timeout: float, what: str) -> Any:
        """Spin until ``future`` is done and return its result."""
        self.spin_until(future.done, timeout, what)
        return future.result()


@pytest.fixture
def probe(ros_node: Callable[..., Any]) -> Probe:
    return Probe(ros_node('bad_input_test'))


@pytest.fixture
def controller_probe(ros_node: Callable[..., Any], module_domain: int) -> Probe:
    """A probe in the domain of the module's shared controller."""
    return Probe(ros_node('bad_input_test', domain_id=module_domain))


def assert_torques_safe(tau: list[float], what: str) -> None:
    """Check one published command: 3 finite motor torques with |u_i| <= u_p,i."""
    assert len(tau) == 3, f'{what}: {len(tau)} torques {tau}'
    assert all(math.isfinite(v) for v in tau), f'{what}: non-finite torque {tau}'
    u = joint_space.generalized_forces(np.array(tau))
    # tau = (u1 + u3, u2 + u3, u3): the round trip costs an ulp or so of the limit.
    assert np.all(np.abs(u) <= LIMITS * (1 + 1e-12)), f'{what}: |u| {np.abs(u)} > {LIMITS}'


# --------------------------------------------------------------------------------------------
# JointState to a controller without a plant
# --------------------------------------------------------------------------------------------
# s (wall): state_timeout while a batch is worked off, never reached however loaded the
# machine: a stale controller forgets its last stamp, so a pause between two states of a
# batch would change which ones the stamp rule skips.
STATE_TIMEOUT = 30.0
FORCE_STALE = 0.001  # s: state_timeout set between examples to make the controller stale
STAMP_KINDS = ('next', 'next', 'next', 'same', 'any')


@st.composite
def joint_state_specs(draw: Any) -> dict[str, Any]:
    """Draw one JointState: names, arrays and a stamp kind (resolved when published)."""
    if draw(st.booleans()):
        names = draw(st.permutations(JOINTS))
        names = names + draw(st.lists(st.one_of(st.sampled_from(JOINTS), TEXT), max_size=2))
        names = draw(st.permutations(names))
    else:
        names = draw(st.lists(st.one_of(st.sampled_from(JOINTS), TEXT), max_size=6))
    matching = draw(st.sampled_from([True, True, True, False]))

    def array() -> list[float]:
        size = len(names) if matching else draw(st.integers(0, 8))
        return draw(st.lists(FLOATS, min_size=size, max_size=size))

    return {'name': names, 'position': array(), 'velocity': array(),
            'effort': draw(st.lists(FLOATS, max_size=8)),
            'stamp': draw(st.sampled_from(STAMP_KINDS)),
            'sec': draw(st.integers(-2 ** 31, 2 ** 31 - 100)),
            'nanosec': draw(st.integers(0, 2 ** 32 - 1))}


@dataclass
class StateOracle:
    """What the controller must accept: the rules of its module docstring ("Bad input")."""

    last_stamp: int | None = None
    valid: int = 0
    rejected: int = 0
    reasons: dict[str, int] = field(default_factory=dict)

    def judge(self, names: list[str], position: list[float], velocity: list[float],
              stamp: int) -> bool:
        """Return True if the controller must use this state (and account for it)."""
        reason = ''
        if not all(joint in names for joint in JOINTS):
            reason = 'joint missing'
        elif len(position) != len(names) or len(velocity) != len(names):
            reason = 'lengths'
        else:
            index = [names.index(joint) for joint in JOINTS]
            values = [position[i] for i in index] + [velocity[i] for i in index]
            if not all(math.isfinite(v) for v in values):
                reason = 'non-finite'
            elif self.last_stamp is not None and stamp <= self.last_stamp:
                reason = 'stamp'
        if reason:
            self.rejected += 1
            self.reasons[reason] = self.reasons.get(reason, 0) + 1
            return False
        self.valid += 1
        self.last_stamp = stamp
        return True


@pytest.fixture(scope='module')
def shared_controller(module_launch: Callable[..., Any]) -> Any:
    """A controller without a plant, shared by the JointState and the parameter property.

    The parameter property feeds no state (the controller's counters stay as they were) and
    puts every parameter back; the JointState property counts from a stale hold and restores
    its state_timeout; each reads what it compares with from the node.
    """
    return module_launch('slosh-controller', name='controller',
                         ros_args=['-p', 'autostart:=true',
                                   '-p', f'state_timeout:={STATE_TIMEOUT}', '-p',
                                   'state_queue_depth:=100'])


def test_joint_states_of_any_shape_never_give_an_unsafe_torque(shared_controller,
                                                                controller_probe, first_answer):
    controller, probe = shared_controller, controller_probe
    publisher = probe.node.create_publisher(JointState, '/joint_states', probe.reliable)
    probe.spin_until(lambda: probe.status and publisher.get_subscription_count() > 0, STARTUP,
                     'the controller to come up and subscribe to /joint_states')
    parameters = AsyncParameterClient(probe.node, 'slosh_controller')
    probe.spin_until(lambda: parameters.wait_for_services(timeout_sec=0.0), STARTUP,
                     'the controller parameter services')

    def set_state_timeout(value: float) -> None:
        result = first_answer(probe.executor, lambda: parameters.set_parameters(
            [Parameter('state_timeout', value=value)]), 'setting state_timeout').results[0]
        assert result.successful, result.reason
    oracle = StateOracle()
    q0, q_dot0 = initial_state('section_iv')
    sentinel_position = joint_space.joint_positions(q0).tolist()
    sentinel_velocity = joint_space.joint_positions(q_dot0).tolist()
    counts = {'examples': 0, 'states': 0, 'sentinels': 0, 'batch_checks': 0}

    def publish(names: list[str], position: list[float], velocity: list[float],
                effort: list[float], stamp: int) -> bool:
        msg = JointState(name=names, position=position, velocity=velocity, effort=effort)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, NS)
        publisher.publish(msg)
        return oracle.judge(names, position, velocity, stamp)

    def next_stamp() -> int:
        return (oracle.last_stamp if oracle.last_stamp is not None else NS) + DT_NS

    def processed() -> int:
        d = probe.diagnostics.get('slosh_controller', {})
        return sum(int(d.get(k, 0)) for k in ('cycles', 'rejected_states', 'unsafe_outputs'))

    @given(st.lists(joint_state_specs(), min_size=1, max_size=8))
    @hypothesis_settings(max_examples=40)
    def check(batch: list[dict[str, Any]]) -> None:
        counts['examples'] += 1
        rejected_before = oracle.rejected
        skipped_before = probe.status[-1].rejected_states
        first = len(probe.status)  # statuses of this example only
        for spec in batch:
            if spec['stamp'] == 'next':
                stamp = next_stamp()
            elif spec['stamp'] == 'same':
                stamp = oracle.last_stamp if oracle.last_stamp is not None else 0
            else:
                stamp = spec['sec'] * NS + spec['nanosec']
            sec, nanosec = divmod(stamp, NS)
            if not -2 ** 31 <= sec < 2 ** 31:
                stamp = spec['sec'] * NS
            publish(spec['name'], spec['position'], spec['velocity'], spec['effort'], stamp)
            counts['states'] += 1
        # A sentinel after the batch: a valid state whose status (stamped with the state's
        # stamp) says that the controller has worked off the whole batch.
        sentinel = next_stamp()
        publish(JOINTS, sentinel_position, sentinel_velocity, [], sentinel)
        counts['sentinels'] += 1
        total = oracle.valid + oracle.rejected
        probe.spin_until(lambda: any(stamp_ns(s) == sentinel for s in probe.status[first:])
                         or processed() == total or not controller.running(), 10.0,
                         'the controller to work off the batch (sentinel status or counters)')
        assert controller.running(), controller.log_text()
        for tau in probe.commands:
            assert_torques_safe(tau, 'controller command')
        for status in probe.status:
            if not status.state_stale:
                assert_torques_safe(list(status.effort), f'status at {stamp_ns(status)}')
        latest = next((s for s in reversed(probe.status[first:]) if not s.state_stale), None)
        if latest is not None and stamp_ns(latest) == sentinel:
            skipped = latest.rejected_states - skipped_before
            assert skipped == oracle.rejected - rejected_before, (
                f'the controller skipped {skipped} states of the batch, the rules '
                f'{oracle.rejected - rejected_before}')
            counts['batch_checks'] += 1
        # The next example starts from a fresh hold and stamp base: the controller is made
        # stale by parameter (not by a pause, which a loaded machine makes anywhere).
        seen = len(probe.status)
        set_state_timeout(FORCE_STALE)
        probe.spin_until(lambda: any(s.state_stale for s in probe.status[seen:]), 10.0,
                         'the controller to go stale')
        set_state_timeout(STATE_TIMEOUT)
        oracle.last_stamp = None

    check()
    # The per-batch skip count is checked when the sentinel's status is the batch's last (a
    # law output the controller withholds as unsafe publishes none, and a loaded machine may
    # deliver a later status first): it must have been, at least once.
    assert counts['batch_checks'] >= 1, counts
    probe.spin_until(lambda: processed() == oracle.valid + oracle.rejected, 10.0,
                     'the controller diagnostics to account for every state')
    diagnostics = probe.diagnostics['slosh_controller']
    assert int(diagnostics['rejected_states']) == oracle.rejected
    assert int(diagnostics['cycles']) + int(diagnostics['unsafe_outputs']) == oracle.valid
    for tau in probe.commands:
        assert_torques_safe(tau, 'controller command')
    assert controller.running(), controller.log_text()
    # realtime_priority (default 0) leaves every thread of the process normally scheduled.
    assert diagnostics['scheduling'] == 'normal'
    assert thread_scheduling(controller.popen.pid) == {(os.SCHED_OTHER, 0)}
    print(f"\nbad input: JointState -> controller: {counts['states']} generated states in "
          f"{counts['examples']} examples (+{counts['sentinels']} valid sentinels); "
          f'{oracle.valid} valid, {oracle.rejected} skipped {oracle.reasons}; '
          f"skip counts checked in {counts['batch_checks']} batches; "
          f"{diagnostics['cycles']} commands published, {diagnostics['unsafe_outputs']} "
          f'unsafe law outputs withheld; {len(probe.commands)} commands checked')


# --------------------------------------------------------------------------------------------
# effort arrays to a lockstep plant
# --------------------------------------------------------------------------------------------
COMMAND_BATCH = 8  # < the plant's command reader depth (KEEP_LAST 10)


DRIVE_LIMITS = joint_space.motor_torques(np.asarray(load_config().design.torque_limits))
"""Peak motor torques: the paper's u_p as tau = (u1 + u3, u2 + u3, u3), N m."""


def command_valid(data: list[float]) -> bool:
    """Return True for a command the plant must accept: 3 finite torques within the drives'."""
    return (len(data) == 3 and all(math.isfinite(v) for v in data)
            and bool(np.all(np.abs(data) <= DRIVE_LIMITS)))


COMMANDS = st.one_of(st.lists(FLOATS, min_size=3, max_size=3),
                     st.lists(FLOATS, max_size=7),
                     st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3))


def test_effort_arrays_of_any_shape_to_a_lockstep_plant(launch, probe):
    # A long lockstep_timeout: the plant steps only on an accepted command, so the steps count
    # the accepted commands exactly.
    plant = launch('slosh-plant-sim', name='plant',
                   ros_args=['-p', 'clock_mode:=lockstep', '-p', 'lockstep_timeout:=60.0'])
    publisher = probe.node.create_publisher(Float64MultiArray, '/effort_controller/commands',
                                            probe.reliable)
    reset = probe.node.create_client(ResetPlant, '/slosh_plant_sim/reset')
    # Up means: the reset service, the command reader and this node's /joint_states reader
    # matched (the plant republishes its state until the first command, so a state arrives
    # once the reader has matched). Without the last, the state after the first reset can go
    # to a reader that has not matched yet, and the wait for it finds no state at all.
    probe.spin_until(lambda: reset.service_is_ready()
                     and publisher.get_subscription_count() > 0 and probe.joint_states,
                     STARTUP, 'the plant to come up and its first /joint_states')
    counts = {'examples': 0, 'commands': 0, 'valid': 0, 'non_finite_states': 0}

    @given(st.lists(COMMANDS, min_size=1, max_size=COMMAND_BATCH - 1))
    @hypothesis_settings(max_examples=40)
    def check(batch: list[list[float]]) -> None:
        counts['examples'] += 1
        before = max(probe.joint_states, default=-1)
        response = probe.call(reset.call_async(ResetPlant.Request()), 10.0, 'a reset')
        assert response.success, response.message
        start = probe.spin_until(lambda: max(probe.joint_states) > before and
                                 max(probe.joint_states), 10.0, 'the state after the reset')
        held = []
        for data in [*batch, [0.0, 0.0, 0.0]]:  # the last one: a valid sentinel
            publisher.publish(Float64MultiArray(data=data))
            counts['commands'] += 1
            if command_valid(data):
                held.append(list(data))
        counts['valid'] += len(held)
        end = start + len(held) * DT_NS
        probe.spin_until(lambda: end in probe.joint_states or not plant.running(), 10.0,
                         f'{len(held)} steps (one per accepted command)')
        assert plant.running(), plant.log_text()
        # The plant stepped once per accepted command, with exactly that command held. The
        # reader is reliable and deeper than a batch, so every step's state is here.
        for k, tau in enumerate(held, start=1):
            state = probe.joint_states.get(start + k * DT_NS)
            assert state is not None, f'no state of step {k} of {len(held)} (reliable reader)'
            assert list(state.effort) == tau, (k, state.effort, tau)
            assert all(math.isfinite(v) for v in state.effort)
            if not all(math.isfinite(v) for v in (*state.position, *state.velocity)):
                counts['non_finite_states'] += 1
        assert max(probe.joint_states) == end, 'the plant stepped without an accepted command'

    check()
    probe.spin_until(lambda: int(probe.diagnostics.get('slosh_plant_sim', {}).get(
        'accepted_commands', -1)) == counts['valid'], 10.0,
        'the plant diagnostics to count every accepted command')
    diagnostics = probe.diagnostics['slosh_plant_sim']
    assert int(diagnostics['rejected_commands']) == counts['commands'] - counts['valid']
    assert plant.running(), plant.log_text()
    print(f"\nbad input: effort arrays -> plant: {counts['commands']} commands in "
          f"{counts['examples']} examples (incl. one valid sentinel each); "
          f"{counts['valid']} accepted, {diagnostics['rejected_commands']} rejected; states "
          f"with a non-finite position or rate after a huge finite torque: "
          f"{counts['non_finite_states']}")


# --------------------------------------------------------------------------------------------
# parameter updates to the controller
# --------------------------------------------------------------------------------------------
SPECS = {spec.name: spec for spec in CONTROLLER_PARAMETERS}
GAINS = ('gains.p', 'gains.i', 'gains.d')
PARAMETER_NAMES = [*GAINS, 'k1', 'k2', 'torque_limits', 'settle_tolerance', 'state_timeout',
                   'status_decimation', 'antiwindup_strategy', 'derivative_on_measurement',
                   'joint_names', 'executor', 'feedback_period']
VALUES = st.one_of(
    st.floats(-5.0, 5.0), st.sampled_from(SPECIAL), st.floats(),
    st.integers(-2 ** 63, 2 ** 63 - 1), st.booleans(), TEXT,
    st.lists(st.one_of(st.floats(0.1, 1e3), st.sampled_from(SPECIAL)), max_size=4),
    st.lists(st.integers(-10, 10), min_size=1, max_size=4),
    st.lists(TEXT, min_size=1, max_size=4), st.lists(st.booleans(), min_size=1, max_size=3))


@st.composite
def parameter_updates(draw: Any) -> tuple[str, Any]:
    """Draw a parameter name and a value: anything, or one in the spec's range."""
    name = draw(st.sampled_from(PARAMETER_NAMES))
    spec = SPECS[name]
    in_range: Any = VALUES
    if spec.type is float and not spec.array:
        in_range = st.floats(max(spec.minimum, -5.0), min(spec.maximum, 5.0))
    elif spec.type is float:
        in_range = st.lists(st.floats(spec.minimum, spec.maximum), min_size=3, max_size=3)
    elif spec.type is int:
        in_range = st.integers(spec.minimum, spec.maximum)
    elif spec.choices:
        in_range = st.sampled_from(spec.choices)
    elif spec.type is bool:
        in_range = st.booleans()
    return name, draw(st.one_of(VALUES, in_range))


def acceptable(name: str, value: Any, current: dict[str, Any]) -> bool:
    """Return True if the controller may accept ``name = value`` (the spec table's rules)."""
    spec = SPECS[name]
    if spec.read_only:
        return False
    if spec.array:
        if not isinstance(value, list) or len(value) != spec.length:
            return False
        items = value
    else:
        items = [value]
    if spec.type is float:
        ok = all(type(v) is float and math.isfinite(v) for v in items)
    else:
        ok = all(type(v) is spec.type for v in items)
    if not ok:
        return False
    if spec.choices and any(v not in spec.choices for v in items):
        return False
    for v in items:
        if spec.minimum is not None and v < spec.minimum:
            return False
        if spec.maximum is not None and v > spec.maximum:
            return False
    if name in GAINS:
        gains = {**{g: current[g] for g in GAINS}, name: value}
        return not unstable_reason(gains['gains.p'], gains['gains.i'], gains['gains.d'],
                                   current['k1'], current['k2'])
    return True


def test_parameter_updates_are_refused_with_a_reason_and_change_nothing(shared_controller,
                                                                         controller_probe,
                                                                         first_answer):
    controller, probe = shared_controller, controller_probe
    client = AsyncParameterClient(probe.node, 'slosh_controller')
    probe.spin_until(lambda: client.wait_for_services(timeout_sec=0.0), STARTUP,
                     'the controller parameter services')

    def get(names: list[str]) -> dict[str, Any]:
        values = probe.call(client.get_parameters(names), 10.0, 'get_parameters').values
        return {n: parameter_value_to_python(v) for n, v in zip(names, values)}

    def as_python(value: Any) -> Any:
        return list(value) if isinstance(value, (list, tuple, np.ndarray)) else value

    first = first_answer(probe.executor, lambda: client.get_parameters(PARAMETER_NAMES),
                         'get_parameters')
    original = {n: as_python(parameter_value_to_python(v))
                for n, v in zip(PARAMETER_NAMES, first.values)}
    assert original == {k: as_python(v) for k, v in get(PARAMETER_NAMES).items()}
    counts = {'single': 0, 'atomic': 0, 'accepted': 0, 'refused': 0}

    def restore(names: list[str]) -> None:
        result = probe.call(client.set_parameters_atomically(
            [Parameter(n, value=original[n]) for n in names]), 10.0, 'restore').result
        assert result.successful, result.reason

    @given(parameter_updates())
    @hypothesis_settings(max_examples=80)
    def check_single(update: tuple[str, Any]) -> None:
        name, value = update
        counts['single'] += 1
        result = probe.call(client.set_parameters([Parameter(name, value=value)]), 10.0,
                            f'set {name}').results[0]
        now = as_python(get([name])[name])
        expected = acceptable(name, value, original)
        if result.successful:
            counts['accepted'] += 1
            assert expected, f'{name} = {value!r} was accepted'
            assert now == value, f'{name}: accepted {value!r}, reads {now!r}'
            restore([name])
        else:
            counts['refused'] += 1
            assert result.reason, f'{name} = {value!r} refused without a reason'
            assert now == original[name], f'{name} = {value!r} refused, yet it reads {now!r}'
            assert not expected, f'{name} = {value!r} refused ({result.reason}), spec allows it'

    @given(st.tuples(*[st.one_of(st.floats(-5.0, 5.0), st.sampled_from(SPECIAL))] * 3))
    @hypothesis_settings(max_examples=40)
    def check_gains(gains: tuple[float, float, float]) -> None:
        counts['atomic'] += 1
        result = probe.call(client.set_parameters_atomically(
            [Parameter(n, value=v) for n, v in zip(GAINS, gains)]), 10.0, 'an atomic set').result
        now = get(list(GAINS))
        finite = all(math.isfinite(v) and abs(v) <= 1e3 for v in gains)
        stable = finite and not unstable_reason(*gains, original['k1'], original['k2'])
        if result.successful:
            counts['accepted'] += 1
            assert stable, f'unstable or non-finite gains {gains} were accepted'
            assert [now[n] for n in GAINS] == list(gains)
            restore(list(GAINS))
        else:
            counts['refused'] += 1
            assert result.reason and not stable, (gains, result.reason)
            assert [now[n] for n in GAINS] == [original[n] for n in GAINS], now

    check_single()
    check_gains()
    assert {k: as_python(v) for k, v in get(PARAMETER_NAMES).items()} == original
    assert controller.running(), controller.log_text()
    print(f"\nbad input: parameter updates -> controller: {counts['single']} single sets, "
          f"{counts['atomic']} atomic gain triples; {counts['accepted']} accepted (valid), "
          f"{counts['refused']} refused with a reason")


# --------------------------------------------------------------------------------------------
# TunePID requests to the tuner
# --------------------------------------------------------------------------------------------
def float_arrays(valid: list[list[float]]) -> Any:
    """Arrays of any length and value, of the right length, the empty default, valid ones."""
    size = len(valid[0])
    return st.one_of(st.just([]), st.sampled_from(valid), st.sampled_from(valid),
                     st.lists(FLOATS, min_size=size, max_size=size), st.lists(FLOATS, max_size=5))


@st.composite
def tune_requests(draw: Any) -> TunePID.Request:
    """Draw a TunePID request over the whole field space, bounded in running time."""
    request = TunePID.Request()
    request.seed = draw(st.one_of(st.integers(0, 10), st.just(2 ** 32 - 1),
                                  st.integers(0, 2 ** 32 - 1)))
    request.max_evaluations = draw(st.one_of(st.integers(1, 400), st.just(0),
                                             st.just(2 ** 32 - 1)))
    request.time_budget = draw(st.one_of(st.floats(0.0, 2.0), st.sampled_from(SPECIAL),
                                         st.floats()))
    request.lower_bounds = draw(float_arrays([[-1.0, -0.5, -1.0], [1.5, 2.0, 0.3]]))
    request.upper_bounds = draw(float_arrays([[1.0, 0.5, 1.0], [2.0, 2.8, 0.8]]))
    request.operating_point = draw(float_arrays([[-0.404], [-0.2]]))
    request.max_imag = draw(float_arrays([[15.0], [5.0]]))
    request.torque_limits = draw(float_arrays([list(CONFIG.design.torque_limits)]))
    request.linear_model = draw(st.one_of(st.sampled_from(['', 'locked', 'full']), TEXT))
    request.strict = False
    request.skip_nonlinear_verification = True
    request.apply_to = draw(st.one_of(st.just(''), st.just(''), st.just(''),
                                      st.sampled_from(['no_such_node', '/no/such/node', '~',
                                                       '//']), TEXT))
    # Bounded running time: the evaluation count bounds the search unless it is the largest
    # uint32, then the budget does (0 = the 60 s default: made 1 s). Huge budgets stay with
    # bounded counts. Invalid budgets (NaN, inf, < 0) are refused at once anyway.
    budget = request.time_budget
    if request.max_evaluations == 2 ** 32 - 1 and math.isfinite(budget) and (
            budget == 0.0 or budget > 2.0):
        request.time_budget = 1.0
    return request


def verifying_request() -> TunePID.Request:
    """A strict request: the nonlinear verification runs although it asks to skip it.

    Bounded by its evaluation count, not by wall time, so its answer is the seed's under any
    load (it succeeds, verified on both tilts).
    """
    return TunePID.Request(seed=1, max_evaluations=300, strict=True,
                           skip_nonlinear_verification=True)


def test_tune_requests_over_the_field_space(launch, probe):
    tuner = launch('slosh-tuner', name='tuner')
    client = probe.node.create_client(TunePID, '/slosh_tuner/tune_pid')
    probe.spin_until(client.service_is_ready, STARTUP, '/slosh_tuner/tune_pid')
    counts = {'requests': 0, 'succeeded': 0, 'refused': 0, 'failed': 0}
    slowest = [0.0, None]
    messages: dict[str, int] = {}

    def call(request: TunePID.Request) -> TunePID.Response:
        began = time.monotonic()
        response = probe.call(client.call_async(request), 120.0, f'an answer to {request}')
        took = time.monotonic() - began
        if took > slowest[0]:
            slowest[:] = [took, request]
        counts['requests'] += 1
        assert tuner.running(), tuner.log_text()
        if response.success:
            counts['succeeded'] += 1
            gains = (response.p, response.i, response.d)
            assert all(math.isfinite(g) for g in gains), f'success with gains {gains}'
            assert not unstable_reason(*gains, CONFIG.design.k1, CONFIG.design.k2), gains
        else:
            assert response.message.strip(), f'failure without a reason for {request}'
            kind = 'refused' if response.message.startswith('refused') else 'failed'
            counts[kind] += 1
            key = f"{kind}: {response.message.split(':')[1 if kind == 'refused' else 0][:48]}"
            messages[key.strip()] = messages.get(key.strip(), 0) + 1
        return response

    @given(tune_requests())
    @hypothesis_settings(max_examples=80)
    def check(request: TunePID.Request) -> None:
        call(request)

    check()
    # The nonlinear verification path (strict), and a plain valid request at the end: the node
    # still serves.
    strict = call(verifying_request())
    assert strict.success, strict.message
    for report in (strict.nonlinear_forward, strict.nonlinear_backward):
        assert report.feasible and math.isfinite(report.settling_time), report
    final = call(TunePID.Request(seed=1, max_evaluations=300, skip_nonlinear_verification=True))
    assert final.success, final.message
    assert tuner.running(), tuner.log_text()
    print(f"\nbad input: TunePID -> tuner: {counts['requests']} requests, "
          f"{counts['succeeded']} succeeded (finite, stable gains), {counts['refused']} "
          f"refused, {counts['failed']} failed with a reason; strict request: "
          f'success={strict.success} ({strict.message[:80]}); slowest {slowest[0]:.1f} s')
    for message, count in sorted(messages.items(), key=lambda item: -item[1]):
        print(f'  {count:3d} x {message}')
