"""``apply_to`` of a TunePID request: set the tuned gains on another node.

:func:`find_apply_to` waits (bounded) for the node in the graph and makes its parameter client;
:func:`apply` sets gains.p/i/d (for a shaped result also tank_reference and zvd.*) with
``set_parameters_atomically`` and returns that node's verdict; :func:`destroy_parameter_client`
removes the client again. The tuner calls them from its service callback.
"""

from __future__ import annotations

import threading
import time

from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import InvalidNamespaceException, InvalidNodeNameException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.validate_namespace import validate_namespace
from rclpy.validate_node_name import validate_node_name

from slosh_common.polling import poll_until
from slosh_tuner.design import TuneResult
from slosh_tuner.messages import shaping_values

DISCOVERY_TIMEOUT = 5.0
"""s: how long an apply_to node may take to show up in the graph before a refusal."""
APPLY_TIMEOUT = 5.0
"""s: the longest to wait for apply_to's parameter services, and then for their answer."""
ANSWER_WAIT = 1.0
"""s: how long one set_parameters_atomically waits for its answer before it is sent again."""


def find_apply_to(node: Node, name: str, callback_group: CallbackGroup | None = None
                  ) -> tuple[AsyncParameterClient | None, str]:
    """Wait up to ``DISCOVERY_TIMEOUT`` s for node ``name`` in ``node``'s graph.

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
    known: set[str] = set()

    def discovered() -> bool:
        known.clear()
        known.update(ns.rstrip('/') + '/' + each
                     for each, ns in node.get_node_names_and_namespaces())
        return full in known
    if poll_until(discovered, DISCOVERY_TIMEOUT, interval=0.05):
        return AsyncParameterClient(node, full, callback_group=callback_group), ''
    return None, (f'apply_to node {full!r} does not exist (not discovered within '
                  f'{DISCOVERY_TIMEOUT:g} s; known: {sorted(known)})')


def apply(client: AsyncParameterClient, parameters: list[Parameter]) -> tuple[bool, str]:
    """Set ``parameters`` on ``client``'s node atomically; return (applied, its verdict).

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


def destroy_parameter_client(node: Node, client: AsyncParameterClient) -> None:
    """Destroy the service clients that ``client`` made on ``node``."""
    for service_client in (client._get_parameter_client, client._list_parameter_client,
                           client._set_parameter_client, client._get_parameter_types_client,
                           client._describe_parameters_client,
                           client._set_parameters_atomically_client):
        node.destroy_client(service_client)


def gain_parameters(p: float, i: float, d: float) -> list[Parameter]:
    """gains.p, gains.i, gains.d as parameters (the tuner's own and apply_to's)."""
    return [Parameter('gains.p', Parameter.Type.DOUBLE, float(p)),
            Parameter('gains.i', Parameter.Type.DOUBLE, float(i)),
            Parameter('gains.d', Parameter.Type.DOUBLE, float(d))]


def reference_parameters(result: TuneResult) -> list[Parameter]:
    """Return what a shaped result also sets: tank_reference and zvd.* of the controller."""
    if result.shaping is None:
        return []
    forward, backward = (shaping_values(shape) for shape in result.shaping)
    return [Parameter('tank_reference', Parameter.Type.STRING, result.tank_reference),
            Parameter('zvd.forward', Parameter.Type.DOUBLE_ARRAY, forward),
            Parameter('zvd.backward', Parameter.Type.DOUBLE_ARRAY, backward)]
