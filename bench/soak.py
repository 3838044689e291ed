"""Soak: the realtime 1 kHz plant and the controller for a long run of repeated tilt cycles.

Starts ``slosh-plant-sim`` (realtime, 1 kHz) and ``slosh-controller`` in a ROS domain of their
own (``allocate_domain_id``, loopback only), and drives tilt cycles through the
``/slosh_controller/tilt`` action from an observer node in this process: forward, hold,
backward, hold, in a loop until ``--duration`` s have passed. The observer subscribes to
``/joint_states`` and ``/effort_controller/commands`` and reports:

- the RSS (``VmRSS`` of ``/proc/<pid>/status``) of each node after start-up and at the end,
  and its peak over the run (sampled every 5 s);
- lost and late cycles: the plant's /diagnostics counters (late and missed periods, resyncs,
  brake engagements), the controller's (cycles, skipped states, withheld outputs), the
  states that no command answered (plant steps minus accepted commands, from one diagnostics
  message, and as the observer sees them: a state followed by the next state with no command
  in between), and the answers later than one period;
- the state -> command latency, receipt to receipt at the observer (the command paired with
  the latest state received before it), as percentiles.

This is a bench command, not a test. Usage::

    source env.sh
    python bench/soak.py                      # 600 s
    python bench/soak.py --duration 120 --json runs/soak.json
    python bench/soak.py --duration 60 --plant-param realtime_priority:=10   # FIFO plant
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

NODES = ('plant', 'controller')
RSS_PERIOD = 5.0  # s between RSS samples
STARTUP = 60.0  # s: start-up to the first commanded cycle on a loaded machine


def rss_kib(pid: int) -> int | None:
    """Return the resident set size of ``pid`` in KiB (VmRSS), or None if it is gone."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def percentiles(values: np.ndarray, points=(50, 90, 99, 99.9)) -> dict[str, float]:
    """Return the percentiles and the maximum of ``values`` (empty: NaN)."""
    if values.size == 0:
        return {**{f'p{p:g}': float('nan') for p in points}, 'max': float('nan')}
    result = {f'p{p:g}': float(np.percentile(values, p)) for p in points}
    result['max'] = float(values.max())
    return result


class Observer:
    """The bench's node: records states and commands, drives the tilt cycles."""

    def __init__(self, duration: float, hold: float) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.action import ActionClient
        from rclpy.experimental import EventsExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from slosh_msgs.action import Tilt

        self.Tilt = Tilt
        self.node = rclpy.create_node('slosh_soak_observer')
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)
        capacity = int(duration * 1000 * 1.2) + 100_000
        self.latency_ns = np.zeros(capacity, dtype=np.int64)
        self.latencies = 0
        self.states = 0
        self.commands = 0
        self.unanswered = 0
        self._last_state_ns: int | None = None
        self._answered = True
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.hold = hold
        best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(JointState, '/joint_states', self._on_state, best_effort)
        self.node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                      self._on_command, best_effort)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      50)
        self.tilt = ActionClient(self.node, Tilt, '/slosh_controller/tilt')
        self.results: list[tuple[str, bool, str, float]] = []
        self._goal: tuple[str, object] | None = None
        self._phase = 0
        self._hold_until = 0.0
        self.counting = False

    # -- recording ---------------------------------------------------------------------------
    def _on_state(self, msg: object) -> None:
        now = time.monotonic_ns()
        if not self.counting:
            return
        if not self._answered:
            self.unanswered += 1
        self._last_state_ns = now
        self._answered = False
        self.states += 1

    def _on_command(self, msg: object) -> None:
        now = time.monotonic_ns()
        if not self.counting:
            return
        self.commands += 1
        if self._last_state_ns is not None and not self._answered:
            if self.latencies < self.latency_ns.size:
                self.latency_ns[self.latencies] = now - self._last_state_ns
                self.latencies += 1
            self._answered = True

    def _on_diagnostics(self, msg: object) -> None:
        for status in msg.status:
            self.diagnostics[status.hardware_id] = {kv.key: kv.value for kv in status.values}

    def spin_until(self, predicate, timeout: float, what: str):
        """Spin until ``predicate()`` is truthy; raise TimeoutError naming ``what``."""
        from slosh_testing.spin import spin_until
        return spin_until(self.executor, predicate, timeout, what)

    # -- tilt cycles -------------------------------------------------------------------------
    def step_cycles(self) -> None:
        """Advance the forward / hold / backward / hold loop (non-blocking)."""
        Tilt = self.Tilt
        now = time.monotonic()
        if self._goal is None:
            if now < self._hold_until or not self.tilt.server_is_ready():
                return
            direction = (Tilt.Goal.FORWARD, Tilt.Goal.BACKWARD)[self._phase % 2]
            future = self.tilt.send_goal_async(Tilt.Goal(direction=direction, timeout=30.0))
            self._goal = ('sent', future, now)
            return
        stage, future, began = self._goal
        if not future.done():
            return
        name = ('forward', 'backward')[self._phase % 2]
        if stage == 'sent':
            handle = future.result()
            if handle.accepted:
                self._goal = ('running', handle.get_result_async(), began)
                return
            outcome = (name, False, 'goal rejected', now - began)
        else:
            result = future.result().result
            outcome = (name, bool(result.success), result.message, now - began)
        self.results.append(outcome)
        self._goal = None
        self._phase += 1
        self._hold_until = now + self.hold


