"""Fault tests with real processes: a node dies in the middle of a job, then comes back.

Every number is asserted against a lockstep plant (``clock_mode:=lockstep``): it steps only
when the controller answers, so the plant's time (the JointState stamps) is the clock of the
assertions and a loaded machine changes nothing but the wall time. With no controller a
lockstep plant steps on its ``lockstep_timeout`` (wall s) with the held command, so the
command timeout and the brakes run in plant time exactly as in realtime mode. The tests set
that timeout to 1 ms while no controller runs, so a second of braked plant time costs about
a second of wall time, and back to 0.5 s once the controller answers again.

Processes are killed with SIGKILL to their process group (``ros2 run``-style launchers
ignore a signal to their PID). A killed Fast DDS participant stays in the ROS graph until
its lease expires (20 s with the default profile), so the graph checks that expect exactly one
node of a name use graceful stops; the SIGKILL cases report the count instead.
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.action import ActionClient
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slosh_common.processes import allocate_domain_id, release_domain_id
from slosh_model import dynamics, joint_space
from slosh_model.description import initial_state, load_config
from slosh_msgs.action import Tilt
from slosh_msgs.msg import ControllerStatus, LiquidState, TuneProgress
from slosh_msgs.srv import ResetPlant, TunePID
from slosh_testing.by_stamp import SerializedByStamp
from slosh_testing.spin import spin_for, spin_until

pytestmark = pytest.mark.ros

CONFIG = load_config()
PAPER_GAINS = {'gains.p': CONFIG.design.paper_gains[0], 'gains.i': CONFIG.design.paper_gains[2],
               'gains.d': CONFIG.design.paper_gains[1]}
DT = 1e-3  # s, the plant period at the default rate (1 kHz)
NS = 1_000_000_000
# Every liquid state: the tests read the liquid at exact plant stamps (the default is 1 in 10).
LOCKSTEP = ['-p', 'clock_mode:=lockstep', '-p', 'liquid_state_decimation:=1']
COMMAND_TIMEOUT = 0.05  # s of plant time: the plant's default command_timeout
FAST_LOCKSTEP_TIMEOUT = 0.001  # s (wall): braked plant time passes at about 1 kHz
SLOW_LOCKSTEP_TIMEOUT = 0.5  # s (wall): the default, every step answers a command
# Fast settle (|e_t| <= 0.05 rad for 0.1 s); lockstep pauses on a loaded machine can exceed
# the default state_timeout, so the controller is patient unless a test needs it otherwise.
# autostart: the controller commands from its first state (no lifecycle calls here).
AUTOSTART = ['-p', 'autostart:=true']
CONTROLLER = [*AUTOSTART, '-p', 'settle_tolerance:=0.05', '-p', 'settle_dwell:=0.1',
              '-p', 'state_timeout:=1.0', '-p', 'status_decimation:=10']
STARTUP = 60.0  # s (wall): start-up to discovery on a loaded 2-core machine
GOAL_RESPONSE_WAIT = 10.0  # s (wall): for one goal's answer before it is sent again
BRAKED_WINDOW = 3.0  # s of plant time observed with the brakes on
FORWARD_PHASE_TIME = 0.5  # s into the forward tilt when the fault is injected


def stamp_ns(msg: Any) -> int:
    """Return the header stamp of ``msg`` in ns."""
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def braked(state: JointState) -> bool:
    """Return True for a state published with the brakes on (the rates are exactly zero)."""
    return all(v == 0.0 for v in state.velocity)


class Rig:
    """A test node recording the topics of the plant, the controller and the tuner."""

    def __init__(self, node: Any, first_answer: Callable[..., Any]) -> None:
        self.node = node
        self.first_answer = first_answer  # see tests/conftest.py
        self.executor = EventsExecutor(context=node.context)
        self.executor.add_node(node)
        reliable = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        # The 1 kHz topics kept serialized: a lockstep pair outruns a reader that
        # deserializes each message, and the goal responses would wait behind its queue.
        self.joint_states = SerializedByStamp.subscribe(node, JointState, '/joint_states',
                                                        reliable)
        self.liquid = SerializedByStamp.subscribe(node, LiquidState,
                                                  '/slosh_plant_sim/liquid_state', reliable)
        self.status: list[ControllerStatus] = []
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.progress: list[TuneProgress] = []
        node.create_subscription(ControllerStatus, '/slosh_controller/status',
                                 self.status.append, reliable)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 50)
        node.create_subscription(TuneProgress, '/slosh_tuner/progress', self.progress.append,
                                 100)
        self.command_pub = node.create_publisher(Float64MultiArray,
                                                 '/effort_controller/commands', reliable)
        self.state_pub = node.create_publisher(JointState, '/joint_states', reliable)
        self.tilt = ActionClient(node, Tilt, '/slosh_controller/tilt')
        self.tune = node.create_client(TunePID, '/slosh_tuner/tune_pid')
        self.reset = node.create_client(ResetPlant, '/slosh_plant_sim/reset')
        self._parameter_clients: dict[str, AsyncParameterClient] = {}

    # -- recording ---------------------------------------------------------------------------
    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            values['_stamp_ns'] = str(stamp_ns(msg))  # the node's clock (system time)
            self.diagnostics[status.hardware_id] = values

    def plant_diagnostics(self) -> dict[str, str]:
        """Return the latest /diagnostics values of the plant ({} before the first)."""
        return self.diagnostics.get('slosh_plant_sim', {})

    def controller_diagnostics(self, after_ns: int) -> dict[str, str]:
        """Wait for a /diagnostics report of the controller stamped after ``after_ns``."""
        def newer() -> dict[str, str] | None:
            values = self.diagnostics.get('slosh_controller', {})
            return values if int(values.get('_stamp_ns', 0)) > after_ns else None
        return self.spin_until(newer, 10.0, 'a /diagnostics report of the controller')

    # -- waiting -----------------------------------------------------------------------------
    def spin_until(self, predicate: Callable[[], Any], timeout: float, what: str) -> Any:
        """Spin until ``predicate()`` is truthy; fail naming ``what`` after ``timeout`` s."""
        try:
            return spin_until(self.executor, predicate, timeout, what)
        except TimeoutError as error:
            pytest.fail(str(error), pytrace=False)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` (to show that something does NOT happen)."""
        spin_for(self.executor, seconds)

    def call(self, future: Any, timeout: float, what: str) -> Any:
        """Spin until ``future`` is done and return its result."""
        self.spin_until(future.done, timeout, what)
        return future.result()

    # -- services ----------------------------------------------------------------------------
    def parameters(self, node_name: str) -> AsyncParameterClient:
        """Return a parameter client of ``node_name`` (cached)."""
        if node_name not in self._parameter_clients:
            self._parameter_clients[node_name] = AsyncParameterClient(self.node, node_name)
        return self._parameter_clients[node_name]

    def get(self, node_name: str, names: list[str]) -> list[Any]:
        """Return the values of parameters ``names`` of ``node_name``."""
        client = self.parameters(node_name)
        self.spin_until(lambda: client.wait_for_services(timeout_sec=0.0), STARTUP,
                        f'the parameter services of {node_name}')
        values = self.first_answer(self.executor, lambda: client.get_parameters(names),
                                   f'{node_name} get_parameters')
        return [parameter_value_to_python(value) for value in values.values]

    def set(self, node_name: str, name: str, value: Any) -> Any:
        """Set one parameter of ``node_name`` (idempotent); return its SetParametersResult."""
        client = self.parameters(node_name)
        self.spin_until(lambda: client.wait_for_services(timeout_sec=0.0), STARTUP,
                        f'the parameter services of {node_name}')
        response = self.first_answer(
            self.executor, lambda: client.set_parameters([Parameter(name, value=value)]),
            f'setting {node_name} {name}')
        return response.results[0]

    def send_goal(self, goal: Tilt.Goal, feedback: list | None = None) -> Any:
        """Send a Tilt goal and return its (accepted) handle."""
        self.spin_until(self.tilt.server_is_ready, STARTUP, 'the Tilt action server')
        deadline = time.monotonic() + STARTUP
        while True:
            future = self.tilt.send_goal_async(
                goal, feedback_callback=None if feedback is None else
                (lambda m: feedback.append(m.feedback)))
            try:  # spin_until of slosh_common: self.spin_until fails the test at once
                spin_until(self.executor, future.done, GOAL_RESPONSE_WAIT, 'the goal response')
                handle = future.result()
                break
            except TimeoutError:
                # A restarted server that has not discovered this client yet answers into
                # the void (Fast DDS drops a reply to an unknown reader); a graph entry of a
                # killed server lingers for its lease. Send again: a new goal preempts one
                # whose answer was lost.
                if time.monotonic() > deadline:
                    raise
        assert handle.accepted
        return handle

    def node_count(self, name: str) -> int:
        """Return how many nodes called ``name`` the graph lists."""
        return sum(1 for n, _ in self.node.get_node_names_and_namespaces() if n == name)

    # -- processes ---------------------------------------------------------------------------
    def wait_controller(self, controller: Any) -> None:
        """Wait until the controller's action server and a status of this instance are up."""
        count = len(self.status)
        self.spin_until(lambda: not controller.running() or (
            self.tilt.server_is_ready() and len(self.status) > count), STARTUP,
            'the controller to come up')
        assert controller.running(), f'the controller exited:\n{controller.log_text()}'

    def commanding(self, since: int = 0) -> ControllerStatus | None:
        """Return the first status computed from a plant state after ``status[since]``."""
        return next((s for s in self.status[since:] if not s.state_stale), None)


