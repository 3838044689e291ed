"""Time series and constraint figures of a recorded pour.

The recorded messages become arrays on the plant clock (header stamps): joint states in the
model's generalized coordinates ``q = [q1, q2, q_t]`` (``q_t = theta1 + theta2 + theta3``),
the controller's status (references ``q_d = q + tracking_error``, ``u`` and saturation), and
the liquid's ground truth (``q_p``, ``eta``, spill flags). :func:`phase_metrics` computes per
phase what ``summary.json`` reports, with the conventions of docs/CONVENTIONS.md: settling
time of eta is the last time ``|eta - eta(inf)| > 0.02 eta_c``; constraint (8) is
``|eta| <= eta_c``, (9) is ``|q_t| <= eta_c``, and the torque limits
``|u_i| <= u_p,i`` hold for ``u`` as demanded, i.e. no saturation happened.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from slosh_analysis.recorder import Recorder
from slosh_model.constraints import SETTLING_BAND_FRACTION, settling_time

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

    def q_at(self, times: np.ndarray) -> np.ndarray:
        """Return the generalized q (k, 3) of the joint states stamped at or before ``times``."""
        index = np.clip(np.searchsorted(self.t, times, side='right') - 1, 0, len(self.t) - 1)
        return self.q[index]


def series_from_recorder(recorder: Recorder) -> RunSeries:
    """Deserialize the recorder's messages into :class:`RunSeries`.

    Parameters
    ----------
    recorder : Recorder
        After the run.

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
    position = np.array([list(m.position) for m in joints], dtype=float).reshape(-1, 3)[keep]
    q = position.copy()
    q[:, 2] = position.sum(axis=1)
    effort = np.array([list(m.effort) or [np.nan] * 3 for m in joints],
                      dtype=float).reshape(-1, 3)[keep]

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


def phase_windows(series: RunSeries, records: Sequence[Any], critical_angle: float
                  ) -> list[PhaseWindow]:
    """Return the forward and backward windows.

    Forward runs from the first status in the FORWARD phase to the first in BACKWARD (so it
    includes the hold at -eta_c); backward from there to the end of the recording. Without
    phase information the step records' plant times are used.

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
        ``[forward, backward]``.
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
    return [PhaseWindow('forward', forward_start, backward_start, critical_angle),
            PhaseWindow('backward', backward_start, math.nextafter(end, math.inf), 0.0)]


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
        eta_c, rad.
    torque_limits : sequence of 3 float
        u_p,i, N m (the controller's ``torque_limits``).
    action_result : dict, optional
        The Tilt result's numbers (its ``max_abs_generalized_force`` is u as demanded).

    Returns
    -------
    dict
        ``max_abs_eta``, ``min_tank_angle``, ``max_tank_angle``,
        ``max_abs_generalized_force`` (3), ``settling_time`` (s from the phase start, None if
        not settled), ``spilled`` (the contract keys), plus ``duration``, ``samples``,
        ``saturated_samples``, ``tracking_rms`` {arm, q1, q2, tank}, ``eta_margin``,
        ``tank_margin``, ``torque_margin`` (3), ``constraints`` {eta, tank, torque} and
        ``constraints_held``.
    """
    def inside(t: np.ndarray) -> np.ndarray:
        return (t >= window.start) & (t < window.end)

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
    max_abs_tank = max(abs(min_tank), abs(max_tank))
    episodes = series.spill_episodes[liquid]
    spilled = bool(np.any(series.spilling[liquid])
                   or (len(episodes) > 1 and episodes[-1] > episodes[0])
                   or max_abs_eta > critical_angle)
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
        'eta': bool(max_abs_eta <= critical_angle),
        'tank': bool(max_abs_tank <= critical_angle),
        'torque': torque_held,
    }
    return {
        'max_abs_eta': max_abs_eta,
        'min_tank_angle': min_tank,
        'max_tank_angle': max_tank,
        'max_abs_generalized_force': [float(v) for v in max_u],
        'settling_time': settling if math.isfinite(settling) else None,
        'spilled': spilled,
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
        'eta_margin': critical_angle - max_abs_eta,
        'tank_margin': critical_angle - max_abs_tank,
        'torque_margin': [float(v) for v in limits - max_u],
        'constraints': constraints,
        'constraints_held': bool(all(constraints.values())) and not spilled,
    }
