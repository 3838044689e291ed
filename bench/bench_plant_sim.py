"""Benchmark of slosh_plant_sim's loops, each beside a bare rclpy baseline from the same run.

Realtime (issue 13's plant figures): period p50/p99/max, late and missed periods of

1. a **bare baseline**: a plain rclpy node publishing JointState at 1 kHz with the plant's
   own loop (``slosh_plant_sim.realtime``: absolute deadlines, callbacks in the executor's
   wait, sleep to the deadline, same QoS, same GC policy), no model;
2. the **plant** (``slosh-plant-sim``, realtime mode);

measured one after the other for ``--duration`` s each, both answered by the same subscriber
process (a gravity-compensating command per state, as a controller would), so the plant
carries its real load. Figures come from the publisher's own loop statistics (from
/diagnostics, over the measurement window) and from the subscriber's receipt times; the
ratios plant/baseline read the same on a slower machine.

Lockstep (``--lockstep-duration``, 0 = skip): the plant steps only when the subscriber
answers; prints steps/s and the plant's own per-step cost of publishing /joint_states and
/clock.

Step cost (``--step-cost-steps``, 0 = skip; no ROS): the compiled RK4 step of today's
8-state ``dynamics.plant_step`` (the baseline) beside the 9-state ``volume_plant_step`` (the
volume as a state, issue 15) and ``PlantSimulator.step`` upright, pouring and braked, as
ratios to the baseline of the same run.

Goals (issue 13): plant period p99 <= 1.05 ms, max <= 2 ms when nothing else runs. This prints
figures; it is not a test. Every process runs on loopback in its own ROS domain; processes
and Fast DDS shm files are cleaned up.

Usage::

    source env.sh
    python bench/bench_plant_sim.py                              # 60 s each + 10 s lockstep
    python bench/bench_plant_sim.py --duration 10 --plant-param realtime_priority:=10
    python bench/bench_plant_sim.py --duration 0                 # the step cost alone
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

GOAL_P99_MS = 1.05
GOAL_MAX_MS = 2.0
BASELINE_ID = 'bench_baseline'
PLANT_ID = 'slosh_plant_sim'


def _baseline_publisher(args: argparse.Namespace) -> int:
    """Child process: a bare 1 kHz JointState publisher on the plant's loop, no model."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from slosh_common.gc_policy import GcPolicy
    from slosh_common.qos import STREAM_READER, STREAM_WRITER
    from slosh_common.scheduling import set_fifo_priority
    from slosh_common.spin import SPIN_TIMEOUT, run_nodes, spinning
    from slosh_plant_sim.loop_stats import LoopStats
    from slosh_plant_sim.messages import diagnostic_array, split_time
    from slosh_plant_sim.node import SPIN_MARGIN_NS
    from slosh_plant_sim.realtime import (
        DeadlineSchedule,
        run_deadline_loop,
        set_timer_slack,
    )

    period_ns = round(1e9 / args.rate)
    stats = LoopStats(period_ns)
    policy = GcPolicy.manual(1.0)
    state = {'steps': 0, 'next_diagnostics': 0, 'scheduling': 'normal'}

    def make_nodes() -> list:
        node = rclpy.create_node(BASELINE_ID)
        node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                 lambda msg: None, STREAM_READER)
        state['joint_pub'] = node.create_publisher(JointState, '/joint_states', STREAM_WRITER)
        state['diagnostics_pub'] = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        msg = JointState(name=['arm_joint_1', 'arm_joint_2', 'tank_joint'])
        state['msg'], state['node'] = msg, node
        return [node]

    def tick(now: int, deadline: int, skipped: int) -> None:
        if skipped:
            stats.record_skip(skipped)
        stats.record_publication(now, deadline)
        msg = state['msg']
        steps = state['steps']
        msg.header.stamp.sec, msg.header.stamp.nanosec = split_time(steps / args.rate)
        position = np.full(3, 0.001 * (steps % 1000))
        msg.position = position.tolist()
        msg.velocity = position.tolist()
        msg.effort = position.tolist()
        state['joint_pub'].publish(msg)
        state['steps'] = steps + 1
        policy.after_cycle()
        if now >= state['next_diagnostics']:
            state['next_diagnostics'] = now + 500_000_000
            values = {'scheduling': state['scheduling'], 'steps': str(steps),
                      'late_periods': str(stats.late_periods),
                      'missed_periods': str(stats.missed_periods)}
            for label, histogram in (('period', stats.period), ('lateness', stats.lateness)):
                summary = histogram.summary()
                values[f'{label}_count'] = str(summary.count)
                for key in ('p50', 'p99', 'max'):
                    values[f'{label}_{key}_us'] = f'{getattr(summary, key):.1f}'
            state['diagnostics_pub'].publish(diagnostic_array(
                BASELINE_ID, values, DiagnosticStatus.OK, 'running',
                state['node'].get_clock().now().to_msg()))

    def spin(executor, nodes) -> None:
        set_timer_slack(1000)
        state['scheduling'], _ = set_fifo_priority(args.priority)
        schedule = DeadlineSchedule(period_ns, time.monotonic_ns(),
                                    spin_margin_ns=SPIN_MARGIN_NS, max_catch_up_ns=100_000_000)
        run_deadline_loop(schedule, lambda timeout: executor.spin_once(timeout), tick,
                          spinning, longest_spin_ns=round(SPIN_TIMEOUT * 1e9))

    return run_nodes(make_nodes, [], spin=spin, gc_policy=policy)


