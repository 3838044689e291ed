"""SCHED_FIFO for one thread or a whole process (in a child process: pytest's stays normal)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from slosh_common.scheduling import fifo_refusal, set_fifo_priority

PROGRAM = '''
import json, os, sys, threading
from slosh_common.scheduling import set_fifo_priority, set_normal_scheduling
stop = threading.Event()
workers = [threading.Thread(target=stop.wait) for _ in range(3)]
for worker in workers:
    worker.start()
scheduling, problem = set_fifo_priority(int(sys.argv[2]), whole_process=sys.argv[1] == 'process')
def policies():
    return {task: os.sched_getscheduler(int(task)) for task in os.listdir('/proc/self/task')}
under_fifo = policies()
set_normal_scheduling(whole_process=sys.argv[1] == 'process')
after = policies()  # while the workers live: an ending thread leaves /proc/self/task
stop.set()
print(json.dumps({'scheduling': scheduling, 'problem': problem,
                  'main': str(threading.get_native_id()), 'policies': under_fifo,
                  'after': after}))
'''


def test_priority_zero_leaves_the_scheduling_alone():
    assert set_fifo_priority(0) == ('normal', '')
    assert set_fifo_priority(0, whole_process=True) == ('normal', '')


def run_program(scope: str, priority: int) -> dict:
    return json.loads(subprocess.run([sys.executable, '-c', PROGRAM, scope, str(priority)],
                                     check=True, capture_output=True, text=True,
                                     timeout=60).stdout)


def test_the_probe_leaves_the_caller_alone_and_names_a_refusal():
    assert fifo_refusal(0) == ''
    assert 'SCHED_FIFO 100 not permitted' in fifo_refusal(100)  # beyond FIFO's 99
    fifo_refusal(3)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


@pytest.mark.parametrize('scope', ['thread', 'process'])
def test_fifo_takes_the_caller_or_every_thread_and_gives_them_back(scope):
    refusal = fifo_refusal(3)
    if refusal:
        pytest.skip(f'no SCHED_FIFO privilege here (CAP_SYS_NICE or an rtprio limit): {refusal}')
    result = run_program(scope, 3)
    policies = result['policies']
    assert len(policies) >= 4
    assert (result['scheduling'], result['problem']) == ('SCHED_FIFO 3', '')
    expected_others = os.SCHED_FIFO if scope == 'process' else os.SCHED_OTHER
    for task, policy in policies.items():
        assert policy == (os.SCHED_FIFO if task == result['main'] else expected_others), (
            scope, policies)
    assert set(result['after'].values()) == {os.SCHED_OTHER}, result['after']


@pytest.mark.parametrize('scope', ['thread', 'process'])
def test_a_refused_fifo_changes_nothing(scope):
    # Priority 100 lies beyond SCHED_FIFO's 99: refused with the privilege or without, and
    # the refusal is the one a missing privilege takes (the caller's thread fails first).
    result = run_program(scope, 100)
    assert result['scheduling'] == 'normal' and 'not permitted' in result['problem'], result
    assert len(result['policies']) >= 4
    assert set(result['policies'].values()) == {os.SCHED_OTHER}, result['policies']
