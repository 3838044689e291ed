"""``slosh-pour``: one whole simulated pour in real processes, with figures and a verdict.

It starts ``slosh-plant-sim``, ``slosh-controller`` and ``slosh-tuner``, each in its own
process group, with one parameter YAML, DDS on loopback only and a ROS domain ID unique to the
run; waits until each is reachable; then tunes the gains (or sets ``--gains``), resets the
plant to the Section IV initial values, tilts forward to the lip, pours (phase II: the
controller's Pour action for ``--volume`` m^3 or ``--fraction`` of the contents, 20 % by
default), and tilts back; ``--no-outpour`` holds at -eta_c for ``--hold-time`` s of plant
time instead (the paper's phases I and III only). Every topic goes to ``recording.mcap``,
with the 3D scene (``/slosh/scene``) and signals drawn from it; the paper's Figs. 3-14,
``outpour.png`` and the animation ``pour.gif`` go to ``figures/``; ``summary.json`` and a
table give the verdict, and the pour error is the last line. With
``--live`` a Foxglove WebSocket server in this process streams the scene and signals while
the pour runs (loopback unless ``--live-host`` says otherwise).

Exit status: 0 when nothing spilled (no liquid left in the tilting phases either) and every
constraint held, 1 when a constraint failed or something spilled, 2 when the run failed (a
node did not come up, a step failed or timed out), 128 + N on signal N (SIGINT: 130,
SIGTERM: 143). Every child process group is stopped in every case, and the Fast DDS
shared-memory files of the run are removed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import sys
import time
from pathlib import Path
from types import FrameType
from typing import Any

from slosh_bringup.nodes import find_params_file, ros2cli_works, start_nodes
from slosh_bringup.progress import step_line
from slosh_bringup.stage_timer import StageTimer, format_timing
from slosh_common.processes import (
    ManagedProcess,
    ProcessGroup,
    allocate_domain_id,
    cleanup_fastdds_shm,
    domain_of_port,
    release_domain_id,
    ros_environment,
)
from slosh_model.tank_reference import TANK_REFERENCES

__all__ = ['Interrupted', 'build_parser', 'commanded_volume', 'load_pour_description', 'main']

EXIT_PASS, EXIT_CONSTRAINTS, EXIT_ERROR = 0, 1, 2
DEFAULT_FRACTION = 0.2
"""Share of the contents a pour pours unless ``--volume`` or ``--fraction`` says otherwise."""
POST_PROCESSING_TIMEOUT = 600.0
"""s to wait for each post-processing task (figures, animation, an offline column)."""
STATE_TIMEOUT_MAX = 60.0
"""s: the largest state_timeout the controller accepts."""
RECORDER_PRIORITY = 5
"""``--realtime``: SCHED_FIFO of this process while the nodes run, below the plant's loop (10)
and the controller (20). The recorder takes every 1 kHz message here; under normal scheduling,
on 2 cores beside a busy loop, the 1 kHz pair left it less CPU than the messages need, and the
replies to the pour's service calls queued behind the backlog for over 30 s."""


