"""Benchmark of slosh_controller against a bare rclpy round trip measured in the same run.

1. **Compute** (in this process, no DDS): the law's one compiled call (``ControlCycle``, hold
   and the forward tilt's tabulated path) and the node's whole JointState callback (parse,
   law, checks, command publication; ``~/status`` at its default decimation, and every
   cycle) called directly. Goal (issue 13): p50 <= 20 us, p99 <= 60 us.
2. **Lockstep**: plant (lockstep) + controller (status at its default), closed-loop steps per
   second from the plant's ``/diagnostics``; beside it the bare round trip of
   ``bench/rclpy_baseline.py`` (the next state sent from the reply's callback) with reliable
   readers and with the project's QoS. Goal: >= 0.8x the bare reliable round trip.
3. **Realtime 1 kHz**: plant (realtime) + controller + an observer process subscribed to
   ``/joint_states`` and ``/effort_controller/commands``; then the baseline's driver (1 kHz)
   + echo + the same observer. Latency is measured at the observer: receipt of a command
   minus receipt of the state it answers (the latest state before it). An *unanswered* state
   is one followed by the next state with no command in between. Goals: unanswered <= 0.1 %
   and <= the baseline's + 0.1 %; p99 <= 1.5x the baseline's p99.

Timings move 5x between machines: every verdict is a ratio against the baseline of this
invocation. This prints figures; it is not a test.

Usage::

    source env.sh
    python bench/bench_controller.py                        # 60 s realtime, 10 s lockstep
    python bench/bench_controller.py --duration 10 --lockstep-duration 5
    python bench/bench_controller.py --plant-param realtime_priority:=0   # plant not FIFO
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import rclpy_baseline

GOAL_COMPUTE_P50_US, GOAL_COMPUTE_P99_US = 20.0, 60.0
GOAL_LOCKSTEP_RATIO = 0.8
GOAL_UNANSWERED_PERCENT = 0.1
GOAL_P99_RATIO = 1.5


def _percentiles(values_us: np.ndarray) -> tuple[float, float, float]:
    p50, p99 = np.percentile(values_us, [50, 99])
    return float(p50), float(p99), float(values_us.max())


def _show(values_us: np.ndarray) -> str:
    p50, p99, peak = _percentiles(values_us)
    return f'p50 {p50:.1f} us, p99 {p99:.1f} us, max {peak:.1f} us'


def _compute(cycles: int, results: dict) -> None:
    """Part 1: the law's compiled call and the node's callback, called directly."""
    import gc

    import rclpy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from slosh_controller.closed_loop import forward_tilt
    from slosh_controller.law import ControlCycle
    from slosh_controller.node import ControllerNode
    from slosh_controller.parameters import ControllerSettings
    from slosh_controller.tilt_action import fast_hold_reference, resolve_request
    from slosh_model.description import load_config

    config = load_config()
    scenario = forward_tilt(config)
    q_bar, q_bar_dot = tuple(scenario.q0[:3]), tuple(scenario.q_dot0[:3])
    law = ControlCycle(config.system, ControllerSettings.from_values({}).law_settings())
    request = resolve_request(1, [], [], [], 0.0, 0.0, config=config, default_timeout=30.0)
    references = {'hold': (fast_hold_reference(np.array(q_bar)), 0.0),
                  'forward (tabulated path)': (request.start(np.array(q_bar), config, 1e-3),
                                               request.duration)}
    gc.collect()
    gc.disable()
    for label, (reference, duration) in references.items():
        law.start(reference, 1e-3, duration)
        samples = np.empty(cycles)
        for k in range(cycles + 200):
            begin = time.perf_counter_ns()
            law(q_bar, q_bar_dot, (k % 2000) * 1e-3, 1e-3)
            if k >= 200:
                samples[k - 200] = time.perf_counter_ns() - begin
        print(f'ControlCycle call, {label}: {_show(samples / 1e3)} ({cycles} calls)')

    rclpy.init(args=['--ros-args', '-r', '__node:=bench_controller_compute',
                     '-p', 'autostart:=true'])
    try:
        node = ControllerNode()
        default = node._settings.status_decimation
        msg = JointState(name=['arm_joint_1', 'arm_joint_2', 'tank_joint'])
        msg.position = [q_bar[0], q_bar[1], q_bar[2] - q_bar[0] - q_bar[1]]
        msg.velocity = [q_bar_dot[0], q_bar_dot[1],
                        q_bar_dot[2] - q_bar_dot[0] - q_bar_dot[1]]
        for label, decimation in ((f'~/status every {default} cycles (default)', default),
                                  ('~/status every cycle', 1)):
            node._settings = node._settings.merged({'status_decimation': decimation})
            samples = np.empty(cycles)
            for k in range(cycles + 200):
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
                    (node._cycles + 1) * 1_000_000, 10 ** 9)
                data = serialize_message(msg)  # as the raw subscription hands it over
                begin = time.perf_counter_ns()
                node._on_joint_state(data)
                if k >= 200:
                    samples[k - 200] = time.perf_counter_ns() - begin
            print(f'node callback (hold), {label}: {_show(samples / 1e3)}')
            if decimation == default:
                results['compute'] = _percentiles(samples / 1e3)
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
    seen = [0, 0, 0]
    recording = False
    diagnostics: dict[str, dict[str, str]] = {}
    rclpy.init()
    node = rclpy.create_node('bench_controller_observer')

    def record(kind: int) -> None:
        nonlocal count
        seen[kind] += 1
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
    deadline = time.monotonic() + 60.0
    while seen[1] < 500 or seen[2] < 500:  # both loops running (any pair of processes)
        executor.spin_once(timeout_sec=0.1)
        if time.monotonic() > deadline:
            print(f'observer: no loop within 60 s ({seen[1]} states, {seen[2]} commands)',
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
    if 'slosh_controller' in diagnostics:  # one more diagnostics message: the window's end
        cycles = diagnostics['slosh_controller'].get('cycles')
        deadline = time.monotonic() + 3.0
        while (diagnostics['slosh_controller'].get('cycles') == cycles
               and time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.1)
    np.savez(args.out, times=times[:count], kinds=kinds[:count])
    Path(args.out + '.json').write_text(json.dumps({'start': start, 'end': diagnostics}))
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _latency(times: np.ndarray, kinds: np.ndarray) -> tuple[np.ndarray, int, int, int]:
    """(latencies us, states, unanswered states, extra commands) from the arrival sequence."""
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


def _realtime(args: argparse.Namespace, label: str, loop: list[tuple[str, list[str]]],
              workdir: Path, tools: dict, results: dict) -> None:
    """Run ``loop`` (name, command) processes beside the observer; record the figures."""
    env = tools['env']
    out = str(workdir / f'observer_{label}')
    processes = [tools['ManagedProcess'](command, env=env, log_path=workdir / f'{name}.log',
                                         name=name) for name, command in loop]
    observer = tools['ManagedProcess'](
        [sys.executable, __file__, '--role', 'observer', '--out', out,
         '--duration', str(args.duration)], env=env,
        log_path=workdir / f'observer_{label}.log', name='observer')
    try:
        for process in processes:
            process.start()
        observer.start()
        code = observer.wait(timeout=args.duration + 120.0)
        if code != 0:
            print(f'observer failed ({code}):\n{observer.log_text()}', file=sys.stderr)
            for process in processes:
                print(f'{process.name}:\n{process.log_text()[-2000:]}', file=sys.stderr)
            return
    finally:
        observer.stop()
        for process in reversed(processes):
            process.stop()
    data = np.load(out + '.npz')
    diagnostics = json.loads(Path(out + '.json').read_text())
    latencies, states, lost, extra = _latency(data['times'], data['kinds'])
    unanswered = 100.0 * lost / max(states, 1)
    p50, p99, peak = _percentiles(latencies) if latencies.size else (np.inf,) * 3
    results[f'realtime {label}'] = {'unanswered': unanswered, 'p50': p50, 'p99': p99}
    print(f'realtime 1 kHz, {label}, {args.duration:g} s: {states} states, {latencies.size} '
          f'answered, {lost} unanswered ({unanswered:.3f} %), {extra} extra commands; state '
          f'-> command at the observer p50 {p50:.0f} us, p99 {p99:.0f} us, max {peak:.0f} us')

    def counted(node: str, key: str) -> int:
        """Return what ``node``'s diagnostics counter ``key`` counted in the window."""
        return (int(diagnostics['end'][node].get(key, 0))
                - int(diagnostics['start'].get(node, {}).get(key, 0)))

    ctl = diagnostics['end'].get('slosh_controller')
    if ctl:
        print(f"  controller: own cycle p50 {ctl.get('cycle_p50_us')} us, p99 "
              f"{ctl.get('cycle_p99_us')} us, max {ctl.get('cycle_max_us')} us; in the window "
              f"{counted('slosh_controller', 'skipped_states')} skipped states, "
              f"{counted('slosh_controller', 'late_answers')} late answers, "
              f"{counted('slosh_controller', 'rejected_states')} rejected")
    plant = diagnostics['end'].get('slosh_plant_sim')
    if plant:
        steps, accepted, late, missed = (
            counted('slosh_plant_sim', key)
            for key in ('steps', 'accepted_commands', 'late_periods', 'missed_periods'))
        print(f'  plant: {steps} steps, {accepted} commands accepted, {late} late and '
              f"{missed} missed periods, scheduling {plant.get('scheduling')}")


