"""model_file, liquid_level and model_id on /slosh_controller and /slosh_plant_sim (#10).

Real processes over DDS on loopback: a lockstep plant and the controller, both on the shipped
second system. The controller takes a new fill level between goals, refuses one during a
goal, and tilts forward to -eta_c of the level in force; the plant takes it at its next reset.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from slosh_common.lifecycle import activate_node
from slosh_common.ros_session import Watchdog
from slosh_model.description import load_description
from slosh_model.liquid import at_liquid_level
from slosh_msgs.action import Tilt
from slosh_msgs.msg import LiquidState
from slosh_msgs.srv import ResetPlant
from slosh_testing.spin import spin_until

pytestmark = pytest.mark.ros

SYSTEM = 'compact_arm'
NEW_LEVEL = 0.10  # m, below the file's 0.11: eta_c = atan(2 * 0.04 / 0.12) = 0.588 rad
FAST = ['-p', 'settle_tolerance:=0.05', '-p', 'settle_dwell:=0.1', '-p', 'state_timeout:=1.0',
        '-p', 'status_decimation:=50']


class Client:
    """Parameters of both nodes, the plant's reset, the Tilt action and the liquid state."""

    def __init__(self, node: Any) -> None:
        from rclpy.action import ActionClient
        self.node = node
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.parameters = {name: AsyncParameterClient(node, name)
                           for name in ('/slosh_controller', '/slosh_plant_sim')}
        self.tilt = ActionClient(node, Tilt, '/slosh_controller/tilt')
        self.reset = node.create_client(ResetPlant, '/slosh_plant_sim/reset')
        self.liquid: list[LiquidState] = []
        node.create_subscription(LiquidState, '/slosh_plant_sim/liquid_state',
                                 self.liquid.append, 10)

    def wait(self, future: Any, what: str, timeout: float = 30.0) -> Any:
        spin_until(self.executor, future.done, timeout, what)
        return future.result()

    def get(self, node: str, name: str) -> Any:
        response = self.wait(self.parameters[node].get_parameters([name]), f'{node} {name}')
        return parameter_value_to_python(response.values[0])

    def set_level(self, node: str, level: float) -> Any:
        response = self.wait(self.parameters[node].set_parameters(
            [Parameter('liquid_level', value=level)]), f'{node} liquid_level')
        return response.results[0]


def test_level_between_goals_refused_during_one_and_forward_target(launch, ros_node):
    """Both nodes run compact_arm's model_id; liquid_level follows the contract's timing."""
    description = load_description(SYSTEM)
    plant = launch('slosh-plant-sim', name='plant',
                   ros_args=['-p', 'clock_mode:=lockstep', '-p', f'model_file:={SYSTEM}'])
    controller = launch('slosh-controller', name='controller',
                        ros_args=['-p', f'model_file:={SYSTEM}', *FAST])
    client = Client(ros_node('model_test'))
    activate_node(client.node, 'slosh_controller', 60.0,
                  spin_once=lambda: client.executor.spin_once(timeout_sec=0.01),
                  check=Watchdog({'slosh_controller': controller}).check)
    spin_until(client.executor, lambda: not controller.running() or (
        client.tilt.server_is_ready() and client.reset.service_is_ready()
        and all(p.services_are_ready() for p in client.parameters.values())
        and client.liquid), 60.0, 'the plant and the controller')
    assert controller.running(), controller.log_text()
    for node in client.parameters:
        assert client.get(node, 'model_id') == description.model_id, node
        assert client.get(node, 'liquid_level') == 0.11
    # The controller logs the resolved values it runs with.
    log = controller.log_text()
    assert f"model '{SYSTEM}' (model_id {description.model_id})" in log
    assert 'eta_c=0.4636 rad' in log and 'l1=0.9 l2=0.8' in log

    # The plant takes a new level at its next reset, not before.
    eta_c = at_liquid_level(description.config, NEW_LEVEL).design.critical_angle
    assert eta_c == pytest.approx(math.atan(2 * 0.04 / 0.12), rel=1e-12)
    assert client.set_level('/slosh_plant_sim', NEW_LEVEL).successful
    before = len(client.liquid)
    spin_until(client.executor, lambda: len(client.liquid) > before + 5, 20.0, 'liquid states')
    latest = client.liquid[-1]
    assert latest.eta_margin + abs(latest.eta) == pytest.approx(0.4636476, abs=1e-6)
    assert client.wait(client.reset.call_async(ResetPlant.Request()), 'the reset').success
    # States published before the reset may still be queued here (a free-running lockstep
    # outruns this node): the first state at the new level must come, and none after it is
    # at the old one.
    count = len(client.liquid)

    def critical_angle(state: LiquidState) -> float:
        return state.eta_margin + abs(state.eta)

    spin_until(client.executor, lambda: any(
        critical_angle(m) == pytest.approx(eta_c, abs=1e-6) for m in client.liquid[count:]),
        20.0, 'a liquid state at the new level')
    first = next(k for k in range(count, len(client.liquid))
                 if critical_angle(client.liquid[k]) == pytest.approx(eta_c, abs=1e-6))
    spin_until(client.executor, lambda: len(client.liquid) > first + 5, 20.0, 'new states')
    assert all(critical_angle(m) == pytest.approx(eta_c, abs=1e-6)
               for m in client.liquid[first:]), 'a state at the old level after the new one'

    # The controller: accepted between goals, refused during one.
    assert client.set_level('/slosh_controller', NEW_LEVEL).successful
    assert client.get('/slosh_controller', 'liquid_level') == NEW_LEVEL
    feedback: list[Any] = []
    handle = client.wait(client.tilt.send_goal_async(
        Tilt.Goal(direction=Tilt.Goal.FORWARD), feedback_callback=feedback.append),
        'the goal response')
    assert handle.accepted
    result_future = handle.get_result_async()
    spin_until(client.executor, lambda: feedback, 30.0, 'feedback of the forward tilt')
    refused = client.set_level('/slosh_controller', 0.105)
    assert not refused.successful and 'a Tilt goal is running' in refused.reason
    result = client.wait(result_future, 'the forward tilt', timeout=180.0).result
    assert result.success, result.message
    # The default target is -eta_c of the level in force (0.588 rad, not the file's 0.4636).
    assert result.max_abs_tank_angle == pytest.approx(eta_c, abs=0.06)
    assert result.max_abs_tank_angle > 0.4636 + 0.05
    assert client.get('/slosh_controller', 'liquid_level') == NEW_LEVEL
    assert client.set_level('/slosh_controller', 0.11).successful  # between goals again
    assert controller.running() and plant.running()