def _subscriber(args: argparse.Namespace) -> int:
    """Child process: record receipt times and stamps, answer states, keep the diagnostics."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from slosh_common.gc_policy import GcPolicy
    from slosh_model import dynamics, joint_space
    from slosh_model.description import load_config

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
        theta = msg.position
        q = np.array([theta[0], theta[1], theta[0] + theta[1] + theta[2], 0.0])
        command.data = joint_space.motor_torques(dynamics.gravity_vector(q, system)[:3]).tolist()
        command_pub.publish(command)

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == args.hardware_id:
                diagnostics.clear()
                diagnostics.update({kv.key: kv.value for kv in status.values})

    node.create_subscription(JointState, '/joint_states', on_state,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    if args.lockstep:  # as the pour's recorder does
        node.create_subscription(Clock, '/clock', lambda msg: None,
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    executor = EventsExecutor()
    executor.add_node(node)
    GcPolicy.automatic().start()
    # Wait for the first state and a diagnostics message (discovery), then measure.
    deadline = time.monotonic() + 60.0
    while (count == 0 or not diagnostics) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    if count == 0 or not diagnostics:
        print('subscriber: no /joint_states or /diagnostics within 60 s', file=sys.stderr)
        return 1
    for _ in range(2):  # settle: skip start-up, then take a fresh diagnostics message
        seen = diagnostics.get('steps')
        while diagnostics.get('steps') == seen:
            executor.spin_once(timeout_sec=0.1)
    begin_count, at_start, start_wall = count, dict(diagnostics), time.monotonic()
    end = start_wall + args.duration
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.1)
    stop_count = count
    seen = diagnostics.get('steps')
    while diagnostics.get('steps') == seen and time.monotonic() < end + 3.0:
        executor.spin_once(timeout_sec=0.1)
    np.savez(args.out, receipt=receipt[begin_count:stop_count],
             stamps=stamps[begin_count:stop_count])
    Path(args.out + '.json').write_text(json.dumps({
        'start': at_start, 'end': diagnostics, 'wall': time.monotonic() - start_wall}))
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _run(label: str, publisher: list[str], hardware_id: str, args: argparse.Namespace,
         duration: float, lockstep: bool = False) -> dict:
    """Run ``publisher`` and the answering subscriber in a fresh domain; return the data."""
    from slosh_common.processes import (
        ManagedProcess,
        allocate_domain_id,
        cleanup_fastdds_shm,
        release_domain_id,
        ros_environment,
    )

    domain = allocate_domain_id()
    started = time.time()
    workdir = Path(tempfile.mkdtemp(prefix='bench_plant_sim_'))
    env = ros_environment(domain, log_dir=workdir / 'ros_log')
    out = str(workdir / 'subscriber')
    source = ManagedProcess(publisher, env=env, log_path=workdir / 'publisher.log', name=label)
    subscriber = ManagedProcess(
        [sys.executable, __file__, '--role', 'subscriber', '--out', out, '--duration',
         str(duration), '--rate', str(args.rate), '--hardware-id', hardware_id]
        + (['--lockstep'] if lockstep else []),
        env=env, log_path=workdir / 'subscriber.log', name='subscriber')
    cpu: list[tuple[float, float]] = []  # (wall s, CPU s of the publisher)
    try:
        source.start()
        subscriber.start()
        give_up = time.monotonic() + duration + 120.0
        while (code := subscriber.wait(timeout=0.5)) is None and time.monotonic() < give_up:
            cpu.append((time.monotonic(), _cpu_seconds(source.pid)))
        if code != 0:
            raise RuntimeError(f'{label}: subscriber failed ({code}):\n'
                               f'{subscriber.log_text()}\n{source.log_text()[-3000:]}')
    finally:
        subscriber.stop()
        source.stop()
        release_domain_id(domain)
        cleanup_fastdds_shm([domain], since=started, min_age=0.0)
    data = dict(np.load(out + '.npz'))
    data.update(json.loads(Path(out + '.json').read_text()))
    window = [(t, c) for t, c in cpu if t >= cpu[-1][0] - duration] if cpu else []
    data['cpu'] = ((window[-1][1] - window[0][1]) / (window[-1][0] - window[0][0])
                   if len(window) > 1 else float('nan'))
    shutil.rmtree(workdir, ignore_errors=True)
    return data


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of ``pid`` so far, s (NaN once it is gone)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return float('nan')
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _loop_figures(data: dict) -> dict:
    """Return the publisher's loop figures (ms) and counts over the measurement window."""
    end, start = data['end'], data['start']

    def delta(key: str) -> int:
        return int(end.get(key, 0)) - int(start.get(key, 0))

    receipt_ms = np.diff(data['receipt']) * 1e-6
    stamp_steps = np.diff(data['stamps'])
    return {
        'scheduling': end.get('scheduling', '?'), 'cpu': data['cpu'],
        'p50': float(end['period_p50_us']) / 1e3, 'p99': float(end['period_p99_us']) / 1e3,
        'max': float(end['period_max_us']) / 1e3,
        'step_p50': float(end.get('step_cost_p50_us', 'nan')),
        'step_p99': float(end.get('step_cost_p99_us', 'nan')),
        'late': delta('late_periods'), 'missed': delta('missed_periods'),
        'periods': delta('period_count'),
        'receipt_p99': float(np.percentile(receipt_ms, 99)) if receipt_ms.size else np.nan,
        'receipt_max': float(receipt_ms.max()) if receipt_ms.size else np.nan,
        'lost': int(np.sum(np.maximum(stamp_steps // max(1, int(np.median(stamp_steps))) - 1,
                                      0))) if stamp_steps.size else 0,
    }


