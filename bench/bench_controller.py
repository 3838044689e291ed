"""Benchmark of slosh_controller: compute per cycle, realtime latency, lockstep speed.

1. **Compute** (in this process, no DDS): ``TiltLaw.update`` on one state (hold and the
   forward tilt's tabulated path), and the node's whole JointState callback (parse, law,
   checks, command + status publication) called directly.
2. **Realtime**: ``slosh-plant-sim`` (realtime, 1 kHz) + ``slosh-controller`` + an observer
   process subscribed to ``/joint_states`` and ``/effort_controller/commands``. Latency is
   measured at the observer: receipt time of a command minus receipt time of the state it
   answers (the latest state received before it; both arrive over the same loopback, so the
   observer's own delivery delay cancels to first order). A *lost cycle* is a state followed
   by the next state with no command in between. The plant exposes no command latency, so the
   observer's figure is the one reported; the controller's own cycle cost comes from its
   ``/diagnostics``. Run once per executor (``--executors``).
3. **Lockstep**: plant (lockstep) + controller; closed-loop steps per second from the plant's
   ``/diagnostics`` step counter over ``--lockstep-duration`` s.

Goals (issue 4): state -> command p99 <= 0.5 ms with 0 lost; lockstep >= 10,000 steps/s.
This prints figures; it is not a test.

Usage::

    source env.sh
    python bench/bench_controller.py                     # 60 s realtime per executor
    python bench/bench_controller.py --duration 10 --executors events
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

GOAL_P99_MS = 0.5
GOAL_LOCKSTEP = 10_000


def _percentiles(values_us: np.ndarray) -> str:
    p50, p99 = np.percentile(values_us, [50, 99])
    return f'p50 {p50:.1f} us, p99 {p99:.1f} us, max {values_us.max():.1f} us'


def _compute(cycles: int) -> None:
    """Part 1: the law alone and the node's callback, called directly."""
    import gc

    import rclpy
    from sensor_msgs.msg import JointState

    from slosh_controller.closed_loop import forward_tilt
    from slosh_controller.law import LawSettings, PidGains, TiltLaw
    from slosh_controller.node import ControllerNode
    from slosh_controller.tilt_action import fast_hold_reference, resolve_request
    from slosh_model.parameters import load_config

    config = load_config()
    scenario = forward_tilt(config)
    q_bar, q_bar_dot = scenario.q0[:3], scenario.q_dot0[:3]
    law = TiltLaw(config.system, LawSettings(gains=PidGains.from_paper(
        *config.design.paper_gains)))
    request = resolve_request(1, [], [], [], 0.0, 0.0, config=config, default_timeout=30.0)
    references = {'hold': fast_hold_reference(q_bar),
                  'forward (tabulated path)': request.start(q_bar, config, 1e-3)}
    gc.collect()
    gc.disable()
    for label, reference in references.items():
        for k in range(200):
            law.update(k * 1e-3, 1e-3, q_bar, q_bar_dot, reference)
        samples = np.empty(cycles)
        for k in range(cycles):
            begin = time.perf_counter_ns()
            law.update((k % 2000) * 1e-3, 1e-3, q_bar, q_bar_dot, reference)
            samples[k] = time.perf_counter_ns() - begin
        print(f'law.update, {label}: {_percentiles(samples / 1e3)} ({cycles} calls)')

    rclpy.init(args=['--ros-args', '-r', '__node:=bench_controller_compute'])
    try:
        node = ControllerNode()
        msg = JointState(name=['arm_joint_1', 'arm_joint_2', 'tank_joint'])
        theta = [q_bar[0], q_bar[1], q_bar[2] - q_bar[0] - q_bar[1]]
        rate = [q_bar_dot[0], q_bar_dot[1], q_bar_dot[2] - q_bar_dot[0] - q_bar_dot[1]]
        msg.position, msg.velocity = theta, rate
        for label, decimation in (('with ~/status every cycle', 1),
                                  ('without ~/status', 10 ** 6)):
            node._settings = node._settings.merged({'status_decimation': decimation})
            samples = np.empty(cycles)
            for k in range(cycles + 200):
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
                    (node._cycles + 1) * 1_000_000 + 10 ** 9 * (decimation > 1), 10 ** 9)
                begin = time.perf_counter_ns()
                node._on_joint_state(msg)
                if k >= 200:
                    samples[k - 200] = time.perf_counter_ns() - begin
            print(f'node callback (hold), {label}: {_percentiles(samples / 1e3)}')
        node.destroy_node()
    finally:
        gc.enable()
        rclpy.try_shutdown()


