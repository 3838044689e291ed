"""The orchestrator's session runs action-client calls on its spin thread (#13)."""

from __future__ import annotations

import threading

import pytest

from slosh_common.ros_session import RosSession

pytestmark = pytest.mark.ros


def test_in_spin_thread_runs_the_call_there_and_hands_back_its_value_or_error(ros_domain):
    session = RosSession(ros_domain, node_name='session_test')
    try:
        assert session.in_spin_thread(threading.get_ident) == session._thread.ident
        assert session.in_spin_thread(threading.get_ident) != threading.get_ident()

        def fail() -> None:
            raise ValueError('refused')

        with pytest.raises(ValueError, match='refused'):
            session.in_spin_thread(fail)
        assert session.in_spin_thread(lambda: 42) == 42  # an error does not end the session
        session.check()
    finally:
        session.close()
