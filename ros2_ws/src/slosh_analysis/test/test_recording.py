"""Unit tests of the ROS-free parts of recording and analysis: definitions, metrics, summary."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from slosh_analysis.analysis import PhaseWindow, RunSeries, phase_metrics, phase_windows
from slosh_analysis.message_definitions import (
    SEPARATOR,
    full_definition,
    ros2msg_dependencies,
)
from slosh_analysis.recorder import RECORDED_TOPICS, Recorder
from slosh_analysis.summary import format_table, json_ready, write_summary


def test_dependencies_skip_constants_and_primitives() -> None:
    text = ('uint8 IDLE=0\nstd_msgs/Header header  # c\nfloat64[3] x\nConstraintReport r\n'
            'string<=5 s\nbuiltin_interfaces/Time[] t\n')
    assert ros2msg_dependencies(text, 'slosh_msgs') == [
        'std_msgs/Header', 'slosh_msgs/ConstraintReport', 'builtin_interfaces/Time']


@pytest.mark.parametrize('topic', RECORDED_TOPICS, ids=lambda t: t.name)
def test_full_definitions_decode_with_mcap_ros2(topic) -> None:
    from mcap_ros2._dynamic import generate_dynamic
    text = full_definition(topic.type_name)
    decoders = generate_dynamic(topic.type_name, text)
    assert topic.type_name in decoders
    if topic.stamped and topic.type_name != 'rosgraph_msgs/msg/Clock':
        assert f'{SEPARATOR}\nMSG: std_msgs/Header\n' in text
        assert f'{SEPARATOR}\nMSG: builtin_interfaces/Time\n' in text
        assert text.count('MSG: builtin_interfaces/Time') == 1


def test_a_joint_state_without_a_readable_stamp_is_not_kept() -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    recorder = Recorder(node=None)  # the callbacks need no node; subscribe() does
    recorder.start()
    msg = JointState(name=['a'], position=[1.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345_000_000
    for data in (b'\x00\x01\x00\x00\x01', b'\x00\x07' + serialize_message(msg)[2:]):
        recorder._on_joint_state(data)
    assert recorder.counts()['/joint_states'] == 0 and recorder.plant_time is None
    recorder._on_joint_state(serialize_message(msg))
    assert recorder.counts()['/joint_states'] == 1 and recorder.plant_time == 12.345
    assert recorder.seen['/joint_states'] == 3


def _series(n: int = 2001, eta_peak: float = 0.3, saturate: bool = False) -> RunSeries:
    t = np.arange(n) * 1e-3
    q_t = -0.4 * (1.0 - np.exp(-t / 0.2))
    q = np.stack([np.full(n, 1.0), np.full(n, -1.0), q_t - 0.0], axis=1)
    eta = eta_peak * np.sin(np.pi * t / t[-1]) ** 2 - q_t * 0
    saturated = np.zeros((n, 3), bool)
    saturated[5, 2] = saturate
    return RunSeries(
        joint_names=['arm_joint_1', 'arm_joint_2', 'tank_joint'], t=t, q=q,
        effort=np.zeros((n, 3)), status_t=t, phase=np.ones(n, int), phase_time=t,
        tank_reference=np.full(n, -0.404), tracking_error=np.full((n, 3), 1e-3),
        generalized_force=np.ones((n, 3)), saturated=saturated, liquid_t=t,
        liquid_angle=eta + q_t, eta=eta, spilling=np.zeros(n, bool),
        spill_episodes=np.zeros(n, int), joint_state_messages=n)


def test_phase_metrics_of_a_clean_phase() -> None:
    series = _series()
    window = PhaseWindow('forward', 0.0, math.inf, 0.404)
    metrics = phase_metrics(series, window, 0.404, (10.0, 10.0, 10.0))
    assert metrics['max_abs_eta'] == pytest.approx(0.3, rel=1e-3)
    assert metrics['min_tank_angle'] == pytest.approx(series.q[-1, 2])
    assert metrics['max_abs_generalized_force'] == [1.0, 1.0, 1.0]
    assert metrics['tracking_rms']['arm'] == pytest.approx(1e-3)
    assert metrics['constraints_held'] and not metrics['spilled']
    # eta(inf) = eta_c forward: eta ends at 0, so it never settled.
    assert metrics['settling_time'] is None


def test_saturation_or_spill_fails_the_phase() -> None:
    window = PhaseWindow('forward', 0.0, math.inf, 0.404)
    saturated = phase_metrics(_series(saturate=True), window, 0.404, (10.0, 10.0, 10.0))
    assert not saturated['constraints']['torque'] and not saturated['constraints_held']
    spilled = phase_metrics(_series(eta_peak=0.5), window, 0.404, (10.0, 10.0, 10.0))
    assert spilled['spilled'] and not spilled['constraints']['eta']


def test_summary_json_is_strict_and_table_readable(tmp_path) -> None:
    phase = {'max_abs_eta': 0.39, 'min_tank_angle': -0.395, 'max_tank_angle': 0.01,
             'max_abs_generalized_force': [154.3, 95.9, 1.3], 'settling_time': math.inf,
             'spilled': False, 'constraints_held': True,
             'tracking_rms': {'arm': 1e-4, 'tank': 0.1}}
    summary = {'gains': {'p': 1.0, 'i': 2.0, 'd': 3.0}, 'tuning': None, 'forward': phase,
               'backward': dict(phase, settling_time=2.5), 'spilled': False,
               'constraints_held': True, 'paper_gains': None, 'eta_c': 0.404,
               'torque_limits': [572.79, 191.69, 12.96], 'passed': True,
               'value': np.float64(math.nan)}
    path = write_summary(summary, tmp_path / 'summary.json')
    loaded = json.loads(path.read_text())
    assert loaded['forward']['settling_time'] is None and loaded['value'] is None
    table = format_table(loaded)
    assert 'not settled' in table and '2.500 s' in table and 'PASS' in table
    assert 'skipped (--gains)' in table
    assert json_ready((np.arange(2),)) == [[0, 1]]


def _series_of(result, start: float) -> RunSeries:
    """One offline closed-loop run as a recorded series, its goal starting at ``start``."""
    t = result.t + start
    n = len(t)
    return RunSeries(
        joint_names=['arm_joint_1', 'arm_joint_2', 'tank_joint'], t=t, q=result.q[:, :3],
        effort=result.effort, status_t=t, phase=np.ones(n, int), phase_time=result.t,
        tank_reference=np.full(n, -0.404), tracking_error=np.zeros((n, 3)),
        generalized_force=result.generalized_force, saturated=np.zeros((n, 3), bool),
        liquid_t=t, liquid_angle=result.q[:, 3], eta=result.eta, spilling=np.zeros(n, bool),
        spill_episodes=np.zeros(n, int), joint_state_messages=n)


def test_the_pour_settling_time_is_the_offline_closed_loops() -> None:
    """Same run, same figure: eta(inf) = eta_c forward, measured from the goal's start."""
    from slosh_controller.closed_loop import forward_tilt, simulate_tilt
    from slosh_controller.law import PidGains
    from slosh_model.description import load_config
    design = load_config().design
    f1, f2, f3 = design.paper_gains
    result = simulate_tilt(PidGains(p=f1, i=f3, d=f2), forward_tilt())
    offline = float(result.settling_time)
    assert 5.0 < offline < result.t[-1]
    eta_c = design.critical_angle
    limits = design.torque_limits
    series = _series_of(result, start=12.5)
    window = PhaseWindow('forward', 12.5, math.inf, eta_c)
    assert phase_metrics(series, window, eta_c, limits)['settling_time'] == offline
    # A window that ends before eta settles: not settled (None), not a number.
    short = PhaseWindow('forward', 12.5, 12.5 + offline - 0.5, eta_c)
    assert phase_metrics(series, short, eta_c, limits)['settling_time'] is None


