"""Time series and constraint figures of a recorded pour.

The recorded messages become arrays on the plant clock (header stamps): joint states in the
model's generalized coordinates ``q = [q1, q2, q_t]`` (``q_t = theta1 + theta2 + theta3``),
the controller's status (references ``q_d = q + tracking_error``, ``u`` and saturation), and
the liquid's ground truth (``q_p``, ``eta``, spill flags). :func:`phase_metrics` computes per
phase what ``summary.json`` reports, with the conventions of docs/CONVENTIONS.md: settling
time of eta is the last time ``|eta - eta(inf)| > 0.02 eta_c``; constraint (8) is
``|eta| <= eta_c``, (9) is ``|q_t| <= eta_c``, and the torque limits
``|u_i| <= u_p,i`` hold for ``u`` as demanded, i.e. no saturation happened. With phase II
(docs/OUTPOURING.md) the pour itself passes the rim by design; the backward tilt starts at
the pouring angle and checks (8) from the stream's stop on, (9) once the tank is within
eta_c (at the volume left), and any outflow after the stream is a spilled volume.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slosh_analysis.recorder import Recorder
from slosh_model.constraints import SETTLING_BAND_FRACTION, max_abs_once_within, settling_time
from slosh_model.joint_space import generalized_arm_tank
from slosh_model.parameters import JointMap

__all__ = ['PhaseWindow', 'RunSeries', 'phase_metrics', 'phase_windows', 'series_from_recorder']


FORWARD, BACKWARD = 1, 2


def _stamp(header: Any) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def _dedupe(t: np.ndarray) -> np.ndarray:
    """Return the indices that keep the last sample of each stamp, in time order."""
    if t.size == 0:
        return np.arange(0)
    order = np.argsort(t, kind='stable')
    ts = t[order]
    keep = np.append(ts[1:] != ts[:-1], True)
    return order[keep]


@dataclass
class RunSeries:
    """Arrays of one recorded pour; times in s of plant time, angles in rad, forces in N m."""

    joint_names: list[str]
    t: np.ndarray
    """(n,) joint-state stamps, deduplicated (lockstep republishes a state while it waits)."""
    q: np.ndarray
    """(n, 3) generalized [q1, q2, q_t]."""
    effort: np.ndarray
    """(n, 3) motor torques applied, as the plant reports them."""
    status_t: np.ndarray
    phase: np.ndarray
    phase_time: np.ndarray
    tank_reference: np.ndarray
    tracking_error: np.ndarray
    """(m, 3) q_d - q for q1, q2, q_t."""
    generalized_force: np.ndarray
    """(m, 3) u after saturation."""
    saturated: np.ndarray
    """(m, 3) bool."""
    liquid_t: np.ndarray
    liquid_angle: np.ndarray
    """q_p."""
    eta: np.ndarray
    spilling: np.ndarray
    spill_episodes: np.ndarray
    joint_state_messages: int
    """Raw /joint_states count, duplicates included."""
    volume: np.ndarray = field(default_factory=lambda: np.empty(0))
    """m^3 of liquid in the tank (phase II, docs/OUTPOURING.md); at the liquid stamps."""
    head: np.ndarray = field(default_factory=lambda: np.empty(0))
    """m above the rim, normal to the surface."""
    outflow_rate: np.ndarray = field(default_factory=lambda: np.empty(0))
    """Q, m^3/s."""
    poured_volume: np.ndarray = field(default_factory=lambda: np.empty(0))
    """m^3 that left since the plant's last reset (cumulative)."""

    def q_at(self, times: np.ndarray) -> np.ndarray:
        """Return the generalized q (k, 3) of the joint states stamped at or before ``times``."""
        index = np.clip(np.searchsorted(self.t, times, side='right') - 1, 0, len(self.t) - 1)
        return self.q[index]