def node_diagnostics(observer: Observer, name: str) -> dict[str, str]:
    """Return the latest /diagnostics values of node ``name``."""
    return observer.diagnostics.get(name, {})


def run(args: argparse.Namespace) -> dict:
    """Run the soak; return the figures."""
    import rclpy

    from slosh_common.processes import (
        ProcessGroup,
        allocate_domain_id,
        cleanup_fastdds_shm,
        release_domain_id,
        ros_environment,
    )

    began = time.time()
    domain = allocate_domain_id()
    log_dir = Path(tempfile.mkdtemp(prefix='slosh-soak-'))
    env = ros_environment(domain, log_dir=log_dir / 'ros')
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                           'RMW_IMPLEMENTATION')})
    os.environ.pop('ROS_STATIC_PEERS', None)
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    group = ProcessGroup(env=env, log_dir=log_dir, stop_timeout=5.0)
    figures: dict = {'duration': args.duration, 'domain': domain, 'logs': str(log_dir)}
    rclpy.init(domain_id=domain)
    observer = None
    try:
        plant_params = ['clock_mode:=realtime', f'rate:={args.rate}', *args.plant_param]
        plant = group.start([shutil.which('slosh-plant-sim'), '--ros-args',
                             *[a for p in plant_params for a in ('-p', p)]], name='plant')
        controller = group.start([shutil.which('slosh-controller'), '--ros-args', '-p',
                                  'autostart:=true'], name='controller')
        processes = {'plant': plant, 'controller': controller}
        observer = Observer(args.duration, args.hold)
        observer.spin_until(lambda: observer.tilt.server_is_ready()
                            and node_diagnostics(observer, 'slosh_controller').get('cycles',
                                                                                   '0') != '0',
                            STARTUP, 'the controller to command the plant')
        for name, process in processes.items():
            if not process.running():
                raise RuntimeError(f'{name} exited:\n{process.log_text()}')
        rss_start = {name: rss_kib(p.pid) for name, p in processes.items()}
        rss_peak = dict(rss_start)
        start_plant = dict(node_diagnostics(observer, 'slosh_plant_sim'))
        start_controller = dict(node_diagnostics(observer, 'slosh_controller'))
        observer.counting = True
        t0 = time.monotonic()
        next_rss = t0 + RSS_PERIOD
        last_report = t0
        while time.monotonic() - t0 < args.duration:
            observer.executor.spin_once(timeout_sec=0.005)
            observer.step_cycles()
            now = time.monotonic()
            if now >= next_rss:
                next_rss += RSS_PERIOD
                for name, process in processes.items():
                    value = rss_kib(process.pid)
                    if value is None:
                        raise RuntimeError(f'{name} died:\n{process.log_text()}')
                    rss_peak[name] = max(rss_peak[name], value)
            if now - last_report >= 30.0:
                last_report = now
                print(f'  {now - t0:6.0f} s: {len(observer.results)} tilts, '
                      f'{observer.states} states, {observer.unanswered} unanswered',
                      file=sys.stderr, flush=True)
        observer.counting = False
        elapsed = time.monotonic() - t0
        rss_end = {name: rss_kib(p.pid) for name, p in processes.items()}
        # Let one more /diagnostics of each node arrive (they come at 2 Hz and 1 Hz).
        observer.diagnostics.clear()
        observer.spin_until(lambda: 'slosh_plant_sim' in observer.diagnostics
                            and 'slosh_controller' in observer.diagnostics, 10.0,
                            'the final diagnostics')
        end_plant = node_diagnostics(observer, 'slosh_plant_sim')
        end_controller = node_diagnostics(observer, 'slosh_controller')

        def delta(end: dict, start: dict, key: str) -> int:
            return int(end.get(key, 0)) - int(start.get(key, 0))

        steps = delta(end_plant, start_plant, 'steps')
        figures.update({
            'elapsed': elapsed,
            'rss_kib': {name: {'start': rss_start[name], 'end': rss_end[name],
                               'peak': rss_peak[name]} for name in processes},
            'tilts': {
                'total': len(observer.results),
                'succeeded': sum(1 for r in observer.results if r[1]),
                'failed': [r for r in observer.results if not r[1]],
            },
            'plant': {
                'steps': steps,
                'late_periods': delta(end_plant, start_plant, 'late_periods'),
                'missed_periods': delta(end_plant, start_plant, 'missed_periods'),
                'resyncs': delta(end_plant, start_plant, 'resyncs'),
                'brake_engagements': delta(end_plant, start_plant, 'brake_engagements'),
                'accepted_commands': delta(end_plant, start_plant, 'accepted_commands'),
                'rejected_commands': delta(end_plant, start_plant, 'rejected_commands'),
                'scheduling': end_plant.get('scheduling', ''),
                'period_p99_us': end_plant.get('period_p99_us'),
                'period_max_us': end_plant.get('period_max_us'),
                'lateness_p99_us': end_plant.get('lateness_p99_us'),
                'lateness_max_us': end_plant.get('lateness_max_us'),
            },
            'controller': {
                'cycles': delta(end_controller, start_controller, 'cycles'),
                'rejected_states': delta(end_controller, start_controller, 'rejected_states'),
                'unsafe_outputs': delta(end_controller, start_controller, 'unsafe_outputs'),
                'cycle_p50_us': end_controller.get('cycle_p50_us'),
                'cycle_p99_us': end_controller.get('cycle_p99_us'),
                'cycle_max_us': end_controller.get('cycle_max_us'),
            },
            # One diagnostics message holds both: a consistent snapshot.
            'unanswered_states_counters': steps - delta(end_plant, start_plant,
                                                        'accepted_commands'),
            'late_answers': int(np.sum(observer.latency_ns[:observer.latencies]
                                       > 1e9 / args.rate)),
            'observer': {'states': observer.states, 'commands': observer.commands,
                         'unanswered': observer.unanswered},
            'latency_us': percentiles(observer.latency_ns[:observer.latencies] / 1e3),
        })
        for name, process in processes.items():
            if not process.running():
                raise RuntimeError(f'{name} exited during the soak:\n{process.log_text()}')
        return figures
    finally:
        if observer is not None:
            observer.executor.shutdown(timeout_sec=1.0)
            observer.node.destroy_node()
        rclpy.try_shutdown()
        group.stop_all()
        release_domain_id(domain)
        cleanup_fastdds_shm([domain], since=began)


