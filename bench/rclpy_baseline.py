"""A bare rclpy round trip with the project's message types and QoS: the floor of our loops.

Two processes stand in for the plant and the controller with no work in between:

- the **driver** publishes ``sensor_msgs/JointState`` (3 joints, position, velocity, effort)
  on ``/joint_states`` and subscribes to ``/effort_controller/commands``;
- the **echo** subscribes to ``/joint_states`` and answers each state at once with a
  ``std_msgs/Float64MultiArray`` of 3 values on ``/effort_controller/commands``.

QoS ``project`` is the project's (``slosh_common.qos``: reliable writers depth 1000, best
effort readers; the echo's reader has depth 1 like the controller's); ``reliable`` makes the
readers reliable too. Modes:

- ``lockstep``: the driver publishes the next state from the reply's callback (a 50 ms
  watchdog resends a lost one and counts it); it reports steps per second.
- ``realtime``: the driver publishes at 1 kHz, sleeping to each deadline in the executor's
  wait; it reports the round trip (reply receipt minus send) and the states never answered.

Both use the EventsExecutor and ``gc.freeze()``, as the project's nodes do.
``bench/bench_controller.py`` runs the same processes beside the project's loops, in the
same invocation, and measures both with the same observer. Alone::

    source env.sh
    python bench/rclpy_baseline.py --mode lockstep --qos reliable --duration 10
    python bench/rclpy_baseline.py --mode realtime --duration 20
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import time

import numpy as np

PERIOD_NS = 1_000_000
WATCHDOG_S = 0.05
QOS_CHOICES = ('project', 'reliable')


def _qos(qos: str, role: str) -> tuple:
    """(writer, reader) profiles of ``role`` for ``qos``."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from slosh_common.qos import STREAM_READER, STREAM_WRITER
    depth = 1 if role == 'echo' else STREAM_READER.depth
    reliability = (ReliabilityPolicy.RELIABLE if qos == 'reliable'
                   else STREAM_READER.reliability)
    reader = QoSProfile(reliability=reliability, history=STREAM_READER.history, depth=depth,
                        durability=STREAM_READER.durability)
    return STREAM_WRITER, reader


