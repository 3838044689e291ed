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
  the pouring angle. With ``apply_to``
  the gains are set on that node with ``set_parameters_atomically`` and its verdict
  (``successful``, ``reason``) is returned. The node named by ``apply_to`` may take up to
  ``DISCOVERY_TIMEOUT`` s to appear in the graph (discovery takes seconds on a loaded
  machine) before the request is refused.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.exceptions import InvalidNamespaceException, InvalidNodeNameException
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.validate_namespace import validate_namespace
from rclpy.validate_node_name import validate_node_name

from slosh_common.gc_policy import GcPolicy
from slosh_common.model_parameters import (
    declare_model_parameters,
    describe,
    description_defaults,
    design_defaults,
)
from slosh_common.parameter_spec import ParameterSpec
from slosh_common.ros_parameters import declare_parameters
from slosh_common.spin import run_nodes
from slosh_model.description import DescriptionError, at_liquid_level, at_volume
from slosh_model.parameters import ModelConfig
from slosh_msgs.msg import ConstraintReport, TuneProgress
from slosh_msgs.srv import TunePID
from slosh_tuner.design import Report, TuneRequest, check_request
from slosh_tuner.worker import TuneWorker

NODE_NAME = 'slosh_tuner'
DISCOVERY_TIMEOUT = 5.0
"""s: how long an apply_to node may take to show up in the graph before a refusal."""
APPLY_TIMEOUT = 5.0
"""s: the longest to wait for apply_to's parameter services, and then for their answer."""
WORKER_CLOSE_TIMEOUT = 0.5
"""s: at shutdown, how long the tuning process may take to end by itself before it is
terminated (it checks for a stop between kernel calls)."""
STOP_TIMEOUT = 20.0
"""s: at shutdown, the longest to wait for a running request's answer once its tuning process
has ended (the request then fails: 'the tuning process exited')."""
ANSWER_WAIT = 1.0
"""s: how long one set_parameters_atomically waits for its answer before it is sent again."""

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


def request_from_msg(msg: TunePID.Request) -> tuple[TuneRequest | None, str]:
    """Translate the service request; return (request, '') or (None, reason)."""
    def optional(values, name: str, length: int):
        values = [float(v) for v in values]
        if not values:
            return None, ''
        if len(values) != length:
            return None, f'{name} must have {length} element(s) or none, got {len(values)}'
        return (tuple(values) if length > 1 else values[0]), ''

    fields: dict[str, Any] = {}
    for name, length in (('lower_bounds', 3), ('upper_bounds', 3), ('torque_limits', 3),
                         ('operating_point', 1), ('max_imag', 1), ('backward_start_angle', 1)):
        value, reason = optional(getattr(msg, name), name, length)
        if reason:
            return None, reason
        fields[name] = value
    request = TuneRequest(seed=int(msg.seed), max_evaluations=int(msg.max_evaluations),
                          time_budget=float(msg.time_budget),
                          linear_model=msg.linear_model or 'locked',
                          skip_nonlinear_verification=bool(msg.skip_nonlinear_verification),
                          strict=bool(msg.strict),
                          refine_evaluations=int(msg.refine_evaluations),
                          skip_refinement=bool(msg.skip_refinement),
                          return_candidates=bool(msg.return_candidates),
                          tank_reference=str(msg.tank_reference), **fields)
    reason = check_request(request)
    return (None, reason) if reason else (request, '')


def report_msg(report: Report) -> ConstraintReport:
    """ConstraintReport of a :class:`~slosh_tuner.design.Report`."""
    return ConstraintReport(
        feasible=report.feasible, settling_time=report.settling_time,
        max_abs_eta=report.max_abs_eta, max_abs_tank_angle=report.max_abs_tank_angle,
        max_abs_generalized_force=list(report.max_abs_generalized_force),
        max_abs_imag=report.max_abs_imag, slowest_real_part=report.slowest_real_part,
        eta_margin=report.eta_margin, tank_margin=report.tank_margin,
        torque_margin=list(report.torque_margin), violations=','.join(report.violations))