def _observer(args: argparse.Namespace) -> int:
    """Child process: receipt times of states and commands in arrival order; diagnostics."""
    import gc

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    capacity = int(args.duration * 2500) + 10000
    times = np.zeros(capacity, dtype=np.int64)
    kinds = np.zeros(capacity, dtype=np.int8)  # 1 state, 2 command
    count = 0
    recording = False
    diagnostics: dict[str, dict[str, str]] = {}
    rclpy.init()
    node = rclpy.create_node('bench_controller_observer')

    def record(kind: int) -> None:
        nonlocal count
        if recording and count < capacity:
            times[count] = time.monotonic_ns()
            kinds[count] = kind
            count += 1

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            diagnostics[status.hardware_id] = {kv.key: kv.value for kv in status.values}

    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    node.create_subscription(JointState, '/joint_states', lambda m: record(1), qos)
    node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                             lambda m: record(2), qos)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    executor = EventsExecutor()
    executor.add_node(node)
    gc.collect()
    gc.freeze()
    deadline = time.monotonic() + 40.0
    while ('slosh_controller' not in diagnostics or 'slosh_plant_sim' not in diagnostics
           or diagnostics['slosh_controller'].get('state_stale') != 'False'):
        executor.spin_once(timeout_sec=0.1)
        if time.monotonic() > deadline:
            print(f'observer: controller not running within 40 s: {diagnostics}',
                  file=sys.stderr)
            return 1
    warm_end = time.monotonic() + 2.0  # let both loops settle after start-up
    while time.monotonic() < warm_end:
        executor.spin_once(timeout_sec=0.1)
    start = {key: dict(value) for key, value in diagnostics.items()}
    recording = True
    end = time.monotonic() + args.duration
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.1)
    recording = False
    seen = diagnostics['slosh_controller'].get('cycles')
    deadline = time.monotonic() + 3.0
    while diagnostics['slosh_controller'].get('cycles') == seen and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    np.savez(args.out, times=times[:count], kinds=kinds[:count])
    Path(args.out + '.json').write_text(json.dumps({'start': start, 'end': diagnostics}))
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _latency(times: np.ndarray, kinds: np.ndarray) -> tuple[np.ndarray, int, int, int]:
    """(latencies us, states, lost cycles, extra commands) from the arrival sequence."""
    latencies = []
    states = lost = extra = 0
    last_state = None
    answered = True
    for t, kind in zip(times.tolist(), kinds.tolist()):
        if kind == 1:
            states += 1
            if last_state is not None and not answered:
                lost += 1
            last_state, answered = t, False
        elif last_state is not None:
            if answered:
                extra += 1
            else:
                latencies.append((t - last_state) / 1e3)
                answered = True
    return np.array(latencies), states, lost, extra


def _realtime(args: argparse.Namespace, executor: str, workdir: Path, tools: dict) -> None:
    env = tools['env']
    out = str(workdir / f'observer_{executor}')
    plant = tools['ManagedProcess'](
        [tools['plant'], '--ros-args', '-p', 'clock_mode:=realtime'], env=env,
        log_path=workdir / f'plant_{executor}.log', name='plant')
    controller = tools['ManagedProcess'](
        [tools['controller'], '--ros-args', '-p', f'executor:={executor}',
         '-p', f'status_decimation:={args.status_decimation}'], env=env,
        log_path=workdir / f'controller_{executor}.log', name='controller')
    observer = tools['ManagedProcess'](
        [sys.executable, __file__, '--role', 'observer', '--out', out,
         '--duration', str(args.duration)], env=env,
        log_path=workdir / f'observer_{executor}.log', name='observer')
    try:
        plant.start()
        controller.start()
        observer.start()
        code = observer.wait(timeout=args.duration + 90.0)
        if code != 0:
            print(f'observer failed ({code}):\n{observer.log_text()}\n'
                  f'{controller.log_text()[-2000:]}', file=sys.stderr)
            return
    finally:
        observer.stop()
        controller.stop()
        plant.stop()
    data = np.load(out + '.npz')
    diagnostics = json.loads(Path(out + '.json').read_text())
    latencies, states, lost, extra = _latency(data['times'], data['kinds'])
    p99 = np.percentile(latencies, 99) / 1e3 if latencies.size else float('inf')
    verdict = 'meets' if p99 <= GOAL_P99_MS and lost == 0 else 'MISSES'
    print(f'realtime, executor={executor}, status every {args.status_decimation} cycle(s), '
          f'{args.duration:g} s: {states} states, {latencies.size} answered, {lost} lost '
          f'cycles, {extra} extra commands')
    if latencies.size:
        print(f'  state -> command at the observer: {_percentiles(latencies)} -> {verdict} '
              f'the goal (p99 <= {GOAL_P99_MS} ms, 0 lost)')
    ctl = diagnostics['end'].get('slosh_controller', {})
    plant_end = diagnostics['end'].get('slosh_plant_sim', {})
    plant_start = diagnostics['start'].get('slosh_plant_sim', {})
    print(f"  controller's own cycle cost (last {min(int(ctl.get('cycles', 0)), 4096)} "
          f"cycles): p50 {ctl.get('cycle_p50_us')} us, p99 {ctl.get('cycle_p99_us')} us, "
          f"max {ctl.get('cycle_max_us')} us; rejected states {ctl.get('rejected_states')}")

    def delta(key: str) -> int:
        return int(plant_end.get(key, 0)) - int(plant_start.get(key, 0))

    print(f"  plant: {delta('steps')} steps, {delta('accepted_commands')} commands accepted, "
          f"{delta('late_periods')} late and {delta('missed_periods')} missed periods, "
          f"{delta('brake_engagements')} brake engagements, scheduling "
          f"{plant_end.get('scheduling')}")