BAD_CONTROLLER_ARGS = {
    'bad_file': ['-p', 'model_file:=/nonexistent/system.yaml'],
    'bad_level': ['-p', f'model_file:={SYSTEM}', '-p', 'liquid_level:=0.2'],
    'bad_model_id': ['-p', 'model_id:=0123456789ab'],
}
NODES_READING_THE_DESCRIPTION = ('slosh-plant-sim', 'slosh-tuner')


@pytest.fixture(scope='module')
def bad_starts(module_launch: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Every node started on a bad description at once, for the first test that needs one.

    Each refuses at start-up and exits, so none depends on another, and waiting for each in
    turn would only add their start-up times.
    """
    broken = tmp_path_factory.mktemp('description') / 'broken.yaml'
    text = load_description(SYSTEM).source
    broken.write_text(open(text, encoding='utf-8').read().replace('h_s: 0.11', 'h_s: 0.15'),
                      encoding='utf-8')
    processes = {case: module_launch('slosh-controller', name=f'controller_{case}',
                                     ros_args=args)
                 for case, args in BAD_CONTROLLER_ARGS.items()}
    for executable in NODES_READING_THE_DESCRIPTION:
        processes[executable] = module_launch(executable, name=executable,
                                              ros_args=['-p', f'model_file:={broken}'])
    return processes


@pytest.mark.parametrize(('case', 'words'), [
    ('bad_file', ['model_file', 'cannot read the file']),
    ('bad_level', ['liquid_level: must lie in (0, h_t = 0.14)']),
    ('bad_model_id', ['model_id:', 'not the given']),
])
def test_bad_description_stops_the_controller_with_the_reason(bad_starts, case, words):
    """A bad file, level or model_id: exit code 2 and the key, no traceback."""
    controller = bad_starts[case]
    assert controller.wait(60.0) == 2, controller.log_text()
    log = controller.log_text()
    assert 'Traceback' not in log
    for word in words:
        assert word in log, log


@pytest.mark.parametrize('executable', NODES_READING_THE_DESCRIPTION)
def test_bad_description_stops_the_plant_and_the_tuner(bad_starts, executable):
    """The other two nodes read the same description the same way, with the same errors."""
    process = bad_starts[executable]
    assert process.wait(60.0) == 2, process.log_text()
    log = process.log_text()
    assert 'Traceback' not in log
    assert 'table1.h_s: the liquid level 0.15 m must lie below the tank height' in log, log