class Interrupted(Exception):
    """SIGINT or SIGTERM arrived; ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)  # the number: what a copy or a pickle rebuilds it from
        self.signum = signum

    def __str__(self) -> str:
        return signal.Signals(self.signum).name


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='slosh-pour', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--out', type=Path, default=None,
                        help='output directory (default: runs/<timestamp>)')
    parser.add_argument('--params-file', type=Path, default=None,
                        help='parameter YAML for every node (default: the installed '
                             'share/slosh_bringup/config/slosh.yaml, else the source one)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: a free one, reserved for the run)')
    parser.add_argument('--model-file', default='', metavar='FILE',
                        help='pouring-system description (YAML, or a shipped name such as '
                             "compact_arm) for all three nodes; '' = the packaged Table I")
    parser.add_argument('--seed', type=int, default=1, help='seed of the tuning')
    parser.add_argument('--gains', type=float, nargs=3, metavar=('P', 'I', 'D'),
                        help='skip the tuning and set these gains on the controller')
    parser.add_argument('--tank-reference', choices=TANK_REFERENCES, default='zvd',
                        help="tank reference of the tuning and the tilts: 'step' (the "
                             "paper's) or 'zvd' (model-designed, docs/CONVENTIONS.md)")
    amount = parser.add_mutually_exclusive_group()
    amount.add_argument('--volume', type=float, default=None, metavar='V',
                        help='m^3 to pour in phase II (default: --fraction of the contents)')
    amount.add_argument('--fraction', type=float, default=None, metavar='F',
                        help='share of the contents to pour, in (0, 1) (default '
                             f'{DEFAULT_FRACTION:g})')
    amount.add_argument('--no-outpour', action='store_true',
                        help="no phase II: the paper's scenario, phases I and III with a hold "
                             'at -eta_c between them')
    parser.add_argument('--flow-rate', type=float, default=0.0, metavar='Q',
                        help="m^3/s of the pour (0: the controller's pour.flow_rate)")
    parser.add_argument('--pour-timeout', type=float, default=0.0, metavar='S',
                        help="s of the Pour goal (0: the controller's pour.timeout)")
    parser.add_argument('--load-cell', action='store_true',
                        help="the plant's load cell on (load_cell.enabled) and the controller's "
                             'pour estimate corrected by it (volume_feedback: load_cell)')
    parser.add_argument('--hold-time', type=float, default=3.0,
                        help='s of plant time at -eta_c between the tilts (--no-outpour)')
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument('--lockstep', dest='clock_mode', action='store_const', const='lockstep',
                      help='the plant steps when the controller answers (default)')
    mode.add_argument('--realtime', dest='clock_mode', action='store_const', const='realtime',
                      help='the plant runs at 1 kHz wall clock')
    parser.set_defaults(clock_mode='lockstep')
    parser.add_argument('--startup-timeout', type=float, default=60.0,
                        help='s for every node to become reachable')
    parser.add_argument('--tune-max-evaluations', type=int, default=0,
                        help='TunePID max_evaluations (0: the tuner default)')
    parser.add_argument('--tune-time-budget', type=float, default=0.0,
                        help='TunePID time_budget, s (0: the tuner default)')
    parser.add_argument('--tune-timeout', type=float, default=1800.0,
                        help='wall s to wait for the TunePID response')
    parser.add_argument('--tilt-timeout', type=float, default=900.0,
                        help='wall s to wait for a tilt result or the end of the hold')
    parser.add_argument('--stall-timeout', type=float, default=20.0,
                        help='wall s without plant-time progress before a step fails')
    for node in ('plant', 'controller', 'tuner'):
        parser.add_argument(f'--{node}-executable', default=None, metavar='CMD',
                            help=f'command that replaces the {node} node (testing; also '
                                 f'SLOSH_{node.upper()}_EXECUTABLE)')
    parser.add_argument('--executor', choices=('events', 'single'), default='events',
                        help="rclpy executor of the orchestrator's node")
    parser.add_argument('--no-animation', action='store_true',
                        help='skip figures/pour.gif (the animation of the pour)')
    parser.add_argument('--cache-dir', type=Path, default=None, metavar='DIR',
                        help='cache of the offline comparison columns (default: runs/.cache)')
    parser.add_argument('--live', action='store_true',
                        help='stream the 3D scene and signals to Foxglove while the pour runs '
                             '(a WebSocket server in this process)')
    parser.add_argument('--live-host', default='127.0.0.1', metavar='ADDRESS',
                        help='address the live server binds; anything but loopback opens it '
                             'to the network (explicit opt-in)')
    parser.add_argument('--live-port', type=int, default=8765, metavar='PORT',
                        help='TCP port of the live server (0: any free port)')
    return parser


def load_pour_description(model_file: str) -> tuple[Path | None, Any]:
    """Return (the resolved ``--model-file`` or None, its loaded description)."""
    from slosh_model.description import load_description
    from slosh_model.parameters import parameter_file_path, system_file_path
    path = system_file_path(model_file).resolve() if model_file else None
    return path, load_description(path or parameter_file_path())


def commanded_volume(args: argparse.Namespace, system: Any) -> float | None:
    """Return the m^3 phase II pours: ``--volume``, or ``--fraction`` (default 20 %) of R W h_s.

    None with ``--no-outpour``.

    Raises
    ------
    ValueError
        If the volume is not finite, not positive, or not less than the contents.
    """
    from slosh_model.liquid import rest_volume
    if args.no_outpour:
        return None
    contents = rest_volume(system)
    if args.volume is not None:
        volume = float(args.volume)
        if not (math.isfinite(volume) and 0.0 < volume < contents):
            raise ValueError(f'--volume must lie in (0, {contents:.6g}) m^3 (the contents, '
                             f'R W h_s), got {args.volume!r}')
        return volume
    fraction = DEFAULT_FRACTION if args.fraction is None else float(args.fraction)
    if not (math.isfinite(fraction) and 0.0 < fraction < 1.0):
        raise ValueError(f'--fraction must lie in (0, 1), got {args.fraction!r}')
    return fraction * contents


def _runs_dir() -> Path:
    """Return ``runs/`` of the repository (``$SLOSH_ROOT``, else the working directory)."""
    return Path(os.environ.get('SLOSH_ROOT', Path.cwd())) / 'runs'


def _default_out() -> Path:
    stamp = time.strftime('%Y%m%d-%H%M%S')
    out = _runs_dir() / stamp
    n = 1
    while out.exists():
        n += 1
        out = _runs_dir() / f'{stamp}-{n}'
    return out


def _port_files_of(domain_id: int, shm_dir: str = '/dev/shm') -> list[str]:
    """Return the Fast DDS port files of a domain that exist now."""
    found = []
    for name in os.listdir(shm_dir):
        match = re.match(r'^(?:sem\.)?fastrtps_port(\d+)', name)
        if match and domain_of_port(int(match.group(1))) == domain_id:
            found.append(os.path.join(shm_dir, name))
    return found


def _holders(paths: list[str]) -> dict[str, list[int]]:
    """Return, per file, the PIDs that map it or hold it open."""
    holders: dict[str, list[int]] = {p: [] for p in paths}
    for pid in (int(n) for n in os.listdir('/proc') if n.isdigit()):
        try:
            maps = Path(f'/proc/{pid}/maps').read_text()
        except OSError:
            continue
        for path in paths:
            if path in maps:
                holders[path].append(pid)
    return holders


def _close_quietly(thing: Any, what: str) -> None:
    """Close ``thing`` (if any) and return None; a failure is reported, not raised."""
    if thing is not None:
        try:
            thing.close()
        except Exception as error:  # noqa: BLE001 - keep stopping the rest
            step_line(f'{what} failed: {error!r}')


def _raise_interrupted(signum: int, frame: FrameType | None) -> None:
    raise Interrupted(signum)


class Pour:
    """One run: the processes, the ROS session, the scenario and the outputs.

    Parameters
    ----------
    args : argparse.Namespace
        From :func:`build_parser`.
    """

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.start_time = time.time()
        self.timer = StageTimer()
        """Wall seconds per stage: ``summary.json``'s ``timing``."""
        self.out = (args.out or _default_out()).resolve()
        self.cache_dir = (args.cache_dir or _runs_dir() / '.cache').resolve()
        self.logs = self.out / 'logs'
        self.figures_dir = self.out / 'figures'
        self.domain_id: int | None = None
        self.owns_domain = False
        self.group: ProcessGroup | None = None
        self.processes: dict[str, ManagedProcess] = {}
        self.session: Any = None
        self.scheduling = 'normal'
        """This process's scheduling while the nodes ran (:meth:`_keep_pace`)."""
        self.clients: Any = None
        self.recorder: Any = None
        self.records: list[Any] = []
        self.mcap_written = False
        self.description: Any = None
        self.live: Any = None
        self.live_figures: dict[str, Any] | None = None
        """``summary.json``'s ``live``, taken when the live view stops."""
        self.volume: float | None = None
        """m^3 the pour commands (None: --no-outpour)."""

    @property
    def contents(self) -> float:
        """m^3 of liquid in the tank at the reset: the description's R W h_s."""
        from slosh_model.liquid import rest_volume
        return rest_volume(self.description.config.system)

    # -- set-up ------------------------------------------------------------------------------
    def start(self) -> None:
        """Create the output folders, reserve the domain and start every child process."""
        args = self.args
        self.logs.mkdir(parents=True, exist_ok=True)
        self.figures_dir.mkdir(parents=True, exist_ok=True)
        if args.domain_id is None:
            self.domain_id = allocate_domain_id()
            self.owns_domain = True
        else:
            self.domain_id = args.domain_id
        env = ros_environment(self.domain_id, log_dir=self.logs / 'ros')
        # This process's own participant: the same loopback-only environment.
        for key in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION',
                    'ROS_LOG_DIR'):
            os.environ[key] = env[key]
        for key in ('ROS_STATIC_PEERS', 'ROS_LOCALHOST_ONLY'):
            os.environ.pop(key, None)
        params_file = (args.params_file or find_params_file()).resolve()
        if not params_file.is_file():
            raise RuntimeError(f'parameter file {params_file} not found')
        self.params_file = params_file
        model_file, self.description = load_pour_description(args.model_file)
        model_args = ['-p', f'model_file:={model_file}'] if model_file else []
        self.volume = commanded_volume(args, self.description.config.system)
        if self.volume is not None:
            step_line(f'phase II: pouring {self.volume:.4e} m^3 of '
                      f'{self.contents:.4e} m^3 ({100.0 * self.volume / self.contents:.1f} %)')
        step_line(f'description {self.description.source} (model_id '
                  f'{self.description.model_id})')
        launcher = 'ros2 run' if ros2cli_works() else 'console scripts'
        step_line(f'output {self.out}; ROS_DOMAIN_ID {self.domain_id}, loopback only; '
                  f'{args.clock_mode}; parameters {params_file}; nodes via {launcher}')
        self.group = ProcessGroup(env=env, log_dir=self.logs, stop_timeout=5.0)
        self.processes = start_nodes(
            self.group, env, params_file,
            extra_args={'slosh_plant_sim': ['-p', f'clock_mode:={args.clock_mode}', *model_args,
                                            *(['-p', 'load_cell.enabled:=true']
                                              if args.load_cell else [])],
                        'slosh_controller': [*model_args, *self._controller_args()],
                        'slosh_tuner': model_args},
            overrides={'slosh_plant_sim': args.plant_executable,
                       'slosh_controller': args.controller_executable,
                       'slosh_tuner': args.tuner_executable})
        for name, process in self.processes.items():
            step_line(f'started {name} (pid {process.pid}): {" ".join(process.argv)}; log '
                      f'{process.log_path}')

    def _controller_args(self) -> list[str]:
        """In lockstep, the controller's state_timeout is the pour's stall timeout.

        With ``--load-cell`` the controller's pour estimate uses the plant's load cell.

        A lockstep plant waits for every answer, so a wall-clock pause between two states
        (a loaded machine makes them) is no fault there; a plant that stops is caught by the
        stall check and the process watchdog. In realtime the parameter file's value stands,
        and the controller runs under SCHED_FIFO (``realtime_priority``) as a realtime loop
        with a driver should: it answers nearly every state where normal scheduling misses
        some.
        """
        feedback = ['-p', 'volume_feedback:=load_cell'] if self.args.load_cell else []
        if self.args.clock_mode != 'lockstep':
            from slosh_controller.parameters import REALTIME_PRIORITY
            return ['-p', f'realtime_priority:={REALTIME_PRIORITY}', *feedback]
        return ['-p', f'state_timeout:={float(min(self.args.stall_timeout, STATE_TIMEOUT_MAX))!r}',
                *feedback]

    def connect(self) -> None:
        """Create the ROS session and wait until every node is reachable."""
        from slosh_analysis.recorder import Recorder
        from slosh_bringup.scenario import CONTROLLER, PourClients
        from slosh_common.lifecycle import LifecycleClient
        from slosh_common.readiness import Requirement, wait_until_ready
        from slosh_common.ros_session import RosSession, Watchdog

        self.session = RosSession(self.domain_id, executor=self.args.executor)
        if self.args.clock_mode != 'lockstep':
            self._keep_pace()
        node = self.session.node
        self.clients = PourClients(self.session)
        self.session.on_close.append(self.clients.destroy)
        self.recorder = Recorder(node)
        lockstep = self.args.clock_mode == 'lockstep'

        def publishes(topic: str) -> Any:
            return lambda: node.count_publishers(topic) > 0

        plant_topics = ['/joint_states', '/slosh_plant_sim/liquid_state'] + (
            ['/clock'] if lockstep else [])
        lifecycle = LifecycleClient(node, CONTROLLER, check=Watchdog(self.processes).check)
        self.session.on_close.append(lifecycle.destroy)
        requirements = [
            Requirement('slosh_plant_sim', 'service /slosh_plant_sim/reset',
                        self.clients.reset.service_is_ready),
            *(Requirement('slosh_plant_sim', f'topic {t}', publishes(t)) for t in plant_topics),
            Requirement('slosh_controller', f'lifecycle services of {CONTROLLER}',
                        lifecycle.services_are_ready),
            Requirement('slosh_controller', f'parameter services of {CONTROLLER}',
                        self.clients.controller_parameters.services_are_ready),
            Requirement('slosh_tuner', 'service /slosh_tuner/tune_pid',
                        self.clients.tune.service_is_ready),
        ]
        # What the controller offers once configured and active.
        managed = [
            Requirement('slosh_controller', f'action {CONTROLLER}/tilt',
                        self.clients.tilt.server_is_ready),
            *(Requirement('slosh_controller', f'topic {t}', publishes(t))
              for t in (f'{CONTROLLER}/status', '/effort_controller/commands')),
        ]
        if self.volume is not None:
            managed.append(Requirement('slosh_controller', f'action {CONTROLLER}/pour',
                                       self.clients.pour.server_is_ready))

        def ready(requirement: Any, elapsed: float) -> None:
            if requirement.what.startswith(('service', 'action', 'lifecycle')):
                step_line(f'{requirement.node}: {requirement.what} ready after {elapsed:.1f} s')

        timeout = self.args.startup_timeout
        wait_until_ready(self.session, requirements, self.processes, timeout, ready)
        # A managed controller sends nothing until active: configure and activate it.
        lifecycle.activate(timeout)
        step_line(f'{CONTROLLER} configured and activated (lifecycle_msgs ChangeState)')
        wait_until_ready(self.session, managed, self.processes, timeout, ready)
        if self.args.live:
            self.start_live()
        self.recorder.subscribe()
        seen = self.recorder.seen
        first = [Requirement('slosh_plant_sim', f'first {t} message',
                             lambda t=t: seen[t] > 0) for t in plant_topics]
        first += [Requirement('slosh_controller', f'first {t} message',
                              lambda t=t: seen[t] > 0)
                  for t in ('/slosh_controller/status', '/effort_controller/commands')]
        wait_until_ready(self.session, first, self.processes, timeout)
        self._check_model_ids()
        step_line(f'every node is up after {self.timer.elapsed():.1f} s; '
                  f'plant time {self.recorder.plant_time:.3f} s; recording with '
                  f'{self.recorder.reliability}')

    def _keep_pace(self) -> None:
        """Realtime: this process under SCHED_FIFO ``RECORDER_PRIORITY`` until :meth:`stop_nodes`.

        Every thread: the DDS threads and the session's spin thread. The nodes started
        before, so they keep their own scheduling.
        """
        from slosh_common.scheduling import set_fifo_priority
        self.scheduling, problem = set_fifo_priority(RECORDER_PRIORITY, whole_process=True)
        step_line(f'this process (the recorder) runs under {self.scheduling} while the nodes run'
                  + (f': {problem}' if problem else ''))

    def _check_model_ids(self) -> None:
        """Refuse to pour unless every node runs the pour's description (#10)."""
        from slosh_bringup.model_check import fetch_model_ids, mismatch_reason
        from slosh_common.ros_session import Watchdog
        ids = fetch_model_ids(self.session, timeout=self.args.startup_timeout,
                              check=Watchdog(self.processes).check)
        reason = mismatch_reason(self.description.model_id, ids, self.description.source)
        if reason:
            raise RuntimeError(reason)
        step_line(f'every node runs model_id {self.description.model_id}')

    def start_live(self) -> None:
        """Start the Foxglove server and feed it from the recorder (``--live``)."""
        from slosh_analysis.live import LiveView
        from slosh_bringup.live_feed import LiveFeed
        config = self.description.config
        self.live = LiveView(config.system, config.design.critical_angle,
                             config.design.torque_limits, host=self.args.live_host,
                             port=self.args.live_port)
        self.recorder.on_plant_time = LiveFeed(self.live,
                                             joint_map=config.joint_map).on_plant_time
        exposed = '' if self.args.live_host in ('127.0.0.1', 'localhost', '::1') else (
            ' (NOT loopback: reachable from the network)')
        step_line(f'live view: {self.live.url}{exposed}; in Foxglove: Open connection, '
                  'Foxglove WebSocket, this URL; layout docs/foxglove/slosh-layout.json')

    # -- the run -----------------------------------------------------------------------------
    def run_scenario(self) -> None:
        """Run the five steps (see :mod:`slosh_bringup.scenario`)."""
        from slosh_bringup.scenario import ScenarioOptions, run_scenario
        from slosh_common.ros_session import Watchdog
        args = self.args
        options = ScenarioOptions(
            seed=args.seed, gains=tuple(args.gains) if args.gains else None,
            hold_time=args.hold_time, tune_max_evaluations=args.tune_max_evaluations,
            tune_time_budget=args.tune_time_budget, tune_timeout=args.tune_timeout,
            tilt_timeout=args.tilt_timeout, stall_timeout=args.stall_timeout,
            tank_reference=args.tank_reference, volume=self.volume,
            flow_rate=args.flow_rate, pour_timeout=args.pour_timeout)
        self.records = run_scenario(self.clients, self.recorder, Watchdog(self.processes),
                                    options, self.timer)

    def write_recording(self, extra_channels: Any = ()) -> dict[str, int]:
        """Write ``recording.mcap`` (once) and return the messages per topic."""
        counts = self.recorder.write_mcap(self.out / 'recording.mcap', extra_channels)
        self.mcap_written = True
        return counts

    def evaluate(self) -> int:
        """Write the recording, figures and summary; print the table; return the exit code.

        The nodes are stopped by now (:meth:`stop_nodes`): the figures, the animation and the
        offline columns the cache misses run in a pool beside each other
        (:mod:`slosh_bringup.post_processing`) while this process measures the phases.
        """
        from slosh_analysis.analysis import phase_metrics, phase_windows, series_from_recorder
        from slosh_analysis.figures import write_figures
        from slosh_analysis.scene import SCENE_RATE, recorded_channels
        from slosh_analysis.summary import format_pour_error, format_table, write_summary
        from slosh_analysis.track import track_of_series
        from slosh_bringup.post_processing import PostProcessing, animation_block

        config = self.description.config
        eta_c = float(config.design.critical_angle)
        by_name = {r.name: r for r in self.records}
        gains_record = by_name.get('tune') or by_name.get('set_gains')
        in_force = gains_record.details.get('controller_parameters', {})
        limits = [float(v) for v in in_force.get('torque_limits')
                  or config.design.torque_limits]
        with self.timer.stage('recording'):
            series = series_from_recorder(self.recorder, config.joint_map)
            step_line('writing recording.mcap')
            scene = recorded_channels(track_of_series(series, SCENE_RATE), config.system,
                                      eta_c, limits, self.recorder.wall_time_ns)
            counts = self.write_recording(scene)
        outpour = self._outpour(series, by_name)
        windows = phase_windows(series, self.records, eta_c,
                                outpour['flow_end'] if outpour else None)
        pour_window = ((by_name['pour'].plant_start, outpour['flow_end'])
                       if outpour and outpour['flow_end'] is not None else None)
        with PostProcessing(self.timer) as post:
            cache, columns = self._offline_columns()
            cached, missed = post.submit_columns(cache, columns)
            step_line(f'offline columns: {len(cached)} from the cache {cache.directory}, '
                      f'{len(missed)} to compute')
            animation_task = None if self.args.no_animation else post.submit(
                'animation', animation_block, series, config.system, eta_c,
                self.figures_dir / 'pour.gif', pour_window)
            step_line('drawing the figures' + ('' if animation_task is None
                                               else ' and the animation'))
            figures_task = post.submit('figures', write_figures, series, windows,
                                       self.figures_dir, eta_c, limits,
                                       (config.system.l1, config.system.l2), self.volume)
            phases = {w.name: phase_metrics(series, w, self._critical_angle_after(w, series),
                                            limits, by_name[w.name].details
                                            if w.name in by_name else None)
                      for w in windows}
            figures = figures_task.result(POST_PROCESSING_TIMEOUT)
            animation = self._animation(animation_task)
            paper = self._paper_gains(cache, cached, missed)
        spilled_volume = outpour['spilled_volume_tilting'] if outpour else sum(
            p['spilled_volume'] for p in phases.values())
        spilled = any(p['spilled'] for p in phases.values()) or spilled_volume > 0.0
        held = all(p['constraints_held'] for p in phases.values())
        steps = ('forward', 'pour', 'backward') if 'pour' in by_name else ('forward',
                                                                          'backward')
        actions_ok = all(by_name[n].details.get('success', False) for n in steps)
        tuning = None
        if 'tune' in by_name:
            details = dict(by_name['tune'].details)
            tuning = {'elapsed': details.get('elapsed'), 'evaluations': details.get('evaluations'),
                      'seed': self.args.seed, 'wall_time': by_name['tune'].wall_elapsed,
                      **details}
        timing = self.timer.timing()
        # The gains in force are the controller's own answer, never the requested ones.
        gains = {k: float(in_force[f'gains.{k}']) for k in 'pid'}
        summary = {
            'gains': gains,
            'tank_reference': self.args.tank_reference,
            'tuning': tuning,
            'forward': phases['forward'],
            'backward': phases['backward'],
            'pour': phases.get('pour'),
            'outpour': outpour,
            'spilled': spilled,
            'spilled_volume': spilled_volume,
            'constraints_held': held,
            'paper_gains': paper,
            'passed': (not spilled) and held and actions_ok,
            'actions_succeeded': actions_ok,
            'eta_c': eta_c,
            'model_id': self.description.model_id,
            'model_file': self.description.source,
            'torque_limits': limits,
            'tracking_rms': {w: phases[w]['tracking_rms'] for w in phases},
            'actions': {n: by_name[n].details for n in steps},
            'steps': [{'name': r.name, 'wall_elapsed': r.wall_elapsed,
                       'plant_start': r.plant_start, 'plant_end': r.plant_end,
                       'details': r.details} for r in self.records],
            'mode': self.args.clock_mode,
            'seed': self.args.seed,
            'hold_time': None if outpour else self.args.hold_time,
            'volume_feedback': 'load_cell' if self.args.load_cell else 'model',
            'cycle_time': _cycle_time(phases),
            'domain_id': self.domain_id,
            'params_file': str(self.params_file),
            'recording': {'file': 'recording.mcap', 'messages': counts,
                          'reliability': self.recorder.reliability,
                          'scheduling': self.scheduling},
            'joint_names': series.joint_names,
            'figures': [p.name for p in figures],
            'animation': animation,
            'live': self.live_figures,
            'offline_columns': {'cache': str(cache.directory), 'cached': sorted(cached),
                                'computed': sorted(c.name for c in missed)},
            'timing': timing,
            'wall_time': timing['total'],
        }
        path = write_summary(summary, self.out / 'summary.json')
        print(format_table(json.loads(path.read_text())))
        print(format_timing(summary['timing']))
        print(f'outputs: {self.out} (summary.json, recording.mcap, {len(figures)} figures'
              f'{", pour.gif" if animation else ""}, logs/)')
        if outpour:
            print(format_pour_error(outpour))
        return EXIT_PASS if summary['passed'] else EXIT_CONSTRAINTS

    def _outpour(self, series: Any, by_name: dict[str, Any]) -> dict[str, Any] | None:
        """Return the ``outpour`` block (plant truth, :mod:`slosh_analysis.outpour`) or None."""
        from slosh_analysis.outpour import outpour_metrics
        pour = by_name.get('pour')
        if pour is None or self.volume is None:
            return None
        backward = by_name.get('backward')
        backward_start = (backward.plant_start if backward is not None
                          and backward.plant_start is not None else math.inf)
        return outpour_metrics(series.liquid_t, series.outflow_rate, series.poured_volume,
                               self.volume, float(pour.plant_start), float(backward_start))

    def _critical_angle_after(self, window: Any, series: Any) -> float:
        """Return eta_c of a window: after phase II, at the volume left (docs/OUTPOURING.md)."""
        from slosh_model.liquid import check_volume, critical_angle_at_volume
        config = self.description.config
        eta_c = float(config.design.critical_angle)
        if self.volume is None or window.name != 'backward' or not len(series.volume):
            return eta_c
        left = float(series.volume[-1])
        try:
            check_volume(left, config.system)
        except ValueError as error:
            step_line(f'the recorded volume is no volume ({error}): eta_c of the description')
            return eta_c
        return float(critical_angle_at_volume(config.system, eta_c, left))

    def _offline_columns(self) -> tuple[Any, list[Any]]:
        """Return the cache and the columns of this pour (the paper's gains, the other tunings).

        The tunings are those of the tank references the pour did not tune (all of them with
        ``--gains``).
        """
        from slosh_bringup.offline_columns import ColumnCache, offline_columns
        args = self.args
        tuned = [name for name in TANK_REFERENCES
                 if name != args.tank_reference or args.gains is not None]
        columns = offline_columns(self.description.model_id, self.description.source,
                                  self.description.config.design.paper_gains,
                                  max(args.seed, 0), tuned)
        return ColumnCache(self.cache_dir), columns

    def _animation(self, task: Any) -> dict[str, Any] | None:
        """Return ``summary.json``'s ``animation`` from its task (None: none drawn)."""
        if task is None:
            return None
        animation = task.result(POST_PROCESSING_TIMEOUT)
        if animation is None:
            step_line('no joint state recorded: no animation')
            return None
        return {**animation, 'seconds': task.seconds}

    def _paper_gains(self, cache: Any, cached: dict[str, Any],
                     missed: dict[Any, Any]) -> dict[str, Any] | None:
        """Return ``paper_gains``: the cached columns and the computed ones (then cached).

        None when a column failed (the reason is printed).
        """
        from slosh_bringup.offline_columns import paper_gains_block
        figures = dict(cached)
        for column, task in missed.items():
            try:
                figures[column.name] = task.result(POST_PROCESSING_TIMEOUT)
            except Exception as error:  # noqa: BLE001 - the pour's verdict stands without it
                step_line(f'the offline column {column.name!r} failed: {error!r}')
                return None
            cache.store(column, figures[column.name])
        return paper_gains_block(figures)

    # -- tear-down ---------------------------------------------------------------------------
    def stop_nodes(self) -> None:
        """Stop the recording, the live view, the ROS session and every child process.

        The recorder keeps its messages for :meth:`evaluate`; safe to call in any state.
        """
        if self.recorder is not None:
            self.recorder.stop()
        if self.live is not None:
            self.live_figures = {'url': self.live.url, 'sent': self.live.sent,
                                 'dropped': self.live.dropped, 'errors': self.live.errors}
        self.live = _close_quietly(self.live, 'stopping the live view')
        self.session = _close_quietly(self.session, 'closing the ROS session')
        if self.group is not None:
            self.group.stop_all()
            alive = self.group.alive()
            if alive:
                step_line(f'processes still alive after stopping: {alive}')
        if self.scheduling != 'normal':  # post-processing must not run ahead of everything
            from slosh_common.scheduling import set_normal_scheduling
            set_normal_scheduling(whole_process=True)

    def shutdown(self) -> None:
        """Stop everything this run started; safe to call in any state."""
        self.stop_nodes()
        if (self.recorder is not None and not self.mcap_written
                and any(self.recorder.counts().values())):
            try:
                self.write_recording()
                step_line('wrote the partial recording.mcap')
            except Exception as error:  # noqa: BLE001 - best effort while failing
                step_line(f'could not write the partial recording: {error!r}')
        if self.domain_id is not None:
            removed = cleanup_fastdds_shm([self.domain_id], since=self.start_time,
                                          min_age=0.0)
            if removed:
                step_line(f'removed {len(removed)} Fast DDS shared-memory files of the run')
            left = _port_files_of(self.domain_id)
            if left:
                step_line(f'Fast DDS files of domain {self.domain_id} still in use: '
                          f'{_holders(left)}')
            if self.owns_domain:
                release_domain_id(self.domain_id)


