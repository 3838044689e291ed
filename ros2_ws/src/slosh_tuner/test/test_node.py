"""/slosh_tuner in real processes: a TunePID call between two processes, refusals, apply_to.

The apply_to tests use a stand-in parameter node (``standin_controller.py``) named
``/slosh_controller``; ``test_apply_to_the_real_controller`` runs against ``slosh-controller``
once that console script exists.
"""

from __future__ import annotations

import math
import shutil
import threading
from pathlib import Path

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter_client import AsyncParameterClient

from slosh_msgs.msg import TuneProgress
from slosh_msgs.srv import TunePID

pytestmark = pytest.mark.ros
STANDIN = Path(__file__).with_name('standin_controller.py')
CALL_TIMEOUT = 180.0


class Caller:
    """A client node of the test process, spun by a background thread."""

    def __init__(self, node) -> None:
        self.node = node
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.client = node.create_client(TunePID, '/slosh_tuner/tune_pid')
        self.progress: list[TuneProgress] = []
        node.create_subscription(TuneProgress, '/slosh_tuner/progress', self.progress.append,
                                 10)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def call_async(self, **fields):
        request = TunePID.Request()
        for name, value in fields.items():
            setattr(request, name, value)
        return self.client.call_async(request)

    def call(self, timeout: float = CALL_TIMEOUT, **fields) -> TunePID.Response:
        future = self.call_async(**fields)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        assert done.wait(timeout), f'no TunePID answer within {timeout} s'
        return future.result()

    def get_parameters(self, node_name: str, names: list[str]) -> list[float]:
        client = AsyncParameterClient(self.node, node_name)
        assert client.wait_for_services(timeout_sec=10.0), f'{node_name} parameter services'
        future = client.get_parameters(names)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        assert done.wait(10.0), f'no get_parameters answer from {node_name}'
        return [value.double_value for value in future.result().values]


@pytest.fixture
def caller(ros_node, launch, wait_for):
    tuner = launch('slosh-tuner')
    harness = Caller(ros_node('tuner_test_client'))
    wait_for(lambda: harness.client.service_is_ready(), 30.0, '/slosh_tuner/tune_pid')
    harness.tuner = tuner
    yield harness
    harness.close()
    assert tuner.running(), 'slosh-tuner died during the test:\n' + tuner.log_text()


def test_seeded_call_with_apply_to_reaches_the_controller(caller, launch, wait_for,
                                                          default_tune):
    launch('python', str(STANDIN), 'slosh_controller', name='standin_controller')
    wait_for(lambda: any(name == 'slosh_controller' for name, _ in
                         caller.node.get_node_names_and_namespaces()), 20.0,
             'the stand-in /slosh_controller')
    response = caller.call(seed=1, apply_to='/slosh_controller')
    assert response.success, response.message + '\n' + caller.tuner.log_text()
    # Same request, same answer: the in-process default call of conftest.py.
    assert (response.f1, response.f2, response.f3) == pytest.approx(default_tune.f, abs=0.0)
    assert (response.p, response.i, response.d) == (response.f1, response.f3, response.f2)
    assert response.applied, response.apply_message
    assert caller.get_parameters('/slosh_controller', ['gains.p', 'gains.i', 'gains.d']) == [
        response.p, response.i, response.d]
    assert caller.get_parameters('/slosh_tuner', ['gains.p', 'gains.i', 'gains.d']) == [
        response.p, response.i, response.d]
    assert response.nonlinear_forward.feasible and response.paper_nonlinear_forward.feasible
    assert math.isnan(response.nonlinear_forward.max_abs_imag)
    assert response.nonlinear_forward.violations == ''
    assert caller.progress, 'no TuneProgress message during the call'


@pytest.mark.skipif(shutil.which('slosh-controller') is None,
                    reason='slosh-controller is not installed yet')
def test_apply_to_the_real_controller(caller, launch, wait_for):
    launch('slosh-controller')
    wait_for(lambda: any(name == 'slosh_controller' for name, _ in
                         caller.node.get_node_names_and_namespaces()), 20.0,
             '/slosh_controller')
    response = caller.call(seed=1, max_evaluations=600, skip_nonlinear_verification=True,
                           apply_to='/slosh_controller')
    assert response.success, response.message
    assert response.applied, response.apply_message
    assert caller.get_parameters('/slosh_controller', ['gains.p', 'gains.i', 'gains.d']) == [
        response.p, response.i, response.d]


@pytest.mark.parametrize('fields, match', [
    ({'time_budget': -1.0}, 'time_budget'),
    ({'time_budget': math.nan}, 'time_budget'),
    ({'lower_bounds': [0.0, 0.0, 0.0], 'upper_bounds': [1.0, 0.0, 1.0]}, 'lower_bounds'),
    ({'lower_bounds': [0.0, 0.0], 'upper_bounds': [1.0, 1.0]}, '3 element'),
    ({'torque_limits': [1.0, math.inf, 1.0]}, 'torque_limits'),
    ({'operating_point': [0.1, 0.2]}, 'operating_point'),
    ({'max_imag': [math.nan]}, 'max_imag'),
    ({'linear_model': 'rigid'}, 'linear_model'),
    ({'apply_to': '/no_such_node'}, 'does not exist'),
])
def test_bad_requests_are_refused_at_once(caller, fields, match):
    before = caller.get_parameters('/slosh_tuner', ['gains.p', 'gains.i', 'gains.d'])
    response = caller.call(timeout=10.0, **fields)
    assert not response.success
    assert response.message.startswith('refused') and match in response.message
    assert response.evaluations == 0 and math.isnan(response.p)
    assert caller.get_parameters('/slosh_tuner', ['gains.p', 'gains.i', 'gains.d']) == before


def test_a_concurrent_request_is_refused(caller, wait_for):
    first = caller.call_async(seed=2, max_evaluations=1500, skip_nonlinear_verification=True)
    wait_for(lambda: caller.progress, 30.0, 'progress of the first call')
    second = caller.call(timeout=10.0, seed=3)
    assert not second.success and 'already running' in second.message
    # The node keeps serving its parameters while it tunes.
    assert len(caller.get_parameters('/slosh_tuner', ['gains.p'])) == 1
    wait_for(first.done, CALL_TIMEOUT, 'the first call to finish')
    assert first.result().success, first.result().message


def test_client_prints_the_table(caller, launch, wait_for, tmp_path):
    plot = tmp_path / 'tuning.png'
    process = launch('slosh-tune', '--seed', '1', '--max-evaluations', '400',
                     '--skip-nonlinear', '--timeout', '60', '--plot', str(plot))
    wait_for(lambda: not process.running(), 90.0, 'slosh-tune to exit')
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