def _echo(args: argparse.Namespace) -> int:
    """Answer each JointState with a Float64MultiArray at once."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    rclpy.init()
    node = rclpy.create_node('baseline_echo')
    writer, reader = _qos(args.qos, 'echo')
    reply = Float64MultiArray(data=[0.0, 0.0, 0.0])
    publisher = node.create_publisher(Float64MultiArray, '/effort_controller/commands', writer)

    def on_state(msg: JointState) -> None:
        reply.data = [msg.position[0], msg.position[1], msg.position[2]]
        publisher.publish(reply)

    node.create_subscription(JointState, '/joint_states', on_state, reader)
    executor = EventsExecutor()
    executor.add_node(node)
    gc.collect()
    gc.freeze()
    try:
        while rclpy.ok():  # until the bench stops this process (SIGINT)
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        return 0
    executor.shutdown(timeout_sec=1.0)
    rclpy.try_shutdown()
    return 0


def _driver(args: argparse.Namespace) -> int:
    """Publish states (lockstep or 1 kHz), time the replies, print one JSON line."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    rclpy.init()
    node = rclpy.create_node('baseline_driver')
    writer, reader = _qos(args.qos, 'driver')
    publisher = node.create_publisher(JointState, '/joint_states', writer)
    state = JointState(name=['arm_joint_1', 'arm_joint_2', 'tank_joint'],
                       position=[0.1, 0.2, 0.3], velocity=[0.0, 0.0, 0.0],
                       effort=[0.0, 0.0, 0.0])
    capacity = int((args.duration + args.warm_up) * 1000 * 8) + 10_000
    sent = np.zeros(capacity, dtype=np.int64)
    rtt = np.zeros(capacity, dtype=np.int64)
    counts = {'sent': 0, 'answered': 0, 'resent': 0}
    measuring = False
    last_send = 0

    def publish() -> None:
        nonlocal last_send
        step = counts['sent']
        state.header.stamp.sec, state.header.stamp.nanosec = divmod(step * PERIOD_NS,
                                                                     1_000_000_000)
        state.position[0] = float(step)  # the echo sends it back: which state it answers
        last_send = time.monotonic_ns()
        if step < capacity:
            sent[step] = last_send
        counts['sent'] += 1
        publisher.publish(state)

    answered = np.zeros(capacity, dtype=bool)

    def on_reply(msg: Float64MultiArray) -> None:
        now = time.monotonic_ns()
        step = int(msg.data[0])
        if not 0 <= step < capacity or answered[step]:
            return
        answered[step] = True
        if measuring and step >= first_step and counts['answered'] < capacity:
            rtt[counts['answered']] = now - sent[step]
            counts['answered'] += 1
        if args.mode == 'lockstep' and step == counts['sent'] - 1:
            publish()

    node.create_subscription(Float64MultiArray, '/effort_controller/commands', on_reply, reader)
    executor = EventsExecutor()
    executor.add_node(node)
    gc.collect()
    gc.freeze()
    while publisher.get_subscription_count() == 0 or node.count_publishers(
            '/effort_controller/commands') == 0:
        executor.spin_once(timeout_sec=0.05)
    warm_up_end = time.monotonic() + args.warm_up
    end = warm_up_end + args.duration
    next_deadline = time.monotonic_ns()
    first_step = capacity
    publish()
    while True:
        now = time.monotonic()
        if not measuring and now >= warm_up_end:
            measuring = True
            first_step = counts['sent']
            counts['answered'] = 0
            begin = now
        if now >= end:
            break
        if args.mode == 'lockstep':
            executor.spin_once(timeout_sec=WATCHDOG_S)
            if time.monotonic_ns() - last_send > WATCHDOG_S * 1e9:
                counts['resent'] += 1
                publish()
        else:
            next_deadline += PERIOD_NS
            while (wait := next_deadline - time.monotonic_ns()) > 0:
                executor.spin_once(timeout_sec=wait * 1e-9)
            publish()
    elapsed = time.monotonic() - begin
    steps = counts['sent'] - first_step
    latencies = rtt[:counts['answered']] / 1e3
    p50, p99 = (np.percentile(latencies, [50, 99]) if latencies.size else (np.nan, np.nan))
    print(json.dumps({'mode': args.mode, 'qos': args.qos, 'seconds': elapsed, 'states': steps,
                      'answered': int(counts['answered']), 'resent': counts['resent'],
                      'steps_per_s': steps / elapsed, 'rtt_p50_us': float(p50),
                      'rtt_p99_us': float(p99),
                      'rtt_max_us': float(latencies.max()) if latencies.size else np.nan}),
          flush=True)
    executor.shutdown(timeout_sec=1.0)
    rclpy.try_shutdown()
    return 0


def command(role: str, mode: str, qos: str, duration: float, warm_up: float = 2.0
            ) -> list[str]:
    """Return the command line of one baseline process (for the bench scripts)."""
    return [sys.executable, os.path.abspath(__file__), '--role', role, '--mode', mode,
            '--qos', qos, '--duration', str(duration), '--warm-up', str(warm_up)]


def _standalone(args: argparse.Namespace) -> int:
    """Spawn echo and driver in this environment and print the driver's figures."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if 'ROS_DOMAIN_ID' not in os.environ:
        print('set ROS_DOMAIN_ID (a domain of your own) first', file=sys.stderr)
        return 2
    echo = subprocess.Popen(command('echo', args.mode, args.qos, args.duration),
                            start_new_session=True)
    try:
        driver = subprocess.run(command('driver', args.mode, args.qos, args.duration,
                                        args.warm_up),
                                capture_output=True, text=True, timeout=args.duration + 60)
    finally:
        os.killpg(echo.pid, 2)
        echo.wait(timeout=10)
    print(driver.stdout.strip() or driver.stderr[-2000:])
    return driver.returncode


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    parser.add_argument('--qos', choices=QOS_CHOICES, default='reliable')
    parser.add_argument('--duration', type=float, default=10.0, help='s measured')
    parser.add_argument('--warm-up', type=float, default=2.0, help='s before measuring')
    parser.add_argument('--role', choices=('main', 'driver', 'echo'), default='main',
                        help=argparse.SUPPRESS)
    return parser.parse_args(argv)


if __name__ == '__main__':
    arguments = parse()
    roles = {'main': _standalone, 'driver': _driver, 'echo': _echo}
    sys.exit(roles[arguments.role](arguments))