def _nan_report() -> ConstraintReport:
    return report_msg(Report.not_run(''))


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

    def destroy_node(self) -> None:
        """End the tuning process, wait for a running request's answer, destroy the node.

        The service callback must return before the node (and then the context) goes away: an
        rclpy entity destroyed under a running callback takes the process down with it. The
        child is ended first (terminated after ``WORKER_CLOSE_TIMEOUT``), so a running
        request fails at once instead of finishing a verification round, which takes seconds
        on a loaded machine, longer than a supervisor waits before it escalates the signal.
        """
        self._worker.close(timeout=WORKER_CLOSE_TIMEOUT)
        if self._busy.acquire(timeout=STOP_TIMEOUT):
            self._busy.release()
        super().destroy_node()

    # -- service ---------------------------------------------------------------------------
    def _on_tune(self, msg: TunePID.Request, response: TunePID.Response) -> TunePID.Response:
        _blank(response)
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
                target, reason = self._find_apply_to(msg.apply_to)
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
                _destroy_parameter_client(self, target)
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
        response.success = result.success
        response.message = result.message
        for name in ('linear', 'nonlinear_forward', 'nonlinear_backward', 'paper_linear',
                     'paper_nonlinear_forward', 'paper_nonlinear_backward'):
            setattr(response, name, report_msg(getattr(result, name)))
        response.evaluations = result.evaluations
        response.feasible_evaluations = result.feasible_evaluations
        response.elapsed = result.elapsed
        if request.return_candidates and result.search is not None:
            search = result.search
            response.candidates = search.candidates_f.ravel().tolist()
            response.candidates_feasible = search.candidates_feasible.tolist()
            response.candidates_settling_time = search.candidates_settling_time.tolist()
            response.history_evaluations = [h.evaluations for h in search.history]
            response.history_best_settling_time = [h.best_settling_time for h in search.history]
        if result.f is not None:
            f1, f2, f3 = result.f
            response.f1, response.f2, response.f3 = f1, f2, f3
            response.p, response.i, response.d = f1, f3, f2
        response.tank_reference = result.tank_reference
        if result.shaping is not None:
            response.forward_shaping, response.backward_shaping = (
                _shaping_values(shape) for shape in result.shaping)
        if result.success:
            self.set_parameters(_gain_parameters(response.p, response.i, response.d))
            if target is not None:
                response.applied, response.apply_message = _apply(
                    target, _gain_parameters(response.p, response.i, response.d)
                    + _reference_parameters(result))
        elif target is not None:
            response.apply_message = 'not applied: the tuning did not succeed'
        logger.info(f'{"success" if result.success else "failure"}: {result.message} '
                    f'(p={response.p:.4f}, i={response.i:.4f}, d={response.d:.4f}, '
                    f'{result.elapsed:.2f} s)')
        return response

    # -- apply_to --------------------------------------------------------------------------
    def _find_apply_to(self, name: str) -> tuple[AsyncParameterClient | None, str]:
        """Wait up to ``DISCOVERY_TIMEOUT`` s for node ``name`` in the graph.

        A name that no node can have is refused at once. Returns a parameter client of the
        node (made now, so that its services are discovered while the tuning runs) and '',
        or None and the reason for a refusal.
        """
        full = name if name.startswith('/') else '/' + name
        namespace, _, base = full.rpartition('/')
        try:
            validate_namespace(namespace or '/')
            validate_node_name(base)
        except (InvalidNamespaceException, InvalidNodeNameException) as error:
            return None, f'apply_to {full!r} is not a node name: {str(error).splitlines()[0]}'
        deadline = time.monotonic() + DISCOVERY_TIMEOUT
        while True:
            known = {(ns.rstrip('/') + '/' + node) for node, ns in
                     self.get_node_names_and_namespaces()}
            if full in known:
                return AsyncParameterClient(self, full, callback_group=self._client_group), ''
            if time.monotonic() >= deadline:
                return None, (f'apply_to node {full!r} does not exist (not discovered within '
                              f'{DISCOVERY_TIMEOUT:g} s; known: {sorted(known)})')
            time.sleep(0.05)