def _poured_series() -> tuple[RunSeries, list]:
    """A run with phase II: forward 0-2 s, pour 2-6 s (flow 3-6.5 s), backward 6-10 s.

    eta is beyond eta_c through the pour and the stream's tail, and within it after.
    """
    from types import SimpleNamespace
    n = 10001
    t = np.arange(n) * 1e-3
    q_t = np.interp(t, [0.0, 2.0, 5.0, 6.0, 8.0, 10.0], [0.0, -0.4, -0.7, -0.7, 0.0, 0.0])
    eta = np.where((t >= 2.5) & (t < 6.5), 0.6, -q_t * 0.5)
    rate = np.where((t >= 3.0) & (t < 6.5), 1e-4, 0.0)
    cumulative = np.concatenate([[0.0], np.cumsum(rate[1:] * 1e-3)])
    phase = np.select([t < 2.0, t < 6.0], [1, 3], 2)
    series = RunSeries(
        joint_names=['arm_joint_1', 'arm_joint_2', 'tank_joint'], t=t,
        q=np.stack([np.ones(n), -np.ones(n), q_t], axis=1), effort=np.zeros((n, 3)),
        status_t=t, phase=phase, phase_time=t, tank_reference=q_t,
        tracking_error=np.zeros((n, 3)), generalized_force=np.ones((n, 3)),
        saturated=np.zeros((n, 3), bool), liquid_t=t, liquid_angle=eta + q_t, eta=eta,
        spilling=np.zeros(n, bool), spill_episodes=np.zeros(n, int), joint_state_messages=n,
        volume=2.744e-3 - cumulative, head=np.where(rate > 0, 0.004, 0.0),
        outflow_rate=rate, poured_volume=cumulative)
    records = [SimpleNamespace(name='forward', plant_start=0.0),
               SimpleNamespace(name='pour', plant_start=2.0),
               SimpleNamespace(name='backward', plant_start=6.0)]
    return series, records


