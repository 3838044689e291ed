"""/slosh_tuner in real processes: TunePID between processes, refusals, apply_to, the CLI.

One tuner process serves the module (its requests leave nothing behind but its gains, which
each test reads before it acts); the test of a request that runs while another comes starts
its own, since it ends that one by stopping the node. ``apply_to`` runs against the real
``slosh-controller``: the default one accepts the tuned gains, one whose inverse-dynamics PD
(k1, k2) differs from the design's rejects them (its on-set rule finds them unstable).

A service answer sent before the server has matched a new client's reader is dropped
(rmw_fastrtps waits 100 ms for the match, then warns "client will not receive response"), so
the clients here are made once, and a client is ready when an idempotent request (a refused
TunePID, a get_parameters) has been answered, not merely when its server is discovered.
"""

from __future__ import annotations

import math
import shutil
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter_client import AsyncParameterClient

from slosh_common.processes import ProcessGroup, allocate_domain_id, release_domain_id
from slosh_controller.parameters import unstable_reason
from slosh_msgs.msg import TuneProgress
from slosh_msgs.srv import TunePID
from slosh_tuner.apply_to import DISCOVERY_TIMEOUT

pytestmark = pytest.mark.ros
CALL_TIMEOUT = 180.0  # s (wall): a default request with the nonlinear verification, loaded
STARTUP = 60.0  # s (wall): start-up to discovery on a loaded 2-core machine
ANSWER_WAIT = 2.0  # s (wall): one try of an idempotent readiness request
GAINS = ['gains.p', 'gains.i', 'gains.d']
# A quick request: the linear search only.
QUICK = {'seed': 1, 'max_evaluations': 600, 'skip_nonlinear_verification': True}
# A PD of eq. (3) much slower than the design's (k1 = 11, k2 = 30): the paper's gains stay
# stable with it, the gains tuned for the design's PD do not.
MISMATCHED_PD = {'k1': 0.1, 'k2': 0.1}
REFUSAL = {'time_budget': -1.0}  # refused at once, changes nothing


def wait_answer(future: Any, timeout: float) -> bool:
    """Wait up to ``timeout`` s for ``future`` (done by the caller's spin thread)."""
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    return done.wait(timeout)


class Caller:
    """A client node of the test process, spun by a background thread."""

    tuner: Any = None
    """The tuner process it calls (set by the fixture that starts it)."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.client = node.create_client(TunePID, '/slosh_tuner/tune_pid')
        self.progress: list[TuneProgress] = []
        node.create_subscription(TuneProgress, '/slosh_tuner/progress', self.progress.append,
                                 100)
        self._parameter_clients: dict[str, AsyncParameterClient] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def call_async(self, **fields: Any) -> Any:
        request = TunePID.Request()
        for name, value in fields.items():
            setattr(request, name, value)
        return self.client.call_async(request)

    def call(self, timeout: float = CALL_TIMEOUT, **fields: Any) -> TunePID.Response:
        future = self.call_async(**fields)
        assert wait_answer(future, timeout), f'no TunePID answer within {timeout} s'
        return future.result()

    def until_answered(self, send: Callable[[], Any], what: str) -> Any:
        """Send the idempotent request ``send()`` until one is answered; return the answer.

        Every request sent stays awaited: an answer may come after the next try went out.
        """
        deadline = time.monotonic() + STARTUP
        answered = threading.Event()
        sent: list[Any] = []
        while True:
            sent.append(send())
            sent[-1].add_done_callback(lambda _: answered.set())
            if answered.wait(ANSWER_WAIT):
                return next(future for future in sent if future.done()).result()
            assert time.monotonic() < deadline, f'no answer to {what} within {STARTUP} s'

    def wait_ready(self) -> None:
        """Wait until /slosh_tuner/tune_pid has answered a (refused) request."""
        assert self.client.wait_for_service(timeout_sec=STARTUP), '/slosh_tuner/tune_pid'
        answer = self.until_answered(lambda: self.call_async(**REFUSAL), 'a refused request')
        assert answer.message.startswith('refused'), answer.message

    def parameters(self, node_name: str) -> AsyncParameterClient:
        """Return the parameter client of ``node_name`` (made once, answered once)."""
        if node_name not in self._parameter_clients:
            client = AsyncParameterClient(self.node, node_name)
            assert client.wait_for_services(timeout_sec=STARTUP), f'{node_name} parameters'
            self.until_answered(lambda: client.get_parameters(GAINS),
                                f'get_parameters of {node_name}')
            self._parameter_clients[node_name] = client
        return self._parameter_clients[node_name]

    def get_parameters(self, node_name: str, names: list[str]) -> list[float]:
        future = self.parameters(node_name).get_parameters(names)
        assert wait_answer(future, 10.0), f'no get_parameters answer from {node_name}'
        return [value.double_value for value in future.result().values]


@pytest.fixture(scope='module')
def processes(ros_env: dict[str, str],
              tmp_path_factory: pytest.TempPathFactory) -> Iterator[ProcessGroup]:
    """The module's processes, stopped (and checked gone) after its last test."""
    group = ProcessGroup(env=ros_env, log_dir=tmp_path_factory.mktemp('tuner_logs'))
    yield group
    group.stop_all()
    assert not group.alive(), f'processes still alive after stop: {group.alive()}'


