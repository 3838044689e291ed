"""End-to-end tests of ``slosh-pour`` in real processes (plant, controller, tuner, recorder).

The pour allocates its own ROS domain (the session's is locked by this process, so it gets
another one). Every process a test starts carries a unique ``SLOSH_POUR_TEST`` token in its
environment, inherited by the nodes the pour starts, so orphans are found however they
escaped.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import sys
import time
import uuid
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from slosh_bringup.pour import RECORDER_PRIORITY, STATE_TIMEOUT_MAX
from slosh_common.polling import wait_until
from slosh_common.processes import ManagedProcess, domain_of_port, find_processes_with_env
from slosh_common.scheduling import fifo_refusal

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TOKEN_ENV = 'SLOSH_POUR_TEST'
PAPER_PID = ('1.8566', '0.5634', '2.4191')
JOINT_NAMES = ['arm_joint_1', 'arm_joint_2', 'tank_joint']
TOPICS = ('/joint_states', '/effort_controller/commands', '/slosh_plant_sim/liquid_state',
          '/slosh_controller/status', '/clock')
CONTRACT_PHASE_KEYS = {'max_abs_eta', 'min_tank_angle', 'max_tank_angle',
                       'max_abs_generalized_force', 'settling_time', 'spilled'}
EXPECTED_FIGURES = 21  # 10 per phase (Figs. 3-12 or 3-7, 10-14) and the overview
OUTPOUR_FIGURES = EXPECTED_FIGURES + 1  # and outpour.png
POUR_ERROR_GOAL = 0.02
"""|pour error| of a model-only pour on the nominal plant (issue 15's table)."""
POUR_TIMEOUT = 900.0


def _pour_argv(out: Path, *extra: str, cache_dir: Path | None = None) -> list[str]:
    """``slosh-pour --out out`` with ``extra``, its offline columns cached in ``cache_dir``.

    The default cache lies beside ``out``: the test's own.
    """
    script = shutil.which('slosh-pour')
    head = [script] if script else [sys.executable, '-m', 'slosh_bringup.pour']
    cache = cache_dir or out.parent / 'cache'
    return [*head, '--out', str(out), '--cache-dir', str(cache), *extra]


@pytest.fixture(scope='session')
def column_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One offline-column cache for the pours of this session, shared by its xdist workers.

    A column (the paper's gains, a reference's tuning) is computed by the first pour that
    needs it and read by the next (two pours that miss it at once both compute it, and the
    cache's writes are atomic); the cache's own behaviour (hits, misses, corrupt entries,
    bit-identical columns) is tested in test_post_processing.py.
    """
    root = tmp_path_factory.getbasetemp()
    if os.environ.get('PYTEST_XDIST_WORKER'):  # the workers' temporary roots share a parent
        root = root.parent
    cache = root / 'offline_columns'
    cache.mkdir(exist_ok=True)
    return cache


def _start(argv: list[str], tmp_path: Path, token: str) -> ManagedProcess:
    env = dict(os.environ)
    env[TOKEN_ENV] = token
    env.pop('ROS_DOMAIN_ID', None)
    return ManagedProcess(argv, env=env, log_path=tmp_path / 'pour.log', name='pour').start()


def _orphans(token: str) -> list[int]:
    return find_processes_with_env(TOKEN_ENV, token)


def _domain(log: str) -> int:
    match = re.search(r'ROS_DOMAIN_ID (\d+)', log)
    assert match, f'the pour did not report its domain:\n{log}'
    return int(match.group(1))


def _port_files_of(domain: int) -> list[str]:
    found = []
    for name in os.listdir('/dev/shm'):
        match = re.match(r'^(?:sem\.)?fastrtps_port(\d+)', name)
        if match and domain_of_port(int(match.group(1))) == domain:
            found.append(name)
    return found


def _finish(process: ManagedProcess, token: str, timeout: float) -> int:
    try:
        code = process.wait(timeout)
        assert code is not None, f'the pour did not end within {timeout:g} s:\n' \
                                 f'{process.log_text()[-3000:]}'
        return code
    finally:
        process.stop()
        try:
            wait_until(lambda: not _orphans(token), 10.0, 'the processes of the pour to exit')
        except TimeoutError:
            leftovers = _orphans(token)
            for pid in leftovers:
                os.kill(pid, signal.SIGKILL)
            pytest.fail(f'processes outlived the pour: {leftovers}')


def _check_png(path: Path) -> None:
    import matplotlib.image as mpimg
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n', f'{path.name} is not a PNG'
    assert len(data) > 10_000, f'{path.name} is only {len(data)} bytes'
    image = mpimg.imread(path)
    height, width = image.shape[:2]
    assert height >= 300 and width >= 400, f'{path.name} is {width}x{height}'
    assert np.ptp(image[..., :3]) > 0.1, f'{path.name} is blank'


def _check_recording(path: Path, summary: dict) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    counts = dict.fromkeys(TOPICS, 0)
    stamps = []
    names = set()
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for schema, channel, message, msg in reader.iter_decoded_messages(topics=TOPICS):
            assert (schema.encoding, channel.message_encoding) == ('ros2msg', 'cdr')
            counts[channel.topic] += 1
            if channel.topic == '/joint_states':
                names.add(tuple(msg.name))
                stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                assert message.publish_time == stamp
                stamps.append(stamp * 1e-9)
    assert names == {tuple(JOINT_NAMES)}, f'recorded joint names {names}'
    assert counts == {t: summary['recording']['messages'][t] for t in TOPICS}, (
        counts, summary['recording'])
    steps = round((max(stamps) - min(stamps)) / 1e-3) + 1
    # Lockstep: plant time advances by exactly one 1 ms step per state, so every stamp lies
    # on the grid, and a state republished while the plant waits repeats its stamp. How many
    # of them the recorder received is no lockstep measure (see below).
    offsets = (np.array(sorted(set(stamps))) - min(stamps)) / 1e-3
    assert np.max(np.abs(offsets - np.round(offsets))) < 1e-3, 'a stamp off the 1 ms grid'
    assert counts['/joint_states'] <= 1.02 * steps + 50
    # The other topics are recorded too. Their counts are no delivery measure: a reliable
    # reader that falls more than a writer's history (1 s) behind on a loaded machine loses
    # samples, and the recorder is no lockstep partner of the plant.
    for topic in TOPICS[1:]:
        assert counts[topic] > 0, (topic, counts)


def _check_scene(path: Path, summary: dict) -> float:
    """Check /slosh/scene (foxglove.SceneUpdate at 50 Hz of plant time); return the span, s."""
    from mcap.reader import make_reader

    from slosh_analysis.scene import SCENE_RATE, SCENE_TOPIC, scene_decoder
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        info = reader.get_summary()
        channel = next(c for c in info.channels.values() if c.topic == SCENE_TOPIC)
        schema = info.schemas[channel.schema_id]
        assert (schema.name, schema.encoding, channel.message_encoding) == (
            'foxglove.SceneUpdate', 'protobuf', 'protobuf')
        decode = scene_decoder(schema.data)
        stamps = [m.publish_time for _, _, m in reader.iter_messages(topics=['/joint_states'])]
        scenes = [(m.publish_time, decode(m.data))
                  for _, _, m in reader.iter_messages(topics=[SCENE_TOPIC])]
    span = (max(stamps) - min(stamps)) * 1e-9
    assert abs(len(scenes) - (span * SCENE_RATE + 1)) <= 1, (len(scenes), span)
    assert summary['recording']['messages'][SCENE_TOPIC] == len(scenes)
    assert np.diff([t for t, _ in scenes]) == pytest.approx(1e9 / SCENE_RATE, abs=1)
    for _, scene in scenes[::100]:
        assert {e['id'] for e in scene['entities']} == {'arm', 'tank', 'liquid'}
    return span


def _check_animation(out: Path, summary: dict, span: float) -> None:
    """Check figures/pour.gif: 25 fps of the recorded plant time, at most 8 MB."""
    from PIL import Image

    from slosh_analysis.animation import FRAME_RATE
    gif = out / 'figures' / 'pour.gif'
    with Image.open(gif) as image:
        frames = image.n_frames
        first = np.asarray(image.convert('RGB'))
        image.seek(frames // 2)
        middle = np.asarray(image.convert('RGB'))
    assert abs(frames - (span * FRAME_RATE + 1)) <= 1, (frames, span)
    assert summary['animation']['frames'] == frames
    assert gif.stat().st_size <= 8_000_000
    assert np.abs(first.astype(int) - middle).max() > 100, 'the animation does not move'


def _check_outpour(summary: dict) -> None:
    """Phase II by the plant's truth: the pour error within the goal, no dribble, no spill."""
    out = summary['outpour']
    assert out is not None and set(out) >= {
        'commanded_volume', 'poured_volume', 'pour_error', 'duration', 'peak_flow_rate',
        'dribbles', 'spilled_volume_tilting'}
    assert out['commanded_volume'] == pytest.approx(0.2 * 2.744e-3)
    assert abs(out['pour_error']) <= POUR_ERROR_GOAL, out
    assert out['dribbles'] == 0 and out['spilled_volume_tilting'] == 0.0, out
    assert out['flow_stopped'] and out['peak_flow_rate'] > 0.0 and out['duration'] > 0.0
    assert summary['actions']['pour']['success'] is True, summary['actions']['pour']
    # The backward tilt starts at the pouring angle, past eta_c, and holds (8) and (9)
    # against eta_c at the volume left once the stream has stopped.
    backward = summary['backward']
    assert backward['min_tank_angle'] < -summary['eta_c']
    assert backward['critical_angle'] > summary['eta_c']
    assert backward['eta_margin'] >= 0.0 and backward['tank_margin'] >= 0.0


def _check_summary(summary: dict, tuned: bool, eta_c: float = 0.404,
                   outpour: bool = False) -> None:
    assert set(summary) >= {'gains', 'tuning', 'forward', 'backward', 'spilled',
                            'constraints_held', 'paper_gains', 'outpour'}
    assert set(summary['gains']) == {'p', 'i', 'd'}
    if tuned:
        assert summary['tuning']['elapsed'] >= 0.0
        assert summary['tuning']['evaluations'] >= 1
        # The gains in force are the tuner's result, read back from the controller.
        assert [summary['gains'][k] for k in 'pid'] == [summary['tuning'][k] for k in 'pid']
    else:
        # The controller started with other gains (other_gains_params): the paper's are in
        # force only if the pour set them, and the summary has them from the controller.
        assert summary['tuning'] is None
        assert [summary['gains'][k] for k in 'pid'] == pytest.approx(
            [float(v) for v in PAPER_PID])
    assert summary['eta_c'] == pytest.approx(eta_c)
    if outpour:
        _check_outpour(summary)
    else:
        assert summary['outpour'] is None
    for phase in ('forward', 'backward'):
        data = summary[phase]
        assert set(data) >= CONTRACT_PHASE_KEYS, phase
        assert len(data['max_abs_generalized_force']) == 3
        assert data['spilled'] is False and data['spilled_volume'] == 0.0
        assert data['constraints_held'] is True, phase
        if phase == 'forward' or not outpour:
            assert 0.0 < data['max_abs_eta'] <= eta_c
            assert -eta_c <= data['min_tank_angle'] <= data['max_tank_angle'] <= eta_c
        assert all(u <= limit for u, limit in zip(data['max_abs_generalized_force'],
                                                  summary['torque_limits']))
        assert summary['actions'][phase]['success'] is True
    # The forward tilt really tilts: q_t reaches most of the way to -eta_c.
    assert summary['forward']['min_tank_angle'] < -0.9 * eta_c
    assert summary['spilled'] is False
    assert summary['constraints_held'] is True
    paper = summary['paper_gains']
    assert paper is not None and set(paper['forward']) >= CONTRACT_PHASE_KEYS
    assert paper['constraints_held'] is True
    _check_timing(summary)


def _check_timing(summary: dict) -> None:
    """Every stage of the contract that ran has its seconds; the run's ones add up."""
    from slosh_bringup.stage_timer import TIMING_STAGES
    timing = summary['timing']
    assert list(timing) == [*TIMING_STAGES, 'total'], timing
    ran = ['startup', 'tuning', 'forward', 'pour', 'backward', 'recording', 'figures']
    assert all(timing[stage] > 0.0 for stage in ran), timing
    assert (timing['animation'] is None) == (summary['animation'] is None), timing
    # The scenario's stages follow one another: the total holds them all (and more).
    sequential = sum(timing[stage] for stage in ran[:6])
    assert sequential < timing['total'] == summary['wall_time'], timing
    steps = {step['name']: step['wall_elapsed'] for step in summary['steps']}
    assert timing['backward'] == pytest.approx(steps['backward'], abs=1e-9)
    columns = summary['offline_columns']  # a session's cache: an earlier pour may hold some
    assert 'paper' in columns['cached'] + columns['computed'], columns
    assert (timing['offline_columns'] is not None) == bool(columns['computed']), timing


def _check_run(out: Path, code: int, log: str, tuned: bool, eta_c: float = 0.404,
               outpour: bool = False) -> dict:
    assert code == 0, f'exit status {code}:\n{log[-4000:]}'
    summary = json.loads((out / 'summary.json').read_text())
    _check_summary(summary, tuned, eta_c, outpour)
    figures = sorted((out / 'figures').glob('*.png'))
    assert len(figures) == (OUTPOUR_FIGURES if outpour else EXPECTED_FIGURES), [
        f.name for f in figures]
    assert sorted(summary['figures']) == [f.name for f in figures]
    for figure in figures:
        _check_png(figure)
    _check_recording(out / 'recording.mcap', summary)
    span = _check_scene(out / 'recording.mcap', summary)
    if summary['animation'] is None:
        assert not (out / 'figures' / 'pour.gif').exists()
    else:
        _check_animation(out, summary, span)
    for node in ('slosh_plant_sim', 'slosh_controller', 'slosh_tuner'):
        assert (out / 'logs' / f'{node}.log').is_file(), node
    # The controller started unconfigured, and the pour configured and activated it (#27).
    controller_log = (out / 'logs' / 'slosh_controller.log').read_text()
    steps = ['unconfigured: ros2 lifecycle set', 'configured (inactive)', 'active: commanding']
    assert all(step in controller_log for step in steps), controller_log[-3000:]
    assert sorted(steps, key=controller_log.index) == steps, controller_log[-3000:]
    assert '/slosh_controller configured and activated' in log
    assert 'verdict' in log and 'PASS' in log
    assert bool(re.search(r'^pour error [+-]\d+\.\d+ %', log, re.MULTILINE)) == outpour
    assert not _port_files_of(_domain(log)), 'Fast DDS port files of the run remain'
    return summary


def _watch_live(process: ManagedProcess) -> Future:
    """Connect a Foxglove WebSocket client to the pour's live view; ≥ 20 scene messages."""
    from slosh_testing.foxglove_client import receive

    def watch():
        pattern = re.compile(r'live view: (ws://127\.0\.0\.1:\d+)')
        wait_until(lambda: pattern.search(process.log_text()) or not process.running(), 120.0,
                   'the pour to print its live URL')
        match = pattern.search(process.log_text())
        assert match, process.log_text()[-3000:]
        return receive(match.group(1), '/slosh/scene', 20, POUR_TIMEOUT)
    return ThreadPoolExecutor(1).submit(watch)


def _params_file(tmp_path: Path, **controller: str) -> Path:
    """The pour's parameter file with the controller's ``name: value`` lines replaced."""
    from slosh_bringup.nodes import find_params_file
    text = find_params_file().read_text()
    head, _, tail = text.partition('slosh_controller:')
    for name, value in controller.items():
        tail, count = re.subn(rf'^(\s+{re.escape(name)}:\s*)\S+', rf'\g<1>{value}', tail,
                              count=1, flags=re.MULTILINE)
        if not count:  # not in the file: a new line under ros__parameters
            tail = tail.replace('ros__parameters:\n', f'ros__parameters:\n    {name}: {value}\n',
                                1)
    path = tmp_path / 'slosh.yaml'
    path.write_text(head + 'slosh_controller:' + tail)
    return path


# Gains the controller starts with instead of the paper's (stable; the tuner's seed-2 result).
OTHER_GAINS = {'p': '1.1874', 'i': '0.8430', 'd': '0.5743'}
# The forward window (the tilt, which ends once |e_t| <= 0.01 rad, ~7.9 s, plus the hold)
# must outlast the paper gains' settling of eta (8.4 s offline).
SETTLING_HOLD = '2.0'


def test_pour_with_paper_gains(tmp_path: Path, column_cache: Path) -> None:
    token = uuid.uuid4().hex
    out = tmp_path / 'run'
    start = time.monotonic()
    params = _params_file(tmp_path, **OTHER_GAINS)
    process = _start(_pour_argv(out, '--gains', *PAPER_PID, '--params-file', str(params),
                                '--no-outpour', '--hold-time', SETTLING_HOLD, '--live',
                                '--live-port', '0', '--tank-reference', 'step',
                                cache_dir=column_cache), tmp_path, token)
    live = _watch_live(process)
    code = _finish(process, token, POUR_TIMEOUT)
    summary = _check_run(out, code, process.log_text(), tuned=False)
    assert live.result(timeout=30.0).received >= 20
    assert summary['live']['sent'] >= 20 and summary['live']['errors'] == 0
    # One settling time: the pour's, by the conventions (eta(inf) = eta_c, from the goal's
    # start), is the offline closed loop's for the same gains.
    ours = summary['forward']['settling_time']
    offline = summary['paper_gains']['forward']['settling_time']
    assert ours is not None and offline is not None, (ours, offline)
    assert ours == pytest.approx(offline, rel=0.01), (ours, offline)
    assert summary['forward']['settling_final_eta'] == pytest.approx(summary['eta_c'])
    assert summary['backward']['settling_final_eta'] == 0.0
    print(f'pour with --gains: forward settling {ours:.3f} s (offline {offline:.3f} s); '
          f'{time.monotonic() - start:.1f} s wall, of which '
          f'{summary["animation"]["seconds"]:.1f} s for the {summary["animation"]["frames"]}'
          f'-frame animation')


def test_pour_with_tuning(tmp_path: Path, column_cache: Path) -> None:
    """What `make demo` runs: tune, then pour 20 % (forward tilt, Pour, backward tilt)."""
    token = uuid.uuid4().hex
    out = tmp_path / 'run'
    process = _start(_pour_argv(out, '--seed', '1', '--no-animation', cache_dir=column_cache),
                     tmp_path, token)
    code = _finish(process, token, POUR_TIMEOUT)
    summary = _check_run(out, code, process.log_text(), tuned=True, outpour=True)
    assert summary['tuning']['applied'] is True
    assert summary['animation'] is None
    print(f"pour of 20 %: error {100 * summary['outpour']['pour_error']:+.2f} %, cycle "
          f"{summary['cycle_time']} s of plant time")


def _start_until_forward_tilt(tmp_path: Path, token: str) -> ManagedProcess:
    """Start a --gains pour and return it once it has started the forward tilt."""
    process = _start(_pour_argv(tmp_path / 'run', '--gains', *PAPER_PID), tmp_path, token)
    try:
        wait_until(lambda: 'tilting forward' in process.log_text() or not process.running(),
                   120.0, 'the pour to start the forward tilt')
    except TimeoutError:
        process.stop()
        raise
    assert process.running(), process.log_text()[-3000:]
    return process


# The longest a pour may take to stop: every node stopped in turn, each given stop_timeout
# (5 s) per signal before SIGTERM and SIGKILL. A hang, not a speed, is what this bounds.
STOP_BOUND = 4 * 2 * 5.0 + 20.0


def test_sigint_mid_run_stops_everything(tmp_path: Path) -> None:
    token = uuid.uuid4().hex
    process = _start_until_forward_tilt(tmp_path, token)
    os.kill(process.pid, signal.SIGINT)  # Ctrl-C reaches the script; its children have
    code = _finish(process, token, STOP_BOUND)  # their own sessions
    log = process.log_text()
    assert code == 128 + signal.SIGINT, f'exit status {code}:\n{log[-3000:]}'
    assert 'interrupted by SIGINT' in log
    assert not _port_files_of(_domain(log)), 'Fast DDS port files of the run remain'


def test_sigterm_before_ready_stops_everything(tmp_path: Path) -> None:
    token = uuid.uuid4().hex
    process = _start(_pour_argv(tmp_path / 'run', '--gains', *PAPER_PID),
                     tmp_path, token)
    wait_until(lambda: 'started slosh_tuner' in process.log_text() or not process.running(),
               60.0, 'the pour to start its nodes')
    os.kill(process.pid, signal.SIGTERM)
    code = _finish(process, token, STOP_BOUND)
    assert code == 128 + signal.SIGTERM, process.log_text()[-3000:]


def test_node_that_exits_at_once_is_named(tmp_path: Path) -> None:
    token = uuid.uuid4().hex
    failing = f"{sys.executable} -c 'import sys; print(\"plant broke\"); sys.exit(3)'"
    process = _start(_pour_argv(tmp_path / 'run', '--gains', *PAPER_PID,
                                '--plant-executable', failing), tmp_path, token)
    code = _finish(process, token, 120.0)
    log = process.log_text()
    assert code == 2, log
    assert 'slosh_plant_sim exited early with status 3' in log, log
    assert 'slosh_plant_sim.log' in log and 'plant broke' in log, log


def test_node_that_never_comes_up_is_named(tmp_path: Path) -> None:
    token = uuid.uuid4().hex
    process = _start(_pour_argv(tmp_path / 'run', '--gains', *PAPER_PID,
                                '--startup-timeout', '5', '--tuner-executable',
                                f"{sys.executable} -c 'import time; time.sleep(600)'"),
                     tmp_path, token)
    code = _finish(process, token, 120.0)
    log = process.log_text()
    assert code == 2, log
    assert ('slosh_tuner never came up within 5 s: service /slosh_tuner/tune_pid not '
            'available') in log, log


def test_realtime_pour_with_tilt_timeouts_fails_with_exit_1(tmp_path: Path,
                                                            column_cache: Path) -> None:
    """--realtime end to end, and the FAIL verdict with exit status 1.

    The forward tilt times out (2.5 s of phase time; the arm motion takes 2 s, the paper's
    gains settle the tank later), so the pour runs through, reports FAIL and exits with 1.
    The controller waits up to the largest state_timeout for a state, so a stall of the
    realtime loop on a loaded machine does not turn the timeout into "stale". Where FIFO is
    permitted the pour's own process (the recorder) runs under it while the nodes run: beside
    a busy loop it otherwise fell so far behind the 1 kHz messages that the replies to its
    service calls came after 30 s.
    """
    token = uuid.uuid4().hex
    out = tmp_path / 'run'
    params = _params_file(tmp_path, default_tilt_timeout='2.5',
                          state_timeout=repr(STATE_TIMEOUT_MAX))
    process = _start(_pour_argv(out, '--realtime', '--gains', *PAPER_PID, '--params-file',
                                str(params), '--no-outpour', '--hold-time', '0.5',
                                '--no-animation', cache_dir=column_cache), tmp_path, token)
    code = _finish(process, token, POUR_TIMEOUT)
    log = process.log_text()
    assert code == 1, f'exit status {code}:\n{log[-4000:]}'
    assert re.search(r'verdict\s*\|\s*FAIL', log), log[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['mode'] == 'realtime' and summary['passed'] is False
    assert summary['actions_succeeded'] is False
    forward = summary['actions']['forward']
    assert forward['success'] is False and 'timed out' in forward['message'], forward
    # The controller's own account, in phase time: the goal ran for its whole 2.5 s.
    assert 'timed out after 2.5 s' in forward['message'], forward
    # The realtime plant ran through both tilts and the hold: its clock, as the pour saw it,
    # covers at least the forward timeout plus the hold (the pour observes plant time a few ms
    # late at each end, so a single step's span is no exact measure of the goal's).
    steps = {step['name']: step for step in summary['steps']}
    assert steps['backward']['plant_end'] - steps['forward']['plant_start'] >= 2.5 + 0.5
    assert steps['backward']['plant_end'] > steps['hold']['plant_end']
    assert summary['recording']['messages']['/joint_states'] > 0
    assert summary['recording']['scheduling'] == (
        'normal' if fifo_refusal(RECORDER_PRIORITY) else f'SCHED_FIFO {RECORDER_PRIORITY}')
    assert not _port_files_of(_domain(log)), 'Fast DDS port files of the run remain'


def test_a_node_that_dies_mid_pour_is_named(tmp_path: Path) -> None:
    token = uuid.uuid4().hex
    process = _start_until_forward_tilt(tmp_path, token)
    match = re.search(r'started slosh_controller \(pid (\d+)\)', process.log_text())
    assert match, process.log_text()[-3000:]
    os.killpg(int(match.group(1)), signal.SIGKILL)  # each node has its own process group
    code = _finish(process, token, 120.0)
    log = process.log_text()
    assert code == 2, f'exit status {code}:\n{log[-3000:]}'
    assert f'slosh_controller exited early with status {-signal.SIGKILL}' in log, log[-3000:]
    assert 'slosh_controller.log' in log, log[-3000:]
    assert not _port_files_of(_domain(log)), 'Fast DDS port files of the run remain'


def test_pour_of_the_second_system(tmp_path: Path, column_cache: Path) -> None:
    """`slosh-pour --model-file compact_arm` tunes, pours and passes (#10)."""
    from slosh_model.description import load_description
    description = load_description('compact_arm')
    token = uuid.uuid4().hex
    out = tmp_path / 'run'
    # 100 evaluations find the gains that 800 do (seed 1: p, i, d = 9.1567, 11.7469, 2.4615).
    process = _start(_pour_argv(out, '--model-file', 'compact_arm', '--seed', '1',
                                '--tune-max-evaluations', '100', '--no-outpour',
                                '--hold-time', '1.0', '--no-animation', cache_dir=column_cache),
                     tmp_path, token)
    code = _finish(process, token, POUR_TIMEOUT)
    summary = _check_run(out, code, process.log_text(), tuned=True,
                         eta_c=description.config.design.critical_angle)
    assert summary['model_id'] == description.model_id
    assert Path(summary['model_file']).resolve() == Path(description.source).resolve()
    assert summary['torque_limits'] == pytest.approx(description.config.design.torque_limits)
    assert f'every node runs model_id {description.model_id}' in process.log_text()


def test_pour_refuses_a_node_with_another_model_id(tmp_path: Path) -> None:
    """A plant started on another description: the pour names it and moves nothing."""
    from slosh_model.description import load_description
    token = uuid.uuid4().hex
    out = tmp_path / 'run'
    plant = f'{shutil.which("slosh-plant-sim")} --ros-args -p model_file:=compact_arm'
    process = _start(_pour_argv(out, '--gains', *PAPER_PID, '--plant-executable', plant),
                     tmp_path, token)
    code = _finish(process, token, POUR_TIMEOUT)
    log = process.log_text()
    assert code == 2, log[-3000:]
    expected = load_description('compact_arm').model_id
    assert f"model_id mismatch: /slosh_plant_sim runs '{expected}', but" in log, log[-3000:]
    assert '/slosh_controller runs' not in log and '/slosh_tuner runs' not in log
    assert 'resetting the plant' not in log  # refused before anything moved