def kill(process: Any, rig: Rig | None = None) -> None:
    """SIGKILL the whole process group of ``process`` and wait until it is gone."""
    process.send_signal(signal.SIGKILL)
    deadline = time.monotonic() + 10.0
    while process.group_alive() and time.monotonic() < deadline:
        if rig is not None:
            rig.executor.spin_once(timeout_sec=0.01)
        else:
            time.sleep(0.01)
    assert not process.group_alive(), f'{process} survived SIGKILL'
    process.stop(timeout=1.0)  # reaps the leader, closes the log


@pytest.fixture
def fresh_domain(ros_env: dict[str, str]) -> Iterator[dict[str, str]]:
    """A domain of this test alone: the nodes it kills linger in no other test's graph."""
    domain = allocate_domain_id()
    yield {'ROS_DOMAIN_ID': str(domain)}
    release_domain_id(domain)


@pytest.fixture
def rig(ros_node: Callable[..., Any], fresh_domain: dict[str, str],
        first_answer: Callable[..., Any]) -> Rig:
    return Rig(ros_node('fault_test', domain_id=int(fresh_domain['ROS_DOMAIN_ID'])),
               first_answer)


@pytest.fixture
def start(launch: Callable[..., Any], fresh_domain: dict[str, str]) -> Callable[..., Any]:
    """``launch`` in the test's own domain."""
    def run(executable: str, *args: str, **kwargs: Any) -> Any:
        return launch(executable, *args, env=fresh_domain, **kwargs)
    return run