def _apply(client: AsyncParameterClient, parameters: list[Parameter]) -> tuple[bool, str]:
    """Set ``parameters`` on ``client``'s node atomically; return (applied, its verdict).

    They are gains.p/i/d, for a shaped result also tank_reference and zvd.*.

    The set is idempotent, so a request that got no answer within ``ANSWER_WAIT`` s is sent
    again until ``APPLY_TIMEOUT`` s: a server that has not yet matched a new client's reader
    drops its answer (rmw_fastrtps waits 100 ms for the match).
    """
    full = client.remote_node_name
    if not client.wait_for_services(timeout_sec=APPLY_TIMEOUT):
        return False, f'{full}: parameter services not available'
    deadline = time.monotonic() + APPLY_TIMEOUT
    answered = threading.Event()
    sent = []
    while True:  # every request sent stays awaited: an answer may come after the next try
        sent.append(client.set_parameters_atomically(parameters,
                                                     callback=lambda _: answered.set()))
        if answered.wait(min(ANSWER_WAIT, max(deadline - time.monotonic(), 0.0))):
            break
        if time.monotonic() >= deadline:
            for future in sent:
                future.cancel()
            return False, (f'{full}: no answer to set_parameters_atomically in '
                           f'{APPLY_TIMEOUT:g} s')
    verdict = next(future for future in sent if future.done()).result().result
    if verdict.successful:
        extra = ', tank_reference and zvd.*' if len(parameters) > 3 else ''
        return True, f'{full} accepted gains.p/i/d{extra}'
    return False, f'{full} rejected the gains: {verdict.reason}'


def _destroy_parameter_client(node: Node, client: AsyncParameterClient) -> None:
    for service_client in (client._get_parameter_client, client._list_parameter_client,
                           client._set_parameter_client, client._get_parameter_types_client,
                           client._describe_parameters_client,
                           client._set_parameters_atomically_client):
        node.destroy_client(service_client)


def _gain_parameters(p: float, i: float, d: float) -> list[Parameter]:
    return [Parameter('gains.p', Parameter.Type.DOUBLE, float(p)),
            Parameter('gains.i', Parameter.Type.DOUBLE, float(i)),
            Parameter('gains.d', Parameter.Type.DOUBLE, float(d))]


def _shaping_values(shape) -> list[float]:
    return [float(shape.delay), float(shape.duration), float(shape.offset)]


def _reference_parameters(result) -> list[Parameter]:
    """Return what a shaped result also sets: tank_reference and zvd.* of the controller."""
    if result.shaping is None:
        return []
    forward, backward = (_shaping_values(shape) for shape in result.shaping)
    return [Parameter('tank_reference', Parameter.Type.STRING, result.tank_reference),
            Parameter('zvd.forward', Parameter.Type.DOUBLE_ARRAY, forward),
            Parameter('zvd.backward', Parameter.Type.DOUBLE_ARRAY, backward)]


def _blank(response: TunePID.Response) -> None:
    """NaN figures until they are known (a refusal carries no numbers)."""
    response.success = False
    response.p = response.i = response.d = math.nan
    response.f1 = response.f2 = response.f3 = math.nan
    for name in ('linear', 'nonlinear_forward', 'nonlinear_backward', 'paper_linear',
                 'paper_nonlinear_forward', 'paper_nonlinear_backward'):
        setattr(response, name, _nan_report())


def main(args: list[str] | None = None) -> int:
    """Run ``/slosh_tuner`` on a multi-threaded executor (composed.py's main loop).

    Automatic garbage collection (after the start-up heap is frozen): the tuner has no
    deadline, and its searches allocate in bursts.
    """
    return run_nodes(lambda: [TunerNode()], args,
                     make_executor=lambda: MultiThreadedExecutor(num_threads=4),
                     gc_policy=GcPolicy.automatic())


if __name__ == '__main__':
    raise SystemExit(main())
