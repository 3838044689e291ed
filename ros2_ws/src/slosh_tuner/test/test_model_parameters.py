"""/slosh_tuner runs the description it is given, and TunePID's liquid_level[] (#10)."""

from __future__ import annotations

import math

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from slosh_model.description import load_description
from slosh_msgs.srv import TunePID
from slosh_testing.spin import spin_until

pytestmark = pytest.mark.ros


def test_tuner_model_id_and_liquid_level_requests(launch, ros_node):
    """model_id is compact_arm's; a request's level is used, a bad one refused."""
    tuner = launch('slosh-tuner', name='tuner', ros_args=['-p', 'model_file:=compact_arm'])
    node = ros_node('tuner_model_test')
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    client = node.create_client(TunePID, '/slosh_tuner/tune_pid')
    parameters = AsyncParameterClient(node, '/slosh_tuner')
    spin_until(executor, lambda: not tuner.running() or (
        client.service_is_ready() and parameters.services_are_ready()), 60.0, 'the tuner')
    assert tuner.running(), tuner.log_text()

    def call(future, timeout=60.0):
        spin_until(executor, future.done, timeout, 'an answer')
        return future.result()

    values = call(parameters.get_parameters(['model_id', 'liquid_level', 'gains.p'])).values
    assert parameter_value_to_python(values[0]) == load_description('compact_arm').model_id
    assert parameter_value_to_python(values[1]) == 0.11
    assert parameter_value_to_python(values[2]) == 1.8566  # the description's paper_gains

    for level, words in (([0.5], 'liquid_level: must lie in (0, h_t = 0.14)'),
                         ([0.1, 0.2], 'liquid_level must have 1 element')):
        response = call(client.call_async(TunePID.Request(liquid_level=level)))
        assert not response.success and words in response.message, response.message

    quick = dict(seed=1, max_evaluations=300, skip_nonlinear_verification=True,
                 skip_refinement=True)
    at_file = call(client.call_async(TunePID.Request(**quick)), 120.0)
    at_level = call(client.call_async(TunePID.Request(liquid_level=[0.10], **quick)), 120.0)
    assert at_file.success and at_level.success, (at_file.message, at_level.message)
    # The tuning run tilts the tank to -eta_c of the level: 0.4636 rad at the file's 0.11 m,
    # atan(2 * 0.04 / 0.12) = 0.588 rad at 0.10 m.
    assert at_file.linear.max_abs_tank_angle == pytest.approx(0.4636, abs=0.02)
    assert at_level.linear.max_abs_tank_angle == pytest.approx(math.atan(0.08 / 0.12),
                                                               abs=0.02)
    assert tuner.running(), tuner.log_text()