def start_forward_tilt(rig: Rig, controller: Any) -> tuple[Any, list[Any]]:
    """Send a forward Tilt goal and wait until it is FORWARD_PHASE_TIME s into the phase."""
    rig.wait_controller(controller)
    rig.spin_until(lambda: rig.commanding() and rig.joint_states and rig.liquid, STARTUP,
                   'a status computed from a plant state, and the plant topics')
    feedback: list[Any] = []
    handle = rig.send_goal(Tilt.Goal(direction=Tilt.Goal.FORWARD), feedback)
    rig.spin_until(lambda: any(s.phase == ControllerStatus.FORWARD
                               and s.phase_time > FORWARD_PHASE_TIME for s in rig.status[-50:]),
                   STARTUP, f'the forward tilt to pass {FORWARD_PHASE_TIME} s')
    return handle, feedback


def liquid_response(rig: Rig, start_ns: int, end_ns: int) -> dict[str, float]:
    """Summarise eta over [start, end] (plant ns): extremes, margin and the decay."""
    stamps = sorted(s for s in rig.liquid if start_ns <= s <= end_ns)
    eta = np.array([rig.liquid[s].eta for s in stamps])
    margin = np.array([rig.liquid[s].eta_margin for s in stamps])
    t = (np.array(stamps) - start_ns) / NS
    # With the tank held, the surface settles at eta = -q_t (horizontal): the oscillation is
    # eta about its mean over the window's last second.
    rest = float(np.mean(eta[t >= t[-1] - 1.0]))
    swing = np.abs(eta - rest)
    first = float(np.max(swing[t <= 1.0]))
    last = float(np.max(swing[t >= t[-1] - 1.0]))
    return {'samples': len(stamps), 'window': float(t[-1]), 'eta_at_brake': float(eta[0]),
            'max_abs_eta': float(np.max(np.abs(eta))), 'min_eta_margin': float(np.min(margin)),
            'rest_eta': rest, 'swing_first_second': first, 'swing_last_second': last,
            'decay_ratio': last / first if first > 0 else math.nan,
            'spilling': any(rig.liquid[s].spilling for s in stamps)}


