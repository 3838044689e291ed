"""The one poll-until helper (slosh_common.polling): order of the calls, deadline, errors."""

import pytest

from slosh_common.polling import poll_until, wait_until


def test_returns_the_first_truthy_result():
    results = iter([0, None, 'ready', 'later'])
    assert wait_until(lambda: next(results), 5.0, 'ready', interval=0.0) == 'ready'


def test_check_and_pause_run_between_polls_in_order():
    calls = []
    values = iter([False, False, True])

    def predicate():
        calls.append('poll')
        return next(values)
    assert poll_until(predicate, 5.0, check=lambda: calls.append('check'),
                      pause=lambda: calls.append('pause'))
    assert calls == ['poll', 'check', 'pause', 'poll', 'check', 'pause', 'poll']


def test_a_past_deadline_still_polls_once():
    calls = []
    assert poll_until(lambda: calls.append(1) or True, -1.0)
    assert poll_until(lambda: calls.append(1), 0.0) is None
    assert calls == [1, 1]


def test_timeout_names_what_was_awaited():
    with pytest.raises(TimeoutError, match=r'timed out after 0\.05 s waiting for the talker'):
        wait_until(lambda: False, 0.05, 'the talker', interval=0.01)


def test_check_aborts_the_wait():
    def check():
        raise RuntimeError('node died')
    with pytest.raises(RuntimeError, match='node died'):
        wait_until(lambda: False, 5.0, 'never', check=check)