def report(figures: dict) -> str:
    """Format the figures as tables."""
    mib = 1024.0
    lines = [f"soak: {figures['elapsed']:.0f} s, realtime plant at 1 kHz + controller, "
             f"domain {figures['domain']}", '',
             f"{'node':<12}{'RSS start MiB':>15}{'RSS end MiB':>13}{'peak MiB':>10}"
             f"{'end-start MiB':>15}"]
    for name, rss in figures['rss_kib'].items():
        lines.append(f"{name:<12}{rss['start'] / mib:>15.1f}{rss['end'] / mib:>13.1f}"
                     f"{rss['peak'] / mib:>10.1f}{(rss['end'] - rss['start']) / mib:>15.2f}")
    tilts = figures['tilts']
    plant, controller, observer = figures['plant'], figures['controller'], figures['observer']
    lines += ['', f"tilt cycles: {tilts['total']} goals, {tilts['succeeded']} succeeded"]
    for name, _, message, took in tilts['failed'][:5]:
        lines.append(f'  failed {name} after {took:.1f} s: {message}')
    lines += ['', f"{'cycles':<44}{'count':>12}",
              f"{'plant steps':<44}{plant['steps']:>12}",
              f"{'plant late periods':<44}{plant['late_periods']:>12}",
              f"{'plant missed periods (lost)':<44}{plant['missed_periods']:>12}",
              f"{'plant resyncs':<44}{plant['resyncs']:>12}",
              f"{'plant brake engagements':<44}{plant['brake_engagements']:>12}",
              f"{'plant accepted commands':<44}{plant['accepted_commands']:>12}",
              f"{'controller cycles (commands sent)':<44}{controller['cycles']:>12}",
              f"{'controller skipped states / withheld':<44}"
              f"{controller['rejected_states']:>6}/{controller['unsafe_outputs']:<5}",
              f"{'states without command (steps - accepted)':<44}"
              f"{figures['unanswered_states_counters']:>12}",
              f"{'states without command (observer)':<44}{observer['unanswered']:>12}",
              f"{'late answers (latency > 1 period, observer)':<44}"
              f"{figures['late_answers']:>12}",
              f"{'observer states / commands received':<44}"
              f"{observer['states']:>6}/{observer['commands']:<6}",
              '', f"plant loop ({plant['scheduling']}): period p99 {plant['period_p99_us']} us, "
              f"max {plant['period_max_us']} us; lateness p99 {plant['lateness_p99_us']} us, "
              f"max {plant['lateness_max_us']} us",
              f"controller cycle cost (last 4096): p50 {controller['cycle_p50_us']} us, "
              f"p99 {controller['cycle_p99_us']} us, max {controller['cycle_max_us']} us",
              '', 'state -> command latency, receipt to receipt at the observer (us)',
              '  ' + '  '.join(f'{k:>8}' for k in figures['latency_us']),
              '  ' + '  '.join(f'{v:>8.0f}' for v in figures['latency_us'].values())]
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Parse the options, run the soak, print the tables (and write JSON if asked)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=600.0,
                        help='s of tilt cycles after start-up (default 600)')
    parser.add_argument('--hold', type=float, default=1.0,
                        help='s of hold between tilts (default 1)')
    parser.add_argument('--rate', type=float, default=1000.0, help='plant rate, Hz')
    parser.add_argument('--plant-param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a parameter for the plant, e.g. realtime_priority:=10 '
                             '(repeatable)')
    parser.add_argument('--json', type=Path, help='also write the figures to this file')
    args = parser.parse_args(argv)
    figures = run(args)
    print(report(figures))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(figures, indent=2, default=str) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