def _print_realtime(baseline: dict, plant: dict, args: argparse.Namespace) -> None:
    print(f'realtime {args.rate:g} Hz, {args.duration:g} s each, answered by one subscriber '
          f'process; loop figures from the publisher (histograms from start-up, counters '
          'over the window)')
    header = (f"{'':<10}{'scheduling':<14}{'p50 ms':>8}{'p99 ms':>8}{'max ms':>8}{'late':>7}"
              f"{'missed':>7}{'periods':>9}{'CPU':>6}   {'subscriber p99/max ms':<22}"
              f"{'lost':>5}")
    print(header)
    for label, f in (('baseline', baseline), ('plant', plant)):
        print(f"{label:<10}{f['scheduling']:<14}{f['p50']:>8.3f}{f['p99']:>8.3f}"
              f"{f['max']:>8.3f}{f['late']:>7}{f['missed']:>7}{f['periods']:>9}"
              f"{f['cpu']:>6.0%}   "
              f"{f['receipt_p99']:>8.3f} / {f['receipt_max']:<11.3f}{f['lost']:>5}")
    print(f"plant step cost (its own histogram): p50 {plant['step_p50']:.1f} us, p99 "
          f"{plant['step_p99']:.1f} us")
    verdict = ('meets' if plant['p99'] <= GOAL_P99_MS and plant['max'] <= GOAL_MAX_MS
               else 'MISSES')
    print(f"ratio plant/baseline: p99 {plant['p99'] / baseline['p99']:.3f}, max "
          f"{plant['max'] / baseline['max']:.2f}; plant {verdict} the goals (p99 <= "
          f'{GOAL_P99_MS} ms, max <= {GOAL_MAX_MS} ms, quiet machine)')


def _print_lockstep(data: dict, duration: float) -> None:
    end, start = data['end'], data['start']
    steps = int(end['steps']) - int(start['steps'])
    cost = {key: end.get(f'{key}_us', '?') for key in (
        'joint_publish_p50', 'joint_publish_p99', 'clock_publish_p50', 'clock_publish_p99')}
    print(f"lockstep, {duration:g} s, answered by the subscriber (which also reads /clock, "
          f"as the recorder does): {steps / data['wall']:.0f} steps/s; plant's publish cost "
          f"per step (whole run): /joint_states p50 {cost['joint_publish_p50']} us, p99 "
          f"{cost['joint_publish_p99']} us; /clock p50 {cost['clock_publish_p50']} us, "
          f"p99 {cost['clock_publish_p99']} us")


def _median_cost_us(call: Callable[[], object], steps: int, rounds: int = 7) -> float:
    """Median over ``rounds`` of the mean cost of ``call`` over ``steps`` calls, us."""
    gc.disable()
    try:
        costs = []
        for _ in range(rounds):
            begin = time.perf_counter_ns()
            for _ in range(steps):
                call()
            costs.append((time.perf_counter_ns() - begin) / steps / 1e3)
    finally:
        gc.enable()
    return float(np.median(costs))


