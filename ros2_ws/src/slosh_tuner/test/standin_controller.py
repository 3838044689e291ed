"""A stand-in for /slosh_controller's parameters: gains.p/i/d with an on-set check.

Run as a separate process by test_node.py while the real controller node is not available.
It rejects ``gains.p <= 0`` with a reason, as the controller rejects unstable gains.
"""

from __future__ import annotations

import sys

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import SingleThreadedExecutor


def main() -> int:
    rclpy.init(args=sys.argv)
    node = rclpy.create_node(sys.argv[1] if len(sys.argv) > 1 else 'slosh_controller')
    for name, value in (('gains.p', 1.8566), ('gains.i', 0.5634), ('gains.d', 2.4191)):
        node.declare_parameter(name, value)

    def check(parameters):
        for parameter in parameters:
            if parameter.name == 'gains.p' and parameter.value <= 0.0:
                return SetParametersResult(successful=False,
                                           reason=f'gains.p = {parameter.value} is unstable')
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