# --------------------------------------------------------------------------------------------
# the controller dies in the middle of the forward tilt
# --------------------------------------------------------------------------------------------
def test_controller_killed_mid_tilt_brakes_then_restart_holds_without_jump(start, rig):
    plant = start('slosh-plant-sim', name='plant', ros_args=LOCKSTEP)
    controller = start('slosh-controller', name='controller', ros_args=CONTROLLER)
    start_forward_tilt(rig, controller)
    kill(controller, rig)
    # No controller: let braked plant time pass at about 1 kHz.
    assert rig.set('slosh_plant_sim', 'lockstep_timeout', FAST_LOCKSTEP_TIMEOUT).successful

    # The brakes engage: rates exactly 0, within command_timeout of plant time.
    rig.spin_until(lambda: braked(rig.joint_states.latest()), STARTUP, 'the plant to brake')
    first_braked = next(s for s in sorted(rig.joint_states) if braked(rig.joint_states[s]))
    # The last command held: the effort of the last unbraked state. The held-command run is
    # the states showing it; the last command answered the state before the run. A sample the
    # test node missed near an edge widens the bounds of the delay; the plant's rule is
    # steps-exact, so the bounds must contain a value in [timeout, timeout + 2 dt].
    period = round(DT * NS)
    stamps = sorted(rig.joint_states)
    index = stamps.index(first_braked)
    held = list(rig.joint_states[stamps[index - 1]].effort)
    run = index - 1
    while run > 0 and list(rig.joint_states[stamps[run - 1]].effort) == held:
        run -= 1
    assert run > 0, (f'no state of the tilt before the held-command run was received: '
                     f'{len(stamps)} states, first braked {first_braked} at index {index}, '
                     f'first stamps {stamps[:3]}, held {held}')
    brake_bounds = (stamps[index - 1] + period, first_braked)
    answered_bounds = (stamps[run - 1], stamps[run] - period)
    shortest = (brake_bounds[0] - answered_bounds[1]) / NS
    longest = (brake_bounds[1] - answered_bounds[0]) / NS
    assert shortest <= COMMAND_TIMEOUT + 2 * DT and longest >= COMMAND_TIMEOUT, (
        f'the brakes engaged {shortest:.4f}-{longest:.4f} s of plant time after the last '
        f'command (command_timeout {COMMAND_TIMEOUT} s)')
    brake_delay = longest if shortest == longest else math.nan
    rig.spin_until(lambda: rig.plant_diagnostics().get('brake_engaged') == 'True', 10.0,
                   'the plant /diagnostics to report brake_engaged')
    assert rig.plant_diagnostics()['brake_engagements'] == '1'

    # The liquid while braked (the tank is held: only the liquid moves).
    end = first_braked + round(BRAKED_WINDOW * NS)
    rig.spin_until(lambda: rig.joint_states.newest >= end, STARTUP,
                   f'{BRAKED_WINDOW} s of braked plant time')
    window = [s for s in sorted(rig.joint_states) if first_braked <= s <= end]
    pose = np.array(rig.joint_states[first_braked].position)
    assert all(braked(rig.joint_states[s]) for s in window), 'the brakes released by themselves'
    drift = max(np.max(np.abs(np.array(rig.joint_states[s].position) - pose)) for s in window)
    assert drift == 0.0, f'the braked joints moved by {drift:.3g} rad'
    liquid = liquid_response(rig, first_braked, end)
    print(f'\nbrakes engaged {shortest * 1e3:.1f}-{longest * 1e3:.1f} ms of plant time after '
          f'the last command (exact: {brake_delay * 1e3:.1f} ms); '
          f'q_t held at {joint_space.generalized_arm_tank(pose)[2]:.4f} rad')
    print('liquid while braked: ' + ', '.join(
        f'{k}={v:.4f}' if isinstance(v, float) else f'{k}={v}' for k, v in liquid.items()))

    # Restart: the controller picks up the braked state and holds it without a torque jump.
    restarted_at = len(rig.status)
    controller = start('slosh-controller', name='controller', ros_args=CONTROLLER)
    rig.wait_controller(controller)
    rig.spin_until(lambda: rig.commanding(restarted_at), STARTUP,
                   'the restarted controller to command')
    assert rig.set('slosh_plant_sim', 'lockstep_timeout', SLOW_LOCKSTEP_TIMEOUT).successful
    print(f'{rig.node_count("slosh_controller")} /slosh_controller in the graph after the '
          'SIGKILL and restart (a killed participant lingers until its lease expires)')
    # The first released state carries the first new command; the state before it is the
    # last braked one, with the brake's holding torque.
    rig.spin_until(lambda: not braked(rig.joint_states.latest()), 10.0, 'the brakes to release')
    released = next(s for s in sorted(rig.joint_states)
                    if s > end and not braked(rig.joint_states[s]))
    before = max(s for s in rig.joint_states if s < released)
    assert released - before == round(DT * NS), 'missed the last braked state'
    last_braked, first_free = rig.joint_states[before], rig.joint_states[released]
    assert braked(last_braked)
    tau_hold = np.array(last_braked.effort)
    tau_first = np.array(first_free.effort)
    # The hold law at a state at rest is the gravity term G-bar of eq. (3) (pendulum at 0,
    # zero PD error): the controller does not know the liquid. The brake's torque is
    # holding_forces(q, dq) with the actual liquid. Their difference is the liquid's pull on
    # the arm and tank, the one jump the controller cannot avoid.
    theta = np.array(last_braked.position)
    q_bar = joint_space.generalized_arm_tank(theta)
    liquid_now = rig.liquid[before]
    q = np.array([*q_bar, liquid_now.liquid_angle])
    q_dot = np.array([0.0, 0.0, 0.0, liquid_now.liquid_rate])
    brake_model = joint_space.motor_torques(dynamics.holding_forces(q, q_dot, CONFIG.system))
    np.testing.assert_allclose(tau_hold, brake_model, rtol=1e-9, atol=1e-9,
                               err_msg='the plant reports another holding torque than the model')
    gravity = joint_space.motor_torques(dynamics.arm_tank_inverse_dynamics(
        q_bar, np.zeros(3), np.zeros(3), CONFIG.system))
    np.testing.assert_allclose(tau_first, gravity, rtol=1e-9, atol=1e-6,
                               err_msg='the first command is not the hold at the braked pose')
    jump = tau_first - tau_hold
    # Tolerance: the plumbing is exact (1e-6 N m), so the jump is the liquid's coupling that
    # the model predicts at this state, and nothing else. Its size depends on the liquid's
    # swing at the restart: up to ~7 % of u_p for |eta| = eta_c and |dq_p| = 2 rad/s, a
    # fraction of 1 % after the braked window has damped the swing (guarded below).
    np.testing.assert_allclose(jump, gravity - brake_model, atol=1e-6)
    limits = np.array(CONFIG.design.torque_limits)
    u_jump = np.abs(joint_space.generalized_forces(jump))
    print(f'first command {np.round(tau_first, 4).tolist()} N m vs brake holding torque '
          f'{np.round(tau_hold, 4).tolist()} N m: |delta u| = {np.round(u_jump, 4).tolist()} '
          f'N m = {np.round(100 * u_jump / limits, 3).tolist()} % of u_p')
    assert np.all(u_jump <= 0.01 * limits), f'torque jump {u_jump} N m at restart'

    # The pose stays put under the hold (0.5 s of plant time, lockstep again).
    hold_end = released + round(0.5 * NS)
    rig.spin_until(lambda: rig.joint_states.newest >= hold_end, STARTUP, '0.5 s of hold')
    hold = [np.array(rig.joint_states[s].position) for s in sorted(rig.joint_states)
            if released <= s <= hold_end]
    moved = max(np.max(np.abs(p - theta)) for p in hold)
    print(f'pose drift over 0.5 s of hold after the restart: {moved:.2e} rad')
    assert moved < 5e-3, f'the held pose moved by {moved:.3g} rad'
    restarted = [s for s in rig.status[restarted_at:] if not s.state_stale]
    assert restarted[0].rejected_states == 0
    assert restarted[-1].phase == ControllerStatus.IDLE

    # A new goal works: tilt back from where the killed tilt left the tank.
    result = rig.call(rig.send_goal(Tilt.Goal(direction=Tilt.Goal.BACKWARD,
                                              timeout=30.0)).get_result_async(),
                      STARTUP + 30.0, 'the backward tilt result').result
    print(f'backward tilt after the restart: success={result.success} ({result.message}), '
          f'settle {result.settle_time:.3f} s, max |u| '
          f'{np.round(result.max_abs_generalized_force, 2).tolist()} N m')
    assert result.success, result.message
    assert result.torque_limits_held
    assert plant.running() and controller.running()


