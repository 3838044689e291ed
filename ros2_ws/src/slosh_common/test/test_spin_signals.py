"""A SIGINT or SIGTERM stops ``run_nodes`` cleanly: no crash, no exception in a callback.

1. While executors are being shut down (#12).

rclpy 7.1's own SIGINT handler makes a helper thread walk a global, unlocked list of every
executor's SIGINT guard condition while the interrupted main thread shuts executors down,
which frees that list: a SIGSEGV (the tuner's -11 at Ctrl-C under load). Here the window is
widened on purpose: the process holds many executors (one guard condition each) and shuts
them all down at the interrupt: with rclpy's handler about one run in ten crashed here (so 20
runs catch it most of the time; it is a race, not a certainty). ``run_nodes``
installs no rclpy signal handler, so every run exits 0. No DDS traffic: no node is created.

2. While a callback runs (#13): a node busy in its timer callback nearly all the time, as a
lockstep loop is. A signal that raised there would be logged by the executor as FATAL with a
traceback; ``run_nodes`` only sets the flag that :func:`slosh_common.spin.spinning` reads.

3. Without a signal: a shutdown of rclpy's context by other code sets that flag too, so a spin
hook that never touches the executor still ends.
"""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

from slosh_common.processes import ros_environment

RUNS = 20
EXECUTORS = 500
PROGRAM = f'''
import sys
from rclpy.executors import SingleThreadedExecutor
from slosh_common.spin import run_nodes, spinning

extra = []


def make_nodes():
    extra.extend(SingleThreadedExecutor() for _ in range({EXECUTORS}))
    return []


def busy_until_interrupted(executor, nodes):
    print('ready', flush=True)
    try:
        while spinning():
            pass
    finally:
        for each in extra:
            each.shutdown(timeout_sec=0.1)


sys.exit(run_nodes(make_nodes, spin=busy_until_interrupted))
'''


def interrupted(program: str, number: int, domain: int) -> tuple[int, str]:
    """Run ``program`` to its 'ready', send it ``number``; return (exit code, later output)."""
    process = subprocess.Popen([sys.executable, '-c', program], text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               env=ros_environment(domain))
    try:
        assert process.stdout.readline().strip() == 'ready', process.stdout.read()
        process.send_signal(number)
        code = process.wait(30.0)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    return code, process.stdout.read()


@pytest.mark.parametrize('number', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_executors_shut_down_is_a_clean_stop(number, ros_domain):
    for run in range(RUNS):
        code, output = interrupted(PROGRAM, number, ros_domain)
        assert code == 0, (run, code, output)


BUSY_PROGRAM = '''
import sys
import time
import rclpy
from slosh_common.spin import run_nodes


def make_nodes():
    node = rclpy.create_node('busy_callbacks')
    calls = []

    def busy():
        calls.append(1)
        if len(calls) == 20:
            print('ready', flush=True)
        end = time.monotonic() + 0.009
        while time.monotonic() < end:
            pass

    node.create_timer(0.01, busy)
    return [node]


sys.exit(run_nodes(make_nodes))
'''


@pytest.mark.parametrize('number', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_a_callback_is_a_clean_stop_with_nothing_logged(number, ros_domain):
    for run in range(3):
        code, output = interrupted(BUSY_PROGRAM, number, ros_domain)
        assert code == 0, (run, code, output)
        assert 'Exception' not in output and 'Traceback' not in output, (run, output)


SHUTDOWN_PROGRAM = '''
import sys
import threading
import time
import rclpy
from slosh_common.spin import run_nodes, spinning


def sleep_while_spinning(executor, nodes):
    threading.Timer(0.2, rclpy.shutdown).start()
    deadline = time.monotonic() + 10.0
    while spinning() and time.monotonic() < deadline:
        time.sleep(0.01)
    print('stopped by the flag' if time.monotonic() < deadline else 'still spinning')


sys.exit(run_nodes(lambda: [], spin=sleep_while_spinning))
'''


def test_a_shutdown_of_the_context_by_other_code_ends_the_spin_hook(ros_domain):
    result = subprocess.run([sys.executable, '-c', SHUTDOWN_PROGRAM], text=True,
                            capture_output=True, timeout=60.0, env=ros_environment(ros_domain))
    assert result.returncode == 0 and 'stopped by the flag' in result.stdout, result
