"""SCHED_FIFO for one thread or a whole process (in a child process: pytest's stays normal)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from slosh_common.scheduling import set_fifo_priority

PROGRAM = '''
import json, os, sys, threading
from slosh_common.scheduling import set_fifo_priority
stop = threading.Event()
workers = [threading.Thread(target=stop.wait) for _ in range(3)]
for worker in workers:
    worker.start()
scheduling, problem = set_fifo_priority(3, whole_process=sys.argv[1] == 'process')
policies = {task: os.sched_getscheduler(int(task)) for task in os.listdir('/proc/self/task')}
stop.set()
print(json.dumps({'scheduling': scheduling, 'problem': problem,
                  'main': str(threading.get_native_id()), 'policies': policies}))
'''


def test_priority_zero_leaves_the_scheduling_alone():
    assert set_fifo_priority(0) == ('normal', '')
    assert set_fifo_priority(0, whole_process=True) == ('normal', '')


@pytest.mark.parametrize('scope', ['thread', 'process'])
def test_fifo_takes_the_caller_or_every_thread_or_nothing_when_refused(scope):
    result = json.loads(subprocess.run([sys.executable, '-c', PROGRAM, scope], check=True,
                                       capture_output=True, text=True, timeout=60).stdout)
    policies = result['policies']
    assert len(policies) >= 4
    if result['problem']:  # no privilege here: refused, and nothing changed
        assert result['scheduling'] == 'normal' and 'not permitted' in result['problem']
        assert set(policies.values()) == {os.SCHED_OTHER}, policies
        return
    assert result['scheduling'] == 'SCHED_FIFO 3'
    expected_others = os.SCHED_FIFO if scope == 'process' else os.SCHED_OTHER
    for task, policy in policies.items():
        assert policy == (os.SCHED_FIFO if task == result['main'] else expected_others), (
            scope, policies)