# --------------------------------------------------------------------------------------------
# the plant dies in the middle of the forward tilt
# --------------------------------------------------------------------------------------------
# s (wall): the controller's state_timeout in this test: the kill is detected after it, and
# no pause between two lockstep steps of a loaded machine comes near it.
STALE_TIMEOUT = 2.0


def test_plant_killed_mid_tilt_controller_stops_then_resumes(start, rig):
    plant = start('slosh-plant-sim', name='plant', ros_args=LOCKSTEP)
    # A goal that cannot end before the kill, however fast lockstep runs: it never settles
    # (a band no real tilt holds) and its timeout is an hour of plant time.
    args = [*CONTROLLER, '-p', f'state_timeout:={STALE_TIMEOUT}',
            '-p', 'settle_tolerance:=1e-9', '-p', 'default_tilt_timeout:=3600.0']
    controller = start('slosh-controller', name='controller', ros_args=args)
    handle, _ = start_forward_tilt(rig, controller)
    result_future = handle.get_result_async()
    kill(plant, rig)
    killed_at = time.monotonic()

    # Stale: the goal is aborted with the reason, the status says so, commands stop.
    result = rig.call(result_future, STARTUP, 'the Tilt result after the plant died')
    assert result.status == 6, result  # GoalStatus.STATUS_ABORTED
    assert not result.result.success and 'stale' in result.result.message, result.result
    stale = rig.spin_until(lambda: next((s for s in rig.status if s.state_stale), None), 10.0,
                           'a status with state_stale')
    detected = time.monotonic() - killed_at
    assert stale.rejected_states == 0
    # No command without joint states: the controller's own cycle count (reliable
    # /diagnostics) stands still over the watch, read from a report made after it.
    cycles = int(rig.controller_diagnostics(time.time_ns())['cycles'])
    rig.spin_for(2 * STALE_TIMEOUT)
    after = rig.controller_diagnostics(time.time_ns())
    assert int(after['cycles']) == cycles, 'the controller commanded without joint states'
    print(f'\nplant killed: stale reported {detected:.2f} s after the kill (state_timeout '
          f'{STALE_TIMEOUT} s), goal aborted: {result.result.message!r}; {cycles} cycles, '
          f'none over {2 * STALE_TIMEOUT:g} s without states')
    assert controller.running(), controller.log_text()

    # Restart: a new plant (its time starts at 0 again); the controller resumes commanding:
    # the new plant accepts 100 commands (its own count, on reliable /diagnostics), each
    # answering one of its states.
    seen = len(rig.status)
    rig.diagnostics.pop('slosh_plant_sim', None)
    plant = start('slosh-plant-sim', name='plant', ros_args=LOCKSTEP)
    rig.spin_until(lambda: rig.commanding(seen), STARTUP,
                   'the controller to command the restarted plant')
    rig.spin_until(lambda: int(rig.plant_diagnostics().get('accepted_commands', 0)) >= 100,
                   STARTUP, 'the restarted plant to accept 100 commands')
    assert int(rig.controller_diagnostics(time.time_ns())['cycles']) >= cycles + 100
    assert plant.running() and controller.running(), controller.log_text()


