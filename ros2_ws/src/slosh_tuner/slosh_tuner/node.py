"""The ``/slosh_tuner`` node: the ``TunePID`` service in front of :mod:`slosh_tuner.design`.

- srv ``/slosh_tuner/tune_pid`` (``slosh_msgs/srv/TunePID``): validates the request at once
  (a bad one is refused with a reason and changes nothing), then runs :func:`~slosh_tuner.
  design.tune` in a child process (:class:`~slosh_tuner.worker.TuneWorker`: its compiled
  kernels hold the GIL for seconds) while the service's reentrant callback group waits on a
  multi-threaded executor, so the node keeps serving parameters and progress while it tunes;
  a request that arrives while one runs is refused at once.
- pub ``/slosh_tuner/progress`` (``slosh_msgs/msg/TuneProgress``): one message per search
  iteration, plus the log lines.
- parameters ``gains.p``, ``gains.i``, ``gains.d``: the last result (the description's
  paper_gains until then); ``model_file``, ``liquid_level`` (the default of a request's
  ``liquid_level[]``) and ``model_id`` (slosh_common.model_parameters). A request's
  ``volume[]`` tunes for the pour's end state instead: the liquid parameters and eta_c at that
  volume (docs/OUTPOURING.md), and ``backward_start_angle[]`` starts its backward tilt at
  the pouring angle. With ``apply_to`` the gains are set on that node
  (:mod:`slosh_tuner.apply_to`) and its verdict (``successful``, ``reason``) is returned. The
  node named by ``apply_to`` may take up to ``apply_to.DISCOVERY_TIMEOUT`` s to appear in the
  graph (discovery takes seconds on a loaded machine) before the request is refused.

The translation of requests and results is :mod:`slosh_tuner.messages`.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import Executor, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter_client import AsyncParameterClient

from slosh_common.gc_policy import GcPolicy
from slosh_common.model_parameters import (
    declare_model_parameters,
    describe,
    description_defaults,
    design_defaults,
)
from slosh_common.parameter_spec import ParameterSpec
from slosh_common.ros_parameters import declare_parameters
from slosh_common.spin import run_nodes, spin_until_shutdown
from slosh_model.description import DescriptionError
from slosh_model.liquid import at_liquid_level, at_volume
from slosh_model.parameters import ModelConfig
from slosh_msgs.msg import TuneProgress
from slosh_msgs.srv import TunePID
from slosh_tuner.apply_to import (
    apply,
    destroy_parameter_client,
    find_apply_to,
    gain_parameters,
    reference_parameters,
)
from slosh_tuner.design import TuneRequest
from slosh_tuner.messages import blank_response, fill_response, request_from_msg
from slosh_tuner.worker import TuneWorker

NODE_NAME = 'slosh_tuner'
WORKER_CLOSE_TIMEOUT = 0.5
"""s: at shutdown, how long the tuning process may take to end by itself before it is
terminated (it checks for a stop between kernel calls)."""

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec('gains.p', float, 0.0,
                  'Proportional gain of eq. (4), f1, of the last tuning result (the '
                  "description's paper_gains until then)", unit='1'),
    ParameterSpec('gains.i', float, 0.0,
                  'Integral gain of eq. (4), f3, of the last tuning result', unit='1/s'),
    ParameterSpec('gains.d', float, 0.0,
                  'Derivative gain of eq. (4), f2, of the last tuning result', unit='s'),
)
"""Parameters of /slosh_tuner; the defaults are set from the description at start."""


class TunerNode(Node):
    """``/slosh_tuner``: see the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        # model_file, liquid_level (the default of requests) and model_id.
        self._model = declare_model_parameters(self)
        declare_parameters(self, description_defaults(PARAMETERS,
                                                      design_defaults(self._model.config)))
        self._busy = threading.Lock()
        self._worker = TuneWorker()
        self._progress = self.create_publisher(TuneProgress, '~/progress', 10)
        self._tune_group = ReentrantCallbackGroup()
        self._client_group = MutuallyExclusiveCallbackGroup()
        self.create_service(TunePID, '~/tune_pid', self._on_tune,
                            callback_group=self._tune_group)
        self.get_logger().info(f'ready: /slosh_tuner/tune_pid; {describe(self._model)}')

    def close_worker(self) -> None:
        """End the tuning process: a running request fails at once and its callback returns.

        The child is terminated after ``WORKER_CLOSE_TIMEOUT`` s, so a running request does not
        finish a verification round first (seconds on a loaded machine, longer than a
        supervisor waits before it escalates the signal). Idempotent.
        """
        self._worker.close(timeout=WORKER_CLOSE_TIMEOUT)

    def destroy_node(self) -> None:
        """End the tuning process, then destroy the node."""
        self.close_worker()
        super().destroy_node()

    # -- service ---------------------------------------------------------------------------
    def _on_tune(self, msg: TunePID.Request, response: TunePID.Response) -> TunePID.Response:
        blank_response(response)
        try:
            request, reason = request_from_msg(msg)
        except Exception as error:  # a malformed request must not kill the node
            request, reason = None, f'malformed request: {error!r}'
        config = self._model.config
        if not reason:
            config, reason = self._request_config(msg)
        if reason:
            return self._refuse(response, reason)
        if not self._busy.acquire(blocking=False):
            return self._refuse(response, 'a tuning is already running; retry when it ends')
        target = None
        try:
            if msg.apply_to:
                target, reason = find_apply_to(self, msg.apply_to, self._client_group)
                if reason:
                    return self._refuse(response, reason)
            return self._run(request, config, target, response)
        except Exception as error:  # a bug must not kill the node: report it
            self.get_logger().error(f'tuning failed: {error!r}')
            response.success = False
            response.message = f'tuning failed: {error!r}'
            return response
        finally:
            if target is not None:
                destroy_parameter_client(self, target)
            self._busy.release()

    def _request_config(self, msg: TunePID.Request) -> tuple[ModelConfig, str]:
        """Return the description a request tunes: at its ``liquid_level`` or its ``volume``.

        Returns (config, '') or (the node's config, the reason for a refusal).
        """
        config = self._model.config
        for name in ('liquid_level', 'volume'):
            if len(getattr(msg, name)) > 1:
                return config, f'{name} must have 1 element or none, got {len(getattr(msg, name))}'
        if msg.liquid_level and msg.volume:
            return config, 'give liquid_level or volume, not both'
        try:
            if msg.liquid_level:
                return at_liquid_level(self._model.description.config,
                                       float(msg.liquid_level[0])), ''
            if msg.volume:
                return at_volume(config, float(msg.volume[0])), ''
        except (DescriptionError, ValueError) as error:
            return config, str(error)
        return config, ''

    def _refuse(self, response: TunePID.Response, reason: str) -> TunePID.Response:
        response.message = f'refused: {reason}'
        self.get_logger().warning(response.message)
        return response

    def _run(self, request: TuneRequest, config: ModelConfig,
             target: AsyncParameterClient | None,
             response: TunePID.Response) -> TunePID.Response:
        logger = self.get_logger()
        logger.info(f'tuning: {request} at liquid_level {config.system.h_s:g} m (eta_c '
                    f'{config.design.critical_angle:.4f} rad)')

        def progress(entry) -> None:
            self._progress.publish(TuneProgress(
                evaluations=entry.evaluations, feasible_evaluations=entry.feasible_evaluations,
                best_settling_time=entry.best_settling_time, best_f=list(entry.best_f),
                box_lower=list(entry.box_lower), box_upper=list(entry.box_upper),
                elapsed=entry.elapsed))

        result = self._worker.run(request, config, progress=progress, log=logger.info)
        fill_response(response, request, result)
        if result.success:
            gains = gain_parameters(response.p, response.i, response.d)
            self.set_parameters(gains)
            if target is not None:
                response.applied, response.apply_message = apply(
                    target, gains + reference_parameters(result))
        elif target is not None:
            response.apply_message = 'not applied: the tuning did not succeed'
        logger.info(f'{"success" if result.success else "failure"}: {result.message} '
                    f'(p={response.p:.4f}, i={response.i:.4f}, d={response.d:.4f}, '
                    f'{result.elapsed:.2f} s)')
        return response


