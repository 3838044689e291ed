"""Benchmark of slosh_plant_sim's realtime loop: period p50/p99/max, late and missed periods.

Starts the plant (``slosh-plant-sim``, realtime mode) and, in a second process, a subscriber
that timestamps every /joint_states on receipt and (by default) answers it with a
gravity-compensating command, as a controller would, so the plant carries its real load
(1 kHz commands in, brakes released). Reports the periods from the receipt times, the stamps'
continuity, and the node's own loop statistics (from its last /diagnostics message). Every
process runs on loopback in its own ROS domain; processes and Fast DDS shm files are cleaned up.

Goals (issue 3): period p99 <= 1.05 ms and max <= 2 ms at 1 kHz. This prints figures; it is
not a test.

Usage::

    source env.sh
    python bench/bench_plant_sim.py                   # 60 s at 1 kHz
    python bench/bench_plant_sim.py --duration 10 --no-answer
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

GOAL_P99_MS = 1.05
GOAL_MAX_MS = 2.0


def _subscriber(args: argparse.Namespace) -> int:
    """Child process: record receipt times and stamps, answer states, keep the diagnostics."""
    import gc

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from slosh_model import dynamics, joint_space
    from slosh_model.parameters import load_config

    system = load_config().system
    capacity = int(args.duration * args.rate * 1.5) + 10000
    receipt = np.zeros(capacity, dtype=np.int64)
    stamps = np.zeros(capacity, dtype=np.int64)
    count = 0
    diagnostics: dict[str, str] = {}
    rclpy.init()
    node = rclpy.create_node('bench_plant_sim_subscriber')
    command_pub = node.create_publisher(Float64MultiArray, '/effort_controller/commands', 10)
    command = Float64MultiArray()

    def on_state(msg: JointState) -> None:
        nonlocal count
        if count < capacity:
            receipt[count] = time.monotonic_ns()
            stamps[count] = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            count += 1
        if args.answer:
            theta = msg.position
            q = np.array([theta[0], theta[1], theta[0] + theta[1] + theta[2], 0.0])
            command.data = joint_space.motor_torques(
                dynamics.gravity_vector(q, system)[:3]).tolist()
            command_pub.publish(command)

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == 'slosh_plant_sim':
                diagnostics.clear()
                diagnostics.update({kv.key: kv.value for kv in status.values})

    node.create_subscription(JointState, '/joint_states', on_state,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    executor = EventsExecutor()
    executor.add_node(node)
    if args.subscriber_priority > 0:
        try:  # so that the figures show the plant's jitter rather than this process's
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.subscriber_priority))
        except OSError as error:
            print(f'subscriber: SCHED_FIFO not permitted ({error})', file=sys.stderr)
    gc.collect()
    gc.freeze()
    # Wait for the first state (discovery), then measure for the duration.
    deadline = time.monotonic() + 30.0
    while count == 0 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    if count == 0:
        print('subscriber: no /joint_states within 30 s', file=sys.stderr)
        return 1
    begin_count = count
    diagnostics_at_start = dict(diagnostics)
    end = time.monotonic() + args.duration
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.1)
    stop_count = count
    # One more diagnostics message, published after the measurement ended.
    seen = diagnostics.get('steps')
    deadline = time.monotonic() + 3.0
    while diagnostics.get('steps') == seen and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    np.savez(args.out, receipt=receipt[begin_count:stop_count],
             stamps=stamps[begin_count:stop_count])
    Path(args.out + '.json').write_text(json.dumps({'start': diagnostics_at_start,
                                                    'end': diagnostics}))
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _figures(label: str, periods_ms: np.ndarray) -> str:
    p50, p99 = np.percentile(periods_ms, [50, 99])
    worst = periods_ms.max()
    verdict = 'meets' if p99 <= GOAL_P99_MS and worst <= GOAL_MAX_MS else 'MISSES'
    return (f'{label}: n={periods_ms.size} period p50 {p50:.3f} ms, p99 {p99:.3f} ms, '
            f'max {worst:.3f} ms, > 2 ms: {int(np.sum(periods_ms > 2.0))} '
            f'-> {verdict} the goals (p99 <= {GOAL_P99_MS} ms, max <= {GOAL_MAX_MS} ms)')


def _main(args: argparse.Namespace) -> int:
    from slosh_testing.processes import (
        ManagedProcess,
        allocate_domain_id,
        cleanup_fastdds_shm,
        release_domain_id,
        ros_environment,
    )

    plant_exe = shutil.which('slosh-plant-sim')
    if plant_exe is None:
        print('slosh-plant-sim is not on PATH: run `make setup` and `source env.sh`',
              file=sys.stderr)
        return 1
    domain = allocate_domain_id()
    started = time.time()
    workdir = Path(tempfile.mkdtemp(prefix='bench_plant_sim_'))
    env = ros_environment(domain, log_dir=workdir / 'ros_log')
    out = str(workdir / 'subscriber')
    plant = ManagedProcess(
        [plant_exe, '--ros-args', '-p', 'clock_mode:=realtime', '-p', f'rate:={args.rate}',
         '-p', f'realtime_priority:={args.priority}'],
        env=env, log_path=workdir / 'plant.log', name='plant')
    subscriber = ManagedProcess(
        [sys.executable, __file__, '--role', 'subscriber', '--out', out,
         '--duration', str(args.duration), '--rate', str(args.rate),
         '--subscriber-priority', str(args.subscriber_priority)]
        + ([] if args.answer else ['--no-answer']),
        env=env, log_path=workdir / 'subscriber.log', name='subscriber')
    status = 0
    try:
        plant.start()
        subscriber.start()
        code = subscriber.wait(timeout=args.duration + 60.0)
        if code != 0:
            print(f'subscriber failed ({code}):\n{subscriber.log_text()}\n{plant.log_text()}',
                  file=sys.stderr)
            return 1
    finally:
        subscriber.stop()
        plant_code = plant.stop()
        if plant_code not in (0, None):
            print(f'plant exited with {plant_code}:\n{plant.log_text()[-2000:]}',
                  file=sys.stderr)
        release_domain_id(domain)
        cleanup_fastdds_shm([domain], since=started, min_age=0.0)

    data = np.load(out + '.npz')
    diagnostics = json.loads(Path(out + '.json').read_text())
    end = diagnostics['end']
    receipt_ms = np.diff(data['receipt']) * 1e-6
    stamp_steps = np.diff(data['stamps'])
    period_ns = round(1e9 / args.rate)
    lost = int(np.sum(stamp_steps // period_ns - 1))
    print(f'slosh_plant_sim realtime benchmark: {args.duration:g} s at {args.rate:g} Hz, '
          f"domain {domain}, commands {'answered' if args.answer else 'absent (brakes)'}, "
          f"plant loop: {end.get('scheduling', '?')}, subscriber priority "
          f'{args.subscriber_priority}')
    print(_figures('subscriber, wall receipt times', receipt_ms))
    print(f'subscriber, stamps: {data["stamps"].size} states, {lost} never received, '
          f'stamps strictly increasing: {bool(np.all(stamp_steps > 0))}')
    start = diagnostics['start']

    def delta(key: str) -> int:
        return int(end.get(key, 0)) - int(start.get(key, 0))

    print(f"node loop, own statistics (whole run incl. start-up, {end['period_count']} "
          f"periods): period p50 {float(end['period_p50_us']) / 1e3:.3f} ms, p99 "
          f"{float(end['period_p99_us']) / 1e3:.3f} ms, max "
          f"{float(end['period_max_us']) / 1e3:.3f} ms; lateness p50 {end['lateness_p50_us']} "
          f"us, p99 {end['lateness_p99_us']} us, max {end['lateness_max_us']} us")
    print(f"node loop, counters during the measurement: late {delta('late_periods')}, missed "
          f"{delta('missed_periods')}, resyncs {delta('resyncs')}, steps {delta('steps')}, "
          f"rejected commands {delta('rejected_commands')}; totals: late "
          f"{end['late_periods']}, missed {end['missed_periods']}")
    print(f"node step cost (RK4 step + samples): p50 {end['step_cost_p50_us']} us, p99 "
          f"{end['step_cost_p99_us']} us, max {end['step_cost_max_us']} us; explicit GC "
          f"{end['gc_collections']}x, max {end['gc_max_us']} us; brake engaged at the end: "
          f"{end['brake_engaged']}")
    shutil.rmtree(workdir, ignore_errors=True)
    return status


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=60.0, help='measured seconds')
    parser.add_argument('--rate', type=float, default=1000.0, help='plant rate, Hz')
    parser.add_argument('--priority', type=int, default=10,
                        help="plant's realtime_priority (SCHED_FIFO; 0 = normal)")
    parser.add_argument('--subscriber-priority', type=int, default=5,
                        help="the measuring subscriber's SCHED_FIFO priority (0 = normal)")
    parser.add_argument('--no-answer', dest='answer', action='store_false',
                        help='do not send commands (the plant runs braked)')
    parser.add_argument('--role', choices=('main', 'subscriber'), default='main',
                        help=argparse.SUPPRESS)
    parser.add_argument('--out', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == 'subscriber':
        return _subscriber(args)
    return _main(args)


if __name__ == '__main__':
    os.environ.setdefault('PYTHONUNBUFFERED', '1')
    sys.exit(main())