def _print_step_cost(steps: int) -> None:
    """Print the plant step's cost (no ROS) as ratios to the 8-state compiled RK4 step."""
    from slosh_model import dynamics, joint_space
    from slosh_model.description import initial_state, load_config
    from slosh_model.liquid import rest_volume
    from slosh_plant_sim.plant import PlantSimulator

    config = load_config()
    q0, q_dot0 = initial_state('rest', config)
    x8 = np.concatenate([q0, q_dot0])
    x9 = np.append(x8, rest_volume(config.system))
    chain = dynamics.chain_coefficients(config.system)
    volume = dynamics.volume_coefficients(config.system)
    u = np.zeros(3)

    def plant(q_t: float, braked: bool) -> Callable[[], None]:
        q = q0.copy()
        q[2] = q_t
        simulator = PlantSimulator(config, 1e-3, q, q_dot0,
                                   command_timeout=1e-3 if braked else 1e6)
        simulator.set_command(joint_space.motor_torques(
            dynamics.gravity_vector(q, config.system)[:3]))
        for _ in range(10):
            simulator.step()
        return simulator.step

    cases = [('8-state plant_step (baseline)', lambda: dynamics.plant_step(x8, u, 1e-3, chain)),
             ('9-state volume_plant_step', lambda: dynamics.volume_plant_step(x9, u, 1e-3,
                                                                              volume)),
             ('PlantSimulator.step upright', plant(0.0, False)),
             ('PlantSimulator.step pouring', plant(-0.6, False)),
             ('PlantSimulator.step braked, pouring', plant(-0.6, True))]
    for _, call in cases:  # compile and warm up
        call()
    costs = [(label, _median_cost_us(call, steps)) for label, call in cases]
    base = costs[0][1]
    print(f'step cost, median of 7 x {steps} calls (no ROS):')
    for label, cost in costs:
        print(f'  {label:<38}{cost:>8.2f} us  {cost / base:>6.2f} x baseline')


def _main(args: argparse.Namespace) -> int:
    if args.step_cost_steps > 0:
        _print_step_cost(args.step_cost_steps)
    if args.duration <= 0:
        return 0
    plant_exe = shutil.which('slosh-plant-sim')
    if plant_exe is None:
        print('slosh-plant-sim is not on PATH: run `make setup` and `source env.sh`',
              file=sys.stderr)
        return 1
    plant_cmd = args.plant_command.split() if args.plant_command else [plant_exe]
    params = [a for p in args.plant_param for a in ('-p', p)]
    baseline_priority = args.baseline_priority
    if baseline_priority is None:  # the plant's own: the same thread settings as the loop
        from slosh_plant_sim.parameters import SPECS
        given = [p.split(':=')[1] for p in args.plant_param if p.startswith('realtime_priority')]
        baseline_priority = int(given[-1]) if given else SPECS['realtime_priority'].default
    baseline = _run('baseline', [sys.executable, __file__, '--role', 'baseline', '--rate',
                                 str(args.rate), '--priority', str(baseline_priority)],
                    BASELINE_ID, args, args.duration)
    plant = _run('plant', [*plant_cmd, '--ros-args', '-p', 'clock_mode:=realtime', '-p',
                           f'rate:={args.rate}', *params], PLANT_ID, args, args.duration)
    _print_realtime(_loop_figures(baseline), _loop_figures(plant), args)
    if args.lockstep_duration > 0:
        lockstep = _run('plant', [*plant_cmd, '--ros-args', '-p', 'clock_mode:=lockstep',
                                  *params], PLANT_ID, args, args.lockstep_duration,
                        lockstep=True)
        _print_lockstep(lockstep, args.lockstep_duration)
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=60.0,
                        help='measured seconds of each realtime run (0 = skip the ROS runs)')
    parser.add_argument('--step-cost-steps', type=int, default=20000,
                        help='calls per round of the step-cost figures (0 = skip)')
    parser.add_argument('--lockstep-duration', type=float, default=10.0,
                        help='measured seconds of lockstep (0 = skip)')
    parser.add_argument('--rate', type=float, default=1000.0, help='loop rate, Hz')
    parser.add_argument('--plant-param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a plant parameter, e.g. realtime_priority:=10 (repeatable)')
    parser.add_argument('--baseline-priority', type=int, default=None,
                        help="the baseline loop's SCHED_FIFO priority (0 = normal; default: "
                             "the plant's realtime_priority)")
    parser.add_argument('--plant-command', default='',
                        help='command that starts the plant (default: slosh-plant-sim)')
    parser.add_argument('--role', choices=('main', 'subscriber', 'baseline'), default='main',
                        help=argparse.SUPPRESS)
    parser.add_argument('--priority', type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument('--hardware-id', default=PLANT_ID, help=argparse.SUPPRESS)
    parser.add_argument('--lockstep', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--out', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == 'subscriber':
        return _subscriber(args)
    if args.role == 'baseline':
        return _baseline_publisher(args)
    return _main(args)


if __name__ == '__main__':
    os.environ.setdefault('PYTHONUNBUFFERED', '1')
    sys.exit(main())