class JoiningExecutor(MultiThreadedExecutor):
    """A MultiThreadedExecutor whose ``shutdown`` also joins its pool's threads.

    rclpy 7.1's returns with callbacks still running on its pool (rclpy 8's waits for them,
    ``wait_for_threads=True``); this one waits, so a callback (a TunePID answer being sent)
    has ended before the node it uses is destroyed.
    """

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        """Stop executing callbacks, then wait until every pool thread has ended."""
        done = super().shutdown(timeout_sec)
        self._executor.shutdown(wait=True)
        return done


def spin_then_close_workers(executor: Executor, nodes: Sequence[TunerNode]) -> None:
    """Spin until shutdown, then end the tuning processes, so that the running callback returns.

    run_nodes then shuts the :class:`JoiningExecutor` down (joining that callback) before it
    destroys the node.
    """
    try:
        spin_until_shutdown(executor, nodes)
    finally:
        for node in nodes:
            node.close_worker()


def main(args: list[str] | None = None) -> int:
    """Run ``/slosh_tuner`` on a multi-threaded executor (composed.py's main loop).

    At a stop: the tuning process ends, every callback thread is joined, then the node is
    destroyed (:func:`spin_then_close_workers`, :class:`JoiningExecutor`). Automatic garbage
    collection (after the start-up heap is frozen): the tuner has no deadline, and its
    searches allocate in bursts.
    """
    return run_nodes(lambda: [TunerNode()], args,
                     make_executor=lambda: JoiningExecutor(num_threads=4),
                     spin=spin_then_close_workers, gc_policy=GcPolicy.automatic())


if __name__ == '__main__':
    raise SystemExit(main())