# --------------------------------------------------------------------------------------------
# the tuner dies in the middle of a TunePID request
# --------------------------------------------------------------------------------------------
CLI_TIMEOUT = 8.0  # s: slosh-tune --timeout
WARM_UP_EVALUATIONS = 100


def test_tuner_killed_mid_request_client_fails_clearly_and_gains_unchanged(start, rig):
    controller = start('slosh-controller', name='controller', ros_args=AUTOSTART)
    tuner = start('slosh-tuner', name='tuner')
    rig.wait_controller(controller)
    names = list(PAPER_GAINS)
    before = rig.get('slosh_controller', names)
    assert before == list(PAPER_GAINS.values())
    rig.spin_until(rig.tune.service_is_ready, STARTUP, '/slosh_tuner/tune_pid')
    # The tuner answers (a refused request is idempotent, so it may be sent again), then a
    # quick request (sent once) warms its tuning process.
    refused = rig.first_answer(rig.executor, lambda: rig.tune.call_async(
        TunePID.Request(time_budget=-1.0)), 'a refused request')
    assert refused.message.startswith('refused'), refused.message
    warm = rig.call(rig.tune.call_async(TunePID.Request(
        seed=1, max_evaluations=WARM_UP_EVALUATIONS, skip_nonlinear_verification=True)),
        STARTUP, 'a quick tuning')
    assert warm.success, warm.message
    # A request that cannot end before the kill (an hour's budget, no evaluation bound),
    # applied to the controller when it ends, which it never does.
    cli = start('slosh-tune', '--seed', '3', '--apply', '/slosh_controller', '--budget',
                '3600', '--max-evaluations', str(2 ** 32 - 1), '--timeout', str(CLI_TIMEOUT),
                name='slosh-tune')
    rig.spin_until(lambda: any(entry.evaluations > WARM_UP_EVALUATIONS
                               for entry in rig.progress) or not cli.running(), STARTUP,
                   'progress of the running request (beyond the quick one\'s)')
    assert cli.running(), f'slosh-tune exited before the kill:\n{cli.log_text()}'
    kill(tuner, rig)
    killed_at = time.monotonic()

    code = None
    deadline = killed_at + CLI_TIMEOUT + 30.0
    while code is None and time.monotonic() < deadline:
        rig.executor.spin_once(timeout_sec=0.05)
        code = cli.returncode
    waited = time.monotonic() - killed_at
    output = cli.log_text()
    print(f'\nslosh-tune after the tuner was killed: exit code {code} after {waited:.1f} s: '
          f'{output.strip().splitlines()[-1] if output.strip() else "(no output)"!r}')
    assert code == 2, f'slosh-tune exit code {code}:\n{output}'
    assert f'no answer within {CLI_TIMEOUT:g} s' in output, output
    assert 'Traceback' not in output, output
    after = rig.get('slosh_controller', names)
    assert after == before, f'the controller gains changed: {before} -> {after}'
    assert controller.running(), controller.log_text()