def _baseline_lockstep(args: argparse.Namespace, qos: str, workdir: Path, tools: dict,
                       results: dict) -> None:
    env = tools['env']
    echo = tools['ManagedProcess'](
        rclpy_baseline.command('echo', 'lockstep', qos, args.lockstep_duration), env=env,
        log_path=workdir / f'baseline_echo_{qos}.log', name='baseline echo')
    driver = tools['ManagedProcess'](
        rclpy_baseline.command('driver', 'lockstep', qos, args.lockstep_duration), env=env,
        log_path=workdir / f'baseline_driver_{qos}.log', name='baseline driver')
    try:
        echo.start()
        driver.start()
        driver.wait(timeout=args.lockstep_duration + 60.0)
    finally:
        driver.stop()
        echo.stop()
    lines = [line for line in driver.log_text().splitlines() if line.startswith('{')]
    if not lines:
        print(f'baseline lockstep ({qos}) failed:\n{driver.log_text()[-2000:]}',
              file=sys.stderr)
        return
    figures = json.loads(lines[-1])
    results[f'baseline lockstep {qos}'] = figures['steps_per_s']
    print(f"bare rclpy lockstep round trip, {qos} QoS: {figures['steps_per_s']:.0f} steps/s "
          f"({figures['resent']} resent after {rclpy_baseline.WATCHDOG_S * 1e3:.0f} ms)")