def start(processes: ProcessGroup, executable: str, *args: str, **kwargs: Any) -> Any:
    program = shutil.which(executable)
    assert program, f'{executable} is not on PATH (did `make setup` run?)'
    return processes.start([program, *args], **kwargs)


@pytest.fixture(scope='module')
def caller_node(ros_domain: int) -> Iterator[Any]:
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = rclpy.create_node('tuner_test_client', context=context)
    yield node
    node.destroy_node()
    context.try_shutdown()


@pytest.fixture(scope='module')
def caller(processes: ProcessGroup, caller_node: Any) -> Iterator[Caller]:
    """A Caller of the module's tuner (ready: it answered a request)."""
    harness = Caller(caller_node)
    harness.tuner = start(processes, 'slosh-tuner')
    harness.wait_ready()
    yield harness
    harness.close()
    assert harness.tuner.running(), 'slosh-tuner died:\n' + harness.tuner.log_text()


def wait_node(caller: Caller, name: str, process: Any) -> None:
    deadline = time.monotonic() + STARTUP
    while not any(n == name for n, _ in caller.node.get_node_names_and_namespaces()):
        assert process.running(), process.log_text()
        assert time.monotonic() < deadline, f'/{name} not discovered within {STARTUP} s'
        time.sleep(0.05)


def test_seeded_call_with_apply_to_reaches_the_real_controller(caller, processes,
                                                               default_tune):
    controller = start(processes, 'slosh-controller', name='controller')
    # The test node has seen the controller; the tuner may not have yet (the race of a
    # fresh graph): it waits up to DISCOVERY_TIMEOUT s for the node it is asked to act on.
    wait_node(caller, 'slosh_controller', controller)
    response = caller.call(seed=1, apply_to='/slosh_controller')
    assert response.success, response.message + '\n' + caller.tuner.log_text()
    # Same request, same answer: the in-process default call of conftest.py.
    assert (response.f1, response.f2, response.f3) == pytest.approx(default_tune.f, abs=0.0)
    assert (response.p, response.i, response.d) == (response.f1, response.f3, response.f2)
    assert response.applied, response.apply_message
    assert caller.get_parameters('/slosh_controller', GAINS) == [
        response.p, response.i, response.d]
    assert caller.get_parameters('/slosh_tuner', GAINS) == [response.p, response.i, response.d]
    assert response.nonlinear_forward.feasible and response.paper_nonlinear_forward.feasible
    assert math.isnan(response.nonlinear_forward.max_abs_imag)
    assert response.nonlinear_forward.violations == ''
    assert caller.progress, 'no TuneProgress message during the call'
    assert controller.running(), controller.log_text()


def test_apply_to_a_controller_that_rejects_the_gains(caller, processes):
    controller = start(processes, 'slosh-controller', '--ros-args', '-r',
                       '__node:=mismatched_controller',
                       *[arg for k, v in MISMATCHED_PD.items() for arg in ('-p', f'{k}:={v}')],
                       name='mismatched_controller')
    wait_node(caller, 'mismatched_controller', controller)
    before = caller.get_parameters('/mismatched_controller', GAINS)
    response = caller.call(apply_to='/mismatched_controller', **QUICK)
    assert response.success, response.message
    # The premise: the tuned gains are unstable with this controller's PD.
    assert unstable_reason(response.p, response.i, response.d, **MISMATCHED_PD)
    assert not response.applied, response.apply_message
    assert response.apply_message.startswith('/mismatched_controller rejected the gains')
    assert 'unstable' in response.apply_message, response.apply_message
    assert caller.get_parameters('/mismatched_controller', GAINS) == before
    # The tuner keeps the result as its own gains (its answer says they were not applied).
    assert caller.get_parameters('/slosh_tuner', GAINS) == [response.p, response.i,
                                                            response.d]
    assert controller.running(), controller.log_text()