# --------------------------------------------------------------------------------------------
# each node restarted twice in a row
# --------------------------------------------------------------------------------------------
# The controller reads and writes private topics here, so the plant stays at its first state
# (a lockstep plant republishes it until a command comes) and the two are checked apart.
PRIVATE_STATES = '/restart_test/joint_states'
ISOLATED_CONTROLLER = [*AUTOSTART, '-r', f'/joint_states:={PRIVATE_STATES}',
                       '-r', '/effort_controller/commands:=/restart_test/commands']
LEASE_WAIT = 25.0  # s: Fast DDS's default participant lease (20 s), with margin
PLANT_COUNTERS = ('steps', 'accepted_commands', 'rejected_commands', 'brake_engagements',
                  'resets', 'spill_episodes')


def test_each_node_restarted_twice_starts_clean(start, rig):
    q0, q_dot0 = initial_state('section_iv')
    preset = joint_space.joint_positions(q0)
    preset_rates = joint_space.joint_positions(q_dot0)
    private = rig.node.create_publisher(JointState, PRIVATE_STATES, 10)
    ghosts: dict[str, int] = {}  # node name -> stale graph entries seen after a graceful stop
    for instance in range(3):
        rig.joint_states.clear()
        rig.diagnostics.clear()
        began = time.monotonic()
        # Messages of the previous instance may still be queued: the nodes stamp status and
        # diagnostics with their clock (system time), so those of this instance are newer.
        launched_ns = time.time_ns()

        def new_status() -> ControllerStatus | None:
            return next((s for s in reversed(rig.status) if stamp_ns(s) >= launched_ns), None)

        def new_diagnostics() -> dict[str, str]:
            values = rig.plant_diagnostics()
            return values if int(values.get('_stamp_ns', 0)) >= launched_ns else {}
        plant = start('slosh-plant-sim', name='plant', ros_args=LOCKSTEP)
        controller = start('slosh-controller', name='controller', ros_args=ISOLATED_CONTROLLER)
        tuner = start('slosh-tuner', name='tuner')

        # Discovery: every interface is back.
        rig.spin_until(lambda: 0 in rig.joint_states and new_status() and new_diagnostics()
                       and rig.tilt.server_is_ready() and rig.tune.service_is_ready(),
                       STARTUP, f'instance {instance}: the three nodes to come up')
        up = time.monotonic() - began
        names = ('slosh_plant_sim', 'slosh_controller', 'slosh_tuner')
        counts = rig.spin_until(
            lambda: (lambda c: c if all(c) else None)([rig.node_count(n) for n in names]),
            10.0, f'instance {instance}: the three node names in the graph')
        expected = [1 + ghosts.get(n, 0) for n in names]
        assert counts == expected, (f'instance {instance}: node counts '
                                    f'{dict(zip(names, counts))}, expected {expected}')
        # By node name the graph may answer for a lingering entry of the last instance: ask
        # for the service itself, as a client would.
        rig.spin_until(rig.reset.service_is_ready, STARTUP,
                       f'instance {instance}: the plant\'s ~/reset service')

        # The plant starts at its preset, at t = 0, with every counter at 0.
        first = rig.joint_states[0]
        np.testing.assert_allclose(first.position, preset, atol=1e-12)
        np.testing.assert_allclose(first.velocity, preset_rates, atol=1e-12)
        counters = {k: new_diagnostics()[k] for k in PLANT_COUNTERS}
        assert set(counters.values()) == {'0'}, f'instance {instance}: plant {counters}'
        # The controller's counters start at 0 too, and it has no state (stale).
        status = new_status()
        assert status.state_stale and status.rejected_states == 0, status
        # The tuner starts with the paper's gains.
        tuner_gains = rig.get('slosh_tuner', list(PAPER_GAINS))
        assert tuner_gains == list(PAPER_GAINS.values()), tuner_gains

        # Leave state behind: a rejected and an accepted command, a skipped joint state, a
        # tuning result.
        rig.command_pub.publish(Float64MultiArray(data=[1.0, 2.0]))
        rig.command_pub.publish(Float64MultiArray(data=[0.0, 0.0, 0.0]))
        rig.spin_until(lambda: rig.plant_diagnostics().get('accepted_commands') == '1'
                       and rig.plant_diagnostics().get('rejected_commands') == '1', 10.0,
                       'the plant to count both commands')
        private.publish(JointState(name=['arm_joint_1'], position=[0.0], velocity=[0.0]))
        rig.spin_until(lambda: rig.status[-1].rejected_states == 1, 10.0,
                       'the controller to count the skipped state')
        response = rig.call(rig.tune.call_async(TunePID.Request(
            seed=1, max_evaluations=300, skip_nonlinear_verification=True)), 60.0,
            'a quick tuning')
        assert response.success, response.message
        assert rig.get('slosh_tuner', list(PAPER_GAINS)) != tuner_gains
        print(f'\ninstance {instance}: up and discovered in {up:.1f} s')

        # Graceful stop (SIGINT to the group): every node leaves the graph at once.
        for process in (tuner, controller, plant):
            assert process.running(), process.log_text()
            process.stop()
            assert process.returncode == 0, f'{process}:\n{process.log_text()}'
        stopped = time.monotonic()
        left: dict[str, float] = {}

        def all_left() -> bool:
            for n in names:
                if n not in left and rig.node_count(n) <= ghosts.get(n, 0):
                    left[n] = time.monotonic() - stopped
            return len(left) == len(names)

        # A graceful stop announces the departure at once; should that be lost, the lease
        # (20 s) should remove the node. A graph entry that outlives both is a ghost: the
        # process exited with 0 and nothing of it runs, yet the test node's graph lists it
        # (seen intermittently for one of the nodes here, never in a standalone loop). It is
        # reported, and the next instances are counted on top of it.
        rig.spin_until(lambda: all_left() or time.monotonic() - stopped > LEASE_WAIT,
                       LEASE_WAIT + 5.0, 'the graph')
        for n in names:
            if n not in left:
                ghosts[n] = rig.node_count(n)
                print(f'instance {instance}: WARNING: /{n} still in the graph {LEASE_WAIT:g} s '
                      f'after a graceful stop (exit code 0): {ghosts[n]} stale entries')
        print(f'instance {instance}: left the graph after ' + ', '.join(
            f'{n} {t:.2f} s' for n, t in left.items()))
    if ghosts:
        print(f'stale graph entries after graceful stops (not a node failure): {ghosts}')