def _plant_params(args: argparse.Namespace) -> list[str]:
    """``-p`` arguments of the plant from ``--plant-param``."""
    return [a for p in args.plant_param for a in ('-p', p)]


def _controller_params(args: argparse.Namespace) -> list[str]:
    """``-p`` arguments of the controller (``--executor``, ``--controller-param``, ...).

    ``autostart``: the controller commands from its first state, as a bench needs.
    """
    params = ['autostart:=true', f'executor:={args.executor}', *args.controller_param]
    if args.status_decimation is not None:
        params.append(f'status_decimation:={args.status_decimation}')
    return [a for p in params for a in ('-p', p)]


def _lockstep(args: argparse.Namespace, workdir: Path, tools: dict, results: dict,
              label: str = 'lockstep', attached: Sequence[tuple[str, list[str]]] = ()) -> None:
    """Measure the lockstep loop's steps per second as ``results[label]``.

    ``attached``: (name, command) of processes started beside the plant and the controller
    (``bench/bench_pour_loop.py``: a /clock reader, the pour's recorder). The plant's last
    diagnostics go to ``results[label + ' plant']``.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor

    env = tools['env']
    plant = tools['ManagedProcess'](
        [tools['plant'], '--ros-args', '-p', 'clock_mode:=lockstep', *_plant_params(args)],
        env=env, log_path=workdir / 'plant_lockstep.log', name='plant')
    controller = tools['ManagedProcess'](
        [tools['controller'], '--ros-args', '-p', 'state_timeout:=1.0',
         *_controller_params(args)], env=env,
        log_path=workdir / 'controller_lockstep.log', name='controller')
    readers = [tools['ManagedProcess'](command, env=env, log_path=workdir / f'{name}.log',
                                       name=name) for name, command in attached]
    samples: list[tuple[float, int]] = []
    context = Context()
    rclpy.init(context=context, domain_id=int(env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('bench_controller_lockstep', context=context)

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == 'slosh_plant_sim':
                values = {kv.key: kv.value for kv in status.values}
                samples.append((time.monotonic(), int(values['steps'])))
                results[f'{label} plant'] = values

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    try:
        plant.start()
        controller.start()
        for reader in readers:
            reader.start()
        deadline = time.monotonic() + 60.0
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
        results[label] = rate
        beside = ''.join(f' + {name}' for name, _ in attached)
        print(f'{label} closed loop (plant + controller{beside}, status '
              f'{args.status_decimation or "default"}): {rate:.0f} steps/s over '
              f'{window[-1][0] - window[0][0]:.1f} s')
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        context.try_shutdown()
        for reader in readers:
            reader.stop()
        controller.stop()
        plant.stop()


def _verdict(met: bool) -> str:
    return 'meets' if met else 'MISSES'


def _summary(results: dict) -> None:
    """Print each goal of issue 13 with its figure, its baseline and the ratio."""
    print('== goals (ratios against the baseline of this run)')
    if 'compute' in results:
        p50, p99, _ = results['compute']
        print(f'compute alone: p50 {p50:.1f} us (goal <= {GOAL_COMPUTE_P50_US:g}), p99 '
              f'{p99:.1f} us (goal <= {GOAL_COMPUTE_P99_US:g}) -> '
              f'{_verdict(p50 <= GOAL_COMPUTE_P50_US and p99 <= GOAL_COMPUTE_P99_US)}')
    if 'lockstep' in results and 'baseline lockstep reliable' in results:
        ratio = results['lockstep'] / results['baseline lockstep reliable']
        print(f"lockstep: {results['lockstep']:.0f} steps/s = {ratio:.2f}x the bare reliable "
              f"round trip ({results['baseline lockstep reliable']:.0f} steps/s; goal >= "
              f'{GOAL_LOCKSTEP_RATIO:g}x) -> {_verdict(ratio >= GOAL_LOCKSTEP_RATIO)}')
    ours, bare = results.get('realtime slosh'), results.get('realtime baseline')
    if ours and bare:
        loss_ok = (ours['unanswered'] <= GOAL_UNANSWERED_PERCENT
                   and ours['unanswered'] <= bare['unanswered'] + GOAL_UNANSWERED_PERCENT)
        ratio = ours['p99'] / bare['p99']
        print(f"realtime unanswered: {ours['unanswered']:.3f} % (baseline "
              f"{bare['unanswered']:.3f} %; goal <= {GOAL_UNANSWERED_PERCENT:g} % and <= "
              f'baseline + {GOAL_UNANSWERED_PERCENT:g} %) -> {_verdict(loss_ok)}')
        print(f"realtime p99: {ours['p99']:.0f} us = {ratio:.2f}x the baseline's "
              f"{bare['p99']:.0f} us (goal <= {GOAL_P99_RATIO:g}x) -> "
              f'{_verdict(ratio <= GOAL_P99_RATIO)}')


@contextlib.contextmanager
def loop_session(prefix: str) -> Iterator[tuple[dict, Path]]:
    """Reserve a ROS domain and a work directory for a loop, with the nodes' scripts.

    Yields ``(tools, workdir)``, ``tools`` as the loops read them (``env``,
    ``ManagedProcess``, ``plant``, ``controller``); afterwards the domain is released and its
    Fast DDS files removed. Exits with a message when the console scripts are not on PATH.
    """
    from slosh_common.processes import (
        ManagedProcess,
        allocate_domain_id,
        cleanup_fastdds_shm,
        release_domain_id,
        ros_environment,
    )

    plant, controller = shutil.which('slosh-plant-sim'), shutil.which('slosh-controller')
    if plant is None or controller is None:
        raise SystemExit('slosh-plant-sim / slosh-controller not on PATH: `make setup`, '
                         '`source env.sh`')
    domain = allocate_domain_id()
    started = time.time()
    workdir = Path(tempfile.mkdtemp(prefix=prefix))
    tools = {'env': ros_environment(domain, log_dir=workdir / 'ros_log'),
             'ManagedProcess': ManagedProcess, 'plant': plant, 'controller': controller}
    try:
        yield tools, workdir
    finally:
        release_domain_id(domain)
        cleanup_fastdds_shm([domain], since=started, min_age=0.0)
    print(f'(domain {domain}, logs in {workdir})')


def _main(args: argparse.Namespace) -> int:
    results: dict = {}
    if args.cycles > 0:
        print(f'== compute per cycle ({args.cycles} cycles)')
        _compute(args.cycles, results)
    with loop_session('bench_controller_') as (tools, workdir):
        plant, controller = tools['plant'], tools['controller']
        if args.lockstep_duration > 0:
            print('== lockstep')
            for qos in rclpy_baseline.QOS_CHOICES:
                _baseline_lockstep(args, qos, workdir, tools, results)
            _lockstep(args, workdir, tools, results)
        if args.duration > 0:
            print('== realtime 1 kHz')
            long = args.duration + 180.0  # the observer ends the window; stopped after it
            _realtime(args, 'baseline', [
                ('baseline echo', rclpy_baseline.command('echo', 'realtime', 'project', long)),
                ('baseline driver', rclpy_baseline.command('driver', 'realtime', 'project',
                                                           long))], workdir, tools, results)
            _realtime(args, 'slosh', [
                ('plant', [plant, '--ros-args', '-p', 'clock_mode:=realtime',
                           *_plant_params(args)]),
                ('controller', [controller, '--ros-args', *_controller_params(args)])],
                workdir, tools, results)
        _summary(results)
    return 0


def _parse(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0,
                        help='s of realtime measurement, each loop (default 60; 0: skip)')
    parser.add_argument('--executor', default='events', choices=['events', 'multi_threaded'],
                        help="the controller's executor (default events)")
    parser.add_argument('--status-decimation', type=int, default=None,
                        help="the controller's status_decimation (default: the node's)")
    parser.add_argument('--lockstep-duration', type=float, default=10.0,
                        help='s of lockstep measurement, each loop (0: skip)')
    parser.add_argument('--plant-param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a parameter of the plant, both loops (repeatable)')
    parser.add_argument('--controller-param', action='append', default=[],
                        metavar='NAME:=VALUE',
                        help='a parameter of the controller, both loops (repeatable)')
    parser.add_argument('--cycles', type=int, default=5000,
                        help='calls per compute figure (0: skip)')
    parser.add_argument('--role', default='main', choices=['main', 'observer'],
                        help=argparse.SUPPRESS)
    parser.add_argument('--out', help=argparse.SUPPRESS)
    return parser.parse_args(argv)


if __name__ == '__main__':
    arguments = _parse()
    sys.exit(_observer(arguments) if arguments.role == 'observer' else _main(arguments))
