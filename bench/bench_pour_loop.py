"""Benchmark of the pour's lockstep loop with what a pour attaches, against a bare round trip.

In one invocation, each figure a ratio against the bare reliable round trip of
``bench/rclpy_baseline.py`` measured in the same run:

1. **bare**: plant (lockstep) + controller (``bench/bench_controller.py``'s lockstep loop);
2. **+ /clock reader**: beside them a process with one ordinary (deserializing) subscription
   to ``/clock``, what any node with ``use_sim_time`` holds;
3. **+ recorder**: beside them a process running the pour's recorder
   (``slosh_analysis.recorder.Recorder``: raw subscriptions to every topic of a pour, each
   message kept) on a ``slosh_common.ros_session.RosSession``, as ``slosh-pour`` does.

The loop's rate comes from the plant's ``/diagnostics`` (steps per second), with the plant's
own cost of publishing ``/joint_states`` and ``/clock`` per step. Timings move
between machines and with the load beside them: read the ratios, not the rates. This prints
figures; it is not a test.

Usage::

    source env.sh
    python bench/bench_pour_loop.py --lockstep-duration 10
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

import bench_controller

READY_TIMEOUT = 60.0
"""s for a reader to see the plant's topics."""


def _reader_command(role: str) -> list[str]:
    return [sys.executable, str(Path(__file__).resolve()), '--role', role]


def _until_signalled() -> list[bool]:
    """Return a flag that SIGINT or SIGTERM sets (the reader then reports and ends)."""
    stop = [False]

    def on_signal(signum: int, frame: object) -> None:
        stop[0] = True
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    return stop


def _clock_reader() -> int:
    """Subscribe to /clock with an ordinary (deserializing) reader until signalled."""
    import os

    from rosgraph_msgs.msg import Clock

    from slosh_common.ros_session import RosSession
    stop = _until_signalled()
    session = RosSession(int(os.environ['ROS_DOMAIN_ID']), node_name='bench_clock_reader')
    received = [0]

    def on_clock(msg: Clock) -> None:
        received[0] += 1
    session.node.create_subscription(Clock, '/clock', on_clock, 1000)
    while not stop[0]:
        time.sleep(0.1)
    session.close()
    print(json.dumps({'/clock': received[0]}), flush=True)
    return 0


def _recorder() -> int:
    """Run the pour's recorder, keeping every message, until signalled."""
    import os

    from slosh_analysis.recorder import RECORDED_TOPICS, Recorder
    from slosh_common.ros_session import RosSession
    stop = _until_signalled()
    session = RosSession(int(os.environ['ROS_DOMAIN_ID']), node_name='bench_recorder')
    deadline = time.monotonic() + READY_TIMEOUT
    plant_topics = ('/joint_states', '/clock', '/effort_controller/commands')
    while not all(session.node.count_publishers(t) for t in plant_topics):
        if stop[0] or time.monotonic() > deadline:
            session.close()
            print('the plant and the controller did not appear', file=sys.stderr)
            return 1
        time.sleep(0.1)
    recorder = Recorder(session.node, RECORDED_TOPICS)
    recorder.subscribe()
    recorder.start()
    while not stop[0]:
        time.sleep(0.1)
    recorder.stop()
    session.close()
    print(json.dumps(recorder.counts()), flush=True)
    return 0


def _reader_counts(workdir: Path, name: str) -> str:
    """Return the last JSON line a reader printed (what it received), or a note."""
    path = workdir / f'{name}.log'
    lines = [line for line in path.read_text().splitlines() if line.startswith('{')] if (
        path.is_file()) else []
    return lines[-1] if lines else f'(no counts; see {path})'


def _main(args: argparse.Namespace) -> int:
    results: dict = {}
    loops = {'bare': (), '+ /clock reader': (('clock_reader', _reader_command('clock-reader')),),
             '+ recorder': (('recorder', _reader_command('recorder')),)}
    with bench_controller.loop_session('bench_pour_loop_') as (tools, workdir):
        bench_controller._baseline_lockstep(args, 'reliable', workdir, tools, results)
        for label, attached in loops.items():
            bench_controller._lockstep(args, workdir, tools, results, label, attached)
            for name, _ in attached:
                print(f'  {name} received {_reader_counts(workdir, name)}')
            plant_figures = results.get(f'{label} plant', {})
            print('  plant, per step: publishing /joint_states p50 '
                  f"{plant_figures.get('joint_publish_p50_us')} us, /clock p50 "
                  f"{plant_figures.get('clock_publish_p50_us')} us (p99 "
                  f"{plant_figures.get('clock_publish_p99_us')} us)")
    baseline = results.get('baseline lockstep reliable')
    print('== the lockstep loop against the bare reliable round trip of this run')
    for label in loops:
        if baseline and label in results:
            print(f'{label}: {results[label]:.0f} steps/s = {results[label] / baseline:.2f}x '
                  f'({baseline:.0f} steps/s)')
    return 0


def _parse(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--lockstep-duration', type=float, default=10.0,
                        help='s of measurement, each loop (default 10)')
    parser.add_argument('--role', default='main', choices=['main', 'clock-reader', 'recorder'],
                        help=argparse.SUPPRESS)
    arguments = parser.parse_args(argv)
    # What bench_controller's lockstep loop reads of its arguments: its defaults.
    arguments.executor, arguments.status_decimation = 'events', None
    arguments.plant_param, arguments.controller_param = [], []
    return arguments


if __name__ == '__main__':
    arguments = _parse()
    roles = {'main': _main, 'clock-reader': lambda a: _clock_reader(),
             'recorder': lambda a: _recorder()}
    sys.exit(roles[arguments.role](arguments))