def _lockstep(args: argparse.Namespace, workdir: Path, tools: dict) -> None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental import EventsExecutor

    env = tools['env']
    plant = tools['ManagedProcess'](
        [tools['plant'], '--ros-args', '-p', 'clock_mode:=lockstep'], env=env,
        log_path=workdir / 'plant_lockstep.log', name='plant')
    controller = tools['ManagedProcess'](
        [tools['controller'], '--ros-args', '-p', f'status_decimation:={args.status_decimation}',
         '-p', 'state_timeout:=1.0'], env=env,
        log_path=workdir / 'controller_lockstep.log', name='controller')
    samples: list[tuple[float, int]] = []
    from rclpy.context import Context
    context = Context()
    rclpy.init(context=context, domain_id=int(env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('bench_controller_lockstep', context=context)

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == 'slosh_plant_sim':
                values = {kv.key: kv.value for kv in status.values}
                samples.append((time.monotonic(), int(values['steps'])))

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    try:
        plant.start()
        controller.start()
        deadline = time.monotonic() + 40.0
        while (len(samples) < 2 or samples[-1][1] - samples[-2][1] < 100) and \
                time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        begin = len(samples)
        end = time.monotonic() + args.lockstep_duration
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        window = samples[begin - 1:]
        if len(window) < 2:
            print('lockstep: no progress', file=sys.stderr)
            return
        rate = (window[-1][1] - window[0][1]) / (window[-1][0] - window[0][0])
        verdict = 'meets' if rate >= GOAL_LOCKSTEP else 'MISSES'
        print(f'lockstep closed loop (plant + controller, status every '
              f'{args.status_decimation}): {rate:.0f} steps/s over '
              f'{window[-1][0] - window[0][0]:.1f} s -> {verdict} the goal '
              f'(>= {GOAL_LOCKSTEP} steps/s)')
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        context.try_shutdown()
        controller.stop()
        plant.stop()


def _main(args: argparse.Namespace) -> int:
    from slosh_testing.processes import (
        ManagedProcess,
        allocate_domain_id,
        cleanup_fastdds_shm,
        release_domain_id,
        ros_environment,
    )

    plant, controller = shutil.which('slosh-plant-sim'), shutil.which('slosh-controller')
    if plant is None or controller is None:
        print('slosh-plant-sim / slosh-controller not on PATH: `make setup`, `source env.sh`',
              file=sys.stderr)
        return 1
    print(f'== compute per cycle ({args.cycles} cycles)')
    _compute(args.cycles)
    domain = allocate_domain_id()
    started = time.time()
    workdir = Path(tempfile.mkdtemp(prefix='bench_controller_'))
    tools = {'env': ros_environment(domain, log_dir=workdir / 'ros_log'),
             'ManagedProcess': ManagedProcess, 'plant': plant, 'controller': controller}
    try:
        for executor in args.executors:
            print(f'== realtime 1 kHz, executor {executor}')
            _realtime(args, executor, workdir, tools)
        if args.lockstep_duration > 0:
            print('== lockstep')
            _lockstep(args, workdir, tools)
    finally:
        release_domain_id(domain)
        cleanup_fastdds_shm([domain], since=started, min_age=0.0)
    print(f'(domain {domain}, logs in {workdir})')
    return 0


def _parse(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0,
                        help='s of realtime measurement per executor (default 60)')
    parser.add_argument('--executors', nargs='+', default=['events', 'multi_threaded'],
                        choices=['events', 'multi_threaded'])
    parser.add_argument('--status-decimation', type=int, default=1,
                        help='controller status_decimation (default 1: every cycle)')
    parser.add_argument('--lockstep-duration', type=float, default=10.0,
                        help='s of lockstep measurement (0: skip)')
    parser.add_argument('--cycles', type=int, default=5000, help='calls per compute figure')
    parser.add_argument('--role', default='main', choices=['main', 'observer'],
                        help=argparse.SUPPRESS)
    parser.add_argument('--out', help=argparse.SUPPRESS)
    return parser.parse_args(argv)


if __name__ == '__main__':
    arguments = _parse()
    sys.exit(_observer(arguments) if arguments.role == 'observer' else _main(arguments))