def series_from_recorder(recorder: Recorder, joint_map: JointMap = JointMap()) -> RunSeries:
    """Deserialize the recorder's messages into :class:`RunSeries`.

    Parameters
    ----------
    recorder : Recorder
        After the run.
    joint_map : JointMap
        The description's: ``/joint_states`` is in the robot's convention, the series in the
        model's (docs/CONVENTIONS.md, "Joint space").

    Returns
    -------
    RunSeries
        Empty arrays where a topic had no message.
    """
    joints = [m for _, m in recorder.decoded('/joint_states')]
    status = [m for _, m in recorder.decoded('/slosh_controller/status')]
    liquid = [m for _, m in recorder.decoded('/slosh_plant_sim/liquid_state')]

    t = np.array([_stamp(m.header) for m in joints])
    keep = _dedupe(t)
    robot_position = np.array([list(m.position) for m in joints],
                              dtype=float).reshape(-1, 3)[keep]
    position, _ = joint_map.to_model(robot_position, np.zeros(3))
    q = generalized_arm_tank(position)
    # The map is its own inverse on torques (sign^2 = 1): the model's tau from the robot's.
    effort = joint_map.torque_to_robot(np.array([list(m.effort) or [np.nan] * 3 for m in joints],
                                                dtype=float).reshape(-1, 3)[keep])

    st = np.array([_stamp(m.header) for m in status])
    skeep = _dedupe(st)

    def status_array(name: str, dtype: Any = float) -> np.ndarray:
        values = np.array([getattr(m, name) if np.isscalar(getattr(m, name))
                           else list(getattr(m, name)) for m in status], dtype=dtype)
        return values[skeep] if len(values) else values

    lt = np.array([_stamp(m.header) for m in liquid])
    lkeep = _dedupe(lt)

    def liquid_array(name: str, dtype: Any = float) -> np.ndarray:
        values = np.array([getattr(m, name) for m in liquid], dtype=dtype)
        return values[lkeep] if len(values) else values

    names = list(joints[0].name) if joints else []
    return RunSeries(
        joint_names=names, t=t[keep], q=q, effort=effort,
        status_t=st[skeep], phase=status_array('phase', int),
        phase_time=status_array('phase_time'), tank_reference=status_array('tank_reference'),
        tracking_error=status_array('tracking_error').reshape(-1, 3),
        generalized_force=status_array('generalized_force').reshape(-1, 3),
        saturated=status_array('saturated', bool).reshape(-1, 3),
        liquid_t=lt[lkeep], liquid_angle=liquid_array('liquid_angle'),
        eta=liquid_array('eta'), spilling=liquid_array('spilling', bool),
        spill_episodes=liquid_array('spill_episodes', int),
        joint_state_messages=len(joints),
        volume=liquid_array('volume'), head=liquid_array('head'),
        outflow_rate=liquid_array('outflow_rate'), poured_volume=liquid_array('poured_volume'),
    )


@dataclass(frozen=True)
class PhaseWindow:
    """A phase on the plant clock: ``start <= t < end`` (end inclusive for the last)."""

    name: str
    start: float
    end: float
    final_eta: float
    """eta(inf) of the settling time, eta at rest at the phase's target: +eta_c forward,
    0 backward (docs/CONVENTIONS.md)."""
    bounds_from: float = -math.inf
    """Plant time from which constraints (8) and (9) apply and outflow is a spill: the
    backward tilt from the pouring angle checks them once the pour's stream has stopped;
    ``inf`` for phase II itself, where the liquid is meant to pass the rim."""


def phase_windows(series: RunSeries, records: Sequence[Any], critical_angle: float,
                  flow_end: float | None = None) -> list[PhaseWindow]:
    """Return the forward and backward windows, and phase II's between them if it ran.

    Forward runs from the first status in the FORWARD phase to the first in BACKWARD (so it
    includes the hold at -eta_c), or to the start of the ``pour`` step when there is one;
    phase II (``pour``) from there to the backward tilt; backward from there to the end of
    the recording. Without phase information the step records' plant times are used. With
    a pour, the backward window checks (8) and (9) from ``flow_end`` on (the stream's stop,
    :func:`slosh_analysis.outpour.outpour_metrics`; its start when None).

    Parameters
    ----------
    series : RunSeries
        The recorded run.
    records : sequence of StepRecord
        The scenario's steps (fallback for the boundaries).
    critical_angle : float
        eta_c, rad.

    Returns
    -------
    list of PhaseWindow
        ``[forward, backward]``, or ``[forward, pour, backward]``.
    """
    by_name = {r.name: r for r in records}
    end = float(series.t[-1]) if len(series.t) else 0.0

    def first(phase: int, fallback: str) -> float:
        hits = np.flatnonzero(series.phase == phase) if len(series.phase) else []
        if len(hits):
            return float(series.status_t[hits[0]])
        record = by_name.get(fallback)
        return float(record.plant_start) if record and record.plant_start is not None else end

    forward_start = first(FORWARD, 'forward')
    backward_start = first(BACKWARD, 'backward')
    after = math.nextafter(end, math.inf)
    pour = by_name.get('pour')
    if pour is None or pour.plant_start is None:
        return [PhaseWindow('forward', forward_start, backward_start, critical_angle),
                PhaseWindow('backward', backward_start, after, 0.0)]
    pour_start = float(pour.plant_start)
    return [PhaseWindow('forward', forward_start, pour_start, critical_angle),
            PhaseWindow('pour', pour_start, backward_start, critical_angle,
                        bounds_from=math.inf),
            PhaseWindow('backward', backward_start, after, 0.0,
                        bounds_from=backward_start if flow_end is None else flow_end)]


def _outflow_within(series: RunSeries, selected: np.ndarray) -> float:
    """m^3 that left between the first and the last selected liquid sample.

    The rise of the cumulative ``poured_volume`` over them; 0 without that series.
    """
    if len(series.poured_volume) != len(series.liquid_t) or not np.any(selected):
        return 0.0
    index = np.flatnonzero(selected)
    return float(series.poured_volume[index[-1]] - series.poured_volume[index[0]])


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values ** 2))) if values.size else math.nan