def _cycle_time(phases: dict[str, dict[str, Any]]) -> float | None:
    """Return the plant seconds from the forward tilt's start to the backward one's settling."""
    backward = phases.get('backward') or {}
    forward = phases.get('forward') or {}
    if backward.get('settling_time') is None or forward.get('start') is None:
        return None
    return backward['start'] + backward['settling_time'] - forward['start']


def run(args: argparse.Namespace) -> int:
    """Run one pour and return its exit status (see the module docstring)."""
    previous = {sig: signal.signal(sig, _raise_interrupted)
                for sig in (signal.SIGINT, signal.SIGTERM)}
    pour = Pour(args)
    code = EXIT_ERROR
    try:
        with pour.timer.stage('startup'):
            pour.start()
            pour.connect()
        pour.run_scenario()
        pour.stop_nodes()
        code = pour.evaluate()
    except Interrupted as interrupt:
        step_line(f'interrupted by {interrupt}: stopping every process')
        code = 128 + interrupt.signum
    except Exception as error:  # noqa: BLE001 - every failure ends in a clean shutdown
        step_line(f'FAILED: {error}')
        code = EXIT_ERROR
    finally:
        # A second signal must not cut the clean-up short; it stays bounded (stop timeouts).
        for sig in previous:
            signal.signal(sig, signal.SIG_IGN)
        try:
            pour.shutdown()
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    step_line(f'done in {pour.timer.elapsed():.1f} s, exit status {code}')
    return code


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``slosh-pour`` and ``ros2 run slosh_bringup pour``."""
    args = build_parser().parse_args(argv)
    if args.gains is None and args.seed < 0:
        build_parser().error('--seed must be >= 0')
    if args.hold_time < 0:
        build_parser().error('--hold-time must be >= 0')
    if not 0 <= args.live_port <= 65535:
        build_parser().error('--live-port must lie in [0, 65535]')
    if not (math.isfinite(args.flow_rate) and args.flow_rate >= 0.0):
        build_parser().error('--flow-rate must be finite and >= 0 m^3/s')
    if not (math.isfinite(args.pour_timeout) and args.pour_timeout >= 0.0):
        build_parser().error('--pour-timeout must be finite and >= 0 s')
    if not args.no_outpour:
        try:
            commanded_volume(args, load_pour_description(args.model_file)[1].config.system)
        except (ValueError, OSError) as error:
            build_parser().error(str(error))
    return run(args)


if __name__ == '__main__':
    sys.exit(main())