def test_phase_two_windows_check_the_backward_tilt_once_the_stream_stopped(tmp_path) -> None:
    from slosh_analysis.figures import write_figures
    from slosh_analysis.outpour import outpour_metrics
    series, records = _poured_series()
    out = outpour_metrics(series.liquid_t, series.outflow_rate, series.poured_volume, 3.5e-4,
                          2.0, 6.0)
    assert out['flow_end'] == pytest.approx(6.5) and out['dribbles'] == 0
    windows = phase_windows(series, records, 0.404, out['flow_end'])
    assert [(w.name, w.start) for w in windows] == [('forward', 0.0), ('pour', 2.0),
                                                    ('backward', 6.0)]
    limits = (10.0, 10.0, 10.0)
    # Backward: eta_c at the volume left, above the design's (docs/OUTPOURING.md).
    eta_c = {'forward': 0.404, 'pour': 0.404, 'backward': 0.55}
    metrics = {w.name: phase_metrics(series, w, eta_c[w.name], limits) for w in windows}
    # Phase II is meant to pass the rim: only the torque limits are checked there.
    assert metrics['pour']['constraints_held'] and not metrics['pour']['spilled']
    assert metrics['pour']['max_abs_eta'] == pytest.approx(0.6)
    # Backward: the tail of the stream (6-6.5 s) is the pour's; after it, the bounds hold.
    assert metrics['backward']['constraints_held'] and not metrics['backward']['spilled']
    assert metrics['backward']['spilled_volume'] == 0.0
    assert metrics['forward']['constraints_held']
    # Without the stream's end the backward tilt would have failed (8) and spilled.
    early = phase_windows(series, records, 0.404)[2]
    late = phase_metrics(series, early, eta_c['backward'], limits)
    assert late['spilled'] and late['spilled_volume'] > 0.0 and not late['constraints_held']
    paths = write_figures(series, windows, tmp_path, 0.404, limits, (1.0, 1.0), 3.5e-4)
    assert [p.name for p in paths][-2:] == ['outpour.png', 'overview.png']
    assert len(paths) == 22 and all(p.stat().st_size > 10_000 for p in paths)


def test_the_series_is_in_the_model_joint_space_whatever_the_robot_convention() -> None:
    """/joint_states in a UR5-like convention (signs -1, offsets): q and tau are the model's.

    The robot's angles are made from the model's by ``to_robot``; the series gives back
    (q1, q2, q_t = theta1 + theta2 + theta3) of the model angles and the model's torques.
    """
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from slosh_analysis.analysis import series_from_recorder
    from slosh_model.parameters import JointMap
    joint_map = JointMap(('shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint'),
                         (-1.0, -1.0, 1.0), (0.3, -0.2, -0.98))
    model_angles = np.array([[1.2, -1.9, 0.7], [1.25, -1.85, 0.2]])
    model_torques = np.array([[40.0, 17.0, 2.5], [-4.0, 1.0, -0.5]])
    recorder = Recorder(node=None)
    recorder.start()
    for k, (angles, torques) in enumerate(zip(model_angles, model_torques)):
        position, _ = joint_map.to_robot(angles, np.zeros(3))
        msg = JointState(name=list(joint_map.names), position=list(position),
                         effort=list(joint_map.torque_to_robot(torques)))
        msg.header.stamp.sec = k + 1
        recorder._on_joint_state(serialize_message(msg))
    series = series_from_recorder(recorder, joint_map)
    expected = model_angles.copy()
    expected[:, 2] = model_angles.sum(axis=1)
    np.testing.assert_allclose(series.q, expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(series.effort, model_torques, rtol=0, atol=1e-15)
    assert series.joint_names == list(joint_map.names)
