"""A stand-in ``/slosh_tuner`` for the pour tests while the real tuner is not available.

It offers ``/slosh_tuner/tune_pid`` and answers every request at once with the paper's gains
(p = 1.8566, i = 0.5634, d = 2.4191), which it sets on ``apply_to`` with
``set_parameters_atomically``, like the real tuner does. Run it as
``python fake_tuner.py --ros-args ...`` (the arguments are ignored but for the domain).
"""

from __future__ import annotations

import sys

import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from slosh_msgs.msg import TuneProgress
from slosh_msgs.srv import TunePID

PAPER = {'p': 1.8566, 'i': 0.5634, 'd': 2.4191}


class FakeTuner(Node):
    def __init__(self) -> None:
        super().__init__('slosh_tuner')
        group = ReentrantCallbackGroup()
        self.progress = self.create_publisher(TuneProgress, '~/progress', 10)
        self.create_service(TunePID, '~/tune_pid', self.on_tune, callback_group=group)
        self.clients_by_name: dict[str, AsyncParameterClient] = {}

    async def on_tune(self, request: TunePID.Request,
                      response: TunePID.Response) -> TunePID.Response:
        response.success = True
        response.message = 'fake tuner: the paper gains'
        response.p, response.i, response.d = PAPER['p'], PAPER['i'], PAPER['d']
        response.f1, response.f2, response.f3 = PAPER['p'], PAPER['d'], PAPER['i']
        response.evaluations = 1
        response.feasible_evaluations = 1
        response.elapsed = 0.0
        self.progress.publish(TuneProgress(evaluations=1, feasible_evaluations=1))
        if request.apply_to:
            client = self.clients_by_name.setdefault(
                request.apply_to, AsyncParameterClient(self, request.apply_to))
            result = await client.set_parameters_atomically(
                [Parameter(f'gains.{k}', Parameter.Type.DOUBLE, v) for k, v in PAPER.items()])
            response.applied = bool(result.result.successful)
            response.apply_message = result.result.reason or 'set'
        return response


def main() -> int:
    rclpy.init(args=sys.argv)
    node = FakeTuner()
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        executor.shutdown(timeout_sec=0.1)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