BAD_REQUESTS = [
    ({'time_budget': -1.0}, 'time_budget'),
    ({'time_budget': math.nan}, 'time_budget'),
    ({'lower_bounds': [0.0, 0.0, 0.0], 'upper_bounds': [1.0, 0.0, 1.0]}, 'lower_bounds'),
    ({'lower_bounds': [0.0, 0.0], 'upper_bounds': [1.0, 1.0]}, '3 element'),
    ({'torque_limits': [1.0, math.inf, 1.0]}, 'torque_limits'),
    ({'max_imag': [math.nan]}, 'max_imag'),
    ({'apply_to': '/no_such_node'}, 'does not exist'),
    ({'volume': [1.0]}, 'volume must lie in'),
    ({'volume': [2e-3], 'liquid_level': [0.1]}, 'not both'),
]
"""Over the wire, one per kind of check; every rule is unit-tested in test_messages.py."""


def test_bad_requests_are_refused_and_change_nothing(caller):
    before = caller.get_parameters('/slosh_tuner', GAINS)
    for fields, match in BAD_REQUESTS:
        # apply_to: the node may take DISCOVERY_TIMEOUT s to be discovered, then a refusal.
        response = caller.call(timeout=DISCOVERY_TIMEOUT + 10.0, **fields)
        assert not response.success, fields
        assert response.message.startswith('refused') and match in response.message, (
            fields, response.message)
        assert response.evaluations == 0 and math.isnan(response.p), fields
        assert caller.get_parameters('/slosh_tuner', GAINS) == before, fields


def test_client_prints_the_table(caller, processes, tmp_path):
    plot = tmp_path / 'tuning.png'
    process = start(processes, 'slosh-tune', '--seed', '1', '--max-evaluations', '400',
                    '--skip-nonlinear', '--timeout', '120', '--plot', str(plot),
                    name='slosh-tune')
    assert process.wait(150.0) is not None, 'slosh-tune did not exit'
    text = process.log_text()
    assert process.returncode == 0, text
    for expected in ('p = f1', 'i = f3', 'd = f2', 'settling time', 'eta margin', 'paper',
                     'evaluations 400'):
        assert expected in text, text
    # --plot: the search's PNG, at the size slosh_tuner.search_plot promises.
    from PIL import Image

    from slosh_tuner.search_plot import PLOT_DPI, PLOT_SIZE
    assert f'plot: {plot}' in text
    with Image.open(plot) as image:
        assert image.format == 'PNG'
        assert image.size == (round(PLOT_SIZE[0] * PLOT_DPI), round(PLOT_SIZE[1] * PLOT_DPI))


def test_a_request_while_one_runs_is_refused_and_parameters_are_served(ros_env, tmp_path,
                                                                       ros_node):
    """The first request cannot end first: its budget is an hour; stopping the node ends it.

    In a domain of its own: the module's tuner serves the session's domain meanwhile.
    """
    domain = allocate_domain_id()
    group = ProcessGroup(env={**ros_env, 'ROS_DOMAIN_ID': str(domain)}, log_dir=tmp_path)
    harness = Caller(ros_node('tuner_concurrency_client', domain_id=domain))
    try:
        tuner = start(group, 'slosh-tuner')
        harness.wait_ready()
        first = harness.call_async(seed=2, max_evaluations=2 ** 32 - 1, time_budget=3600.0)
        deadline = time.monotonic() + STARTUP
        while not harness.progress:
            assert time.monotonic() < deadline, 'no progress of the first request'
            assert tuner.running(), tuner.log_text()
            time.sleep(0.05)
        second = harness.call(timeout=10.0, seed=3)
        assert not second.success and 'already running' in second.message, second.message
        # The node keeps serving its parameters while it tunes.
        assert len(harness.get_parameters('/slosh_tuner', ['gains.p'])) == 1
        assert not first.done(), 'the hour-long request ended'
        # Ctrl-C: the node and its tuning process exit, nothing is left behind.
        assert tuner.stop(timeout=10.0) == 0, tuner.log_text()
        assert not tuner.group_alive(), 'a process of slosh-tuner outlived it'
    finally:
        harness.close()
        group.stop_all()
        release_domain_id(domain)