def phase_metrics(series: RunSeries, window: PhaseWindow, critical_angle: float,
                  torque_limits: Sequence[float], action_result: dict[str, Any] | None = None
                  ) -> dict[str, Any]:
    """Return the constraint figures of one phase.

    Parameters
    ----------
    series : RunSeries
        The recorded run.
    window : PhaseWindow
        The phase.
    critical_angle : float
        eta_c, rad (after a pour: eta_c at the volume left, docs/OUTPOURING.md).
    torque_limits : sequence of 3 float
        u_p,i, N m (the controller's ``torque_limits``).
    action_result : dict, optional
        The Tilt result's numbers (its ``max_abs_generalized_force`` is u as demanded).

    Returns
    -------
    dict
        ``max_abs_eta``, ``min_tank_angle``, ``max_tank_angle``,
        ``max_abs_generalized_force`` (3), ``settling_time`` (s from the phase start, None if
        not settled), ``spilled`` (the contract keys), plus ``spilled_volume`` (m^3 that
        left from ``window.bounds_from`` on: any is a spill), ``duration``, ``samples``,
        ``saturated_samples``, ``tracking_rms`` {arm, q1, q2, tank}, ``eta_margin``,
        ``tank_margin``, ``torque_margin`` (3), ``constraints`` {eta, tank, torque} and
        ``constraints_held``.
    """
    def inside(t: np.ndarray) -> np.ndarray:
        return (t >= window.start) & (t < window.end)

    def checked(t: np.ndarray) -> np.ndarray:
        return inside(t) & (t >= window.bounds_from)

    joint = inside(series.t)
    status = inside(series.status_t)
    liquid = inside(series.liquid_t)
    q_t = series.q[joint, 2]
    eta = series.eta[liquid]
    u = series.generalized_force[status]
    saturated = series.saturated[status]
    errors = series.tracking_error[status]
    limits = np.asarray(torque_limits, dtype=float)

    max_u = np.max(np.abs(u), axis=0) if len(u) else np.full(3, math.nan)
    if action_result and action_result.get('max_abs_generalized_force'):
        max_u = np.fmax(max_u, np.asarray(action_result['max_abs_generalized_force']))
    max_abs_eta = float(np.max(np.abs(eta))) if len(eta) else math.nan
    min_tank = float(np.min(q_t)) if len(q_t) else math.nan
    max_tank = float(np.max(q_t)) if len(q_t) else math.nan
    # Constraints (8), (9) and spills: from bounds_from on (phase II: never).
    bounded = checked(series.liquid_t)
    bounded_eta = np.abs(series.eta[bounded])
    bounded_tank = np.abs(series.q[checked(series.t), 2])
    checked_eta = float(np.max(bounded_eta)) if len(bounded_eta) else 0.0
    # (9) once the tank came within eta_c (the backward tilt starts at the pouring angle).
    checked_tank = (float(max_abs_once_within(bounded_tank, critical_angle))
                    if len(bounded_tank) else 0.0)
    episodes = series.spill_episodes[bounded]
    spilled_volume = _outflow_within(series, bounded)
    spilled = bool(np.any(series.spilling[bounded])
                   or (len(episodes) > 1 and episodes[-1] > episodes[0])
                   or checked_eta > critical_angle or spilled_volume > 0.0)
    torque_held = (not bool(np.any(saturated))
                   and bool(np.all(max_u <= limits))
                   and (action_result is None
                        or bool(action_result.get('torque_limits_held', True))))
    band = SETTLING_BAND_FRACTION * critical_angle
    # The conventions, as the offline closed loop: eta(inf) = -(the tilt's target), from the
    # goal's start; inf (reported None) if still outside the band at the window's end.
    final_eta = window.final_eta
    settling = (float(settling_time(series.liquid_t[liquid] - window.start, eta, final_eta,
                                    band)) if len(eta) else math.inf)
    constraints = {
        'eta': bool(checked_eta <= critical_angle),
        'tank': bool(checked_tank <= critical_angle),
        'torque': torque_held,
    }
    return {
        'max_abs_eta': max_abs_eta,
        'min_tank_angle': min_tank,
        'max_tank_angle': max_tank,
        'max_abs_generalized_force': [float(v) for v in max_u],
        'settling_time': settling if math.isfinite(settling) else None,
        'spilled': spilled,
        'spilled_volume': spilled_volume,
        'critical_angle': critical_angle,
        'bounds_from': window.bounds_from if math.isfinite(window.bounds_from) else None,
        'settling_final_eta': final_eta,
        'settling_band': band,
        'start': window.start,
        'duration': float(window.end - window.start) if math.isfinite(window.end) else None,
        'samples': int(joint.sum()),
        'saturated_samples': int(np.any(saturated, axis=1).sum()) if len(saturated) else 0,
        'tracking_rms': {
            'arm': _rms(errors[:, :2]) if len(errors) else math.nan,
            'q1': _rms(errors[:, 0]) if len(errors) else math.nan,
            'q2': _rms(errors[:, 1]) if len(errors) else math.nan,
            'tank': _rms(errors[:, 2]) if len(errors) else math.nan,
        },
        'eta_margin': critical_angle - checked_eta,
        'tank_margin': critical_angle - checked_tank,
        'torque_margin': [float(v) for v in limits - max_u],
        'constraints': constraints,
        'constraints_held': bool(all(constraints.values())) and not spilled,
    }
