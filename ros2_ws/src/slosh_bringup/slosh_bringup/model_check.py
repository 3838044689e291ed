"""One description for the whole pour: every node's ``model_id`` must be the pour's.

The pour resolves its ``--model-file`` itself, hands the file to the three nodes
(``-p model_file:=FILE``) and, once they are up, reads their read-only ``model_id``
parameters. A node that resolved other numbers (another file, an edited copy, a parameter
override) stops the pour before anything moves, and is named.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

__all__ = ['MODEL_NODES', 'fetch_model_ids', 'mismatch_reason']

MODEL_NODES: tuple[str, ...] = ('/slosh_plant_sim', '/slosh_controller', '/slosh_tuner')
"""The nodes that run a pouring-system description."""


def mismatch_reason(expected: str, model_ids: Mapping[str, str], source: str) -> str:
    """'' if every node runs ``expected``, else the refusal naming each node that does not.

    Examples
    --------
    >>> mismatch_reason('abc', {'/slosh_plant_sim': 'abc', '/slosh_tuner': 'abc'}, 'f.yaml')
    ''
    >>> mismatch_reason('abc', {'/slosh_plant_sim': 'xyz'}, 'f.yaml')  # doctest: +ELLIPSIS
    "model_id mismatch: /slosh_plant_sim runs 'xyz', ..."
    """
    wrong = [f'{node} runs {value!r}' for node, value in model_ids.items() if value != expected]
    if not wrong:
        return ''
    return (f"model_id mismatch: {', '.join(wrong)}, but {source} resolves to {expected!r}: "
            'every node must run the same description (model_file); refusing to pour')


def fetch_model_ids(session: Any, nodes: Sequence[str] = MODEL_NODES, timeout: float = 30.0,
                    check: Callable[[], None] | None = None) -> dict[str, str]:
    """Read ``model_id`` of each node through its parameter services.

    The nodes are asked at once: the clients are made together, so that their services are
    matched in parallel, and each request goes out as soon as its services are ready. A node
    without the parameter reports ``'<none>'``, which never matches.
    """
    # The clients live as long as the session's node.
    clients = {name: AsyncParameterClient(session.node, name) for name in nodes}
    futures = {}

    def all_sent() -> bool:
        for name, client in clients.items():
            if name not in futures and client.services_are_ready():
                futures[name] = client.get_parameters(['model_id'])
        return len(futures) == len(clients)

    try:
        session.wait_for(all_sent, timeout, 'parameter services', check)
    except TimeoutError:
        missing = ', '.join(name for name in clients if name not in futures)
        raise TimeoutError(f'timed out after {timeout:g} s waiting for the parameter services '
                           f'of {missing}') from None
    ids = {}
    for name in nodes:
        response = session.result(futures[name], timeout,
                                  f'{name} get_parameters [model_id]', check)
        value = parameter_value_to_python(response.values[0]) if response.values else None
        ids[name] = value if isinstance(value, str) and value else '<none>'
    return ids
