"""Drive a managed (lifecycle) node through its standard services, with one deadline.

A managed node (``rclpy.lifecycle.LifecycleNode``, ros2_control's controllers) serves
``<node>/get_state``, ``<node>/change_state`` and ``<node>/get_available_transitions``
(``lifecycle_msgs``). :meth:`LifecycleClient.activate` brings one from wherever it is to
``active`` (``configure`` when unconfigured, then ``activate``), the way
``ros2 lifecycle set <node> configure`` / ``activate`` does; :func:`activate_node` is the
same in one call, and the only way the project's harnesses and ``slosh-pour`` activate
``/slosh_controller``.

The client works from a node spun elsewhere (the pour's
:class:`~slosh_common.ros_session.RosSession` thread: pass no ``spin_once``) or from a test
that spins its own executor (pass ``spin_once``). A request whose answer does not come
within :data:`ATTEMPT_TIMEOUT` is given up and the state read again before anything is
sent again: rmw_fastrtps drops the answer to a client whose reader the server has not matched
yet, and a transition is only ever requested from the state it starts from, so a lost answer
never repeats a transition.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rclpy.node import Node

from slosh_common.polling import poll_until

__all__ = ['ATTEMPT_TIMEOUT', 'TRANSITIONS', 'LifecycleClient', 'LifecycleError',
           'activate_node']

ATTEMPT_TIMEOUT = 5.0
"""s: the longest one request waits for its answer before the state is read again."""
POLL_INTERVAL = 0.005
"""s between polls of an answer (without ``spin_once``)."""

TRANSITIONS: dict[str, int] = {
    'configure': Transition.TRANSITION_CONFIGURE,
    'cleanup': Transition.TRANSITION_CLEANUP,
    'activate': Transition.TRANSITION_ACTIVATE,
    'deactivate': Transition.TRANSITION_DEACTIVATE,
    'shutdown': Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
}
"""The transitions by the labels of ``ros2 lifecycle set`` (``shutdown`` from any primary
state: the node's state machine picks the one of its state by the label)."""

_TOWARDS_ACTIVE = {'unconfigured': 'configure', 'inactive': 'activate'}


class LifecycleError(RuntimeError):
    """A managed node refused a transition, is in a state it cannot leave, or never answered."""


class LifecycleClient:
    """The lifecycle services of the managed node ``target``, called from ``node``.

    Parameters
    ----------
    node : Node
        The caller's node; its executor must be spun, by ``spin_once`` or elsewhere.
    target : str
        The managed node's name, e.g. ``/slosh_controller``.
    spin_once : callable, optional
        Called while waiting for an answer (``lambda: executor.spin_once(timeout_sec=0.01)``);
        default: sleep, the node being spun in another thread.
    check : callable, optional
        Called while waiting; raises to give up (e.g. ``Watchdog.check``: a process died).
    """

    def __init__(self, node: Node, target: str, *, spin_once: Callable[[], None] | None = None,
                 check: Callable[[], None] | None = None) -> None:
        self.node = node
        self.target = '/' + target.lstrip('/')
        self._spin_once, self._check = spin_once, check
        self._get_state = node.create_client(GetState, f'{self.target}/get_state')
        self._change_state = node.create_client(ChangeState, f'{self.target}/change_state')
        self._transitions = node.create_client(GetAvailableTransitions,
                                               f'{self.target}/get_available_transitions')

    def services_are_ready(self) -> bool:
        """Tell whether the managed node's lifecycle services are discovered."""
        return all(client.service_is_ready() for client in
                   (self._get_state, self._change_state, self._transitions))

    def state(self, timeout: float) -> str:
        """Return the managed node's state label (``unconfigured``, ``inactive``, ...).

        Raises
        ------
        LifecycleError
            No answer within ``timeout`` s, naming the node.
        """
        return self._state_by(time.monotonic() + timeout)

    def _state_by(self, deadline: float) -> str:
        return self._call(self._get_state, GetState.Request(), deadline,
                          'get_state').current_state.label

    def available_transitions(self, timeout: float) -> list[str]:
        """Return the labels of the transitions the managed node offers in its state."""
        response = self._call(self._transitions, GetAvailableTransitions.Request(),
                              time.monotonic() + timeout, 'get_available_transitions')
        return [item.transition.label for item in response.available_transitions]

    def transition(self, label: str, timeout: float) -> str:
        """Request one transition by its label (:data:`TRANSITIONS`); return the new state.

        Raises
        ------
        LifecycleError
            An unknown label, a transition the node refused or failed (its state named), or
            no answer within ``timeout`` s.
        """
        if label not in TRANSITIONS:
            raise LifecycleError(f'{self.target}: no transition {label!r}; one of '
                                 f'{sorted(TRANSITIONS)}')
        deadline = time.monotonic() + timeout
        before = self._state_by(deadline)
        while True:
            response = self._request(label, deadline)
            state = self._state_by(deadline)
            if response is None and state == before:
                continue  # the request or its answer was lost, and nothing happened
            if response is not None and not response.success:
                raise LifecycleError(f'{self.target} refused the transition {label!r} from '
                                     f'{before}: it is {state} (see its log)')
            return state

    def activate(self, timeout: float) -> None:
        """Bring the managed node to ``active``: ``configure`` if needed, then ``activate``.

        A node already active is left alone. One deadline covers every request.

        Raises
        ------
        LifecycleError
            The node is finalized, refused a transition (naming it and the state it is in),
            or did not get to ``active`` within ``timeout`` s.
        """
        deadline = time.monotonic() + timeout
        while True:
            state = self._state_by(deadline)
            if state == 'active':
                return
            if state == 'finalized':
                raise LifecycleError(f'{self.target} is finalized (shut down): restart it')
            label = _TOWARDS_ACTIVE.get(state)
            if label is None:  # in a transition another client requested: look again
                self._pause(deadline, f'{self.target} to leave the state {state!r}')
                continue
            response = self._request(label, deadline)
            if response is not None and not response.success:
                now = self._state_by(deadline)
                raise LifecycleError(f'{self.target} refused the transition {label!r} from '
                                     f'{state}: it is {now} (see its log)')

    def _request(self, label: str, deadline: float) -> Any:
        """Send one ``change_state`` request; its answer, or None if none came in time."""
        request = ChangeState.Request()
        request.transition.id = TRANSITIONS[label]
        request.transition.label = label
        return self._call(self._change_state, request, deadline, f'change_state {label}',
                          retry=False)

    def destroy(self) -> None:
        """Destroy the service clients."""
        for client in (self._get_state, self._change_state, self._transitions):
            self.node.destroy_client(client)

    # -- waiting -----------------------------------------------------------------------------
    def _call(self, client: Any, request: Any, deadline: float, what: str,
              retry: bool = True) -> Any:
        """Send ``request`` until answered (``retry``) or once; the answer, or None (once).

        Raises
        ------
        LifecycleError
            At ``deadline``, naming the node and the service.
        """
        while True:
            self._wait(client.service_is_ready, deadline, what)
            future = client.call_async(request)
            attempt_end = min(time.monotonic() + ATTEMPT_TIMEOUT, deadline)
            if self._poll(future.done, attempt_end):
                return future.result()
            client.remove_pending_request(future)
            if time.monotonic() >= deadline:
                raise LifecycleError(f'{self.target}: {what} not answered before the deadline '
                                     '(is the node up and managed?)')
            if not retry:
                return None

    def _wait(self, predicate: Callable[[], bool], deadline: float, what: str) -> None:
        if not self._poll(predicate, deadline):
            raise LifecycleError(f'{self.target}: the lifecycle service of {what} not '
                                 'available before the deadline (is the node up and managed?)')

    def _pause(self, deadline: float, what: str) -> None:
        """Wait ATTEMPT_TIMEOUT / 10 (a transition in progress), failing at ``deadline``."""
        if time.monotonic() >= deadline:
            raise LifecycleError(f'timed out waiting for {what}')
        self._poll(lambda: False, min(time.monotonic() + ATTEMPT_TIMEOUT / 10, deadline))

    def _poll(self, predicate: Callable[[], Any], until: float) -> bool:
        """Poll ``predicate`` until truthy (True) or ``until`` (False), spinning or sleeping."""
        return bool(poll_until(predicate, until - time.monotonic(), interval=POLL_INTERVAL,
                               check=self._check, pause=self._spin_once))


def activate_node(node: Node, target: str, timeout: float, *,
                  spin_once: Callable[[], None] | None = None,
                  check: Callable[[], None] | None = None) -> None:
    """Configure (if needed) and activate the managed node ``target`` from ``node``.

    See :class:`LifecycleClient` for ``spin_once`` and ``check``. Raises
    :class:`LifecycleError` naming the node, the transition and the state it is in.
    """
    client = LifecycleClient(node, target, spin_once=spin_once, check=check)
    try:
        client.activate(timeout)
    finally:
        client.destroy()

